"""Plots of simulations and validations: PNG files with content, atomic writes, optional matplotlib."""

from __future__ import annotations

import importlib.util
import sys

import numpy as np
import pytest

from shiftsynth.core.sets import BoxSet
from shiftsynth.errors import MissingDependencyError, ShapeError
from shiftsynth.refine import exact_moments, noise_free, simulate, validate
from shiftsynth.report import plots
from shiftsynth.specs.loader import load_spec

matplotlib_only = pytest.mark.skipif(importlib.util.find_spec("matplotlib") is None, reason="matplotlib is not installed")

PAPER = [0, 0, 0, 2, 1, 0, 0, 2, 1, 0, 0, 2, 1, 2]
W = BoxSet(np.zeros(5), np.full(5, 16.0))
PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def run(examples):
    s = load_spec(examples / "traffic_lownoise.toml")
    args = (s.system, s.inputs, s.initial, PAPER, s.abstraction.tau)
    sim = simulate(*args, runs=500, seed=0, substeps=20, sets={"safe": W})
    val = validate(sim, 0.5, {"safe": W}, exact=exact_moments(*args))
    return s, sim, val, noise_free(*args, substeps=20)


def _is_png(path) -> bool:
    data = path.read_bytes()
    return len(data) > 2000 and data.startswith(PNG)


@matplotlib_only
def test_plots_write_png_files(run, tmp_path):
    s, sim, val, nf = run
    a = plots.plot_realizations(sim, W, tmp_path / "real.png", noise_free=nf, time_unit="h")
    b = plots.plot_moment_distance(val, None, tmp_path / "dist.png", time_unit="h")
    c = plots.plot_schedule(PAPER, s.inputs.names, s.abstraction.tau, tmp_path / "sched.png")
    d = plots.plot_realizations(sim, np.array([[0.0, 16.0]] * 5), tmp_path / "real2.png")
    for path in (a, b, c, d):
        assert _is_png(path)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["dist.png", "real.png", "real2.png", "sched.png"]  # no temp files left


@matplotlib_only
def test_plot_errors(run, tmp_path):
    _, sim, _, _ = run
    with pytest.raises(ShapeError, match=r"bounds have shape \(2, 2\); expected \(5, 2\)"):
        plots.plot_realizations(sim, np.zeros((2, 2)), tmp_path / "x.png")
    with pytest.raises(ShapeError, match=r"letters must lie in \[0, 2\)"):
        plots.plot_schedule([0, 2], ("a", "b"), 1.0, tmp_path / "y.png")
    assert not any(tmp_path.iterdir())


def test_missing_matplotlib(run, tmp_path, monkeypatch):
    _, sim, _, _ = run
    for name in [m for m in sys.modules if m == "matplotlib" or m.startswith("matplotlib.")]:
        monkeypatch.delitem(sys.modules, name)
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    with pytest.raises(MissingDependencyError, match=r"plots require matplotlib; install it with `pip install shiftsynth\[plot\]`"):
        plots.plot_realizations(sim, W, tmp_path / "x.png")
    assert not any(tmp_path.iterdir())
