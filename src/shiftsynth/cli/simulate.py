"""``shiftsynth simulate SPEC --runs R --seed S``: synthesize, refine and simulate; print the metrics.

The pipeline of ``shiftsynth run`` without plots and report: it prints, per
simulated closed loop, the verdict against the precision certified from x0, the
largest empirical moment distance (with its upper confidence bound), mean and
RMS distance, fraction outside, the exact-moment bound (linear systems) and
what happens between samples. ``--out DIR`` writes ``simulation.json`` and the
controller files. Exit codes as ``shiftsynth run``.
"""

from __future__ import annotations

from pathlib import Path

from rich.console import Console

from shiftsynth.cli.closedloop import check_counts, closed_loop, settings
from shiftsynth.cli.pipeline import synthesize_spec
from shiftsynth.cli.run import add_simulation_arguments, outcome, parse_schedule_option
from shiftsynth.cli.rundoc import closed_loop_json
from shiftsynth.cli.runfiles import write_controller, write_json

__all__ = ["register"]


def register(sub, parent) -> None:
    p = sub.add_parser(
        "simulate",
        parents=[parent],
        help="synthesize, refine and simulate the closed loop; print the validation metrics",
        description="Run the pipeline up to the closed-loop simulation and print its metrics against the precision "
        "certified from x0 (no plots, no report).",
    )
    add_simulation_arguments(p)
    p.add_argument("--out", metavar="DIR", default=None, help="write simulation.json, controller.json/csv, strategy.npz to DIR")
    p.add_argument("--json", action="store_true", help="print the closed-loop JSON instead of tables")
    p.set_defaults(func=run)


def run(args) -> int:
    schedules = parse_schedule_option(args.schedule)
    check_counts(args)
    syn = synthesize_spec(args.spec, args, keep_outputs=False, formula=args.formula)
    spec = syn.prep.spec
    cl = None
    if syn.solution.realizable and syn.prep.analysis.data.get("relation"):
        cl = closed_loop(syn, settings(spec, args), extra_schedules=schedules, meter=syn.meter)
    code, line = outcome(syn, cl)
    doc = {"spec": spec.path, "verdict": line, "exit_code": code, "closed_loop": None if cl is None else closed_loop_json(cl, spec)}
    doc["stages"] = syn.meter.to_json()
    if args.out and cl is not None:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        write_controller(out, syn, cl)
        write_json(out / "simulation.json", doc)
    if args.json:
        from shiftsynth.cli.common import dump_json

        dump_json(doc)
    else:
        _print(doc)
    return code


def _f(x) -> str:
    return "-" if x is None else f"{x:.4g}"


def _print(doc: dict) -> None:
    c = Console(soft_wrap=True, markup=False, highlight=False)
    c.print(f"shiftsynth simulate {doc['spec']}")
    cl = doc["closed_loop"]
    if cl is not None:
        g = cl["guarantee"]
        c.print(f"x0 = {[round(v, 6) for v in cl['x0']['state']]} ({cl['x0']['source']})")
        c.print(f"guarantee from x0: eps = {_f(g['epsilon'])}; {g['basis']}")
        for sim in cl["simulations"]:
            c.print(f"{sim['name']} ({sim['runs']:,} runs x {sim['periods']} periods, {sim['method']}): {sim['verdict']}")
            for text in sim["validation_lines"]:
                c.print(f"  {text}")
            for text in sim["comparison_lines"]:
                c.print(f"  against the requested eps (no guarantee): {text}")
            for name, b in sim["between_samples"].items():
                out = b.get("ever_outside")
                c.print(
                    f"  between samples ({name}): {'-' if out is None else f'{100 * out:.1f}%'} of runs leave it at some substep "
                    f"({100 * b['ever_outside_sampled']:.1f}% at sampling instants); largest excursion {_f(b.get('max_between_excursion'))}, "
                    f"noise-free {_f(b.get('noise_free_max_between'))}"
                )
    c.print(doc["verdict"])
