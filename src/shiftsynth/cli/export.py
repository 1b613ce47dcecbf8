"""``shiftsynth export SPEC --format FMT --what WHAT --out DIR``: models for third-party checkers.

What can be exported:

``abstraction``
    the labelled shift abstraction (an MDP; a turn-based game with adversarial modes);
``product``
    the product with the formula's automaton, acceptance marks as state labels
    (``acc<j>``, ``rej``, ``pri<p>``); an MDP or, with adversarial modes, a game;
``game``
    the product as a two-player game graph (environment states even without
    adversarial modes), with parity priorities where the acceptance is one;
``automaton``
    the formula's automaton (HOA, portable profile), plus a copy with one extra
    initial state that skips the first letter, for Storm's ``HOA:`` path
    formulas on the abstraction.

Formats: ``prism`` (language), ``explicit`` (PRISM ``.tra/.sta/.lab`` and rewards;
``--flavour storm`` for Storm's own), ``drn`` (MDPs), ``umb``, ``pgsolver``
(product or game with a parity, Büchi, co-Büchi or safety condition), ``hoa``.
Every export comes with ``<what>.props``, the matching query.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
from rich.console import Console

from shiftsynth.cli.common import add_spec_argument, dump_json, prepare
from shiftsynth.cli.pipeline import automaton_for
from shiftsynth.cli.queries import abstraction_queries, product_queries
from shiftsynth.errors import UnsupportedError

__all__ = ["FORMATS", "WHATS", "build_model", "register", "shifted_automaton", "write_model"]

FORMATS = ("prism", "explicit", "drn", "umb", "pgsolver", "hoa")
WHATS = ("abstraction", "product", "game", "automaton")
#: DRN files with more labelled state lines than this get only "init" (--drn-labels auto)
DRN_LABEL_LINES = 100_000


def register(sub, parent) -> None:
    p = sub.add_parser(
        "export",
        parents=[parent],
        help="write the abstraction, product, game or automaton for Storm, PRISM, PRISM-games, Oink",
        description="Export a model in a third-party format with a properties file holding the matching query.",
    )
    add_spec_argument(p)
    p.add_argument("--format", required=True, choices=FORMATS, help="file format")
    p.add_argument("--what", choices=WHATS, default=None, help="what to export (default: automaton for hoa, product for pgsolver, else abstraction)")
    p.add_argument("--out", required=True, metavar="DIR", help="directory for the files (created if missing)")
    p.add_argument("-f", "--formula", default=None, help="use this formula instead of the spec's")
    p.add_argument("--winning", action="store_true", help="add a label 'win': the states shiftsynth finds winning")
    p.add_argument("--compress", choices=("gzip", "none"), default="gzip", help="UMB archive compression (default gzip)")
    p.add_argument("--drn-labels", choices=("auto", "all", "init"), default="auto", help="DRN labels (auto: all unless very many)")
    p.add_argument("--flavour", choices=("prism", "storm"), default="prism", help="explicit files for PRISM or for Storm")
    p.add_argument("--encoding", choices=("auto", "choices", "grouped"), default="auto", help="PRISM-language commands")
    p.add_argument("--json", action="store_true", help="print a JSON summary")
    p.set_defaults(func=run)


def check_combination(fmt: str, what: str, adversarial: bool) -> None:
    """Refuse format/what combinations that do not exist (before any work is done)."""
    if fmt == "hoa" and what != "automaton":
        raise UnsupportedError(f"--format hoa writes the automaton; --what {what} cannot be written as HOA")
    if fmt != "hoa" and what == "automaton":
        raise UnsupportedError(f"the automaton is exported as HOA only (--format hoa), not as {fmt}")
    if fmt == "pgsolver" and what == "abstraction":
        raise UnsupportedError("a PGSolver game needs acceptance priorities, which come from the automaton: use --what product or game")
    if fmt == "drn" and (what == "game" or adversarial):
        raise UnsupportedError(
            "DRN has no players, so it cannot carry a game (Storm 2.0 builds no usable SMG from DRN); export games as umb, explicit or prism"
        )


def shifted_automaton(aut):
    """The automaton with a fresh initial state that reads (and ignores) one letter first.

    Storm's ``HOA:`` path formulas read the labels of the initial state too; our
    automaton does not (it reads ``x_1, x_2, ...``), so the copy skips one letter.
    """
    from shiftsynth.core.automaton import DeterministicAutomaton

    n, L = aut.n_states, aut.n_letters
    delta = np.vstack([np.asarray(aut.delta), np.full((1, L), aut.initial)])
    first_marks = 1 if aut.kind in ("safety", "parity") else 0  # safety: non-rejecting states carry set 0; parity: priority 0
    marks = np.vstack([np.asarray(aut.marks), np.full((1, L), first_marks)])
    prio = None if aut.priority is None else np.vstack([np.asarray(aut.priority), np.zeros((1, L), np.int32)])
    rej = np.concatenate([np.asarray(aut.rejecting), [False]])
    return DeterministicAutomaton(aut.prop_names, delta, n, aut.kind, marks, aut.n_sets, prio, rej, name=f"X ({aut.name})")


def default_what(fmt: str) -> str:
    return {"hoa": "automaton", "pgsolver": "product"}.get(fmt, "abstraction")


def build_model(what: str, ab, aut, *, valuations: bool, prefer=None, solution=None):
    """The BuiltModel of ``what`` (abstraction, product or game), with a ``win`` label when ``solution`` is given."""
    from shiftsynth.solvers.models import abstraction_model, product_model
    from shiftsynth.solvers.product import ShiftProductArena

    if what == "abstraction":
        bm = abstraction_model(ab, valuations=valuations, prefer=prefer)
    else:
        bm = product_model(ShiftProductArena(ab, aut), valuations=valuations, prefer=prefer, game=what == "game")
    if solution is not None:
        bm = _with_winning(bm, solution)
    return bm


def _with_winning(bm, solution):
    """Attach label ``win``: decision states from our solution, environment states from their successors."""
    from dataclasses import replace

    m = bm.model
    if bm.what == "abstraction":
        win_dec = np.asarray(solution.initial_win)[bm.x]
    else:
        win_dec = solution.winning_states()[bm.q_row, bm.x]
    win = np.where(bm.decision, win_dec, False)
    env = ~bm.decision
    if env.any():
        # an environment state wins iff every move leads to a winning decision state
        ok = win[m.target[m.choice_ptr[:-1]]]
        allc = np.logical_and.reduceat(ok, m.state_ptr[:-1])
        win = np.where(env, allc, win)
    return replace(bm, model=m.with_labels({"win": win}))


def queries(what: str, bm, formula_ast, fmt: str) -> list[str]:
    """The properties file lines for an export."""
    from shiftsynth.solvers.models import product_objective

    game = bm.model.kind == "smg"
    player = "1" if fmt == "explicit" else "controller"  # PRISM-games addresses imported explicit players 1-based
    if what == "abstraction":
        lines = abstraction_queries(formula_ast, game=game, player=player)
    else:
        pr = () if bm.model.priority is None or bm.objective != "parity" else _priorities(bm)
        lines = product_queries(product_objective(bm.objective, bm.n_sets, pr), game=game, player=player)
    if "win" in bm.model.label_names:
        lines.append('// label "win": the states shiftsynth finds winning; the query is 1 exactly there')
    return lines


def _priorities(bm) -> tuple[int, ...]:
    return tuple(int(n[3:]) for n in bm.model.label_names if n.startswith("pri"))


def write_model(bm, fmt: str, out: Path, base: str, args) -> list[Path]:
    """Write ``bm.model`` in ``fmt`` under ``out``; returns the files written."""
    from shiftsynth.exporters.drn import write_drn
    from shiftsynth.exporters.explicit import write_explicit
    from shiftsynth.exporters.pgsolver import write_pgsolver
    from shiftsynth.exporters.prism import write_prism
    from shiftsynth.exporters.umb import write_umb

    m = bm.model
    if fmt == "umb":
        return [write_umb(m, out / f"{base}.umb", compress=args.compress)]
    if fmt == "drn":
        labels = args.drn_labels
        if labels == "auto":
            labelled = int(np.count_nonzero(m.initial | (m.state_labels != 0)))
            labels = "all" if labelled <= DRN_LABEL_LINES else "init"
        return [write_drn(m, out / f"{base}.drn", labels=labels)]
    if fmt == "prism":
        return [write_prism(m, out / f"{base}.prism", encoding=args.encoding)]
    if fmt == "explicit":
        return write_explicit(m, out, base=base, flavour=args.flavour)
    if fmt == "pgsolver":
        return [write_pgsolver(m, out / f"{base}.pg")]
    raise UnsupportedError(f"unknown format {fmt!r}")  # pragma: no cover - argparse restricts it


def run(args) -> int:
    what = args.what or default_what(args.format)
    t0 = time.perf_counter()
    out = Path(args.out)
    prep = prepare(args.spec, args)
    spec = prep.spec
    check_combination(args.format, what, spec.inputs.n_adversarial > 0)
    aut = automaton_for(spec, formula=args.formula)
    doc = {"spec": spec.path, "format": args.format, "what": what, "files": []}
    if args.format == "pgsolver" and aut.kind == "generalized-buchi" and aut.n_sets > 1:
        # a parity game has one priority per state: the level-counter Büchi automaton gives it
        from shiftsynth.specs.acceptance import degeneralize

        n_before, aut = aut.n_states, degeneralize(aut)
        doc["degeneralized"] = {"states_before": n_before, "states_after": aut.n_states}
    if args.format == "hoa":
        files = _write_hoa(aut, spec, out)
    else:
        files = _export_model(args, prep, aut, what, out, doc)
    doc["files"] = [str(f) for f in files]
    doc["seconds"] = time.perf_counter() - t0
    if args.json:
        dump_json(doc)
    else:
        _print(doc)
    return 0


def _formula_ast(spec, formula: str | None):
    from shiftsynth.specs import parse_formula

    text = formula if formula is not None else spec.specification.formula
    return parse_formula(text, spec.prop_names)


def _write_hoa(aut, spec, out: Path) -> list[Path]:
    from shiftsynth.exporters._files import write_chunks
    from shiftsynth.exporters.hoa import write_hoa

    files = [out / "automaton.hoa", out / "automaton_shifted.hoa"]
    out.mkdir(parents=True, exist_ok=True)
    write_hoa(aut, files[0])
    write_hoa(shifted_automaton(aut), files[1])
    pairs = ", ".join(f'"{p}" -> "{p}"' for p in aut.prop_names)
    lines = [
        "// on the abstraction model (shiftsynth export --what abstraction); automaton_shifted.hoa skips the",
        "// initial state's labels, which our automaton does not read; Storm needs the absolute path",
        f'Pmax=? [ HOA: {{ "{(out / "automaton_shifted.hoa").resolve()}", {pairs} }} ]',
    ]
    files.append(write_chunks(out / "automaton.props", ["\n".join(lines) + "\n"]))
    return files


def _export_model(args, prep, aut, what, out: Path, doc: dict) -> list[Path]:
    from shiftsynth.cli.abstract import abstract_from
    from shiftsynth.cli.pipeline import prefer_mask
    from shiftsynth.exporters._files import write_chunks

    t = time.perf_counter()
    ab = abstract_from(prep).abstraction
    doc["seconds_abstract"] = time.perf_counter() - t
    solution = None
    if args.winning:
        from shiftsynth.solvers.synthesis import synthesize

        solution = synthesize(ab, aut)
    prefer, _ = prefer_mask(prep.spec)
    t = time.perf_counter()
    bm = build_model(what, ab, aut, valuations=args.format in ("explicit", "pgsolver"), prefer=prefer, solution=solution)
    doc["seconds_model"] = time.perf_counter() - t
    m = bm.model
    doc.update(kind=m.kind, states=m.n_states, choices=m.n_choices, branches=m.n_branches, labels=list(m.label_names))
    t = time.perf_counter()
    out.mkdir(parents=True, exist_ok=True)
    files = write_model(bm, args.format, out, what, args)
    doc["seconds_write"] = time.perf_counter() - t
    props = queries(what, bm, _formula_ast(prep.spec, args.formula), args.format)
    if args.format == "pgsolver":
        props = ["// PGSolver (max-parity; owner 0 = controller = Even): solve with oink -p --zlk " + f"{what}.pg"]
    files.append(write_chunks(out / f"{what}.props", ["\n".join(props) + "\n"]))
    doc["query"] = next((line for line in props if not line.startswith("//")), None)
    return files


def _print(doc: dict) -> None:
    c = Console()
    if "states" in doc:
        c.print(
            f"[bold]shiftsynth export[/bold] {doc['spec']}: {doc['what']} as {doc['format']} "
            f"({doc['kind']}, {doc['states']:,} states, {doc['choices']:,} choices, {doc['branches']:,} branches)"
        )
    else:
        c.print(f"[bold]shiftsynth export[/bold] {doc['spec']}: {doc['what']} as {doc['format']}")
    for f in doc["files"]:
        size = Path(f).stat().st_size
        c.print(f"  {f} ({size / 1e6:.2f} MB)" if size > 10**5 else f"  {f} ({size:,} bytes)")
    if doc.get("degeneralized"):
        d = doc["degeneralized"]
        c.print(f"automaton degeneralized for the parity game: {d['states_before']} -> {d['states_after']} states (Büchi)")
    if doc.get("query"):
        c.print(f"query: {doc['query']}")
    c.print(f"time: {doc['seconds']:.2f} s")
