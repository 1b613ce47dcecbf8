"""Fixpoint solvers on any arena offering ``lift`` and ``pre`` (implicit shift product or explicit CSR).

All objectives are on edges (transition-based acceptance). Notation: ``Z`` and
``Y`` are state sets, ``lift(Z)`` the edges into ``Z``, ``pre(U)`` the states
where the controller forces the next edge into ``U``. Sets are opaque arena
arrays (bit-packed for the implicit arena): only ``&``, ``|``, and the arena's
``complement``, ``empty``, ``full`` are used on them.

* safety ``G !rejecting``: ``nu Z. ok & pre(lift(Z))``;
* reachability of states ``T``: ``mu Y. T | pre(lift(Y))``;
* Büchi with accepting edges ``A``: ``nu Z. mu Y. pre((A & lift(Z)) | lift(Y))``;
* generalized Büchi: ``nu Z. AND_j mu Y. pre((A_j & lift(Z)) | lift(Y))``;
* co-Büchi (finitely many ``A``): ``mu X. nu Y. pre((~A & lift(Y)) | lift(X))``.

Each solver also returns the *layers* a strategy needs: for Büchi-like
objectives the cumulative sets of the inner least fixpoint (a state's rank is
the first layer containing it; layer 0 has an accepting edge into ``Z`` now).

References
----------
E. A. Emerson, C.-L. Lei, "Efficient model checking in fragments of the
propositional mu-calculus", LICS 1986. W. Thomas, "On the synthesis of
strategies in infinite games", STACS 1995.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from shiftsynth.solvers._base import Arena, ArenaSet, equal, keep

__all__ = ["FixpointResult", "buchi", "co_buchi", "generalized_buchi", "reach_avoid", "reachability", "safety"]


@dataclass
class FixpointResult:
    """Winning region and the data a strategy needs.

    Parameters
    ----------
    win : arena array
        Winning states.
    layers : list of list of arena arrays
        Per acceptance set (Büchi-like, co-Büchi) or one (reachability): the
        cumulative fixpoint layers.
    iterations : dict
        Outer and inner iteration counts.
    """

    win: np.ndarray
    layers: list = field(default_factory=list)
    iterations: dict = field(default_factory=dict)


def safety(arena: Arena, ok: ArenaSet | None = None, *, player: str = "controller") -> FixpointResult:
    """Greatest fixpoint ``nu Z. ok & pre(lift(Z))`` (``ok`` defaults to the non-rejecting states)."""
    ok = arena.complement(arena.rejecting_states()) if ok is None else ok
    Z = ok.copy()
    it = 0
    while True:
        it += 1
        Zn = keep(arena, arena.pre(arena.lift(Z), player=player) & ok)
        if equal(arena, Zn, Z):
            return FixpointResult(Z, [], {"outer": it})
        Z = Zn


def _attractor(arena, base_edges, within, *, player: str = "controller"):
    """``mu Y. pre(base | lift(Y))`` inside ``within``; returns (Y, layers, iterations)."""
    Y = arena.pre(base_edges, player=player)
    if within is not None:
        Y = Y & within
    Y = keep(arena, Y)
    layers = [Y]
    it = 0
    while True:
        it += 1
        Yn = arena.pre(base_edges | arena.lift(Y), player=player)
        if within is not None:
            Yn = Yn & within
        Yn = keep(arena, Yn | Y)
        if equal(arena, Yn, Y):
            return Y, layers, it
        layers.append(Yn)
        Y = Yn


def reachability(arena: Arena, target: ArenaSet, *, player: str = "controller") -> FixpointResult:
    """Least fixpoint ``mu Y. target | pre(lift(Y))``; layer 0 is the target."""
    Y = target.copy()
    layers = [Y]
    it = 0
    while True:
        it += 1
        Yn = keep(arena, Y | arena.pre(arena.lift(Y), player=player))
        if equal(arena, Yn, Y):
            return FixpointResult(Y, [layers], {"inner": it})
        layers.append(Yn)
        Y = Yn


def reach_avoid(arena: Arena, target: ArenaSet, avoid: ArenaSet, *, player: str = "controller") -> FixpointResult:
    """Reach ``target`` while never visiting ``avoid``: ``mu Y. T | (~avoid & pre(lift(Y)))``."""
    allowed = arena.complement(avoid)
    Y = target & allowed
    layers = [Y]
    it = 0
    while True:
        it += 1
        Yn = keep(arena, Y | (allowed & arena.pre(arena.lift(Y), player=player)))
        if equal(arena, Yn, Y):
            return FixpointResult(Y, [layers], {"inner": it})
        layers.append(Yn)
        Y = Yn


def generalized_buchi(arena: Arena, accepting: list[ArenaSet], *, ok: ArenaSet | None = None) -> FixpointResult:
    """``nu Z. AND_j mu Y. pre((A_j & lift(Z)) | lift(Y))`` inside the safe region ``ok``.

    Parameters
    ----------
    arena : arena
    accepting : list of arena arrays
        Accepting edge sets ``A_j``.
    ok : arena array, optional
        States allowed (default: non-rejecting).

    Returns
    -------
    FixpointResult
        ``layers[j]`` are the attractor layers towards ``A_j`` within the final ``Z``.
    """
    ok = arena.complement(arena.rejecting_states()) if ok is None else ok
    Z = safety(arena, ok).win
    outer = inner = 0
    while True:
        outer += 1
        LZ = keep(arena, arena.lift(Z))
        Zn = Z.copy()
        layers = []
        for A in accepting:
            Y, lay, it = _attractor(arena, A & LZ, Z)
            inner += it
            Zn = keep(arena, Zn & Y)
            layers.append(lay)
        if equal(arena, Zn, Z):
            return FixpointResult(Z, layers, {"outer": outer, "inner": inner})
        Z = Zn


def buchi(arena: Arena, accepting: ArenaSet, *, ok: ArenaSet | None = None) -> FixpointResult:
    """Büchi: the one-set case of :func:`generalized_buchi`."""
    return generalized_buchi(arena, [accepting], ok=ok)


def co_buchi(arena: Arena, accepting: ArenaSet, *, ok: ArenaSet | None = None) -> FixpointResult:
    """Finitely many ``accepting`` edges: ``mu X. nu Y. pre((~A & lift(Y)) | lift(X))`` within ``ok``.

    The layers are the rounds of ``X``: a strategy keeps to non-accepting edges
    inside its round, or moves to an earlier round.
    """
    ok = arena.complement(arena.rejecting_states()) if ok is None else ok
    X = arena.empty()
    layers = []
    outer = inner = 0
    notA = arena.complement(accepting)
    while True:
        outer += 1
        LX = keep(arena, arena.lift(X))
        Y = ok.copy()
        while True:
            inner += 1
            Yn = keep(arena, arena.pre((notA & arena.lift(Y)) | LX) & ok)
            if equal(arena, Yn, Y):
                break
            Y = Yn
        Xn = keep(arena, X | Y)
        if equal(arena, Xn, X):
            return FixpointResult(X, [layers], {"outer": outer, "inner": inner})
        layers.append(Xn)
        X = Xn
