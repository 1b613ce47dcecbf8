"""Quadratic incremental-stability certificates: LMI search (cvxpy) and numpy verification.

``V(x, x') = (x - x')^T P (x - x')`` is a delta-ISS-M_2 Lyapunov function with
rate ``kappa`` when, for every drift matrix ``J`` of the system (one per mode,
or the vertices of an interval Jacobian on the domain for nonlinear drifts),

    continuous time:  J^T P + P J + sum_j G_j^T P G_j <= -kappa P,
    discrete time:    J^T P J + sum_j G_j^T P G_j <= exp(-kappa tau) P.

Additive noise cancels in the difference of two solutions and does not enter.
The solver's answer is never trusted: every P, found or given, is verified
with generalised eigenvalues and the verified rate is what is reported.

References
----------
M. Zamani, P. Mohajerin Esfahani, R. Majumdar, A. Abate, J. Lygeros, "Symbolic
control of stochastic systems via approximately bisimilar finite abstractions",
IEEE TAC 59(12), 2014 (the LMI for linear stochastic systems).
"""

from __future__ import annotations

import itertools
import logging
import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from shiftsynth.abstractor.intervals import interval
from shiftsynth.core._arrays import freeze_fields
from shiftsynth.core.expr import derivative
from shiftsynth.core.model import Inputs, LinearDrift, NonlinearDrift, SwitchedDrift, System
from shiftsynth.errors import CertificateError, UnsupportedError

__all__ = [
    "Certificate",
    "DriftMatrix",
    "certificate_from_given",
    "drift_matrices",
    "search_certificate",
    "stability_issue",
    "verify_rate",
]

logger = logging.getLogger(__name__)
_EPS = np.finfo(float).eps
_MAX_VERTICES = 4096


@dataclass(frozen=True, slots=True)
class DriftMatrix:
    """One matrix the certificate must contract.

    Parameters
    ----------
    label : str
        Mode name (and Jacobian vertex) for messages.
    J : ndarray, shape (n, n)
    margin : float
        Extra ``2 * margin * lambda_max(P)`` allowed for (norm-bounded) Jacobian spread.
    """

    label: str
    J: np.ndarray
    margin: float = 0.0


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
    origin : {"given", "lmi"}
    per_mode : tuple of (str, float)
        Verified rate of each drift matrix.
    scope : str
        ``"global"`` or a description of the domain on which it holds.
    notes : tuple of str
    """

    P: np.ndarray
    kappa: float
    kappa_max: float
    kappa_claimed: float | None
    origin: str
    per_mode: tuple
    scope: str = "global"
    notes: tuple = ()

    def __post_init__(self) -> None:
        freeze_fields(self, ("P",), float)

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


def drift_matrices(system: System, inputs: Inputs, domain: np.ndarray | None = None) -> list[DriftMatrix]:
    """Return the matrices a common certificate must contract.

    Parameters
    ----------
    system : System
    inputs : Inputs
    domain : ndarray, shape (n, 2), optional
        Required for nonlinear drifts: the Jacobian is enclosed over it.

    Returns
    -------
    list of DriftMatrix
    """
    drift = system.drift
    if isinstance(drift, LinearDrift):
        return [DriftMatrix("all modes", np.asarray(drift.A))]
    if isinstance(drift, SwitchedDrift):
        seen, out = {}, []
        for name, A in zip(inputs.names, drift.A, strict=False):
            key = A.tobytes()
            if key not in seen:
                seen[key] = name
                out.append(DriftMatrix(f"mode {name!r}", np.asarray(A)))
        return out
    return _jacobian_matrices(system, inputs, domain)


def _jacobian_matrices(system: System, inputs: Inputs, domain) -> list[DriftMatrix]:
    if domain is None:
        raise UnsupportedError("a nonlinear drift needs [abstraction].domain: the certificate is verified on it")
    n = system.n
    out: list[DriftMatrix] = []
    adv = inputs.adversarial_values if inputs.n_adversarial else np.zeros((1, 0))
    jac = [[derivative(e, "x", j) for j in range(n)] for e in system.drift.exprs]
    for ci, u in enumerate(inputs.values):
        for ai, w in enumerate(adv):
            box = {("x", i): (float(domain[i, 0]), float(domain[i, 1])) for i in range(n)}
            box.update({("u", i): (float(v), float(v)) for i, v in enumerate(u)})
            box.update({("w", i): (float(v), float(v)) for i, v in enumerate(w)})
            lo = np.empty((n, n))
            hi = np.empty((n, n))
            for i in range(n):
                for j in range(n):
                    lo[i, j], hi[i, j] = interval(jac[i][j], box)
            if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
                i, j = np.argwhere(~(np.isfinite(lo) & np.isfinite(hi)))[0]
                raise UnsupportedError(
                    f"the Jacobian entry d f{i}/d x{j} is unbounded on the domain; shrink [abstraction].domain or reformulate the drift"
                )
            label = f"mode {inputs.names[ci]!r}" + (f"/{inputs.adversarial_names[ai]!r}" if inputs.n_adversarial else "")
            out.extend(_vertices(label, lo, hi, system.time == "discrete"))
    return out


def _vertices(label, lo, hi, discrete: bool) -> list[DriftMatrix]:
    free = np.argwhere(hi > lo)
    if 2 ** len(free) <= _MAX_VERTICES:
        mats = []
        for signs in itertools.product((0, 1), repeat=len(free)):
            J = lo.copy()
            for (i, j), s in zip(free, signs, strict=False):
                J[i, j] = hi[i, j] if s else lo[i, j]
            mats.append(DriftMatrix(f"{label} (Jacobian vertex)", J))
        return mats
    if discrete:
        raise UnsupportedError(f"{label}: the Jacobian varies in {len(free)} entries; too many vertices for a discrete-time certificate")
    center = (lo + hi) / 2
    radius = np.linalg.norm((hi - lo) / 2, 2)
    return [DriftMatrix(f"{label} (Jacobian centre, spread {radius:.3g})", center, float(radius))]


def verify_rate(P, mats: list[DriftMatrix], system: System, tau: float) -> list[tuple[str, float]]:
    """Return the verified rate of each drift matrix for a given P.

    The rate of ``J`` is ``-lambda_max(J^T P + P J + sum G^T P G, P) - 2 margin lambda_max(P)/lambda_min(P)``
    in continuous time and ``-log(lambda_max(J^T P J + sum G^T P G, P)) / tau`` in
    discrete time, minus a floating-point allowance. Non-positive means P certifies nothing.

    Parameters
    ----------
    P : ndarray, shape (n, n)
    mats : list of DriftMatrix
    system : System
    tau : float

    Returns
    -------
    list of (str, float)
    """
    P = np.asarray(P, float)
    ev = np.linalg.eigvalsh(P)
    if ev[0] <= 0:
        raise CertificateError(f"P is not positive definite (smallest eigenvalue {ev[0]:.6g})")
    noise = sum((G.T @ P @ G for G in _noise_matrices(system)), np.zeros_like(P))
    out = []
    for m in mats:
        J = m.J
        if system.time == "discrete":
            M = J.T @ P @ J + noise
            lam = sla.eigh(0.5 * (M + M.T), P, eigvals_only=True)[-1]
            lam += 64 * _EPS * np.linalg.norm(M, 2) / ev[0]
            rate = -math.log(lam) / tau if lam > 0 else math.inf
        else:
            M = J.T @ P + P @ J + noise
            lam = sla.eigh(0.5 * (M + M.T), P, eigvals_only=True)[-1]
            lam += 64 * _EPS * (np.linalg.norm(M, 2) + abs(lam) * ev[-1]) / ev[0]
            rate = -lam - 2 * m.margin * ev[-1] / ev[0]
        out.append((m.label, float(rate)))
    return out


def stability_issue(system: System, mats: list[DriftMatrix]) -> str | None:
    """Explain why no certificate can exist when a drift matrix is itself unstable."""
    for m in mats:
        eig = np.linalg.eigvals(m.J)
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
        raise CertificateError(f"not incrementally stable: {issue}; the LMI is infeasible")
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

    hi = _rate_upper_bound(system, mats, tau)
    # find a feasible rate by halving from the upper bound, then bisect between it and the bound
    k, found = 0.5 * hi, None
    while k > 1e-7 * hi:
        found = attempt(k)
        if found is not None:
            break
        hi, k = k, 0.5 * k
    if found is None:
        why = "the common LMI (one per mode, same P) is infeasible at every positive rate"
        if Gs:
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


def certificate_from_given(P, system: System, inputs: Inputs, tau: float, *, kappa: float | None = None, domain=None) -> Certificate:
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
