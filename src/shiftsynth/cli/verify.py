"""``shiftsynth verify SPEC --with storm``: recompute the winning region with Storm, state by state.

See :mod:`shiftsynth.pipeline.verify` for the checks.
"""

from __future__ import annotations

from rich.console import Console

from shiftsynth.cli.common import add_backend_arguments, add_spec_argument, overrides
from shiftsynth.cli.progress import terminal_progress
from shiftsynth.pipeline.storm import stormpy_module
from shiftsynth.pipeline.verify import parse_formats, verify
from shiftsynth.report.files import output_dir
from shiftsynth.report.tojson import dump_json

__all__ = ["register"]


def register(sub, parent) -> None:
    p = sub.add_parser(
        "verify",
        parents=[parent],
        help="recompute the winning region with Storm and compare it state by state (exit 0 agree, 1 not)",
        description="Export the product and the abstraction, load them in stormpy, model-check the acceptance "
        "condition and the spec formula, and compare with shiftsynth's winning region state by state.",
    )
    add_spec_argument(p)
    add_backend_arguments(p)
    p.add_argument("--with", dest="checker", choices=("storm",), default="storm", help="the third-party checker")
    p.add_argument("--format", default="umb", help="model format(s) to go through: umb, drn, prism, explicit, or all")
    p.add_argument("-f", "--formula", default=None, help="use this formula instead of the spec's")
    p.add_argument("--keep", metavar="DIR", default=None, help="keep the exported files in DIR")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=run)


def run(args) -> int:
    stormpy_module()  # fail early (exit 2) when stormpy is missing
    formats = parse_formats(args.format)
    keep = output_dir(args.keep, option="--keep") if args.keep else None
    with terminal_progress(verbose=args.verbose) as progress:
        res = verify(args.spec, formats=formats, formula=args.formula, keep=keep, progress=progress, **overrides(args))
    doc = {"spec": res.synthesized.spec.path, "checker": "storm", "agree": res.agree, "checks": list(res.checks), "seconds": res.seconds}
    if args.json:
        dump_json(doc)
    else:
        _print(doc)
    return 0 if res.agree else 1


def _print(doc: dict) -> None:
    c = Console()
    c.print(f"[bold]shiftsynth verify[/bold] {doc['spec']} with Storm: {'AGREE' if doc['agree'] else 'DISAGREE'}")
    for r in doc["checks"]:
        if "skipped" in r:
            c.print(f"  {r['check']} ({r['format']}): skipped, {r['skipped']}")
            continue
        if "error" in r:
            c.print(f"  {r['check']} ({r['format']}): NOT CHECKED, {r['error']}")
            continue
        word = "agree" if r["agree"] else "DISAGREE"
        secs = ", ".join(f"{k} {v:.2f} s" for k, v in r["seconds"].items())
        rel = {"equal": "", "subset": " (ours within Storm's)", "superset": " (Storm's within ours)"}.get(r.get("relation", ""), "")
        count = f"{r['states']:,} states" + (f", winning {r['winning_ours']:,} / Storm {r['winning_storm']:,}" if "winning_ours" in r else "")
        c.print(f"  {r['check']} ({r['format']}): {word}{rel}; {count}; {secs}")
        if r.get("query"):
            c.print(f"    query: {r['query']}")
        if r.get("note"):
            c.print(f"    {r['note']}")
        for ex in r.get("examples", []):
            c.print(f"    first disagreement: {ex}")
