"""Vectorised text building: millions of lines without a Python loop over them.

A *field* is a pair ``(chars, keep)``: a ``uint8`` matrix with one row per output
record and a boolean mask of the characters that are really there (numbers are
right-aligned in a fixed-width slot, strings left-aligned). Records are built
by concatenating fields column-wise (:func:`record`), records of several kinds
are merged in file order by :func:`interleave`, and :func:`render` keeps the
masked characters, row by row, as one ``bytes`` object. Loops run over digit
positions, distinct strings and chunks only.

Examples
--------
>>> import numpy as np
>>> rec = record(ints(np.array([0, 7, 12])), lit(" : "), table(["a", "loop"], np.array([1, 0, 1])), lit("\\n"))
>>> render(rec).decode()
'0 : loop\\n7 : a\\n12 : loop\\n'
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence

import numpy as np

__all__ = ["chunks", "floats", "fmt_float", "interleave", "ints", "lit", "record", "render", "table"]

Field = tuple[np.ndarray, np.ndarray]
_POW10 = 10 ** np.arange(1, 19, dtype=np.int64)
#: records per chunk of output (a chunk's buffers are about records x line width bytes)
CHUNK_RECORDS = 1 << 20


def fmt_float(x: float) -> str:
    """Shortest text that reads back as ``x`` (``1``, ``0.6``, ``0.30000000000000004``), positional."""
    return np.format_float_positional(float(x), unique=True, trim="-")


def ints(values) -> Field:
    """Decimal integers, right-aligned."""
    v = np.asarray(values, dtype=np.int64).reshape(-1)
    neg = v < 0
    a = np.abs(v)
    nd = 1 + np.searchsorted(_POW10, a, side="right")
    w = int(nd.max(initial=1)) + int(neg.any())
    digits = np.empty((w, v.size), np.uint8)
    # uint32 division is several times faster than int64 division
    a = a.astype(np.uint32) if (a.max(initial=0) < 2**32) else a.astype(np.uint64)
    for k in range(w):
        q = a // 10
        digits[w - 1 - k] = a - q * 10
        a = q
    digits += 48
    width = nd + neg
    keep = np.arange(w)[None, :] >= (w - width)[:, None]
    chars = np.ascontiguousarray(digits.T)
    if neg.any():
        chars[neg, w - 1 - nd[neg]] = ord("-")
    return chars, keep


def table(strings: Sequence[str], index) -> Field:
    """Row ``i`` is ``strings[index[i]]`` (left-aligned)."""
    enc = [s.encode("ascii") for s in strings]
    w = max((len(s) for s in enc), default=0)
    tab = np.zeros((len(enc), max(w, 1)), np.uint8)
    tkeep = np.zeros((len(enc), max(w, 1)), bool)
    for i, s in enumerate(enc):
        tab[i, : len(s)] = np.frombuffer(s, np.uint8)
        tkeep[i, : len(s)] = True
    idx = np.asarray(index, dtype=np.int64).reshape(-1)
    return tab[idx], tkeep[idx]


def floats(values) -> Field:
    """Floats as :func:`fmt_float` writes them (formatted once per distinct value)."""
    uniq, inv = np.unique(np.asarray(values, dtype=np.float64).reshape(-1), return_inverse=True)
    return table([fmt_float(u) for u in uniq], inv)


def lit(text: str, n: int | None = None) -> Field | str:
    """A literal string in every row (``n`` is taken from the other fields when omitted)."""
    if n is None:
        return text
    return table([text], np.zeros(n, np.int64))


def record(*fields, n: int | None = None) -> Field:
    """Concatenate fields column-wise; plain ``str`` arguments are literals (``n`` rows when all are)."""
    if n is None:
        n = next(f[0].shape[0] for f in fields if not isinstance(f, str))
    widths = [len(f) if isinstance(f, str) else f[0].shape[1] for f in fields]
    chars = np.empty((n, sum(widths)), np.uint8)
    keep = np.empty((n, sum(widths)), bool)
    off = 0
    for f, w in zip(fields, widths, strict=True):
        if isinstance(f, str):
            chars[:, off : off + w] = np.frombuffer(f.encode("ascii"), np.uint8)
            keep[:, off : off + w] = True
        else:
            chars[:, off : off + w] = f[0]
            keep[:, off : off + w] = f[1]
        off += w
    return chars, keep


def interleave(fields: Sequence[Field], positions: Sequence[np.ndarray]) -> Field:
    """Merge records of several kinds: record ``i`` of ``fields[k]`` goes to row ``positions[k][i]``."""
    total = sum(f[0].shape[0] for f in fields)
    w = max(f[0].shape[1] for f in fields)
    chars = np.zeros((total, w), np.uint8)
    keep = np.zeros((total, w), bool)
    for (c, k), pos in zip(fields, positions, strict=True):
        chars[pos, : c.shape[1]] = c
        keep[pos, : c.shape[1]] = k
    return chars, keep


def render(f: Field) -> bytes:
    """The kept characters, row by row."""
    chars, keep = f
    return chars[keep].tobytes()


def chunks(ptr: np.ndarray, weight: np.ndarray | None = None, limit: int = CHUNK_RECORDS) -> Iterator[tuple[int, int]]:
    """Split ``0 .. len(ptr) - 1`` items into ranges of about ``limit`` records.

    ``weight[i]`` is the number of records of item ``i`` (default: ``ptr[i + 1] - ptr[i] + 1``).
    """
    n = len(ptr) - 1
    w = np.diff(ptr) + 1 if weight is None else np.asarray(weight)
    cum = np.concatenate([[0], np.cumsum(w)])
    start = 0
    while start < n:
        stop = int(np.searchsorted(cum, cum[start] + limit, side="right")) - 1
        stop = min(max(stop, start + 1), n)
        yield start, stop
        start = stop
