"""``shiftsynth run`` / ``simulate`` end to end: the acceptance checks of issue 7 and the command-line contract."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.stats import norm

from shiftsynth.cli.main import main
from shiftsynth.core.controller import ScheduleController
from shiftsynth.core.sets import BoxSet
from shiftsynth.refine import exact_moments, simulate
from shiftsynth.specs.loader import load_spec

PAPER_TEXT = "(both_green both_green both_green red1 red2 both_green both_green red1 red2 both_green both_green red1 red2 red1)^omega"


def test_lownoise_100k_runs_stay_below_the_certified_eps(example_run, examples):
    """Acceptance: 100,000 runs of the refined schedule; the empirical second-moment distance to W stays below eps.

    The refined schedule is read back from ``controller.json`` (the exported controller). The margin
    is the one-sided CLT bound ``mean + z s / sqrt(R)`` of every candidate's objective with z chosen so
    that the statement holds simultaneously over all instants and candidates at level 1e-3 (union bound).
    """
    code, out, doc = example_run("traffic_lownoise")
    assert code == 0
    ctl = ScheduleController.from_json(json.loads((out / "controller.json").read_text()))
    assert ctl.text() == doc["synthesis"]["schedule"]["text"]
    spec = load_spec(examples / "traffic_lownoise.toml")
    eps_relation = doc["check"]["epsilon_certified"]  # 0.1044: the exact tube's certified precision (4b: 0.489)
    eps_from_x0 = doc["closed_loop"]["guarantee"]["epsilon"]  # x0 is covered; the tube from x0 itself certifies 0.2101 < 0.5
    assert eps_relation == pytest.approx(0.1044, abs=1e-3) and eps_from_x0 == pytest.approx(0.2101, abs=1e-4)
    assert doc["check"]["in_use"] == "tube" and doc["check"]["theorems"]["exact_moment"]["epsilon"] == pytest.approx(0.489, abs=1e-3)
    K = len(ctl.prefix) + 2 * len(ctl.period)
    letters = ctl.letters(K)
    W = BoxSet(np.zeros(5), np.full(5, 16.0))
    runs = 100_000
    sim = simulate(
        spec.system, spec.inputs, spec.initial, letters, spec.abstraction.tau, runs=runs, seed=2024, substeps=20, inter_sample=False, sets={"safe": W}
    )
    st = sim.stats("safe")
    n_cand = st.objective_mean.shape[1]
    z = float(norm.isf(1e-3 / ((K + 1) * n_cand)))
    obj = np.where(np.isnan(st.objective_mean), np.inf, st.objective_mean)
    upper = np.sqrt((obj + z * np.nan_to_num(st.objective_std) / np.sqrt(runs)).min(axis=1))
    assert np.all(upper[1:] < eps_relation), f"max upper bound {upper.max():.4g} at instant {upper.argmax()}"
    assert upper.max() < min(0.2, eps_from_x0)  # measured: 0.081 against the guarantee 0.2101
    # the exact moments agree: the q = 2 moment-distance bound sqrt(tr Cov + dist_2(m, W)^2) stays below eps too
    ex = exact_moments(spec.system, spec.inputs, spec.initial, letters, spec.abstraction.tau)
    assert np.all(ex.distance_bound(W) < eps_relation)
    assert np.all(st.dist_rms <= upper + 1e-12)


def test_paper_example_report(example_run):
    """Acceptance: eps = 0.5 is reported as not certified; the paper's schedule's mean and RMS distance are shown.

    Issue 13, item 4: a requested eps that is not certified is a negative answer (exit 1), as ``check`` says,
    although the run still refines and validates the precision that is certified (4.013, by the exact tube).
    """
    code, out, doc = example_run("traffic")
    assert code == 1 and doc["verdict"]["exit_code"] == 1
    chk = doc["check"]
    # the exact tube certifies 4.013 (the exact-moment condition 19.24): neither reaches 0.5
    assert chk["certified"] is False and chk["epsilon_requested"] == 0.5 and chk["epsilon_certified"] == pytest.approx(4.013, abs=1e-3)
    assert chk["verdict"].startswith("NOT certified: eps = 0.5 is not met at N = 14")
    cl = doc["closed_loop"]
    assert cl["guarantee"]["certified"] is False and cl["guarantee"]["epsilon"] >= chk["epsilon_certified"]
    paper = [s for s in cl["simulations"] if s["given"]]
    assert len(paper) == 1 and paper[0]["description"] == PAPER_TEXT
    comp = paper[0]["comparison"]["sets"]["safe"]
    assert paper[0]["comparison"]["eps"] == 0.5 and paper[0]["comparison"]["verdict"] == "violated"
    # the SDE as printed gives a mean distance up to 0.79 and an RMS distance up to 1.43
    assert 0.6 < comp["max_dist_mean"] < 1.0 and 1.2 < comp["max_dist_rms"] < 1.7
    md = (out / "report.md").read_text()
    assert "no N can certify eps = 0.5 with this relation: its precision never falls below 2.539" in md
    assert "requested eps = 0.5: NOT certified" in md and "(no guarantee: comparison only): violated" in md
    assert doc["verdict"]["line"].startswith("NOT certified: the requested eps = 0.5 is not certified for the abstraction (certified: 4.013)")
    assert "given schedule 'paper'" in md and "max RMS distance" in md
    # between samples the noise-free model swings far outside W; the report says so
    b = paper[0]["between_samples"]["safe"]
    assert b["noise_free_max_sampled"] == 0.0 and b["noise_free_max_between"] > 50
    assert "moment_distance_paper.png" in doc["files"]


def test_noisefree_guarantee_is_from_x0(example_run, examples):
    """The paper's x0 (0.101 from its nearest output) is covered by the exact tube, not by the exact-moment relation.

    The tube from x0 with exact windows is 0.101 (the error only decays), and that is the guarantee (the
    relation's own eps is 0.5: x0 is nearer its abstract state than the relation requires); the exact-moment relation's P-level
    set is too thin in the direction of x0 (Theorem 5 radius 0.0084), and grown to reach x0 it certifies 0.5435.
    """
    import dataclasses

    import shiftsynth

    _code, _out, doc = example_run("traffic_noisefree")
    g = doc["closed_loop"]["guarantee"]
    assert g["covered"] is True and g["relation"] == "tube" and g["epsilon"] == pytest.approx(0.101, abs=5e-4)
    assert doc["check"]["initial"]["tube_epsilon_from_x0"] == pytest.approx(0.101, abs=5e-4)
    spec = shiftsynth.load_spec(examples / "traffic_noisefree.toml")
    em = dataclasses.replace(spec, abstraction=dataclasses.replace(spec.abstraction, relation="exact-moment"))
    ini = shiftsynth.synthesize(em).initial
    assert ini.covered is False and ini.epsilon_from_x0 == pytest.approx(0.5435, abs=1e-3)


def test_feedback_example_simulates_environments(example_run):
    _code, out, doc = example_run("zone_weather")
    sims = doc["closed_loop"]["simulations"]
    assert [s["kind"] for s in sims] == ["feedback"] * 5
    assert doc["closed_loop"]["controller"]["kind"] == "feedback"
    for s in sims:
        assert len(s["environment"]) == s["periods"] and set(s["environment"]) <= {"cold", "mild"}
    csv = (out / "controller.csv").read_text().splitlines()
    assert csv[0] == "loop,period,t_start,t_end,environment,mode,letter" and len(csv) == 1 + sum(s["periods"] for s in sims)


def test_run_exit_code_unrealizable(tmp_path, examples, capsys):
    code = main(["run", str(examples / "zone_weather.toml"), "-f", "G comfort & G F !comfort", "--out", str(tmp_path), "--no-plots"])
    assert code == 1
    doc = json.loads((tmp_path / "report.json").read_text())
    assert doc["verdict"]["line"].startswith("NOT realizable") and doc["closed_loop"] is None
    assert "report.md" in doc["files"] and not any(f.endswith(".png") for f in doc["files"])
    assert "NOT realizable" in (tmp_path / "report.md").read_text()


def test_run_options_and_default_out_dir(tmp_path, examples, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    code = main(
        ["run", str(examples / "rooms_sq.toml"), "--runs", "500", "--seed", "3", "--periods", "12", "--no-plots", "--schedule", "heat=(both)^omega"]
    )
    assert code == 0
    doc = json.loads((tmp_path / "runs" / "rooms_sq" / "report.json").read_text())
    s = doc["closed_loop"]["settings"]
    assert (s["runs"], s["seed"], s["periods"]) == (500, 3, 12)
    given = doc["closed_loop"]["simulations"][1]
    assert given["name"] == "given schedule 'heat'" and given["modes"] == ["both"] * 12
    assert given["automaton_accepts"] is False  # never a single heater: G F eco fails
    text = capsys.readouterr().out
    assert "guaranteed from x0" in text and "report:" in text


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--schedule", "nonsense"], "--schedule must be NAME=TEXT with an identifier NAME; got 'nonsense'"),
        (["--schedule", "a=(up down)^omega"], "unknown mode 'up' in schedule '(up down)^omega'; modes are: off, h1, h2, both"),
        (["--runs", "0"], "--runs must be >= 1; got 0"),
        (["--seed", "-1"], "--seed must be >= 0; got -1"),
    ],
)
def test_run_bad_options(tmp_path, examples, capsys, argv, message):
    code = main(["run", str(examples / "rooms_sq.toml"), "--out", str(tmp_path), "--no-plots", *argv])
    assert code == 2
    assert message in capsys.readouterr().err


def test_simulate_prints_metrics_and_writes_files(tmp_path, examples, capsys):
    code = main(["simulate", str(examples / "dcdc.toml"), "--runs", "600", "--seed", "5", "--periods", "10", "--out", str(tmp_path)])
    assert code == 0
    text = capsys.readouterr().out
    assert "refined controller" in text and "empirical moment distance" in text and "between samples (safe)" in text
    assert sorted(p.name for p in tmp_path.iterdir()) == ["controller.csv", "controller.json", "simulation.json", "strategy.npz"]
    doc = json.loads((tmp_path / "simulation.json").read_text())
    assert doc["exit_code"] == 0 and doc["closed_loop"]["simulations"][0]["runs"] == 600
    code = main(["simulate", str(examples / "dcdc.toml"), "--runs", "600", "--seed", "5", "--periods", "10", "--json"])
    again = json.loads(capsys.readouterr().out)
    assert again["closed_loop"]["simulations"][0]["validation"] == doc["closed_loop"]["simulations"][0]["validation"]


def test_run_without_matplotlib(tmp_path, examples, monkeypatch, capsys):
    import sys

    for name in [m for m in sys.modules if m == "matplotlib" or m.startswith("matplotlib.")]:
        monkeypatch.delitem(sys.modules, name)
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    code = main(["run", str(examples / "rooms_sq.toml"), "--runs", "300", "--periods", "6", "--out", str(tmp_path)])
    assert code == 0
    doc = json.loads((tmp_path / "report.json").read_text())
    assert doc["notes"] == ["plots skipped: plots require matplotlib; install it with `pip install shiftsynth[plot]`"]
    assert "plots skipped" in capsys.readouterr().out
