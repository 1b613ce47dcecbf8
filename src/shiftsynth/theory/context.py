"""Shared state of the parameter engine: maps, noise, comparison functions, cached passes."""

from __future__ import annotations

import logging
import math

import numpy as np

from shiftsynth.core.spec import AbstractionParams, LinearDrift
from shiftsynth.dynamics.moments import weighted_noise
from shiftsynth.dynamics.noise import structured_noise
from shiftsynth.dynamics.outputs import OneStep, one_step
from shiftsynth.theory.boxmax import box_quadratic_max
from shiftsynth.theory.certificate import Certificate
from shiftsynth.theory.comparison import KFunctions, kfunctions
from shiftsynth.theory.maxima import ChunkCache, exact_moment, output_pass, output_pass_generic, prepare_moment
from shiftsynth.theory.source import optimal_source, source_jumps

__all__ = ["DEFAULT_BUDGET", "Context", "resolve_source"]

logger = logging.getLogger(__name__)

#: largest number of abstract states a pass over outputs may visit during ``check``
DEFAULT_BUDGET = 3**16
#: the moment-weight ranking runs at N itself when L^N is at most this (exact(N) then reuses the winner's sweep) ...
RANK_STATES = 1 << 20
#: ... else at the largest horizon of at most this many states
PROBE_STATES = 1 << 19


def resolve_source(params: AbstractionParams, onestep: OneStep, P: np.ndarray) -> np.ndarray:
    """Return x_s: the given vector, or the paper's optimal source (Remark after Lemma 5)."""
    if isinstance(params.source, str):
        guess = None if params.domain is None else params.domain.mean(axis=1)
        return optimal_source(onestep, P, guess)
    return np.asarray(params.source, float)


class Context:
    """Everything the conditions need, computed once."""

    def __init__(self, system, inputs, params, cert: Certificate, initial, budget, moment_candidates=(), refine=False):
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
        box = box_quadratic_max(self.P)
        self.kf: KFunctions = kfunctions(self.P, kappa, cert.kappa_max, B=B, G=G, domain=params.domain, box=box)
        # a rate with slack below kappa_max: the search's kappa when it is clearly below (a rounding difference between
        # the search and the verification, or a re-verification from the cache, must not flip this choice), else half
        slack_kappa = cert.kappa if cert.kappa < cert.kappa_max * (1 - 1e-9) else 0.5 * cert.kappa_max
        self.kf_slack = kfunctions(
            self.P,
            slack_kappa,
            cert.kappa_max,
            B=B,
            G=G,
            domain=params.domain,
            box=box,
        )
        self.noisy = not system.diffusion.is_zero
        self.jumps = source_jumps(self.onestep, self.x_s)
        self.V_jump = float(np.max(np.einsum("li,ij,lj->l", self.jumps, self.P, self.jumps)))
        self.inf_jump = float(np.abs(self.jumps).max())
        self.noise = None
        if self.linear:
            self.noise = structured_noise(self.onestep.affine, system.diffusion, params.tau, discrete=self.discrete)
        self.passes: dict = {}
        self._exact: dict = {}
        self._cache: dict = {}
        self.chunks = ChunkCache()  # outputs of the largest horizon swept: every pass at that N reuses them
        self._moment_memo: dict = {}  # exact-moment results of the weight ranking, by (N, P bytes)
        self.P_moment, self.P_moment_name, self.P_moment_ranking = self.P, "certificate P", []
        if self.linear and (moment_candidates or refine):
            from shiftsynth.theory.moment_weight import select_moment_P

            cands = [("certificate P", self.P), *moment_candidates]
            # rank at the requested horizon when cheap (the delta terms decay with N), else at the largest cheap one:
            # losing candidates stop early, so the ranking costs about one sweep, which exact(N) then reuses
            probe = params.N or 8
            if self.L**probe > RANK_STATES:  # N itself is too large: a probe horizon, whose sweep is not reused
                while probe > 1 and self.L**probe > PROBE_STATES:
                    probe -= 1
            self.P_moment_name, self.P_moment, self.P_moment_ranking = select_moment_P(
                self.onestep, self.noise, self.x_s, cands, probe_N=probe, refine=refine, cache=self.chunks, memo=self._moment_memo
            )

    # -- eta ---------------------------------------------------------------------
    def eta_exact(self, N: int) -> float | None:
        """Closed-form exact eta (shared Ad), else from a pass, else None."""
        if not self.linear:
            return None
        aff = self.onestep.affine
        if aff.shared:
            return float(np.abs(self.deltas(N)).max())
        op = self.output_pass(N)
        return None if op is None else op.eta

    def deltas(self, N: int) -> np.ndarray:
        """``Ad^N (F_l(x_s) - x_s)`` for every letter (shared Ad), all horizons kept: O(N L n^2), no matrix power."""
        Ad = self.onestep.affine.Ad[0]
        table = self._cache.setdefault("deltas", [np.asarray(self.jumps, float)])
        while len(table) <= N:
            table.append(table[-1] @ Ad.T)
        return table[N]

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
            d = self.deltas(N)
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
        if not self.affordable(N) or (not self.linear and self.L**N > 1 << 20):
            return None
        if N not in self.passes:
            if self.linear:
                self.passes[N] = output_pass(self.onestep, self.x_s, N, P=self.P, noise=self.noise, x0=self.initial, cache=self.chunks)
            else:
                self.passes[N] = output_pass_generic(self.onestep, self.x_s, N, P=self.P, x0=self.initial)
        return self.passes[N]

    def exact(self, N: int, stop_above: float | None = None):
        """The exact-moment result of ``P_moment`` at N (kept); with ``stop_above``, possibly an incomplete one (not kept)."""
        if not self.linear or not self.affordable(N):
            return None
        if N not in self._exact:
            known = self._moment_memo.get((N, self.P_moment.tobytes()))  # the ranking evaluated this weight at N already
            res = (
                known
                if known is not None
                else exact_moment(
                    self.onestep, self.x_s, N, P=self.P_moment, noise=self.noise, prep=self.moment_prep(), cache=self.chunks, stop_above=stop_above
                )
            )
            if not res.complete:
                return res
            self._exact[N] = res
        return self._exact[N]

    def output_pass_at(self, N: int, P: np.ndarray):
        """x0's nearest outputs in the norm of another weight P (the certificate's pass when P is the same matrix)."""
        if np.array_equal(P, self.P):
            return self.output_pass(N)
        return output_pass(self.onestep, self.x_s, N, P=P, noise=None, x0=self.initial, cache=self.chunks)

    def release(self) -> None:
        """Drop the kept outputs (the analysis is done)."""
        self.chunks.clear()
        self._moment_memo.clear()

    def moment_prep(self):
        """The horizon-independent part of the exact-moment condition for ``P_moment`` (computed once)."""
        if "moment-prep" not in self._cache:
            self._cache["moment-prep"] = prepare_moment(self.onestep.affine, self.noise, self.P_moment)
        return self._cache["moment-prep"]

    # -- noise mismatch h ------------------------------------------------------------
    def h1(self, N: int) -> float | None:
        """Sound one-period mismatch ``sup E||xi - xibar||^2`` from abstract outputs."""
        if not self.noisy:
            return 0.0
        if self.linear:
            wn = self._eye_noise()
            if not np.any(wn.Q) and not np.any(wn.q):  # additive: the same at every output
                return float(np.max(wn.r))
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
        wn = self._eye_noise()
        H = np.array(self.constant_outputs(N))
        return max(float(wn.from_point(H, l).max()) for l in range(self.L))

    def _eye_noise(self):
        """The noise weighted by the identity (``E||w||_2^2``), computed once."""
        if "eye" not in self._cache:
            self._cache["eye"] = weighted_noise(self.noise, np.eye(self.system.n))
        return self._cache["eye"]

    def constant_outputs(self, N: int) -> list[np.ndarray]:
        """Outputs of the states ``(u, ..., u)`` at horizon N (they exist for every N).

        All horizons up to N are computed in one sweep and kept: the floors of the
        conditions ask for every N up to ``max_N``, which would otherwise cost O(max_N^2 L n^2).
        """
        table = self._cache.setdefault("constant", [np.repeat(self.x_s[None], self.L, axis=0)])
        while len(table) <= N:
            prev = table[-1]
            table.append(np.stack([self.onestep.step(prev[l][None], l)[0] for l in range(self.L)]))
        return list(table[N])


# -- the conditions ----------------------------------------------------------------
