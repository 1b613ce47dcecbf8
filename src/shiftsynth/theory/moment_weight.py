"""Choosing the weight P of the exact-moment relation to minimise the certified precision.

The exact-moment condition (docs/theory.md) holds for *any* positive definite P
with ``a = max_l lambda_max(P^-1 (Ad_l^T P Ad_l + Q_l)) < 1``; it needs no LMI.
The certified eps depends strongly on P (docs/theory.md: for the traffic model a P
of minimal condition number tolerates twice the noise of the paper's P, and a P
optimised for eps more than three times). Candidates:

1. the certificate's P;
2. minimal-condition-number solutions of the certificate LMI at several rates;
3. the mean-square Lyapunov solution ``sum_l (Ad_l^T P Ad_l + Q_l(P)) / L - P = -I``
   (a Stein equation, O(n^3): :func:`shiftsynth.theory.lyapunov.lyapunov_weight`);

ranked by the condition evaluated at a small probe horizon, optionally refined
by a local search (Nelder-Mead on the Cholesky factor) for ``objective = "eps"``.
The winner is then evaluated exactly at the requested N by the caller; the
choice only affects how good the bound is, never whether it is sound.
"""

from __future__ import annotations

import logging

import numpy as np

from shiftsynth.dynamics.moments import NoiseModel, weighted_noise
from shiftsynth.dynamics.outputs import OneStep
from shiftsynth.theory.lyapunov import lyapunov_weight
from shiftsynth.theory.maxima import ChunkCache, exact_moment
from shiftsynth.theory.spectrum import spectrum

__all__ = ["mean_square_lyapunov", "select_moment_P"]

logger = logging.getLogger(__name__)


def mean_square_lyapunov(onestep: OneStep, noise: NoiseModel) -> np.ndarray | None:
    """Solve ``mean_l (Ad_l^T P Ad_l + Q_l(P)) - P = -I`` for P (None if not positive definite).

    ``Q_l(P)`` is the noise weight of :meth:`~shiftsynth.dynamics.moments.NoiseModel.weighted`;
    a Stein equation on a Schur solver with a fixed point for the noise and letter terms
    (O(n^3) per iteration, no n^2 x n^2 operator).
    """
    aff = onestep.affine
    L = aff.n_letters

    def adjoint(P: np.ndarray) -> np.ndarray:
        return weighted_noise(noise, P).Q.sum(axis=0) / L

    return lyapunov_weight(list(aff.Ad), None if noise.zero or _additive(noise) else adjoint)


def _additive(noise: NoiseModel) -> bool:
    """True when the noise does not depend on the state (its weight Q vanishes)."""
    return getattr(noise, "kind", None) == "additive"


def _eps(onestep, noise, x_s, N, P, cache=None, memo=None) -> float:
    try:
        res = exact_moment(onestep, x_s, N, P=P, noise=noise, cache=cache)
    except np.linalg.LinAlgError:
        return np.inf
    if memo is not None:
        memo[(N, np.asarray(P, float).tobytes())] = res
    return res.epsilon


def select_moment_P(
    onestep: OneStep,
    noise: NoiseModel,
    x_s: np.ndarray,
    candidates: list[tuple[str, np.ndarray]],
    *,
    probe_N: int = 6,
    refine: bool = False,
    iterations: int = 400,
    cache: ChunkCache | None = None,
    memo: dict | None = None,
) -> tuple[str, np.ndarray, list[tuple[str, float]]]:
    """Pick the candidate P with the smallest exact-moment eps at ``probe_N``.

    Parameters
    ----------
    onestep : OneStep
    noise : NoiseModel
    x_s : ndarray, shape (n,)
    candidates : list of (str, ndarray)
        Named positive definite matrices.
    probe_N : int
        Horizon of the ranking (cheap).
    refine : bool
        Run a local search from the best candidate.
    iterations : int
        Budget of the local search.
    cache : ChunkCache, optional
        Keeps the outputs of ``probe_N`` across the candidates (they do not depend on P).
    memo : dict, optional
        Receives every exact-moment result of the ranking, keyed by ``(N, P.tobytes())``.

    Returns
    -------
    name : str
    P : ndarray, shape (n, n)
        Normalised to ``lambda_min(P) = 1``.
    ranking : list of (str, float)
        Probe eps of every candidate (and of the refinement).
    """
    ms = mean_square_lyapunov(onestep, noise)
    cands = list(candidates) + ([("mean-square Lyapunov solution", ms)] if ms is not None else [])
    ranking = []
    best = (np.inf, None, None)
    seen: dict[bytes, float] = {}
    for name, P in cands:
        P = np.asarray(P, float)
        key = (P / spectrum(0.5 * (P + P.T))[0]).tobytes() if np.all(np.isfinite(P)) else name.encode()
        e = seen[key] if key in seen else _eps(onestep, noise, x_s, probe_N, P, cache, memo)  # equal weights (up to scale) rank equally
        seen[key] = e
        ranking.append((name, float(e)))
        if e < best[0]:
            best = (e, name, P)
    e0, name, P0 = best
    if P0 is None:
        return "none", np.asarray(candidates[0][1], float), ranking
    if refine and np.isfinite(e0):
        n = P0.shape[0]
        Lc = np.linalg.cholesky(P0 / np.linalg.eigvalsh(P0)[0])
        idx = np.tril_indices(n)

        def unpack(v):
            Lm = np.zeros((n, n))
            Lm[idx] = v
            return Lm @ Lm.T + 1e-12 * np.eye(n)

        def f(v):
            return _eps(onestep, noise, x_s, probe_N, unpack(v))

        import scipy.optimize as sopt

        res = sopt.minimize(f, Lc[idx], method="Nelder-Mead", options={"maxfev": iterations, "xatol": 1e-6, "fatol": 1e-9})
        if res.fun < e0:
            name, P0 = "local search from " + name, unpack(res.x)
            ranking.append((name, float(res.fun)))
    P0 = 0.5 * (P0 + P0.T)
    return name, P0 / spectrum(P0)[0], ranking
