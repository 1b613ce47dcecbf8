"""Bit-packed rows for the implicit arena: extraction of bit ranges and spreading of bits.

A *packed row* holds ``n`` booleans as little-endian bits of ``uint64`` words
(bit ``i`` is bit ``i % 64`` of word ``i // 64``); bits at and beyond ``n``
are zero. Every function works on 2-D arrays of rows.

Examples
--------
>>> import numpy as np
>>> B = np.array([[1, 0, 1, 1, 0, 0, 1]], bool)
>>> P = pack(B)
>>> unpack(P, 7).astype(int).tolist()
[[1, 0, 1, 1, 0, 0, 1]]
>>> unpack(bit_range(P, 2, 4), 4).astype(int).tolist()
[[1, 1, 0, 0]]
>>> unpack(spread(pack(np.array([[1, 0, 1]], bool)), 3, 3), 9).astype(int).tolist()
[[1, 1, 1, 0, 0, 0, 1, 1, 1]]
"""

from __future__ import annotations

from functools import cache

import numpy as np

__all__ = ["bit_range", "n_words", "pack", "place", "spread", "unpack", "valid_mask"]


def n_words(n: int) -> int:
    """Words needed for ``n`` bits."""
    return (n + 63) // 64


def pack(B: np.ndarray) -> np.ndarray:
    """Pack boolean rows (shape (m, n)) into uint64 words (shape (m, n_words(n)))."""
    B = np.asarray(B, bool)
    m, n = B.shape
    by = np.packbits(B, axis=1, bitorder="little")
    out = np.zeros((m, n_words(n) * 8), np.uint8)
    out[:, : by.shape[1]] = by
    return out.view(np.uint64)


def unpack(P: np.ndarray, n: int) -> np.ndarray:
    """Unpack rows of words into booleans (shape (m, n))."""
    return np.unpackbits(np.ascontiguousarray(P).view(np.uint8), axis=1, count=n, bitorder="little").view(bool)


def valid_mask(n: int) -> np.ndarray:
    """One row with bits ``0 .. n-1`` set."""
    w = np.full(n_words(n), np.uint64(0xFFFFFFFFFFFFFFFF))
    r = n % 64
    if r:
        w[-1] = np.uint64((1 << r) - 1)
    return w


def bit_range(P: np.ndarray, start: int, length: int) -> np.ndarray:
    """Bits ``start .. start+length-1`` of every row, moved to bit 0 (shape (m, n_words(length)))."""
    m = P.shape[0]
    w0, s = divmod(start, 64)
    nw = n_words(length)
    W = np.zeros((m, nw + 1), np.uint64)
    avail = min(nw + 1, P.shape[1] - w0)
    W[:, :avail] = P[:, w0 : w0 + avail]
    if s:
        out = (W[:, :nw] >> np.uint64(s)) | (W[:, 1 : nw + 1] << np.uint64(64 - s))
    else:
        out = W[:, :nw].copy()
    r = length % 64
    if r:
        out[:, -1] &= np.uint64((1 << r) - 1)
    return out


def place(out: np.ndarray, P: np.ndarray, start: int, length: int) -> None:
    """OR the ``length``-bit rows ``P`` into the rows ``out`` at bit ``start`` (the inverse of :func:`bit_range`).

    ``P`` must have no bits set beyond ``length`` (as every packed row here). Ranges placed
    into a zeroed ``out`` may share boundary words and come in any order.

    Examples
    --------
    >>> out = np.zeros((1, 1), np.uint64)
    >>> place(out, pack(np.array([[1, 1, 0, 1]], bool)), 3, 4)
    >>> unpack(out, 8).astype(int).tolist()
    [[0, 0, 0, 1, 1, 0, 1, 0]]
    """
    w0, s = divmod(start, 64)
    nw = n_words(length)
    end = min(w0 + nw, out.shape[1])
    if s == 0:
        out[:, w0:end] |= P[:, : end - w0]
        return
    out[:, w0:end] |= P[:, : end - w0] << np.uint64(s)
    carry_end = min(w0 + nw + 1, out.shape[1])
    if carry_end > w0 + 1:
        out[:, w0 + 1 : carry_end] |= P[:, : carry_end - w0 - 1] >> np.uint64(64 - s)


@cache
def _spread_table(L: int) -> np.ndarray:
    """Byte ``b`` -> the ``L`` bytes in which each bit of ``b`` is repeated ``L`` times."""
    bits = np.unpackbits(np.arange(256, dtype=np.uint8)[:, None], axis=1, bitorder="little").astype(bool)
    rep = np.repeat(bits, L, axis=1)  # (256, 8 L)
    return np.packbits(rep, axis=1, bitorder="little")  # (256, L)


def _spread_by_table(P: np.ndarray, n: int, L: int) -> np.ndarray:
    """Reference :func:`spread`: a byte table (kept for tests and for ``L`` without a shift plan)."""
    m = P.shape[0]
    nbytes = (n + 7) // 8
    by = np.ascontiguousarray(P).view(np.uint8)[:, :nbytes]
    out_bytes = _spread_table(L)[by].reshape(m, nbytes * L)
    total = n_words(n * L) * 8
    out = np.zeros((m, total), np.uint8)
    k = min(total, out_bytes.shape[1])
    out[:, :k] = out_bytes[:, :k]
    res = out.view(np.uint64)
    r = (n * L) % 64
    if r:
        res[:, -1] &= np.uint64((1 << r) - 1)
    return res


@cache
def _dilate_table(L: int) -> tuple[int, np.ndarray]:
    """``k = min(16, 64 // L)`` and the table: ``k``-bit value ``v`` -> the word with bit ``i`` of ``v`` at bits ``L i .. L i + L - 1``."""
    k = min(16, 64 // L)
    v = np.arange(1 << k, dtype=np.uint64)
    out = np.zeros(1 << k, np.uint64)
    fill = np.uint64((1 << L) - 1)
    for i in range(k):
        out |= (((v >> np.uint64(i)) & np.uint64(1)) * fill) << np.uint64(L * i)
    return k, out


#: input words spread per block (the block's temporaries stay in cache)
_BLOCK = 1 << 16


def _spread_block(src: np.ndarray, out: np.ndarray, L: int) -> None:
    """Spread the 1-D words ``src`` into ``out`` (shape (len(src), L)), ``k`` bits at a time by table."""
    k, table = _dilate_table(L)
    x, y = np.empty_like(src), np.empty_like(src)
    low = np.uint64((1 << k) - 1)
    for start in range(0, 64, k):
        np.right_shift(src, np.uint64(start), out=x)
        x &= low
        np.take(table, x, out=y)
        w, s = divmod(start * L, 64)
        if not s:
            out[:, w] |= y
            continue
        np.left_shift(y, np.uint64(s), out=x)
        out[:, w] |= x
        if s + k * L > 64 and w + 1 < L:
            y >>= np.uint64(64 - s)
            out[:, w + 1] |= y


def spread(P: np.ndarray, n: int, L: int) -> np.ndarray:
    """Repeat every bit ``L`` times: ``out[i] = P[i // L]`` for ``i < n L`` (shape (m, n_words(n L))).

    Word ``w`` of the input becomes words ``L w .. L w + L - 1`` of the output: its bits are cut
    into chunks of ``k = min(16, 64 // L)``, each chunk looked up in a table of dilated words
    (:func:`_dilate_table`) and placed at its offset; blocks of ``2^16`` words keep it in cache.
    """
    m, nw_in = P.shape[0], n_words(n)
    if L == 1:
        res = np.array(P[:, :nw_in], np.uint64, order="C")
    else:
        src = np.ascontiguousarray(P[:, :nw_in]).reshape(-1)
        out = np.zeros((m * nw_in, L), np.uint64)
        for lo in range(0, len(src), _BLOCK):
            hi = min(lo + _BLOCK, len(src))
            _spread_block(src[lo:hi], out[lo:hi], L)
        res = np.ascontiguousarray(out.reshape(m, nw_in * L)[:, : n_words(n * L)])
    r = (n * L) % 64
    if r:
        res[:, -1] &= np.uint64((1 << r) - 1)
    return res
