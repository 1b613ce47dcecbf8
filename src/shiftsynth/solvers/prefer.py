"""The preferred-input objective: maximise the long-run frequency of preferred inputs among winning plays.

Upper bound. Project the winning region W of the product onto the shift graph:
a shift edge ``x -> x'`` is allowed when some ``(q, x)`` in W has its edge into
``x'`` inside W (the edge reads ``out(x)`` and the input's modes). Every winning play projects onto a path of allowed edges. Cut
such a path into blocks of ``h`` steps: each block collects at most ``V_h(s)``
preferred inputs, ``V_h`` the h-step optimum on the allowed graph from the
block's first state. So no winning play starting in a set R closed under
allowed edges has a long-run frequency above ``max_{s in R} V_h(s) / h``, for
every h. Also, summing ``V_h(c) >= w_k(c) + V_{h-k}(c^{+k})`` (``k`` steps along a
best cycle) over the cycle's states shows that ``max_s (V_h(s) - V_{h-k}(s)) / k``
is at least the best cycle mean, for every k; this bound loses the transient
and converges much faster. The bound reported is the minimum of
both over the horizons computed.

Achieved value. The strategy (:mod:`shiftsynth.core.strategy`) picks, among
admissible moves, the one maximising ``weight + V_H(successor)``; with a
*patience* P it postpones pursuing acceptance by up to P steps. Schedules from
the initial state are simulated for several P and the best is kept.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from shiftsynth.solvers.product import ShiftProductArena

import numpy as np

from shiftsynth.solvers.bits import unpack

__all__ = ["bound_step", "preference_values"]

_LOW = np.int16(-30000)
_K = 12  # increments over up to this many steps


def _allowed(arena, W: np.ndarray) -> list[np.ndarray]:
    """Per letter ``a``: shift states (little-endian order) with an allowed edge under ``a``.

    The edge of ``(q, x)`` under ``a`` is allowed when ``(q, x)`` and its successor are winning.
    """
    LW = arena.lift(W)
    out = []
    for a in range(arena.L):
        blk = arena.letter_pre(LW, a) & W
        out.append(unpack(np.bitwise_or.reduce(blk, axis=0)[None], arena.n_x)[0].copy())
    return out


def _reach(arena, start: np.ndarray, allowed: list[np.ndarray]) -> np.ndarray:
    """Shift states (little-endian) reachable from ``start`` along allowed edges.

    While the frontier is small (at most ``n_x / 64`` states) it is followed as an index array;
    then whole-array steps finish the same least fixpoint.
    """
    S = start.copy()
    R, L = arena.R, arena.L
    cap = max(arena.n_x // 64, 1)
    if np.count_nonzero(S) <= cap:
        frontier = np.flatnonzero(S)
        while 0 < len(frontier) <= cap:
            nxt = np.unique(np.concatenate([a * R + frontier[ok[frontier]] // L for a, ok in enumerate(allowed)]))
            frontier = nxt[~S[nxt]]
            S[frontier] = True
        if not len(frontier):
            return S
    return _reach_dense(arena, S, allowed)


def preference_values(
    arena: ShiftProductArena, W: np.ndarray, weight: np.ndarray, *, horizon: int, start_x: np.ndarray | None = None
) -> tuple[np.ndarray, float, int]:
    """Projected value iteration and the block upper bound (implicit arena).

    Parameters
    ----------
    arena : ShiftProductArena
    W : packed winning region
    weight : ndarray of bool, shape (L,)
        Preferred letters.
    horizon : int
    start_x : ndarray of bool, shape (n_x,), optional
        Initial shift states (big-endian); the bound is taken over what they reach.

    Returns
    -------
    V : ndarray of float32, shape (n_x,)
        ``V_H`` per shift state (big-endian order), ``-inf`` outside the projection of W.
    bound : float
    best_h : int

    Notes
    -----
    When every state of the projection of ``W`` has an allowed edge (true of a winning region),
    every ``V_h`` is defined there, ``0 <= V_h <= h`` fits ``int8`` and ``V_h - V_(h-1)`` is 0 or
    1 (extend a best path by one step, or drop its last one). The increments ``V_h - V_(h-k)``
    are then sums of the last ``k`` of these bits, kept as packed bit planes and added as
    bit-sliced counters (:func:`_window_maxima`). The numbers are those of
    :func:`_preference_values_reference`, which runs instead when the premise fails.
    """
    allowed = _allowed(arena, W)
    inW = unpack(np.bitwise_or.reduce(W, axis=0)[None], arena.n_x)[0].copy()
    some = allowed[0].copy()
    for al in allowed[1:]:
        some |= al
    w = np.asarray(weight, bool)
    if np.any(inW & ~some) or w.shape != (arena.L,):
        return _preference_values_reference(arena, W, weight, horizon=horizon, start_x=start_x)
    if start_x is None:
        reach = inW
    else:
        reach = _reach(arena, arena.to_little(np.asarray(start_x, bool)) & inW, allowed)
    if not reach.any():
        return np.full(arena.n_x, -np.inf, np.float32), 0.0, 0
    V, bound, best_h = _iterate(arena, inW, reach, allowed, w.astype(np.int8), min(horizon, 127))
    Vf = np.where(V >= 0, V.astype(np.float32), np.float32(-np.inf))
    return arena.to_big(Vf), float(min(bound, 1.0)), best_h


def _caps(allowed: list[np.ndarray], R: int, L: int) -> list[np.ndarray]:
    """Per letter: ``int8`` caps (127 allowed, -128 not) in column order ``(d, j)`` for ``y = j L + d``."""
    return [np.where(al, np.int8(127), np.int8(-128)).reshape(R, L).T.copy() for al in allowed]


def _step(V: np.ndarray, caps: list[np.ndarray], w: np.ndarray, R: int, L: int) -> np.ndarray:
    """``V_h(j L + d) = max`` over allowed ``a`` of ``w[a] + V_(h-1)(a R + j)`` (``-128`` where none)."""
    cols = np.full((L, R), np.int8(-128))
    tmp = np.empty(R, np.int8)
    for a in range(L):
        M = V[a * R : (a + 1) * R] + w[a]
        for d in range(L):
            np.minimum(M, caps[a][d], out=tmp)
            np.maximum(cols[d], tmp, out=cols[d])
    out = np.empty((R, L), np.int8)
    for d in range(L):
        out[:, d] = cols[d]
    return out.reshape(-1)


def _iterate(arena, inW, reach, allowed, w, horizon: int) -> tuple[np.ndarray, float, int]:
    """The value iteration of :func:`preference_values` on ``int8`` values; returns ``(V_H, bound, best_h)``."""
    R, L = arena.R, arena.L
    caps = _caps(allowed, R, L)
    reach_cap = np.where(reach, np.int8(127), np.int8(-128))
    V = np.where(inW, np.int8(0), np.int8(-128))
    bound, best_h, stable = np.inf, 0, 0
    planes: list[np.ndarray] = []  # packed V_t - V_(t-1) on reach, newest first (at most _K)
    for h in range(1, horizon + 1):
        Vn = _step(V, caps, w, R, L)
        planes = [np.packbits((Vn != V) & reach, bitorder="little"), *planes[: _K - 1]]
        best = int(np.minimum(Vn, reach_cap).max())  # the block bound max V_h / h over reach
        V = Vn
        bound, best_h, stable, done = bound_step(h, best, _window_maxima(planes, min(h - 1, _K)), bound, best_h, stable)
        if done:
            break
    return V, bound, best_h


def bound_step(h: int, best: int, maxima: list[int], bound: float, best_h: int, stable: int) -> tuple[float, int, int, bool]:
    """One step of the block bound: ``min(max V_h / h, min_k inc_k / k)``; returns ``(bound, best_h, stable, done)``.

    Shared by the in-process iteration and the Dask one (:mod:`shiftsynth.solvers.dask_prefer`).
    """
    b = float(best) / h
    for k, inc in enumerate(maxima, start=1):
        b = min(b, float(inc) / k)
    if b < bound - 1e-12:
        bound, best_h, stable = b, h, 0
    else:
        stable += 1
    return bound, best_h, stable, bound <= 0 or stable >= _K


def _window_maxima(planes: list[np.ndarray], kmax: int) -> list[int]:
    """``max`` over positions of ``planes[0] + ... + planes[k-1]`` for ``k = 1 .. kmax`` (bit-sliced counters).

    Each sum exceeds the previous one by at most 1, so only "does some position reach ``best + 1``"
    is asked, as an AND of the counter's planes (or their complements).
    """
    if kmax <= 0:
        return []
    width = kmax.bit_length()
    counter = [np.zeros_like(planes[0]) for _ in range(width)]
    out, best = [], 0
    for k in range(kmax):
        carry = planes[k].copy()
        for c in counter:
            nxt = c & carry
            c ^= carry
            carry = nxt
        target = best + 1
        hit = counter[0].copy() if target & 1 else ~counter[0]
        for i in range(1, width):
            hit &= counter[i] if (target >> i) & 1 else ~counter[i]
        if hit.any():
            best = target
        out.append(best)
    return out


def _reach_dense(arena, start: np.ndarray, allowed: list[np.ndarray]) -> np.ndarray:
    """The first implementation of :func:`_reach` (whole-array steps only), for the reference."""
    S = start.copy()
    R, L = arena.R, arena.L
    while True:
        nxt = np.zeros(arena.n_x, bool)
        for a, ok in enumerate(allowed):
            X = (S & ok).reshape(R, L)
            blk = nxt[a * R : (a + 1) * R]
            for d in range(L):  # OR of the column views: faster than a reduction over a short axis
                blk |= X[:, d]
        Sn = S | nxt
        if np.array_equal(Sn, S):
            return S
        S = Sn


def _preference_values_reference(
    arena: ShiftProductArena, W: np.ndarray, weight: np.ndarray, *, horizon: int, start_x: np.ndarray | None = None
) -> tuple[np.ndarray, float, int]:
    """The first implementation of :func:`preference_values` (int16 values, a history of 12 value arrays).

    Kept as the reference the fast path is tested and benchmarked against, and as the fallback
    where the fast path's premise (the projection of ``W`` is closed under allowed edges) fails.

    Parameters
    ----------
    arena : ShiftProductArena
    W : packed winning region
    weight : ndarray of bool, shape (L,)
        Preferred letters.
    horizon : int
    start_x : ndarray of bool, shape (n_x,), optional
        Initial shift states (big-endian); the bound is taken over what they reach.

    Returns
    -------
    V : ndarray of float32, shape (n_x,)
        ``V_H`` per shift state (big-endian order), ``-inf`` outside the projection of W.
    bound : float
    best_h : int
    """
    allowed = _allowed(arena, W)
    inW = unpack(np.bitwise_or.reduce(W, axis=0)[None], arena.n_x)[0].copy()
    if start_x is None:
        reach = inW
    else:
        reach = _reach_dense(arena, arena.to_little(np.asarray(start_x, bool)) & inW, allowed)
    V = np.where(inW, np.int16(0), _LOW).astype(np.int16)
    bound, best_h = np.inf, 0
    w = np.asarray(weight, np.int16)
    R, L = arena.R, arena.L
    if not reach.any():
        return np.full(arena.n_x, -np.inf, np.float32), 0.0, 0
    # little-endian order: y = j L + u_1, and every state of row j has the successor j + a R under a
    # values below 0 mean "no allowed path": with _LOW = -30000 and h <= 127 they never climb above 0
    allowed2 = [al.reshape(R, L) for al in allowed]
    horizon = min(horizon, 127)
    stable = 0
    history = [V]  # V_{h-1}, V_{h-2}, ... (at most _K of them)
    for h in range(1, horizon + 1):
        Vn = np.full((R, L), _LOW, np.int16)
        for a in range(L):
            M = V[a * R : (a + 1) * R] + w[a]
            np.maximum(Vn, np.broadcast_to(M[:, None], (R, L)), out=Vn, where=allowed2[a])
        Vn = Vn.reshape(-1)
        # two valid bounds: the block bound max V_h / h, and the increment bound max (V_h - V_{h-1})
        # (summing V_h(c) >= w + V_{h-1}(next c) around a best cycle shows some increment is >= its mean)
        b = float(np.max(Vn, where=reach, initial=_LOW)) / h
        ok = reach & (Vn >= 0)
        for k, Vk in enumerate(history, start=1):
            if h - k >= 1:
                inc = np.max(np.subtract(Vn, Vk, dtype=np.int16), where=ok & (Vk >= 0), initial=-1)
                if inc >= 0:
                    b = min(b, float(inc) / k)
        history = [Vn, *history[: _K - 1]]
        V = Vn
        if b < bound - 1e-12:
            bound, best_h, stable = b, h, 0
        else:
            stable += 1
        if bound <= 0 or stable >= _K:
            break
    Vf = np.where(V >= 0, V.astype(np.float32), np.float32(-np.inf))
    return arena.to_big(Vf), float(min(bound, 1.0)), best_h
