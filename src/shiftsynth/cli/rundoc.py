"""The JSON document of ``shiftsynth run`` (``report.json``) and of ``shiftsynth simulate``."""

from __future__ import annotations

import platform

import numpy as np

from shiftsynth import __version__
from shiftsynth.cli.abstract import summary as abstraction_summary
from shiftsynth.cli.synthesize import solution_json
from shiftsynth.report.check import analysis_json

__all__ = ["closed_loop_json", "loop_json", "run_json"]


def _num(x):
    if x is None:
        return None
    x = float(x)
    return x if np.isfinite(x) else None


def _between(lp) -> dict:
    """Between-sample behaviour of each claimed set (the guarantee is about sampling instants only)."""
    out = {}
    if lp.validation is None and lp.comparison is None:
        return out
    v = lp.validation or lp.comparison
    for s in v.sets:
        st = lp.sim.stats(s.name)
        out[s.name] = {
            "ever_outside": st.ever_outside,
            "ever_outside_sampled": st.ever_outside_sampled,
            "max_between_outside": None if st.between_outside is None else _num(st.between_outside.max()),
            "max_between_excursion": None if st.between_max is None else _num(st.between_max.max()),
            "max_between_mean_excursion": None if st.between_mean_max is None else _num(st.between_mean_max.max()),
            "noise_free_max_sampled": s.noise_free_max_sampled,
            "noise_free_max_between": s.noise_free_max_between,
        }
    return out


def _modes(names, letters, E: int) -> list:
    return [names[int(a) // E] for a in letters]


def loop_json(lp, spec) -> dict:
    """One simulated closed loop: what was applied, the statistics, the verdicts."""
    inputs = spec.inputs
    E = max(inputs.n_adversarial, 1)
    doc = {
        "name": lp.name,
        "kind": lp.kind,
        "given": lp.given,
        "description": lp.description,
        "periods": len(lp.letters),
        "runs": lp.sim.runs,
        "seed": lp.sim.seed,
        "substeps": lp.sim.substeps,
        "method": lp.sim.method,
        "modes": _modes(inputs.names, lp.letters, E),
        "environment": None if lp.environment is None else [inputs.adversarial_names[int(e)] for e in lp.environment],
        "automaton_accepts": lp.accepted,
        "claimed_instants": {name: int(mask.sum()) for name, mask in lp.instants.items()},
        "verdict": lp.verdict,
        "validation": None if lp.validation is None else lp.validation.to_json(),
        "validation_lines": [] if lp.validation is None else list(lp.validation.lines()),
        "comparison": None if lp.comparison is None else lp.comparison.to_json(),
        "comparison_lines": [] if lp.comparison is None else list(lp.comparison.lines()),
        "between_samples": _between(lp),
        "mean": lp.sim.mean.tolist(),
        "seconds": lp.seconds,
    }
    if lp.exact is not None:
        doc["exact_mean"] = lp.exact.mean.tolist()
    return doc


def closed_loop_json(cl, spec) -> dict:
    """The closed-loop part of the report."""
    return {
        "guarantee": cl.guarantee.to_json(),
        "controller": cl.controller.to_json(),
        "x0": {"state": cl.x0.tolist(), "source": cl.x0_note},
        "settings": {"runs": cl.runs, "seed": cl.seed, "periods": cl.periods, "substeps": cl.substeps, "z": 3.0},
        "verdict": cl.verdict,
        "simulations": [loop_json(lp, spec) for lp in cl.loops],
    }


def run_json(syn, cl, *, exit_code: int, line: str, meter, files=()) -> dict:
    """Everything ``shiftsynth run`` knows, JSON-ready (``report.json``)."""
    prep, spec = syn.prep, syn.prep.spec
    doc = {
        "shiftsynth": __version__,
        "python": platform.python_version(),
        "numpy": np.__version__,
        "spec": spec.path,
        "check": analysis_json(prep.analysis, spec.path),
        "abstraction": abstraction_summary(prep, syn.built),
        "synthesis": solution_json(syn),
        "closed_loop": None if cl is None else closed_loop_json(cl, spec),
        "verdict": {
            "certified": analysis_json(prep.analysis, spec.path)["certified"],
            "realizable": syn.solution.realizable,
            "simulation": None if cl is None else cl.verdict,
            "exit_code": exit_code,
            "line": line,
        },
        "stages": meter.to_json(),
        "files": list(files),
    }
    return doc
