"""The bisimulation conditions, each evaluated sound and as printed on a :class:`Context`."""

from __future__ import annotations

import math

import numpy as np

from shiftsynth.core.analysis import Reading, TheoremResult
from shiftsynth.core.spec import LinearDrift
from shiftsynth.theory import as_printed as printed
from shiftsynth.theory.comparison import box_quadratic_max
from shiftsynth.theory.context import Context
from shiftsynth.theory.formulas import eps_beta_route, eps_lyapunov_route, eps_lyapunov_route_v1, smallest_N
from shiftsynth.theory.probabilistic import homogeneous_second_moment, source_moments
from shiftsynth.theory.spectrum import spectrum
from shiftsynth.theory.tube_condition import tube_result

__all__ = ["BUILDERS", "NOISE_FREE", "PROBABILISTIC", "TEXT", "exact_eps", "exact_floor", "not_evaluated"]


#: title and relation (in words) of each condition that needs a verified certificate
TEXT = {
    "exact_moment": (
        "exact-moment condition (linear systems)",
        "E[(x - Hbar(x_q))^T P (x - Hbar(x_q))] <= c*  (exact second moments, docs/theory.md)",
    ),
    "theorem1": (
        "Theorem 1 (Lyapunov function, noise-free outputs)",
        "E[V(x, Hbar(x_q))] <= alpha_low(eps^2)",
    ),
    "theorem2": (
        "Theorem 2 (KL function beta, noise-free outputs)",
        "(E||x - Hbar(x_q)||^2)^(1/2) <= eps",
    ),
    "theorem3": (
        "Theorem 3 (Lyapunov function, probabilistic outputs)",
        "E[V(x, H_q(x_q))] <= alpha_low(eps^2)",
    ),
    "theorem4": (
        "Theorem 4 (KL function beta, probabilistic outputs)",
        "(E||x - H_q(x_q)||^2)^(1/2) <= eps",
    ),
    "exact_moment_q": (
        "exact-moment condition, probabilistic outputs (linear systems)",
        "E[(x - H_q(x_q))^T P (x - H_q(x_q))] <= c*  (exact second moments, probabilistic outputs)",
    ),
    "corollary1": (
        "Corollary 1 (noise-free system, Lyapunov function)",
        "V(x, Hbar(x_q)) <= lambda_min eps^2  (noise-free system)",
    ),
    "corollary2": (
        "Corollary 2 (noise-free system, KL function beta)",
        "||x - Hbar(x_q)|| <= eps  (noise-free system)",
    ),
}


def _exact_moment_result(ctx: Context, N: int, eps_req) -> TheoremResult:
    title, rel = TEXT["exact_moment"]
    if not ctx.linear:
        r = Reading(False, None, None, reason="needs linear (or affine, switched) drift with linear or additive diffusion")
        return TheoremResult("exact_moment", title, "noise-free", rel, r)
    a = ctx.moment_prep().a
    if a >= 1:
        r = Reading(
            False,
            None,
            None,
            reason=f"a = lambda_max(P^-1 (Ad^T P Ad + Q)) = {a:.6g} >= 1: the second moment is not contracted by this P",
        )
        return TheoremResult("exact_moment", title, "noise-free", rel, r, ())
    floor = exact_floor(ctx, a)
    em = ctx.exact(N)
    eps = em.epsilon if em is not None else None
    terms = {"a": a, "N": N}
    if em is not None:
        terms.update(b=em.b, k=em.k, c_star=em.c_star, worst_state=em.worst_state, worst_letter=em.worst_letter)
        best_N, best_eps = _best_horizon(ctx, N, em.epsilon)
        terms.update(best_N=best_N, best_epsilon=best_eps)
    Nmin = None
    if eps_req is not None and (floor is None or floor <= eps_req):
        Nmin = smallest_N(lambda n: exact_eps(ctx, n), eps_req, ctx.params.max_N)
    reason = ""
    if em is None:
        reason = f"not evaluated at N = {N}: {ctx.L}^{N} states exceed the budget of {ctx.budget} for a pass over outputs"
    if eps_req is not None and floor is not None and floor > eps_req:
        reason = (
            f"eps = {eps_req:g} is not certifiable by any N: the noise alone forces eps >= {floor:.4g} "
            f"(k >= E[w^T P w] at the constant-input states, c* >= k / (1 - a))"
        )
    applicable = eps is not None and (eps_req is None or Nmin is not None)
    return TheoremResult("exact_moment", title, "noise-free", rel, Reading(applicable, Nmin, eps, floor, reason, terms))


def _best_horizon(ctx: Context, N: int, eps_N: float) -> tuple[int, float]:
    """The smallest n <= N of least exact-moment eps (the condition need not be monotone in N).

    From N down, each sweep stops once it exceeds the best eps so far (those horizons cannot win);
    going down with ``<=`` keeps the smallest of equal horizons, as ``min`` over 1..N would.
    """
    best_N, best = N, eps_N
    for n in range(N - 1, 0, -1):
        em = ctx.exact(n, stop_above=best)
        if em is not None and em.complete and em.epsilon <= best:
            best_N, best = n, em.epsilon
    return best_N, best


def exact_eps(ctx: Context, N: int) -> float:
    em = ctx.exact(N)
    return math.inf if em is None else em.epsilon


def exact_floor(ctx: Context, a: float) -> float | None:
    """Rigorous lower bound on the exact-moment eps over all N."""
    if not ctx.noisy:
        return 0.0
    wn = ctx.moment_prep().wn
    best = math.inf
    for N in range(1, ctx.params.max_N + 1):
        H = np.array(ctx.constant_outputs(N))  # (L, n): all constant-input states at once
        lb = max(float(wn.from_point(H, l).max()) for l in range(ctx.L))
        best = min(best, lb)
    return math.sqrt(best / ((1 - a) * ctx.moment_prep().lmin))


def _theorem1(ctx: Context, N: int, eps_req) -> TheoremResult:
    title, rel = TEXT["theorem1"]
    kf, tau = ctx.kf, ctx.params.tau
    e1 = 1 - math.exp(-kf.kappa * tau)
    rho = kf.rho_step(ctx.mu, tau)
    printed_readings = printed.theorem1(ctx, N, eps_req)
    if kf.L_D is None:
        r = Reading(False, None, None, reason="needs [abstraction].domain D: hat_gamma of a quadratic V exists only on a compact set")
        return TheoremResult("theorem1", title, "noise-free", rel, r, printed_readings)

    def eps_at(n, h=None):
        h = ctx.h1(n) if h is None else h
        if h is None:
            return math.inf
        return eps_lyapunov_route(lmin=kf.lmin, e1=e1, rho_step=rho, L=kf.L_D, mismatch=math.sqrt(h) + ctx.eta(n))

    eps = eps_at(N)
    floor = min(
        eps_lyapunov_route(lmin=kf.lmin, e1=e1, rho_step=rho, L=kf.L_D, mismatch=math.sqrt(ctx.h1_lower(n))) for n in range(1, ctx.params.max_N + 1)
    )
    terms = {"lmin": kf.lmin, "kappa": kf.kappa, "e1": e1, "rho_step": rho, "L_D": kf.L_D, "eta": ctx.eta(N), "h": ctx.h1(N)}
    reason = "hat_gamma holds on D only; stochastic states can leave D, so the bound is conditional on staying in D"
    Nmin = None
    if eps_req is not None:
        if floor > eps_req:
            reason = f"eps = {eps_req:g} is not certifiable by any N: the one-period noise term alone forces eps >= {floor:.4g}"
        else:
            Nmin = smallest_N(eps_at, eps_req, ctx.params.max_N)
    applicable = math.isfinite(eps) and (eps_req is None or Nmin is not None)
    return TheoremResult("theorem1", title, "noise-free", rel, Reading(applicable, Nmin, _finite(eps), floor, reason, terms), printed_readings)


def _theorem2(ctx: Context, N: int, eps_req) -> TheoremResult:
    title, rel = TEXT["theorem2"]
    kf, tau = ctx.kf, ctx.params.tau
    b = kf.c_up / kf.lmin * math.exp(-kf.kappa * tau)
    gamma = ctx.kf_slack.gamma(ctx.mu)
    printed_readings = printed.theorem2(ctx, N, eps_req)
    terms = {"beta(eps^2,tau)/eps^2": b, "gamma(mu)": gamma}
    if b >= 1:
        e = eps_req if eps_req is not None else 1.0
        reason = f"(beta(eps^2, tau))^(1/2) = {math.sqrt(b) * e:.4g} > eps = {e:g} for every eps: beta(r, tau) = {b:.4g} r"
        return TheoremResult("theorem2", title, "noise-free", rel, Reading(False, None, None, None, reason, terms), printed_readings)

    def eps_at(n):
        h = ctx.h1(n)
        return math.inf if h is None else eps_beta_route(b=b, gamma=gamma, mismatch=math.sqrt(h) + ctx.eta(n))

    eps = eps_at(N)
    floor = min(eps_beta_route(b=b, gamma=gamma, mismatch=math.sqrt(ctx.h1_lower(n))) for n in range(1, ctx.params.max_N + 1))
    Nmin = None if eps_req is None or floor > eps_req else smallest_N(eps_at, eps_req, ctx.params.max_N)
    reason = "" if eps_req is None or floor <= eps_req else f"eps = {eps_req:g} is not certifiable by any N: floor {floor:.4g}"
    terms.update(eta=ctx.eta(N), h=ctx.h1(N))
    applicable = math.isfinite(eps) and (eps_req is None or Nmin is not None)
    return TheoremResult("theorem2", title, "noise-free", rel, Reading(applicable, Nmin, _finite(eps), floor, reason, terms), printed_readings)


def _eta_hat(ctx: Context, N: int, P=None) -> tuple[float, float]:
    """``(eta_hat, eta_hat_P)``: first-moment and P-norm second-moment mismatch of S_q (sound)."""
    kf = ctx.kf
    if ctx.linear:
        S0 = source_moments(ctx)
        EP, E2 = homogeneous_second_moment(ctx, S0, N, ctx.P if P is None else P)
        return math.sqrt(E2), math.sqrt(EP)
    # Lemma 4 with E V(xi_{x_s u}(tau), x_s) bounded by the noise-free jump plus the Lemma 3 term
    EV = ctx.V_jump + kf.lmin * ctx.h1_lemma3(float(np.abs(ctx.x_s).max()))
    val = math.sqrt(math.exp(-ctx.cert.kappa_max * N * ctx.params.tau) * EV / kf.lmin)
    return val, math.sqrt(kf.lmin) * val * math.sqrt(kf.c_up / kf.lmin)


def _theorem3(ctx: Context, N: int, eps_req) -> TheoremResult:
    title, rel = TEXT["theorem3"]
    kf, tau = ctx.kf, ctx.params.tau
    e1 = 1 - math.exp(-kf.kappa * tau)
    rho = kf.rho_step(ctx.mu, tau)
    printed_readings = printed.theorem3(ctx, N, eps_req)
    if kf.L_D is None:
        r = Reading(False, None, None, reason="needs [abstraction].domain D (hat_gamma)")
        return TheoremResult("theorem3", title, "probabilistic", rel, r, printed_readings)

    def eps_at(n):
        return eps_lyapunov_route(lmin=kf.lmin, e1=e1, rho_step=rho, L=kf.L_D, mismatch=_eta_hat(ctx, n)[0])

    eps = eps_at(N)
    Nmin = None if eps_req is None else smallest_N(eps_at, eps_req, ctx.params.max_N)
    terms = {"eta_hat": _eta_hat(ctx, N)[0], "L_D": kf.L_D, "e1": e1}
    reason = "hat_gamma holds on D only; random outputs leave D with positive probability"
    applicable = eps_req is None or Nmin is not None
    return TheoremResult("theorem3", title, "probabilistic", rel, Reading(applicable, Nmin, eps, 0.0, reason, terms), printed_readings)


def _theorem4(ctx: Context, N: int, eps_req) -> TheoremResult:
    title, rel = TEXT["theorem4"]
    kf, tau = ctx.kf, ctx.params.tau
    b = kf.c_up / kf.lmin * math.exp(-kf.kappa * tau)
    printed_readings = printed.theorem4(ctx, N, eps_req)
    terms = {"beta(eps^2,tau)/eps^2": b}
    if b >= 1:
        e = eps_req if eps_req is not None else 1.0
        reason = f"(beta(eps^2, tau))^(1/2) = {math.sqrt(b) * e:.4g} > eps = {e:g} for every eps"
        return TheoremResult("theorem4", title, "probabilistic", rel, Reading(False, None, None, None, reason, terms), printed_readings)
    gamma = ctx.kf_slack.gamma(ctx.mu)

    def eps_at(n):
        return eps_beta_route(b=b, gamma=gamma, mismatch=_eta_hat(ctx, n)[0])

    eps = eps_at(N)
    Nmin = None if eps_req is None else smallest_N(eps_at, eps_req, ctx.params.max_N)
    return TheoremResult(
        "theorem4",
        title,
        "probabilistic",
        rel,
        Reading(eps_req is None or Nmin is not None, Nmin, eps, 0.0, "", terms),
        printed_readings,
    )


def _exact_moment_q(ctx: Context, N: int, eps_req) -> TheoremResult:
    title, rel = TEXT["exact_moment_q"]
    if not ctx.linear:
        return TheoremResult("exact_moment_q", title, "probabilistic", rel, Reading(False, None, None, reason="needs a linear system"))
    a = ctx.moment_prep().a
    if a >= 1:
        return TheoremResult("exact_moment_q", title, "probabilistic", rel, Reading(False, None, None, reason=f"a = {a:.6g} >= 1"))

    lmin_m = float(spectrum(ctx.P_moment)[0])

    def eps_at(n):
        _, ehP = _eta_hat(ctx, n, ctx.P_moment)
        return ehP / (1 - math.sqrt(a)) / math.sqrt(lmin_m)

    eps = eps_at(N)
    Nmin = None if eps_req is None else smallest_N(eps_at, eps_req, ctx.params.max_N)
    terms = {"a": a, "eta_hat_P": _eta_hat(ctx, N, ctx.P_moment)[1]}
    reason = "sqrt(c') <= sqrt(a c) + eta_hat_P (Minkowski in L2 with the P-norm)"
    return TheoremResult("exact_moment_q", title, "probabilistic", rel, Reading(eps_req is None or Nmin is not None, Nmin, eps, 0.0, reason, terms))


def _corollary1(ctx: Context, N: int, eps_req) -> TheoremResult:
    title, rel = TEXT["corollary1"]
    kf, tau = ctx.kf, ctx.params.tau
    kmax = ctx.cert.kappa_max
    contraction = math.exp(-kmax * tau / 2)
    input_term = 0.0
    if ctx.mu > 0 and isinstance(ctx.system.drift, LinearDrift):
        B = ctx.system.drift.B
        cb, _ = box_quadratic_max(B.T @ ctx.P @ B)
        input_term = ctx.mu * math.sqrt(cb) * (2 / kmax) * (1 - contraction)
    printed_readings = printed.corollary1(ctx, N, eps_req)

    def eps_at(n):
        return eps_lyapunov_route_v1(lmin=kf.lmin, contraction=contraction, input_term=input_term, eta_P=ctx.eta_P(n))

    eps = eps_at(N)
    Nmin = None if eps_req is None else smallest_N(eps_at, eps_req, ctx.params.max_N)
    reason = "sound form with V1 = sqrt(V): rate kappa/2, global Lipschitz constant (no D needed)"
    if ctx.noisy:
        reason += "; applies to the noise-free system only (this system is stochastic)"
    terms = {"eta_P": ctx.eta_P(N), "contraction": contraction, "input_term": input_term}
    return TheoremResult(
        "corollary1",
        title,
        "noise-free",
        rel,
        Reading(eps_req is None or Nmin is not None, Nmin, eps, 0.0, reason, terms),
        printed_readings,
    )


def _corollary2(ctx: Context, N: int, eps_req) -> TheoremResult:
    title, rel = TEXT["corollary2"]
    kf, tau = ctx.kf, ctx.params.tau
    b1 = math.sqrt(kf.c_up / kf.lmin) * math.exp(-ctx.cert.kappa_max * tau / 2)
    terms = {"beta(eps,tau)/eps": b1}
    printed_readings = printed.corollary2(ctx, N, eps_req)
    if b1 >= 1:
        reason = f"beta(eps, tau) = {b1:.4g} eps > eps for every eps"
        return TheoremResult("corollary2", title, "noise-free", rel, Reading(False, None, None, None, reason, terms), printed_readings)
    gamma1 = 0.0
    if ctx.mu > 0 and isinstance(ctx.system.drift, LinearDrift):
        B = ctx.system.drift.B
        cb, _ = box_quadratic_max(B.T @ ctx.P @ B)
        gamma1 = ctx.mu * math.sqrt(cb / kf.lmin) * 2 / ctx.cert.kappa_max

    def eps_at(n):
        return eps_beta_route(b=b1 * b1, gamma=0.0, mismatch=ctx.eta(n) + gamma1)

    eps = eps_at(N)
    Nmin = None if eps_req is None else smallest_N(eps_at, eps_req, ctx.params.max_N)
    reason = "applies to the noise-free system only" if ctx.noisy else ""
    return TheoremResult(
        "corollary2",
        title,
        "noise-free",
        rel,
        Reading(eps_req is None or Nmin is not None, Nmin, eps, 0.0, reason, terms),
        printed_readings,
    )


def _finite(x):
    return x if x is not None and math.isfinite(x) else None


NOISE_FREE = ("exact_moment", "tube", "theorem1", "theorem2", "corollary1", "corollary2")
PROBABILISTIC = ("exact_moment_q", "theorem3", "theorem4")


BUILDERS = {
    "exact_moment": _exact_moment_result,
    "tube": tube_result,
    "theorem1": _theorem1,
    "theorem2": _theorem2,
    "corollary1": _corollary1,
    "corollary2": _corollary2,
    "exact_moment_q": _exact_moment_q,
    "theorem3": _theorem3,
    "theorem4": _theorem4,
}


def not_evaluated(name: str, why: str) -> TheoremResult:
    """A condition that needs a verified certificate, when none verified (see :func:`~shiftsynth.theory.certificate.no_certificate`)."""
    title, rel = TEXT[name]
    family = "probabilistic" if name in PROBABILISTIC else "noise-free"
    reason = f"not evaluated: {why}; it needs a verified certificate, the exact tube does not"
    return TheoremResult(name, title, family, rel, Reading(False, None, None, None, reason))
