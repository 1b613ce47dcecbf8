"""Files the command line writes: abstraction and synthesis results, controller, plots, reports (all atomic)."""

from __future__ import annotations

import json
import logging
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, BinaryIO

import numpy as np

from shiftsynth.core.controller import FeedbackController
from shiftsynth.errors import MissingDependencyError, PathError
from shiftsynth.pipeline.abstract import Abstracted
from shiftsynth.pipeline.synthesize import Synthesized
from shiftsynth.report.tojson import dumps

if TYPE_CHECKING:  # the closed loop (refine, simulation) is imported only by the commands that run it
    from shiftsynth.pipeline.closedloop import ClosedLoop

__all__ = [
    "MANIFEST",
    "atomic_write",
    "output_dir",
    "read_manifest",
    "remove_stale",
    "write_abstraction",
    "write_controller",
    "write_json",
    "write_manifest",
    "write_plots",
    "write_synthesis",
    "write_text",
]

logger = logging.getLogger(__name__)


def atomic_write(path: Path, write: Callable[[BinaryIO], object]) -> None:
    """Write a file through a temporary file in the same directory, renamed into place (mode 0666 & ~umask)."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            write(fh)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def output_dir(path: str | Path, *, option: str = "--out") -> Path:
    """Create the output directory ``path`` (with parents) and check that it is writable, before any work.

    Raises
    ------
    PathError
        Naming the option and the path, with the reason (no such parent, a file in the way, no permission).
    """
    path = Path(path)
    blocker = next((p for p in (path, *path.parents) if p.exists() and not p.is_dir()), None)
    if blocker is not None:
        raise PathError(f"{option}: cannot create directory {str(path)!r}: {str(blocker)!r} is a file, not a directory")
    try:
        path.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(dir=path, prefix=".shiftsynth-probe-")
        os.close(fd)
        os.unlink(probe)
    except OSError as err:
        raise PathError(f"{option}: cannot write to directory {str(path)!r}: {err.strerror or err}") from None
    return path


#: the list of files ``shiftsynth run`` wrote into its output directory (read by the next run into the same directory)
MANIFEST = "manifest.json"


def read_manifest(out: Path) -> list[str]:
    """The files a previous ``shiftsynth run`` wrote into ``out`` (empty without a readable manifest)."""
    try:
        doc = json.loads((Path(out) / MANIFEST).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return []
    if not isinstance(doc, dict) or doc.get("written_by") != "shiftsynth run" or not isinstance(doc.get("files"), list):
        return []
    return [f for f in doc["files"] if isinstance(f, str)]


def write_manifest(out: Path, files: list[str]) -> None:
    """Record the files this run wrote (``manifest.json``, itself included)."""
    write_json(Path(out) / MANIFEST, {"written_by": "shiftsynth run", "files": sorted({*files, MANIFEST})})


def remove_stale(out: Path, previous: list[str], current: list[str]) -> list[str]:
    """Remove the files of the previous run that this run did not write again; returns their names.

    Only plain file names listed in the previous manifest are touched (no
    paths, no directories, no files the manifest does not list).
    """
    keep = {*current, MANIFEST}
    removed = []
    for name in previous:
        if name in keep or Path(name).name != name or name in ("", ".", ".."):
            continue
        path = Path(out) / name
        if path.is_file() and not path.is_symlink():
            path.unlink()
            removed.append(name)
    return removed


def write_text(path: Path, text: str) -> None:
    """Write ``text`` atomically."""
    atomic_write(path, lambda fh: fh.write(text.encode("utf-8")))


def write_json(path: Path, doc: dict) -> None:
    """Write ``doc`` as indented JSON atomically (numpy-aware, non-finite floats as null)."""
    write_text(path, dumps(doc) + "\n")


def write_abstraction(out: Path, abstracted: Abstracted, doc: dict) -> None:
    """Write ``abstraction.npz`` (+ ``outputs.npy``, ``variances.npy``) and ``abstraction.json`` into ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    ab = abstracted.abstraction
    arrays = {
        "state_labels": np.asarray(ab.state_labels),
        "letter_labels": np.asarray(ab.letter_labels),
        "prop_names": np.array(ab.prop_names),
        "output_props": np.array(ab.output_props),
        "letter_names": np.array(ab.letter_names),
        "N": np.int64(ab.shift.N),
        "n_letters": np.int64(ab.n_letters),
        "n_adversarial": np.int64(ab.shift.n_adversarial),
        "x_s": np.asarray(ab.x_s),
    }
    atomic_write(out / "abstraction.npz", lambda fh: np.savez_compressed(fh, **arrays))
    if abstracted.outputs is not None:
        atomic_write(out / "outputs.npy", lambda fh: np.save(fh, abstracted.outputs))
    if abstracted.variances is not None:
        atomic_write(out / "variances.npy", lambda fh: np.save(fh, abstracted.variances))
    atomic_write(out / "abstraction.json", lambda fh: fh.write(json.dumps(doc, indent=2, default=float).encode()))


def write_synthesis(out: Path, syn: Synthesized, doc: dict) -> None:
    """Write ``strategy.npz``, ``solution.json`` and ``schedule.csv`` into ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    st = syn.solution.strategy
    if st is not None:
        atomic_write(out / "strategy.npz", lambda fh: np.savez_compressed(fh, **st.to_npz_dict()))
    atomic_write(out / "solution.json", lambda fh: fh.write(json.dumps(doc, indent=2, default=float).encode()))
    if syn.solution.schedule is not None:
        sch = syn.solution.schedule
        names = sch.names
        rows = ["part,step,letter,mode"] + [f"prefix,{i},{int(a)},{names[a]}" for i, a in enumerate(sch.prefix)]
        rows += [f"period,{i},{int(a)},{names[a]}" for i, a in enumerate(sch.period)]
        atomic_write(out / "schedule.csv", lambda fh: fh.write(("\n".join(rows) + "\n").encode()))


def _feedback_csv(cl, spec) -> str:
    E = spec.inputs.n_adversarial
    tau = spec.abstraction.tau
    rows = ["loop,period,t_start,t_end,environment,mode,letter"]
    for lp in cl.loops:
        if lp.environment is None:
            continue
        for k, (a, e) in enumerate(zip(lp.letters, lp.environment, strict=True)):
            mode = spec.inputs.names[int(a) // E]
            rows.append(f"{lp.key},{k},{k * tau:.12g},{(k + 1) * tau:.12g},{spec.inputs.adversarial_names[int(e)]},{mode},{int(a)}")
    return "\n".join(rows) + "\n"


def write_controller(out: Path, syn: Synthesized, cl: ClosedLoop) -> list[str]:
    """``controller.json``, ``controller.csv`` and ``strategy.npz``; returns the file names."""
    ctl = cl.controller
    write_json(out / "controller.json", ctl.to_json())
    if isinstance(ctl, FeedbackController):
        write_text(out / "controller.csv", _feedback_csv(cl, syn.spec))
    else:
        write_text(out / "controller.csv", ctl.to_csv())
    st = syn.solution.strategy
    atomic_write(out / "strategy.npz", lambda fh: np.savez_compressed(fh, **st.to_npz_dict()))
    return ["controller.json", "controller.csv", "strategy.npz"]


def _slug(name: str) -> str:
    return "".join(ch if ch.isalnum() else "_" for ch in name).strip("_")


def _plot_loop(out: Path, syn: Synthesized, cl: ClosedLoop, lp, tag: str, plots) -> list[str]:
    """The three figures of one simulated loop; returns their file names."""
    spec = syn.spec
    unit, discrete = spec.system.time_unit, spec.system.time == "discrete"
    rel = syn.certified.relation
    delta = (rel.delta or 0.0) if rel is not None else 0.0
    certified = syn.certified.analysis.epsilon
    certified = None if certified is None else certified + delta
    claimed = {n: cl.sets[n] for n in cl.sets if np.asarray(lp.instants[n]).any()}
    val = lp.validation or lp.comparison
    robust = syn.abstracted.abstraction.labelling == "robust"
    files = [f"realizations{tag}.png"]
    plots.plot_realizations(
        lp.sim, claimed, out / files[0], eps=None if val is None else val.eps, instants=lp.instants, noise_free=lp.noise_free,
        time_unit=unit, discrete=discrete, robust=robust, title=lp.name,
    )  # fmt: skip
    if val is not None:
        files.append(f"moment_distance{tag}.png")
        plots.plot_moment_distance(
            val, out / files[-1], certified=certified, requested=spec.abstraction.epsilon, time_unit=unit, discrete=discrete, title=lp.name
        )
    E = max(spec.inputs.n_adversarial, 1)
    files.append(f"schedule{tag}.png")
    plots.plot_schedule(np.asarray(lp.letters) // E, spec.inputs.names, spec.abstraction.tau, out / files[-1], time_unit=unit, title=lp.name)
    return files


def write_plots(out: Path, syn: Synthesized, cl: ClosedLoop) -> tuple[list[str], str | None]:
    """Realizations, moment distance per claimed proposition (the paper's Figure 2) and the schedule strip.

    One set of figures for the controller (the schedule, or the worst-case-seeking environment of a
    feedback controller) and one per given schedule (``*_<name>.png``). Returns the file names and
    a note when plots were skipped (no matplotlib).
    """
    from shiftsynth.report import plots

    files: list[str] = []
    try:
        main = cl.controller_loops[-1]
        for lp in [main, *[g for g in cl.loops if g.given]]:
            files += _plot_loop(out, syn, cl, lp, "" if lp is main else "_" + _slug(lp.key), plots)
    except MissingDependencyError as err:
        return files, str(err)
    return files, None
