"""Vectorised passes over all abstract outputs: exact eta, noise mismatch, exact-moment relation.

All quantities here are maxima over the ``L^N`` symbolic states (and the ``L``
letters), computed chunk by chunk from :func:`~shiftsynth.dynamics.outputs.iter_outputs`.

One-step mismatch (docs/theory.md, exact-moment condition). For state ``x_q`` with output
``h = Hbar(x_q)`` and letter ``l``::

    delta(x_q, l) = F_l(h) - Hbar(succ(x_q, l)) = Ad_l Phi_{u_2..u_N} (F_{u_1}(x_s) - x_s)

so ``delta`` is the output of the *homogeneous* recursion started from
``F_{u_1}(x_s) - x_s`` (for a shared ``Ad``: ``Ad^N (Ad x_s + bd_{u_1} - x_s)``).
``eta = max ||delta||_inf`` exactly.

Exact-moment relation ``R_c = {E[e^T P e] <= c}`` with ``e = x_tau - Hbar(x_q)``::

    E[e'^T P e'] = tr(M E[e e^T]) + 2 mu^T g + k,   M = Ad^T P Ad + Q,
    g = Ad^T P delta + Q h + q,   k = delta^T P delta + h^T Q h + 2 q^T h + r.

With ``a = max_l lambda_max(P^{-1} M_l) < 1`` the relation is invariant for every
``c >= c_i = ((b_i + sqrt(b_i^2 + (1 - a) k_i)) / (1 - a))^2`` with
``b_i = ||P^{-1/2} g_i||``; ``c* = max_i c_i`` and the certified precision is
``sqrt(c* / lambda_min(P))``, bounding ``(E ||x_tau - Hbar(x_q)||_inf^2)^(1/2)``.
"""

from __future__ import annotations

import math
import weakref
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from shiftsynth.dynamics.dense import lower_inverse, pencil_eigvalsh
from shiftsynth.dynamics.maps import AffineMaps
from shiftsynth.dynamics.moments import NoiseModel, WeightedNoise, weighted_noise
from shiftsynth.dynamics.outputs import OneStep, iter_outputs
from shiftsynth.theory.spectrum import spectrum

__all__ = ["ChunkCache", "ExactMoment", "MomentPrep", "OutputPass", "exact_moment", "output_pass", "prepare_moment"]


@dataclass(frozen=True, slots=True)
class OutputPass:
    """Maxima over all transitions of one abstraction (noise-free outputs).

    Parameters
    ----------
    N : int
    eta : float
        ``max ||F_l(Hbar(x)) - Hbar(succ(x, l))||_inf`` (exact).
    eta_P : float
        The same in the P-norm ``||P^{1/2} .||_2``.
    h1 : float
        ``max E||w||_2^2`` of the one-period noise started at an abstract output
        (upper bound on the q = 2 moment of the noisy/noise-free mismatch).
    out_norm : float
        ``max ||Hbar(x)||_inf``.
    lo, hi : ndarray, shape (n,)
        Bounding box of the outputs.
    nearest : float or None
        ``min ||x0 - Hbar(x)||_inf`` (when an initial state was given).
    nearest_state : int or None
    nearest_P : float or None
        ``min (x0 - Hbar)^T P (x0 - Hbar)``.
    nearest_P_state : int or None
    """

    N: int
    eta: float
    eta_P: float
    h1: float
    out_norm: float
    lo: np.ndarray
    hi: np.ndarray
    nearest: float | None = None
    nearest_state: int | None = None
    nearest_P: float | None = None
    nearest_P_state: int | None = None


@dataclass(frozen=True, slots=True)
class ExactMoment:
    """Result of the exact-moment condition at one N.

    Parameters
    ----------
    a : float
        ``max_l lambda_max(P^{-1} M_l)`` (must be < 1).
    b : float
        ``max ||P^{-1/2} g||`` over transitions.
    k : float
        ``max k`` over transitions.
    c_star : float
        Least invariant level (``inf`` when ``a >= 1``).
    epsilon : float
        ``sqrt(c* / lambda_min(P))``.
    worst_state, worst_letter : int
        The transition that attains ``c*``.
    complete : bool
        False when the sweep stopped early (``stop_above``): then ``c_star`` and ``epsilon`` are only
        lower bounds (the maxima over the states swept), already above the threshold asked for.
    """

    a: float
    b: float
    k: float
    c_star: float
    epsilon: float
    worst_state: int
    worst_letter: int
    complete: bool = True


_DELTA_STEPS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _delta_step(affine: AffineMaps) -> OneStep:
    """The homogeneous one-period maps ``d -> Ad_l d`` (for delta recursion), one per maps (its tables are kept)."""
    if affine not in _DELTA_STEPS:
        zero = AffineMaps(affine.Ad, np.zeros_like(affine.bd), affine.A, np.zeros_like(affine.b), affine.shared)
        _DELTA_STEPS[affine] = OneStep(affine.n_letters, affine.bd.shape[1], zero.step, zero, 0)
    return _DELTA_STEPS[affine]


def _iter_deltas(affine: AffineMaps, x_s, N: int, max_rows: int):
    """Yield ``(start, D)`` with ``D[x] = Phi_{u_2..u_N} (F_{u_1}(x_s) - x_s)``, aligned with outputs.

    With a shared ``Ad`` every state of a ``u_1`` subtree has the same ``D``;
    it is then yielded once per chunk with shape (1, n) and broadcasts.
    """
    L = affine.n_letters
    v = (np.einsum("lij,j->li", affine.Ad, x_s) + affine.bd) - x_s  # (L, n), one per u_1
    if N == 1:
        yield 0, v
        return
    per = L ** (N - 1)
    if affine.shared:
        AdN1 = np.linalg.matrix_power(affine.Ad[0], N - 1)
        block = _block_rows(L, N, max_rows)
        for start in range(0, L**N, block):
            yield start, (AdN1 @ v[start // per])[None, :]
        return
    dstep = _delta_step(affine)
    for u1 in range(L):
        for start, D in iter_outputs(dstep, v[u1], N - 1, max_rows=max_rows):
            yield u1 * per + start, D


def _block_rows(L: int, N: int, max_rows: int) -> int:
    """Block size :func:`iter_outputs` uses for ``L^N`` states and ``max_rows``."""
    if L**N <= max_rows:
        return L**N
    s = 0
    while L ** (s + 1) <= max_rows and s < N:
        s += 1
    return L ** max(s, 1)


def _aligned_rows(L: int, N: int, max_rows: int) -> int:
    """Block size of :func:`_aligned`: at most one ``u_1`` subtree, so deltas and outputs share blocks."""
    return min(max_rows, L ** (N - 1) if N > 1 else 1)


def _aligned(onestep: OneStep, x_s, N: int, max_rows: int, outputs: bool = True):
    """Yield aligned ``(start, Y, D)`` chunks of outputs and homogeneous deltas (Y None without ``outputs``)."""
    rows = _aligned_rows(onestep.n_letters, N, max_rows)
    deltas = _iter_deltas(onestep.affine, x_s, N, rows)
    if not outputs:  # the deltas alone (noise-free exact moments need no outputs): half the work
        for start, D in deltas:
            yield start, None, D
        return
    outs = iter_outputs(onestep, x_s, N, max_rows=rows)
    for (s1, Y), (s2, D) in zip(outs, deltas, strict=False):
        assert s1 == s2 and (len(D) == 1 or len(Y) == len(D))
        yield s1, Y, D


class ChunkCache:
    """The aligned ``(start, Y, D)`` chunks of one horizon, kept so that later passes at that horizon reuse them.

    ``check`` evaluates several weights P and several quantities (exact moments, eta, x0's
    nearest outputs) at the same N; the outputs and deltas do not depend on P. The chunks of the
    largest horizon asked so far are kept while they need at most ``limit_bytes``; a smaller
    horizon never evicts a larger one (smaller passes are cheap). The chunks are the very arrays
    a fresh pass would produce, so every result is unchanged.

    Parameters
    ----------
    limit_bytes : int
        Largest size of the kept outputs and deltas together.
    """

    def __init__(self, limit_bytes: int = 128 << 20):
        self.limit_bytes = limit_bytes
        self._key: tuple | None = None
        self._chunks: list = []
        self._outputs = False  # whether the kept chunks hold the outputs too (or only the deltas)

    def aligned(self, onestep: OneStep, x_s: np.ndarray, N: int, max_rows: int, outputs: bool = True):
        """The chunks of :func:`_aligned`, from the cache when the same horizon was swept before.

        ``outputs=False`` asks for the deltas only (Y is then None unless it is kept anyway).
        """
        key = (id(onestep), N, max_rows, x_s.tobytes())
        if key == self._key and (self._outputs or not outputs):
            return self._chunks
        if key == self._key:  # the deltas are kept: add the outputs, in the same blocks
            outs = iter_outputs(onestep, x_s, N, max_rows=_aligned_rows(onestep.n_letters, N, max_rows))
            merged = []
            for (s, _, D), (s2, Y) in zip(self._chunks, outs, strict=True):
                assert s == s2 and (len(D) == 1 or len(Y) == len(D)), "outputs and deltas in the same blocks"
                merged.append((s, Y, D))
            self._chunks = merged
            self._outputs = True
            return self._chunks
        affine = onestep.affine
        assert affine is not None, "passes over outputs and deltas need affine maps"
        size = onestep.n_letters**N * onestep.n * 8 * (1 if affine.shared else 2)
        if size > self.limit_bytes or (self._key is not None and self._key[0] == key[0] and N < self._key[1]):
            return _aligned(onestep, x_s, N, max_rows, outputs)
        self._key, self._chunks = None, []  # drop the old chunks before building the new ones
        self._chunks = list(_aligned(onestep, x_s, N, max_rows, outputs))
        self._key, self._outputs = key, outputs
        return self._chunks

    def clear(self) -> None:
        """Release the kept chunks."""
        self._key, self._chunks = None, []


def _chunks(onestep: OneStep, x_s: np.ndarray, N: int, max_rows: int, cache: ChunkCache | None, outputs: bool = True):
    return _aligned(onestep, x_s, N, max_rows, outputs) if cache is None else cache.aligned(onestep, x_s, N, max_rows, outputs)


def output_pass(
    onestep: OneStep,
    x_s: ArrayLike,
    N: int,
    *,
    P: np.ndarray,
    noise: NoiseModel | None = None,
    x0: ArrayLike | None = None,
    max_rows: int = 1 << 16,
    cache: ChunkCache | None = None,
) -> OutputPass:
    """Compute exact eta, the one-step noise mismatch and x0's nearest outputs.

    Parameters
    ----------
    onestep : OneStep
        Must be affine (linear-type systems).
    x_s : ndarray, shape (n,)
    N : int
    P : ndarray, shape (n, n)
    noise : NoiseModel, optional
    x0 : ndarray, shape (n,), optional
    max_rows : int
    cache : ChunkCache, optional
        Where the outputs of this horizon are kept for later passes.

    Returns
    -------
    OutputPass
    """
    affine = onestep.affine
    L, n = affine.n_letters, affine.bd.shape[1]
    R = np.linalg.cholesky(P)
    eye_w = weighted_noise(noise, np.eye(n)) if noise is not None and not noise.zero else None
    eta = eta_P = h1 = out_norm = 0.0
    lo = np.full(n, np.inf)
    hi = np.full(n, -np.inf)
    best = (np.inf, -1)
    bestP = (np.inf, -1)
    for start, Y, D in _chunks(onestep, np.asarray(x_s, float), N, max_rows, cache):
        Yt = np.ascontiguousarray(Y.T)  # reductions along contiguous rows: far faster than over a short last axis
        lo = np.minimum(lo, Yt.min(axis=1))
        hi = np.maximum(hi, Yt.max(axis=1))
        out_norm = max(out_norm, float(np.abs(Yt).max()))
        for l in range(L):
            if l == 0 or not affine.shared:  # one drift matrix: every letter gives the same deltas
                delta = D @ affine.Ad[l].T
                eta = max(eta, float(np.abs(delta).max()))
                eta_P = max(eta_P, float(np.sqrt(np.max(np.sum((delta @ R) ** 2, axis=1)))))
            if eye_w is not None:
                YQt = eye_w.Q[l] @ Yt
                h1 = max(h1, float(np.max(np.sum(YQt * Yt, axis=0) + 2 * (eye_w.q[l] @ Yt))) + float(eye_w.r[l]))
        if x0 is not None:
            diff = Yt - np.asarray(x0, float)[:, None]
            dinf = np.abs(diff).max(axis=0)
            i = int(np.argmin(dinf))
            if dinf[i] < best[0]:
                best = (float(dinf[i]), start + i)
            dR = R.T @ diff
            dP = np.sum(dR * dR, axis=0)
            i = int(np.argmin(dP))
            if dP[i] < bestP[0]:
                bestP = (float(dP[i]), start + i)
    return OutputPass(
        N,
        eta,
        eta_P,
        h1,
        out_norm,
        lo,
        hi,
        best[0] if x0 is not None else None,
        best[1] if x0 is not None else None,
        bestP[0] if x0 is not None else None,
        bestP[1] if x0 is not None else None,
    )


def contraction_a(affine: AffineMaps, noise: NoiseModel, P: np.ndarray) -> float:
    """``max_l lambda_max(P^{-1} (Ad_l^T P Ad_l + Q_l))``."""
    wn = weighted_noise(noise, P)
    a, seen = 0.0, set()
    for l in range(affine.n_letters):
        key = affine.Ad[l].tobytes() + wn.Q[l].tobytes()
        if key in seen:  # letters sharing Ad and the noise weight have the same a
            continue
        seen.add(key)
        M = affine.Ad[l].T @ P @ affine.Ad[l] + wn.Q[l]
        a = max(a, float(pencil_eigvalsh(0.5 * (M + M.T), P)[-1]))
    return a


@dataclass(frozen=True, slots=True, eq=False)
class MomentPrep:
    """What :func:`exact_moment` computes from P alone (kept across horizons: O(n^3) each).

    Parameters
    ----------
    a : float
        ``max_l lambda_max(P^{-1} M_l)``.
    lmin : float
        ``lambda_min(P)``.
    wn : WeightedNoise
    Rinv : ndarray, shape (n, n)
        ``P^-1 = Rinv^T Rinv``.
    """

    a: float
    lmin: float
    wn: WeightedNoise
    Rinv: np.ndarray


def prepare_moment(affine: AffineMaps, noise: NoiseModel, P: np.ndarray) -> MomentPrep:
    """The horizon-independent part of :func:`exact_moment` for a weight P."""
    P = np.asarray(P, float)
    a = contraction_a(affine, noise, P)
    Rinv = lower_inverse(np.linalg.cholesky(P))
    return MomentPrep(a, float(spectrum(P)[0]), weighted_noise(noise, P), Rinv)


def exact_moment(
    onestep: OneStep,
    x_s: ArrayLike,
    N: int,
    *,
    P: np.ndarray,
    noise: NoiseModel,
    max_rows: int = 1 << 16,
    prep: MomentPrep | None = None,
    cache: ChunkCache | None = None,
    stop_above: float | None = None,
) -> ExactMoment:
    """Evaluate the exact-moment invariance condition (docs/theory.md) at horizon N.

    Parameters
    ----------
    onestep : OneStep
        Affine maps (linear-type systems).
    x_s : ndarray, shape (n,)
    N : int
    P : ndarray, shape (n, n)
        Any positive definite weight (it need not be the LMI certificate).
    noise : NoiseModel
    max_rows : int
    prep : MomentPrep, optional
        :func:`prepare_moment` of the same P and noise (computed when omitted).
    cache : ChunkCache, optional
        Where the outputs and deltas of this horizon are kept for later passes.
    stop_above : float, optional
        Stop the sweep as soon as eps is known to exceed this value (the result is then marked
        incomplete): a search for the smallest eps need not finish a candidate that has lost.

    Returns
    -------
    ExactMoment
    """
    affine = onestep.affine
    assert affine is not None, "exact_moment needs affine maps"
    P = np.asarray(P, float)
    prep = prepare_moment(affine, noise, P) if prep is None else prep
    a, lmin = prep.a, prep.lmin
    if a >= 1:
        return ExactMoment(a, np.inf, np.inf, np.inf, np.inf, -1, -1)
    wn, Rinv = prep.wn, prep.Rinv  # P^-1 = Rinv^T Rinv
    if affine.shared and not np.any(wn.Q) and not np.any(wn.q):
        return _exact_moment_state_free(affine, np.asarray(x_s, float), N, P, wn, a, lmin, Rinv)
    # eps = s / sqrt(lmin): stop once s exceeds the threshold's s (a relative margin keeps equal eps complete)
    s_stop = None if stop_above is None or not np.isfinite(stop_above) else stop_above * math.sqrt(lmin) * (1 + 1e-9)
    q_shared = all(np.array_equal(wn.Q[l], wn.Q[0]) for l in range(affine.n_letters))
    need_Y = (affine.shared and q_shared) or any(np.any(q) for q in wn.q) or not all(wn.Q_zero)  # as _moment_sweep reads Y
    chunks = _chunks(onestep, np.asarray(x_s, float), N, max_rows, cache, outputs=need_Y)
    best = _moment_sweep(chunks, affine, P, wn, a, Rinv, s_stop)
    s, state, letter, bmax, kmax, complete = best
    c = s * s
    return ExactMoment(a, bmax, kmax, c, float(np.sqrt(c / lmin)), state, letter, complete)


def _moment_sweep(chunks, affine: AffineMaps, P, wn: WeightedNoise, a: float, Rinv, s_stop: float | None = None) -> list:
    """``[max sqrt(c_i), its state, its letter, max b, max k, complete]`` over the chunks of one horizon.

    With ``s_stop``, the sweep ends as soon as the maximum exceeds it, after a letter or a chunk that
    leaves work undone (``complete`` False).
    """
    L = affine.n_letters
    q_shared = all(np.array_equal(wn.Q[l], wn.Q[0]) for l in range(L))
    q_zero = [not np.any(wn.q[l]) for l in range(L)]
    # without a linear noise term 2 q^T h + r is r at every state (the same float: 2 (+-0) + r); g needs no + q
    lin_const = [2 * np.float64(0.0) + wn.r[l] for l in range(L)]
    # per letter, once: M_l = Ad^T P Ad and G_l = P^-1/2 M_l, so g = M_l d + q and delta^T P delta = d^T M_l d
    # need two products with the deviations d per chunk instead of four
    M = [affine.Ad[l].T @ P @ affine.Ad[l] for l in range(L)]
    M = [(m + m.T) / 2 for m in M]
    G = [Rinv @ m for m in M]
    Rq = [Rinv @ wn.q[l] for l in range(L)]
    best = [-1.0, -1, -1, 0.0, 0.0, True]
    for start, Y, D in chunks:
        if s_stop is not None and best[0] > s_stop:
            best[5] = False
            break
        shared_D = q_shared and len(D) == 1
        # transposed layout: reductions over the n state components become n row additions
        Yt = np.ascontiguousarray(Y.T) if shared_D or not all(q_zero) or not all(wn.Q_zero) else None
        if shared_D:
            YQt = wn.Q[0] @ Yt
            hQh = np.sum(YQt * Yt, axis=0)
            W = Rinv @ YQt
            WW = np.sum(W * W, axis=0)
        for l in range(L):
            Ad = affine.Ad[l]
            lin_q = lin_const[l] if q_zero[l] else 2 * (wn.q[l] @ Yt) + wn.r[l]
            if shared_D or not wn.Q_zero[l]:
                delta = D @ Ad.T  # (1, n) for a shared Ad, else (M, n)
                Pd = delta @ P
            if shared_D:
                c = Rinv @ (Pd[0] @ Ad + wn.q[l])
                b2 = WW + 2 * (c @ W) + c @ c
                k = float(Pd[0] @ delta[0]) + hQh + lin_q
            elif wn.Q_zero[l]:  # no state-dependent noise: g = M_l d + q, k without the h^T Q h term
                gR = D @ G[l].T if q_zero[l] else D @ G[l].T + Rq[l]  # rows P^-1/2 g
                b2 = np.einsum("ij,ij->i", gR, gR)
                k = np.einsum("ij,ij->i", D @ M[l], D) + lin_q
            else:
                Ql = wn.Q[l]
                YQl = Ql @ Yt
                gt = (Pd @ Ad + wn.q[l]).T + YQl
                gR = Rinv @ gt
                b2 = np.sum(gR * gR, axis=0)
                k = np.sum(Pd * delta, axis=1) + np.sum(YQl * Yt, axis=0) + lin_q
            b = np.sqrt(np.maximum(b2, 0.0))
            sv = (b + np.sqrt(np.maximum(b2 + (1 - a) * k, 0.0))) / (1 - a)
            i = int(np.argmax(sv))
            if sv[i] > best[0]:
                best[0], best[1], best[2] = float(sv[i]), start + i, l
            best[3] = max(best[3], float(b.max()))
            best[4] = max(best[4], float(np.max(k)))
            if s_stop is not None and l < L - 1 and best[0] > s_stop:
                best[5] = False  # lost already: the chunk's other letters (and the next chunks) cannot lower it
                return best
    return best


def _exact_moment_state_free(affine: AffineMaps, x_s, N: int, P, wn: WeightedNoise, a: float, lmin: float, Rinv) -> ExactMoment:
    """The exact-moment condition when the noise weight does not depend on the state (additive or no noise).

    With ``Q = 0`` and ``q = 0``, ``g = Ad^T P delta`` and ``k = delta^T P delta + r`` depend on
    the state only through ``delta = Ad^N (Ad x_s + bd_{u_1} - x_s)`` (shared ``Ad``): the
    maximum over all ``L^N`` states is a maximum over the ``L`` first letters and the ``L``
    letters applied, O(L^2 n^2) instead of a pass over the outputs.
    """
    L = affine.n_letters
    Ad = affine.Ad[0]
    v = (x_s @ Ad.T + affine.bd) - x_s  # (L, n): F_{u_1}(x_s) - x_s
    for _ in range(N):
        v = v @ Ad.T  # delta(u_1) = Ad^N v(u_1); the applied letter does not change it
    gR = (Rinv @ (Ad.T @ (P @ v.T))).T  # rows P^{-1/2} g per u_1
    b = np.sqrt(np.sum(gR * gR, axis=1))  # (L,)
    dPd = np.einsum("li,ij,lj->l", v, P, v)
    k = dPd[:, None] + wn.r[None, :]  # (u_1, letter)
    sv = (b[:, None] + np.sqrt(np.maximum(b[:, None] ** 2 + (1 - a) * k, 0.0))) / (1 - a)
    u1, letter = divmod(int(np.argmax(sv)), L)
    c = float(sv[u1, letter]) ** 2
    return ExactMoment(a, float(b.max()), float(k.max()), c, float(np.sqrt(c / lmin)), u1 * L ** (N - 1), letter)


def output_pass_generic(onestep: OneStep, x_s: ArrayLike, N: int, *, P: np.ndarray, x0: ArrayLike | None = None) -> OutputPass:
    """The same maxima for a nonlinear one-period map (all outputs held in memory).

    ``eta`` here is *numerical*: it is computed with the integrator's maps, whose
    error is controlled by the step-doubling choice of substeps, not bounded.
    ``h1`` is left 0 (the caller uses Lemma 3 for nonlinear systems).
    """
    from shiftsynth.dynamics.outputs import all_outputs

    L = onestep.n_letters
    Y = all_outputs(onestep, np.asarray(x_s, float), N)
    idx = np.arange(len(Y), dtype=np.int64)
    high = L ** (N - 1)
    R = np.linalg.cholesky(P)
    eta = eta_P = 0.0
    for l in range(L):
        succ = (idx % high) * L + l
        delta = onestep.step(Y, l) - Y[succ]
        eta = max(eta, float(np.abs(delta).max()))
        eta_P = max(eta_P, float(np.sqrt(np.max(np.sum((delta @ R) ** 2, axis=1)))))
    near = nearP = (None, None)
    if x0 is not None:
        diff = Y - np.asarray(x0, float)
        dinf = np.abs(diff).max(axis=1)
        i = int(np.argmin(dinf))
        near = (float(dinf[i]), i)
        dP = np.sum((diff @ R) ** 2, axis=1)
        j = int(np.argmin(dP))
        nearP = (float(dP[j]), j)
    return OutputPass(N, eta, eta_P, 0.0, float(np.abs(Y).max()), Y.min(axis=0), Y.max(axis=0), *near, *nearP)
