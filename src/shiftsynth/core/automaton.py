"""Automata over the alphabet of proposition valuations.

A *letter* is an integer ``0 .. 2**k - 1`` over ``prop_names`` (``k`` names):
bit ``i`` of a letter is proposition ``prop_names[i]``, bit 0 least
significant, as HOA's implicit labels. Acceptance is transition-based: a
transition ``(q, letter)`` belongs to acceptance set ``j`` iff bit ``j`` of
``marks[q, letter]`` is set, and a run is judged by the sets it visits
infinitely often.

Examples
--------
``G F a`` over one proposition: one state, the ``a``-transition is marked.

>>> import numpy as np
>>> aut = DeterministicAutomaton(("a",), np.array([[0, 0]]), 0, "buchi", np.array([[0, 1]]), 1)
>>> aut.accepts_lasso([], [0, 1]), aut.accepts_lasso([1], [0])
(True, False)
>>> aut.acceptance_formula()
'Inf(0)'
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np

from shiftsynth.core._arrays import freeze_fields
from shiftsynth.errors import ShapeError

__all__ = ["KINDS", "MAX_PROPS", "DeterministicAutomaton", "Kind", "NondeterministicBuchi", "parity_formula"]

Kind = Literal["safety", "buchi", "generalized-buchi", "co-buchi", "parity"]
#: acceptance kinds of :class:`DeterministicAutomaton`
KINDS = ("safety", "buchi", "generalized-buchi", "co-buchi", "parity")
#: largest number of propositions (65536 letters)
MAX_PROPS = 16


def parity_formula(n_sets: int) -> str:
    """Return the HOA acceptance of ``parity max even n_sets``.

    Parameters
    ----------
    n_sets : int
        Number of priorities ``0 .. n_sets - 1`` (at least 1).

    Returns
    -------
    str

    Examples
    --------
    >>> parity_formula(3)
    'Inf(2) | (Fin(1) & Inf(0))'
    """
    text = "Inf(0)"
    for p in range(1, n_sets):
        inner = text if p == 1 else f"({text})"
        text = f"Inf({p}) | {inner}" if p % 2 == 0 else f"Fin({p}) & {inner}"
    return text


def _check_props(cls: str, prop_names) -> tuple[str, ...]:
    names = tuple(prop_names)
    if not all(isinstance(p, str) and p for p in names):
        raise ShapeError(f"{cls}: prop_names must be non-empty strings; got {names!r}")
    if len(set(names)) != len(names):
        dup = next(p for p in names if names.count(p) > 1)
        raise ShapeError(f"{cls}: prop_names must be distinct; {dup!r} appears twice")
    if len(names) > MAX_PROPS:
        raise ShapeError(f"{cls}: {len(names)} propositions; at most {MAX_PROPS} are supported")
    return names


def _check_shape(cls: str, name: str, arr: np.ndarray, shape: tuple, why: str) -> None:
    if arr.shape != shape:
        raise ShapeError(f"{cls}: {name} has shape {arr.shape}; expected {shape}, {why}")


def _letters(cls: str, what: str, seq, n_letters: int) -> np.ndarray:
    arr = np.asarray(seq, dtype=np.int64).reshape(-1)
    if arr.size and (arr.min() < 0 or arr.max() >= n_letters):
        bad = int(arr[(arr < 0) | (arr >= n_letters)][0])
        raise ShapeError(f"{cls}: {what} contains letter {bad}; letters are 0 .. {n_letters - 1}")
    return arr


def _lasso(cls: str, prefix, cycle, n_letters: int) -> tuple[np.ndarray, np.ndarray]:
    """Validated ``(prefix, cycle)`` letter arrays of a lasso ``prefix cycle^omega``."""
    prefix = _letters(cls, "prefix", prefix, n_letters)
    cycle = _letters(cls, "cycle", cycle, n_letters)
    if cycle.size == 0:
        raise ShapeError(f"{cls}: accepts_lasso needs a non-empty cycle")
    return prefix, cycle


@dataclass(frozen=True, slots=True, eq=False)
class DeterministicAutomaton:
    """Deterministic, complete automaton with transition-based acceptance.

    Parameters
    ----------
    prop_names : tuple of str
        The ``k`` propositions; bit ``i`` of a letter is ``prop_names[i]``.
    delta : ndarray of int32, shape (n_states, 2**k)
        Successor of every state on every letter.
    initial : int
        The initial state.
    kind : {'safety', 'buchi', 'generalized-buchi', 'co-buchi', 'parity'}
        How ``marks`` are read: ``buchi`` set 0 infinitely often;
        ``generalized-buchi`` every set ``j < n_sets`` infinitely often;
        ``co-buchi`` set 0 finitely often; ``parity`` the largest priority seen
        infinitely often is even (max-even); ``safety`` the run never enters a
        ``rejecting`` state (its marks are set 0 on exactly the transitions of
        non-rejecting states, so it also reads as Büchi).
    marks : ndarray of uint32, shape (n_states, 2**k)
        Bit ``j`` set iff the transition is in acceptance set ``j``. For
        ``parity`` the marks are ``1 << priority``.
    n_sets : int
        Number of acceptance sets (for ``parity``: number of priorities).
    priority : ndarray of int32, shape (n_states, 2**k), optional
        Priorities for ``parity`` (``None`` otherwise).
    rejecting : ndarray of bool, shape (n_states,), optional
        For ``safety`` the absorbing rejecting sink(s); for the other kinds
        states from which no run is accepting (may be all False). Defaults to
        all False (or, for safety, to the states without marks).
    name : str, optional
        What the automaton was built from (the formula), for reports.

    Raises
    ------
    ShapeError
        When an array has the wrong shape or dtype range, an entry is out of
        range, or the marks do not fit the kind.
    """

    prop_names: tuple[str, ...]
    delta: np.ndarray
    initial: int
    kind: Kind
    marks: np.ndarray
    n_sets: int
    priority: np.ndarray | None = None
    rejecting: np.ndarray | None = None
    name: str = ""

    def __post_init__(self) -> None:
        cls = "DeterministicAutomaton"
        object.__setattr__(self, "prop_names", _check_props(cls, self.prop_names))
        L = 1 << len(self.prop_names)
        delta = np.asarray(self.delta)
        if delta.ndim != 2 or delta.shape[1] != L or delta.shape[0] < 1:
            raise ShapeError(
                f"{cls}: delta has shape {delta.shape}; expected (n_states, {L}) with n_states >= 1, "
                f"one column per letter over {len(self.prop_names)} propositions"
            )
        n = delta.shape[0]
        if delta.min() < 0 or delta.max() >= n:
            raise ShapeError(f"{cls}: delta has entries outside 0 .. {n - 1} (every entry must be a state)")
        freeze_fields(self, ("delta",), np.int32)
        if not (0 <= int(self.initial) < n):
            raise ShapeError(f"{cls}: initial is {self.initial}; expected a state 0 .. {n - 1}")
        object.__setattr__(self, "initial", int(self.initial))
        if self.kind not in KINDS:
            raise ShapeError(f"{cls}: kind must be one of {', '.join(map(repr, KINDS))}; got {self.kind!r}")
        self._check_marks(n, L)
        self._check_rejecting(n)

    def _check_marks(self, n: int, L: int) -> None:
        cls = "DeterministicAutomaton"
        marks = np.asarray(self.marks)
        _check_shape(cls, "marks", marks, (n, L), "like delta")
        if not (0 <= self.n_sets <= 32):
            raise ShapeError(f"{cls}: n_sets is {self.n_sets}; expected 0 .. 32")
        if marks.size and (marks.min() < 0 or int(marks.max()) >= (1 << self.n_sets)):
            raise ShapeError(f"{cls}: marks use sets beyond n_sets = {self.n_sets}")
        need = {"safety": (1, 1), "buchi": (1, 1), "co-buchi": (1, 1), "generalized-buchi": (1, 32), "parity": (1, 32)}
        lo, hi = need[self.kind]
        if not (lo <= self.n_sets <= hi):
            raise ShapeError(f"{cls}: kind {self.kind!r} needs {lo} acceptance set(s); got n_sets = {self.n_sets}")
        freeze_fields(self, ("marks",), np.uint32)
        if self.kind == "parity":
            if self.priority is None:
                raise ShapeError(f"{cls}: kind 'parity' needs priority")
            pr = np.asarray(self.priority)
            _check_shape(cls, "priority", pr, (n, L), "like delta")
            if pr.min() < 0 or pr.max() >= self.n_sets:
                raise ShapeError(f"{cls}: priority has entries outside 0 .. {self.n_sets - 1}")
            if not np.array_equal(np.left_shift(np.uint32(1), pr.astype(np.uint32)), self.marks):
                raise ShapeError(f"{cls}: parity marks must be 1 << priority")
            freeze_fields(self, ("priority",), np.int32)
        elif self.priority is not None:
            raise ShapeError(f"{cls}: priority is only for kind 'parity'; got kind {self.kind!r}")

    def _check_rejecting(self, n: int) -> None:
        cls = "DeterministicAutomaton"
        if self.rejecting is None:
            rej = (self.marks == 0).all(axis=1) if self.kind == "safety" else np.zeros(n, dtype=bool)
        else:
            rej = np.asarray(self.rejecting)
            _check_shape(cls, "rejecting", rej, (n,), "one entry per state")
            if rej.dtype != bool:
                raise ShapeError(f"{cls}: rejecting must be boolean; got dtype {rej.dtype}")
        object.__setattr__(self, "rejecting", rej)
        freeze_fields(self, ("rejecting",), bool)
        if self.kind == "safety":
            want = np.where(self.rejecting, 0, 1).astype(np.uint32)[:, None]
            if not np.array_equal(np.broadcast_to(want, self.marks.shape), self.marks):
                raise ShapeError(f"{cls}: safety marks must be set 0 on exactly the transitions of non-rejecting states")
            leak = self.rejecting[:, None] & ~self.rejecting[self.delta]
            if leak.any():
                q, a = (int(v) for v in np.argwhere(leak)[0])
                raise ShapeError(
                    f"{cls}: rejecting state {q} moves to non-rejecting state {int(self.delta[q, a])} on letter {a}; safety sinks must be absorbing"
                )

    # -- sizes -----------------------------------------------------------------
    @property
    def n_states(self) -> int:
        """Number of states."""
        return int(self.delta.shape[0])

    @property
    def n_letters(self) -> int:
        """Number of letters, ``2 ** len(prop_names)``."""
        return int(self.delta.shape[1])

    @property
    def n_transitions(self) -> int:
        """Number of transitions (the automaton is complete: states x letters)."""
        return int(self.delta.size)

    # -- semantics ---------------------------------------------------------------
    def step(self, q: int, letter: int) -> int:
        """Return the successor of state ``q`` on ``letter``."""
        return int(self.delta[q, letter])

    def accepting_set(self, inf: int) -> bool:
        """Decide a run from the union ``inf`` of the marks it sees infinitely often.

        Parameters
        ----------
        inf : int
            Bitmask of acceptance sets visited infinitely often.

        Returns
        -------
        bool
        """
        if self.kind in ("safety", "buchi"):
            return bool(inf & 1)
        if self.kind == "co-buchi":
            return not inf & 1
        if self.kind == "generalized-buchi":
            full = (1 << self.n_sets) - 1
            return inf & full == full
        return inf > 0 and (inf.bit_length() - 1) % 2 == 0

    def accepts_lasso(self, prefix: Sequence[int], cycle: Sequence[int]) -> bool:
        """Decide whether the word ``prefix cycle^omega`` is accepted (exactly).

        Parameters
        ----------
        prefix, cycle : sequence of int
            Letters; ``cycle`` must not be empty.

        Returns
        -------
        bool
        """
        prefix, cycle = _lasso("DeterministicAutomaton", prefix, cycle, self.n_letters)
        delta, marks = self.delta, self.marks
        q = self.initial
        for a in prefix:
            q = int(delta[q, a])
        seen: set[int] = set()
        while q not in seen:
            seen.add(q)
            for a in cycle:
                q = int(delta[q, a])
        inf, r = 0, q
        while True:  # q starts a cycle of the run; walk it once, collecting marks
            for a in cycle:
                inf |= int(marks[r, a])
                r = int(delta[r, a])
            if r == q:
                break
        return self.accepting_set(inf)

    # -- description -------------------------------------------------------------
    def acceptance_formula(self) -> str:
        """Return the acceptance condition in HOA syntax, e.g. ``'Inf(0)&Inf(1)'``."""
        if self.kind in ("safety", "buchi"):
            return "Inf(0)"
        if self.kind == "co-buchi":
            return "Fin(0)"
        if self.kind == "generalized-buchi":
            return "&".join(f"Inf({j})" for j in range(self.n_sets))
        return parity_formula(self.n_sets)

    def acc_name(self) -> str:
        """Return the HOA ``acc-name`` of the acceptance condition."""
        if self.kind in ("safety", "buchi"):
            return "Buchi"
        if self.kind == "co-buchi":
            return "co-Buchi"
        if self.kind == "generalized-buchi":
            return f"generalized-Buchi {self.n_sets}"
        return f"parity max even {self.n_sets}"

    def to_json(self) -> dict:
        """Return a JSON-ready summary (kind, sizes, acceptance, rejecting states)."""
        return {
            "kind": self.kind,
            "deterministic": True,
            "propositions": list(self.prop_names),
            "n_states": self.n_states,
            "n_letters": self.n_letters,
            "n_transitions": self.n_transitions,
            "initial": self.initial,
            "n_sets": self.n_sets,
            "acc_name": self.acc_name(),
            "acceptance": self.acceptance_formula(),
            "rejecting_states": np.flatnonzero(self.rejecting).tolist(),
            "name": self.name,
        }


@dataclass(frozen=True, slots=True, eq=False)
class NondeterministicBuchi:
    """Nondeterministic Büchi automaton with transition-based acceptance.

    Transitions are stored as CSR over rows ``q * 2**k + letter``: the
    successors of state ``q`` on ``letter`` are
    ``targets[indptr[r]:indptr[r + 1]]`` with ``r = q * 2**k + letter``, and
    ``accepting`` flags each of those edges. A run is accepting iff it takes
    accepting edges infinitely often.

    Parameters
    ----------
    prop_names : tuple of str
        The ``k`` propositions (bit ``i`` of a letter is ``prop_names[i]``).
    n_states : int
        Number of states (at least 1).
    initial : ndarray of intp, shape (n_initial,)
        Initial states.
    indptr : ndarray of intp, shape (n_states * 2**k + 1,)
    targets : ndarray of intp, shape (n_edges,)
    accepting : ndarray of bool, shape (n_edges,)
    name : str, optional
        What the automaton was built from.

    Raises
    ------
    ShapeError
        When the CSR arrays are inconsistent or entries are out of range.
    """

    prop_names: tuple[str, ...]
    n_states: int
    initial: np.ndarray
    indptr: np.ndarray
    targets: np.ndarray
    accepting: np.ndarray
    name: str = ""

    def __post_init__(self) -> None:
        cls = "NondeterministicBuchi"
        object.__setattr__(self, "prop_names", _check_props(cls, self.prop_names))
        n = int(self.n_states)
        if n < 1:
            raise ShapeError(f"{cls}: n_states is {n}; expected at least 1")
        object.__setattr__(self, "n_states", n)
        L = 1 << len(self.prop_names)
        indptr, targets = np.asarray(self.indptr), np.asarray(self.targets)
        _check_shape(cls, "indptr", indptr, (n * L + 1,), "one row per (state, letter) plus one")
        if indptr[0] != 0 or np.any(np.diff(indptr) < 0) or indptr[-1] != targets.shape[0]:
            raise ShapeError(f"{cls}: indptr must start at 0, not decrease and end at len(targets) = {targets.shape[0]}")
        if targets.ndim != 1 or (targets.size and (targets.min() < 0 or targets.max() >= n)):
            raise ShapeError(f"{cls}: targets must be a vector of states 0 .. {n - 1}")
        acc = np.asarray(self.accepting)
        _check_shape(cls, "accepting", acc, targets.shape, "one flag per edge")
        if acc.dtype != bool:
            raise ShapeError(f"{cls}: accepting must be boolean; got dtype {acc.dtype}")
        init = np.asarray(self.initial).reshape(-1)
        if init.size and (init.min() < 0 or init.max() >= n):
            raise ShapeError(f"{cls}: initial has states outside 0 .. {n - 1}")
        object.__setattr__(self, "initial", init)
        freeze_fields(self, ("initial", "indptr", "targets"), np.intp)
        freeze_fields(self, ("accepting",), bool)

    @property
    def n_letters(self) -> int:
        """Number of letters, ``2 ** len(prop_names)``."""
        return 1 << len(self.prop_names)

    @property
    def n_transitions(self) -> int:
        """Number of edges."""
        return int(self.targets.shape[0])

    def successors(self, q: int, letter: int) -> tuple[np.ndarray, np.ndarray]:
        """Return the targets and accepting flags of the edges ``(q, letter)``."""
        r = q * self.n_letters + letter
        lo, hi = self.indptr[r], self.indptr[r + 1]
        return self.targets[lo:hi], self.accepting[lo:hi]

    def accepts_lasso(self, prefix: Sequence[int], cycle: Sequence[int]) -> bool:
        """Decide whether some run accepts ``prefix cycle^omega`` (exactly).

        The product of the automaton with the lasso's finite graph is searched
        for a reachable strongly connected component with an accepting edge.

        Parameters
        ----------
        prefix, cycle : sequence of int
            Letters; ``cycle`` must not be empty.

        Returns
        -------
        bool
        """
        from scipy.sparse import coo_array
        from scipy.sparse.csgraph import connected_components

        prefix, cycle = _lasso("NondeterministicBuchi", prefix, cycle, self.n_letters)
        word = np.concatenate([prefix, cycle])
        m, p = len(word), len(prefix)
        index: dict[tuple[int, int], int] = {}
        stack = [(int(q), 0) for q in self.initial]
        for node in stack:
            index.setdefault(node, len(index))
        src, dst, acc = [], [], []
        while stack:
            q, i = stack.pop()
            j = i + 1 if i + 1 < m else p
            tg, ac = self.successors(q, int(word[i]))
            for t, a in zip(tg.tolist(), ac.tolist(), strict=True):
                node = (t, j)
                if node not in index:
                    index[node] = len(index)
                    stack.append(node)
                src.append(index[(q, i)])
                dst.append(index[node])
                acc.append(a)
        if not any(acc):
            return False
        size = len(index)
        graph = coo_array((np.ones(len(src)), (src, dst)), shape=(size, size)).tocsr()
        _, comp = connected_components(graph, directed=True, connection="strong")
        src, dst, acc = np.array(src), np.array(dst), np.array(acc)
        return bool(np.any(acc & (comp[src] == comp[dst])))

    def to_json(self) -> dict:
        """Return a JSON-ready summary (kind, sizes, acceptance)."""
        return {
            "kind": "buchi",
            "deterministic": False,
            "propositions": list(self.prop_names),
            "n_states": self.n_states,
            "n_letters": self.n_letters,
            "n_transitions": self.n_transitions,
            "initial": self.initial.tolist(),
            "n_sets": 1,
            "acc_name": "Buchi",
            "acceptance": "Inf(0)",
            "name": self.name,
        }
