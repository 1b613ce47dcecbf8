"""The numpy-only dense routines against scipy.linalg (the reference), and the imports they spare."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
import scipy.linalg as sla

from shiftsynth.dynamics.dense import KRONECKER_LIMIT, expm, lower_inverse, pencil_eigvalsh, small_lyapunov
from shiftsynth.theory.sylvester import SchurLyap


@pytest.mark.parametrize("scale", [1e-4, 1e-2, 0.3, 1.0, 4.0, 30.0, 400.0])
@pytest.mark.parametrize("n", [1, 2, 5, 11, 40])
def test_expm_matches_scipy(n, scale):
    rng = np.random.default_rng(n * 1000 + int(scale * 10))
    A = rng.standard_normal((n, n))
    A = A / np.abs(A).sum(axis=0).max() * scale  # 1-norm = scale: every Pade degree and squaring count is reached
    A -= 0.5 * scale * np.eye(n)  # keep exp(A) of moderate size at large scales
    want = sla.expm(A)
    got = expm(A)
    assert np.abs(got - want).max() <= 1e-13 * max(1.0, np.abs(want).max()) * max(1.0, scale)


def test_expm_known_values():
    assert np.array_equal(expm(np.zeros((3, 3))), np.eye(3))
    N = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, 0.0]])  # nilpotent: I + N + N^2/2 exactly
    assert np.allclose(expm(N), np.eye(3) + N + N @ N / 2, rtol=0, atol=1e-15)
    t = 0.7
    R = expm(np.array([[0.0, -t], [t, 0.0]]))
    assert np.allclose(R, [[np.cos(t), -np.sin(t)], [np.sin(t), np.cos(t)]], rtol=0, atol=1e-15)
    # the augmented form of an affine flow: x' = -x + 1 from 0 reaches 1 - e^-h
    h = 2.5
    Phi = expm(np.array([[-1.0, 1.0], [0.0, 0.0]]) * h)
    assert Phi[0, 1] == pytest.approx(1 - np.exp(-h), rel=1e-15)
    with pytest.raises(ValueError, match="square"):
        expm(np.ones((2, 3)))
    with pytest.raises(ValueError, match="non-finite"):
        expm(np.array([[np.inf]]))


@pytest.mark.parametrize("n", [1, 3, 10, 30])
def test_pencil_matches_scipy(n):
    rng = np.random.default_rng(n)
    X = rng.standard_normal((n, n))
    P = X @ X.T + 0.1 * np.eye(n)
    M = rng.standard_normal((n, n))
    M = M + M.T
    want = sla.eigh(M, P, eigvals_only=True)
    got = pencil_eigvalsh(M, P)
    assert np.allclose(got, want, rtol=1e-11, atol=1e-11 * np.abs(want).max())
    with pytest.raises(np.linalg.LinAlgError):
        pencil_eigvalsh(M, -P)


def test_lower_inverse():
    rng = np.random.default_rng(3)
    R = np.tril(rng.standard_normal((8, 8))) + 4 * np.eye(8)
    Ri = lower_inverse(R)
    assert np.array_equal(Ri, np.tril(Ri))
    assert np.allclose(Ri @ R, np.eye(8), atol=1e-14)


@pytest.mark.parametrize("discrete", [False, True])
@pytest.mark.parametrize("n", [1, 4, KRONECKER_LIMIT])
def test_small_lyapunov_matches_scipy(n, discrete):
    rng = np.random.default_rng(10 * n + discrete)
    A = rng.standard_normal((n, n))
    if discrete:
        A *= 0.9 / max(abs(np.linalg.eigvals(A)))
    else:
        A -= (max(np.linalg.eigvals(A).real) + 0.5) * np.eye(n)
    C = np.eye(n)
    param = 0.8 if discrete else 0.3
    X = small_lyapunov(A, C, discrete, param)
    if discrete:
        want = sla.solve_discrete_lyapunov(A / np.sqrt(param), C)
    else:
        want = sla.solve_continuous_lyapunov(A + 0.5 * param * np.eye(n), -C)
    assert np.allclose(X, want, rtol=1e-10, atol=1e-10 * np.abs(want).max())


@pytest.mark.parametrize("n", [KRONECKER_LIMIT, KRONECKER_LIMIT + 1])
def test_schur_solver_agrees_on_both_sides_of_the_kronecker_limit(n):
    """Below the limit SchurLyap solves the Kronecker form, above it the Schur form: the same solutions."""
    rng = np.random.default_rng(n)
    A = rng.standard_normal((n, n))
    A -= (max(np.linalg.eigvals(A).real) + 0.2) * np.eye(n)
    solver = SchurLyap(A)
    assert (solver.small is not None) == (n <= KRONECKER_LIMIT)
    C = np.eye(n)
    for discrete, param in ((False, 0.1), (True, 1.0)):
        M = A if not discrete else 0.9 * A / max(abs(np.linalg.eigvals(A)))
        X, info = SchurLyap(M).solve(C, discrete, param)
        a = M.T
        res = (a @ X @ a.T / param - X + C) if discrete else ((a + 0.05 * np.eye(n)) @ X + X @ (a + 0.05 * np.eye(n)).T + C)
        assert info == 0
        assert np.abs(res).max() <= 1e-10 * np.abs(X).max()


@pytest.mark.parametrize("stem", ["quest_traffic", "quest_thermal10"])
def test_small_examples_never_import_scipy_linalg(stem, tmp_path):
    """QUEST's examples synthesize without scipy.linalg (its import alone costs 0.15-0.25 s)."""
    code = (
        "import sys, shiftsynth\n"
        f"shiftsynth.synthesize('examples/{stem}.toml', cache=False)\n"
        "print(sorted(m for m in sys.modules if m.startswith('scipy.linalg')))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=_root())
    assert out.stdout.strip().splitlines()[-1] == "[]"


def _root():
    from pathlib import Path

    return Path(__file__).resolve().parents[1]


def test_kept_outputs_replay_the_same_arrays():
    """Inside kept_outputs a repeated pass gets the kept (read-only) arrays; other passes are computed."""
    from shiftsynth.dynamics.outputs import iter_outputs, kept_outputs, one_step
    from shiftsynth.pipeline.prepare import load_spec

    spec = load_spec(_root() / "examples" / "quest_thermal10.toml")
    os_ = one_step(spec.system, spec.inputs, spec.abstraction.tau)
    x_s = np.asarray(spec.abstraction.source, float)
    fresh = list(iter_outputs(os_, x_s, 8, max_rows=729))
    with kept_outputs() as kept:
        first = list(iter_outputs(os_, x_s, 8, max_rows=729))
        again = list(iter_outputs(os_, x_s, 8, max_rows=729))
        other = list(iter_outputs(os_, x_s + 1.0, 8, max_rows=729))  # another source: computed, and kept instead
        assert kept.hits == 1
        assert all(a[1] is b[1] for a, b in zip(first, again, strict=True))
        assert not again[0][1].flags.writeable
        assert not any(a[1] is b[1] for a, b in zip(first, other, strict=True))
        partial = iter_outputs(os_, x_s, 9, max_rows=729)
        next(partial)  # an unfinished pass is never kept
        del partial
        assert next(iter(iter_outputs(os_, x_s + 1.0, 8, max_rows=729)))[1] is other[0][1]
    for (s1, Y1), (s2, Y2) in zip(fresh, first, strict=True):
        assert s1 == s2 and np.array_equal(Y1, Y2)
    assert next(iter(iter_outputs(os_, x_s, 8, max_rows=729)))[1] is not first[0][1]  # closed: nothing is replayed
