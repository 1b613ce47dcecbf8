"""Lyapunov and Stein equations on a real Schur factorisation, with a recursively blocked triangular Sylvester solver.

``SchurLyap(A)`` factorises ``a = A^T = U T U^T`` once (skipped when A is triangular) and then solves
``a X + X a^T = -C`` (continuous, shifted by ``sigma / 2``) or ``a X a^T / r - X = -C`` (discrete, through
the Cayley transform ``B = (a' - I)(a' + I)^-1``, ``a' = a / sqrt(r)``) for any right-hand side, in O(n^3).

References
----------
R. H. Bartels, G. W. Stewart, "Solution of the matrix equation AX + XB = C", CACM 15(9), 1972.
I. Jonsson, B. Kagstrom, "Recursive blocked algorithms for solving triangular systems", ACM TOMS 28(4), 2002.
"""

from __future__ import annotations

import math

import numpy as np

from shiftsynth.dynamics.dense import KRONECKER_LIMIT, small_lyapunov

__all__ = ["SchurLyap", "rtrsyl"]


def _schur(a: np.ndarray):
    """Real Schur form ``a = U T U^T``; U as ``None`` (identity), ``"flip"`` or a dense matrix."""
    if not np.any(np.tril(a, -1)):
        return a.copy(), None
    if not np.any(np.triu(a, 1)):
        return a[::-1, ::-1].copy(), "flip"
    import scipy.linalg as sla  # 0.15-0.25 s to import: only for a full matrix above KRONECKER_LIMIT

    T, U = sla.schur(a, output="real")
    return T, U


def _quasi_mask(T: np.ndarray) -> np.ndarray:
    """Boolean mask of the quasi-upper-triangular pattern of T (2x2 blocks kept)."""
    n = T.shape[0]
    mask = np.triu(np.ones((n, n), bool))
    sub = np.diag(T, -1) != 0
    idx = np.nonzero(sub)[0]
    mask[idx + 1, idx] = True
    return mask


def _split(T: np.ndarray, m: int) -> int:
    mid = m // 2
    if mid > 0 and T[mid, mid - 1] != 0:  # never split a 2x2 block of the real Schur form
        mid += 1
    return mid


def rtrsyl(A: np.ndarray, B: np.ndarray, C: np.ndarray, bs: int = 48) -> tuple[np.ndarray, int]:
    """Solve ``A X + X B^T = C`` for quasi-upper-triangular A, B by recursive blocking.

    LAPACK's dtrsyl is level-2 (3 s at n = 1000); splitting into blocks whose coupling is a
    matrix product (level 3) and calling dtrsyl only on the diagonal blocks is ~10x faster.
    Returns ``(X, info)``, info = 1 when dtrsyl perturbed nearly common eigenvalues somewhere.
    """
    m, k = C.shape
    i = _split(A, m) if m > bs and m >= k else 0
    j = _split(B, k) if k > bs and not i else 0
    if not (0 < i < m) and not (0 < j < k):  # small, or a single 2x2 block: solve directly
        import scipy.linalg as sla

        X, scale, info = sla.lapack.dtrsyl(A, B, C, trana="N", tranb="T", isgn=1)
        if info < 0:  # pragma: no cover
            raise RuntimeError(f"dtrsyl: illegal argument {-info}")
        if scale != 1.0:
            with np.errstate(over="ignore"):  # an overflowing solution is rejected by the caller (not finite)
                X = X / scale
        return X, int(info)
    if 0 < i < m:
        X2, f2 = rtrsyl(A[i:, i:], B, C[i:], bs)
        X1, f1 = rtrsyl(A[:i, :i], B, C[:i] - A[:i, i:] @ X2, bs)
        return np.vstack([X1, X2]), max(f1, f2)
    X2, f2 = rtrsyl(A, B[j:, j:], C[:, j:], bs)
    X1, f1 = rtrsyl(A, B[:j, :j], C[:, :j] - X2 @ B[:j, j:].T, bs)
    return np.hstack([X1, X2]), max(f1, f2)


class SchurLyap:
    """Solves ``a X + X a^T = -C`` (continuous) or ``a X a^T - X = -C`` (discrete), ``a = A^T``,
    with shift / scaling applied to the Schur factor only.

    A dense A with ``n <= KRONECKER_LIMIT`` is not factorised: each equation is one solve of its
    ``n^2 x n^2`` Kronecker form (:func:`shiftsynth.dynamics.dense.small_lyapunov`), which at that
    size is cheaper than a Schur form and needs no scipy.
    """

    def __init__(self, A: np.ndarray):
        self.n = A.shape[0]
        a = np.ascontiguousarray(A.T)
        self.small = a if self.n <= KRONECKER_LIMIT else None
        if self.small is not None:
            return
        self.T, self.U = _schur(a)
        self.mask = _quasi_mask(self.T)
        self._cache: dict = {}

    def to(self, C):
        if self.U is None:
            return C
        if isinstance(self.U, str):
            return C[::-1, ::-1]
        return self.U.T @ C @ self.U

    def back(self, Y):
        if self.U is None:
            return Y
        if isinstance(self.U, str):
            return Y[::-1, ::-1]
        return self.U @ Y @ self.U.T

    def _factor(self, discrete: bool, param: float):
        key = (discrete, param)
        if key not in self._cache:
            n = self.n
            if not discrete:
                Tm = self.T + 0.5 * param * np.eye(n)  # a + sigma/2 I
                self._cache = {key: (Tm, None)}
            else:
                Ts = self.T / math.sqrt(param)  # a / sqrt(r)
                Ip = Ts + np.eye(n)
                if np.array_equal(self.mask, np.triu(np.ones((n, n), bool))):
                    Ninv = np.triu(np.linalg.solve(Ip, np.eye(n)))
                else:
                    Ninv = np.linalg.solve(Ip, np.eye(n))
                    Ninv[~self.mask] = 0.0
                TB = np.eye(n) - 2.0 * Ninv
                TB[~self.mask] = 0.0
                self._cache = {key: (TB, Ninv)}
        return self._cache[key]

    def solve_schur(self, F, discrete: bool, param: float):
        """Solve in Schur coordinates: returns Y with ``T' Y + Y T'^T = -F'``."""
        Tm, Ninv = self._factor(discrete, param)
        if discrete:
            F = 2.0 * Ninv @ F @ Ninv.T
        Y, info = rtrsyl(Tm, Tm, -F)
        return Y, info

    def solve(self, C, discrete: bool, param: float):
        if self.small is not None:
            X = small_lyapunov(self.small, C, discrete, param)
            return 0.5 * (X + X.T), 0
        Y, info = self.solve_schur(self.to(C), discrete, param)
        X = self.back(Y)
        return 0.5 * (X + X.T), info
