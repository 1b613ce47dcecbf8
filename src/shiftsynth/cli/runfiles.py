"""Files written by ``shiftsynth run``: controller (JSON, CSV), strategy, plots, report."""

from __future__ import annotations

import json
import logging
from pathlib import Path

import numpy as np

from shiftsynth.cli.abstract import _atomic
from shiftsynth.cli.common import _clean, _default
from shiftsynth.core.controller import FeedbackController
from shiftsynth.core.sets import BoxSet
from shiftsynth.errors import MissingDependencyError

__all__ = ["write_controller", "write_json", "write_plots", "write_text"]

logger = logging.getLogger(__name__)


def write_text(path: Path, text: str) -> None:
    """Write ``text`` atomically."""
    _atomic(path, lambda fh: fh.write(text.encode("utf-8")))


def write_json(path: Path, doc: dict) -> None:
    """Write ``doc`` as indented JSON atomically (numpy-aware, non-finite floats as null)."""
    write_text(path, json.dumps(_clean(doc), indent=2, default=_default) + "\n")


def _feedback_csv(cl, spec) -> str:
    E = spec.inputs.n_adversarial
    tau = spec.abstraction.tau
    rows = ["loop,period,t_start,t_end,environment,mode,letter"]
    for lp in cl.loops:
        if lp.environment is None:
            continue
        for k, (a, e) in enumerate(zip(lp.letters, lp.environment, strict=True)):
            mode = spec.inputs.names[int(a) // E]
            rows.append(f"{lp.key},{k},{k * tau!r},{(k + 1) * tau!r},{spec.inputs.adversarial_names[int(e)]},{mode},{int(a)}")
    return "\n".join(rows) + "\n"


def write_controller(out: Path, syn, cl) -> list[str]:
    """``controller.json``, ``controller.csv`` and ``strategy.npz``; returns the file names."""
    ctl = cl.controller
    write_json(out / "controller.json", ctl.to_json())
    if isinstance(ctl, FeedbackController):
        write_text(out / "controller.csv", _feedback_csv(cl, syn.prep.spec))
    else:
        write_text(out / "controller.csv", ctl.to_csv())
    st = syn.solution.strategy
    _atomic(out / "strategy.npz", lambda fh: np.savez_compressed(fh, **st.to_npz_dict()))
    return ["controller.json", "controller.csv", "strategy.npz"]


def _bounds(lp, sets: dict):
    """The box drawn on the realizations: the claimed box claimed at most instants."""
    best = None
    for name, mask in lp.instants.items():
        region = sets.get(name)
        if isinstance(region, BoxSet) and mask.any() and (best is None or mask.sum() > best[0]):
            best = (int(mask.sum()), region)
    return None if best is None else best[1]


def _slug(name: str) -> str:
    return "".join(ch if ch.isalnum() else "_" for ch in name).strip("_")


def write_plots(out: Path, syn, cl) -> tuple[list[str], str | None]:
    """Realizations, moment distance vs eps (the paper's Figure 2) and the schedule strip.

    Returns the file names and a note when plots were skipped (no matplotlib).
    """
    from shiftsynth.report import plots

    spec = syn.prep.spec
    unit = spec.system.time_unit
    names = spec.inputs.names
    E = max(spec.inputs.n_adversarial, 1)
    files = []
    try:
        main = cl.controller_loops[-1]  # the schedule, or the worst-case-seeking environment
        for lp in [main, *[g for g in cl.loops if g.given]]:
            tag = "" if lp is main else "_" + _slug(lp.key)
            plots.plot_realizations(lp.sim, _bounds(lp, cl.sets), out / f"realizations{tag}.png", noise_free=lp.noise_free, time_unit=unit)
            files.append(f"realizations{tag}.png")
            # the controller against its guarantee; a given schedule against the requested eps (as the paper's Figure 2)
            shown = (lp.comparison or lp.validation) if lp.given else (lp.validation or lp.comparison)
            if shown is not None:
                plots.plot_moment_distance(shown, None, out / f"moment_distance{tag}.png", time_unit=unit)
                files.append(f"moment_distance{tag}.png")
            plots.plot_schedule(np.asarray(lp.letters) // E, names, spec.abstraction.tau, out / f"schedule{tag}.png", time_unit=unit)
            files.append(f"schedule{tag}.png")
    except MissingDependencyError as err:
        return files, str(err)
    return files, None
