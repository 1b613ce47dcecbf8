"""``shiftsynth abstract SPEC``: the symbolic model (states, labels), with time and memory per stage."""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.markup import escape
from rich.table import Table

from shiftsynth.abstractor.build import build_abstraction
from shiftsynth.cli.common import add_spec_argument, dump_json, prepare
from shiftsynth.cli.progress import progress_bar
from shiftsynth.errors import ShiftsynthError

__all__ = ["abstract_from", "register", "write_abstraction"]


def register(sub, parent) -> None:
    p = sub.add_parser(
        "abstract",
        parents=[parent],
        help="build the symbolic model: labels of all |U|^N states",
        description="Compute the outputs and labels of every symbolic state (in chunks), report counts, "
        "eta, the precision of the relation in use, and time and peak memory per stage.",
    )
    add_spec_argument(p)
    p.add_argument("--outputs", choices=("noise-free", "probabilistic"), default=None, help="override [abstraction].outputs")
    p.add_argument("--delta", type=float, default=None, help="override [abstraction].delta (probabilistic outputs)")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.add_argument("--out", metavar="DIR", default=None, help="write labels (npz), outputs (npy) and a JSON summary to DIR")
    p.add_argument("--memory-limit", type=float, default=None, metavar="GB", help="refuse requests estimated above this")
    p.set_defaults(func=run)


def abstract_from(prep, *, keep_outputs: bool = False, memory_limit: int | None = None):
    """Build the abstraction of a prepared spec (used by later subcommands too)."""
    spec, a = prep.spec, prep.analysis
    relation = a.data["relation"] or {"name": None, "epsilon": None, "x_s": a.data["eta"]["source"], "P": prep.cert.P.tolist()}
    with progress_bar(f"abstracting {spec.inputs.n_letters}^{a.N} states") as update:
        return build_abstraction(
            spec.system,
            spec.inputs,
            spec.abstraction,
            spec.propositions,
            relation,
            a.N,
            keep_outputs=keep_outputs,
            memory_limit=memory_limit,
            progress=update,
        )


def summary(prep, built) -> dict:
    """JSON summary of an abstraction."""
    ab, a = built.abstraction, prep.analysis
    return {
        "spec": prep.spec.path,
        "N": a.N,
        "n_letters": ab.n_letters,
        "letters": list(ab.letter_names),
        "n_states": ab.n_states,
        "n_transitions": ab.shift.n_transitions,
        "eta": {"exact": a.data["eta"]["exact"], "bound": a.data["eta"]["bound"]},
        "relation": {k: v for k, v in (a.data["relation"] or {}).items() if k not in ("P", "P_ranking")},
        "epsilon": ab.epsilon,
        "outputs": prep.spec.abstraction.outputs,
        "labelling": ab.labelling,
        "label_counts": {name: ab.count(name) for name in ab.output_props},
        "letter_labels": {
            name: [ab.letter_names[i] for i in np.nonzero(ab.letter_labels & ab.bit(name))[0]]
            for name in ab.prop_names
            if name not in ab.output_props
        },
        "label_notes": ab.label_notes,
        **{k: v for k, v in built.stats.items() if k not in ("n_states", "n_transitions")},
    }


def write_abstraction(out: Path, prep, built, doc: dict) -> None:
    """Write ``abstraction.npz`` (+ ``outputs.npy``) and ``abstraction.json`` atomically into ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    ab = built.abstraction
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
    _atomic(out / "abstraction.npz", lambda fh: np.savez_compressed(fh, **arrays))
    if built.outputs is not None:
        _atomic(out / "outputs.npy", lambda fh: np.save(fh, built.outputs))
    if built.variances is not None:
        _atomic(out / "variances.npy", lambda fh: np.save(fh, built.variances))
    _atomic(out / "abstraction.json", lambda fh: fh.write(json.dumps(doc, indent=2, default=float).encode()))


def _atomic(path: Path, write) -> None:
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


def run(args) -> int:
    prep = prepare(args.spec, args)
    limit = None if args.memory_limit is None else int(args.memory_limit * 2**30)
    if args.memory_limit is not None and args.memory_limit <= 0:
        raise ShiftsynthError("--memory-limit must be > 0")
    built = abstract_from(prep, keep_outputs=args.out is not None, memory_limit=limit)
    doc = summary(prep, built)
    if args.out:
        write_abstraction(Path(args.out), prep, built, doc)
    if args.json:
        dump_json(doc)
        return 0
    _print(doc)
    return 0


def _print(doc: dict) -> None:
    c = Console()
    eps = doc["epsilon"]
    rel = doc["relation"].get("title") or "no certified relation"
    c.print(
        f"[bold]shiftsynth abstract[/bold] {doc['spec']}: {doc['n_letters']}^{doc['N']} = {doc['n_states']:,} states, "
        f"{doc['n_transitions']:,} transitions (shift, not stored)"
    )
    c.print(f"relation: {rel}; precision eps = {'-' if eps is None else f'{eps:.4g}'}; eta exact = {doc['eta']['exact']}")
    t = Table(title=f"labels ({doc['labelling']}, outputs {doc['outputs']})")
    t.add_column("proposition")
    t.add_column("states", justify="right")
    t.add_column("meaning")
    for name, count in doc["label_counts"].items():
        t.add_row(name, f"{count:,}", escape(doc["label_notes"].get(name, "")))
    for name, letters in doc["letter_labels"].items():
        t.add_row(name, "(inputs)", ", ".join(letters))
    c.print(t)
    s = Table(title="stages")
    s.add_column("stage")
    s.add_column("seconds", justify="right")
    s.add_column("peak memory", justify="right")
    for name, st in doc["stages"].items():
        peak = st.get("peak_bytes")
        s.add_row(name, f"{st['seconds']:.3f}", "-" if peak is None else f"{peak / 2**20:.0f} MB")
    c.print(s)
    c.print(f"memory estimate before allocating: {doc['memory_estimate']}")
