"""``shiftsynth run SPEC``: the whole pipeline, from the spec file to a validated controller and a report.

check -> abstract -> translate -> synthesize -> refine -> simulate -> report.
Writes to ``--out`` (default ``runs/<spec stem>/``): ``report.json`` (everything),
``report.md`` (a summary), ``controller.json`` / ``controller.csv`` (the refined
controller), ``strategy.npz`` and PNG plots (realizations with the safe bounds,
moment distance against eps, the schedule strip).

``manifest.json`` lists the files the run wrote; the next run into the same
directory removes those of them it does not write again (and nothing else).

Exit codes (``docs/run.md``): 0 when the specification is realizable on the
abstraction, the requested eps is certified, a precision is guaranteed from x0
and no simulation of the controller contradicts it (``holds`` or
``inconclusive``, with the confidence stated); 1 a negative answer (not
realizable, the requested eps not certified, nothing guaranteed from x0, a
simulated violation); 2 bad input (also an output directory that cannot be
written, checked before any work); 3 a solver failure. A run whose requested eps
is not certified still refines and validates the precision that is certified.
"""

from __future__ import annotations

from pathlib import Path

from rich.console import Console
from rich.markup import escape
from rich.table import Table

from shiftsynth.cli.common import add_backend_arguments, add_spec_argument, log_solver_details, overrides
from shiftsynth.cli.progress import terminal_progress
from shiftsynth.core.memory import StageMeter
from shiftsynth.errors import SpecError
from shiftsynth.pipeline.closedloop import check_counts, outcome, simulate, simulation_settings
from shiftsynth.pipeline.synthesize import synthesize
from shiftsynth.report.console import print_eps, stages_table
from shiftsynth.report.documents import run_json
from shiftsynth.report.eps import eps_rows
from shiftsynth.report.files import (
    MANIFEST,
    output_dir,
    read_manifest,
    remove_stale,
    write_controller,
    write_json,
    write_manifest,
    write_plots,
    write_text,
)
from shiftsynth.report.run import markdown_report, summary_rows

__all__ = ["add_simulation_arguments", "closed_loop_of", "parse_schedule_option", "register"]


def add_simulation_arguments(p) -> None:
    """Options shared by ``run`` and ``simulate``."""
    add_spec_argument(p)
    add_backend_arguments(p)
    p.add_argument("-f", "--formula", default=None, help="use this formula instead of the spec's")
    p.add_argument("--runs", type=int, default=None, help="Monte Carlo runs (default: [simulation].runs or 10,000)")
    p.add_argument("--seed", type=int, default=None, help="seed of the simulation (default: [simulation].seed or 0)")
    p.add_argument("--periods", type=int, default=None, help="sampling periods simulated (default: prefix + 2 periods, >= 3N)")
    p.add_argument(
        "--schedule",
        action="append",
        default=[],
        metavar="NAME=TEXT",
        help="also simulate a given schedule, e.g. paper='(a a b)^omega' (repeatable)",
    )


def register(sub, parent) -> None:
    p = sub.add_parser(
        "run",
        parents=[parent],
        help="the whole pipeline: check, abstract, synthesize, refine, simulate, report (exit 0 realizable and validated)",
        description="Check the spec, build the abstraction, translate the formula, solve the game, refine the strategy into "
        "a controller, simulate the closed loop and validate it against the precision certified from x0, and write a report.",
    )
    add_simulation_arguments(p)
    p.add_argument("--out", metavar="DIR", default=None, help="output directory (default: runs/<spec stem>/)")
    p.add_argument("--no-plots", action="store_true", help="do not draw the PNG plots")
    p.set_defaults(func=run)


def parse_schedule_option(values) -> list[tuple[str, str]]:
    """``NAME=TEXT`` options as ``(name, text)`` pairs."""
    out = []
    for v in values:
        name, sep, text = v.partition("=")
        if not sep or not name.strip().isidentifier():
            raise SpecError(f"--schedule must be NAME=TEXT with an identifier NAME; got {v!r}")
        out.append((name.strip(), text.strip()))
    return out


def closed_loop_of(args, progress, meter: StageMeter):
    """Synthesize and, when realizable with a certified relation, simulate: ``(syn, closed_loop or None)``."""
    schedules = parse_schedule_option(args.schedule)
    check_counts(runs=args.runs, periods=args.periods, seed=args.seed)
    syn = synthesize(args.spec, formula=args.formula, progress=progress, meter=meter, **overrides(args))
    cl = None
    if syn.realizable and syn.certified.relation is not None:
        progress.stage("refine and simulate")
        settings = simulation_settings(syn.spec, runs=args.runs, seed=args.seed, periods=args.periods)
        cl = simulate(syn, settings, schedules=tuple(schedules), meter=meter, progress=progress)
    return syn, cl


def run(args) -> int:
    out = output_dir(Path(args.out) if args.out else Path("runs") / Path(args.spec).stem)
    previous = read_manifest(out)
    meter = StageMeter()
    with terminal_progress(verbose=args.verbose, stages=True) as progress:
        syn, cl = closed_loop_of(args, progress, meter)
        res = outcome(syn, cl)
        files, note = [], None
        if cl is not None:
            files += write_controller(out, syn, cl)
            if not args.no_plots:
                progress.stage("plots")
                with meter.stage("plots"):
                    plotted, note = write_plots(out, syn, cl)
                files += plotted
        files += ["report.json", "report.md", MANIFEST]
        progress.stage("report")
        with meter.stage("report"):
            doc = run_json(syn, cl, exit_code=res.exit_code, line=res.line, stages=meter.to_json(), files=files)
            if note:
                doc["notes"] = [f"plots skipped: {note}"]
            write_json(out / "report.json", doc)
            write_text(out / "report.md", markdown_report(doc))
        write_manifest(out, files)
        removed = remove_stale(out, previous, files)
    log_solver_details(doc["check"], doc["synthesis"])
    _print(doc, out, note, removed, args.verbose)
    return res.exit_code


def _print(doc: dict, out: Path, note: str | None, removed: list[str], verbose: int) -> None:
    c = Console()
    t = Table(title=escape(f"shiftsynth run {doc['spec']}"), show_lines=True)
    t.add_column("quantity")
    t.add_column("value", overflow="fold")
    for k, v in summary_rows(doc):
        t.add_row(escape(k), escape(v))
    c.print(t)
    chk, syn, cl = doc["check"], doc["synthesis"], doc.get("closed_loop")
    rows = eps_rows(chk, synthesis=syn, guarantee=None if cl is None else cl["guarantee"])
    print_eps(rows, c, check=chk, synthesis=syn, verbose=verbose)
    c.print(stages_table(doc["stages"]))
    if note:
        c.print(escape(f"plots skipped: {note}"))
    if removed:
        c.print(escape(f"removed the previous run's {', '.join(removed)} (listed in {out / MANIFEST})"))
    c.print(escape(f"report: {out / 'report.md'} (all numbers in {out / 'report.json'}); files: {', '.join(doc['files'])}"))
    c.print(escape(doc["verdict"]["line"]), style="bold green" if doc["verdict"]["exit_code"] == 0 else "bold red")
