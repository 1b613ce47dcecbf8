"""Lyapunov-equation certificates at any dimension: residuals, independent closed forms, verification, failures.

Ported from the certlib prototype; every rate a certificate reports is checked with plain eigenvalues
of the LMI it claims, independently of the generalised eigenvalue solver used in the verification.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import scipy.linalg as sla

from shiftsynth.core.spec import Diffusion, Inputs, LinearDrift, System
from shiftsynth.errors import NotCertifiableError, SolverError
from shiftsynth.theory.certificate import find_certificate_auto
from shiftsynth.theory.lyapunov import NoiseOperator, NotCertifiable, mean_square_stable, rate_scan, solve_generalised_lyapunov
from shiftsynth.theory.quadratic import lyapunov_certificate
from shiftsynth.theory.sylvester import rtrsyl
from shiftsynth.theory.verify import verify_matrices


def random_stable(rng, n, margin=0.3):
    M = rng.normal(size=(n, n))
    return M - (np.max(np.linalg.eigvals(M).real) + margin) * np.eye(n)


def random_schur_stable(rng, n, rho=0.8):
    M = rng.normal(size=(n, n))
    return rho * M / np.max(np.abs(np.linalg.eigvals(M)))


def chain(n, d=0.22244, s=0.77756):
    return d * np.eye(n) + s * np.eye(n, k=-1)


def residual_independent(A, Gs, P, Q, discrete, param):
    """Relative residual written out directly."""
    Pi = sum((g.T @ P @ g for g in Gs), np.zeros_like(P))
    terms = [A.T @ P @ A / param, Pi / param, -P, Q] if discrete else [A.T @ P, P @ A, param * P, Pi, Q]
    return np.linalg.norm(sum(terms)) / sum(np.linalg.norm(t) for t in terms)


def noise_cases(rng, n):
    return {
        "none": [],
        "scalar": [0.2 * np.eye(n)],
        "two scalars": [0.1 * np.eye(n), 0.15 * np.eye(n)],
        "diagonal": [np.diag(rng.uniform(0, 0.3, n)), np.diag(rng.uniform(0, 0.2, n))],
        "general": [0.08 * rng.normal(size=(n, n)) for _ in range(2)],
    }


@pytest.mark.parametrize("n", [3, 8, 40])
@pytest.mark.parametrize("discrete", [False, True])
@pytest.mark.parametrize("kind", ["none", "scalar", "two scalars", "diagonal", "general"])
def test_solution_satisfies_equation(n, discrete, kind):
    rng = np.random.default_rng(n * 7 + discrete)
    A = random_schur_stable(rng, n, 0.7) if discrete else random_stable(rng, n)
    Gs = noise_cases(rng, n)[kind]
    Q = np.eye(n)
    sol = solve_generalised_lyapunov(A, Gs or None, Q, discrete=discrete)
    assert sol.converged
    assert residual_independent(A, Gs, sol.P, Q, discrete, 1.0 if discrete else 0.0) <= 1e-9
    assert np.linalg.eigvalsh(sol.P)[0] > 0
    for method in ("vectorised", "schur", "scipy"):
        if method == "vectorised" and n > 30:
            continue
        other = solve_generalised_lyapunov(A, Gs or None, Q, discrete=discrete, method=method).P
        assert np.linalg.norm(other - sol.P) <= 1e-8 * np.linalg.norm(sol.P)


@pytest.mark.parametrize("discrete", [False, True])
def test_shifted_equation_and_general_Q(discrete):
    rng = np.random.default_rng(3)
    n = 12
    A = random_schur_stable(rng, n, 0.6) if discrete else random_stable(rng, n, 1.0)
    X = rng.normal(size=(n, n))
    Q = X @ X.T + np.eye(n)
    Gs = [np.diag(rng.uniform(0, 0.2, n))]
    param = 0.7 if discrete else 0.5
    sol = solve_generalised_lyapunov(A, Gs, Q, discrete=discrete, shift=param)
    assert residual_independent(A, Gs, sol.P, Q, discrete, param) <= 1e-9


def test_noise_structures_are_recognised_and_scalar_is_folded():
    n = 6
    assert NoiseOperator.of(0.3, n).kind == "scalar"
    assert NoiseOperator.of([0.3 * np.eye(n)], n).s == pytest.approx(0.09)
    assert NoiseOperator.of([np.diag(np.arange(1.0, n + 1))], n).kind == "diagonal"
    assert NoiseOperator.of([np.ones((n, n))], n).kind == "general"
    assert NoiseOperator.of(None, n).kind == "none" and NoiseOperator.of([np.zeros((n, n))], n).kind == "none"
    A = chain(n)
    sol = solve_generalised_lyapunov(A, 0.3, discrete=True)
    assert sol.method == "schur" and sol.iterations == 0
    assert residual_independent(A, [0.3 * np.eye(n)], sol.P, np.eye(n), True, 1.0) <= 1e-12


def _independent_lmi_holds(A, G, P, kappa, discrete, tau):
    Pi = sum((g.T @ P @ g for g in G), np.zeros_like(P))
    M = A.T @ P @ A + Pi - math.exp(-kappa * tau) * P if discrete else A.T @ P + P @ A + Pi + kappa * P
    return np.linalg.eigvalsh(0.5 * (M + M.T))[-1] <= 1e-9 * np.abs(P).max()


@pytest.mark.parametrize("discrete", [False, True])
@pytest.mark.parametrize("n", [4, 30])
def test_verified_rate_holds_and_matches_closed_form(discrete, n):
    """The rate of the chosen member verifies with plain eigenvalues; at shift 0 (Q = I) it is 1/lambda_max(P)."""
    rng = np.random.default_rng(n)
    A = random_schur_stable(rng, n, 0.8) if discrete else random_stable(rng, n)
    G = [np.diag(rng.uniform(0, 0.2, n))]
    tau = 0.25
    cand = lyapunov_certificate(A, NoiseOperator.of(G, n), discrete=discrete, tau=tau)
    assert cand.kappa > 0 and _independent_lmi_holds(A, G, cand.P, cand.kappa, discrete, tau)
    P = solve_generalised_lyapunov(A, G, discrete=discrete).P
    lmax = np.linalg.eigvalsh(P)[-1]
    expect = -math.log(1 - 1 / lmax) / tau if discrete else 1 / lmax
    got = verify_matrices(P, [A], sum(g.T @ P @ g for g in G), discrete=discrete, tau=tau, labels=["A"])[0][1]
    assert got == pytest.approx(expect, rel=1e-6) and got <= expect  # the allowance only lowers it


@pytest.mark.parametrize("discrete", [False, True])
def test_rate_scan_closed_form_and_monotone(discrete):
    n = 10
    A = chain(n) if discrete else -np.eye(n) + np.eye(n, k=-1)
    scan = rate_scan(A, discrete=discrete, tau=1.0, points=12)
    assert len(scan) >= 4
    for rate, _cond, p, P in scan:
        lmax = np.linalg.eigvalsh(P)[-1]
        expect = -math.log(p * (1 - 1 / lmax)) if discrete else p + 1 / lmax
        assert rate == pytest.approx(expect, rel=1e-9)
        assert verify_matrices(P, [A], None, discrete=discrete, tau=1.0, labels=["A"])[0][1] == pytest.approx(rate, rel=1e-6)
    rates = [s[0] for s in scan]
    assert max(rates) > 1.5 * rates[0]  # shifting buys rate


def _system(A, G=None, discrete=False):
    n = A.shape[0]
    d = Diffusion("multiplicative", G=np.array(G)) if G is not None else Diffusion("none")
    return System("t", "discrete" if discrete else "continuous", "s", n, LinearDrift(A, np.eye(n)[:, :1], np.zeros(n)), d)


def test_unstable_names_the_eigenvalue_and_is_a_negative_answer():
    inputs = Inputs(("a",), np.zeros((1, 1)))
    with pytest.raises(NotCertifiableError, match=r"eigenvalue 0\.1 with real part >= 0") as err:
        find_certificate_auto(_system(np.array([[0.1, 1.0], [0.0, -1.0]])), inputs, 0.1)
    assert err.value.exit_code == 1
    with pytest.raises(NotCertifiableError, match=r"modulus 1\.2 >= 1"):
        find_certificate_auto(_system(np.diag([0.5, -1.2]), discrete=True), inputs, 0.1)


@pytest.mark.parametrize("g, stable", [(1.0, True), (1.5, False)])
def test_mean_square_stability_verdict(g, stable):
    # x' = -x + g x dW: mean-square rate -2 + g^2
    A = -np.eye(3)
    ok, _ = mean_square_stable(A, g)
    assert ok is stable
    if not stable:
        with pytest.raises(NotCertifiable, match="mean-square"):
            lyapunov_certificate(A, NoiseOperator.of([np.diag([g, g, 0.9 * g])], 3), discrete=False, tau=1.0)


def test_general_noise_ms_unstable_detected():
    rng = np.random.default_rng(0)
    n = 30  # above the vectorised limit: fixed point / GMRES path
    A = -np.eye(n) + 0.1 * rng.normal(size=(n, n)) / np.sqrt(n)
    ok, _ = mean_square_stable(A, [1.6 * np.eye(n) + 0.01 * rng.normal(size=(n, n))])
    assert not ok
    ok2, sol = mean_square_stable(A, [0.5 * np.eye(n) + 0.01 * rng.normal(size=(n, n))])
    assert ok2 and sol.residual < 1e-10


def test_badly_scaled_example_certified_in_balanced_coordinates():
    """A = [[-1, 1e12], [0, -2]] is stable; the LMI fails on it and the raw Lyapunov P (cond ~1e23) does not verify."""
    A = np.array([[-1.0, 1e12], [0.0, -2.0]])
    raw = lyapunov_certificate(A, NoiseOperator.of(None, 2), discrete=False, tau=1.0, balance=False)
    assert raw.kappa <= 0
    cand = lyapunov_certificate(A, NoiseOperator.of(None, 2), discrete=False, tau=1.0)
    assert cand.kappa > 0.5 and "balanced coordinates" in cand.notes[0]
    # the LMI holds for (A, P) iff it holds for (D^-1 A D, D P D): check it there with plain eigenvalues
    d = sla.matrix_balance(A, permute=False, separate=True)[1][0]
    assert np.all(np.log2(d) == np.round(np.log2(d)))  # powers of two: an exact similarity
    Az = A / d[:, None] * d[None, :]
    Pz = cand.P * d[:, None] * d[None, :]
    assert _independent_lmi_holds(Az, [], Pz, cand.kappa, False, 1.0)
    cert = find_certificate_auto(_system(A), Inputs(("a",), np.zeros((1, 1))), 1.0)
    assert cert.kappa > 0.5 and cert.origin == "lyapunov"


def no_certificate_verifies(monkeypatch):
    """Make neither the Lyapunov family nor the LMI verify (a numerical failure; also used through the CLI)."""
    import shiftsynth.theory.certificate as certmod
    import shiftsynth.theory.quadratic as quad
    from shiftsynth.errors import CertificateError

    def no_candidate(*args, **kwargs):
        return quad.Candidate(np.eye(2), -1.0, (), "none", (("Lyapunov equation, shift 0", -1.0, 1e23),))

    def lmi_fails(*args, **kwargs):
        raise CertificateError("no quadratic certificate found: the LMI is infeasible at every positive rate")

    monkeypatch.setattr(quad, "lyapunov_certificate", no_candidate)
    monkeypatch.setattr(certmod, "search_certificate", lmi_fails)


def test_numerical_failure_of_a_stable_system_is_a_solver_error(monkeypatch):
    """When neither the Lyapunov family nor the LMI verifies a stable matrix: SolverError (exit 3) with the hint."""
    no_certificate_verifies(monkeypatch)
    with pytest.raises(SolverError, match=r"SOLVER failure.*\[certificate\]\.P.*rescale the state") as err:
        find_certificate_auto(_system(np.array([[-1.0, 1e12], [0.0, -2.0]])), Inputs(("a",), np.zeros((1, 1))), 1.0)
    assert err.value.exit_code == 3


def test_large_chain_is_fast_and_accurate():
    n = 300
    A = chain(n)
    cand = lyapunov_certificate(A, NoiseOperator.of(None, n), discrete=True, tau=0.002777)
    assert cand.kappa > 0 and _independent_lmi_holds(A, [], cand.P, cand.kappa, True, 0.002777)
    P = solve_generalised_lyapunov(A, discrete=True).P
    ref = sla.solve_discrete_lyapunov(A.T, np.eye(n))  # triangular input: the Schur factorisation is skipped
    assert np.linalg.norm(ref - P) <= 1e-9 * np.linalg.norm(ref)


@pytest.mark.parametrize("bs", [1, 2, 5, 16])
def test_recursive_sylvester_matches_lapack(bs):
    """Blocked triangular Sylvester solve, including 2x2 blocks of the real Schur form (never split)."""
    rng = np.random.default_rng(bs)
    n = 37
    T, _ = sla.schur(rng.normal(size=(n, n)) - 4 * np.eye(n), output="real")
    assert np.any(np.diag(T, -1) != 0)  # has complex pairs
    F = rng.normal(size=(n, n))
    X, _ = rtrsyl(T, T, F, bs=bs)
    ref, scale, _ = sla.lapack.dtrsyl(T, T, F, tranb="T")
    assert np.linalg.norm(T @ X + X @ T.T - F) <= 1e-12 * np.linalg.norm(F)
    assert np.allclose(X, ref / scale, rtol=1e-10, atol=1e-12 * np.abs(ref).max())


SPEC = """
[system]
time = "continuous"
A = {A}
B = [[1.0], [0.0]]

[inputs]
modes = {{ a = [0.0], b = [1.0] }}

[abstraction]
tau = 0.5
N = 3
source = [0.0, 0.0]

[propositions]
ok = {{ box = [[-10, 10], [-10, 10]] }}

[specification]
formula = "G ok"
"""


def test_cli_unstable_drift_is_a_negative_answer_not_a_traceback(tmp_path, capsys):
    from shiftsynth.cli.main import main

    p = tmp_path / "unstable.toml"
    p.write_text(SPEC.format(A="[[0.2, 1.0], [0.0, -1.0]]"), encoding="utf-8")
    assert main(["check", str(p), "--no-cache"]) == 1
    err = capsys.readouterr().err
    assert "not certifiable" in err and "eigenvalue 0.2" in err and "Traceback" not in err


def test_cli_badly_scaled_stable_drift_is_certified(tmp_path, capsys):
    """The LMI fails on A = [[-1, 1e12], [0, -2]] (it was reported as bad input, exit 2); the Lyapunov route in balanced
    coordinates certifies it."""
    from shiftsynth.cli.main import main

    p = tmp_path / "scaled.toml"
    p.write_text(SPEC.format(A="[[-1.0, 1e12], [0.0, -2.0]]"), encoding="utf-8")
    code = main(["check", str(p), "--json", "--no-cache"])
    doc = json.loads(capsys.readouterr().out)
    assert code == 0 and doc["certificate"]["origin"] == "lyapunov" and doc["certificate"]["kappa_verified"] > 0.5
    assert any("balanced coordinates" in note for note in doc["certificate"]["notes"])


def test_no_lmi_above_the_size_limit(monkeypatch):
    """Above LMI_LIMIT the fallback is not run (its SDP needs O(n^4) memory: 2 TB at n = 1000); a stable matrix whose
    Lyapunov certificate does not verify is a solver failure with a hint; a requested rate is refused before allocating."""
    import shiftsynth.theory.certificate as certmod
    import shiftsynth.theory.quadratic as quad
    from shiftsynth.errors import CapacityError

    calls = []
    monkeypatch.setattr(certmod, "LMI_LIMIT", 1)
    monkeypatch.setattr(quad, "lyapunov_certificate", lambda *a, **k: quad.Candidate(np.eye(2), -1.0, (), "none", (("shift 1", -1e-4, 2e7),)))
    monkeypatch.setattr(certmod, "_lmi_problem", lambda *a, **k: calls.append(1))
    system = _system(np.array([[0.5, 0.0], [0.3, 0.2]]), discrete=True)
    with pytest.raises(SolverError, match=r"not attempted above n = 1; hint: give \[certificate\]\.P") as err:
        find_certificate_auto(system, Inputs(("a",), np.zeros((1, 1))), 0.1)
    assert err.value.exit_code == 3 and not calls
    with pytest.raises(CapacityError, match="O\\(n\\^4\\) memory"):
        find_certificate_auto(system, Inputs(("a",), np.zeros((1, 1))), 0.1, kappa=1.0)
    assert not calls
