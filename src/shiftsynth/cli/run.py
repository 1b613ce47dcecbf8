"""``shiftsynth run SPEC``: the whole pipeline, from the spec file to a validated controller and a report.

check -> abstract -> translate -> synthesize -> refine -> simulate -> report.
Writes to ``--out`` (default ``runs/<spec stem>/``): ``report.json`` (everything),
``report.md`` (a summary), ``controller.json`` / ``controller.csv`` (the refined
controller), ``strategy.npz`` and PNG plots (realizations with the safe bounds,
moment distance against eps, the schedule strip).

Exit codes: 0 when the specification is realizable on the abstraction, a sound
relation gives a precision from x0, and no simulation of the controller
contradicts it (verdict ``holds`` or ``inconclusive``); 1 otherwise (not
realizable, no guarantee, or a simulated violation); 2 bad input. Whether the
*requested* eps is certified is reported (and is ``shiftsynth check``'s exit code):
a run of a spec whose requested eps is not certified still refines and
validates the precision that is certified.
"""

from __future__ import annotations

from pathlib import Path

from rich.console import Console
from rich.markup import escape
from rich.table import Table

from shiftsynth.cli.closedloop import check_counts, closed_loop, settings
from shiftsynth.cli.common import add_spec_argument
from shiftsynth.cli.pipeline import synthesize_spec
from shiftsynth.cli.progress import stage_status
from shiftsynth.cli.rundoc import run_json
from shiftsynth.cli.runfiles import write_controller, write_json, write_plots, write_text
from shiftsynth.errors import SpecError
from shiftsynth.report.run import markdown_report, summary_rows

__all__ = ["add_simulation_arguments", "outcome", "parse_schedule_option", "register"]


def add_simulation_arguments(p) -> None:
    """Options shared by ``run`` and ``simulate``."""
    add_spec_argument(p)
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


def outcome(syn, cl) -> tuple[int, str]:
    """Exit code and verdict line (see the module notes)."""
    sol, chk = syn.solution, syn.prep.analysis
    eps_req = syn.prep.spec.abstraction.epsilon
    if not sol.realizable:
        return 1, "NOT realizable: no abstract state wins the game of the formula"
    if cl is None or cl.guarantee.epsilon is None:
        why = "no sound relation is certified" if cl is None else cl.guarantee.basis
        return 1, f"realizable on the abstraction, but there is no guarantee for the concrete system ({why})"
    g = cl.guarantee
    req = ""
    if eps_req is not None and not g.certified:
        req = f"; the requested eps = {eps_req:g} is NOT certified (certified: {chk.epsilon:.4g})"
    elif eps_req is not None and g.epsilon > eps_req * (1 + 1e-12):
        req = f"; the requested eps = {eps_req:g} is certified, but x0 is not covered at it"
    line = f"realizable; guarantee from x0: eps = {g.epsilon:.4g}{req}; simulation: {cl.verdict}"
    if cl.verdict == "violated":
        return 1, line + " (a simulation contradicts the guarantee)"
    return 0, line


def run(args) -> int:
    schedules = parse_schedule_option(args.schedule)
    check_counts(args)
    with stage_status() as tell:
        syn = synthesize_spec(args.spec, args, keep_outputs=False, formula=args.formula, on_stage=tell)
        spec, meter = syn.prep.spec, syn.meter
        cl = None
        if syn.solution.realizable and syn.prep.analysis.data.get("relation"):
            tell("refine and simulate")
            cl = closed_loop(syn, settings(spec, args), extra_schedules=schedules, meter=meter)
        code, line = outcome(syn, cl)
        out = Path(args.out) if args.out else Path("runs") / Path(spec.path).stem
        out.mkdir(parents=True, exist_ok=True)
        files, note = [], None
        if cl is not None:
            files += write_controller(out, syn, cl)
            if not args.no_plots:
                tell("plots")
                with meter.stage("plots"):
                    plotted, note = write_plots(out, syn, cl)
                files += plotted
    files += ["report.json", "report.md"]
    with meter.stage("report"):
        doc = run_json(syn, cl, exit_code=code, line=line, meter=meter, files=files)
        if note:
            doc["notes"] = [f"plots skipped: {note}"]
        write_json(out / "report.json", doc)
        write_text(out / "report.md", markdown_report(doc))
    _print(doc, out, note)
    return code


def _print(doc: dict, out: Path, note: str | None) -> None:
    c = Console()
    t = Table(title=escape(f"shiftsynth run {doc['spec']}"), show_lines=True)
    t.add_column("quantity")
    t.add_column("value", overflow="fold")
    for k, v in summary_rows(doc):
        t.add_row(escape(k), escape(v))
    c.print(t)
    s = Table(title="stages")
    s.add_column("stage")
    s.add_column("seconds", justify="right")
    s.add_column("peak memory", justify="right")
    for name, st in doc["stages"].items():
        peak = st.get("peak_bytes")
        s.add_row(escape(name), f"{st['seconds']:.3f}", "-" if peak is None else f"{peak / 2**20:.0f} MB")
    c.print(s)
    if note:
        c.print(escape(f"plots skipped: {note}"))
    c.print(escape(f"report: {out / 'report.md'} (all numbers in {out / 'report.json'}); files: {', '.join(doc['files'])}"))
