"""Synthesis on the shift-automaton product: solve, extract a strategy, optimise the preferred input."""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from shiftsynth.core.abstraction import Abstraction
from shiftsynth.core.automaton import DeterministicAutomaton
from shiftsynth.core.solution import Preference, Solution, Status
from shiftsynth.core.strategy import Strategy
from shiftsynth.errors import UnsupportedError
from shiftsynth.solvers._base import Arena, ArenaSet
from shiftsynth.solvers.bits import n_words
from shiftsynth.solvers.dask_prefer import dask_preference_values
from shiftsynth.solvers.fixpoints import co_buchi, generalized_buchi, safety
from shiftsynth.solvers.prefer import preference_values
from shiftsynth.solvers.product import ShiftProductArena
from shiftsynth.solvers.schedules import improve_schedule
from shiftsynth.solvers.zielonka import zielonka

__all__ = ["PATIENCES", "ProductSolution", "Solved", "solve_only", "solve_product", "synthesize"]

logger = logging.getLogger(__name__)

#: patience values tried for the preferred-input objective
PATIENCES = (0, 1, 2, 3, 4, 6, 8, 12, 16, 24, 32)


@dataclass(frozen=True, slots=True, eq=False, kw_only=True)
class ProductSolution:
    """The solved game of an automaton's acceptance on an arena (before strategy extraction).

    Parameters
    ----------
    win : arena array
        Winning states.
    layers : list of lists of arena arrays
        Attractor layers per acceptance set (Büchi-like) or rounds (co-Büchi); empty otherwise.
    moves : ndarray of int16 or None
        Parity games: the move of every state.
    iterations : dict
    stacked : ndarray, optional
        The layers already stacked as the strategy keeps them (the Dask backend's
        memory-mapped copy); None: :func:`_strategy` stacks ``layers``.
    """

    win: ArenaSet
    layers: list
    moves: np.ndarray | None
    iterations: dict
    stacked: np.ndarray | None = None


def solve_product(arena: Arena, aut: DeterministicAutomaton) -> ProductSolution:
    """Solve the game of the automaton's acceptance on ``arena``."""
    kind = aut.kind
    if kind == "safety":
        res = safety(arena)
        return ProductSolution(win=res.win, layers=[], moves=None, iterations=res.iterations)
    if kind in ("buchi", "generalized-buchi"):
        res = generalized_buchi(arena, [arena.marks(j) for j in range(aut.n_sets)])
        return ProductSolution(win=res.win, layers=res.layers, moves=None, iterations=res.iterations)
    if kind == "co-buchi":
        res = co_buchi(arena, arena.marks(0))
        return ProductSolution(win=res.win, layers=res.layers, moves=None, iterations=res.iterations)
    if kind == "parity":
        res = zielonka(arena)
        return ProductSolution(win=res.win, layers=[], moves=res.strategy, iterations={"calls": res.calls})
    raise UnsupportedError(f"no solver for acceptance kind {kind!r}")


def _strategy(arena, aut, kind, win_p, layers, moves, weight=None, value=None, patience=0, stacked=None) -> Strategy:
    succ = np.where(arena.delta_kept < 0, 0, arena.delta_kept)
    marks = np.asarray(aut.marks)[arena.q_index]
    sk = {"safety": "safety", "buchi": "buchi", "generalized-buchi": "buchi"}.get(kind, kind)
    if stacked is None:
        stacked = arena.stack_layers(layers) if layers and all(layers) else None
    moves_y = None if moves is None else arena.to_little(moves)
    return Strategy(
        kind=sk,
        N=arena.N,
        L=arena.L,
        C=arena.C,
        E=arena.E,
        out_letter=arena.out_letter,
        mode_letter=arena.mode_letter,
        succ=succ,
        marks=marks,
        initial_q=arena.initial_q,
        win=win_p,
        layers=stacked,
        moves=moves_y,
        weight=weight,
        value=value,
        patience=patience,
        letter_names=arena.ab.letter_names,
    )


@dataclass(frozen=True, slots=True, eq=False, kw_only=True)
class Solved:
    """The solved product before strategy extraction (see :func:`solve_only`).

    Parameters
    ----------
    arena : ShiftProductArena
    aut : DeterministicAutomaton
    result : ProductSolution
    initial_win : ndarray of bool, shape (n_x,)
        Shift states winning with the automaton's initial state.
    info : dict
        Sizes, iterations and timings (JSON-ready).
    remote, remote_win : optional
        The Dask arena and its chunked winning region (the Dask backend; the preference
        values are computed there while its cluster is open).
    """

    arena: ShiftProductArena
    aut: DeterministicAutomaton
    result: ProductSolution
    initial_win: np.ndarray
    info: dict
    remote: Any = None
    remote_win: Any = None

    @property
    def win_p(self) -> ArenaSet:
        """Winning product states (bit rows)."""
        return self.result.win


def _gathered(remote, res: ProductSolution) -> ProductSolution:
    """A solution on a distributed arena in the in-process packed layout (bit-identical sets).

    The winning region and the stacked layers (as :meth:`ShiftProductArena.stack_layers`
    pads them) are streamed chunk by chunk into memory-mapped scratch files, so the client
    holds one chunk at a time and the strategy reads them from there.
    """
    win = remote.to_local(res.win, out=remote.scratch((remote.n_q, n_words(remote.n_x))))
    if not (res.layers and all(res.layers)):
        layers = [[remote.to_local(Y) for Y in lay] for lay in res.layers]
        return ProductSolution(win=win, layers=layers, moves=res.moves, iterations=res.iterations)
    m = max(len(lay) for lay in res.layers)
    stacked = remote.scratch((len(res.layers), m, remote.n_q, n_words(remote.n_x)))
    for j, lay in enumerate(res.layers):
        for i, Y in enumerate(lay):
            remote.to_local(Y, out=stacked[j, i])
        stacked[j, len(lay) :] = stacked[j, len(lay) - 1]
    layers = [[stacked[j, i] for i in range(len(lay))] for j, lay in enumerate(res.layers)]
    return ProductSolution(win=win, layers=layers, moves=res.moves, iterations=res.iterations, stacked=stacked)


def solve_only(ab: Abstraction, aut: DeterministicAutomaton, *, arena_factory: Callable | None = None) -> Solved:
    """Build the implicit product arena and solve its game (no strategy yet).

    Parameters
    ----------
    ab : Abstraction
    aut : DeterministicAutomaton
    arena_factory : callable, optional
        Turns the in-process arena into the arena to solve on (the Dask backend's
        :class:`~shiftsynth.solvers.dask_arena.DaskShiftProductArena`); the solution
        is gathered back into the in-process layout.
    """
    t0 = time.perf_counter()
    arena = ShiftProductArena(ab, aut)
    remote = None if arena_factory is None else arena_factory(arena)
    t_arena = time.perf_counter() - t0
    remote_res = None if remote is None else solve_product(remote, aut)
    res = solve_product(arena, aut) if remote_res is None else _gathered(remote, remote_res)
    t_solve = time.perf_counter() - t0 - t_arena
    initial_win = arena.to_bool(res.win[arena.initial_q : arena.initial_q + 1])[0]
    info = {
        "automaton_states": aut.n_states,
        "automaton_states_kept": arena.n_q,
        "arena_states": arena.n_states,
        "winning_states": arena.count(res.win),
        "initial_winning_states": int(np.count_nonzero(initial_win)),
        "iterations": res.iterations,
        "seconds": {"arena": t_arena, "solve": t_solve},
    }
    if remote is not None:
        info["backend"] = {"name": "dask", "chunks": remote.n_c, "chunk_states": remote.S}
    remote_win = None if remote_res is None else remote_res.win
    return Solved(arena=arena, aut=aut, result=res, initial_win=initial_win, info=info, remote=remote, remote_win=remote_win)


def synthesize(
    ab: Abstraction,
    aut: DeterministicAutomaton,
    *,
    prefer: np.ndarray | None = None,
    prefer_name: str = "",
    initial_state: int | None = None,
    horizon: int = 48,
    solved: Solved | None = None,
) -> Solution:
    """Solve the product of an abstraction with a deterministic automaton, extract strategy and schedule.

    Parameters
    ----------
    ab : Abstraction
    aut : DeterministicAutomaton
    prefer : ndarray of bool, shape (n_controlled,), optional
        Controlled modes whose long-run frequency is maximised among winning strategies.
    prefer_name : str
        Name of the preferred proposition, for reports.
    initial_state : int, optional
        Shift state to build the schedule from (the one related to the concrete x0).
    horizon : int
        Value-iteration horizon of the preference objective.
    solved : Solved, optional
        A result of :func:`solve_only` for the same inputs (avoids solving twice).

    Returns
    -------
    Solution
    """
    sv = solve_only(ab, aut) if solved is None else solved
    arena, win_p, layers, moves = sv.arena, sv.result.win, sv.result.layers, sv.result.moves
    initial_win = sv.initial_win
    info = {**sv.info, "seconds": dict(sv.info["seconds"])}
    status = Status.REALIZABLE if initial_win.any() else Status.UNREALIZABLE
    if status is Status.UNREALIZABLE:
        st = _strategy(arena, aut, aut.kind, win_p, [], None)
        return Solution(status, aut.kind, initial_win, st, None, None, None, info)
    t1 = time.perf_counter()
    weight = value = None
    bound = best_h = None
    if prefer is not None:
        weight = np.asarray(prefer, bool)[np.arange(arena.L) // arena.E]
        start = np.zeros(arena.n_x, bool)
        if initial_state is not None and initial_win[initial_state]:
            start[initial_state] = True
        else:
            start = initial_win.copy()
        found = None if sv.remote is None else dask_preference_values(sv.remote, sv.remote_win, weight, horizon=horizon, start_x=start)
        value, bound, best_h = found if found is not None else preference_values(arena, win_p, weight, horizon=horizon, start_x=start)
    strategy = _strategy(arena, aut, aut.kind, win_p, layers, moves, weight, value, 0, stacked=sv.result.stacked)
    preference = schedule = None
    if prefer is not None:
        strategy, preference, schedule = _best_patience(arena, aut, strategy, weight, bound, best_h, initial_state, initial_win, prefer_name)
    elif initial_state is not None and initial_win[initial_state] and arena.E == 1:
        schedule = strategy.schedule(initial_state)
    info["seconds"]["strategy"] = time.perf_counter() - t1
    x0 = initial_state if schedule is not None else None
    return Solution(status, aut.kind, initial_win, strategy, preference, schedule, x0, info)


def _best_patience(arena, aut, strategy, weight, bound, best_h, x0, initial_win, name):
    """Try patiences and short periodic words; return (strategy, Preference, Schedule)."""
    if arena.E > 1 or x0 is None or not initial_win[x0]:
        why = "the schedule depends on the environment's moves" if arena.E > 1 else "no winning initial state to build a schedule from"
        return strategy, Preference(name, None, bound, best_h, 0, why), None
    tried = []
    best = (-1.0, 0, strategy, None)
    patiences = PATIENCES if aut.kind in ("buchi", "generalized-buchi") else (0,)
    for P in patiences:
        st = strategy.with_patience(P)
        sched = st.schedule(x0)
        freq = sched.frequency(weight)
        tried.append((P, freq))
        if freq > best[0] + 1e-12:
            best = (freq, P, st, sched)
        if freq >= bound - 1e-9:
            break
    freq, P, st, sched = best
    how = f"the strategy with patience {P}"
    if freq < bound - 1e-9:
        better = improve_schedule(st, x0, weight, sched)
        if better is not None and better.frequency(weight) > freq + 1e-12:
            sched, freq = better, better.frequency(weight)
            how = "a short periodic word after the strategy's lead-in"
    if freq >= bound - 1e-9:
        why = f"{how} attains the upper bound: it is optimal"
    elif aut.kind in ("buchi", "generalized-buchi"):
        why = f"acceptance forces detours: the best cycle inside the winning region allows at most {bound:.4g}; {how} reaches {freq:.4g}"
    else:
        why = f"{how} reaches {freq:.4g}; the bound {bound:.4g} may not be attainable from this initial state"
    return st, Preference(name, freq, bound, best_h, P, why, tuple(tried)), sched
