"""Refinement: controllers (schedule and feedback), their exports, claims along a loop, environments, validation masks."""

from __future__ import annotations

import itertools
import json

import numpy as np
import pytest

from shiftsynth import synthesize
from shiftsynth.core.controller import FeedbackController, ScheduleController, parse_schedule
from shiftsynth.core.sets import BoxSet
from shiftsynth.core.shift import ShiftSystem
from shiftsynth.errors import ShapeError, SpecError, UnsupportedError
from shiftsynth.pipeline.closedloop import guarantee_of
from shiftsynth.refine import (
    claimed_instants,
    given_schedule,
    random_environments,
    refine_controller,
    shift_path,
    simulate,
    validate,
    worst_case_environment,
)
from shiftsynth.specs.loader import loads_spec

NAMES = ("a", "b", "c")
VALUES = np.array([[0.0, 1.0], [1.0, 0.0], [2.0, 2.0]])


@pytest.fixture(scope="module")
def zone(examples):
    return synthesize(str(examples / "zone_weather.toml"))


@pytest.fixture(scope="module")
def sq(examples):
    return synthesize(str(examples / "rooms_sq.toml"))


# -- schedules ------------------------------------------------------------------------------------
def test_schedule_curve_is_piecewise_constant():
    ctl = ScheduleController(np.array([2]), np.array([0, 1]), 0.25, NAMES, VALUES, "s", 7)
    assert ctl.letters(6).tolist() == [2, 0, 1, 0, 1, 0]
    t = np.array([0.0, 0.2499, 0.25, 0.5, 0.74, 0.75, 10.0])
    assert ctl.mode(t).tolist() == [2, 2, 0, 1, 1, 0, ctl.letters(41)[40]]
    np.testing.assert_array_equal(ctl(t), VALUES[ctl.mode(t)])
    assert ctl(3 * 0.25).tolist() == VALUES[0].tolist()  # 0.75 / 0.25 is 2.9999999999999996: rounded to period 3
    assert ctl.text() == "c (a b)^omega" and not ctl.switched
    with pytest.raises(ShapeError, match="controller time must be finite and >= 0"):
        ctl.mode(-1.0)


def test_switched_schedule_returns_modes():
    ctl = ScheduleController(np.array([], np.int64), np.array([1, 0]), 1.0, ("off", "on"), np.zeros((2, 0)))
    assert ctl.switched and ctl([0.5, 1.5, 2.0]).tolist() == [1, 0, 1]
    doc = ctl.to_json()
    assert doc["modes"] == {"off": None, "on": None} and doc["input"] == "mode (switched system)"
    back = ScheduleController.from_json(json.loads(json.dumps(doc)))
    assert back.switched and back.text() == ctl.text()


def test_schedule_json_and_csv_round_trip():
    ctl = ScheduleController(np.array([2, 2]), np.array([0, 1, 1]), 0.1, NAMES, VALUES, "h", 5, "paper")
    back = ScheduleController.from_json(json.loads(json.dumps(ctl.to_json())))
    assert back.text() == ctl.text() and back.origin == "paper" and back.initial_state == 5 and back.tau == 0.1
    np.testing.assert_array_equal(back.values, VALUES)
    rows = ctl.to_csv().splitlines()
    assert rows[0] == "part,step,t_start,t_end,mode,u_1,u_2"
    # times and inputs rounded to 12 significant digits (issue 13, item 7: no 0.30000000000000004 in CSV files)
    assert rows[1] == "prefix,0,0,0.1,c,2,2" and rows[3] == "period,0,0.2,0.3,a,0,1"
    assert len(rows) == 1 + 5


@pytest.mark.parametrize(
    "args, match",
    [
        ((np.array([0]), np.array([], np.int64), 1.0, NAMES, VALUES), r"period has shape \(0,\); expected \(p,\) with p >= 1"),
        ((np.array([3]), np.array([0]), 1.0, NAMES, VALUES), r"mode indices must lie in \[0, 3\); got \[3, 0\]"),
        ((np.array([0]), np.array([0]), 0.0, NAMES, VALUES), r"tau must be > 0; got 0.0"),
        ((np.array([0]), np.array([0]), 1.0, NAMES, VALUES[:2]), r"values has shape \(2, 2\); expected \(3, m\)"),
    ],
)
def test_schedule_controller_errors(args, match):
    with pytest.raises(ShapeError, match=match):
        ScheduleController(*args)


@pytest.mark.parametrize(
    "text, prefix, period",
    [
        ("a b (c a)^omega", [0, 1], [2, 0]),
        ("(b)^omega", [], [1]),
        ("c a", [], [2, 0]),
        ("a (b c)", [0], [1, 2]),
        ("  a  ( b c ) ^ omega ", [0], [1, 2]),
    ],
)
def test_parse_schedule(text, prefix, period):
    p, c = parse_schedule(text, NAMES)
    assert p.tolist() == prefix and c.tolist() == period


@pytest.mark.parametrize(
    "text, match",
    [
        ("a (b", r"cannot read schedule 'a \(b'; write 'prefix \(period\)\^omega'"),
        ("a ()^omega", r"schedule 'a \(\)\^omega' has an empty period"),
        ("", r"schedule '' has an empty period"),
        ("a (d)^omega", r"unknown mode 'd' in schedule 'a \(d\)\^omega'; modes are: a, b, c"),
        ("(a) (b)", r"cannot read schedule"),
    ],
)
def test_parse_schedule_errors(text, match):
    with pytest.raises(SpecError, match=match):
        parse_schedule(text, NAMES)


def test_spec_simulation_section():
    base = """\
[system]
A = [[-1.0]]
B = [[1.0]]
[inputs]
modes = { lo = [0.0], hi = [1.0] }
[abstraction]
tau = 0.5
N = 2
[simulation]
runs = 100
schedules = { mine = "lo (hi lo)^omega" }
"""
    spec = loads_spec(base, path="s.toml")
    assert spec.simulation.runs == 100 and spec.simulation.schedules == (("mine", "lo (hi lo)^omega"),)
    assert spec.simulation.substeps == 50 and spec.simulation.seed is None
    with pytest.raises(SpecError, match=r"s.toml:11: simulation.schedules.mine: unknown mode 'up' in schedule 'up'; modes are: lo, hi"):
        loads_spec(base.replace('"lo (hi lo)^omega"', '"up"'), path="s.toml")
    with pytest.raises(SpecError, match=r"simulation.colour: unknown key 'colour'"):
        loads_spec(base + "colour = 1\n", path="s.toml")
    with pytest.raises(SpecError, match=r"simulation.runs: must be > 0; got 0"):
        loads_spec(base.replace("runs = 100", "runs = 0"), path="s.toml")


# -- refinement of solutions -----------------------------------------------------------------------
def test_refine_schedule_matches_the_solution(sq):
    sol = sq.solution
    ctl = refine_controller(sol, sq.spec.inputs, 10.0, time_unit="min")
    assert isinstance(ctl, ScheduleController)
    assert ctl.text() == sol.schedule.text() and ctl.initial_state == sol.initial_state
    np.testing.assert_array_equal(ctl.letters(40), sol.schedule.letters(40))
    # the refined schedule stays in the winning region of the product
    st = sol.strategy
    q, x = st.initial_q, ctl.initial_state
    for a in ctl.letters(3 * st.N):
        q, x, _ = st.step(q, x, int(a))
        assert st.winning(q, x)


def test_refine_feedback_controller(zone):
    sol, inputs = zone.solution, zone.spec.inputs
    with pytest.raises(UnsupportedError, match="no abstract initial state given"):
        refine_controller(sol, inputs, 10.0)
    ctl = refine_controller(sol, inputs, 10.0, initial_state=zone.initial.state)
    assert isinstance(ctl, FeedbackController) and ctl.n_adversarial == 2
    st = sol.strategy
    env = random_environments(2, 40, 3, seed=4)
    for seq in env:
        letters = ctl.respond(seq)
        np.testing.assert_array_equal(letters % 2, seq)  # the environment's modes are the ones observed
        q, x = st.initial_q, ctl.initial_state
        run = ctl.start()
        for e, a in zip(seq, letters, strict=True):
            assert st.allowed(q, x)[a // 2]  # every chosen mode keeps the play winning against both weathers
            assert run.mode() == a // 2 and run.peek(e) == st.step(q, x, int(a))[1]
            run.observe(int(e))
            q, x, _ = st.step(q, x, int(a))
    with pytest.raises(ShapeError, match=r"adversarial mode 2 is out of range; expected 0 <= e < 2"):
        ctl.start().observe(2)
    doc = ctl.to_json()
    assert doc["kind"] == "feedback" and doc["adversarial_modes"] == {"cold": [-3.0], "mild": [3.0]} and doc["strategy"]["file"] == "strategy.npz"


def test_refine_errors(zone, sq):
    with pytest.raises(UnsupportedError, match="a fixed schedule needs a problem without adversarial modes"):
        given_schedule("x", "(low)^omega", zone.spec.inputs, 10.0)
    st = sq.solution.strategy
    losing = int(np.flatnonzero(~sq.solution.initial_win)[0])
    with pytest.raises(UnsupportedError, match=f"abstract initial state {losing} is not winning"):
        refine_controller(sq.solution, sq.spec.inputs, 10.0, initial_state=losing)
    assert not st.winning(st.initial_q, losing)


def test_unrealizable_has_no_controller(examples):
    syn = synthesize(str(examples / "zone_weather.toml"), formula="G comfort & G F !comfort")
    assert not syn.solution.realizable
    with pytest.raises(UnsupportedError, match="not realizable on the abstraction"):
        refine_controller(syn.solution, syn.spec.inputs, 10.0)


# -- claims along a loop ---------------------------------------------------------------------------
@pytest.mark.parametrize("L, N", [(2, 3), (3, 2), (4, 4)])
def test_shift_path_matches_shift_system(L, N):
    rng = np.random.default_rng(L * 10 + N)
    letters = rng.integers(0, L, 25)
    s = ShiftSystem(L, N)
    x = 5 % s.n_states
    want = [x]
    for a in letters:
        x = int(s.successor(x, a))
        want.append(x)
    assert shift_path(5 % s.n_states, letters, n_letters=L, N=N).tolist() == want
    with pytest.raises(ShapeError, match=r"letters must be a 1-d array of letters in \[0, 2\)"):
        shift_path(0, [0, 2], n_letters=2, N=2)


def test_claimed_instants_read_the_labels(sq):
    ab = sq.abstracted.abstraction
    letters = sq.solution.schedule.letters(20)
    path = shift_path(sq.solution.initial_state, letters, n_letters=ab.n_letters, N=ab.shift.N)
    claims = claimed_instants(ab.state_labels, {"comfort": ab.bit("comfort")}, path)
    assert claims["comfort"].all()  # a winning play of G comfort: labelled throughout, instant 0 (x0) included
    np.testing.assert_array_equal(claims["comfort"][1:], ab.has("comfort")[path[1:]])


def test_guarantee_adds_the_label_radius_for_sq(sq):
    g = guarantee_of(sq)
    assert g.delta == 0.6 and g.covered and g.certified
    ini = sq.initial
    assert "plus the label radius delta = 0.6" in g.basis
    # x0 is nearer its abstract state than the relation's level: the level set through x0 certifies less than 0.4
    assert ini.epsilon_from_x0 is not None and ini.epsilon_from_x0 < 0.4 and g.epsilon == pytest.approx(ini.epsilon_from_x0 + 0.6)


# -- environments -----------------------------------------------------------------------------------
def test_random_environments_are_seeded():
    a, b = random_environments(3, 50, 4, seed=7), random_environments(3, 50, 4, seed=7)
    np.testing.assert_array_equal(a, b)
    assert a.shape == (4, 50) and set(np.unique(a)) == {0, 1, 2}
    assert not np.array_equal(a, random_environments(3, 50, 4, seed=8))
    with pytest.raises(UnsupportedError, match="needs n_adversarial, K, count >= 1"):
        random_environments(0, 5, 1, seed=0)


def test_worst_case_environment_seeks_the_boundary(zone):
    spec, ab = zone.spec, zone.abstracted.abstraction
    ctl = refine_controller(zone.solution, spec.inputs, spec.abstraction.tau, initial_state=zone.initial.state)
    comfort = spec.proposition("comfort").region
    sets = {"comfort": comfort, "cozy": spec.proposition("cozy").region}
    bits = {n: ab.bit(n) for n in sets}
    worst = worst_case_environment(ctl, spec.system, spec.inputs, spec.initial, 30, sets, ab.state_labels, bits)
    np.testing.assert_array_equal(worst, worst_case_environment(ctl, spec.system, spec.inputs, spec.initial, 30, sets, ab.state_labels, bits))

    def closest(env):  # the adversary's objective: max over instants of the signed distance to the claimed sets
        from shiftsynth.refine import noise_free

        letters = ctl.respond(env)
        nf = noise_free(spec.system, spec.inputs, spec.initial, letters, spec.abstraction.tau)
        path = shift_path(ctl.initial_state, letters, n_letters=ab.n_letters, N=ab.shift.N)
        claims = claimed_instants(ab.state_labels, bits, path)
        signed = [np.where(claims[n], sets[n].dist_lower(nf.states) - sets[n].depth_lower(nf.states), -np.inf) for n in sets]
        return float(np.max(signed))

    randoms = [closest(e) for e in random_environments(2, 30, 8, seed=1)]
    assert closest(worst) >= max(randoms) - 1e-9


# -- validation at claimed instants -------------------------------------------------------------------
def test_validate_counts_only_claimed_instants():
    from shiftsynth.core.spec import Diffusion, Inputs, LinearDrift, System

    sys_ = System("s", "continuous", "s", 1, LinearDrift(-np.eye(1), np.eye(1), np.zeros(1)), Diffusion("additive", Sigma=0.05 * np.eye(1)))
    inputs = Inputs(("lo", "hi"), np.array([[0.0], [3.0]]))
    box = BoxSet(np.array([-0.5]), np.array([1.0]))
    letters = [0, 0, 1, 1, 1, 0]
    sim = simulate(sys_, inputs, np.zeros(1), letters, 1.0, runs=3000, seed=0, sets={"box": box})
    everywhere = validate(sim, 0.3, {"box": box})
    assert everywhere.verdict == "violated"  # under "hi" the state leaves the box by far more than 0.3
    mask = np.array([False, True, True, False, False, False, False])
    claimed = validate(sim, 0.3, {"box": box}, instants={"box": mask})
    s = claimed.sets[0]
    assert claimed.verdict == "holds" and s.worst in (1, 2) and s.instants.tolist() == mask.tolist()
    assert s.claimed_max("dist_mean") == pytest.approx(float(s.dist_mean[mask].max()))
    doc = claimed.to_json()["sets"]["box"]
    assert doc["claimed_instants"] == 2 and doc["max_upper"] == pytest.approx(float(s.upper[mask].max()))
    assert "(2 claimed instants)" in claimed.lines()[0]
    none = validate(sim, 0.3, {"box": box}, instants={"box": np.zeros(7, bool)})
    assert none.verdict == "inconclusive" and none.lines() == ("box: inconclusive: no sampling instant claims this set",)
    assert none.to_json()["sets"]["box"]["max_upper"] is None
    with pytest.raises(ShapeError, match=r"instants\['box'\] has shape \(3,\); expected \(7,\), one flag per sampling instant"):
        validate(sim, 0.3, {"box": box}, instants={"box": np.ones(3, bool)})


def test_simulate_reports_progress(examples):
    from shiftsynth.specs.loader import load_spec

    s = load_spec(examples / "rooms_sq.toml")
    seen = []
    simulate(s.system, s.inputs, s.initial, [0, 3, 3], s.abstraction.tau, runs=2100, seed=0, chunk=1024, progress=seen.append)
    assert len(seen) == 3 * 3 and seen[-1] == pytest.approx(1.0) and all(b > a for a, b in itertools.pairwise(seen))


def test_sq_initial_state_is_related_by_the_moment_bound(sq):
    """S_q: x0 is related to x_q when (x0 - m)^T P (x0 - m) + lambda_max(P) tr Cov H_q <= level (exact moments)."""
    from shiftsynth.refine import exact_moments

    spec, ab = sq.spec, sq.abstracted.abstraction
    rel = sq.certified.relation
    assert rel.name == "exact_moment_q" and sq.initial.covered
    x = sq.initial.state
    word = ShiftSystem(ab.n_letters, ab.shift.N).decode(x)
    ex = exact_moments(spec.system, spec.inputs, np.asarray(rel.x_s), word, spec.abstraction.tau)
    P = np.asarray(rel.P)
    d = ex.mean[-1] - spec.initial
    want = d @ P @ d + np.linalg.eigvalsh(P)[-1] * np.trace(ex.covariance[-1])
    assert sq.initial.distance == pytest.approx(want, rel=1e-9)
    assert want <= rel.level and d @ P @ d + np.trace(P @ ex.covariance[-1]) <= want + 1e-12
