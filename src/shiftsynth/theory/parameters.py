"""The parameter engine: which N certifies which precision, by which condition.

:func:`analyse` evaluates, for one system, every bisimulation condition of the
paper (Theorems 1-4, Corollaries 1-2) in its sound form and as printed, plus
the exact-moment condition of docs/theory.md for linear systems (for both the
noise-free-output and the probabilistic-output abstraction), and picks the
condition that defines the relation used downstream.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable

import numpy as np

from shiftsynth.core.analysis import Analysis
from shiftsynth.core.memory import format_count
from shiftsynth.core.spec import AbstractionParams, Inputs, System
from shiftsynth.errors import CapacityError
from shiftsynth.theory.certificate import Certificate
from shiftsynth.theory.conditions import BUILDERS, NOISE_FREE, PROBABILISTIC, exact_eps, exact_floor, not_evaluated
from shiftsynth.theory.context import DEFAULT_BUDGET, Context, resolve_source
from shiftsynth.theory.lower import worst_case_lower
from shiftsynth.theory.spectrum import spectrum
from shiftsynth.theory.summary import relation_in_use, summary_data

__all__ = ["DEFAULT_BUDGET", "analyse", "certified_epsilon", "noise_tolerance", "resolve_source", "target_epsilon"]

logger = logging.getLogger(__name__)


def _choose(theorems: dict, params: AbstractionParams, noisy: bool, eps_req) -> str | None:
    family = PROBABILISTIC if params.outputs == "probabilistic" else NOISE_FREE
    names = [n for n in family if n in theorems]
    if noisy:
        names = [n for n in names if not n.startswith("corollary")]
    if params.relation != "auto":
        want = params.relation.replace("-", "_")
        if params.outputs == "probabilistic" and want == "exact_moment":
            want = "exact_moment_q"
        return want if want in theorems else None
    cands = [n for n in names if theorems[n].sound.epsilon is not None]
    if not cands:
        return None
    if eps_req is not None:
        ok = [n for n in cands if theorems[n].sound.epsilon <= target_epsilon(n, eps_req, params)]
        if ok:
            cands = ok
    return min(cands, key=lambda n: theorems[n].sound.epsilon)


def analyse(
    system: System,
    inputs: Inputs,
    params: AbstractionParams,
    cert: Certificate,
    *,
    initial: np.ndarray | None = None,
    budget: int = DEFAULT_BUDGET,
    objective: str = "rate",
) -> Analysis:
    """Evaluate every condition and pick the relation in use.

    Parameters
    ----------
    system : System
    inputs : Inputs
    params : AbstractionParams
    cert : Certificate
    initial : ndarray, shape (n,), optional
        Concrete initial state, for coverage.
    budget : int
        Largest number of abstract states a pass over outputs may visit.
    objective : {"rate", "eps"}
        ``"eps"`` refines the exact-moment weight P by a local search.

    Returns
    -------
    Analysis
    """
    cands = _moment_candidates(system, inputs, params, cert) if system.is_linear and cert.origin not in ("given", "none") else []
    ctx = Context(system, inputs, params, cert, initial, budget, cands, refine=objective == "eps")
    eps_req = params.epsilon
    N0 = params.N
    if N0 is None:
        # no horizon given: find the smallest N of the best sound condition first
        N0 = _horizon_for(ctx, eps_req)
    if not ctx.affordable(N0) and ctx.linear:
        raise CapacityError(
            f"N = {N0} gives {inputs.n_letters}^{N0} = {format_count(inputs.n_letters**N0)} abstract states, more than the "
            f"{format_count(budget)} that one pass over the outputs may visit; choose a smaller N, or raise --max-states"
        )
    theorems = {}
    for name, build in BUILDERS.items():
        if cert.verified or name == "tube":
            res = build(ctx, N0, target_epsilon(name, eps_req, params))
        else:  # no certificate verified: only the tube, which needs none
            res = not_evaluated(name, "no certificate verified (see the certificate's note)")
        theorems[res.name] = res
    in_use = _choose(theorems, params, ctx.noisy, eps_req)
    data = summary_data(ctx, N0, theorems, in_use)
    lower = (
        worst_case_lower(ctx, N0)
        if params.outputs == "noise-free"
        else {"epsilon_lower": None, "method": "none", "reason": "not computed for probabilistic outputs"}
    )
    data["lower_bound"] = lower
    relation = relation_in_use(ctx, theorems, in_use, lower)
    ctx.release()
    return Analysis(N0, eps_req, theorems, in_use, data, relation, tuple(cert.notes))


def _moment_candidates(system, inputs, params, cert) -> list:
    """Further weights for the exact-moment relation (any P with ``a < 1`` is sound; the choice only sharpens eps).

    An LMI certificate brings minimal-condition LMI solutions at fractions of its rate; otherwise
    the identity and the members of the shifted Lyapunov family of the drift matrix (one drift
    matrix, n <= 200: one Schur factorisation, O(n^3) each) or the mode solutions (switched systems).
    """
    from shiftsynth.errors import CertificateError
    from shiftsynth.theory.certificate import search_certificate

    if cert.origin == "lmi":
        out = []
        for f in (0.25, 0.5, 0.75):
            try:
                c = search_certificate(system, inputs, params.tau, domain=params.domain, kappa=f * cert.kappa_max, iterations=0)
            except CertificateError:
                continue
            out.append((f"LMI solution of minimal condition at rate {f:g} kappa_max", c.P))
        return out
    return _lyapunov_candidates(system, inputs, params)


def _lyapunov_candidates(system, inputs, params) -> list:
    from shiftsynth.dynamics.jacobians import drift_matrices
    from shiftsynth.theory.lyapunov import NoiseOperator, NotCertifiable, rate_scan, solve_generalised_lyapunov

    mats = drift_matrices(system, inputs, params.domain)
    G = list(system.diffusion.G) if system.diffusion.kind == "multiplicative" else None
    noise = NoiseOperator.of(G, system.n)
    discrete = system.time == "discrete"
    out: list = [("identity", np.eye(system.n))]
    try:
        if len(mats) == 1 and system.n <= 200:
            scan = rate_scan(mats[0].J, noise, discrete=discrete, tau=params.tau, points=12, cond_max=1e10)
            out += [(f"Lyapunov equation, shift {p:.4g}", P) for _, _, p, P in scan]
        elif len(mats) > 1:
            for m in mats:
                out.append((f"Lyapunov solution of {m.label}", solve_generalised_lyapunov(m.J, noise, discrete=discrete).P))
    except NotCertifiable:
        pass
    return [(name, P) for name, P in out if np.all(np.isfinite(P)) and spectrum(P)[0] > 0]


def target_epsilon(name: str, eps_req: float | None, params: AbstractionParams) -> float | None:
    """Precision a condition must certify: ``eps`` for Sbar_q, ``eps - delta`` for S_q (labels use delta)."""
    if eps_req is None or name not in PROBABILISTIC or params.outputs != "probabilistic" or params.delta is None:
        return eps_req
    return eps_req - params.delta


def _horizon_for(ctx: Context, eps_req) -> int:
    """Smallest N certifying eps_req by the cheapest applicable sound condition (exact moments first)."""
    if eps_req is None:
        raise ValueError("give [abstraction].N or [abstraction].epsilon")
    candidates = []
    if ctx.linear and ctx.params.outputs == "noise-free" and ctx.cert.verified:
        a = ctx.moment_prep().a
        if a < 1:
            floor = exact_floor(ctx, a)
            if floor <= eps_req:
                n = 1
                while n <= ctx.params.max_N and ctx.affordable(n):
                    if exact_eps(ctx, n) <= eps_req:
                        candidates.append(n)
                        break
                    n += 1
    if ctx.linear and ctx.params.outputs == "noise-free":
        candidates += _tube_horizon(ctx, eps_req)
    if not candidates and ctx.cert.verified:
        family = PROBABILISTIC if ctx.params.outputs == "probabilistic" else NOISE_FREE
        for name in family:
            if name in ("exact_moment", "tube") or (ctx.noisy and name.startswith("corollary")):
                continue
            res = BUILDERS[name](ctx, 1, target_epsilon(name, eps_req, ctx.params))
            if res.sound.N is not None:
                candidates.append(res.sound.N)
    return min(candidates) if candidates else min(ctx.params.max_N, _largest_affordable(ctx))


def _tube_horizon(ctx: Context, eps_req: float) -> list[int]:
    """The smallest N at which the exact tube certifies ``eps_req`` (empty when it does not apply or none does)."""
    from shiftsynth.theory.tube_condition import tube_engine

    eng = tube_engine(ctx)
    if not eng.applicable:
        return []
    try:
        n = eng.smallest_N(eps_req, _largest_affordable(ctx))
    except ValueError:  # Ad does not contract in the infinity norm within 2^40 steps
        return []
    return [] if n is None else [n]


def _largest_affordable(ctx: Context) -> int:
    n = 1
    while ctx.L ** (n + 1) <= ctx.budget and n < ctx.params.max_N:
        n += 1
    return n


def certified_epsilon(
    system: System, inputs: Inputs, params: AbstractionParams, cert: Certificate, relation: str, N: int, *, budget: int = DEFAULT_BUDGET
) -> float:
    """Sound precision of one named condition at horizon N (``inf`` if it cannot hold)."""
    ctx = Context(system, inputs, params, cert, None, budget)
    res = BUILDERS[relation](ctx, N, None)
    eps = res.sound.epsilon
    return math.inf if eps is None else eps


def noise_tolerance(
    system: System,
    inputs: Inputs,
    params: AbstractionParams,
    certify: Callable[[System], Certificate],
    relation: str,
    N: int,
    eps: float,
    *,
    rel_tol: float = 1e-3,
) -> dict:
    """Largest scale g of the diffusion for which ``relation`` certifies ``eps`` at horizon N.

    Parameters
    ----------
    system, inputs, params
        The spec's data; ``system.diffusion`` is scaled by g.
    certify : callable
        ``certify(system) -> Certificate`` (re-verifies P: multiplicative noise enters the LMI).
    relation : str
        Condition name (see :data:`shiftsynth.theory.conditions.BUILDERS`).
    N : int
    eps : float
    rel_tol : float
        Relative width of the final bracket.

    Returns
    -------
    dict
        ``g`` (bracket lower end, certified), ``g_upper`` (not certified),
        ``round`` (largest value with two significant digits not above g) and
        ``epsilon_at_round``, plus the number of evaluations.
    """
    if system.diffusion.kind == "none":
        raise ValueError("the system has no diffusion to scale")

    def eps_at(g: float) -> float:
        sysg = system.with_diffusion(system.diffusion.scaled(g))
        try:
            cert = certify(sysg)
        except Exception as err:  # an uncertifiable noise level is simply "not certified"
            logger.info("g = %g: no certificate (%s)", g, err)
            return math.inf
        return certified_epsilon(sysg, inputs, params, cert, relation, N)

    evals = 0
    lo, hi = 0.0, 1.0
    e_hi = eps_at(hi)
    evals += 1
    while e_hi <= eps and hi < 1e6:
        lo, hi = hi, hi * 2
        e_hi = eps_at(hi)
        evals += 1
    if eps_at(0.0) > eps:
        return {
            "g": 0.0,
            "g_upper": 0.0,
            "round": 0.0,
            "epsilon_at_round": math.inf,
            "evaluations": evals + 1,
            "reason": "not certifiable even without noise at this N",
        }
    while hi - lo > rel_tol * max(hi, 1e-12):
        mid = 0.5 * (lo + hi)
        evals += 1
        if eps_at(mid) <= eps:
            lo = mid
        else:
            hi = mid
    rounded = 0.0
    if lo > 0:
        e10 = 10 ** (math.floor(math.log10(lo)) - 1)
        rounded = math.floor(lo / e10) * e10
    return {
        "g": lo,
        "g_upper": hi,
        "round": rounded,
        "epsilon_at_round": eps_at(rounded) if rounded > 0 else eps_at(0.0),
        "evaluations": evals + 1,
    }
