"""The tube as a relation (issue 14): soundness against brute force, exact moments and Monte Carlo; the spec option,
auto, the initial-state test from x0 with exact windows, and the lower bound every check prints.

Independent references: brute force over all abstract states and input sequences (mean part), the package's
exact moment propagation (``refine.exact_moments``, a stacked generator) and its exponential-integrator
simulator (``refine.simulate``).
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

import shiftsynth
from shiftsynth.core.relation import RelationKind
from shiftsynth.core.spec import Diffusion, Inputs, LinearDrift, System
from shiftsynth.refine import exact_moments, simulate
from shiftsynth.theory.coverage import relatedness
from shiftsynth.theory.tube_condition import TubeEngine
from shiftsynth.theory.tube_initial import initial_rows, initial_windows


def random_system(seed: int, n: int, L: int, time: str, noise: str = "none", scale: float = 0.1):
    """A random stable linear system with L modes entering additively (inputs u in R^n)."""
    rng = np.random.default_rng(seed)
    M = rng.standard_normal((n, n))
    if time == "discrete":
        A = 0.75 * M / max(abs(np.linalg.eigvals(M)))
    else:
        A = M - (max(np.linalg.eigvals(M).real) + 0.8) * np.eye(n)
    if noise == "additive":
        d = Diffusion("additive", Sigma=scale * rng.standard_normal((n, n)))
    elif noise == "multiplicative":
        d = Diffusion("multiplicative", G=scale * np.eye(n)[None])
    else:
        d = Diffusion("none")
    system = System("r", time, "s", n, LinearDrift(A, np.eye(n), np.zeros(n)), d)
    inputs = Inputs(tuple(f"u{i}" for i in range(L)), rng.uniform(-2, 3, (L, n)))
    return system, inputs, rng.uniform(0, 4, n)


def brute_force(engine: TubeEngine, N: int, steps: int, x0=None) -> np.ndarray:
    """Per abstract state: max over all continuations of length ``steps`` and k <= steps of ||x_k - Hbar(x_q,k)||_inf."""
    aff = engine.onestep.affine
    Ad, b, L = aff.Ad[0], aff.bd, aff.n_letters
    H = np.empty((L**N, Ad.shape[0]))
    for idx, w in enumerate(itertools.product(range(L), repeat=N)):
        y = engine.x_s.copy()
        for u in w:
            y = Ad @ y + b[u]
        H[idx] = y
    conts = np.array(list(itertools.product(range(L), repeat=steps)), dtype=np.int64)
    out = np.empty(L**N)
    for w in range(L**N):
        x = np.repeat((H[w] if x0 is None else x0)[None], len(conts), axis=0)
        idx = np.full(len(conts), w)
        best = np.abs(x - H[idx]).max(axis=1)
        for k in range(steps):
            x = x @ Ad.T + b[conts[:, k]]
            idx = (idx % L ** (N - 1)) * L + conts[:, k]
            best = np.maximum(best, np.abs(x - H[idx]).max(axis=1))
        out[w] = best.max()
    return out


CASES = [
    (s, n, L, t)
    for s, (n, L, t) in enumerate(
        [(2, 3, "discrete"), (3, 2, "continuous"), (4, 3, "discrete"), (5, 2, "continuous"), (6, 2, "discrete"), (6, 3, "continuous")]
    )
]


@pytest.mark.parametrize("seed,n,L,time", CASES)
def test_tube_bounds_brute_force_and_is_tight_without_noise(seed, n, L, time):
    """Acceptance: the tube >= the brute-force maximum over all input sequences up to length 10 and all abstract states;
    without noise the lower bound (a witness sequence) equals it to 1e-9."""
    system, inputs, x_s = random_system(200 + seed, n, L, time)
    eng = TubeEngine(system, inputs, 0.4, x_s)
    N = 2
    steps = 10 if L == 2 else 7
    bf = brute_force(eng, N, steps).max()
    b = eng.bound(N)
    assert b.epsilon >= bf * (1 - 1e-13)
    assert b.epsilon_lower <= b.epsilon and b.tightness <= 1 + 1e-9
    # the lower bound is the witness's value minus its rounding allowance (fp_error); the witness may need > `steps` steps
    assert b.epsilon_lower >= bf * (1 - 1e-12) - 2 * b.fp_error or b.witness.k > steps


@pytest.mark.parametrize(
    "time,noise", [("discrete", "additive"), ("continuous", "additive"), ("continuous", "multiplicative"), ("discrete", "multiplicative")]
)
def test_exact_moments_and_monte_carlo_along_the_witness_stay_below(time, noise):
    """Acceptance: along the witness, the exact moments and a Monte Carlo run of the exponential integrator
    give E||x_k - Hbar(x_q,k)||_inf^2 below eps^2; the lower bound is below both (it is a value they attain)."""
    system, inputs, x_s = random_system(7, 3, 2, time, noise, scale=0.25 if noise == "additive" else 0.2)
    tau, N = 0.4, 2
    eng = TubeEngine(system, inputs, tau, x_s)
    b = eng.bound(N)
    assert math.isfinite(b.epsilon), b.reason
    wit = b.witness
    letters = list(wit.letters) + [0] * 30
    t = eng.tube(N)
    x0 = t.hbar(wit.window)
    applied = letters[N : N + wit.k + 30]
    H = np.array([t.hbar(tuple(letters[j : j + N])) for j in range(len(applied) + 1)])
    ex = exact_moments(system, inputs, x0, applied, tau)
    exact_e2 = np.max((ex.mean - H) ** 2 + np.diagonal(ex.covariance, axis1=1, axis2=2), axis=1)
    assert exact_e2.max() <= b.epsilon**2
    assert b.epsilon_lower**2 <= exact_e2.max() * (1 + 1e-9) + 1e-15
    runs = 4000
    sim = simulate(system, inputs, x0, applied, tau, runs=runs, seed=11, substeps=40, keep=runs, inter_sample=False)
    assert sim.method in ("exponential", "discrete")
    e2 = np.abs(sim.kept - H[None]).max(axis=2) ** 2  # (runs, K + 1)
    mc, se = e2.mean(axis=0), e2.std(axis=0) / math.sqrt(runs)
    assert np.all(mc - 4 * se <= b.epsilon**2)


def _write_spec(tmp_path, body: str, name: str = "s.toml"):
    p = tmp_path / name
    p.write_text(body, encoding="utf-8")
    return p


CHAIN = """
[system]
time = "discrete"
time_unit = "h"
A = [[0.22244, 0, 0, 0, 0], [0.77756, -0.02756, 0, 0, 0], [0, 0.77756, 0.22244, 0, 0], [0, 0, 0.77756, 0.22244, 0], [0, 0, 0, 0.77756, 0.22244]]
B = [[1.0, 0, 0, 0, 0], [0, 1.0, 0, 0, 0], [0, 0, 1.0, 0, 0], [0, 0, 0, 1.0, 0], [0, 0, 0, 0, 1.0]]

[system.diffusion]
kind = "additive"
Sigma = [[0.01, 0, 0, 0, 0], [0, 0.01, 0, 0, 0], [0, 0, 0.01, 0, 0], [0, 0, 0, 0.01, 0], [0, 0, 0, 0, 0.01]]

[inputs]
modes = {{ both_green = [6, 0, 8, 0, 0], red2 = [6, 0, 0, 0, 0], red1 = [0, 0, 8, 0, 0] }}

[abstraction]
tau = 0.002777
N = {N}
epsilon = {eps}
source = [8, 8, 8, 8, 8]
relation = "{relation}"

[propositions]
safe = {{ box = [[0, 16], [0, 16], [0, 16], [0, 16], [0, 16]] }}

[specification]
formula = "G safe"

[initial]
state = [5.0, 7.0, 12.0, 9.5, 11.0]
"""


def test_spec_option_auto_and_json(tmp_path):
    auto = shiftsynth.certify(_write_spec(tmp_path, CHAIN.format(N=10, relation="auto", eps=0.5)))
    assert auto.relation.kind is RelationKind.TUBE and auto.analysis.in_use == "tube"
    em = auto.analysis.theorems["exact_moment"].sound.epsilon
    tube = auto.analysis.theorems["tube"].sound.epsilon
    assert tube < em and auto.relation.epsilon_certified == tube and auto.relation.epsilon == 0.5
    assert auto.relation.epsilon_lower <= tube and auto.relation.tightness == pytest.approx(tube / auto.relation.epsilon_lower)
    forced = shiftsynth.certify(_write_spec(tmp_path, CHAIN.format(N=10, relation="exact-moment", eps=0.5), "em.toml"))
    assert forced.relation.kind is RelationKind.EXACT_MOMENT and forced.relation.epsilon_certified == em
    from shiftsynth.report.check import analysis_json

    doc = analysis_json(auto.analysis, "s.toml")
    assert doc["epsilon_lower"] == auto.relation.epsilon_lower and doc["tightness"] == auto.relation.tightness
    assert doc["theorems"]["exact_moment"]["tightness"] == pytest.approx(em / doc["epsilon_lower"])


def test_initial_state_test_with_exact_windows(tmp_path):
    """Every abstract state's certified precision from x0: equal to the row-wise windowed test (brute-forced in
    test_tube.py), never below the brute force, and at x0 = Hbar(x_q) no larger than the relation's eps."""
    cert = shiftsynth.certify(_write_spec(tmp_path, CHAIN.format(N=3, relation="tube", eps=20.0)))
    spec, rel = cert.spec, cert.relation
    r = relatedness(spec.system, spec.inputs, spec.abstraction.tau, 3, spec.initial, rel)
    assert r.metric == "tube" and r.threshold == rel.epsilon and r.distance.shape == (27,)
    eng = TubeEngine(spec.system, spec.inputs, spec.abstraction.tau, rel.x_s)
    t = eng.tube(3)
    windows = np.array(list(itertools.product(range(3), repeat=3)))
    H = np.array([t.hbar(tuple(w)) for w in windows])
    rows = initial_rows(t, spec.initial[None] - H, windows=windows)
    assert np.all(r.distance <= rows.epsilon * (1 + 1e-12))  # the joint bound may only improve on Minkowski
    assert np.all(r.distance >= rows.mean_sup * (1 - 1e-12))  # and never below the exact mean part
    bf = brute_force(eng, 3, 6, x0=spec.initial)
    assert np.all(r.distance >= bf * (1 - 1e-12))
    d_at_output, _ = initial_windows(t, H[5], rel.epsilon_certified)
    assert d_at_output[5] <= rel.epsilon_certified * (1 + 1e-12)
    # through the pipeline: the guarantee from x0 is max(nearest distance, certified eps)
    syn = shiftsynth.synthesize(spec)
    ini = syn.initial
    assert ini.metric == "tube" and ini.covered is True and ini.distance == pytest.approx(r.distance[ini.state])
    assert rel.epsilon_certified < 20.0 and r.distance[ini.state] <= rel.epsilon


def test_tube_does_not_apply_to_switched_systems(examples):
    cert = shiftsynth.certify(examples / "rooms.toml")
    t = cert.analysis.theorems["tube"].sound
    assert t.epsilon is None and "one drift matrix" in t.reason
    low = cert.analysis.data["lower_bound"]
    assert low["epsilon_lower"] is not None and low["epsilon_lower"] <= cert.relation.epsilon_certified
    assert cert.relation.tightness == pytest.approx(cert.relation.epsilon_certified / low["epsilon_lower"])


def test_switched_lower_bound_is_attained_by_its_sequence(examples):
    """The switched systems' lower bound is the exact value of a concrete sequence (refine.exact_moments, independent)."""
    cert = shiftsynth.certify(examples / "rooms.toml")
    spec, N = cert.spec, cert.N
    low = cert.analysis.data["lower_bound"]
    from shiftsynth.dynamics.outputs import one_step

    os_ = one_step(spec.system, spec.inputs, spec.abstraction.tau)
    L = spec.inputs.n_letters
    best = 0.0
    for u in range(L):
        for v in range(L):
            window = [u] * N
            x0 = np.asarray(cert.relation.x_s, float)
            for a in window:
                x0 = os_.step(x0[None], a)[0]
            ex = exact_moments(spec.system, spec.inputs, x0, [v] * (N + 60), spec.abstraction.tau)
            for k in range(1, N + 61):
                w = (window + [v] * k)[k : k + N]
                h = np.asarray(cert.relation.x_s, float)
                for a in w:
                    h = os_.step(h[None], a)[0]
                best = max(best, float(np.max((ex.mean[k] - h) ** 2 + np.diag(ex.covariance[k]))))
    eta = cert.analysis.data["eta"]["exact"]
    assert low["epsilon_lower"] == pytest.approx(max(math.sqrt(best), eta), rel=1e-9)


def test_tube_floor_is_a_value_of_the_noise(examples):
    """The tube's floor (multiplicative noise) is max_r sqrt(delta_r^2 + Var(w)_r) one period from a constant-input state,
    minimised over N: compared here with the exact moments of that period (refine.exact_moments)."""
    cert = shiftsynth.certify(examples / "traffic.toml")
    spec = cert.spec
    floor = cert.analysis.theorems["tube"].sound.floor
    from shiftsynth.dynamics.outputs import one_step

    os_ = one_step(spec.system, spec.inputs, spec.abstraction.tau)
    vals = []
    for N in range(1, 17):
        lb = 0.0
        for u in range(spec.inputs.n_letters):
            h = np.asarray(cert.relation.x_s, float)
            for _ in range(N):
                h = os_.step(h[None], u)[0]
            ex = exact_moments(spec.system, spec.inputs, h, [u], spec.abstraction.tau)
            lb = max(lb, float(np.sqrt(np.max((ex.mean[1] - h) ** 2 + np.diag(ex.covariance[1])))))
        vals.append(lb)
    assert floor == pytest.approx(min(vals), rel=1e-6)
    assert floor <= cert.relation.epsilon_lower <= cert.relation.epsilon_certified


@pytest.mark.slow
def test_chain_of_300_cells_scales_and_stays_tight():
    """Scale: the 300-cell chain with additive noise (K about 600 steps): tight, and the windowed x0 test agrees with rows."""
    n = 300
    A = 0.22244 * np.eye(n) + 0.77756 * np.eye(n, k=-1)
    A[1, 1] = -0.02756
    B = np.zeros((n, 2))
    B[0, 0] = B[2, 1] = 1.0
    system = System("chain", "discrete", "h", n, LinearDrift(A, B, np.zeros(n)), Diffusion("additive", Sigma=0.01 * np.eye(n)))
    inputs = Inputs(("g", "r2", "r1"), np.array([[6.0, 8.0], [6.0, 0.0], [0.0, 8.0]]))
    eng = TubeEngine(system, inputs, 1.0, np.full(n, 8.0))
    b = eng.bound(4)
    assert b.epsilon_lower <= b.epsilon and b.tightness < 1.05
    t = eng.tube(4)
    x0 = np.full(n, 7.0)
    dist, _ = initial_windows(t, x0, b.epsilon)
    windows = np.array(list(itertools.product(range(3), repeat=4)))[::7]
    H = np.array([t.hbar(tuple(w)) for w in windows])
    rows = initial_rows(t, x0[None] - H, windows=windows)
    assert np.all(dist[::7] <= rows.epsilon * (1 + 1e-12)) and np.all(dist[::7] >= rows.mean_sup * (1 - 1e-12))


def test_initial_windows_do_not_depend_on_the_chunk_size(tmp_path):
    """The chunked tube from x0 (leading digits per chunk, the rest broadcast) equals one whole-array pass, bit for bit,
    and the relatedness scan finds the same nearest, related and best states as argmin over the full arrays."""
    from shiftsynth.theory.coverage import Relatedness
    from shiftsynth.theory.tube_initial import InitialWindows

    N = 11  # trailing blocks hold 3^9 states: chunks of 3^10 and 3^9 (one and two leading digits)
    cert = shiftsynth.certify(_write_spec(tmp_path, CHAIN.format(N=N, relation="tube", eps=20.0)))
    spec, rel = cert.spec, cert.relation
    eng = TubeEngine(spec.system, spec.inputs, spec.abstraction.tau, rel.x_s)
    t = eng.tube(N)
    whole, _ = initial_windows(t, spec.initial, rel.epsilon_certified, max_rows=3**N)
    for rows, d in ((3**10, 1), (3**9, 2), (1000, 2)):
        assert InitialWindows(t, spec.initial, rel.epsilon_certified, max_rows=rows).d == d
        chunked, _ = initial_windows(t, spec.initial, rel.epsilon_certified, max_rows=rows)
        np.testing.assert_array_equal(chunked, whole)
    # against the row-wise windowed test of a sample of states (an independent computation)
    windows = np.array(list(itertools.product(range(3), repeat=N)))[::17]
    whole_s = whole[::17]
    H = np.array([t.hbar(tuple(w)) for w in windows])
    rowwise = initial_rows(t, spec.initial[None] - H, windows=windows)
    assert np.all(whole_s <= rowwise.epsilon * (1 + 1e-12)) and np.all(whole_s >= rowwise.mean_sup * (1 - 1e-12))
    rng = np.random.default_rng(5)
    win = rng.random(whole.size) < 0.3
    threshold = float(np.quantile(whole, 0.2))
    assert relatedness(spec.system, spec.inputs, spec.abstraction.tau, N, spec.initial, rel).distance.tolist() == whole.tolist()
    r = Relatedness(InitialWindows(t, spec.initial, rel.epsilon_certified, max_rows=3**9).chunks, whole.size, threshold, "tube")  # 9 chunks
    s = r.scan(win)
    related = whole <= threshold
    np.testing.assert_array_equal(s.related, related)
    assert s.n_related == related.sum() and s.n_related_winning == (related & win).sum()
    assert s.nearest.state == int(np.argmin(whole)) and s.nearest.distance == whole.min()
    idx = np.flatnonzero(related & win)
    assert s.best.state == int(idx[np.argmin(whole[idx])])
    idx = np.flatnonzero(win)
    assert s.nearest_winning.state == int(idx[np.argmin(whole[idx])])


def test_check_and_the_initial_state_share_the_windows_they_agree_on(examples):
    """check's x0 summary and synthesize's initial-state scan build the tube windows once; the numbers are a fresh build's."""
    import shiftsynth.theory.tube_initial as ti

    syn = shiftsynth.synthesize(examples / "quest_traffic.toml")
    spec, rel = syn.spec, syn.certified.relation
    kept = ti._LAST_WINDOWS[3]
    assert ti._LAST_WINDOWS[0] is spec.system  # the summary's windows, found again by choose_initial
    fresh = ti.InitialWindows(TubeEngine(spec.system, spec.inputs, spec.abstraction.tau, rel.x_s).tube(12), spec.initial, rel.epsilon_certified)
    d_kept = np.concatenate([d for _, d in kept.chunks()])
    d_fresh = np.concatenate([d for _, d in fresh.chunks()])
    assert np.array_equal(d_kept, d_fresh)
    assert syn.initial.fallback_distance == pytest.approx(float(d_fresh[syn.initial.fallback])) or syn.initial.distance == pytest.approx(
        float(d_fresh[syn.initial.state])
    )
    # another x0 is another entry
    other = ti.shared_windows(
        spec.system, spec.inputs, spec.abstraction.tau, rel.x_s, 12, spec.initial + 0.1, rel.epsilon_certified, lambda: fresh.tube
    )
    assert other is not kept and ti._LAST_WINDOWS[3] is other
