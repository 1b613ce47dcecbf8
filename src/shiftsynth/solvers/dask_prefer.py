"""The preferred-input values of :mod:`shiftsynth.solvers.prefer` on the Dask arena, chunk by chunk, the same numbers.

:func:`preference_values` there runs a value iteration over shift states
(``int8`` values, allowed-edge caps, bit planes of the last increments). Each of
its steps has the shift's block structure, as ``pre`` has: the value of chunk
``c`` at step ``h`` reads, for each letter ``a``, one piece of chunk
``a L^(M-1) + c // L`` of the values at ``h - 1``; the forward reachability of
the bound reads, for a target chunk, the ``L`` chunks holding its sources. So the
values, caps and planes stay on the workers; per step one small reduction (the
block bound and the window maxima per chunk) comes back. The kernels repeat the
in-process arithmetic operation for operation (``int8`` adds, ``min``, ``max``),
so values, bound and best horizon are identical (``tests/test_dask_backend.py``).
"""

from __future__ import annotations

from functools import partial
from typing import TYPE_CHECKING, Any

import numpy as np

from shiftsynth.solvers.bits import spread, unpack
from shiftsynth.solvers.prefer import _K, _window_maxima, bound_step

if TYPE_CHECKING:
    from shiftsynth.solvers.dask_arena import DaskShiftProductArena

__all__ = ["REACH_STEPS", "dask_preference_values"]

#: forward steps of the reachability between two tests of its fixpoint
REACH_STEPS = 4


# -- chunk kernels (pure functions of chunks) -------------------------------------------------
def _allowed_chunk(W_c, omask_c, *pieces, S2: int, L: int):
    """Per letter ``a``: the chunk's shift states with an allowed edge under ``a`` (bool, shape (L, 1, S))."""
    n_o = omask_c.shape[0]
    out = np.empty((L, 1, S2 * L), bool)
    for a, piece in enumerate(pieces):
        P = spread(piece[:, 0, :], S2, L)
        blk = np.bitwise_or.reduce(P.reshape(-1, n_o, P.shape[-1]) & omask_c[None, :, 0, :], axis=1) & W_c[:, 0, :]
        out[a, 0] = unpack(np.bitwise_or.reduce(blk, axis=0)[None], S2 * L)[0]
    return out


def _in_w_chunk(W_c, *, S: int):
    return unpack(np.bitwise_or.reduce(W_c[:, 0, :], axis=0)[None], S)[0][None, None, :].copy()


def _premise_fails(in_w, allowed) -> bool:
    return bool(np.any(in_w[0, 0] & ~np.any(allowed[:, 0], axis=0)))


def _and(a, b):
    return a & b


def _forward_chunk(*args, a: int, L: int):
    """Targets of the chunk (newest input ``a``) reached in one allowed step from the ``L`` chunks of their sources."""
    reach, allowed = args[:L], args[L:]
    X = np.concatenate([r[0, 0] & al[a, 0] for r, al in zip(reach, allowed, strict=True)]).reshape(-1, L)
    out = X[:, 0].copy()
    for d in range(1, L):  # OR of the column views: faster than a reduction over a short axis (prefer._reach_dense)
        out |= X[:, d]
    return out[None, None, :]


def _start_values(in_w):
    return np.where(in_w, np.int8(0), np.int8(-128))


def _caps_chunk(allowed_c, *, S2: int, L: int):
    """``int8`` caps (127 allowed, -128 not) of the chunk, row ``a L + d`` for the states ``j L + d`` (as ``prefer._caps``)."""
    caps = np.where(allowed_c[:, 0].reshape(L, S2, L), np.int8(127), np.int8(-128))  # (a, j, d)
    return np.ascontiguousarray(caps.transpose(0, 2, 1)).reshape(L * L, 1, S2)


def _step_chunk(caps_c, *pieces, w: np.ndarray, S2: int, L: int):
    """``V_h(j L + d) = max`` over allowed ``a`` of ``w[a] + V_(h-1)(a R + j)`` for the chunk (as ``prefer._step``)."""
    cols = np.full((L, S2), np.int8(-128))
    tmp = np.empty(S2, np.int8)
    for a, piece in enumerate(pieces):
        M = piece[0, 0] + w[a]
        for d in range(L):
            np.minimum(M, caps_c[a * L + d, 0], out=tmp)
            np.maximum(cols[d], tmp, out=cols[d])
    return cols.T.reshape(-1)[None, None, :].copy()


def _value_piece(V_s, *, r: int, S2: int):
    return V_s[:, :, r * S2 : (r + 1) * S2].copy()


def _plane_chunk(Vn, V, reach):
    return np.packbits((Vn[0, 0] != V[0, 0]) & reach[0, 0], bitorder="little")[None, None, :]


def _step_stats(Vn, reach, *planes, kmax: int):
    """``max min(V_h, cap)`` and the window maxima of the chunk."""
    capped = np.where(reach[0, 0], Vn[0, 0], np.int8(-128))  # np.minimum(V_h, reach_cap) of prefer._iterate
    return int(capped.max()), _window_maxima([p[0, 0] for p in planes], kmax)


def _merge_stats(stats):
    best = max(s[0] for s in stats)
    k = len(stats[0][1])
    return best, [max(s[1][i] for s in stats) for i in range(k)]


# -- the iteration -------------------------------------------------------------------------------
def _per_chunk(remote, op, fn, deps, rows=1, dtype=bool, width=None, key=None):
    """A collection whose chunk ``c`` is ``fn(*[key(d, c) for d in deps])`` (default: the chunk ``c`` of each)."""
    from shiftsynth.solvers.dask_arena import _key

    key = key or (lambda d, c: [_key(d, c)])
    return remote.keep(
        remote._collection(op, (rows,), lambda c: (fn, *[k for d in deps for k in key(d, c)]), deps, dtype=dtype, width=width or remote.S)
    )


def _allowed(remote, W):
    from shiftsynth.solvers.dask_arena import _key

    pieces = remote._pieces(remote.keep(remote.lift(W)))
    fn = partial(_allowed_chunk, S2=remote.S2, L=remote.L)

    def task(c):
        return (fn, _key(W, c), _key(remote._omask, c), *[_key(pieces, s) for s in remote._sources(c)])

    return remote.keep(remote._collection("allowed", (remote.L,), task, [W, remote._omask, pieces], dtype=bool, width=remote.S))


def _reach(remote, start, allowed):
    """Shift states reachable from ``start`` along allowed edges (the least fixpoint of ``prefer._reach``)."""
    from shiftsynth.solvers.dask_arena import _key

    L, pb = remote.L, remote.per_block

    def forward(S):
        def task(t):
            a = t // pb
            src = [(t - a * pb) * L + r for r in range(L)]
            return (partial(_forward_chunk, a=a, L=L), *[_key(S, s) for s in src], *[_key(allowed, s) for s in src])

        return remote.keep(S | remote._collection("forward", (1,), task, [S, allowed], dtype=bool, width=remote.S))

    S = start
    while True:  # the fixpoint is monotone: test it every REACH_STEPS steps (one round trip), the steps run ahead
        prev = S
        for _ in range(REACH_STEPS):
            S = forward(S)
        if remote.equal(S, prev):
            return S


def _iterate(remote, in_w, reach, allowed, w: np.ndarray, horizon: int):
    """``prefer._iterate`` on chunks; returns ``(V_H collection, bound, best_h)``."""
    from shiftsynth.solvers.dask_arena import _key

    L = remote.L
    V = _per_chunk(remote, "values", _start_values, [in_w], dtype=np.int8)
    caps = _per_chunk(remote, "caps", partial(_caps_chunk, S2=remote.S2, L=L), [allowed], rows=L * L, dtype=np.int8, width=remote.S2)
    step = partial(_step_chunk, w=w, S2=remote.S2, L=L)
    pieces = [partial(_value_piece, r=r, S2=remote.S2) for r in range(L)]
    bound, best_h, stable = np.inf, 0, 0
    planes: list = []
    for h in range(1, horizon + 1):
        Vp = remote.keep(
            remote._collection(
                "vpieces", (1,), lambda i, V=V: (pieces[i % L], _key(V, i // L)), [V], dtype=np.int8, width=remote.S2, n=remote.n_c * L
            )
        )
        Vn = remote.keep(
            remote._collection(
                "values",
                (1,),
                lambda c, Vp=Vp: (step, _key(caps, c), *[_key(Vp, s) for s in remote._sources(c)]),
                [caps, Vp],
                dtype=np.int8,
                width=remote.S,
            )
        )
        plane = _per_chunk(remote, "plane", _plane_chunk, [Vn, V, reach], dtype=np.uint8, width=-(-remote.S // 8))
        planes = [plane, *planes[: _K - 1]]
        best, maxima = remote._reduce(partial(_step_stats, kmax=min(h - 1, _K)), _merge_stats, Vn, reach, *planes)
        V = Vn
        bound, best_h, stable, done = bound_step(h, best, maxima, bound, best_h, stable)
        if done:
            break
    return V, bound, best_h


def dask_preference_values(
    remote: DaskShiftProductArena, W: Any, weight: np.ndarray, *, horizon: int, start_x: np.ndarray | None = None
) -> tuple[np.ndarray, float, int] | None:
    """:func:`shiftsynth.solvers.prefer.preference_values` on a Dask arena (``W`` its chunked winning region).

    Returns
    -------
    tuple or None
        ``(V, bound, best_h)`` as the in-process function returns them; None when the
        fast path's premise fails (a state of the projection of ``W`` without an allowed
        edge, never for a winning region), for the caller's in-process fallback.
    """
    L = remote.L
    w = np.asarray(weight, bool)
    allowed = _allowed(remote, W)
    in_w = _per_chunk(remote, "in-w", partial(_in_w_chunk, S=remote.S), [W])
    if w.shape != (L,) or remote._reduce(_premise_fails, any, in_w, allowed):
        return None
    if start_x is None:
        reach = in_w
    else:
        start = remote._scattered("start", remote.local.to_little(np.asarray(start_x, bool)).reshape(1, remote.n_c, remote.S))
        reach = _reach(remote, remote.keep(_per_chunk(remote, "start-in-w", _and, [start, in_w])), allowed)
    if not remote.any(reach):
        return np.full(remote.n_x, -np.inf, np.float32), 0.0, 0
    V, bound, best_h = _iterate(remote, in_w, reach, allowed, w.astype(np.int8), min(horizon, 127))
    Vl = np.concatenate([chunk.reshape(-1) for chunk in _chunks_in_order(remote, V)])
    Vf = np.where(Vl >= 0, Vl.astype(np.float32), np.float32(-np.inf))
    return remote.local.to_big(Vf), float(min(bound, 1.0)), best_h


def _chunks_in_order(remote, V):
    from distributed import futures_of

    by_chunk = {f.key[-2]: f for f in futures_of(remote.keep(V))}
    for c in range(remote.n_c):
        yield by_chunk[c].result()
