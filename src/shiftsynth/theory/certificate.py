"""Quadratic incremental-stability certificates: Lyapunov equations, cheap common candidates, LMI search, verification.

``V(x, x') = (x - x')^T P (x - x')`` is a delta-ISS-M_2 Lyapunov function with
rate ``kappa`` when, for every drift matrix ``J`` of the system (one per mode,
or the vertices of an interval Jacobian on the domain for nonlinear drifts),

    continuous time:  J^T P + P J + sum_j G_j^T P G_j <= -kappa P,
    discrete time:    J^T P J + sum_j G_j^T P G_j <= exp(-kappa tau) P.

Additive noise cancels in the difference of two solutions and does not enter.
The solver's answer is never trusted: every P, found or given, is verified
with generalised eigenvalues and the verified rate is what is reported.

:func:`find_certificate_auto` chooses the route: one drift matrix gets P from the
Lyapunov equation (:mod:`shiftsynth.theory.quadratic`, O(n^3)); several (switched
systems) try cheap common candidates first; the cvxpy LMI runs only when a rate is
requested, for nonlinear systems, or when no cheap candidate verifies (cvxpy is
imported only then). Failures are classified: an unstable mode is a negative answer
(:class:`~shiftsynth.errors.NotCertifiableError`, exit 1, naming the eigenvalue); a
stable system whose P does not verify numerically is a
:class:`~shiftsynth.errors.SolverError` (exit 3) with a hint.

References
----------
M. Zamani, P. Mohajerin Esfahani, R. Majumdar, A. Abate, J. Lygeros, "Symbolic
control of stochastic systems via approximately bisimilar finite abstractions",
IEEE TAC 59(12), 2014 (the LMI for linear stochastic systems).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from shiftsynth.core._arrays import freeze_fields
from shiftsynth.core.spec import Inputs, NonlinearDrift, System
from shiftsynth.dynamics.jacobians import DriftMatrix, drift_matrices
from shiftsynth.errors import CapacityError, CertificateError, NotCertifiableError, SolverError
from shiftsynth.theory.spectrum import spectrum
from shiftsynth.theory.verify import verify_matrices

__all__ = [
    "LMI_LIMIT",
    "Certificate",
    "certificate_from_given",
    "find_certificate_auto",
    "no_certificate",
    "search_certificate",
    "stability_issue",
    "verify_rate",
]

logger = logging.getLogger(__name__)

#: largest state dimension for the cvxpy LMI (its SDP needs O(n^4) memory: 1 GB at n = 100, 2 TB at n = 1000)
LMI_LIMIT = 100


@dataclass(frozen=True, slots=True, eq=False)
class Certificate:
    """A verified quadratic certificate.

    Parameters
    ----------
    P : ndarray, shape (n, n)
    kappa : float
        Rate used in the theorems (verified; the claimed one when it holds).
    kappa_max : float
        Largest rate this P admits (verified).
    kappa_claimed : float or None
    origin : {"given", "lmi", "lyapunov", "common candidate", "cache"}
    per_mode : tuple of (str, float)
        Verified rate of each drift matrix.
    scope : str
        ``"global"`` or a description of the domain on which it holds.
    notes : tuple of str
    method : str
        Which equation or candidate produced P (for reports).
    """

    P: np.ndarray
    kappa: float
    kappa_max: float
    kappa_claimed: float | None
    origin: str
    per_mode: tuple
    scope: str = "global"
    notes: tuple = ()
    method: str = ""

    def __post_init__(self) -> None:
        freeze_fields(self, ("P",), float)

    @property
    def verified(self) -> bool:
        """False for the placeholder of :func:`no_certificate` (no condition that needs V may use it)."""
        return self.origin != "none"

    @property
    def claimed_holds(self) -> bool | None:
        """Whether a claimed rate verifies (None when none was claimed)."""
        if self.kappa_claimed is None:
            return None
        return self.kappa_claimed <= self.kappa_max

    @property
    def eig(self) -> np.ndarray:
        """Eigenvalues of P, ascending."""
        return np.linalg.eigvalsh(self.P)


def _noise_matrices(system: System) -> list[np.ndarray]:
    d = system.diffusion
    return list(d.G) if d.kind == "multiplicative" else []


def verify_rate(P: np.ndarray, mats: list[DriftMatrix], system: System, tau: float) -> list[tuple[str, float]]:
    """Return the verified rate of each drift matrix for a given P.

    The rate of ``J`` is ``-lambda_max(J^T P + P J + sum G^T P G, P) - 2 margin lambda_max(P)/lambda_min(P)``
    in continuous time and ``-log(lambda_max(J^T P J + sum G^T P G, P)) / tau`` in
    discrete time, minus a floating-point allowance (:mod:`shiftsynth.theory.verify`).
    Non-positive means P certifies nothing.

    Parameters
    ----------
    P : ndarray, shape (n, n)
    mats : list of DriftMatrix
    system : System
    tau : float

    Returns
    -------
    list of (str, float)

    Raises
    ------
    CertificateError
        When P is not positive definite.
    """
    P = np.asarray(P, float)
    ev = spectrum(0.5 * (P + P.T))
    if ev[0] <= 0:
        raise CertificateError(f"P is not positive definite (smallest eigenvalue {ev[0]:.6g})")
    Gs = _noise_matrices(system)
    noise = sum((G.T @ P @ G for G in Gs), np.zeros_like(P)) if Gs else None
    return verify_matrices(
        P,
        [m.J for m in mats],
        noise,
        discrete=system.time == "discrete",
        tau=tau,
        labels=[m.label for m in mats],
        margins=[m.margin for m in mats],
        ev=ev,
    )


def stability_issue(system: System, mats: list[DriftMatrix]) -> str | None:
    """Explain why no certificate can exist when a drift matrix is itself unstable."""
    from shiftsynth.theory.stability import eigenvalues

    for m in mats:
        eig = eigenvalues(m.J)  # the diagonal for triangular matrices
        if system.time == "discrete":
            k = int(np.argmax(np.abs(eig)))
            if abs(eig[k]) >= 1:
                return f"{m.label} has eigenvalue {_fmt_complex(eig[k])} with modulus {abs(eig[k]):.6g} >= 1: it is not stable"
        else:
            k = int(np.argmax(eig.real))
            if eig[k].real >= 0:
                return f"{m.label} has eigenvalue {_fmt_complex(eig[k])} with real part >= 0: it is not stable"
    return None


def _fmt_complex(z: complex) -> str:
    return f"{z.real:.6g}" if abs(z.imag) < 1e-12 * max(1, abs(z)) else f"{z.real:.6g}{z.imag:+.6g}j"


def _lmi_problem(mats, Gs, discrete: bool, scale: float):
    import cvxpy as cp

    n = mats[0].J.shape[0]
    P = cp.Variable((n, n), symmetric=True)
    t = cp.Variable()
    rate = cp.Parameter(nonneg=True)
    cons = [P >> np.eye(n), P << t * np.eye(n)]
    noise = sum((G.T @ P @ G / scale for G in Gs), 0 * P)
    for m in mats:
        J = m.J / scale if not discrete else m.J
        if discrete:
            # J^T P J + noise <= rate P   <=>   [[rate P - noise, J^T P], [P J, P]] >= 0
            blk = cp.bmat([[rate * P - noise, J.T @ P], [P @ J, P]])
            cons.append(0.5 * (blk + blk.T) >> 0)
        else:
            lhs = J.T @ P + P @ J + noise + rate * P + 2 * (m.margin / scale) * t * np.eye(n)
            cons.append(0.5 * (lhs + lhs.T) << -1e-7 * np.eye(n))
    return cp.Problem(cp.Minimize(t), cons), P, rate


def _solve(prob) -> bool:
    """Solve one feasibility SDP; True when a candidate P came back (it is verified later)."""
    import warnings

    import cvxpy as cp

    for solver, opts in (("CLARABEL", {"max_iter": 200}), ("SCS", {"max_iters": 5000})):
        if solver not in cp.installed_solvers():
            continue
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                prob.solve(solver=solver, **opts)
        except cp.error.SolverError:
            continue
        return prob.status in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE, cp.USER_LIMIT)
    return False


def search_certificate(
    system: System,
    inputs: Inputs,
    tau: float,
    *,
    domain: np.ndarray | None = None,
    kappa: float | None = None,
    fraction: float = 0.98,
    iterations: int = 40,
) -> Certificate:
    """Find a quadratic certificate by bisection on the rate, then verify it.

    The bisection finds (approximately) the largest rate for which the LMI is
    feasible; the returned P then minimises the condition number at
    ``kappa`` (if given) or at ``fraction`` times that largest rate.

    Parameters
    ----------
    system : System
    inputs : Inputs
    tau : float
    domain : ndarray, shape (n, 2), optional
        Needed for nonlinear drifts.
    kappa : float, optional
        Rate at which to minimise the condition number.
    fraction : float
        Fraction of the largest rate used when ``kappa`` is not given.
    iterations : int
        Bisection steps.

    Returns
    -------
    Certificate

    Raises
    ------
    CertificateError
        When no certificate exists (unstable mode) or the LMI is infeasible.
    """
    mats = drift_matrices(system, inputs, domain)
    issue = stability_issue(system, mats)
    if issue:
        raise NotCertifiableError(f"not certifiable: {issue}, so no quadratic certificate exists")
    if system.n > LMI_LIMIT:
        raise CapacityError(
            f"the LMI search for a certificate needs O(n^4) memory (n = {system.n}; at most n = {LMI_LIMIT} is attempted); "
            "give [certificate].P, or drop [certificate].kappa to use the Lyapunov equation"
        )
    Gs = _noise_matrices(system)
    discrete = system.time == "discrete"
    scale = 1.0 if discrete else max(np.linalg.norm(m.J, 2) for m in mats)
    prob, Pvar, rate = _lmi_problem(mats, Gs, discrete, scale)

    def attempt(k: float):
        rate.value = math.exp(-k * tau) if discrete else k / scale
        if not _solve(prob) or Pvar.value is None:
            return None
        P = 0.5 * (Pvar.value + Pvar.value.T)
        try:
            got = min(r for _, r in verify_rate(P, mats, system, tau))
        except CertificateError:
            return None
        return (P, got) if got > 0 else None

    lo_P, lo = _largest_rate(attempt, _rate_upper_bound(system, mats, tau), iterations, noisy=bool(Gs))
    target = kappa if kappa is not None and kappa <= lo else fraction * lo
    final = attempt(target)
    P = final[0] if final is not None else lo_P
    rates = verify_rate(P, mats, system, tau)
    kmax = min(r for _, r in rates)
    use = kappa if kappa is not None and kappa <= kmax else kmax
    notes = ()
    if kappa is not None and kappa > kmax:
        notes = (f"the requested rate {kappa:g} is not attainable; the largest found is {kmax:.6g}",)
    return Certificate(P / np.linalg.eigvalsh(P)[0], use, kmax, kappa, "lmi", tuple(rates), _scope(system, domain), notes)


def _largest_rate(attempt, hi: float, iterations: int, *, noisy: bool) -> tuple[np.ndarray, float]:
    """Find a feasible rate by halving from the upper bound ``hi``, then bisect between it and the bound.

    ``attempt(k)`` returns ``(P, verified rate)`` or None; returns the best P and its rate.
    """
    k, found = 0.5 * hi, None
    while k > 1e-7 * hi:
        found = attempt(k)
        if found is not None:
            break
        hi, k = k, 0.5 * k
    if found is None:
        why = "the common LMI (one per mode, same P) is infeasible at every positive rate"
        if noisy:
            why += "; the multiplicative noise may be too strong for incremental stability in the mean square"
        raise CertificateError(f"no quadratic certificate found: {why}")
    lo_P, lo = found[0], max(found[1], k)
    for _ in range(iterations):
        if hi - lo <= 1e-4 * max(hi, 1e-12):
            break
        mid = 0.5 * (lo + hi)
        got = attempt(mid)
        if got is None:
            hi = mid
        else:
            lo_P, lo = got[0], max(got[1], mid)
    return lo_P, lo


def certificate_from_given(
    P: ArrayLike, system: System, inputs: Inputs, tau: float, *, kappa: float | None = None, domain: np.ndarray | None = None
) -> Certificate:
    """Verify a user-given P; use the claimed rate when it holds, else the verified one.

    Raises
    ------
    CertificateError
        When P is not positive definite or certifies no positive rate.
    """
    mats = drift_matrices(system, inputs, domain)
    rates = verify_rate(P, mats, system, tau)
    kmax = min(r for _, r in rates)
    if kmax <= 0:
        worst = min(rates, key=lambda x: x[1])
        issue = stability_issue(system, mats)
        extra = f" ({issue})" if issue else ""
        raise CertificateError(f"the given P certifies no positive rate: {worst[0]} has rate {worst[1]:.6g}{extra}")
    notes = []
    use = kmax
    if kappa is not None:
        if kappa <= kmax:
            use = kappa
        else:
            notes.append(f"the claimed rate kappa = {kappa:g} does NOT hold; the largest rate this P admits is {kmax:.6g}")
    return Certificate(np.asarray(P, float), use, kmax, kappa, "given", tuple(rates), _scope(system, domain), tuple(notes))


def _scope(system: System, domain) -> str:
    if isinstance(system.drift, NonlinearDrift):
        return "on the domain D only (Jacobian enclosed over D)"
    return "global"


def _rate_upper_bound(system: System, mats, tau: float) -> float:
    if system.time == "discrete":
        rho = max(max(abs(np.linalg.eigvals(m.J))) for m in mats)
        return -2 * math.log(max(rho, 1e-300)) / tau
    return min(-2 * max(np.linalg.eigvals(m.J).real) for m in mats) + 1e-9


def find_certificate_auto(system: System, inputs: Inputs, tau: float, *, domain: np.ndarray | None = None, kappa: float | None = None) -> Certificate:
    """Find a verified certificate by the cheapest route that works (see the module notes).

    Parameters
    ----------
    system : System
    inputs : Inputs
    tau : float
    domain : ndarray, shape (n, 2), optional
        Needed for nonlinear drifts.
    kappa : float, optional
        A requested rate: the LMI then minimises the condition number at it.

    Returns
    -------
    Certificate

    Raises
    ------
    NotCertifiableError
        A mode (or the noise) makes incremental stability impossible; exit code 1.
    SolverError
        A stable system for which no P verified in double precision; exit code 3, with a hint.
    CertificateError
        A switched system whose modes are stable but for which no common P was found.
    """
    from shiftsynth.theory.lyapunov import NoiseOperator, NotCertifiable
    from shiftsynth.theory.quadratic import common_certificate, lyapunov_certificate

    if isinstance(system.drift, NonlinearDrift) or kappa is not None:
        return search_certificate(system, inputs, tau, domain=domain, kappa=kappa)
    mats = drift_matrices(system, inputs, domain)
    issue = stability_issue(system, mats)
    if issue:
        raise NotCertifiableError(f"not certifiable: {issue}, so no quadratic certificate exists")
    discrete = system.time == "discrete"
    noise = NoiseOperator.of(_noise_matrices(system) or None, system.n)
    try:
        if len(mats) == 1:
            cand = lyapunov_certificate(mats[0].J, noise, discrete=discrete, tau=tau, label=mats[0].label)
        else:
            cand = common_certificate([m.J for m in mats], noise, discrete=discrete, tau=tau, labels=[m.label for m in mats])
    except NotCertifiable as err:
        raise NotCertifiableError(f"not certifiable: {err}") from None
    if cand.kappa > 0:
        origin = "lyapunov" if len(mats) == 1 else "common candidate"
        return Certificate(cand.P, cand.kappa, cand.kappa, None, origin, cand.per_mode, _scope(system, domain), cand.notes, cand.origin)
    return _lmi_fallback(system, inputs, tau, domain, mats, cand)


def _lmi_fallback(system: System, inputs: Inputs, tau: float, domain, mats: list[DriftMatrix], cand) -> Certificate:
    """Run the LMI when no cheap candidate verified; classify its failure."""
    from shiftsynth.theory.stability import classify_failure

    if system.n > LMI_LIMIT and len(mats) == 1:
        tried = "; ".join(f"{name}: rate {k:.3g} (cond {cond:.3g})" for name, k, cond in cand.tried)
        raise SolverError(
            f"no certificate verified in double precision for the stable n = {system.n} drift matrix ({tried}): the "
            f"contraction is too close to 1 for the floating-point allowance of the verification, and the LMI is not "
            f"attempted above n = {LMI_LIMIT}; hint: give [certificate].P, or rescale the state (or the time unit)"
        )
    try:
        cert = search_certificate(system, inputs, tau, domain=domain)
    except (NotCertifiableError, CapacityError):
        raise
    except CertificateError as err:
        rep = classify_failure([m.J for m in mats], system.time == "discrete", labels=[m.label for m in mats], tau=tau)
        if rep.kind == "numerical":
            raise SolverError(f"no certificate verified: {rep.message}; hint: {rep.hint}") from None
        raise NotCertifiableError(
            f"no common quadratic certificate found ({err}): every mode is stable, but neither the cheap candidates nor the "
            "LMI give one P that contracts all modes (for switched systems none may exist); hint: give [certificate].P if "
            "you know one, or restrict the modes"
        ) from None
    tried = "; ".join(f"{name}: rate {k:.3g}" for name, k, _ in cand.tried)
    note = f"no cheap candidate verified ({tried}); the LMI found this P"
    return Certificate(cert.P, cert.kappa, cert.kappa_max, cert.kappa_claimed, cert.origin, cert.per_mode, cert.scope, (*cert.notes, note), "LMI")


def no_certificate(n: int, why: str) -> Certificate:
    """The placeholder used when no certificate verified but the tube relation, which needs none, may serve.

    ``P`` is the identity and both rates are 0: nothing about the system is claimed. Every
    condition that needs a Lyapunov function is reported as not evaluated (``origin == "none"``).

    Parameters
    ----------
    n : int
        State dimension.
    why : str
        The certificate failure, kept as a note.

    Returns
    -------
    Certificate
    """
    note = f"no verified certificate ({why}); the exact tube needs none, so only it is evaluated"
    return Certificate(np.eye(n), 0.0, 0.0, None, "none", (), "none", (note,), "none verified")
