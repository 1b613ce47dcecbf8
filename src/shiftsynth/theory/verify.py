"""Exact verification of a quadratic certificate: the verified rate of every drift matrix.

For ``V(e) = e^T P e`` and a drift matrix ``J`` (a mode, or a vertex of an interval Jacobian
with a margin) the verified rate is

    continuous:  rate = -lambda_max(J^T P + P J + Pi(P), P) - allowance - 2 margin lambda_max(P) / lambda_min(P)
    discrete:    rate = -log(lambda_max(J^T P J + Pi(P), P) + allowance) / tau

with ``Pi(P) = sum_j G_j^T P G_j`` and the floating-point allowance
``64 eps (||M||_2 [+ |lambda| lambda_max(P)]) / lambda_min(P)``. Only the top generalised
eigenvalue is computed; above n = 500 ``||M||_2`` is replaced by the sound bound
``max |lambda(sym M)| + ||M - sym M||_F`` (no SVD).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from shiftsynth.dynamics.dense import pencil_eigvalsh

__all__ = ["closed_form_rate", "verify_matrices"]

_EPS = np.finfo(float).eps


def _norm2_upper(M: np.ndarray) -> float:
    """``||M||_2`` exactly for n <= 500, a sound upper bound above."""
    if M.shape[0] <= 500:
        return float(np.linalg.norm(M, 2))
    Ms = 0.5 * (M + M.T)
    w = np.linalg.eigvalsh(Ms)
    return float(max(abs(w[0]), abs(w[-1])) + np.linalg.norm(M - Ms))


def verify_matrices(
    P: np.ndarray,
    mats: Sequence[np.ndarray],
    noise_term: np.ndarray | None,
    *,
    discrete: bool,
    tau: float,
    labels: Sequence[str],
    margins: Sequence[float] | None = None,
    ev: np.ndarray | None = None,
) -> list[tuple[str, float]]:
    """The verified rate of each drift matrix for P (see the module notes).

    Parameters
    ----------
    P : ndarray, shape (n, n)
        Positive definite (the caller checks; a non-finite or indefinite P gives ``-inf`` rates).
    mats : sequence of ndarray, shape (n, n)
    noise_term : ndarray, shape (n, n), optional
        ``Pi(P) = sum_j G_j^T P G_j`` (None without multiplicative noise).
    discrete : bool
    tau : float
    labels : sequence of str
    margins : sequence of float, optional
        Jacobian-enclosure margins (0 for exact drift matrices).
    ev : ndarray, optional
        Eigenvalues of P, ascending (computed when omitted).

    Returns
    -------
    list of (str, float)
    """
    P = np.asarray(P, float)
    margins = [0.0] * len(mats) if margins is None else list(margins)
    if not np.all(np.isfinite(P)):
        return [(lab, -math.inf) for lab in labels]
    Ps = 0.5 * (P + P.T)
    ev = np.linalg.eigvalsh(Ps) if ev is None else ev
    if ev[0] <= 0:
        return [(lab, -math.inf) for lab in labels]
    Pi = np.zeros_like(Ps) if noise_term is None else noise_term
    out = []
    for lab, J, margin in zip(labels, mats, margins, strict=True):
        J = np.asarray(J, float)
        M = J.T @ Ps @ J + Pi if discrete else J.T @ Ps + Ps @ J + Pi
        try:
            lam = float(pencil_eigvalsh(0.5 * (M + M.T), Ps)[-1])
        except np.linalg.LinAlgError:
            out.append((lab, -math.inf))
            continue
        nm = _norm2_upper(M)
        if discrete:
            lam += 64 * _EPS * nm / ev[0]
            rate = -math.log(lam) / tau if lam > 0 else math.inf
        else:
            lam += 64 * _EPS * (nm + abs(lam) * ev[-1]) / ev[0]
            rate = -lam - 2 * margin * ev[-1] / ev[0]
        out.append((lab, float(rate)))
    return out


def closed_form_rate(P: np.ndarray, Q: np.ndarray, discrete: bool, param: float, tau: float) -> float:
    """The rate the Lyapunov equation with right-hand side Q and shift ``param`` promises (unverified)."""
    try:
        lq = float(pencil_eigvalsh(Q, P)[0])
    except np.linalg.LinAlgError:
        return -math.inf
    if discrete:
        lam = param * (1 - lq)
        return -math.log(lam) / tau if lam > 0 else math.inf
    return param + lq
