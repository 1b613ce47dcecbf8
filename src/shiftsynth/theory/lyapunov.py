"""Quadratic certificates from (generalised) Lyapunov equations, at any dimension.

For one drift matrix the LMI of section 3 of docs/theory.md need not be searched: a
certificate exists iff the generalised Lyapunov equation

    continuous:  A^T P + P A + sigma P + sum_j G_j^T P G_j = -Q
    discrete:    (A^T P A + sum_j G_j^T P G_j) / r - P = -Q

has a positive definite solution (``Q > 0``, ``sigma >= 0`` a rate shift, ``0 < r <= 1`` a
contraction target), and then ``rate = sigma + lambda_min(Q, P)`` (continuous) or
``lambda = r (1 - lambda_min(Q, P))``, ``rate = -log(lambda) / tau`` (discrete). These
closed forms only guide the search: every P is verified exactly as
:func:`shiftsynth.theory.verify.verify_matrices` does, and the verified rate is reported.

Solvers (all O(n^3)):

* one real Schur factorisation of ``A^T`` (skipped when A is triangular), then a
  recursively blocked triangular Sylvester solve (LAPACK ``trsyl`` on diagonal blocks,
  matrix products between them: about 10x faster than one ``trsyl`` call at n = 1000).
  The shift and the scaling act on the triangular factor only, so rate scans reuse the
  factorisation. Discrete equations go through the Cayley transform
  ``B = (a - I)(a + I)^-1``, which maps the Stein equation to a continuous one;
* noise ``G_j = g_j I`` is folded exactly into the shift (continuous) or the scaling
  (discrete); diagonal ``G_j`` give ``sum_j G_j^T P G_j = W o P`` (Hadamard, O(n^2)), solved
  by a fixed-point iteration on the Schur solver; general ``G_j`` by the same fixed point
  ``P <- Lyap(Q + Pi(P))`` (it converges iff the system is mean-square stable), GMRES when slow;
* ``"vectorised"``: the Kronecker form, a dense solve of size n^2 (small n; an independent
  reference in the tests).

Every solution is refined by residual correction (one or two steps).

References
----------
R. H. Bartels, G. W. Stewart, "Solution of the matrix equation AX + XB = C", CACM 15(9), 1972.
I. Jonsson, B. Kagstrom, "Recursive blocked algorithms for solving triangular systems", ACM TOMS 28(4), 2002.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from shiftsynth.theory.stability import stability_report
from shiftsynth.theory.sylvester import SchurLyap

__all__ = [
    "LyapunovSolution",
    "NoiseOperator",
    "NotCertifiable",
    "generalised_residual",
    "lyapunov_weight",
    "mean_square_stable",
    "rate_scan",
    "solve_generalised_lyapunov",
]

_VEC_LIMIT = 24  # "auto": Kronecker solve for diagonal and general noise up to this n


class NotCertifiable(ValueError):
    """No certificate exists (unstable or mean-square unstable); the message says why."""


@dataclass(frozen=True, slots=True, eq=False)
class NoiseOperator:
    """``Pi(P) = sum_j G_j^T P G_j`` in its cheapest exact form.

    Parameters
    ----------
    kind : {"none", "scalar", "diagonal", "general"}
    s : float
        ``sum_j g_j^2`` when every ``G_j = g_j I`` (``Pi(P) = s P``).
    W : ndarray, shape (n, n), optional
        ``sum_j diag(G_j) diag(G_j)^T`` for diagonal noise (``Pi(P) = W o P``).
    G : tuple of ndarray
        The matrices.
    """

    kind: str
    s: float
    W: np.ndarray | None
    G: tuple

    @staticmethod
    def of(G: object, n: int) -> NoiseOperator:
        """Normalise ``None``, a scalar g (``G = g I``), one matrix or a sequence of matrices."""
        if G is None:
            return NoiseOperator("none", 0.0, None, ())
        if isinstance(G, NoiseOperator):
            return G
        if np.isscalar(G):
            g = float(G)  # type: ignore[arg-type]
            return NoiseOperator("none", 0.0, None, ()) if g == 0 else NoiseOperator("scalar", g * g, None, (g * np.eye(n),))
        seq = [G] if isinstance(G, np.ndarray) and G.ndim == 2 else list(G)  # type: ignore[call-overload]
        arr = [np.asarray(m, float) for m in seq]
        arr = [m for m in arr if np.any(m)]
        for m in arr:
            if m.shape != (n, n):
                raise ValueError(f"noise matrix has shape {m.shape}; expected {(n, n)}")
        if not arr:
            return NoiseOperator("none", 0.0, None, ())
        diag = all(not np.any(g - np.diag(np.diag(g))) for g in arr)
        if diag and all(np.all(np.diag(g) == g[0, 0]) for g in arr):
            return NoiseOperator("scalar", float(sum(g[0, 0] ** 2 for g in arr)), None, tuple(arr))
        if diag:
            d = np.array([np.diag(g) for g in arr])
            return NoiseOperator("diagonal", 0.0, d.T @ d, tuple(arr))
        return NoiseOperator("general", 0.0, None, tuple(arr))

    def apply(self, P: np.ndarray) -> np.ndarray:
        """``Pi(P) = sum_j G_j^T P G_j``."""
        if self.kind == "none":
            return np.zeros_like(P)
        if self.kind == "scalar":
            return self.s * P
        if self.kind == "diagonal":
            assert self.W is not None
            return self.W * P
        out = np.zeros_like(P)
        for g in self.G:
            out += g.T @ P @ g
        return out

    def minus(self, s0: float) -> NoiseOperator:
        """The operator ``Pi(P) - s0 P`` for diagonal noise (the part left after folding ``s0``)."""
        assert self.kind == "diagonal" and self.W is not None
        return NoiseOperator("diagonal", 0.0, self.W - s0, self.G)


_NONE = NoiseOperator("none", 0.0, None, ())


# -- solving -------------------------------------------------------------------------------------
@dataclass(frozen=True, slots=True, eq=False)
class LyapunovSolution:
    """Solution of one generalised Lyapunov equation.

    Parameters
    ----------
    P : ndarray, shape (n, n)
    method : str
    iterations : int
        Fixed-point / GMRES iterations (0 for direct solves).
    residual : float
        Relative residual ``||R||_F / (sum of the Frobenius norms of the terms)``.
    converged : bool
    seconds : float
    notes : tuple of str
    """

    P: np.ndarray
    method: str
    iterations: int
    residual: float
    converged: bool
    seconds: float
    notes: tuple = ()


def _equation_terms(A, P, Q, noise: NoiseOperator, discrete: bool, param: float) -> tuple[np.ndarray, float]:
    """The residual matrix of the equation and the sum of the norms of its terms."""
    Pi = noise.apply(P)
    if discrete:
        AP = A.T @ P @ A
        R = (AP + Pi) / param - P + Q
        scale = (np.linalg.norm(AP) + np.linalg.norm(Pi)) / param + np.linalg.norm(P) + np.linalg.norm(Q)
    else:
        AP = A.T @ P
        R = AP + AP.T + param * P + Pi + Q
        scale = 2 * np.linalg.norm(AP) + abs(param) * np.linalg.norm(P) + np.linalg.norm(Pi) + np.linalg.norm(Q)
    return R, float(scale)


def generalised_residual(
    A: np.ndarray, P: np.ndarray, Q: np.ndarray, noise: NoiseOperator | None = None, *, discrete: bool, param: float | None = None
) -> float:
    """Relative residual of the generalised Lyapunov equation (see the module notes)."""
    A, P, Q = (np.asarray(x, float) for x in (A, P, Q))
    p = (1.0 if discrete else 0.0) if param is None else param
    R, scale = _equation_terms(A, P, Q, noise or _NONE, discrete, p)
    return float(np.linalg.norm(R) / max(scale, np.finfo(float).tiny))


def _vectorised(A, Q, noise: NoiseOperator, discrete: bool, param: float) -> np.ndarray:
    n = A.shape[0]
    I = np.eye(n)
    GG = sum((np.kron(g.T, g.T) for g in noise.G), np.zeros((n * n, n * n)))
    if discrete:
        op = (np.kron(A.T, A.T) + GG) / param - np.eye(n * n)
    else:
        op = np.kron(A.T, I) + np.kron(I, A.T) + param * np.eye(n * n) + GG
    P = np.linalg.solve(op, -Q.reshape(-1)).reshape(n, n)
    return 0.5 * (P + P.T)


@dataclass(frozen=True, slots=True, eq=False)
class _Folded:
    """The equation after folding the scalar part of the noise into the base solver."""

    base_param: float  # shift (continuous) or scaling (discrete) of the base equation
    qscale: float  # right-hand side factor
    wPi: float  # weight of the remaining noise term
    rest: NoiseOperator  # the noise left for the fixed point


def _fold(noise: NoiseOperator, discrete: bool, param: float) -> _Folded:
    """Fold ``G = g I`` exactly (and the mean of a diagonal W) into the base equation."""
    if noise.kind == "scalar":
        s_fold, rest = noise.s, _NONE
    elif noise.kind == "diagonal":
        assert noise.W is not None
        s_fold = float(np.mean(noise.W))
        rest = noise.minus(s_fold)
    else:
        s_fold, rest = 0.0, noise
    if not discrete:
        return _Folded(param + s_fold, 1.0, 1.0, rest)
    if param - s_fold <= 0:
        if noise.kind == "scalar":
            raise NotCertifiable(f"sum g_j^2 = {noise.s:.6g} >= r = {param:.6g}: not mean-square contractive")
        s_fold, rest = 0.0, noise
    # (A^T P A + s0 P + R(P)) / r - P = -Q  <=>  Stein(A / sqrt(r - s0)) with C = (Q r + R(P)) / (r - s0)
    base = param - s_fold
    return _Folded(base, param / base, 1.0 / base, rest)


def _base_solver(A: np.ndarray, method: str, discrete: bool, base_param: float, solver) -> Callable:
    """``C -> (X, info)`` solving the base (noise-folded) equation with right-hand side C."""
    n = A.shape[0]
    if method == "scipy":
        import scipy.linalg as sla  # the reference route (0.15-0.25 s to import)

        def base(C):
            if discrete:
                return sla.solve_discrete_lyapunov(A.T / math.sqrt(base_param), C), 0
            return sla.solve_continuous_lyapunov(A.T + 0.5 * base_param * np.eye(n), -C), 0

        return base
    solver = solver or SchurLyap(A)

    def schur_base(C):
        return solver.solve(C, discrete, base_param)

    return schur_base


def solve_generalised_lyapunov(
    A: np.ndarray,
    G: object = None,
    Q: np.ndarray | None = None,
    *,
    discrete: bool = False,
    shift: float | None = None,
    method: str = "auto",
    tol: float = 1e-13,
    maxiter: int = 300,
    _solver: SchurLyap | None = None,
) -> LyapunovSolution:
    """Solve the generalised Lyapunov / Stein equation of the module notes.

    Parameters
    ----------
    A : ndarray, shape (n, n)
    G : None, float, ndarray (n, n), sequence of ndarray or NoiseOperator
        Multiplicative noise; a float g means ``G = g I``.
    Q : ndarray, shape (n, n), optional
        Symmetric positive definite right-hand side (default I).
    discrete : bool
    shift : float, optional
        ``sigma >= 0`` (continuous, default 0) or ``r in (0, 1]`` (discrete, default 1).
    method : {"auto", "schur", "vectorised", "scipy"}
        ``"scipy"`` uses scipy.linalg.solve_{continuous,discrete}_lyapunov (a reference).
    tol : float
        Relative step tolerance of the fixed-point iteration.
    maxiter : int

    Returns
    -------
    LyapunovSolution

    Raises
    ------
    NotCertifiable
        Discrete time with ``sum g_j^2 >= r`` (no mean-square contraction).
    """
    t0 = time.perf_counter()
    A = np.asarray(A, float)
    n = A.shape[0]
    Q = np.eye(n) if Q is None else 0.5 * (np.asarray(Q, float) + np.asarray(Q, float).T)
    noise = NoiseOperator.of(G, n)
    param = (1.0 if discrete else 0.0) if shift is None else float(shift)
    if discrete and not 0 < param <= 1:
        raise ValueError(f"discrete shift r must be in (0, 1]; got {param!r}")
    if method == "auto":
        method = "vectorised" if (noise.kind in ("diagonal", "general") and n <= _VEC_LIMIT) else "schur"
    if method == "vectorised":
        P = _vectorised(A, Q, noise, discrete, param)
        res = generalised_residual(A, P, Q, noise, discrete=discrete, param=param)
        return LyapunovSolution(P, "vectorised", 0, res, True, time.perf_counter() - t0)
    fold = _fold(noise, discrete, param)
    base = _base_solver(A, method, discrete, fold.base_param, _solver)
    P, info = base(Q * fold.qscale)
    notes = ["trsyl perturbed nearly common eigenvalues (info = 1)"] if info == 1 else []
    its, converged = 0, True
    if fold.rest.kind != "none":
        P, its, converged, how = _fixed_point(base, Q * fold.qscale, fold.rest, fold.wPi, P, tol, maxiter)
        method = f"{method}+{how}"
        if not converged:
            notes.append(f"{how} did not converge in {its} iterations (mean-square instability likely)")
    P, res = _refine(A, P, Q, noise, discrete, param, base, fold, tol, maxiter, converged)
    return LyapunovSolution(P, method, its, res, converged, time.perf_counter() - t0, tuple(notes))


def _refine(A, P, Q, noise, discrete, param, base, fold: _Folded, tol, maxiter, converged) -> tuple[np.ndarray, float]:
    """Residual correction: solve the same equation for the residual and add (while it helps)."""
    res = generalised_residual(A, P, Q, noise, discrete=discrete, param=param)
    for _ in range(2):
        if res <= 1e-13 or not converged or not np.all(np.isfinite(P)):
            break
        R, _ = _equation_terms(A, P, Q, noise, discrete, param)
        Rb = 0.5 * (R + R.T) * fold.qscale
        D, _ = base(Rb)
        if fold.rest.kind != "none":
            D, _, _, _ = _fixed_point(base, Rb, fold.rest, fold.wPi, D, max(tol, 1e-10), maxiter)
        Pn = P + D
        rn = generalised_residual(A, Pn, Q, noise, discrete=discrete, param=param)
        if rn >= res:
            break
        P, res = Pn, rn
    return P, res


class _Applies(Protocol):
    def apply(self, P: np.ndarray) -> np.ndarray: ...


def _fixed_point(base: Callable, Qb: np.ndarray, noise: _Applies, wPi: float, P0: np.ndarray, tol: float, maxiter: int):
    """``P <- base(Qb + wPi Pi(P))``; GMRES on the same operator when the contraction is slow."""
    P, prev, ratio = P0, None, 0.0
    k = 0
    for k in range(1, maxiter + 1):
        Pn, _ = base(Qb + wPi * noise.apply(P))
        step, size = float(np.linalg.norm(Pn - P)), float(np.linalg.norm(Pn))
        if not np.isfinite(size):
            return Pn, k, False, "fixed-point"
        if prev is not None and prev > 0:
            ratio = step / prev
        P, prev = Pn, step
        if step <= tol * size:
            return P, k, True, "fixed-point"
        if k >= 8 and ratio > 0.7:
            break  # slow (or divergent): hand over to GMRES
    return _gmres(base, Qb, noise, wPi, P, k)


def _gmres(base: Callable, Qb: np.ndarray, noise: _Applies, wPi: float, P: np.ndarray, k: int):
    """GMRES on ``(I - T) P = base(Qb)``, ``T(X) = base(wPi Pi(X))``."""
    from scipy.sparse.linalg import LinearOperator, gmres

    n = P.shape[0]
    rhs = base(Qb)[0].reshape(-1)

    def mv(v):
        X = v.reshape(n, n)
        return (X - base(wPi * noise.apply(X))[0]).reshape(-1)

    op = LinearOperator((n * n, n * n), matvec=mv, dtype=float)
    count = [0]

    def cb(_):
        count[0] += 1

    sol, info = gmres(op, rhs, x0=P.reshape(-1), rtol=1e-13, atol=0.0, restart=40, maxiter=20, callback=cb, callback_type="pr_norm")
    Pg = sol.reshape(n, n)
    return 0.5 * (Pg + Pg.T), k + count[0], info == 0, "gmres"


def mean_square_stable(A: np.ndarray, G: object = None, *, discrete: bool = False) -> tuple[bool, LyapunovSolution | None]:
    """Whether ``A`` with noise ``G`` is (mean-square) stable: the solution of ``L(P) = -I`` is positive definite."""
    A = np.asarray(A, float)
    if not stability_report(A, discrete).stable:
        return False, None
    try:
        sol = solve_generalised_lyapunov(A, G, discrete=discrete)
    except NotCertifiable:
        return False, None
    if not np.all(np.isfinite(sol.P)):
        return False, sol
    return bool(np.linalg.eigvalsh(sol.P)[0] > 0 and sol.converged), sol


def rate_scan(
    A: np.ndarray, G: object = None, *, discrete: bool = False, tau: float = 1.0, points: int = 12, cond_max: float = 1e8
) -> list[tuple[float, float, float, np.ndarray]]:
    """Candidate certificates along the shifted family, one Schur factorisation for all.

    Continuous: ``sigma`` from 0 to just below the stability limit ``-2 max Re lambda``;
    discrete: ``r`` from 1 down to just above ``rho(A)^2``. Larger shifts give larger rates and
    worse-conditioned P; callers choose by their own objective. Entries whose P is not
    positive definite or has condition number above ``cond_max`` are dropped.

    Returns
    -------
    list of (rate estimate, cond(P), shift, P)
        The rate is the closed form of the module notes (verify before use).
    """
    A = np.asarray(A, float)
    n = A.shape[0]
    noise = NoiseOperator.of(G, n)
    rep = stability_report(A, discrete, tau=tau)
    if not rep.stable:
        raise NotCertifiable(rep.message)
    solver = SchurLyap(A)
    t = np.concatenate([np.linspace(0.0, 0.9, max(points - 2, 2)), [0.95, 0.99]])
    if discrete:
        lo = (1 - rep.margin) ** 2
        if noise.kind == "scalar":
            lo = max(lo, noise.s)
        params = np.exp(t * math.log(max(lo, 1e-300)))  # r from 1 towards lo, log-spaced
    else:
        params = 2 * rep.margin * t  # sigma from 0 towards the stability limit
    out = []
    for p in params:
        try:
            with np.errstate(over="ignore", invalid="ignore"):  # near the limit P overflows: dropped below
                sol = solve_generalised_lyapunov(A, noise, discrete=discrete, shift=float(p), _solver=solver)
        except NotCertifiable:
            continue
        if not np.all(np.isfinite(sol.P)):
            continue
        ev = np.linalg.eigvalsh(sol.P)
        if ev[0] <= 0 or ev[-1] / ev[0] > cond_max:
            continue
        # Q = I: lambda_min(Q, P) = 1 / lambda_max(P)
        if discrete:
            lam = float(p) * (1 - 1 / ev[-1])
            rate = -math.log(lam) / tau if lam > 0 else math.inf
        else:
            rate = float(p) + 1 / ev[-1]
        out.append((rate, float(ev[-1] / ev[0]), float(p), sol.P))
    return out


def lyapunov_weight(Ads: Sequence[np.ndarray], adjoint: Callable[[np.ndarray], np.ndarray] | None = None) -> np.ndarray | None:
    """Solve ``mean_l Ad_l^T P Ad_l + Q(P) - P = -I`` (the mean-square Lyapunov weight), or None.

    ``adjoint(P)`` is the noise term ``Q(P)`` (None for additive or no noise). One distinct
    ``Ad``: a Stein equation on the Schur solver (fixed point for the noise term), O(n^3);
    several: the averaged operator by fixed point on the Stein solver of the mean ``Ad``.
    """
    uniq = list({np.asarray(A).tobytes(): np.asarray(A, float) for A in Ads}.values())
    n = uniq[0].shape[0]
    Am = np.mean(np.array(uniq), axis=0)
    if not stability_report(Am, True).stable:
        return None
    solver = SchurLyap(Am)

    def base(C):
        return solver.solve(C, True, 1.0)

    def extra(P):
        out = sum((A.T @ P @ A for A in uniq), np.zeros_like(P)) / len(uniq) - Am.T @ P @ Am
        return out + (adjoint(P) if adjoint is not None else 0.0)

    P, _ = base(np.eye(n))
    if len(uniq) > 1 or adjoint is not None:
        P, _, ok, _ = _fixed_point(base, np.eye(n), _Callable(extra), 1.0, P, 1e-13, 300)
        if not ok:
            return None
    P = 0.5 * (P + P.T)
    return P if np.all(np.isfinite(P)) and np.linalg.eigvalsh(P)[0] > 0 else None


@dataclass(frozen=True, slots=True, eq=False)
class _Callable:
    """A noise operator given by a callable (``apply`` only)."""

    fn: Callable[[np.ndarray], np.ndarray]

    @property
    def kind(self) -> str:
        return "general"

    def apply(self, P: np.ndarray) -> np.ndarray:
        return self.fn(P)
