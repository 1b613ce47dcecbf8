"""Sweeps stopped once a candidate cannot win choose exactly what full sweeps choose."""

from __future__ import annotations

import numpy as np
import pytest
from tests.test_passes import _random_case

from shiftsynth.dynamics.moments import noise_maps
from shiftsynth.dynamics.outputs import one_step
from shiftsynth.theory.maxima import ChunkCache, exact_moment
from shiftsynth.theory.moment_weight import select_moment_P

CASES = [(s, sw, d, nz) for s in range(4) for sw in (False, True) for d in (False, True) for nz in ("none", "additive", "multiplicative")]


def _setup(seed, switched, discrete, noise):
    system, inputs, P, x_s, rng = _random_case(seed, switched, discrete, noise)
    os_ = one_step(system, inputs, 0.3)
    nm = noise_maps(os_.affine, system.diffusion, 0.3, discrete=discrete)
    return os_, nm, P, x_s, rng


@pytest.mark.parametrize("seed,switched,discrete,noise", CASES)
def test_stopped_sweep_is_a_lower_bound_above_the_threshold(seed, switched, discrete, noise):
    os_, nm, P, x_s, _ = _setup(seed, switched, discrete, noise)
    N = 6
    full = exact_moment(os_, x_s, N, P=P, noise=nm, max_rows=os_.n_letters**2)
    if full.a >= 1:
        pytest.skip("this random P does not contract the second moment")
    assert full.complete
    # a threshold above the true eps: the sweep runs to the end and gives the same numbers
    same = exact_moment(os_, x_s, N, P=P, noise=nm, max_rows=os_.n_letters**2, stop_above=full.epsilon)
    assert same.complete and same.epsilon == full.epsilon and same.worst_state == full.worst_state
    # a threshold below it: either the sweep stops (a lower bound above the threshold) or it finishes exactly
    low = 0.5 * full.epsilon
    cut = exact_moment(os_, x_s, N, P=P, noise=nm, max_rows=os_.n_letters**2, stop_above=low)
    if cut.complete:
        assert cut.epsilon == full.epsilon
    else:
        assert low < cut.epsilon <= full.epsilon


def _exhaustive_choice(os_, nm, x_s, cands, N):
    """The first candidate of least eps, every candidate swept to the end (the definition)."""
    best, name = np.inf, None
    for nm_, P in cands:
        e = exact_moment(os_, x_s, N, P=P, noise=nm).epsilon
        if e < best:
            best, name = e, nm_
    return name, best


@pytest.mark.parametrize("seed,switched,discrete,noise", CASES)
def test_ranking_with_stops_chooses_the_exhaustive_winner(seed, switched, discrete, noise):
    os_, nm, P, x_s, rng = _setup(seed, switched, discrete, noise)
    n = P.shape[0]
    cands = [("P", P), ("identity", np.eye(n))]
    for i in range(4):  # random weights, one a scaled copy of P (equal up to scale: the same eps)
        X = rng.normal(size=(n, n))
        cands.append((f"random {i}", X @ X.T + 0.1 * np.eye(n)))
    cands.append(("3 P", 3.0 * P))
    N = 6
    name, P_sel, ranking = select_moment_P(os_, nm, x_s, cands, probe_N=N, cache=ChunkCache())
    everything = cands + _mean_square(os_, nm)
    want_name, want_eps = _exhaustive_choice(os_, nm, x_s, everything, N)
    if not np.isfinite(want_eps):
        assert name == "none"
        return
    # the exhaustive winner, or a weight equal to it up to rounding (P and 3 P are swept as the same normalised matrix)
    full = {c: exact_moment(os_, x_s, N, P=Pc, noise=nm).epsilon for c, Pc in everything}
    assert name == want_name or full[name] == pytest.approx(want_eps, rel=1e-12)
    P_want = dict(everything)[name]
    P_want = 0.5 * (P_want + P_want.T)
    assert np.allclose(P_sel, P_want / np.linalg.eigvalsh(P_want)[0], rtol=1e-9)  # normalised to lambda_min = 1
    by_name = {r[0]: r for r in ranking}
    assert by_name[name][2] and by_name[name][1] == pytest.approx(want_eps, rel=1e-12)
    for cand, P_c in cands:
        e, exact = by_name[cand][1], by_name[cand][2]
        true = exact_moment(os_, x_s, N, P=P_c, noise=nm).epsilon
        if exact:
            assert e == pytest.approx(true, rel=1e-9) or (np.isinf(e) and np.isinf(true))
        else:  # stopped: a lower bound that already exceeds the winner
            assert want_eps < e <= true * (1 + 1e-12)


def _mean_square(os_, nm):
    """The ranking adds the mean-square Lyapunov solution: include it in the exhaustive reference."""
    from shiftsynth.theory.moment_weight import mean_square_lyapunov

    ms = mean_square_lyapunov(os_, nm)
    return [] if ms is None else [("mean-square Lyapunov solution", ms)]


@pytest.mark.parametrize("stem", ["quest_thermal10", "rooms", "traffic_lownoise"])
def test_best_horizon_is_the_least_over_all_horizons(stem):
    """check's best_N / best_epsilon (stopped sweeps) against every horizon swept in full."""
    import shiftsynth
    from shiftsynth.theory.context import Context
    from shiftsynth.theory.parameters import _moment_candidates

    cert = shiftsynth.certify(f"examples/{stem}.toml")
    terms = cert.analysis.theorems["exact_moment"].sound.terms
    spec = cert.spec
    c = cert.certificate
    cands = _moment_candidates(spec.system, spec.inputs, spec.abstraction, c) if c.origin not in ("given", "none") else []  # as analyse
    ctx = Context(spec.system, spec.inputs, spec.abstraction, c, None, 3**12, cands)
    N = cert.analysis.N
    full = [exact_moment(ctx.onestep, ctx.x_s, n, P=ctx.P_moment, noise=ctx.noise).epsilon for n in range(1, N + 1)]
    want = int(np.argmin(full)) + 1
    assert terms["best_N"] == want
    assert terms["best_epsilon"] == pytest.approx(full[want - 1], rel=1e-12)
