"""The parameter engine: which N certifies which precision, by which condition.

:func:`analyse` evaluates, for one system, every bisimulation condition of the
paper (Theorems 1-4, Corollaries 1-2) in its sound form and as printed, plus
the exact-moment condition of THEORY.md 4b for linear systems (for both the
noise-free-output and the probabilistic-output abstraction), and picks the
condition that defines the relation used downstream.
"""

from __future__ import annotations

import logging
import math

import numpy as np

from shiftsynth.abstractor import printed
from shiftsynth.abstractor.certificate import Certificate
from shiftsynth.abstractor.conditions import eps_beta_route, eps_lyapunov_route, eps_lyapunov_route_v1, smallest_N
from shiftsynth.abstractor.kfunctions import KFunctions, box_quadratic_max, kfunctions
from shiftsynth.abstractor.moments import noise_maps, weighted_noise
from shiftsynth.abstractor.outputs import OneStep, one_step
from shiftsynth.abstractor.passes import contraction_a, exact_moment, output_pass
from shiftsynth.abstractor.probabilistic import homogeneous_second_moment, source_moments
from shiftsynth.abstractor.source import optimal_source, source_jumps
from shiftsynth.core.model import AbstractionParams, Inputs, LinearDrift, System
from shiftsynth.core.theorems import Analysis, Reading, TheoremResult
from shiftsynth.errors import CapacityError

__all__ = ["analyse", "certified_epsilon", "noise_tolerance", "resolve_source"]

logger = logging.getLogger(__name__)

#: largest number of abstract states a pass over outputs may visit during ``check``
DEFAULT_BUDGET = 3**16


def resolve_source(params: AbstractionParams, onestep: OneStep, P: np.ndarray) -> np.ndarray:
    """Return x_s: the given vector, or the paper's optimal source (Remark after Lemma 5)."""
    if isinstance(params.source, str):
        guess = None if params.domain is None else params.domain.mean(axis=1)
        return optimal_source(onestep, P, guess)
    return np.asarray(params.source, float)


class _Context:
    """Everything the conditions need, computed once."""

    def __init__(self, system, inputs, params, cert, initial, budget):
        self.system, self.inputs, self.params, self.cert = system, inputs, params, cert
        self.initial = initial
        self.budget = budget
        self.linear = system.is_linear
        self.discrete = system.time == "discrete"
        self.onestep = one_step(system, inputs, params.tau, probe=None)
        self.P = np.asarray(cert.P, float)
        self.x_s = resolve_source(params, self.onestep, self.P)
        if not self.linear:
            self.onestep = one_step(system, inputs, params.tau, probe=self.x_s[None])
        self.L = inputs.n_letters
        B = system.drift.B if isinstance(system.drift, LinearDrift) else None
        G = list(system.diffusion.G) if system.diffusion.kind == "multiplicative" else []
        # equal inputs (finite U): the verified maximal rate; quantised inputs need slack for rho
        self.mu = inputs.quantization
        kappa = cert.kappa_max if self.mu == 0 else cert.kappa
        self.kf: KFunctions = kfunctions(self.P, kappa, cert.kappa_max, B=B, G=G, domain=params.domain)
        self.kf_slack = kfunctions(
            self.P,
            cert.kappa if cert.kappa < cert.kappa_max else 0.5 * cert.kappa_max,
            cert.kappa_max,
            B=B,
            G=G,
            domain=params.domain,
        )
        self.noisy = not system.diffusion.is_zero
        self.jumps = source_jumps(self.onestep, self.x_s)
        self.V_jump = float(np.max(np.einsum("li,ij,lj->l", self.jumps, self.P, self.jumps)))
        self.inf_jump = float(np.abs(self.jumps).max())
        self.noise = None
        if self.linear:
            self.noise = noise_maps(self.onestep.affine, system.diffusion, params.tau, discrete=self.discrete)
        self.passes: dict = {}
        self._exact: dict = {}

    # -- eta ---------------------------------------------------------------------
    def eta_exact(self, N: int) -> float | None:
        """Closed-form exact eta (shared Ad), else from a pass, else None."""
        if not self.linear:
            return None
        aff = self.onestep.affine
        if aff.shared:
            AdN = np.linalg.matrix_power(aff.Ad[0], N)
            return float(np.abs(self.jumps @ AdN.T).max())
        op = self.output_pass(N)
        return None if op is None else op.eta

    def eta_lemma1(self, N: int) -> float:
        """Lemma 1, sound constants: ``sqrt(exp(-kappa N tau) max_u V(F_u(x_s), x_s) / lmin)``."""
        return math.sqrt(math.exp(-self.cert.kappa_max * N * self.params.tau) * self.V_jump / self.kf.lmin)

    def eta_lemma2(self, N: int) -> float:
        """Lemma 2, sound beta."""
        return math.sqrt(self.kf.c_up / self.kf.lmin * self.inf_jump**2 * math.exp(-self.cert.kappa_max * N * self.params.tau))

    def eta(self, N: int) -> float:
        """Best sound eta: exact where computable, else the smaller Lemma bound."""
        ex = self.eta_exact(N)
        return ex if ex is not None else min(self.eta_lemma1(N), self.eta_lemma2(N))

    def eta_P(self, N: int) -> float:
        """``max ||P^{1/2} delta||`` (exact for shared Ad, pass for switched, bound otherwise)."""
        if self.linear and self.onestep.affine.shared:
            AdN = np.linalg.matrix_power(self.onestep.affine.Ad[0], N)
            d = self.jumps @ AdN.T
            return float(np.sqrt(np.max(np.einsum("li,ij,lj->l", d, self.P, d))))
        if self.linear:
            op = self.output_pass(N)
            if op is not None:
                return op.eta_P
        return math.sqrt(self.kf.c_up) * self.eta(N)

    # -- passes over outputs --------------------------------------------------------
    def affordable(self, N: int) -> bool:
        return self.L**N <= self.budget

    def output_pass(self, N: int):
        if not self.linear or not self.affordable(N):
            return None
        if N not in self.passes:
            self.passes[N] = output_pass(self.onestep, self.x_s, N, P=self.P, noise=self.noise, x0=self.initial)
        return self.passes[N]

    def exact(self, N: int):
        if not self.linear or not self.affordable(N):
            return None
        if N not in self._exact:
            self._exact[N] = exact_moment(self.onestep, self.x_s, N, P=self.P, noise=self.noise)
        return self._exact[N]

    # -- noise mismatch h ------------------------------------------------------------
    def h1(self, N: int) -> float | None:
        """Sound one-period mismatch ``sup E||xi - xibar||^2`` from abstract outputs."""
        if not self.noisy:
            return 0.0
        if self.linear:
            op = self.output_pass(N)
            return None if op is None else op.h1
        return self.h1_lemma3(self.output_norm_bound())

    def h1_lemma3(self, x_norm: float) -> float:
        """Corrected Lemma 3 at ``t = tau`` from a point of norm ``x_norm``."""
        kf, tau = self.kf_slack, self.params.tau
        d = self.system.diffusion
        if d.kind == "additive":
            tr = float(np.trace(d.Sigma.T @ self.P @ d.Sigma))
            return tr * (1 - math.exp(-kf.kappa * tau)) / (kf.kappa * kf.lmin)
        ubar = float(np.abs(self.inputs.values).max()) if self.inputs.values.size else 0.0
        g = kf.gamma(ubar)
        k = kf.kappa
        integral = kf.c_up / kf.lmin * x_norm**2 * tau * math.exp(-k * tau) + g * (1 - math.exp(-k * tau)) / k
        return kf.c_noise / kf.lmin * integral

    def output_norm_bound(self) -> float:
        if self.params.domain is not None:
            return float(np.abs(self.params.domain).max())
        return math.inf

    def h1_lower(self, N: int) -> float:
        """A lower bound on h1 at horizon N from the constant-input states (exact values)."""
        if not self.noisy or not self.linear:
            return 0.0
        wn = weighted_noise(self.noise, np.eye(self.system.n))
        best = 0.0
        for h in self.constant_outputs(N):
            for l in range(self.L):
                best = max(best, float(wn.from_point(h[None], l)[0]))
        return best

    def constant_outputs(self, N: int) -> list[np.ndarray]:
        """Outputs of the states ``(u, ..., u)`` at horizon N (they exist for every N)."""
        out = []
        for l in range(self.L):
            y = self.x_s.copy()
            for _ in range(N):
                y = self.onestep.step(y[None], l)[0]
            out.append(y)
        return out


# -- the conditions ----------------------------------------------------------------
def _exact_moment_result(ctx: _Context, N: int, eps_req) -> TheoremResult:
    rel = "E[(x - Hbar(x_q))^T P (x - Hbar(x_q))] <= c*  (exact second moments, THEORY.md 4b)"
    title = "exact-moment condition (linear systems)"
    if not ctx.linear:
        r = Reading(False, None, None, reason="needs linear (or affine, switched) drift with linear or additive diffusion")
        return TheoremResult("exact_moment", title, "noise-free", rel, r)
    a = contraction_a(ctx.onestep.affine, ctx.noise, ctx.P)
    if a >= 1:
        r = Reading(
            False,
            None,
            None,
            reason=f"a = lambda_max(P^-1 (Ad^T P Ad + Q)) = {a:.6g} >= 1: the second moment is not contracted by this P",
        )
        return TheoremResult("exact_moment", title, "noise-free", rel, r, ())
    floor = _exact_floor(ctx, a)
    em = ctx.exact(N)
    eps = em.epsilon if em is not None else None
    terms = {"a": a, "N": N}
    if em is not None:
        terms.update(b=em.b, k=em.k, c_star=em.c_star, worst_state=em.worst_state, worst_letter=em.worst_letter)
        # the best horizon up to N (the condition need not be monotone in N)
        best_N = min(range(1, N + 1), key=lambda n: _exact_eps(ctx, n))
        terms.update(best_N=best_N, best_epsilon=_exact_eps(ctx, best_N))
    Nmin = None
    if eps_req is not None and (floor is None or floor <= eps_req):
        Nmin = smallest_N(lambda n: _exact_eps(ctx, n), eps_req, ctx.params.max_N)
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


def _exact_eps(ctx: _Context, N: int) -> float:
    em = ctx.exact(N)
    return math.inf if em is None else em.epsilon


def _exact_floor(ctx: _Context, a: float) -> float | None:
    """Rigorous lower bound on the exact-moment eps over all N."""
    if not ctx.noisy:
        return 0.0
    wn = weighted_noise(ctx.noise, ctx.P)
    best = math.inf
    for N in range(1, ctx.params.max_N + 1):
        lb = 0.0
        for h in ctx.constant_outputs(N):
            for l in range(ctx.L):
                lb = max(lb, float(wn.from_point(h[None], l)[0]))
        best = min(best, lb)
    return math.sqrt(best / ((1 - a) * ctx.kf.lmin))


def _theorem1(ctx: _Context, N: int, eps_req) -> TheoremResult:
    rel = "E[V(x, Hbar(x_q))] <= alpha_low(eps^2)"
    title = "Theorem 1 (Lyapunov function, noise-free outputs)"
    kf, tau = ctx.kf, ctx.params.tau
    e1 = 1 - math.exp(-kf.kappa * tau)
    rho = kf.rho_step(ctx.mu, tau)
    printed_readings = printed.theorem1(ctx, N, eps_req)
    if kf.L_D is None:
        r = Reading(
            False, None, None, reason="needs [abstraction].domain D: hat_gamma of a quadratic V exists only on a compact set"
        )
        return TheoremResult("theorem1", title, "noise-free", rel, r, printed_readings)

    def eps_at(n, h=None):
        h = ctx.h1(n) if h is None else h
        if h is None:
            return math.inf
        return eps_lyapunov_route(lmin=kf.lmin, e1=e1, rho_step=rho, L=kf.L_D, mismatch=math.sqrt(h) + ctx.eta(n))

    eps = eps_at(N)
    floor = min(
        eps_lyapunov_route(lmin=kf.lmin, e1=e1, rho_step=rho, L=kf.L_D, mismatch=math.sqrt(ctx.h1_lower(n)))
        for n in range(1, ctx.params.max_N + 1)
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
    return TheoremResult(
        "theorem1", title, "noise-free", rel, Reading(applicable, Nmin, _finite(eps), floor, reason, terms), printed_readings
    )


def _theorem2(ctx: _Context, N: int, eps_req) -> TheoremResult:
    rel = "(E||x - Hbar(x_q)||^2)^(1/2) <= eps"
    title = "Theorem 2 (KL function beta, noise-free outputs)"
    kf, tau = ctx.kf, ctx.params.tau
    b = kf.c_up / kf.lmin * math.exp(-kf.kappa * tau)
    gamma = ctx.kf_slack.gamma(ctx.mu)
    printed_readings = printed.theorem2(ctx, N, eps_req)
    terms = {"beta(eps^2,tau)/eps^2": b, "gamma(mu)": gamma}
    if b >= 1:
        e = eps_req if eps_req is not None else 1.0
        reason = f"(beta(eps^2, tau))^(1/2) = {math.sqrt(b) * e:.4g} > eps = {e:g} for every eps: beta(r, tau) = {b:.4g} r"
        return TheoremResult(
            "theorem2", title, "noise-free", rel, Reading(False, None, None, None, reason, terms), printed_readings
        )

    def eps_at(n):
        h = ctx.h1(n)
        return math.inf if h is None else eps_beta_route(b=b, gamma=gamma, mismatch=math.sqrt(h) + ctx.eta(n))

    eps = eps_at(N)
    floor = min(eps_beta_route(b=b, gamma=gamma, mismatch=math.sqrt(ctx.h1_lower(n))) for n in range(1, ctx.params.max_N + 1))
    Nmin = None if eps_req is None or floor > eps_req else smallest_N(eps_at, eps_req, ctx.params.max_N)
    reason = "" if eps_req is None or floor <= eps_req else f"eps = {eps_req:g} is not certifiable by any N: floor {floor:.4g}"
    terms.update(eta=ctx.eta(N), h=ctx.h1(N))
    applicable = math.isfinite(eps) and (eps_req is None or Nmin is not None)
    return TheoremResult(
        "theorem2", title, "noise-free", rel, Reading(applicable, Nmin, _finite(eps), floor, reason, terms), printed_readings
    )


def _eta_hat(ctx: _Context, N: int) -> tuple[float, float]:
    """``(eta_hat, eta_hat_P)``: first-moment and P-norm second-moment mismatch of S_q (sound)."""
    kf = ctx.kf
    if ctx.linear:
        S0 = source_moments(ctx)
        EP, E2 = homogeneous_second_moment(ctx, S0, N)
        return math.sqrt(E2), math.sqrt(EP)
    # Lemma 4 with E V(xi_{x_s u}(tau), x_s) bounded by the noise-free jump plus the Lemma 3 term
    EV = ctx.V_jump + kf.lmin * ctx.h1_lemma3(float(np.abs(ctx.x_s).max()))
    val = math.sqrt(math.exp(-ctx.cert.kappa_max * N * ctx.params.tau) * EV / kf.lmin)
    return val, math.sqrt(kf.lmin) * val * math.sqrt(kf.c_up / kf.lmin)


def _theorem3(ctx: _Context, N: int, eps_req) -> TheoremResult:
    rel = "E[V(x, H_q(x_q))] <= alpha_low(eps^2)"
    title = "Theorem 3 (Lyapunov function, probabilistic outputs)"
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
    return TheoremResult(
        "theorem3", title, "probabilistic", rel, Reading(applicable, Nmin, eps, 0.0, reason, terms), printed_readings
    )


def _theorem4(ctx: _Context, N: int, eps_req) -> TheoremResult:
    rel = "(E||x - H_q(x_q)||^2)^(1/2) <= eps"
    title = "Theorem 4 (KL function beta, probabilistic outputs)"
    kf, tau = ctx.kf, ctx.params.tau
    b = kf.c_up / kf.lmin * math.exp(-kf.kappa * tau)
    printed_readings = printed.theorem4(ctx, N, eps_req)
    terms = {"beta(eps^2,tau)/eps^2": b}
    if b >= 1:
        e = eps_req if eps_req is not None else 1.0
        reason = f"(beta(eps^2, tau))^(1/2) = {math.sqrt(b) * e:.4g} > eps = {e:g} for every eps"
        return TheoremResult(
            "theorem4", title, "probabilistic", rel, Reading(False, None, None, None, reason, terms), printed_readings
        )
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


def _exact_moment_q(ctx: _Context, N: int, eps_req) -> TheoremResult:
    rel = "E[(x - H_q(x_q))^T P (x - H_q(x_q))] <= c*  (exact second moments, probabilistic outputs)"
    title = "exact-moment condition, probabilistic outputs (linear systems)"
    if not ctx.linear:
        return TheoremResult(
            "exact_moment_q", title, "probabilistic", rel, Reading(False, None, None, reason="needs a linear system")
        )
    a = contraction_a(ctx.onestep.affine, ctx.noise, ctx.P)
    if a >= 1:
        return TheoremResult(
            "exact_moment_q", title, "probabilistic", rel, Reading(False, None, None, reason=f"a = {a:.6g} >= 1")
        )

    def eps_at(n):
        _, ehP = _eta_hat(ctx, n)
        return ehP / (1 - math.sqrt(a)) / math.sqrt(ctx.kf.lmin)

    eps = eps_at(N)
    Nmin = None if eps_req is None else smallest_N(eps_at, eps_req, ctx.params.max_N)
    terms = {"a": a, "eta_hat_P": _eta_hat(ctx, N)[1]}
    reason = "sqrt(c') <= sqrt(a c) + eta_hat_P (Minkowski in L2 with the P-norm)"
    return TheoremResult(
        "exact_moment_q", title, "probabilistic", rel, Reading(eps_req is None or Nmin is not None, Nmin, eps, 0.0, reason, terms)
    )


def _corollary1(ctx: _Context, N: int, eps_req) -> TheoremResult:
    rel = "V(x, Hbar(x_q)) <= lambda_min eps^2  (noise-free system)"
    title = "Corollary 1 (noise-free system, Lyapunov function)"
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


def _corollary2(ctx: _Context, N: int, eps_req) -> TheoremResult:
    rel = "||x - Hbar(x_q)|| <= eps  (noise-free system)"
    title = "Corollary 2 (noise-free system, KL function beta)"
    kf, tau = ctx.kf, ctx.params.tau
    b1 = math.sqrt(kf.c_up / kf.lmin) * math.exp(-ctx.cert.kappa_max * tau / 2)
    terms = {"beta(eps,tau)/eps": b1}
    printed_readings = printed.corollary2(ctx, N, eps_req)
    if b1 >= 1:
        reason = f"beta(eps, tau) = {b1:.4g} eps > eps for every eps"
        return TheoremResult(
            "corollary2", title, "noise-free", rel, Reading(False, None, None, None, reason, terms), printed_readings
        )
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


_NOISE_FREE = ("exact_moment", "theorem1", "theorem2", "corollary1", "corollary2")
_PROBABILISTIC = ("exact_moment_q", "theorem3", "theorem4")


def _choose(theorems: dict, params: AbstractionParams, noisy: bool, eps_req) -> str | None:
    family = _PROBABILISTIC if params.outputs == "probabilistic" else _NOISE_FREE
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
        ok = [n for n in cands if theorems[n].sound.epsilon <= eps_req]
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

    Returns
    -------
    Analysis
    """
    ctx = _Context(system, inputs, params, cert, initial, budget)
    eps_req = params.epsilon
    N0 = params.N
    if N0 is None:
        # no horizon given: find the smallest N of the best sound condition first
        N0 = _horizon_for(ctx, eps_req)
    if not ctx.affordable(N0) and ctx.linear:
        raise CapacityError(
            f"N = {N0} gives {inputs.n_letters}^{N0} = {inputs.n_letters**N0:.3e} abstract states, more than the "
            f"budget of {budget:.3e} for a pass over outputs; choose a smaller N or raise the budget"
        )
    builders = [_exact_moment_result, _theorem1, _theorem2, _corollary1, _corollary2, _exact_moment_q, _theorem3, _theorem4]
    theorems = {}
    for build in builders:
        res = build(ctx, N0, eps_req)
        theorems[res.name] = res
    in_use = _choose(theorems, params, ctx.noisy, eps_req)
    from shiftsynth.abstractor.summary import summary_data

    data = summary_data(ctx, N0, theorems, in_use)
    return Analysis(N0, eps_req, theorems, in_use, data, tuple(cert.notes))


def _horizon_for(ctx: _Context, eps_req) -> int:
    """Smallest N certifying eps_req by the cheapest applicable sound condition (exact moments first)."""
    if eps_req is None:
        raise ValueError("give [abstraction].N or [abstraction].epsilon")
    candidates = []
    if ctx.linear and ctx.params.outputs == "noise-free":
        a = contraction_a(ctx.onestep.affine, ctx.noise, ctx.P)
        if a < 1:
            floor = _exact_floor(ctx, a)
            if floor <= eps_req:
                n = 1
                while n <= ctx.params.max_N and ctx.affordable(n):
                    if _exact_eps(ctx, n) <= eps_req:
                        candidates.append(n)
                        break
                    n += 1
    if not candidates:
        for build in (_corollary1, _theorem1, _exact_moment_q, _theorem3, _theorem4):
            res = build(ctx, 1, eps_req)
            if res.sound.N is not None and (not ctx.noisy or not res.name.startswith("corollary")):
                candidates.append(res.sound.N)
    return min(candidates) if candidates else min(ctx.params.max_N, _largest_affordable(ctx))


def _largest_affordable(ctx: _Context) -> int:
    n = 1
    while ctx.L ** (n + 1) <= ctx.budget and n < ctx.params.max_N:
        n += 1
    return n


_BUILDERS = {
    "exact_moment": _exact_moment_result,
    "theorem1": _theorem1,
    "theorem2": _theorem2,
    "exact_moment_q": _exact_moment_q,
    "theorem3": _theorem3,
    "theorem4": _theorem4,
}


def certified_epsilon(system, inputs, params, cert, relation: str, N: int, *, budget: int = DEFAULT_BUDGET) -> float:
    """Sound precision of one named condition at horizon N (``inf`` if it cannot hold)."""
    ctx = _Context(system, inputs, params, cert, None, budget)
    res = _BUILDERS[relation](ctx, N, None)
    eps = res.sound.epsilon
    return math.inf if eps is None else eps


def noise_tolerance(system, inputs, params, certify, relation: str, N: int, eps: float, *, rel_tol: float = 1e-3):
    """Largest scale g of the diffusion for which ``relation`` certifies ``eps`` at horizon N.

    Parameters
    ----------
    system, inputs, params
        The spec's data; ``system.diffusion`` is scaled by g.
    certify : callable
        ``certify(system) -> Certificate`` (re-verifies P: multiplicative noise enters the LMI).
    relation : str
        Condition name (see :data:`_BUILDERS`).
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
