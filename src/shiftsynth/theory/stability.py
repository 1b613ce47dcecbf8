"""Stability verdicts and failure classification for quadratic certificates.

A certificate search can fail for three different reasons, and a user needs to
know which:

* ``"unstable"``: a drift matrix has an eigenvalue with real part >= 0
  (continuous) or modulus >= 1 (discrete). No certificate exists. The report
  names the offending eigenvalue.
* ``"mean-square-unstable"``: the drift is stable but the multiplicative noise
  destroys mean-square stability: the generalised Lyapunov equation has no
  positive definite solution. No quadratic certificate exists.
* ``"numerical"``: the system is stable (and mean-square stable), so a
  certificate exists mathematically, but the solver (SDP or Lyapunov) could not
  produce one that verifies in double precision. This is a SOLVER failure, not
  bad input; the hint says what to do (give ``[certificate].P``, rescale the
  state so that the entries of A are of comparable size).

Plain arrays in, frozen dataclasses out.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

__all__ = ["FailureReport", "StabilityReport", "balancing_scaling", "classify_failure", "eigenvalues", "format_eigenvalue", "stability_report"]


@dataclass(frozen=True, slots=True, eq=False)
class StabilityReport:
    """Spectral verdict for one matrix.

    Attributes
    ----------
    verdict : {"stable", "unstable"}
        ``"unstable"`` includes the marginal case (real part exactly 0 / modulus exactly 1).
    worst_eigenvalue : complex
        Eigenvalue with the largest real part (continuous) or modulus (discrete).
    margin : float
        ``-max Re(lambda)`` (continuous) or ``1 - max |lambda|`` (discrete); > 0 means stable.
    best_rate : float
        Upper bound on any certified rate of this matrix: ``2 margin`` (continuous),
        ``-2 log(rho) / tau`` with tau = 1 (discrete; divide by tau).
    scale_spread : float
        ``max |A_ij| / min nonzero |A_ij|`` (1 for a diagonal matrix with equal entries).
    message : str
    matrix : ndarray, shape (n, n)
        The matrix reported on (for :attr:`balance_gain`).
    """

    verdict: str
    worst_eigenvalue: complex
    margin: float
    best_rate: float
    scale_spread: float
    message: str
    matrix: np.ndarray

    @property
    def stable(self) -> bool:
        return self.verdict == "stable"

    @property
    def balance_gain(self) -> float:
        """``||A||_F / ||D^-1 A D||_F`` for the power-of-two balancing scaling D.

        A large value says the state is badly scaled and a certificate should be sought in
        balanced coordinates. Computed when asked (only after a failed search): balancing needs
        scipy.linalg, whose import costs more than a whole small ``check``.
        """
        A = self.matrix
        try:
            d = balancing_scaling(A)
        except (ValueError, np.linalg.LinAlgError):  # pragma: no cover - gebal does not fail on finite input
            return 1.0
        Ab = A / d[:, None] * d[None, :]
        return float(np.linalg.norm(A) / max(np.linalg.norm(Ab), np.finfo(float).tiny))


@dataclass(frozen=True, slots=True)
class FailureReport:
    """Why no certificate was obtained.

    Attributes
    ----------
    kind : {"unstable", "mean-square-unstable", "numerical", "no-common-certificate"}
    certifiable : bool or None
        False when no certificate exists; True when one exists but was not found
        (numerical); None when unknown (switched systems: the common LMI may be genuinely infeasible).
    label : str
        The offending matrix (mode name).
    eigenvalue : complex or None
    message : str
    hint : str
    """

    kind: str
    certifiable: bool | None
    label: str
    eigenvalue: complex | None
    message: str
    hint: str


def format_eigenvalue(z: complex) -> str:
    """An eigenvalue as messages print it (``-1``, ``0.5+2j``)."""
    z = complex(z)
    return f"{z.real:.6g}" if abs(z.imag) < 1e-12 * max(1.0, abs(z)) else f"{z.real:.6g}{z.imag:+.6g}j"


def _triangular(A: np.ndarray) -> bool:
    return bool(not np.any(np.tril(A, -1)) or not np.any(np.triu(A, 1)))


def eigenvalues(A: np.ndarray) -> np.ndarray:
    """Eigenvalues, exactly the diagonal for triangular matrices (O(n^2) instead of O(n^3))."""
    A = np.asarray(A, float)
    if _triangular(A):
        return np.diag(A).astype(complex)
    return np.linalg.eigvals(A)


def balancing_scaling(A: np.ndarray) -> np.ndarray:
    """Power-of-two diagonal ``d`` with ``D^-1 A D`` balanced (LAPACK gebal, no permutation).

    Powers of two make the similarity exact in floating point, so a certificate verified for
    the balanced matrix is a rigorous certificate for A (in the coordinates ``z = D^-1 x``).
    """
    import scipy.linalg as sla  # 0.15-0.25 s to import: only when a failed search asks for balancing

    A = np.asarray(A, float)
    _, (d, _perm) = sla.matrix_balance(A, permute=False, separate=True)
    return np.asarray(d, float)


def stability_report(A: np.ndarray, discrete: bool, *, tau: float = 1.0, label: str = "A") -> StabilityReport:
    """Return the worst eigenvalue of A and a verdict.

    Parameters
    ----------
    A : array_like, shape (n, n)
    discrete : bool
        Discrete time (``x+ = A x``) or continuous time (``x' = A x``).
    tau : float
        Sampling period, only used to express ``best_rate`` for discrete time.
    label : str
        Name used in messages.
    """
    A = np.asarray(A, float)
    if A.ndim != 2 or A.shape[0] != A.shape[1]:
        raise ValueError(f"{label} must be square, got shape {A.shape}")
    if not np.all(np.isfinite(A)):
        raise ValueError(f"{label} has non-finite entries")
    ev = eigenvalues(A)
    if discrete:
        k = int(np.argmax(np.abs(ev)))
        rho = float(abs(ev[k]))
        margin = 1.0 - rho
        best = -2.0 * math.log(rho) / tau if rho > 0 else math.inf
    else:
        k = int(np.argmax(ev.real))
        margin = -float(ev[k].real)
        best = 2.0 * margin
    nz = np.abs(A[A != 0])
    spread = float(nz.max() / nz.min()) if nz.size else 1.0
    w = ev[k]
    if margin > 0:
        verdict = "stable"
        msg = f"{label} is stable: worst eigenvalue {format_eigenvalue(w)}" + (
            f" (modulus {abs(w):.6g} < 1)" if discrete else f" (real part {w.real:.6g} < 0)"
        )
    else:
        verdict = "unstable"
        msg = (
            f"{label} is not stable: eigenvalue {format_eigenvalue(w)}"
            + (f" has modulus {abs(w):.6g} >= 1" if discrete else f" has real part {w.real:.6g} >= 0")
            + "; no certificate exists"
        )
    return StabilityReport(verdict, complex(w), float(margin), float(best), spread, msg, A)


_HINT_NUMERICAL = (
    "the system is stable, so a certificate exists; the failure is numerical. "
    "Give a certificate explicitly ([certificate].P), or rescale the state so that the entries of A are of "
    "comparable size (suggested scaling x = D z with D = diag({d})); the Lyapunov route solves and verifies in "
    "balanced power-of-two coordinates automatically"
)


def classify_failure(
    mats: Sequence[np.ndarray],
    discrete: bool,
    *,
    labels: Sequence[str] | None = None,
    tau: float = 1.0,
    noise_ok: bool | None = None,
    switched: bool | None = None,
) -> FailureReport:
    """Classify why a certificate search failed.

    Parameters
    ----------
    mats : sequence of ndarray, shape (n, n)
        Drift matrices (one per mode).
    discrete : bool
    labels : sequence of str, optional
    tau : float
    noise_ok : bool or None
        Result of a mean-square stability test of the (single) drift with its noise
        (e.g. ``lyapunov.mean_square_stable``); None when not tested / no noise.
    switched : bool, optional
        Several distinct modes (default: ``len(mats) > 1``).

    Returns
    -------
    FailureReport
    """
    mats = [np.asarray(m, float) for m in mats]
    labels = list(labels) if labels is not None else [f"mode {i}" for i in range(len(mats))]
    switched = len(mats) > 1 if switched is None else switched
    for lab, M in zip(labels, mats, strict=True):
        rep = stability_report(M, discrete, tau=tau, label=lab)
        if not rep.stable:
            return FailureReport(
                "unstable",
                False,
                lab,
                rep.worst_eigenvalue,
                rep.message,
                "not certifiable: change the model or the modes (an unstable mode cannot be contracted)",
            )
    if noise_ok is False:
        return FailureReport(
            "mean-square-unstable",
            False,
            labels[0],
            None,
            f"{labels[0]} is stable but not mean-square stable with its multiplicative noise: the generalised "
            "Lyapunov equation has no positive definite solution",
            "not certifiable: reduce the noise (the drift alone is stable)",
        )
    worst = max(range(len(mats)), key=lambda i: stability_report(mats[i], discrete).balance_gain)
    d = balancing_scaling(mats[worst])
    dtxt = ", ".join(f"{v:.3g}" for v in d[:6]) + (", ..." if d.size > 6 else "")
    if switched:
        return FailureReport(
            "no-common-certificate",
            None,
            labels[worst],
            None,
            "every mode is stable, but no common quadratic certificate was found; for switched systems this can "
            "be genuine (no common P exists) or numerical",
            _HINT_NUMERICAL.format(d=dtxt) + "; or use dwell-time / mode-dependent certificates",
        )
    return FailureReport(
        "numerical",
        True,
        labels[worst],
        None,
        f"{labels[worst]} is stable (and mean-square stable where tested) but the solver returned no verifiable "
        "certificate: SOLVER failure, not bad input",
        _HINT_NUMERICAL.format(d=dtxt),
    )
