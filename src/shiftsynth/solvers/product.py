"""The implicit product of a shift abstraction with a deterministic automaton.

Semantics (standard trace semantics, ``docs/synthesis.md``). Position ``k`` of a
trace is the output valuation of the shift state ``x_k`` together with the mode
valuation of the input ``a_k`` applied at ``t_k``; position 0 is the initial
state and the first input. A product state is ``(q, x)``; the step under letter
``a`` goes to ``x' = succ(x, a)`` and the automaton reads ``out(x) | mode(a)``,
so ``q' = delta[q, out(x) | mode(a)]``.

Edges. ``out(x)`` depends on the oldest input of ``x``, which the target ``x'``
does not determine, so an edge is identified by ``(q, o, x')`` with ``o`` the
output valuation of its source: every source ``x`` with ``out(x) = o`` and
``succ(x, a) = x'`` has the same edge (the same target ``(delta[q, o | mode(a)],
x')`` and the same acceptance marks). State sets have one row per kept
automaton state ``q``; edge sets one row per pair ``(q, o)`` for the ``n_o``
output valuations that occur (row ``q n_o + o``).

Representation. Rows are bits packed into ``uint64`` words
(:mod:`shiftsynth.solvers.bits`) over the shift states in *little-endian digit
order* ``y = u_1 + u_2 L + ... + u_N L^(N-1)`` (the oldest input least
significant). There the successor of ``y`` under ``a`` is ``y // L + a L^(N-1)``:
the targets with newest input ``a`` are the contiguous block ``[a R, (a+1) R)``,
``R = L^(N-1)``, and the ``L`` sources of a block position ``j`` are ``j L ..
j L + L - 1``. Both operations of every fixpoint are word operations without any
stored transition:

``lift(Z)``
    edges whose target is in ``Z``: row ``(q, o)`` is, on the block of every
    mode valuation ``m``, the state row ``Z[delta[q, o | m]]``;
``pre(U)``
    states forcing the next edge into ``U``: on each edge row ``(q, o)`` as for a
    plain shift (``L`` bit ranges of length ``R`` combined, OR over the
    controller's modes, AND over the environment's, each resulting bit repeated
    ``L`` times), then collapsed onto the state rows:
    ``pre(U)[q] = OR_o (states with out = o) & pre_row(U[(q, o)])``.

Results are converted back to boolean arrays over ``(q, x)`` (``x`` the usual
big-endian encoding of docs/theory.md) by :meth:`ShiftProductArena.to_bool`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from shiftsynth.core.abstraction import Abstraction
from shiftsynth.errors import UnsupportedError
from shiftsynth.solvers.bits import bit_range, n_words, pack, spread, unpack, valid_mask

__all__ = [
    "ShiftProductArena",
    "combine_choices",
    "digit_reversal",
    "mode_letters",
    "output_letters",
    "reduce_choices",
    "reverse_digits",
    "trace_letters",
]


def _project(labels: np.ndarray, ab: Abstraction, prop_names: Sequence[str], kinds: set) -> np.ndarray:
    """Automaton letter bits (uint16) of label bitmasks over the abstraction's propositions."""
    out = np.zeros(labels.shape, np.uint16)
    lab = np.asarray(labels)
    one = lab.dtype.type(1)
    for i, name in enumerate(prop_names):
        if name in kinds:
            src = lab.dtype.type(ab.prop_names.index(name))
            out |= ((lab >> src) & one).astype(np.uint16) << np.uint16(i)
    return out


def _check_props(ab: Abstraction, prop_names: Sequence[str]) -> None:
    missing = [p for p in prop_names if p not in ab.prop_names]
    if missing:
        raise UnsupportedError(
            f"the automaton uses proposition {missing[0]!r}, which the abstraction does not label; "
            f"labelled propositions are: {', '.join(ab.prop_names)}"
        )


def output_letters(ab: Abstraction, prop_names: Sequence[str]) -> np.ndarray:
    """Automaton letter bits of every shift state's output valuation (shape (n_x,), big-endian order, uint16).

    Parameters
    ----------
    ab : Abstraction
    prop_names : tuple of str
        The automaton's propositions, in its bit order.
    """
    _check_props(ab, prop_names)
    return _project(ab.state_labels, ab, prop_names, set(ab.output_props))


def mode_letters(ab: Abstraction, prop_names: Sequence[str]) -> np.ndarray:
    """Automaton letter bits of every abstract input's mode valuation (shape (L,), uint16)."""
    _check_props(ab, prop_names)
    modes = set(ab.prop_names) - set(ab.output_props)
    return _project(ab.letter_labels, ab, prop_names, modes)


def trace_letters(ab: Abstraction, prop_names: Sequence[str], x0: int, letters: Sequence[int] | np.ndarray) -> list[int]:
    """The automaton word of a finite run: position ``k`` is ``out(x_k) | mode(a_k)``, ``x_0 = x0``.

    Examples
    --------
    >>> from shiftsynth.core.shift import ShiftSystem
    >>> ab = Abstraction(ShiftSystem(2, 1), ("safe", "go"), np.array([1, 0], np.uint8),
    ...                  np.array([0, 2], np.uint8), output_props=("safe",))
    >>> trace_letters(ab, ("safe", "go"), 0, [1, 0, 0])  # x: 0 -> 1 -> 0
    [3, 0, 1]
    """
    out, mode = output_letters(ab, prop_names), mode_letters(ab, prop_names)
    L, top = ab.n_letters, ab.n_letters ** (ab.shift.N - 1)
    x, word = int(x0), []
    for a in letters:
        word.append(int(out[x] | mode[int(a)]))
        x = (x % top) * L + int(a)
    return word


def digit_reversal(L: int, N: int) -> np.ndarray:
    """``perm[y] = x``: the big-endian index of the state with little-endian index ``y``.

    Built level by level: ``y = y' L + d`` has ``x = d L^(k-1) + perm_{k-1}[y']``.
    """
    perm = np.zeros(1, np.int64)
    for k in range(1, N + 1):
        perm = (perm[:, None] + np.arange(L, dtype=np.int64)[None, :] * L ** (k - 1)).reshape(-1)
    return perm


def reverse_digits(A: np.ndarray, L: int, N: int) -> np.ndarray:
    """``A`` reordered along its last axis (length ``L^N``) by digit reversal: ``out[..., y] = A[..., perm[y]]``.

    The same as indexing with :func:`digit_reversal` (an involution, so it converts both ways),
    without an index array over all states: with ``N = a + b``, ``x = hi L^b + lo`` has
    ``y = rev_b(lo) L^a + rev_a(hi)``, so the result is the transpose of ``A`` with the small
    reversals ``rev_a``, ``rev_b`` applied to its rows and columns.

    Examples
    --------
    >>> A = np.arange(27)
    >>> bool(np.array_equal(reverse_digits(A, 3, 3), A[digit_reversal(3, 3)]))
    True
    """
    a = N // 2
    b = N - a
    lead = A.shape[:-1]
    A3 = A.reshape(-1, L**a, L**b)
    T = np.take(A3[:, digit_reversal(L, a)], digit_reversal(L, b), axis=2)
    out = np.empty((T.shape[0], L**b, L**a), A.dtype)
    for r in range(T.shape[0]):  # transposed in bands of 256 rows: reads and writes stay in cache
        for i in range(0, L**a, 256):
            out[r, :, i : i + 256] = T[r, i : i + 256].T
    return out.reshape(*lead, L**N)


def combine_choices(block: Callable, domain: Callable | None, C: int, E: int, quant: str, shape: tuple[int, int]) -> np.ndarray:
    """Per controlled mode ``c``: ``all``/``any`` over the environment's letters ``c E + e`` of their edge bits.

    ``block(a)`` gives letter ``a``'s edge bits per block position (shape ``shape``), ``domain(a)``
    (optional) the present ones. Shared by :meth:`ShiftProductArena.choice_pre` and the Dask
    arena's chunk kernel, so both combine the letters in the same order, with the same operations.
    """
    out = np.empty((shape[0], C, shape[1]), np.uint64)
    for c in range(C):
        acc = present = None
        for e in range(E):
            u = block(c * E + e)
            d = None if domain is None else domain(c * E + e)
            if quant == "any":
                v = u if d is None else u & d
                acc = v if acc is None else acc | v
            else:
                v = u if d is None else (u | ~d)
                acc = v if acc is None else acc & v
            if d is not None:
                present = d if present is None else present | d
        if quant == "all" and present is not None:
            acc = acc & present
        out[:, c] = acc
    return out


def reduce_choices(V: np.ndarray, domain: np.ndarray | None, quant: str, n: int) -> np.ndarray:
    """Per block position: ``any``/``all`` of the present controlled modes' choices (axis 1) in ``V``; ``n`` bits.

    Shared by :meth:`ShiftProductArena.state_pre` and the Dask arena's chunk kernel.
    """
    if quant == "any":
        W = V if domain is None else V & domain
        acc = np.bitwise_or.reduce(W, axis=1)
    else:
        W = V if domain is None else V | ~domain
        acc = np.bitwise_and.reduce(W, axis=1)
        if domain is not None:
            acc &= np.bitwise_or.reduce(domain, axis=1)
    acc &= valid_mask(n)
    return acc


def _kept_states(delta: np.ndarray, initial: int, occurring: np.ndarray) -> np.ndarray:
    keep, frontier = {initial}, [initial]
    while frontier:
        nxt = np.unique(delta[frontier][:, occurring])
        frontier = [int(q) for q in nxt if int(q) not in keep]
        keep.update(frontier)
    return np.array(sorted(keep), dtype=np.int64)


class ShiftProductArena:
    """Product of a labelled shift system and a deterministic automaton (implicit, bit-packed).

    Parameters
    ----------
    ab : Abstraction
    aut : DeterministicAutomaton
        Complete, deterministic, transition-based acceptance.

    Attributes
    ----------
    n_q, n_x : int
        Automaton states kept (reachable on letters that occur) and shift states.
    n_o : int
        Output valuations that occur; edge rows are ``q n_o + o``.
    q_index : ndarray of int
        Original automaton state of each kept row.
    out_letter : ndarray of uint16, shape (n_x,)
        Automaton letter bits of each shift state's outputs (big-endian ``x``).
    mode_letter : ndarray of uint16, shape (L,)
        Automaton letter bits of each abstract input's modes.
    o_values : ndarray of uint16, shape (n_o,)
        The output valuations that occur, ascending.
    delta_kept : ndarray of int, shape (n_q, n_automaton_letters)
        Automaton transitions between kept rows (-1 on letters that never occur).
    """

    def __init__(self, ab: Abstraction, aut) -> None:
        self.ab, self.aut = ab, aut
        self.shift = ab.shift
        self.n_x, self.L, self.N = ab.n_states, ab.n_letters, ab.shift.N
        self.C = ab.shift.n_controlled
        self.E = max(ab.shift.n_adversarial, 1)
        self.R = self.n_x // self.L
        self.out_letter = output_letters(ab, aut.prop_names)
        self.mode_letter = mode_letters(ab, aut.prop_names)
        seen = np.zeros(1 << 16, bool)  # the distinct letters without sorting all states
        seen[self.out_letter] = True
        self.o_values = np.flatnonzero(seen).astype(np.uint16)
        self.m_values = np.unique(self.mode_letter)
        self.n_o = len(self.o_values)
        occurring = np.unique(self.o_values[:, None] | self.m_values[None, :])  # every state takes every input
        self.q_index = _kept_states(np.asarray(aut.delta), aut.initial, occurring)
        row = np.full(aut.n_states, -1, np.int64)
        row[self.q_index] = np.arange(len(self.q_index))
        self.n_q = len(self.q_index)
        self.n_e = self.n_q * self.n_o
        self.initial_q = int(row[aut.initial])
        self.delta_kept = row[np.asarray(aut.delta)[self.q_index]]
        self.rejecting = np.asarray(aut.rejecting)[self.q_index]
        self.nw = n_words(self.n_x)
        self._valid = valid_mask(self.n_x)
        self._pairs = [(i, int(o), int(m)) for i, o in enumerate(self.o_values) for m in self.m_values]
        self._omask, self._evalid = self._output_masks()
        # block mask of the targets whose newest input has mode valuation m
        newest = np.repeat(self.mode_letter, self.R)  # little-endian: y' // R is the newest input
        self._mmask = {int(m): pack((newest == m)[None])[0] for m in self.m_values}
        self._bw: list | None = None

    def _output_masks(self) -> tuple[np.ndarray, np.ndarray]:
        """Per output valuation: the states with it, and the edges (targets) with a source having it."""
        o_y = self.to_little(np.searchsorted(self.o_values, self.out_letter).astype(np.uint8 if self.n_o <= 256 else np.uint16))
        omask = np.empty((self.n_o, self.nw), np.uint64)
        evalid = np.empty((self.n_o, self.nw), np.uint64)
        for i in range(self.n_o):
            has = o_y == i
            omask[i] = pack(has[None])[0]
            h2 = has.reshape(self.R, self.L)
            some = h2[:, 0].copy()  # some source of block position j has output i
            for d in range(1, self.L):
                some |= h2[:, d]
            evalid[i] = pack(np.tile(some, self.L)[None])[0]
        return omask, evalid

    # -- representation -------------------------------------------------------------
    @property
    def perm(self) -> np.ndarray:
        """``perm[y] = x`` (int64 over all shift states: for small arenas; the arena itself uses :meth:`to_little`)."""
        return digit_reversal(self.L, self.N)

    def to_little(self, A: np.ndarray) -> np.ndarray:
        """Arrays over big-endian ``x`` (last axis) reordered to little-endian ``y``: ``A[..., perm]``."""
        return reverse_digits(A, self.L, self.N)

    def to_big(self, A: np.ndarray) -> np.ndarray:
        """Arrays over little-endian ``y`` (last axis) reordered to big-endian ``x``: the inverse of :meth:`to_little`."""
        return reverse_digits(A, self.L, self.N)

    @property
    def shape(self) -> tuple[int, int]:
        return (self.n_q, self.nw)

    @property
    def n_states(self) -> int:
        return self.n_q * self.n_x

    def empty(self) -> np.ndarray:
        return np.zeros(self.shape, np.uint64)

    def full(self) -> np.ndarray:
        return np.broadcast_to(self._valid, self.shape).copy()

    def empty_edges(self) -> np.ndarray:
        return np.zeros((self.n_e, self.nw), np.uint64)

    def full_edges(self) -> np.ndarray:
        """Every edge that exists (rows ``(q, o)``; targets with a source of output ``o``)."""
        return np.broadcast_to(self._evalid[None], (self.n_q, self.n_o, self.nw)).reshape(self.n_e, self.nw).copy()

    def complement(self, Z: np.ndarray) -> np.ndarray:
        return ~Z & self._valid

    def count(self, Z: np.ndarray) -> int:
        return int(np.bitwise_count(Z).sum())

    def to_bool(self, Z: np.ndarray) -> np.ndarray:
        """Boolean array over ``(q, x)`` (big-endian shift index) of a packed set."""
        return self.to_big(unpack(Z, self.n_x))

    def from_bool(self, B: np.ndarray) -> np.ndarray:
        """Packed set of a boolean array over ``(q, x)``."""
        return pack(self.to_little(np.asarray(B, bool)))

    def collapse(self, P: np.ndarray) -> np.ndarray:
        """State rows from per-edge-row candidates: ``OR_o (states with out = o) & P[(q, o)]``."""
        P3 = P.reshape(self.n_q, self.n_o, -1) & self._omask[None]
        return np.bitwise_or.reduce(P3, axis=1)

    def output_index(self) -> np.ndarray:
        """Index into ``o_values`` of every shift state's output valuation (big-endian ``x``, uint16)."""
        return np.searchsorted(self.o_values, self.out_letter).astype(np.uint16)

    # -- edge data --------------------------------------------------------------------
    def _edge_rows(self, table: np.ndarray, test) -> np.ndarray:
        """Edges whose automaton transition ``(q, o | m)`` passes ``test(table[:, o | m])``."""
        out = self.empty_edges().reshape(self.n_q, self.n_o, self.nw)
        for i, o, m in self._pairs:
            rows = test(table[:, o | m])
            out[rows, i] |= self._mmask[m]
        return out.reshape(self.n_e, self.nw)

    def marks(self, j: int) -> np.ndarray:
        """Edges in acceptance set ``j``."""
        m = np.asarray(self.aut.marks)[self.q_index]
        return self._edge_rows(m, lambda col: ((col >> np.uint32(j)) & np.uint32(1)).astype(bool))

    def priority_levels(self) -> list[int]:
        """Priorities occurring on edges."""
        pr = np.asarray(self.aut.priority)[self.q_index]
        return sorted({int(p) for _, o, m in self._pairs for p in np.unique(pr[:, o | m])})

    def priority_mask(self, d: int) -> np.ndarray:
        """Edges of priority ``d``."""
        pr = np.asarray(self.aut.priority)[self.q_index]
        return self._edge_rows(pr, lambda col: col == d)

    def rejecting_states(self) -> np.ndarray:
        out = self.empty()
        out[self.rejecting] = self._valid
        return out

    def initial_states(self) -> np.ndarray:
        out = self.empty()
        out[self.initial_q] = self._valid
        return out

    def letter_edges(self, letters_mask: np.ndarray) -> np.ndarray:
        """Edges whose input (the newest digit of the target, ``y' // L^(N-1)``) is in ``letters_mask`` (shape (L,))."""
        block = np.repeat(np.asarray(letters_mask, bool), self.R)
        return np.broadcast_to(pack(block[None]), (self.n_e, self.nw)).copy()

    # -- the two operations ---------------------------------------------------------------
    def lift(self, Z: np.ndarray) -> np.ndarray:
        """Edges whose target is in ``Z``: on the block of letter ``a``, row ``(q, o)`` is ``Z[delta[q, o | mode(a)]]``.

        Copied block by block (only the words a block shares with its neighbours are masked), the
        same as ``OR_m Z[delta[q, o | m]] & (blocks of mode m)`` (:meth:`_lift_by_masks`).
        """
        out = self.empty_edges().reshape(self.n_q, self.n_o, self.nw)
        for i, o in enumerate(self.o_values):
            for a, (w0, w1, first, last) in enumerate(self._block_words()):
                rows = self.delta_kept[:, int(o) | int(self.mode_letter[a])]
                out[:, i, w0 + 1 : w1 - 1] = Z[rows, w0 + 1 : w1 - 1]
                out[:, i, w0] |= Z[rows, w0] & first
                if w1 - 1 > w0:
                    out[:, i, w1 - 1] |= Z[rows, w1 - 1] & last
        return out.reshape(self.n_e, self.nw)

    def _block_words(self) -> list[tuple[int, int, np.uint64, np.uint64]]:
        """Per letter ``a``: the words ``[w0, w1)`` of its target block ``[a R, (a+1) R)`` and the masks of the end words."""
        if self._bw is None:
            bw = []
            for a in range(self.L):
                lo, hi = a * self.R, (a + 1) * self.R  # bits [lo, hi)
                w0, w1 = lo // 64, (hi + 63) // 64
                first = np.uint64((0xFFFFFFFFFFFFFFFF << (lo % 64)) & 0xFFFFFFFFFFFFFFFF)
                last = np.uint64((1 << (hi % 64)) - 1 if hi % 64 else 0xFFFFFFFFFFFFFFFF)
                if w1 - 1 == w0:
                    first &= last
                bw.append((w0, w1, first, last))
            self._bw = bw
        return self._bw

    def _lift_by_masks(self, Z: np.ndarray) -> np.ndarray:
        """The first implementation of :meth:`lift` (whole rows AND block masks), for tests."""
        out = self.empty_edges().reshape(self.n_q, self.n_o, self.nw)
        for i, o, m in self._pairs:
            out[:, i] |= Z[self.delta_kept[:, o | m]] & self._mmask[m]
        return out.reshape(self.n_e, self.nw)

    def _block(self, U: np.ndarray, a: int) -> np.ndarray:
        """Edge bits of letter ``a`` for every block position ``j = y // L`` (shape (rows, n_words(R)))."""
        return bit_range(U, a * self.R, self.R)

    def choice_pre(self, U: np.ndarray, *, quant: str, domain: np.ndarray | None = None) -> np.ndarray:
        """Per edge row and controlled mode: ``all``/``any`` of the present environment edges in ``U``.

        A choice is ``(q, o, c, j)``: the controlled mode ``c`` at the states of output ``o``
        and block position ``j`` (shape (n_e, C, words(R))).
        """
        block = lambda a: self._block(U, a)  # noqa: E731 (one letter's block at a time: no copy of U)
        dom = None if domain is None else (lambda a: self._block(domain, a))
        return combine_choices(block, dom, self.C, self.E, quant, (U.shape[0], n_words(self.R)))

    def state_pre(self, V: np.ndarray, *, quant: str, domain: np.ndarray | None = None) -> np.ndarray:
        """States with ``any``/``all`` of their present choices in ``V`` (choices as from :meth:`choice_pre`)."""
        return self.collapse(spread(reduce_choices(V, domain, quant, self.R), self.R, self.L))

    def choice_domain(self, GE: np.ndarray) -> np.ndarray:
        """Choices with at least one present edge."""
        return self.choice_pre(GE, quant="any")

    def pre(self, U: np.ndarray, *, player: str = "controller", domain: np.ndarray | None = None) -> np.ndarray:
        """States from which ``player`` forces the next edge into ``U``.

        ``controller``: some controlled mode all of whose (present) environment
        responses give an edge in ``U``; ``environment``: for every (present)
        controlled mode some environment response does.
        """
        if player == "controller":
            ch = self.choice_pre(U, quant="all", domain=domain)
            return self.state_pre(ch, quant="any", domain=None if domain is None else self.choice_domain(domain))
        if player == "environment":
            ch = self.choice_pre(U, quant="any", domain=domain)
            return self.state_pre(ch, quant="all", domain=None if domain is None else self.choice_domain(domain))
        raise ValueError(f"player must be 'controller' or 'environment'; got {player!r}")

    def letter_pre(self, U: np.ndarray, a: int) -> np.ndarray:
        """States whose edge under letter ``a`` is in the edge set ``U``."""
        return self.collapse(spread(self._block(U, a), self.R, self.L))

    # -- strategies -----------------------------------------------------------------------
    def first_choice(self, good: np.ndarray) -> np.ndarray:
        """Per state ``(q, x)``: the lowest controlled mode whose choice is in ``good`` (-1 if none), int16."""
        out = np.full((self.n_q, self.n_x), -1, np.int16)
        for c in reversed(range(self.C)):
            mask = self.to_bool(self.collapse(spread(good[:, c], self.R, self.L)))
            out[mask] = c
        return out

    def stack_layers(self, layers_per_set: list[list[np.ndarray]]) -> np.ndarray:
        """Pack per-set layer lists into one array (k, m, n_q, words), padding with the last layer."""
        m = max(len(lay) for lay in layers_per_set)
        return np.stack([np.stack(lay + [lay[-1]] * (m - len(lay))) for lay in layers_per_set])
