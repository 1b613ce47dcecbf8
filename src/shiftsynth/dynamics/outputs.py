"""Noise-free outputs ``Hbar(x_q)`` of all symbolic states, by prefix recursion.

``Hbar(u_1..u_N)`` is the state reached from ``x_s`` under the inputs
``u_1..u_N``. Level ``k`` of the prefix tree holds the states reached after
``k`` inputs for all ``L^k`` prefixes; level ``k+1`` applies every letter to
every row, and the row-major reshape puts the new letter in the least
significant digit, which is exactly the state encoding of docs/theory.md (conventions).

Outputs are produced in blocks, one per prefix ``p`` of length ``k``, without materialising all
``L^N`` rows. With one shared ``Ad`` a block is ``Ad^(N-k) Y_p + Z_s`` (``Z_s`` the suffix outputs
from 0): one matrix product. Switched maps expand the block level by level from ``Y_p``, all
letters in one product per level with ``[Ad_0^T | ... | Ad_{L-1}^T]`` (a table of the ``L^(N-k)``
suffix products would be larger than the outputs and slower to read).

With one shared ``Ad`` and a large state (``n >= ADDITIVE_FROM``, float64) every output is a sum
``Hbar(u_1..u_N) = Ad^N x_s + sum_i W[N-i, u_i]`` of the N L precomputed vectors
``W[j, v] = Ad^j bd_v``: the tree then costs O(L^N n) additions instead of O(L^N n^2) for
the matrix products of the recursion (the two agree to rounding; below the threshold the
recursion is kept, bit for bit as before).
"""

from __future__ import annotations

import hashlib
import weakref
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np
from numpy.typing import DTypeLike

from shiftsynth.core.spec import Inputs, NonlinearDrift, System
from shiftsynth.dynamics.integrators import drift_field, rk4
from shiftsynth.dynamics.maps import AffineMaps, affine_maps

__all__ = [
    "ADDITIVE_FROM",
    "KeptOutputs",
    "OneStep",
    "all_outputs",
    "iter_output_range",
    "iter_outputs",
    "kept_outputs",
    "one_step",
    "output_blocks",
    "prefix_level",
]

#: state dimension from which outputs of a shared-Ad system are formed as sums of precomputed vectors
ADDITIVE_FROM = 64


@dataclass(frozen=True, slots=True, eq=False)
class OneStep:
    """The noise-free one-period map of every letter.

    Parameters
    ----------
    n_letters : int
    n : int
    step : callable
        ``step(Y, letter) -> Y'`` for ``Y`` of shape (M, n).
    affine : AffineMaps or None
        Set for linear-type systems (exact maps).
    substeps : int
        Integrator substeps per period (0 for exact maps).
    """

    n_letters: int
    n: int
    step: Callable
    affine: AffineMaps | None = None
    substeps: int = 0

    def step_all(self, Y: np.ndarray, dtype=np.float64) -> np.ndarray:
        """Apply every letter to every row; return shape (M * L, n), letter least significant."""
        if self.affine is not None:
            if self.affine.shared:
                Ad, bd = self.affine.Ad.astype(dtype), self.affine.bd.astype(dtype)
                out = (Y @ Ad[0].T)[:, None, :] + bd[None, :, :]
            else:
                AdT, bdf = _stacked(self.affine, dtype)
                out = Y @ AdT + bdf  # (M, L n): one product for all letters
            return out.reshape(-1, self.n)
        out = np.stack([self.step(Y, l) for l in range(self.n_letters)], axis=1)
        return out.reshape(-1, self.n).astype(dtype, copy=False)


_STACKED: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _stacked(affine: AffineMaps, dtype) -> tuple[np.ndarray, np.ndarray]:
    """``[Ad_0^T | ... | Ad_{L-1}^T]`` (n, L n) and the bd row (L n,): ``Y @ AdT + bd`` applies every letter at once."""
    key = np.dtype(dtype).str
    per = _STACKED.setdefault(affine, {})
    if key not in per:
        AdT = np.ascontiguousarray(np.concatenate([affine.Ad[l].T for l in range(affine.n_letters)], axis=1)).astype(dtype)
        per[key] = (AdT, affine.bd.reshape(-1).astype(dtype))
    return per[key]


def _nonlinear_step(system: System, inputs: Inputs, tau: float, substeps: int):
    f = drift_field(system, inputs)
    h = tau / substeps

    def step(Y, letter):
        Y = np.asarray(Y, float)
        if system.time == "discrete":
            return f(Y, letter)
        return rk4(f, Y, letter, h, substeps)

    return step


def one_step(
    system: System, inputs: Inputs, tau: float, *, substeps: int | None = None, tol: float = 1e-10, probe: np.ndarray | None = None
) -> OneStep:
    """Build the one-period map of every letter.

    Parameters
    ----------
    system : System
    inputs : Inputs
    tau : float
    substeps : int, optional
        RK4 substeps for nonlinear continuous-time drifts; chosen by step
        doubling (to relative accuracy ``tol`` on ``probe``) when omitted.
    tol : float
    probe : ndarray, shape (M, n), optional
        Points used to choose the substeps (default: the origin).

    Returns
    -------
    OneStep
    """
    L = inputs.n_letters
    if not isinstance(system.drift, NonlinearDrift):
        maps = affine_maps(system, inputs, tau)
        return OneStep(L, system.n, maps.step, maps, 0)
    if system.time == "discrete":
        return OneStep(L, system.n, _nonlinear_step(system, inputs, tau, 1), None, 1)
    probe = np.zeros((1, system.n)) if probe is None else np.atleast_2d(probe)
    if substeps is None:
        substeps = 4
        while substeps < 1 << 14:
            a = _nonlinear_step(system, inputs, tau, substeps)
            b = _nonlinear_step(system, inputs, tau, 2 * substeps)
            err = max(np.abs(a(probe, l) - b(probe, l)).max() / (1 + np.abs(b(probe, l)).max()) for l in range(L))
            if err < tol:
                break
            substeps *= 2
        substeps *= 2
    return OneStep(L, system.n, _nonlinear_step(system, inputs, tau, substeps), None, substeps)


def _additive(onestep: OneStep, dtype: DTypeLike) -> bool:
    aff = onestep.affine
    return aff is not None and aff.shared and onestep.n >= ADDITIVE_FROM and np.dtype(dtype) == np.float64


def _digit_vectors(onestep: OneStep, x_s: np.ndarray, N: int) -> tuple[np.ndarray, np.ndarray]:
    """``Ad^N x_s`` and ``W[j, v] = Ad^j bd_v`` for j < N (shared Ad)."""
    aff = onestep.affine
    assert aff is not None
    Ad = aff.Ad[0]
    W = np.empty((N, aff.n_letters, onestep.n))
    y = aff.bd.copy()
    x = np.asarray(x_s, float).copy()
    for j in range(N):
        W[j] = y
        y = y @ Ad.T
        x = Ad @ x
    return x, W


def _sum_digits(W: np.ndarray, N: int, first: int, last: int, base: np.ndarray) -> np.ndarray:
    """All outputs contributed by digits ``first..last`` (1-based, most significant first) on top of ``base`` (rows)."""
    Y = base
    for i in range(first, last + 1):
        Y = (Y[:, None, :] + W[N - i][None, :, :]).reshape(-1, W.shape[2])
    return Y


def prefix_level(onestep: OneStep, x_s: np.ndarray, k: int, dtype: DTypeLike = np.float64) -> np.ndarray:
    """Return the outputs of all ``L^k`` prefixes of length ``k`` (shape (L^k, n))."""
    if _additive(onestep, dtype) and k > 0:
        xk, W = _digit_vectors(onestep, x_s, k)
        return _sum_digits(W, k, 1, k, xk[None, :])
    Y = np.asarray(x_s, dtype=dtype)[None, :]
    for _ in range(k):
        Y = onestep.step_all(Y, dtype)
    return Y


_TABLES: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _suffix_tables(affine: AffineMaps, n: int, levels: int, dtype):
    """``Ad^levels`` and ``Z_s`` for all suffixes of length ``levels`` (one drift matrix; kept per maps)."""
    key = (n, levels, np.dtype(dtype).str)
    per_maps = _TABLES.setdefault(affine, {})
    if key not in per_maps:
        per_maps.clear()  # one size at a time
        per_maps[key] = _build_suffix_tables(affine, n, levels, dtype)
    return per_maps[key]


def _build_suffix_tables(affine: AffineMaps, n: int, levels: int, dtype):
    """The shared matrix ``Ad^levels`` and ``Z_s`` for every suffix s of length ``levels`` (one drift matrix)."""
    assert affine.shared, "switched maps are expanded level by level, without suffix tables"
    Z = np.zeros((1, n), dtype=dtype)
    Ad = affine.Ad[0].astype(dtype)
    for _ in range(levels):
        Z = ((Z @ Ad.T)[:, None, :] + affine.bd.astype(dtype)[None]).reshape(-1, n)
    return np.linalg.matrix_power(affine.Ad[0], levels).astype(dtype), Z


def output_blocks(L: int, N: int, max_rows: int = 1 << 21) -> tuple[int, int, int]:
    """How :func:`iter_outputs` cuts ``L^N`` outputs: ``(blocks, rows per block, prefix length k)``.

    Examples
    --------
    >>> output_blocks(3, 12, 1 << 16)
    (9, 59049, 2)
    >>> output_blocks(3, 5, 1 << 16)
    (1, 243, 0)
    """
    total = L**N
    if total <= max_rows:
        return 1, total, 0
    suffix = 0
    while L ** (suffix + 1) <= max_rows and suffix < N:
        suffix += 1
    suffix = max(suffix, 1)
    return L ** (N - suffix), L**suffix, N - suffix


def iter_outputs(
    onestep: OneStep, x_s: np.ndarray, N: int, *, max_rows: int = 1 << 21, dtype: DTypeLike = np.float64
) -> Iterator[tuple[int, np.ndarray]]:
    """Yield ``(first_state, Y)`` blocks covering all ``L^N`` outputs in index order.

    Parameters
    ----------
    onestep : OneStep
    x_s : ndarray, shape (n,)
    N : int
    max_rows : int
        Largest block size (rows).
    dtype : numpy dtype
        float64 (default) or float32.

    Yields
    ------
    first_state : int
    Y : ndarray, shape (rows, n)
    """
    blocks, _, _ = output_blocks(onestep.n_letters, N, max_rows)
    store = _KEPT_PASSES[-1] if _KEPT_PASSES else None
    if store is None or onestep.affine is None:
        yield from iter_output_range(onestep, x_s, N, 0, blocks, max_rows=max_rows, dtype=dtype)
        return
    yield from store.replay(onestep, np.asarray(x_s), N, max_rows, np.dtype(dtype), blocks)


class KeptOutputs:
    """The blocks of the largest complete pass of :func:`iter_outputs`, replayed to the next pass that asks for the same.

    ``synthesize`` sweeps the same outputs in ``check`` (the output pass), in the labels and in the test
    of x0: while a ``KeptOutputs`` is open (:func:`kept_outputs`), the largest complete pass of affine maps
    of at most ``limit_bytes`` is kept (read-only), and a pass with the same maps, source, horizon, block
    size and dtype gets those very arrays, so every result is bit-identical to a fresh pass.

    Parameters
    ----------
    limit_bytes : int
    """

    def __init__(self, limit_bytes: int = 64 << 20) -> None:
        self.limit_bytes = limit_bytes
        self._key: tuple | None = None
        self._blocks: list = []
        self._bytes = 0
        self.hits = 0

    @staticmethod
    def _key_of(onestep: OneStep, x_s: np.ndarray, N: int, max_rows: int, dtype: np.dtype) -> tuple:
        aff = onestep.affine
        assert aff is not None
        digest = hashlib.blake2b(aff.Ad.tobytes() + aff.bd.tobytes(), digest_size=16).digest()
        return (digest, aff.Ad.shape, np.asarray(x_s, float).tobytes(), int(N), int(max_rows), dtype.str)

    def replay(self, onestep: OneStep, x_s: np.ndarray, N: int, max_rows: int, dtype: np.dtype, blocks: int) -> Iterator[tuple[int, np.ndarray]]:
        key = self._key_of(onestep, x_s, N, max_rows, dtype)
        if key == self._key:
            self.hits += 1
            yield from self._blocks
            return
        size = onestep.n_letters**N * onestep.n * dtype.itemsize
        if size > self.limit_bytes or size < self._bytes:  # too large to keep, or smaller than the pass kept
            yield from iter_output_range(onestep, x_s, N, 0, blocks, max_rows=max_rows, dtype=dtype)
            return
        done = []
        for start, Y in iter_output_range(onestep, x_s, N, 0, blocks, max_rows=max_rows, dtype=dtype):
            Y.flags.writeable = False
            done.append((start, Y))
            yield start, Y
        self._key, self._blocks, self._bytes = key, done, size  # reached only when the pass was complete

    def clear(self) -> None:
        """Release the kept blocks."""
        self._key, self._blocks, self._bytes = None, [], 0


_KEPT_PASSES: list[KeptOutputs] = []


@contextmanager
def kept_outputs(limit_bytes: int = 64 << 20) -> Iterator[KeptOutputs]:
    """Keep the largest complete pass over outputs for the passes that follow, until the block ends (see :class:`KeptOutputs`)."""
    store = KeptOutputs(limit_bytes)
    _KEPT_PASSES.append(store)
    try:
        yield store
    finally:
        _KEPT_PASSES.remove(store)
        store.clear()


def iter_output_range(
    onestep: OneStep, x_s: np.ndarray, N: int, first: int, stop: int, *, max_rows: int = 1 << 21, dtype: DTypeLike = np.float64
) -> Iterator[tuple[int, np.ndarray]]:
    """The blocks ``first .. stop - 1`` of :func:`iter_outputs` (see :func:`output_blocks`), the same floats.

    Every block is computed from the same prefix outputs (and suffix table), so a block
    range computed elsewhere (a worker of the Dask backend) is bit-identical to the
    corresponding blocks of one pass.
    """
    L, n = onestep.n_letters, onestep.n
    blocks, block, k = output_blocks(L, N, max_rows)
    if blocks == 1:
        if first < 1 <= stop:
            yield 0, prefix_level(onestep, x_s, N, dtype)
        return
    if _additive(onestep, dtype):
        yield from _iter_additive(onestep, x_s, N, k, first, stop)
        return
    prefixes = prefix_level(onestep, x_s, k, dtype)  # blocks are whole suffix subtrees: one prefix each
    if onestep.affine is not None and onestep.affine.shared:
        Phi, Z = _suffix_tables(onestep.affine, n, N - k, dtype)
        for start in range(first, stop):
            Yp = prefixes[start : start + 1]
            Y = (Yp @ Phi.T)[:, None, :] + Z[None]
            yield start * block, Y.reshape(-1, n)
        return
    # switched maps (and nonlinear ones): level by level from the prefix, every letter in one product per
    # level; 2-3x faster than products with a table of the L^(N-k) suffix matrices, which it does not need
    for start in range(first, stop):
        Y = prefixes[start : start + 1]
        for _ in range(N - k):
            Y = onestep.step_all(Y, dtype)
        yield start * block, Y


def _iter_additive(onestep: OneStep, x_s: np.ndarray, N: int, k: int, first: int, stop: int) -> Iterator[tuple[int, np.ndarray]]:
    """Blocks of :func:`iter_outputs` as sums of digit vectors: prefix part (k digits) plus the suffix table."""
    xN, W = _digit_vectors(onestep, x_s, N)
    heads = _sum_digits(W, N, 1, k, xN[None, :])
    tail = _sum_digits(W, N, k + 1, N, np.zeros((1, onestep.n)))
    block = tail.shape[0]
    for start in range(first, min(stop, heads.shape[0])):
        yield start * block, heads[start][None, :] + tail


def all_outputs(onestep: OneStep, x_s: np.ndarray, N: int, dtype: DTypeLike = np.float64) -> np.ndarray:
    """Return all ``L^N`` noise-free outputs (shape (L^N, n))."""
    return prefix_level(onestep, x_s, N, dtype)
