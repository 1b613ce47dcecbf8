"""The arena protocol: what every solver needs of a game arena.

Two implementations: :class:`~shiftsynth.solvers.product.ShiftProductArena`
(implicit, bit-packed, no transition relation) and
:class:`~shiftsynth.solvers.csr_arena.ExplicitArena` (CSR arrays). Sets are
opaque arena arrays supporting ``&`` and ``|``; everything else goes through
the methods below, so :mod:`~shiftsynth.solvers.fixpoints` and
:mod:`~shiftsynth.solvers.zielonka` run unchanged on both. A third,
:class:`~shiftsynth.solvers.dask_arena.DaskShiftProductArena`, holds its sets as
lazy chunked collections on a cluster; for it the solvers call :func:`keep` on
every iterate and test sets with :func:`equal` and :func:`any_of`, which the
in-memory arenas answer with numpy (they need not define them).
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

__all__ = ["Arena", "ArenaSet", "any_of", "equal", "equal_all", "keep"]

#: a set of states, choices or edges of an arena (bit-packed rows for the implicit arena, booleans for the CSR one)
ArenaSet = np.ndarray


class Arena(Protocol):
    """A turn-based game: states (controller), choices (environment), edges (one successor)."""

    def empty(self) -> np.ndarray: ...

    def full(self) -> np.ndarray: ...

    def empty_edges(self) -> np.ndarray: ...

    def full_edges(self) -> np.ndarray:
        """Every edge of the arena (the implicit arena's edge rows hold only existing edges)."""
        ...

    def complement(self, Z: np.ndarray) -> np.ndarray: ...

    def count(self, Z: np.ndarray) -> int: ...

    def to_bool(self, Z: np.ndarray) -> np.ndarray: ...

    def from_bool(self, B: np.ndarray) -> np.ndarray: ...

    def lift(self, Z: np.ndarray) -> np.ndarray:
        """Edges whose target state is in ``Z``."""
        ...

    def pre(self, U: np.ndarray, *, player: str = "controller", domain: np.ndarray | None = None) -> np.ndarray:
        """States from which ``player`` forces the next edge into ``U``."""
        ...

    def choice_pre(self, U: np.ndarray, *, quant: str, domain: np.ndarray | None = None) -> np.ndarray: ...

    def state_pre(self, V: np.ndarray, *, quant: str, domain: np.ndarray | None = None) -> np.ndarray: ...

    def choice_domain(self, GE: np.ndarray) -> np.ndarray: ...

    def marks(self, j: int) -> np.ndarray: ...

    def priority_levels(self) -> list[int]: ...

    def priority_mask(self, d: int) -> np.ndarray: ...

    def rejecting_states(self) -> np.ndarray: ...

    def initial_states(self) -> np.ndarray: ...

    def first_choice(self, good: np.ndarray) -> np.ndarray: ...


def keep(arena, Z):
    """``Z`` as the arena holds an iterate: computed and kept (lazy arenas), ``Z`` itself otherwise."""
    f = getattr(arena, "keep", None)
    return Z if f is None else f(Z)


def equal(arena, A, B) -> bool:
    """Whether two sets of the arena are equal."""
    f = getattr(arena, "equal", None)
    return bool(np.array_equal(A, B)) if f is None else f(A, B)


def equal_all(arena, pairs) -> bool:
    """Whether every pair ``(A, B)`` of sets of the arena is equal (one test for a lazy arena)."""
    f = getattr(arena, "equal_all", None)
    return all(np.array_equal(A, B) for A, B in pairs) if f is None else f(pairs)


def any_of(arena, Z) -> bool:
    """Whether a set of the arena is non-empty."""
    f = getattr(arena, "any", None)
    return bool(Z.any()) if f is None else f(Z)
