"""Chunk kernels of the Dask arena: pure functions of one chunk of bit rows (and the chunks it depends on).

The Dask arena (:mod:`shiftsynth.solvers.dask_arena`) cuts the little-endian
shift states ``y`` into ``L^M`` chunks of ``S = L^k`` consecutive states; chunk
``c`` holds states ``[c S, (c + 1) S)`` as its own packed words (bit ``i`` of
chunk ``c`` is state ``c S + i``). Because ``S`` divides the block length
``R = L^(N-1)``, every chunk lies inside one target block (one newest input),
and the ``S / L`` block positions a chunk's ``pre`` needs are, for each letter,
one sub-range of one chunk. These kernels run on the workers; each does for one
chunk exactly what :class:`~shiftsynth.solvers.product.ShiftProductArena` does
for the whole row, so the results agree bit for bit.

Shapes: a state or edge chunk is ``(rows, 1, n_words(S))``; a choice chunk is
``(n_e, C, 1, n_words(S / L))``.
"""

from __future__ import annotations

import numpy as np

from shiftsynth.solvers.bits import bit_range, pack, spread, unpack, valid_mask
from shiftsynth.solvers.product import combine_choices, reduce_choices

__all__ = [
    "choice_chunk",
    "const_chunk",
    "differs",
    "edge_valid_chunk",
    "first_choice_chunk",
    "full_edges_chunk",
    "lift_chunk",
    "marked_chunk",
    "output_mask_chunk",
    "piece",
    "popcount",
    "pre_chunk",
    "state_chunk",
    "total",
    "union",
]


def const_chunk(*, rows: np.ndarray, S: int) -> np.ndarray:
    """The chunk of a state set that is full on the rows ``rows`` (bool, shape (n_q,)) and empty elsewhere."""
    out = np.zeros((len(rows), 1, valid_mask(S).size), np.uint64)
    out[np.asarray(rows, bool), 0] = valid_mask(S)
    return out


def differs(*chunks: np.ndarray) -> bool:
    """Whether the chunks differ pairwise (``A1, B1, A2, B2, ...``); one chunk: whether it has a bit set."""
    if len(chunks) == 1:
        return bool(np.any(chunks[0]))
    return any(not np.array_equal(a, b) for a, b in zip(chunks[::2], chunks[1::2], strict=True))


def popcount(A_c: np.ndarray) -> int:
    """Bits set in a chunk."""
    return int(np.bitwise_count(A_c).sum())


def union(flags: list) -> bool:
    """Whether any of the per-chunk flags is set."""
    return any(flags)


def total(counts: list) -> int:
    """The sum of per-chunk counts."""
    return int(sum(counts))


def output_mask_chunk(o_c: np.ndarray, *, n_o: int) -> np.ndarray:
    """Per output valuation, the states of the chunk with it (shape (n_o, 1, words)) from the chunk's output index."""
    o_c = np.asarray(o_c).reshape(-1)
    return pack(o_c[None, :] == np.arange(n_o)[:, None])[:, None, :]


def edge_valid_chunk(*o_sources: np.ndarray, n_o: int, L: int) -> np.ndarray:
    """Per output valuation, the targets of the chunk that have a source with it (shape (n_o, 1, words)).

    ``o_sources`` are the output indices of the ``L`` state chunks holding the sources
    (block positions ``j`` of the chunk's targets have sources ``j L .. j L + L - 1``).
    """
    o_src = np.concatenate([np.asarray(o).reshape(-1) for o in o_sources]).reshape(-1, L)
    some = np.zeros((n_o, o_src.shape[0]), bool)
    for d in range(L):
        some[o_src[:, d], np.arange(o_src.shape[0])] = True
    return pack(some)[:, None, :]


def lift_chunk(Z_c: np.ndarray, *, idx: np.ndarray) -> np.ndarray:
    """Edges into the chunk: row ``(q, o)`` is ``Z[delta[q, o | mode(a)]]`` with ``a`` the chunk's newest input.

    ``idx`` (shape (n_q, n_o)) holds ``delta[q, o | mode(a)]`` for the chunk's letter.
    """
    n_q, n_o = idx.shape
    return Z_c[idx].reshape(n_q * n_o, 1, Z_c.shape[-1])


def marked_chunk(*, test: np.ndarray, S: int) -> np.ndarray:
    """Edge rows ``(q, o)`` full where ``test[q, o]`` holds for the chunk's letter, else empty."""
    n_q, n_o = test.shape
    out = np.zeros((n_q * n_o, 1, valid_mask(S).size), np.uint64)
    out[test.reshape(-1), 0] = valid_mask(S)
    return out


def full_edges_chunk(evalid_c: np.ndarray, *, n_q: int) -> np.ndarray:
    """Every existing edge into the chunk: row ``(q, o)`` is the chunk's edge-valid row of ``o``."""
    n_o = evalid_c.shape[0]
    return np.broadcast_to(evalid_c[None], (n_q, n_o, 1, evalid_c.shape[-1])).reshape(n_q * n_o, 1, -1).copy()


def piece(U_s: np.ndarray, *, r: int, S2: int) -> np.ndarray:
    """Sub-range ``r`` (bits ``r S2 .. (r+1) S2 - 1``) of a chunk, as its own words (shape (rows, 1, n_words(S2)))."""
    return bit_range(U_s[:, 0, :], r * S2, S2)[:, None, :]


def choice_chunk(*args: np.ndarray, C: int, E: int, quant: str, has_domain: bool) -> np.ndarray:
    """Per edge row and controlled mode: ``all``/``any`` of the present environment edges in ``U``.

    ``args`` are the ``L`` pieces (:func:`piece`) of ``U`` holding the chunk's block
    positions for letters ``0 .. L-1``, then, with ``has_domain``, the same ``L``
    pieces of the domain. The per-letter combination is that of
    :meth:`ShiftProductArena.choice_pre`.
    """
    L = C * E
    us = [u[:, 0, :] for u in args[:L]]
    ds = [d[:, 0, :] for d in args[L:]] if has_domain else None
    out = combine_choices(us.__getitem__, None if ds is None else ds.__getitem__, C, E, quant, us[0].shape)
    return out[:, :, None, :]


def _collapse(P: np.ndarray, omask_c: np.ndarray) -> np.ndarray:
    n_o = omask_c.shape[0]
    P3 = P.reshape(-1, n_o, P.shape[-1]) & omask_c[None, :, 0, :]
    return np.bitwise_or.reduce(P3, axis=1)


def state_chunk(V_c: np.ndarray, *rest: np.ndarray, quant: str, S2: int, L: int, has_domain: bool) -> np.ndarray:
    """States of the chunk with ``any``/``all`` of their present choices in ``V`` (as :meth:`ShiftProductArena.state_pre`).

    ``rest`` is the choice domain's chunk (with ``has_domain``), then the chunk's output masks.
    """
    D_c = rest[0] if has_domain else None
    omask_c = rest[-1]
    acc = reduce_choices(V_c[:, :, 0, :], None if D_c is None else D_c[:, :, 0, :], quant, S2)
    return _collapse(spread(acc, S2, L), omask_c)[:, None, :]


def first_choice_chunk(good_c: np.ndarray, omask_c: np.ndarray, *, S2: int, L: int) -> np.ndarray:
    """Per state of the chunk: the lowest controlled mode whose choice is in ``good`` (-1 if none), int16 (n_q, 1, S)."""
    C = good_c.shape[1]
    n_q = good_c.shape[0] // omask_c.shape[0]
    out = np.full((n_q, S2 * L), -1, np.int16)
    for c in reversed(range(C)):
        mask = unpack(_collapse(spread(good_c[:, c, 0, :], S2, L), omask_c), S2 * L)
        out[mask] = c
    return out[:, None, :]


def pre_chunk(*args: np.ndarray, S2: int, C: int, E: int, player: str, has_domain: bool) -> np.ndarray:
    """``pre`` for one chunk in one task: :func:`choice_chunk` then :func:`state_chunk` (as :meth:`ShiftProductArena.pre`).

    ``args``: the ``L`` pieces of ``U``, with ``has_domain`` the ``L`` of the
    domain, then the chunk's output masks.
    """
    L = C * E
    omask_c = args[-1]
    choice_q, state_q = ("all", "any") if player == "controller" else ("any", "all")
    ch = choice_chunk(*args[: 2 * L if has_domain else L], C=C, E=E, quant=choice_q, has_domain=has_domain)
    if not has_domain:
        return state_chunk(ch, omask_c, quant=state_q, S2=S2, L=L, has_domain=False)
    dom = choice_chunk(*args[L : 2 * L], C=C, E=E, quant="any", has_domain=False)
    return state_chunk(ch, dom, omask_c, quant=state_q, S2=S2, L=L, has_domain=True)
