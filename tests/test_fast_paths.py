"""The fast paths of the implicit arena and of the preference values against the implementations they replaced.

``bits.spread`` against the byte table ``bits._spread_by_table``; ``reverse_digits`` against indexing with
``digit_reversal``; ``ShiftProductArena.lift`` against ``_lift_by_masks``; every fixpoint solver
(``fixpoints.py`` and Zielonka) run with the new primitives against the same solver with the old ones
swapped in, for safety, reachability, Büchi, generalised Büchi, co-Büchi and parity; and
``preference_values`` against ``_preference_values_reference`` on solved winning regions (the fast
path) and on arbitrary sets (the fallback).
"""

from __future__ import annotations

import contextlib

import numpy as np
import pytest

from shiftsynth.core.abstraction import Abstraction
from shiftsynth.core.automaton import DeterministicAutomaton
from shiftsynth.core.shift import ShiftSystem
from shiftsynth.solvers import bits, prefer, product, synthesis
from shiftsynth.solvers.fixpoints import reachability
from shiftsynth.solvers.product import ShiftProductArena, digit_reversal, reverse_digits
from shiftsynth.solvers.synthesis import solve_product, synthesize


def _abstraction(rng, L, N, E=1):
    shift = ShiftSystem(L, N, n_controlled=L // E, n_adversarial=0 if E == 1 else E)
    names = ("o0", "o1", "m0")
    out_bits = rng.random((shift.n_states, 2)) < rng.uniform(0.6, 0.95, size=2)  # mostly "safe": non-trivial regions
    state_labels = (out_bits * np.array([1, 2])).sum(axis=1).astype(np.uint8)
    letter_labels = ((rng.integers(0, 2, size=L)) << 2).astype(np.uint8)
    return Abstraction(shift, names, state_labels, letter_labels, output_props=names[:2])


def _automaton(rng, kind, props=("o0", "o1", "m0")):
    n = int(rng.integers(2, 5))
    delta = rng.integers(0, n, size=(n, 8))
    if kind == "safety":
        rej = np.zeros(n, bool)
        rej[-1] = True
        delta[-1] = n - 1
        delta[0, 3] = delta[0, 7] = 0  # the initial state survives where both outputs hold
        marks = np.where(rej, 0, 1).astype(np.uint32)[:, None].repeat(8, axis=1)
        return DeterministicAutomaton(props, delta, 0, "safety", marks, 1, rejecting=rej)
    if kind == "parity":
        pr = rng.integers(0, 4, size=(n, 8))
        return DeterministicAutomaton(props, delta, 0, "parity", (1 << pr).astype(np.uint32), 4, priority=pr)
    sets = {"buchi": 1, "co-buchi": 1, "generalized-buchi": 2}[kind]
    marks = rng.integers(0, 1 << sets, size=(n, 8)).astype(np.uint32)
    return DeterministicAutomaton(props, delta, 0, kind, marks, sets)


@contextlib.contextmanager
def _old_primitives():
    saved = (product.spread, ShiftProductArena.lift)
    product.spread = bits._spread_by_table
    ShiftProductArena.lift = ShiftProductArena._lift_by_masks
    try:
        yield
    finally:
        product.spread, ShiftProductArena.lift = saved


@pytest.mark.parametrize("L", range(1, 12))
def test_spread_matches_the_byte_table(L):
    rng = np.random.default_rng(L)
    for n in (1, 5, 21, 22, 63, 64, 65, 100, 200, 1000, 3**7, 70_001):
        P = bits.pack(rng.random((3, n)) < 0.5)
        garbage = rng.integers(0, 2**63, size=P.shape, dtype=np.uint64) & ~bits.valid_mask(n)
        for Q in (P, P | garbage):  # bits at and beyond n must not leak
            new, old = bits.spread(Q, n, L), bits._spread_by_table(Q, n, L)
            assert new.shape == old.shape and np.array_equal(new, old), (L, n)


@pytest.mark.parametrize(("L", "N"), [(1, 3), (2, 1), (2, 9), (3, 1), (3, 2), (3, 7), (3, 11), (4, 5), (5, 4)])
def test_reverse_digits_matches_the_permutation(L, N):
    rng = np.random.default_rng(N)
    perm = digit_reversal(L, N)
    for A in (rng.random(L**N), rng.random((3, L**N)) < 0.5, rng.integers(0, 9, size=(2, L**N)).astype(np.int8)):
        assert np.array_equal(reverse_digits(A, L, N), A[..., perm])
        assert np.array_equal(reverse_digits(reverse_digits(A, L, N), L, N), A)


def _instance(seed, kind, E=1):
    rng = np.random.default_rng(seed)
    L = int(rng.integers(2, 4)) * E
    N = int(rng.integers(3, 9 if L == 2 else 7))  # rows of one to a few hundred words, blocks not word-aligned
    ab = _abstraction(rng, L, N, E)
    return rng, ab, _automaton(rng, kind)


@pytest.mark.parametrize("seed", range(12))
def test_lift_matches_the_masked_rows(seed):
    rng, ab, aut = _instance(seed, "generalized-buchi")
    arena = ShiftProductArena(ab, aut)
    Z = arena.from_bool(rng.random((arena.n_q, arena.n_x)) < 0.5)
    assert np.array_equal(arena.lift(Z), arena._lift_by_masks(Z))
    B = arena.to_bool(Z)
    assert np.array_equal(B, bits.unpack(Z, arena.n_x)[:, np.argsort(arena.perm)])
    assert np.array_equal(arena.from_bool(B), Z)


def _solutions_agree(a, b) -> None:
    assert np.array_equal(a.win, b.win)
    assert len(a.layers) == len(b.layers)
    for la, lb in zip(a.layers, b.layers, strict=True):
        assert len(la) == len(lb) and all(np.array_equal(x, y) for x, y in zip(la, lb, strict=True))
    ma, mb = getattr(a, "moves", None), getattr(b, "moves", None)
    assert (ma is None) == (mb is None) and (ma is None or np.array_equal(ma, mb))


@pytest.mark.parametrize("kind", ["safety", "buchi", "generalized-buchi", "co-buchi", "parity"])
@pytest.mark.parametrize("E", [1, 2])
@pytest.mark.parametrize("seed", range(6))
def test_solvers_with_new_and_old_primitives_agree(kind, E, seed):
    _, ab, aut = _instance(seed, kind, E)
    new = solve_product(ShiftProductArena(ab, aut), aut)
    with _old_primitives():
        old = solve_product(ShiftProductArena(ab, aut), aut)
    _solutions_agree(new, old)


@pytest.mark.parametrize("player", ["controller", "environment"])
@pytest.mark.parametrize("seed", range(6))
def test_reachability_with_new_and_old_primitives_agrees(player, seed):
    rng, ab, aut = _instance(seed, "buchi", E=2)
    target = rng.random((1, ab.n_states)) < 0.1
    arena = ShiftProductArena(ab, aut)
    T = arena.from_bool(np.repeat(target, arena.n_q, axis=0))
    new = reachability(arena, T, player=player)
    with _old_primitives():
        old = reachability(ShiftProductArena(ab, aut), T, player=player)
    _solutions_agree(new, old)


@pytest.mark.parametrize("kind", ["safety", "buchi", "generalized-buchi", "parity"])
@pytest.mark.parametrize("seed", range(8))
def test_preference_values_match_the_reference_on_winning_regions(kind, seed):
    rng, ab, aut = _instance(seed, kind)
    arena = ShiftProductArena(ab, aut)
    win = solve_product(arena, aut).win
    if not win.any():
        pytest.skip("empty winning region")
    weight = rng.random(arena.L) < 0.5
    start = np.zeros(arena.n_x, bool)
    start[rng.choice(np.flatnonzero(bits.unpack(np.bitwise_or.reduce(win, axis=0)[None], arena.n_x)[0]))] = True
    for s in (None, arena.to_big(start), rng.random(arena.n_x) < 0.3):
        for horizon in (1, 5, 48):
            new = prefer.preference_values(arena, win, weight, horizon=horizon, start_x=s)
            ref = prefer._preference_values_reference(arena, win, weight, horizon=horizon, start_x=s)
            assert np.array_equal(new[0], ref[0]) and new[1:] == ref[1:]


@pytest.mark.parametrize("seed", range(8))
def test_preference_values_match_the_reference_on_any_set(seed):
    """Sets that are not winning regions (dead ends): the fallback gives the reference's numbers."""
    rng, ab, aut = _instance(seed, "buchi")
    arena = ShiftProductArena(ab, aut)
    W = arena.from_bool(rng.random((arena.n_q, arena.n_x)) < rng.uniform(0.2, 0.9))
    weight = rng.random(arena.L) < 0.5
    new = prefer.preference_values(arena, W, weight, horizon=24)
    ref = prefer._preference_values_reference(arena, W, weight, horizon=24)
    assert np.array_equal(new[0], ref[0]) and new[1:] == ref[1:]


@pytest.mark.parametrize("seed", range(6))
def test_synthesized_schedule_and_preference_match_the_old_implementation(seed, monkeypatch):
    _, ab, aut = _instance(seed, "generalized-buchi")
    mask = np.arange(ab.shift.n_controlled) == 0
    sol = synthesize(ab, aut, prefer=mask, prefer_name="p", initial_state=0)
    with _old_primitives(), monkeypatch.context() as m:
        m.setattr(synthesis, "preference_values", prefer._preference_values_reference)
        old = synthesize(ab, aut, prefer=mask, prefer_name="p", initial_state=0)
    assert np.array_equal(sol.initial_win, old.initial_win)
    assert sol.preference == old.preference
    assert (sol.schedule is None) == (old.schedule is None)
    if sol.schedule is not None:
        assert sol.schedule.text() == old.schedule.text()
    if sol.strategy.value is not None:
        assert np.array_equal(sol.strategy.value, old.strategy.value)


def test_the_fast_path_runs_on_winning_regions(monkeypatch):
    """The comparisons above exercise the fast path, not only the fallback."""
    calls = []
    monkeypatch.setattr(prefer, "_iterate", lambda *a, **k: calls.append(1) or _ITERATE(*a, **k))
    for seed in range(8):
        rng, ab, aut = _instance(seed, "buchi")
        arena = ShiftProductArena(ab, aut)
        win = solve_product(arena, aut).win
        if win.any():
            prefer.preference_values(arena, win, rng.random(arena.L) < 0.5, horizon=12)
    assert calls


_ITERATE = prefer._iterate
