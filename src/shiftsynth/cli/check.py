"""``shiftsynth check SPEC``: certificate, parameters, and which theorem certifies what."""

from __future__ import annotations

from rich.console import Console

from shiftsynth.abstractor.certificate import certificate_from_given, search_certificate
from shiftsynth.abstractor.parameters import noise_tolerance
from shiftsynth.cli.common import add_spec_argument, dump_json, prepare
from shiftsynth.report.check import analysis_json, print_analysis, verdict

__all__ = ["register"]


def register(sub, parent) -> None:
    p = sub.add_parser(
        "check",
        parents=[parent],
        help="verify or find the certificate and evaluate every bisimulation condition",
        description="Report, for the spec's system, the certified precision of every sound condition "
        "(and what the paper's printed formulas give), the horizon N, sizes and initial-state coverage.",
    )
    add_spec_argument(p)
    p.add_argument("--json", action="store_true", help="print JSON instead of tables")
    p.add_argument(
        "--max-noise",
        action="store_true",
        help="find by bisection the largest diffusion scale g certifying the requested eps at N",
    )
    p.set_defaults(func=run)


def run(args) -> int:
    prep = prepare(args.spec, args)
    a = prep.analysis
    doc = analysis_json(a, prep.spec.path)
    if args.max_noise:
        doc["max_noise"] = _max_noise(prep)
    if args.json:
        dump_json(doc)
    else:
        console = Console()
        print_analysis(a, prep.spec.path, console)
        if args.max_noise:
            m = doc["max_noise"]
            console.print(
                f"noise tolerance ({m['relation']} at N = {m['N']}, eps = {m['epsilon']:g}): "
                f"largest scale g = {m['g']:.4g} (bracket [{m['g']:.5g}, {m['g_upper']:.5g}]); "
                f"largest round value {m['round']:g} certifies eps = {m['epsilon_at_round']:.4g}"
            )
    ok, _ = verdict(a)
    return 0 if ok else 1


def _max_noise(prep) -> dict:
    from shiftsynth.errors import UnsupportedError

    spec, a = prep.spec, prep.analysis
    if spec.system.diffusion.kind == "none":
        raise UnsupportedError("--max-noise needs a diffusion term to scale ([system.diffusion] kind is 'none')")
    eps = spec.abstraction.epsilon
    if eps is None:
        raise UnsupportedError("--max-noise needs [abstraction].epsilon")
    relation = a.in_use or ("exact_moment" if spec.system.is_linear else "theorem1")
    if relation.startswith("corollary"):
        relation = "exact_moment" if spec.system.is_linear else "theorem1"
    c = spec.certificate
    tau, dom = spec.abstraction.tau, spec.abstraction.domain

    def certify(system):
        if c.P is not None:
            return certificate_from_given(c.P, system, spec.inputs, tau, kappa=c.kappa, domain=dom)
        return search_certificate(system, spec.inputs, tau, domain=dom, kappa=c.kappa)

    res = noise_tolerance(spec.system, spec.inputs, spec.abstraction, certify, relation, a.N, eps)
    res.update(relation=relation, N=a.N, epsilon=eps)
    return res
