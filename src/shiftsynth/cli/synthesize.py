"""``shiftsynth synthesize SPEC``: solve the game of the spec's formula on the abstraction."""

from __future__ import annotations

from rich.console import Console
from rich.markup import escape

from shiftsynth.cli.common import add_backend_arguments, add_spec_argument, log_solver_details, overrides
from shiftsynth.cli.progress import terminal_progress
from shiftsynth.pipeline.synthesize import synthesize
from shiftsynth.report.check import analysis_json
from shiftsynth.report.console import print_eps, stages_table
from shiftsynth.report.documents import solution_json
from shiftsynth.report.eps import eps_rows, initial_sentence
from shiftsynth.report.files import output_dir, write_synthesis
from shiftsynth.report.tojson import dump_json

__all__ = ["register"]


def register(sub, parent) -> None:
    p = sub.add_parser(
        "synthesize",
        parents=[parent],
        help="solve the game of the spec's formula on the abstraction (exit 0 realizable, 1 not)",
        description="Build the product of the abstraction with the formula's automaton, solve it, choose the "
        "initial abstract state for [initial], extract the strategy and schedule, optimise the preferred input.",
    )
    add_spec_argument(p)
    add_backend_arguments(p)
    p.add_argument("-f", "--formula", default=None, help="use this formula instead of the spec's")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.add_argument("--out", metavar="DIR", default=None, help="write strategy.npz, solution.json, schedule.csv to DIR")
    p.set_defaults(func=run)


def run(args) -> int:
    out = output_dir(args.out) if args.out else None
    with terminal_progress(verbose=args.verbose) as progress:
        syn = synthesize(args.spec, formula=args.formula, progress=progress, **overrides(args))
    doc = solution_json(syn)
    log_solver_details(analysis_json(syn.certified.analysis, syn.spec.path), doc)
    if out is not None:
        write_synthesis(out, syn, doc)
    if args.json:
        dump_json(doc)
    else:
        _print(doc, analysis_json(syn.certified.analysis, syn.spec.path), args.verbose)
    return 0 if syn.realizable else 1


def _print(doc: dict, check: dict, verbose: int) -> None:
    c = Console()
    word = "REALIZABLE" if doc["realizable"] else "NOT realizable"
    c.print(f"[bold]shiftsynth synthesize[/bold] {escape(doc['spec'])}: {word}")
    if doc.get("reason"):
        c.print(f"reason: {escape(str(doc['reason']))}")
    c.print(f"formula ({'the spec' if doc.get('formula_source') == 'spec' else '-f'}): {escape(str(doc['formula']))}")
    aut = doc["automaton"]
    c.print(f"automaton: {aut['kind']}, {aut['n_states']} states ({doc['automaton_states_kept']} reachable), acceptance {aut['acceptance']}")
    c.print(
        f"arena: {doc['arena_states']:,} product states (implicit); winning {doc['winning_states']:,}; "
        f"abstract states winning from the initial automaton state: {doc['initial_winning_states']:,} of {doc['abstract_states']:,}"
    )
    c.print(f"initial state: {escape(initial_sentence(doc['initial'], check.get('relation')))}")
    if "schedule" in doc:
        s = doc["schedule"]
        c.print(f"schedule from abstract state {s['initial_state']}: {escape(s['text'])}")
        c.print(f"  the automaton accepts the schedule's label word: {'yes' if s['automaton_accepts'] else 'NO'}")
    if "preference" in doc:
        p = doc["preference"]
        ach = "-" if p["achieved"] is None else f"{p['achieved']:.4g}"
        c.print(f"preferred input {p['proposition']!r}: long-run frequency {ach}, upper bound {p['upper_bound']:.4g}; {escape(p['explanation'])}")
    print_eps(eps_rows(check, synthesis=doc), c, check=check, synthesis=doc, verbose=verbose)
    c.print(stages_table(doc["stages"]))
