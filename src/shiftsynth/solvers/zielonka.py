"""Zielonka's algorithm for parity games, with vectorised attractors, on either arena.

The arena is read as a game with three layers of vertices: *states* (the
controller picks a controlled mode), *choices* (the environment picks an
adversarial mode) and *edges* (one successor; the edge carries the
transition-based priority). A vertex set is a triple ``(S, C, E)`` of arena
arrays. Max-even convention: player 0 (the controller) wins a play iff the
largest priority seen infinitely often is even. Choice and state vertices carry
no priority.

References
----------
W. Zielonka, "Infinite games on finitely coloured graphs with applications to
automata on infinite trees", Theoretical Computer Science 200, 1998.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from shiftsynth.solvers._base import Arena, any_of, equal_all, keep

__all__ = ["ParityResult", "zielonka"]


@dataclass
class ParityResult:
    """Winning region and the controller's memoryless strategy.

    Parameters
    ----------
    win : arena array
        States won by the controller (player 0).
    strategy : ndarray of int16
        Controlled mode to pick in each controller-won state (-1 elsewhere), boolean-array layout.
    calls : int
        Recursive calls made.
    """

    win: np.ndarray
    strategy: np.ndarray
    calls: int


class _Game:
    def __init__(self, arena) -> None:
        self.a = arena
        self.levels = arena.priority_levels()
        self.masks = {d: arena.priority_mask(d) for d in self.levels}
        self.calls = 0

    def full(self):
        a = self.a
        E = a.full_edges()
        return (a.full(), a.choice_domain(E), E)

    def _empty_like(self, G):
        return tuple(np.zeros_like(m) for m in G)

    def attractor(self, G, T, player: int, strat: np.ndarray | None):
        """Attractor of ``player`` to ``T`` inside subgame ``G``; records controller choices in ``strat``."""
        a = self.a
        GS, GC, GE = G
        AS, AC, AE = T[0] & GS, T[1] & GC, T[2] & GE
        choice_q, state_q = ("all", "any") if player == 0 else ("any", "all")
        while True:
            AE_n = keep(a, AE | (a.lift(AS) & GE))
            AC_n = keep(a, AC | (a.choice_pre(AE_n, quant=choice_q, domain=GE) & GC))
            AS_n = keep(a, AS | (a.state_pre(AC_n, quant=state_q, domain=GC) & GS))
            if player == 0 and strat is not None:
                new = AS_n & a.complement(AS)
                if any_of(a, new):
                    _record(a, strat, new, AC_n & GC)
            if equal_all(a, ((AS_n, AS), (AC_n, AC), (AE_n, AE))):
                return AS, AC, AE
            AS, AC, AE = AS_n, AC_n, AE_n

    def solve(self, G, strat: np.ndarray):
        """``(W0, W1)`` of subgame ``G``; writes player 0's strategy on W0 into ``strat``."""
        self.calls += 1
        GS, GC, GE = G
        present = [d for d in self.levels if any_of(self.a, self.masks[d] & GE)]
        if not present:
            return self._empty_like(G), self._empty_like(G)
        d = present[-1]
        i = d % 2
        U = (np.zeros_like(GS), np.zeros_like(GC), GE & self.masks[d])
        A = self.attractor(G, U, i, strat if i == 0 else None)
        sub = _minus(self.a, G, A)
        W0p, W1p = self.solve(sub, strat)
        opp = W1p if i == 0 else W0p
        if not any(any_of(self.a, m) for m in opp):
            if i == 0:
                # the whole subgame is won: on A's states the attractor moves are recorded,
                # elsewhere the recursive ones; states of A without a record move anywhere inside G
                _stay(self.a, strat, A[0], G)
                return G, self._empty_like(G)
            return self._empty_like(G), G
        B = self.attractor(G, opp, 1 - i, strat if i == 1 else None)
        W0pp, W1pp = self.solve(_minus(self.a, G, B), strat)
        if i == 0:
            return W0pp, _union(W1pp, B)
        return _union(W0pp, B), W1pp


def _minus(a, G, A):
    # g has no padding bits set, so g & ~x needs no masking
    return tuple(keep(a, g & ~x) for g, x in zip(G, A, strict=True))


def _union(X, Y):
    return tuple(x | y for x, y in zip(X, Y, strict=True))


def _record(arena, strat: np.ndarray, new_states, good_choices) -> None:
    """Write, for each newly attracted state, a controlled mode whose choice is good."""
    new = arena.to_bool(new_states)
    first = arena.first_choice(good_choices)
    strat[new] = first[new]


def _stay(arena, strat: np.ndarray, states, G) -> None:
    """States of ``states`` without a recorded move: any choice that stays inside ``G``."""
    GS, GC, GE = G
    mask = arena.to_bool(states) & (strat < 0)
    if not mask.any():
        return
    stay = arena.choice_pre(arena.lift(GS) & GE, quant="all", domain=GE) & GC
    first = arena.first_choice(stay)
    strat[mask] = first[mask]


def zielonka(arena: Arena) -> ParityResult:
    """Solve the parity game given by the arena's edge priorities (max-even).

    Parameters
    ----------
    arena : ShiftProductArena or ExplicitArena

    Returns
    -------
    ParityResult
    """
    game = _Game(arena)
    strat = np.full(arena.to_bool(arena.empty()).shape, -1, np.int16)
    W0, _ = game.solve(game.full(), strat)
    strat[~arena.to_bool(W0[0])] = -1
    return ParityResult(W0[0], strat, game.calls)
