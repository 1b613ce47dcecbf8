"""A true lower bound on the precision of every relation of the noise-free-output abstraction (tightness).

Every eps-approximate bisimulation relation used here contains the pairs ``(Hbar(x_q), x_q)`` and is
invariant under equal inputs, so it contains every pair reachable from them, and its eps bounds
``(E||x_k - Hbar(x_q,k)||_inf^2)^(1/2)`` along every input sequence from every abstract state. Any
concrete sequence therefore gives a lower bound on the eps of *any* such relation (exact-moment, tube,
Theorems 1-2, Corollaries): ``E||e_k||_inf^2 >= max_r E e_(k,r)^2 = max_r (m_(k,r)^2 + Var(x_k)_r)``.

* One drift matrix: the witness of the tube's mean part and the per-coordinate bound of
  :mod:`shiftsynth.theory.tube_lower` (noise-free: equal to the tube bound, tightness 1).
* Switched systems (several drift matrices): the constant windows ``(u, ..., u)`` followed by a constant
  input ``v``, with the exact mean and covariance propagated along them (``L^2`` sequences), and the largest
  one-step mismatch ``eta`` of the output pass.

``tightness = certified eps / epsilon_lower`` measures what a bound wastes, plus the lower bound's own slack.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from shiftsynth.theory.context import Context

__all__ = ["worst_case_lower"]


def worst_case_lower(ctx: Context, N: int) -> dict:
    """``{"epsilon_lower", "method", "exact", ...}`` for the noise-free-output abstraction at horizon N."""
    if not ctx.linear:
        return {"epsilon_lower": None, "method": "none", "reason": "lower bounds are computed for linear systems"}
    from shiftsynth.theory.tube_condition import tube_engine

    eng = tube_engine(ctx)
    if eng.applicable:
        try:
            b = eng.bound(N)
        except ValueError as err:
            return {"epsilon_lower": None, "method": "none", "reason": str(err)}
        wit = b.witness
        out = {"epsilon_lower": b.epsilon_lower, "method": b.lower_method, "exact": b.lower_exact}
        if wit is not None:
            out.update(witness_window=list(wit.window), witness_inputs=list(wit.inputs), witness_k=wit.k, witness_coordinate=wit.r)
        return out
    return _switched_lower(ctx, N)


def _switched_lower(ctx: Context, N: int) -> dict:
    """Constant windows and constant inputs with exact moments; the one-step mismatch eta."""
    L, n = ctx.L, ctx.system.n
    steps = N + 60
    if L * L * steps * 4 * n**3 > 4e10:
        return {"epsilon_lower": None, "method": "none", "reason": f"the exact moments of {L * L} sequences exceed the flop budget at n = {n}"}
    windows = ctx.constant_outputs(N)  # Hbar(u, ..., u)
    best, which = 0.0, ""
    for u in range(L):
        for v in range(L):
            val = _sequence_value(ctx, windows[u], u, v, N, steps)
            if val > best:
                best, which = val, f"window of letter {u}, then letter {v} (exact moments)"
    eta = ctx.eta_exact(N)
    if eta is not None and eta > best:
        best, which = eta, "largest one-step mismatch eta (noise-free)"
    return {"epsilon_lower": float(best), "method": which, "exact": True}


def _sequence_value(ctx: Context, h0: np.ndarray, u: int, v: int, N: int, steps: int) -> float:
    """``max_k max_r sqrt(m_(k,r)^2 + Var(x_k)_r)`` from ``x_0 = Hbar(u^N)`` under the input v (window shifts in v)."""
    aff, noise = ctx.onestep.affine, ctx.noise
    assert aff is not None and noise is not None
    n = h0.shape[0]
    m, C = h0.copy(), np.zeros((n, n))
    # Hbar along the path: the window (u,...,u, v,...,v) after k steps; outputs by the same one-period maps
    best = 0.0
    hk = h0
    if noise.zero:  # no variance: the mean alone (sqrt(d^2) = |d|), without the covariance recursion
        for k in range(steps):
            if k > 0:
                best = max(best, float(np.max(np.abs(m - hk))))
            m = aff.Ad[v] @ m + aff.bd[v]
            hk = _hbar_shifted(ctx, u, v, N, k + 1)
        best = max(best, float(np.max(np.abs(m - hk))))
        return best if math.isfinite(best) else 0.0
    for k in range(steps):
        if k > 0:
            best = max(best, float(np.sqrt(np.max((m - hk) ** 2 + np.maximum(np.diag(C), 0.0)))))
        S = C + np.outer(m, m)
        W = noise.covariance(m[None], S[None], v)[0] if not noise.zero else 0.0
        C = aff.Ad[v] @ C @ aff.Ad[v].T + W
        m = aff.Ad[v] @ m + aff.bd[v]
        hk = _hbar_shifted(ctx, u, v, N, k + 1)
    best = max(best, float(np.sqrt(np.max((m - hk) ** 2 + np.maximum(np.diag(C), 0.0)))))
    return best if math.isfinite(best) else 0.0


def _hbar_shifted(ctx: Context, u: int, v: int, N: int, k: int) -> np.ndarray:
    """Output of the window ``(u^(N-k), v^k)`` (``k >= N``: ``v^N``)."""
    key = ("hbar", u, v, N, min(k, N))
    cache = ctx._cache
    if key not in cache:
        y = ctx.x_s.copy()
        for j in range(N):
            y = ctx.onestep.step(y[None], u if j < N - min(k, N) else v)[0]
        cache[key] = y
    return cache[key]
