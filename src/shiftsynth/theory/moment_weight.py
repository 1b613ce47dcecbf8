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


def _eps(onestep, noise, x_s, N, P, cache=None, memo=None, stop_above=None) -> tuple[float, bool]:
    """The exact-moment eps of P at N and whether it is exact (False: a lower bound above ``stop_above``)."""
    try:
        res = exact_moment(onestep, x_s, N, P=P, noise=noise, cache=cache, stop_above=stop_above)
    except np.linalg.LinAlgError:
        return np.inf, True
    if memo is not None and res.complete:
        memo[(N, np.asarray(P, float).tobytes())] = res
    return res.epsilon, res.complete


#: the pre-ranking that orders the candidates sweeps at most this many states per candidate
_ORDER_STATES = 1 << 12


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
) -> tuple[str, np.ndarray, list[tuple[str, float, bool]]]:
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
    ranking : list of (str, float, bool)
        Probe eps of every candidate (and of the refinement), and whether it is exact: a candidate
        whose sweep showed it cannot win is stopped there, its eps then a lower bound.

    Notes
    -----
    The winner is the first candidate (in the given order) of least probe eps, as a full sweep of
    every candidate would choose. The sweeps run in the order of a cheap pre-ranking at a small
    horizon, each stopped once it exceeds the best eps so far; only the winner and candidates within
    reach of it are swept to the end.
    """
    ms = mean_square_lyapunov(onestep, noise)
    cands = list(candidates) + ([("mean-square Lyapunov solution", ms)] if ms is not None else [])
    Ps, keys = [], []
    for name, P in cands:
        P = np.asarray(P, float)
        if np.all(np.isfinite(P)):
            S = 0.5 * (P + P.T)
            lmin = spectrum(S)[0]
            P = S / lmin if lmin > 0 else P  # swept as returned (lambda_min = 1), so the caller reuses the sweep
        Ps.append(P)
        keys.append(P.tobytes() if np.all(np.isfinite(P)) else name.encode())
    first: dict[bytes, int] = {}  # equal weights (up to scale) rank equally: each is swept once
    for i, key in enumerate(keys):
        first.setdefault(key, i)
    result, best_e = _sweep_in_order(onestep, noise, x_s, probe_N, Ps, sorted(first.values()), cache, memo)
    ranking = [(name, float(result[first[key]][0]), bool(result[first[key]][1])) for (name, _), key in zip(cands, keys, strict=True)]
    winners = [i for i, (_, e, exact) in enumerate(ranking) if exact and e == best_e]
    e0, name, P0 = (best_e, cands[winners[0]][0], Ps[winners[0]]) if winners and np.isfinite(best_e) else (np.inf, None, None)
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
            return _eps(onestep, noise, x_s, probe_N, unpack(v))[0]

        import scipy.optimize as sopt

        res = sopt.minimize(f, Lc[idx], method="Nelder-Mead", options={"maxfev": iterations, "xatol": 1e-6, "fatol": 1e-9})
        if res.fun < e0:
            name, P0 = "local search from " + name, unpack(res.x)
            ranking.append((name, float(res.fun), True))
            P0 = 0.5 * (P0 + P0.T)
            P0 = P0 / spectrum(P0)[0]
    return name, P0, ranking


def _sweep_in_order(onestep, noise, x_s, probe_N: int, Ps: list, todo: list, cache, memo) -> tuple[dict, float]:
    """Each weight's eps at ``probe_N``, in the order of :func:`_pre_rank`, each sweep stopped once it lost."""
    order = sorted(todo, key=lambda i: _pre_rank(onestep, noise, x_s, probe_N, Ps[i]))
    result: dict[int, tuple[float, bool]] = {}
    best_e = np.inf
    for i in order:
        e, exact = _eps(onestep, noise, x_s, probe_N, Ps[i], cache, memo, stop_above=best_e)
        result[i] = (e, exact)
        if exact and e < best_e:
            best_e = e
    return result, best_e


def _pre_rank(onestep, noise, x_s, probe_N: int, P: np.ndarray) -> float:
    """The candidate's eps at the largest horizon of at most ``_ORDER_STATES`` states (only an order of the sweeps)."""
    n = 1
    while n < probe_N and onestep.n_letters ** (n + 1) <= _ORDER_STATES:
        n += 1
    return _eps(onestep, noise, x_s, n, P)[0]
