"""The Dask backend against the local one, bit for bit, on a LocalCluster of two worker processes.

Three levels: labels computed on the workers by block ranges of the output tree (point and robust
labels); the chunked arena's fixpoints (random labelled shift systems and automata of every
acceptance kind, with and without an environment player, several chunk sizes); and the whole pipeline (``shiftsynth.synthesize`` on the traffic example at N = 10 and 11 with
safety, Büchi, generalised Büchi, co-Büchi and parity objectives, on the same cluster through
``scheduler=``). Winning regions, attractor layers, parity moves, strategies and schedules
must be identical. Without ``dask[distributed]`` the module skips, saying so.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("distributed", reason="the Dask backend's tests need the optional extra: pip install 'shiftsynth[dask]'")

import shiftsynth
from shiftsynth.cli.main import main
from shiftsynth.errors import MissingDependencyError, SpecError
from shiftsynth.pipeline.backend import solver_arena, with_environment
from shiftsynth.solvers.dask_arena import DaskShiftProductArena, chunk_exponent
from shiftsynth.solvers.product import ShiftProductArena
from shiftsynth.solvers.synthesis import solve_product
from test_fast_paths import _abstraction, _automaton

TRAFFIC = "examples/traffic_noisefree.toml"


@pytest.fixture(scope="module")
def client():
    from distributed import Client, LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0") as cluster, Client(cluster) as c:
        yield c


def _same_solution(remote, local_res, remote_res):
    assert np.array_equal(remote.to_local(remote_res.win), local_res.win)
    assert [len(lay) for lay in remote_res.layers] == [len(lay) for lay in local_res.layers]
    for lay_l, lay_r in zip(local_res.layers, remote_res.layers, strict=True):
        for Y_l, Y_r in zip(lay_l, lay_r, strict=True):
            assert np.array_equal(remote.to_local(Y_r), Y_l)
    if local_res.moves is None:
        assert remote_res.moves is None
    else:
        assert np.array_equal(remote_res.moves, local_res.moves)


KINDS = ("safety", "buchi", "generalized-buchi", "co-buchi", "parity")
CASES = [(kind, 3, 10, 1, 8) for kind in KINDS] + [(kind, 4, 6, 2, 5) for kind in KINDS]
CASES += [(kind, 2, 12, 1, 9) for kind in ("safety", "generalized-buchi")]  # N = 12 (the longer runs are above)


@pytest.mark.parametrize(("kind", "L", "N", "E", "k"), CASES)
def test_fixpoints_bit_identical(client, kind, L, N, E, k):
    rng = np.random.default_rng([L, N, E, len(kind)])
    ab = _abstraction(rng, L, N, E)
    aut = _automaton(rng, kind)
    local = ShiftProductArena(ab, aut)
    expected = solve_product(local, aut)
    remote = DaskShiftProductArena(local, client, chunk_states=L**k)
    assert remote.n_c == L ** (N - k) >= L  # several chunks, and pre crosses them
    _same_solution(remote, expected, solve_product(remote, aut))


def test_primitives_round_trip(client):
    rng = np.random.default_rng(7)
    ab = _abstraction(rng, 3, 7, 1)
    aut = _automaton(rng, "buchi")
    local = ShiftProductArena(ab, aut)
    remote = DaskShiftProductArena(local, client, chunk_states=27)
    Z = local.from_bool(rng.random((local.n_q, local.n_x)) < 0.6)
    Zr = remote.from_local(Z)
    assert np.array_equal(remote.to_local(Zr), Z)
    assert remote.count(Zr) == local.count(Z)
    assert np.array_equal(remote.to_local(remote.lift(Zr)), local.lift(Z))
    U = local.lift(Z) & local.full_edges()
    Ur = remote.lift(Zr) & remote.full_edges()
    for player in ("controller", "environment"):
        assert np.array_equal(remote.to_local(remote.pre(Ur, player=player)), local.pre(U, player=player))
    assert np.array_equal(remote.first_choice(remote.choice_pre(Ur, quant="all")), local.first_choice(local.choice_pre(U, quant="all")))
    assert np.array_equal(remote.to_local(remote.complement(Zr)), local.complement(Z))


FORMULAS = {
    "safety": "G safe",
    "buchi": "G safe & G F red1",
    "generalized-buchi": "G safe & G F red1 & G F red2",
    "co-buchi": "G safe & F G red1",
    "parity": "G safe & (G F red1 -> G F red2)",
}


def _strategy_arrays(syn):
    st = syn.solution.strategy
    return {name: getattr(st, name) for name in ("win", "layers", "moves", "value")}


@pytest.mark.parametrize("kind", list(FORMULAS))
def test_pipeline_identical(client, kind):
    N = 11 if kind == "generalized-buchi" else 10
    local = shiftsynth.synthesize(TRAFFIC, formula=FORMULAS[kind], N=N)
    remote = shiftsynth.synthesize(TRAFFIC, formula=FORMULAS[kind], N=N, backend="dask", scheduler=client.scheduler.address, chunk_states=3**8)
    assert local.automaton.kind == kind
    assert np.array_equal(remote.abstracted.abstraction.state_labels, local.abstracted.abstraction.state_labels)
    assert remote.solution.info["backend"] == {"name": "dask", "chunks": 3 ** (N - 8), "chunk_states": 3**8}
    assert np.array_equal(remote.solution.initial_win, local.solution.initial_win)
    assert remote.solution.info["winning_states"] == local.solution.info["winning_states"] > 0
    st = remote.solution.strategy
    assert isinstance(st.win, np.memmap) and (st.layers is None or isinstance(st.layers, np.memmap))  # streamed to scratch files
    assert not st.win.flags.writeable
    for name, a in _strategy_arrays(local).items():
        b = _strategy_arrays(remote)[name]
        assert (a is None and b is None) or np.array_equal(a, b), name
    assert (local.solution.schedule is None) == (remote.solution.schedule is None)
    if local.solution.schedule is not None:
        assert local.solution.schedule.text() == remote.solution.schedule.text()


def test_cli_dask_backend_json(client, tmp_path, capsys):
    code = main(["synthesize", TRAFFIC, "--N", "9", "--backend", "dask", "--scheduler", client.scheduler.address, "--chunk-states", "729", "--json"])
    out = capsys.readouterr().out
    assert code == 0
    assert '"backend"' in out and '"chunks": 27' in out


def test_chunk_exponent_defaults():
    assert chunk_exponent(3, 20) == 13  # 3^13 = 1.6M <= 2^21 < 3^14
    assert 3 ** chunk_exponent(3, 20) >= 1 << 16
    assert chunk_exponent(2, 30) == 21
    assert chunk_exponent(3, 5) == 4  # at most N - 1: every chunk inside one target block


def test_backend_precedence(monkeypatch):
    spec = shiftsynth.load_spec(TRAFFIC)
    assert spec.run.backend == "local"
    assert with_environment(spec, environ={"SHIFTSYNTH_BACKEND": "dask"}).run.backend == "dask"
    monkeypatch.setenv("SHIFTSYNTH_BACKEND", "dask")
    monkeypatch.setenv("SHIFTSYNTH_SCHEDULER", "tcp://example:8786")
    spec = shiftsynth.load_spec(TRAFFIC)
    assert (spec.run.backend, spec.run.scheduler) == ("dask", "tcp://example:8786")
    assert shiftsynth.load_spec(TRAFFIC, backend="local").run.backend == "local"  # the override wins
    monkeypatch.setenv("SHIFTSYNTH_BACKEND", "spark")
    with pytest.raises(SpecError, match="SHIFTSYNTH_BACKEND must be 'local' or 'dask'"):
        shiftsynth.load_spec(TRAFFIC)


def test_run_section_errors(tmp_path):
    text = Path(TRAFFIC).read_text() + '\n[run]\nbackend = "spark"\n'
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(SpecError) as err:
        shiftsynth.load_spec(path)
    assert err.value.line == text.count("\n") and "run.backend" in str(err.value) and "'dask'" in str(err.value)
    path.write_text(Path(TRAFFIC).read_text() + '\n[run]\nbackend = "dask"\nchunk_states = 2187\nworkers = 3\n')
    with pytest.raises(SpecError, match="workers"):
        shiftsynth.load_spec(path)


def test_missing_dask_names_the_extra(monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed now raises ImportError
    with pytest.raises(MissingDependencyError, match=r"pip install 'shiftsynth\[dask\]'"):
        with solver_arena(shiftsynth.load_spec(TRAFFIC, backend="dask").run):
            pass
    assert main(["synthesize", TRAFFIC, "--N", "6", "--backend", "dask"]) == 2
    assert "shiftsynth[dask]" in capsys.readouterr().err


ROBUST = '\n[abstraction]\nlabelling = "robust"\n'


@pytest.mark.parametrize(("spec", "N", "extra"), [(TRAFFIC, 12, ""), (TRAFFIC, 11, ROBUST), ("examples/quest_thermal10.toml", 11, "")])
def test_labels_on_workers_bit_identical(client, monkeypatch, tmp_path, spec, N, extra):
    """Outputs and labels computed on the workers, block range by block range, equal the in-process pass."""
    import shiftsynth.abstractor.parallel as parallel
    from shiftsynth.pipeline.backend import unordered_map

    monkeypatch.setattr(parallel, "TASK_STATES", 2 * 3**8)  # several ranges, returned in any order
    path = Path(spec)
    if extra:
        text = path.read_text().replace("[abstraction]\n", extra.lstrip("\n"), 1)
        path = tmp_path / "robust.toml"  # the eps-ball around each output must lie in the set
        path.write_text(text)
    cert = shiftsynth.certify(path, N=N)
    local = shiftsynth.abstract(cert)
    remote = shiftsynth.abstract(cert, run=unordered_map(client))
    assert np.array_equal(remote.abstraction.state_labels, local.abstraction.state_labels)
    assert remote.abstraction.info["labels"] == local.abstraction.info["labels"]
    assert len(np.unique(local.abstraction.state_labels)) > 1  # the labels say something


@pytest.mark.parametrize(("kind", "L", "N", "k", "seed"), [("generalized-buchi", 3, 9, 6, 1), ("buchi", 2, 12, 8, 2), ("safety", 3, 8, 5, 3)])
def test_preference_values_on_workers_identical(client, kind, L, N, k, seed):
    """The preferred-input value iteration on chunks: the same values, bound and best horizon, from all or some states."""
    from shiftsynth.solvers.dask_prefer import dask_preference_values
    from shiftsynth.solvers.prefer import preference_values

    rng = np.random.default_rng(seed)
    ab = _abstraction(rng, L, N)
    aut = _automaton(rng, kind)
    local = ShiftProductArena(ab, aut)
    remote = DaskShiftProductArena(local, client, chunk_states=L**k)
    W_l, W_r = solve_product(local, aut).win, solve_product(remote, aut).win
    weight = rng.random(L) < 0.5
    if not local.count(W_l):
        pytest.skip("empty winning region")
    for start in (None, rng.random(local.n_x) < 0.01):
        want = preference_values(local, W_l, weight, horizon=24, start_x=start)
        got = dask_preference_values(remote, W_r, weight, horizon=24, start_x=start)
        assert got is not None
        assert np.array_equal(got[0], want[0]) and got[1:] == want[1:]


def test_pipeline_preference_runs_on_workers(client, monkeypatch):
    """With prefer, the pipeline's value iteration runs on the workers (not the in-process fallback), with the same result."""
    import shiftsynth.solvers.synthesis as synthesis

    used = []
    real = synthesis.dask_preference_values
    monkeypatch.setattr(synthesis, "dask_preference_values", lambda *a, **k: used.append(1) or real(*a, **k))
    local = shiftsynth.synthesize(TRAFFIC, N=10)
    remote = shiftsynth.synthesize(TRAFFIC, N=10, backend="dask", scheduler=client.scheduler.address, chunk_states=3**6)
    assert used == [1]
    assert remote.solution.preference == local.solution.preference
    assert np.array_equal(remote.solution.strategy.value, local.solution.strategy.value)
    assert remote.solution.schedule.text() == local.solution.schedule.text()
