"""Linear-type dynamics shared by the abstractor and the simulators.

Per-letter affine drifts ``A[l] x + b[l]``, their exact flows, the
Ornstein-Uhlenbeck covariance (Van Loan) and the generator of the first and
second moments (docs/theory.md, outputs). Both ``abstractor`` and ``refine`` build
on these; keeping one copy means the simulators check the abstraction against
the same equations, not a transcription of them.
"""

from __future__ import annotations

import numpy as np

from shiftsynth.core.spec import Diffusion, Inputs, LinearDrift, NonlinearDrift, SwitchedDrift, System
from shiftsynth.dynamics.dense import expm
from shiftsynth.errors import UnsupportedError

__all__ = [
    "affine_flow",
    "letter_drifts",
    "letter_inputs",
    "moment_generator",
    "moment_step",
    "ou_covariance",
]


def letter_inputs(inputs: Inputs) -> tuple[np.ndarray, np.ndarray]:
    """Return the controlled and adversarial input vector of every letter.

    Returns
    -------
    u : ndarray of float, shape (L, m)
    w : ndarray of float, shape (L, d)
        Letter ``l = c * n_adversarial + e`` has ``u[l] = values[c]`` and
        ``w[l] = adversarial_values[e]`` (``d = 0`` without adversarial modes).
    """
    adv = inputs.adversarial_values if inputs.n_adversarial else np.zeros((1, 0))
    n_adv = adv.shape[0]
    u = np.repeat(inputs.values, n_adv, axis=0)
    w = np.tile(adv, (inputs.n_modes, 1))
    return u, w


def letter_drifts(system: System, inputs: Inputs) -> tuple[np.ndarray, np.ndarray]:
    """Return the affine drift ``A[l] x + b[l]`` of every letter.

    Parameters
    ----------
    system : System
        Linear, affine or switched affine drift.
    inputs : Inputs

    Returns
    -------
    A : ndarray of float, shape (L, n, n)
    b : ndarray of float, shape (L, n)
    """
    drift = system.drift
    if isinstance(drift, NonlinearDrift):
        raise UnsupportedError("letter drifts need a linear, affine or switched drift; got a nonlinear drift")
    u, w = letter_inputs(inputs)
    n_adv = max(inputs.n_adversarial, 1)
    n = system.n
    D = drift.D if drift.D is not None else np.zeros((n, w.shape[1]))
    if isinstance(drift, LinearDrift):
        A = np.broadcast_to(drift.A, (len(u), n, n)).copy()
        b = u @ drift.B.T + drift.c
    elif isinstance(drift, SwitchedDrift):
        A = np.repeat(drift.A, n_adv, axis=0)
        b = np.repeat(drift.c, n_adv, axis=0)
    else:  # pragma: no cover - System only admits the three drift types
        raise UnsupportedError(f"unknown drift type {type(drift).__name__!r}")
    return A, b + w @ D.T


def affine_flow(A: np.ndarray, b: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact flow of ``x' = A x + b`` over time ``h``: ``x -> E x + d``.

    Parameters
    ----------
    A : ndarray of float, shape (n, n)
    b : ndarray of float, shape (n,)
    h : float

    Returns
    -------
    E : ndarray of float, shape (n, n)
        ``e^{A h}``.
    d : ndarray of float, shape (n,)
        ``int_0^h e^{A s} ds b``, read off ``expm([[A, b], [0, 0]] h)``.
    """
    n = A.shape[0]
    Z = np.zeros((n + 1, n + 1))
    Z[:n, :n] = A
    Z[:n, n] = b
    Phi = expm(Z * h)
    return Phi[:n, :n], Phi[:n, n]


def ou_covariance(A: np.ndarray, Sigma: np.ndarray, h: float) -> np.ndarray:
    """Covariance ``int_0^h e^{A s} Sigma Sigma^T e^{A^T s} ds`` (Van Loan's method).

    Parameters
    ----------
    A : ndarray of float, shape (n, n)
    Sigma : ndarray of float, shape (n, p)
    h : float

    Returns
    -------
    ndarray of float, shape (n, n)
        The exact covariance of the noise accumulated by ``dx = A x dt + Sigma dW``
        over a step of length ``h`` (symmetrised).

    References
    ----------
    C. F. Van Loan, "Computing integrals involving the matrix exponential",
    IEEE Trans. Automatic Control 23(3), 1978.
    """
    n = A.shape[0]
    Z = np.zeros((2 * n, 2 * n))
    Z[:n, :n] = -A
    Z[:n, n:] = Sigma @ Sigma.T
    Z[n:, n:] = A.T
    Phi = expm(Z * h)
    F = Phi[n:, n:].T
    Q = F @ Phi[:n, n:]
    return 0.5 * (Q + Q.T)


def moment_generator(A: np.ndarray, b: np.ndarray, diffusion: Diffusion) -> np.ndarray:
    """Generator of ``(vec D, vec Sbar, m, 1)`` for the drift ``A x + b``.

    ``D`` is the second-moment part added by the noise, ``Sbar`` the noise-free
    second moment, ``m`` the mean (see :func:`moment_step`).

    Parameters
    ----------
    A : ndarray of float, shape (n, n)
    b : ndarray of float, shape (n,)
    diffusion : Diffusion

    Returns
    -------
    ndarray of float, shape (2 n^2 + n + 1, 2 n^2 + n + 1)
        ``Z`` with ``d/dt (vec D, vec Sbar, m, 1) = Z (vec D, vec Sbar, m, 1)``
        (row-major ``vec``); the last row is zero.
    """
    n = A.shape[0]
    n2 = n * n
    I = np.eye(n)
    L = np.kron(A, I) + np.kron(I, A)
    dim = 2 * n2 + n + 1
    iD, iS, im, i1 = slice(0, n2), slice(n2, 2 * n2), slice(2 * n2, 2 * n2 + n), 2 * n2 + n
    Z = np.zeros((dim, dim))
    Z[iD, iD] = L
    if diffusion.kind == "multiplicative":
        Gc = sum(np.kron(G, G) for G in diffusion.G)
        Z[iD, iD] += Gc
        Z[iD, iS] = Gc
    elif diffusion.kind == "additive":
        Z[iD, i1] = (diffusion.Sigma @ diffusion.Sigma.T).reshape(-1)
    Z[iS, iS] = L
    Z[iS, im] = np.kron(b[:, None], I) + np.kron(I, b[:, None])
    Z[im, im] = A
    Z[im, i1] = b
    return Z


def moment_step(A: np.ndarray, b: np.ndarray, diffusion: Diffusion, h: float, *, discrete: bool) -> np.ndarray:
    """One-period map of ``(vec D, vec Sbar, m, 1)`` for the affine drift ``A x + b``.

    ``m`` is the mean, ``Sbar`` the second moment the state would have without
    noise in this and later periods (it carries the initial spread), and ``D`` the
    part added by the noise, so that ``E[x x^T] = Sbar + D``. Splitting ``D`` off
    avoids the cancellation ``S - m m^T`` when the noise is small.

    Parameters
    ----------
    A : ndarray of float, shape (n, n)
    b : ndarray of float, shape (n,)
    diffusion : Diffusion
    h : float
        Period length (ignored in discrete time).
    discrete : bool
        Discrete-time semantics: ``x+ = A x + b + sum_j G_j x w_j`` (or ``+ Sigma w``).

    Returns
    -------
    ndarray of float, shape (2 n^2 + n + 1, 2 n^2 + n + 1)
        The matrix ``T`` with ``(vec D, vec Sbar, m, 1)_next = T (vec D, vec Sbar, m, 1)``
        (row-major ``vec``).
    """
    if not discrete:
        return expm(moment_generator(A, b, diffusion) * h)
    n = A.shape[0]
    n2 = n * n
    iD, iS, im, i1 = slice(0, n2), slice(n2, 2 * n2), slice(2 * n2, 2 * n2 + n), 2 * n2 + n
    AA = np.kron(A, A)
    T = np.zeros((2 * n2 + n + 1,) * 2)
    T[iD, iD] = AA
    if diffusion.kind == "multiplicative":
        Gc = sum(np.kron(G, G) for G in diffusion.G)
        T[iD, iD] += Gc
        T[iD, iS] = Gc
    elif diffusion.kind == "additive":
        T[iD, i1] = (diffusion.Sigma @ diffusion.Sigma.T).reshape(-1)
    # Sbar+ = A Sbar A^T + (A m) b^T + b (A m)^T + b b^T
    T[iS, iS] = AA
    T[iS, im] = np.kron(A, b[:, None]) + np.kron(b[:, None], A)
    T[iS, i1] = np.outer(b, b).reshape(-1)
    T[im, im] = A
    T[im, i1] = b
    T[i1, i1] = 1.0
    return T
