"""Dense linear algebra on numpy alone: the matrix exponential, symmetric-definite pencils, small Lyapunov equations.

Importing :mod:`scipy.linalg` costs 0.15-0.25 s on this project's reference machine, most of it
scipy's array-API layer loading numpy's lazy submodules (f2py, testing, ma, ...); for the small and
medium matrices of a ``check`` or ``synthesize`` run that is more than all of the linear algebra
itself. These routines need numpy only; every module that still needs scipy.linalg (real Schur
forms, large Lyapunov equations, LAPACK's triangular Sylvester solver) imports it where it is used.

The algorithms are the textbook ones, each with the same backward stability as the LAPACK route
it replaces; ``tests/test_dense.py`` compares each with scipy.linalg on random matrices.

References
----------
N. J. Higham, "The scaling and squaring method for the matrix exponential revisited",
SIAM J. Matrix Anal. Appl. 26(4), 2005 (the Pade degrees and the thresholds theta_m below).
"""

from __future__ import annotations

import numpy as np

__all__ = ["KRONECKER_LIMIT", "expm", "lower_inverse", "pencil_eigvalsh", "small_lyapunov"]

#: Lyapunov / Stein equations up to this dimension are solved as one dense (n^2 x n^2) system
KRONECKER_LIMIT = 12

# Higham (2005), Table 2.3: the largest 1-norm of A for which the degree-m Pade approximant of exp(A)
# has a backward error below the unit roundoff (double precision)
_THETA = ((3, 1.495585217958292e-2), (5, 2.539398330063230e-1), (7, 9.504178996162932e-1), (9, 2.097847961257068e0))
_THETA13 = 5.371920351148152e0
_PADE = {
    3: (120.0, 60.0, 12.0, 1.0),
    5: (30240.0, 15120.0, 3360.0, 420.0, 30.0, 1.0),
    7: (17297280.0, 8648640.0, 1995840.0, 277200.0, 25200.0, 1512.0, 56.0, 1.0),
    9: (17643225600.0, 8821612800.0, 2075673600.0, 302702400.0, 30270240.0, 2162160.0, 110880.0, 3960.0, 90.0, 1.0),
    13: (
        64764752532480000.0,
        32382376266240000.0,
        7771770303897600.0,
        1187353796428800.0,
        129060195264000.0,
        10559470521600.0,
        670442572800.0,
        33522128640.0,
        1323241920.0,
        40840800.0,
        960960.0,
        16380.0,
        182.0,
        1.0,
    ),
}


def _pade_uv(A: np.ndarray, m: int) -> tuple[np.ndarray, np.ndarray]:
    """Odd part U and even part V of the degree-m Pade numerator (``r_m = (V - U)^-1 (V + U)``)."""
    b = _PADE[m]
    ident = np.eye(A.shape[0])
    A2 = A @ A
    if m < 13:
        powers = [ident, A2]
        while len(powers) <= m // 2:
            powers.append(powers[-1] @ A2)
        U = A @ sum(b[2 * j + 1] * powers[j] for j in range(m // 2 + 1))
        V = sum(b[2 * j] * powers[j] for j in range(m // 2 + 1))
        return U, V
    A4 = A2 @ A2
    A6 = A4 @ A2
    U = A @ (A6 @ (b[13] * A6 + b[11] * A4 + b[9] * A2) + b[7] * A6 + b[5] * A4 + b[3] * A2 + b[1] * ident)
    V = A6 @ (b[12] * A6 + b[10] * A4 + b[8] * A2) + b[6] * A6 + b[4] * A4 + b[2] * A2 + b[0] * ident
    return U, V


def expm(A: np.ndarray) -> np.ndarray:
    """Matrix exponential by scaling and squaring with a Pade approximant (Higham 2005).

    Parameters
    ----------
    A : ndarray, shape (n, n)

    Returns
    -------
    ndarray, shape (n, n)

    Examples
    --------
    >>> import numpy as np
    >>> bool(np.allclose(expm(np.array([[0.0, 1.0], [0.0, 0.0]])), [[1.0, 1.0], [0.0, 1.0]]))
    True
    """
    A = np.asarray(A, float)
    if A.ndim != 2 or A.shape[0] != A.shape[1]:
        raise ValueError(f"expm needs a square matrix; got shape {A.shape}")
    if A.size == 0:
        return A.copy()
    if not np.all(np.isfinite(A)):
        raise ValueError("expm: the matrix has non-finite entries")
    norm1 = float(np.abs(A).sum(axis=0).max())
    for m, theta in _THETA:
        if norm1 <= theta:
            U, V = _pade_uv(A, m)
            return np.linalg.solve(V - U, V + U)
    s = max(0, int(np.ceil(np.log2(norm1 / _THETA13)))) if norm1 > 0 else 0
    U, V = _pade_uv(A / 2.0**s, 13)
    E = np.linalg.solve(V - U, V + U)
    for _ in range(s):
        E = E @ E
    return E


def pencil_eigvalsh(M: np.ndarray, P: np.ndarray) -> np.ndarray:
    """Eigenvalues (ascending) of the symmetric-definite pencil ``M v = lambda P v``.

    Through the Cholesky factor ``P = R R^T``: the eigenvalues of ``R^-1 M R^-T``, as LAPACK's
    sygv computes them.

    Raises
    ------
    numpy.linalg.LinAlgError
        When P is not positive definite.
    """
    R = np.linalg.cholesky(np.asarray(P, float))
    Ri = lower_inverse(R)
    C = Ri @ np.asarray(M, float) @ Ri.T
    return np.linalg.eigvalsh(0.5 * (C + C.T))


def lower_inverse(R: np.ndarray) -> np.ndarray:
    """The inverse of a lower-triangular matrix (lower-triangular again: the rounding above the diagonal is cleared)."""
    return np.tril(np.linalg.solve(R, np.eye(R.shape[0])))


def small_lyapunov(a: np.ndarray, C: np.ndarray, discrete: bool, param: float) -> np.ndarray:
    """Solve ``a' X + X a'^T = -C`` with ``a' = a + param/2 I`` (continuous) or ``a X a^T / param - X = -C`` (discrete).

    One dense solve of the ``n^2 x n^2`` Kronecker form (row-major ``vec``), O(n^6): for
    ``n <= KRONECKER_LIMIT`` this is cheaper than a real Schur form, and needs numpy only.
    """
    a = np.asarray(a, float)
    n = a.shape[0]
    ident = np.eye(n)
    if discrete:
        K = np.kron(a, a) / param - np.eye(n * n)
    else:
        ap = a + 0.5 * param * ident
        K = np.kron(ap, ident) + np.kron(ident, ap)
    X = np.linalg.solve(K, -np.asarray(C, float).reshape(-1)).reshape(n, n)
    return X
