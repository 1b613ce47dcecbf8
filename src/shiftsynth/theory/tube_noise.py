"""The noise part of the exact tube: proven bounds on ``sup_k Var(x_k)_r`` and ``sup_k (E||z_k||_inf^2)^(1/2)``.

``z_k = sum_(i<k) Ad^i w_(k-1-i)`` is the accumulated noise of the error recursion
(:mod:`shiftsynth.theory.tube`). The proofs are in docs/theory.md, section 4c.

* **Additive** (covariance ``Qd`` per period): ``Cov z_k = S_k = sum_(i<k) Ad^i Qd Ad^iT`` increases to
  ``Sigma_inf``; Smith doubling ``S_2m = S_m + A_m S_m A_m^T`` with the rigorous truncation
  ``diag(Sigma_inf) <= diag(S_m) + ||row_r A_m||_2^2 lambda_max(Sigma_inf)``,
  ``lambda_max(Sigma_inf) <= ||S_m||_inf / (1 - ||A_m||_1 ||A_m||_inf)``. Then
  ``E||z||_inf^2 <= min(tr, Gaussian maximum bound)`` (:mod:`shiftsynth.theory.gaussmax`).
* **Multiplicative, G_j = g_j I**: exact series over the mean set (no iteration): discrete
  ``Var(x_k)_r <= g^2 sum_j Y_jr (1 - g^2)^-(j+1)``; continuous
  ``C_(k+1) = e^(g^2 tau) Ad C_k Ad^T + J_k`` with the within-period term of
  :func:`shiftsynth.dynamics.noise.phi_moments`.
* **Multiplicative, diagonal or general G_j**: a monotone per-coordinate iteration whose
  post-fixed point is **verified** (``Phi(v) <= v^2``); where none is found: "no tube bound".

The mean set ``M = union_(t>=0) (Reach_(N+t) + Ad^t e0)`` contains every mean ``E x_j``; its support
function in the directions ``s (row r of Ad^j)`` has the shift structure of the mean tube
(:func:`_shift_support`), exact up to a proven tail.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from shiftsynth.dynamics.dense import expm
from shiftsynth.theory.gaussmax import gaussian_max_sq

if TYPE_CHECKING:
    from shiftsynth.theory.tube import Tube

__all__ = [
    "Additive",
    "Multiplicative",
    "apply_G",
    "dir_support",
    "kron_noise_maps",
    "noise_name",
    "noise_part",
    "norm_inf",
    "reach",
    "rows_times",
    "series_period",
    "shift_support",
    "smith",
    "smith_partial",
]


def _n1(M: np.ndarray) -> float:
    return float(np.abs(M).sum(axis=0).max()) if M.size else 0.0


def norm_inf(M: np.ndarray) -> float:
    """Induced infinity norm (largest absolute row sum)."""
    return float(np.abs(M).sum(axis=1).max()) if M.size else 0.0


def rows_times(A: np.ndarray, Y: np.ndarray) -> np.ndarray:
    """Rows of ``Y`` (m, n) mapped by ``A`` (few rows go through matrix-vector products: OpenBLAS is slow on thin products)."""
    if Y.shape[0] <= 6:
        out = np.empty_like(Y)
        for j in range(Y.shape[0]):
            out[j] = A @ Y[j]
        return out
    return Y @ A.T


@dataclass(frozen=True, eq=False)
class Additive:
    """Additive noise with one-period covariance ``Qd`` (n, n): ``x+ = Ad x + b + w``, ``Cov w = Qd``.

    ``gaussian`` (sampled Brownian motion, Gaussian increments) enables the Gaussian maximum bounds;
    ``open_loop`` (the inputs do not depend on the noise) enables the joint mean-and-noise bound.
    """

    Qd: np.ndarray
    gaussian: bool = True
    open_loop: bool = True

    def __post_init__(self) -> None:
        Q = np.array(self.Qd, dtype=float)
        if Q.ndim != 2 or Q.shape[0] != Q.shape[1]:
            raise ValueError(f"Qd must be square; got shape {Q.shape}")
        Q = 0.5 * (Q + Q.T)
        Q.flags.writeable = False
        object.__setattr__(self, "Qd", Q)


@dataclass(frozen=True, eq=False)
class Multiplicative:
    """Multiplicative noise ``sum_j G_j x dW_j`` (continuous) or ``sum_j G_j x w_j`` (discrete).

    Parameters
    ----------
    coef : ndarray
        ``(J,)`` for ``kind = "scalar"`` (``G_j = g_j I``), ``(J, n)`` for ``"diagonal"``, ``(J, n, n)`` for ``"general"``.
    kind : {"scalar", "diagonal", "general"}
    time : {"discrete", "continuous"}
        Continuous: ``dx = (A x + bc(u)) dt + sum_j G_j x dW_j`` sampled at ``tau``; then ``A`` (n, n),
        ``bc`` (L, n) and ``tau`` are required and must be the data of the tube's ``Ad, b``.
    """

    coef: np.ndarray
    kind: str
    time: str = "discrete"
    A: np.ndarray | None = None
    bc: np.ndarray | None = None
    tau: float | None = None

    def __post_init__(self) -> None:
        if self.kind not in ("scalar", "diagonal", "general") or self.time not in ("discrete", "continuous"):
            raise ValueError(f"unknown noise kind {self.kind!r} or time {self.time!r}")
        c = np.array(self.coef, dtype=float)
        want = {"scalar": 1, "diagonal": 2, "general": 3}[self.kind]
        if c.ndim != want:
            raise ValueError(f"coef for kind {self.kind!r} must have {want} dimensions; got {c.shape}")
        c.flags.writeable = False
        object.__setattr__(self, "coef", c)
        if self.time == "continuous":
            if self.A is None or self.bc is None or self.tau is None:
                raise ValueError("continuous-time multiplicative noise needs A, bc and tau")
            object.__setattr__(self, "A", np.array(self.A, float))
            object.__setattr__(self, "bc", np.atleast_2d(np.array(self.bc, float)))
            object.__setattr__(self, "tau", float(self.tau))

    @classmethod
    def scalar(cls, g: Any, **kw: Any) -> Multiplicative:
        """``G_j = g_j I``."""
        return cls(np.atleast_1d(np.asarray(g, float)), "scalar", **kw)

    @classmethod
    def diagonal(cls, gdiag: Any, **kw: Any) -> Multiplicative:
        """``G_j = diag(gdiag[j])``."""
        g = np.asarray(gdiag, float)
        return cls(g[None, :] if g.ndim == 1 else g, "diagonal", **kw)

    @classmethod
    def general(cls, G: Any, *, detect: bool = True, **kw: Any) -> Multiplicative:
        """Any ``G_j``; with ``detect`` the scalar and diagonal structures are used."""
        G = np.asarray(G, float)
        G = G[None] if G.ndim == 2 else G
        if detect:
            diag = np.einsum("jii->ji", G)
            if not np.any(G - np.einsum("ji,ik->jik", diag, np.eye(G.shape[1]))):
                if np.all(diag == diag[:, :1]):
                    return cls.scalar(diag[:, 0], **kw)
                return cls.diagonal(diag, **kw)
        return cls(G, "general", **kw)

    @property
    def g2(self) -> float:
        """``sum_j g_j^2`` (scalar kind)."""
        return float(np.sum(self.coef**2))

    def matrices(self, n: int) -> np.ndarray:
        """The ``G_j`` as an array (J, n, n)."""
        if self.kind == "scalar":
            return self.coef[:, None, None] * np.eye(n)[None]
        if self.kind == "diagonal":
            return np.einsum("ji,ik->jik", self.coef, np.eye(n))
        return np.array(self.coef)


def noise_name(noise: object) -> str:
    """``"none"``, ``"additive"`` or ``"multiplicative-<kind>-<time>"``."""
    if noise is None:
        return "none"
    if isinstance(noise, Additive):
        return "additive"
    assert isinstance(noise, Multiplicative)
    return f"multiplicative-{noise.kind}-{noise.time}"


def _none(n: int, reason: str) -> dict:
    return {"noise_part": math.inf, "var": np.full(n, np.inf), "reason": reason}


def noise_part(tube: Tube, e0_rows: np.ndarray | None) -> dict:
    """Dispatch on the noise model; returns ``noise_part``, ``var`` (per-coordinate variance bounds), details."""
    noise = tube.noise
    if noise is None:
        return {"noise_part": 0.0, "var": np.zeros(tube.n)}
    if isinstance(noise, Additive):
        return _additive(tube)
    if not isinstance(noise, Multiplicative):
        raise TypeError(f"unknown noise model {type(noise).__name__}")
    if noise.time == "continuous":
        _check_continuous(tube, noise)
    if noise.kind == "scalar":
        from shiftsynth.theory.tube_scalar import scalar_noise

        return scalar_noise(tube, e0_rows)
    from shiftsynth.theory.tube_scalar import iterated_noise

    return iterated_noise(tube, e0_rows)


def _check_continuous(tube: Tube, noise: Multiplicative) -> None:
    """The continuous-time data must be the sampled ``Ad, b`` of the tube."""
    from shiftsynth.dynamics.linear import affine_flow

    assert noise.A is not None and noise.bc is not None and noise.tau is not None
    if noise.A.shape != (tube.n, tube.n) or noise.bc.shape != (tube.L, tube.n):
        raise ValueError("continuous-time noise: A must be (n, n) and bc (L, n)")
    Ad2 = expm(noise.A * noise.tau)
    bd2 = np.array([affine_flow(noise.A, noise.bc[u], noise.tau)[1] for u in range(tube.L)])
    if norm_inf(Ad2 - tube.Ad) > 1e-8 * max(1.0, norm_inf(tube.Ad)) or np.abs(bd2 - tube.b).max() > 1e-8 * max(1.0, np.abs(tube.b).max()):
        raise ValueError("Ad, b are not the sampled A, bc of the continuous-time noise model")


# -- Smith doubling ------------------------------------------------------------------------------
def smith(tube: Tube, Q: np.ndarray, scale: float = 1.0, keep: bool = False) -> tuple[np.ndarray, list | None, int, float]:
    """Upper bound on ``diag X``, ``X = sum_(i>=0) scale^i Ad^i Q Ad^iT`` (Q PSD), with a rigorous truncation.

    Doubling ``S_2m = S_m + A_m S_m A_m^T``, ``A_m = scale^(m/2) Ad^m``. Since ``X = S_m + A_m X A_m^T``,
    ``diag(X)_r <= diag(S_m)_r + ||row_r A_m||_2^2 lambda_max(X)`` and
    ``lambda_max(X) <= ||S_m||_inf / (1 - ||A_m||_1 ||A_m||_inf)``.

    Returns
    -------
    (diag bound, the kept S_(2^j) or None, m, bound on lambda_max(X))
    """
    S = np.array(Q, float)
    kept = [S.copy()] if keep else None
    j = 0
    while True:
        Am = tube.pow2(j) * (scale ** ((1 << j) / 2.0))
        a2 = _n1(Am) * norm_inf(Am)
        dS = np.diag(S).copy()
        if a2 < 1:
            lam = norm_inf(S) / (1 - a2)
            corr = np.sum(Am * Am, axis=1) * lam
            if corr.max() <= tube.tol * max(dS.max(), 1e-300) or j > 60:
                return dS + corr, kept, 1 << j, lam
        if j > 60:
            return np.full(tube.n, np.inf), kept, 1 << j, math.inf
        T = Am @ S
        S = S + T @ Am.T
        S = 0.5 * (S + S.T)
        j += 1
        if kept is not None:
            kept.append(S.copy())


def smith_partial(tube: Tube, kept: list, k: int, scale: float = 1.0) -> np.ndarray:
    """``S_k = sum_(i<k) scale^i Ad^i Q Ad^iT`` from the kept ``S_(2^j)`` (binary composition, low bits first)."""
    acc = None
    j, kk = 0, k
    while kk:
        if kk & 1:
            while len(kept) <= j:
                jj = len(kept) - 1
                Am = tube.pow2(jj) * (scale ** ((1 << jj) / 2.0))
                Sn = kept[-1] + Am @ kept[-1] @ Am.T
                kept.append(0.5 * (Sn + Sn.T))
            if acc is None:
                acc = kept[j].copy()
            else:
                Am = tube.pow2(j) * (scale ** ((1 << j) / 2.0))
                acc = kept[j] + Am @ acc @ Am.T
        kk >>= 1
        j += 1
    return np.zeros((tube.n, tube.n)) if acc is None else acc


def _additive(tube: Tube) -> dict:
    noise = tube.noise
    assert isinstance(noise, Additive)
    Q = noise.Qd
    if Q.shape != (tube.n, tube.n):
        raise ValueError(f"Qd must be ({tube.n}, {tube.n}); got {Q.shape}")
    w = np.linalg.eigvalsh(Q)
    if w[0] < -1e-12 * max(1.0, abs(w[-1])):
        raise ValueError("Qd is not positive semidefinite")
    sig2, kept, m, _ = smith(tube, Q, keep=True)
    trace = float(sig2.sum())
    res = {"var": sig2, "trace_bound": math.sqrt(trace), "smith_terms": m, "kept": kept}
    if noise.gaussian:
        g = math.sqrt(gaussian_max_sq(sig2))
        res["gauss_bound"] = g
        res["noise_part"] = min(g, math.sqrt(trace))
    else:
        res["noise_part"] = math.sqrt(trace)
    return res


# -- the mean set (multiplicative noise) --------------------------------------------------------------
def reach(tube: Tube, e0_rows: np.ndarray | None, T_max: int, store_B: bool = False) -> dict:
    """Sequences for the support function of the mean set ``M = union_(t>=0) (Reach_(N+t) + Ad^t e0)``.

    Returns ``X`` (T+1, n) with ``X[T] = Ad^T x_s``, ``Pc`` (T+2, n, 2) cumulative sums of
    ``max_v s (Ad^l b(v))_r``, ``Es`` (max over the e0 rows of ``s (Ad^t e0)_r``) and the tail for T > T_max.
    """
    n, N, P, thP = tube.n, tube.N, tube.P, tube.theta_P
    X = np.empty((T_max + 1, n))
    Pc = np.zeros((T_max + 2, n, 2))
    Bmax = np.empty(T_max + 1)
    Bs = np.empty((T_max + 1, tube.L, n)) if store_B else None
    x, B = tube.x_s.copy(), tube.b.copy()
    for T in range(T_max + 1):
        X[T] = x
        if Bs is not None:
            Bs[T] = B
        Pc[T + 1, :, 0] = Pc[T, :, 0] + B.max(axis=0)
        Pc[T + 1, :, 1] = Pc[T, :, 1] - B.min(axis=0)
        Bmax[T] = np.abs(B).max()
        x = tube.Ad @ x
        B = rows_times(tube.Ad, B)
    nE = T_max + 1 - N
    Es, Enorm, ebox = np.zeros((nE, n, 2)), np.zeros(nE), np.zeros((nE, n))
    if e0_rows is not None:
        Y = np.atleast_2d(np.asarray(e0_rows, float))
        for t in range(nE):
            Es[t, :, 0], Es[t, :, 1] = Y.max(axis=0), (-Y).max(axis=0)
            ebox[t], Enorm[t] = np.abs(Y).max(axis=0), np.abs(Y).max()
            Y = rows_times(tube.Ad, Y)
    tailB = thP / (1 - thP) * float(Bmax[T_max - P : T_max].sum()) if T_max >= P else math.inf
    tailX = thP * float(np.abs(X).max(axis=1)[max(0, T_max - P + 1) :].max())
    tailE = thP * float(Enorm[max(0, nE - P) :].max()) if nE > 0 else 0.0
    return {"X": X, "Pc": Pc, "Es": Es, "ebox": ebox, "B": Bs, "tail": tailB + tailX + tailE, "T_max": T_max}


def shift_support(tube: Tube, R: dict, jmax: int) -> np.ndarray:
    """``h[j, r, s] = sup_(mu in M) s (Ad^j mu)_r`` for j = 0..jmax (exact up to the proven tail).

    ``h_j(r,s) = sup_(T >= N+j) Q_T(r,s) - Pb_j(r,s)`` with ``Q_T = s (Ad^T x_s)_r + Pb_T(r,s) + s (Ad^(T-N) e0)_r``
    (every letter occurs once): a suffix maximum over T.
    """
    X, Pc, Es, T_max, N = R["X"], R["Pc"], R["Es"], R["T_max"], tube.N
    if N + jmax > T_max:
        raise ValueError("T_max too small for the requested support range")
    T = np.arange(N, T_max + 1)
    Q = np.stack([X[T], -X[T]], axis=2) + Pc[T] + Es[T - N]
    S = np.maximum.accumulate(Q[::-1], axis=0)[::-1]  # suffix max over T' >= T
    S = np.maximum(S, (Pc[T_max] + R["tail"])[None])
    j = np.arange(jmax + 1)
    return S[j] - Pc[j]


def dir_support(tube: Tube, R: dict, D: np.ndarray, single_e0: np.ndarray | None) -> np.ndarray:
    """``sup_(mu in M) D mu`` for arbitrary directions D (m, n) (needs ``store_B``)."""
    X, B, T_max, N = R["X"], R["B"], R["T_max"], tube.N
    out = np.empty(D.shape[0])
    absD1 = np.abs(D).sum(axis=1)
    T = np.arange(N, T_max + 1)
    for c in range(0, D.shape[0], 2048):
        Dc = D[c : c + 2048]
        DB = np.einsum("mn,tln->mtl", Dc, B).max(axis=2)
        Pd = np.concatenate([np.zeros((Dc.shape[0], 1)), np.cumsum(DB, axis=1)], axis=1)
        DE = Dc @ single_e0.T if single_e0 is not None else np.abs(Dc) @ R["ebox"].T
        Q = (Dc @ X.T)[:, T] + Pd[:, T] + DE[:, T - N]
        out[c : c + 2048] = np.maximum(Q.max(axis=1), Pd[:, T_max] + absD1[c : c + 2048] * R["tail"])
    return out


def series_period(tube: Tube, wfac: float) -> tuple[int, float, float] | None:
    """Smallest ``2^j >= P`` with ``rho = wfac^(2^j) theta_(2^j)^2 <= 1/2`` (or None)."""
    j = len(tube._pow) - 1
    while j < 45:
        p = 1 << j
        th = tube.pow2_norm(j)
        logrho = p * math.log(wfac) + 2 * math.log(max(th, 1e-300))
        if logrho <= math.log(0.5):
            return p, th, math.exp(logrho)
        if th == 0:
            return p, th, 0.0
        j += 1
        if p * tube.n * tube.n > 2e9:
            return None
    return None


def apply_G(noise: Multiplicative, S: np.ndarray) -> np.ndarray:
    """``sum_j G_j S G_j^T`` (O(n^2) for scalar and diagonal ``G_j``)."""
    if noise.kind == "scalar":
        return noise.g2 * S
    if noise.kind == "diagonal":
        H = noise.coef.T @ noise.coef  # sum_j g_j g_j^T
        return H * S
    out = np.zeros_like(S)
    for G in noise.coef:
        out += G @ S @ G.T
    return out


def kron_noise_maps(A: np.ndarray, bc: np.ndarray, Gs: np.ndarray, tau: float) -> tuple[np.ndarray, list, list]:
    """``vec E[w w^T | x] = K vec(x x^T) + F_u x + f_u`` for ``dx = (A x + bc_u) dt + sum_j G_j x dW_j`` (O(n^6), small n)."""
    from shiftsynth.core.spec import Diffusion
    from shiftsynth.dynamics.linear import moment_generator

    n = A.shape[0]
    n2 = n * n
    d = Diffusion("multiplicative", G=np.asarray(Gs, float))
    K, Fs, fs = None, [], []
    for u in range(bc.shape[0]):
        E = expm(moment_generator(A, bc[u], d) * tau)
        if K is None:
            K = E[:n2, n2 : 2 * n2].copy()
        Fs.append(E[:n2, 2 * n2 : 2 * n2 + n].copy())
        fs.append(E[:n2, 2 * n2 + n].copy())
    assert K is not None
    return K, Fs, fs
