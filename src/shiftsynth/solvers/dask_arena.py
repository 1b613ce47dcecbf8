"""The shift product arena on a Dask cluster: chunked bit rows on the workers, the same fixpoints, the same bits.

:class:`DaskShiftProductArena` offers the arena protocol of
:mod:`shiftsynth.solvers._base` on ``dask.array`` collections whose chunks are
the shift-state chunks of :mod:`shiftsynth.solvers.dask_chunks`, so
:mod:`~shiftsynth.solvers.fixpoints` and :mod:`~shiftsynth.solvers.zielonka`
run on it unchanged. Only ``lift`` and ``pre`` need structure: ``lift`` is local
to a chunk (a chunk lies in one target block), and ``pre`` of chunk ``c`` reads,
for each letter ``a``, one sub-range of chunk ``a L^(M-1) + c // L`` (the shift's
block structure: a reduction over the newest input, then a repeat). Every
iterate is persisted on the workers; the client holds only the automaton, the
per-letter tables and one boolean per fixpoint test.

Results agree bit for bit with :class:`~shiftsynth.solvers.product.ShiftProductArena`
(:meth:`DaskShiftProductArena.to_local` converts a set to its packed layout).
"""

from __future__ import annotations

import tempfile
import uuid
from functools import partial

import numpy as np

from shiftsynth.errors import UnsupportedError
from shiftsynth.solvers import dask_chunks as K
from shiftsynth.solvers.bits import n_words, pack, place, unpack, valid_mask
from shiftsynth.solvers.product import ShiftProductArena

__all__ = ["DEFAULT_CHUNK_STATES", "MIN_CHUNK_STATES", "DaskShiftProductArena", "chunk_exponent"]

#: shift states per chunk the default aims at (the largest power of L not above it)
DEFAULT_CHUNK_STATES = 1 << 21
#: no default chunk is smaller than this (unless the whole arena is)
MIN_CHUNK_STATES = 1 << 16


def chunk_exponent(L: int, N: int, chunk_states: int | None = None) -> int:
    """The ``k`` of chunks of ``L^k`` states, ``1 <= k <= N - 1``: the largest with ``L^k <= chunk_states``.

    By default (``chunk_states`` None) the target is :data:`DEFAULT_CHUNK_STATES`, and
    ``k`` grows until a chunk has at least :data:`MIN_CHUNK_STATES` states where N allows
    (many letters); an explicit ``chunk_states`` is taken as given.

    Examples
    --------
    >>> chunk_exponent(3, 16), chunk_exponent(3, 10), chunk_exponent(3, 10, 3**6), chunk_exponent(3000, 4)
    (13, 9, 6, 2)
    """
    if N < 2:
        raise UnsupportedError(f"the Dask backend needs N >= 2 (chunks of L^k states with 1 <= k <= N - 1); got N = {N}")
    target = DEFAULT_CHUNK_STATES if chunk_states is None else int(chunk_states)
    k = 1
    while k + 1 <= N - 1 and L ** (k + 1) <= target:
        k += 1
    while chunk_states is None and L**k < MIN_CHUNK_STATES and k + 1 <= N - 1:
        k += 1
    return k


def _key(arr, c: int) -> tuple:
    """Key of chunk ``c`` (along the chunk axis, the second-to-last) of a collection with one chunk on every other axis."""
    return (arr.name,) + (0,) * (arr.ndim - 2) + (c, 0)


class DaskShiftProductArena:
    """The product arena of :class:`ShiftProductArena`, with every set chunked over shift states on a Dask cluster.

    Parameters
    ----------
    local : ShiftProductArena
        The in-process arena of the same product (its tables; its bit rows are not used).
    client : distributed.Client
    chunk_states : int, optional
        Shift states per chunk (rounded down to a power of ``L``; default about 2^21).

    Notes
    -----
    A state set is an array of shape ``(n_q, n_chunks, words)``, an edge set
    ``(n_e, n_chunks, words)``, a choice set ``(n_e, C, n_chunks, words / L)``;
    each has one chunk per shift-state chunk.
    """

    def __init__(self, local: ShiftProductArena, client, *, chunk_states: int | None = None) -> None:
        import dask.array as da

        self._da = da
        self.local, self.client = local, client
        self.n_q, self.n_o, self.n_e, self.n_x = local.n_q, local.n_o, local.n_e, local.n_x
        self.L, self.N, self.C, self.E, self.R = local.L, local.N, local.C, local.E, local.R
        self.o_values, self.mode_letter, self.delta_kept = local.o_values, local.mode_letter, local.delta_kept
        self.initial_q = local.initial_q
        self.k = chunk_exponent(self.L, self.N, chunk_states)
        self.S = self.L**self.k
        self.S2 = self.S // self.L
        self.n_c = self.L ** (self.N - self.k)
        self.per_block = self.n_c // self.L
        self.w, self.w2 = n_words(self.S), n_words(self.S2)
        self._valid = valid_mask(self.S)
        self._letter_idx = [self.delta_kept[:, self._letters(m)] for m in self.mode_letter]
        self._omask, self._evalid = self._output_masks()

    # -- building collections ---------------------------------------------------------
    def _letters(self, m) -> np.ndarray:
        """Automaton letters ``o | m`` of every output valuation ``o`` with the mode valuation ``m`` (int64)."""
        return self.o_values.astype(np.int64) | int(m)

    def letter_of(self, c: int) -> int:
        """Newest input (target block) of chunk ``c``."""
        return c // self.per_block

    def _collection(self, op: str, rows: tuple, tasks, deps, dtype=np.uint64, width: int | None = None, n: int | None = None):
        """A collection with chunk ``c`` computed by ``tasks(c)`` (a task tuple); ``rows`` the leading shape.

        ``n`` chunks (default: one per shift-state chunk).

        Every call gets a new name: dask's graph optimisation may fuse a persisted
        collection's tasks under other keys, so keys are never reused.
        """
        from dask.highlevelgraph import HighLevelGraph

        width = self.w if width is None else width
        name = f"{op}-{uuid.uuid4().hex}"
        n = self.n_c if n is None else n
        pad = (0,) * len(rows)
        dsk: dict = {(name, *pad, c, 0): tasks(c) for c in range(n)}
        graph = HighLevelGraph.from_collections(name, dsk, dependencies=list(deps))
        chunks = (*((r,) for r in rows), (1,) * n, (width,))
        return self._da.Array(graph, name, chunks=chunks, dtype=dtype)

    def _scattered(self, op: str, A: np.ndarray):
        """``A`` (shape (rows, n_chunks, width)) sent to the workers chunk by chunk (not inside a task graph)."""
        from dask.highlevelgraph import HighLevelGraph

        name = f"{op}-{uuid.uuid4().hex}"
        futures = self.client.scatter([np.ascontiguousarray(A[:, c : c + 1]) for c in range(A.shape[1])])
        dsk: dict = {(name, 0, c, 0): f for c, f in enumerate(futures)}
        chunks = ((A.shape[0],), (1,) * A.shape[1], (A.shape[2],))
        return self._da.Array(HighLevelGraph.from_collections(name, dsk, dependencies=[]), name, chunks=chunks, dtype=A.dtype)

    def _output_masks(self):
        """Per chunk, the states of each output valuation and the targets with a source of each (on the workers)."""
        o_y = self.local.to_little(self.local.output_index().astype(np.uint8 if self.n_o <= 256 else np.uint16))
        o = self._scattered("outputs", o_y.reshape(1, self.n_c, self.S))
        om = self._collection("omask", (self.n_o,), lambda c: (partial(K.output_mask_chunk, n_o=self.n_o), _key(o, c)), [o])

        def sources(c):
            first = (c - self.letter_of(c) * self.per_block) * self.L
            return (partial(K.edge_valid_chunk, n_o=self.n_o, L=self.L), *[_key(o, first + d) for d in range(self.L)])

        ev = self._collection("evalid", (self.n_o,), sources, [o])
        return self.client.persist(om), self.client.persist(ev)

    def _const(self, rows: np.ndarray):
        fn = partial(K.const_chunk, rows=np.asarray(rows, bool), S=self.S)
        return self.keep(self._collection("const", (self.n_q,), lambda c: (fn,), []))

    # -- protocol: sets and tests -------------------------------------------------------
    @property
    def shape(self) -> tuple[int, int, int]:
        return (self.n_q, self.n_c, self.w)

    @property
    def n_states(self) -> int:
        return self.n_q * self.n_x

    def keep(self, Z):
        """``Z`` computed and held on the workers (the iterate of a fixpoint)."""
        return self.client.persist(Z)

    def _reduce(self, per_chunk, combine, *sets):
        """``combine`` of ``per_chunk`` applied to each chunk of ``sets`` (one small result per chunk moves)."""
        from dask.delayed import Delayed
        from dask.highlevelgraph import HighLevelGraph

        name = f"{getattr(per_chunk, '__name__', 'reduce')}-{uuid.uuid4().hex}"
        dsk: dict = {(name, c): (per_chunk, *[_key(Z, c) for Z in sets]) for c in range(self.n_c)}
        dsk[name] = (combine, [(name, c) for c in range(self.n_c)])
        graph = HighLevelGraph.from_collections(name, dsk, dependencies=list(sets))
        return self.client.compute(Delayed(name, graph)).result()

    def equal(self, A, B) -> bool:
        return not self._reduce(K.differs, K.union, self.keep(A), self.keep(B))

    def equal_all(self, pairs) -> bool:
        """Whether every pair of sets is equal (one round trip)."""
        return not self._reduce(K.differs, K.union, *[self.keep(Z) for pair in pairs for Z in pair])

    def any(self, Z) -> bool:
        return bool(self._reduce(K.differs, K.union, self.keep(Z)))

    def count(self, Z) -> int:
        return int(self._reduce(K.popcount, K.total, self.keep(Z)))

    def empty(self):
        return self._const(np.zeros(self.n_q, bool))

    def full(self):
        return self._const(np.ones(self.n_q, bool))

    def empty_edges(self):
        fn = partial(K.const_chunk, rows=np.zeros(self.n_e, bool), S=self.S)
        return self.keep(self._collection("empty-edges", (self.n_e,), lambda c: (fn,), []))

    def full_edges(self):
        fn = partial(K.full_edges_chunk, n_q=self.n_q)
        return self.keep(self._collection("full-edges", (self.n_e,), lambda c: (fn, _key(self._evalid, c)), [self._evalid]))

    def complement(self, Z):
        return ~Z & self._valid

    def rejecting_states(self):
        return self._const(self.local.rejecting)

    def initial_states(self):
        rows = np.zeros(self.n_q, bool)
        rows[self.initial_q] = True
        return self._const(rows)

    # -- protocol: edge data ----------------------------------------------------------------
    def _edge_rows(self, table: np.ndarray, test, op: str):
        tests = [np.asarray(test(table[:, self._letters(m)])).astype(bool) for m in self.mode_letter]
        fns = [partial(K.marked_chunk, test=t, S=self.S) for t in tests]
        return self.keep(self._collection(op, (self.n_e,), lambda c: (fns[self.letter_of(c)],), []))

    def marks(self, j: int):
        m = np.asarray(self.local.aut.marks)[self.local.q_index]
        return self._edge_rows(m, lambda col: ((col >> np.uint32(j)) & np.uint32(1)).astype(bool), f"marks{j}")

    def priority_levels(self) -> list[int]:
        return self.local.priority_levels()

    def priority_mask(self, d: int):
        pr = np.asarray(self.local.aut.priority)[self.local.q_index]
        return self._edge_rows(pr, lambda col: col == d, f"priority{d}")

    # -- protocol: the two operations -------------------------------------------------------
    def lift(self, Z):
        fns = [partial(K.lift_chunk, idx=idx) for idx in self._letter_idx]
        return self._collection("lift", (self.n_e,), lambda c: (fns[self.letter_of(c)], _key(Z, c)), [Z])

    def _pieces(self, U):
        """``U`` cut where it lives: piece ``s L + r`` is sub-range ``r`` (``S / L`` bits) of chunk ``s``.

        The ``pre`` of a chunk needs one piece of ``L`` chunks, so only a chunk's worth of
        bits moves between workers, not ``L`` chunks.
        """
        fns = [partial(K.piece, r=r, S2=self.S2) for r in range(self.L)]
        return self._collection("pieces", (U.shape[0],), lambda i: (fns[i % self.L], _key(U, i // self.L)), [U], width=self.w2, n=self.n_c * self.L)

    def _sources(self, c: int) -> list[int]:
        """The pieces holding chunk ``c``'s block positions for each letter."""
        return [(a * self.per_block + c // self.L) * self.L + c % self.L for a in range(self.L)]

    def choice_pre(self, U, *, quant: str, domain=None):
        """Per edge row and controlled mode: ``all``/``any`` of the present environment edges in ``U``."""
        deps = [self._pieces(U)] if domain is None else [self._pieces(U), self._pieces(domain)]
        fn = partial(K.choice_chunk, C=self.C, E=self.E, quant=quant, has_domain=domain is not None)

        def task(c):
            return (fn, *[_key(d, s) for d in deps for s in self._sources(c)])

        return self._collection(f"choice-{quant}", (self.n_e, self.C), task, deps, width=self.w2)

    def state_pre(self, V, *, quant: str, domain=None):
        """States with ``any``/``all`` of their present choices in ``V``."""
        deps = [V] if domain is None else [V, domain]
        fn = partial(K.state_chunk, quant=quant, S2=self.S2, L=self.L, has_domain=domain is not None)
        return self._collection(
            f"state-{quant}", (self.n_q,), lambda c: (fn, *[_key(d, c) for d in deps], _key(self._omask, c)), [*deps, self._omask]
        )

    def choice_domain(self, GE):
        return self.choice_pre(GE, quant="any")

    def pre(self, U, *, player: str = "controller", domain=None):
        """States from which ``player`` forces the next edge into ``U`` (as :meth:`ShiftProductArena.pre`)."""
        if player not in ("controller", "environment"):
            raise ValueError(f"player must be 'controller' or 'environment'; got {player!r}")
        deps = [self._pieces(U)] if domain is None else [self._pieces(U), self._pieces(domain)]
        fn = partial(K.pre_chunk, S2=self.S2, C=self.C, E=self.E, player=player, has_domain=domain is not None)

        def task(c):
            return (fn, *[_key(d, s) for d in deps for s in self._sources(c)], _key(self._omask, c))

        return self._collection(f"pre-{player}", (self.n_q,), task, [*deps, self._omask])

    def first_choice(self, good) -> np.ndarray:
        """Per state ``(q, x)``: the lowest controlled mode whose choice is in ``good`` (-1 if none), int16, on the client."""
        fn = partial(K.first_choice_chunk, S2=self.S2, L=self.L)
        deps = [good, self._omask]
        col = self._collection("first-choice", (self.n_q,), lambda c: (fn, _key(good, c), _key(self._omask, c)), deps, dtype=np.int16, width=self.S)
        return self.local.to_big(self.client.compute(col).result().reshape(self.n_q, self.n_x))

    # -- conversions ----------------------------------------------------------------------
    def _little_bool(self, Z) -> np.ndarray:
        P = np.ascontiguousarray(self.client.compute(Z).result())
        rows = P.shape[0]
        return unpack(P.reshape(rows * self.n_c, self.w), self.S).reshape(rows, self.n_x)

    def to_bool(self, Z) -> np.ndarray:
        """Boolean array over ``(q, x)`` (big-endian shift index) of a chunked set, on the client."""
        return self.local.to_big(self._little_bool(Z))

    def to_local(self, Z, out: np.ndarray | None = None) -> np.ndarray:
        """The set in the packed layout of :class:`ShiftProductArena` (rows of ``n_words(n_x)`` words), on the client.

        Chunks are fetched one at a time and placed at their bit offsets, so the client
        holds one chunk beside ``out``; ``out`` (zeros, e.g. a :meth:`scratch` file) is
        filled and returned.
        """
        from distributed import as_completed, futures_of

        Z = self.keep(Z)
        out = np.zeros((Z.shape[0], n_words(self.n_x)), np.uint64) if out is None else out
        chunk_of = {f: f.key[-2] for f in futures_of(Z)}  # the chunk axis is the key's second-to-last index
        for future in as_completed(list(chunk_of)):
            place(out, future.result()[:, 0, :], chunk_of[future] * self.S, self.S)
        return out

    @staticmethod
    def scratch(shape: tuple) -> np.ndarray:
        """Zeroed uint64 words in an anonymous temporary file (memory-mapped: the client's memory holds only the pages in use)."""
        with tempfile.TemporaryFile(prefix="shiftsynth-") as fh:  # the mapping outlives the (already unlinked) file
            return np.memmap(fh, dtype=np.uint64, mode="w+", shape=shape)

    def from_local(self, P: np.ndarray):
        """A set in the packed layout of :class:`ShiftProductArena` as a chunked collection on the workers."""
        B = unpack(np.asarray(P), self.n_x).reshape(-1, self.n_c, self.S)
        return self._scattered("set", pack(B.reshape(-1, self.S)).reshape(B.shape[0], self.n_c, self.w))
