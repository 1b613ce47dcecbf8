"""The tube from a concrete initial state x0: a certified precision for every abstract initial state.

For the pair ``(x0, x_q0)`` with window ``x_q0 = (u_1..u_N)`` the error starts at ``e_0 = x0 - Hbar(x_q0)``. The
first N letters that leave the window are ``u_1..u_N`` (fixed); the common inputs cancel, so

    m_k = Ad^k x0 - Ad^N x_s - sum_(i=k+1..N) Ad^(N+k-i) b(u_i)      (k < N)
    m_N = Ad^N (x0 - x_s)                                              (whatever the window)

and from step N on the leaving letters are the applied inputs (free). Hence the exact mean part is
``max(max_(k<N) ||m_k||, free tube started at m_N)``. ``m_k`` depends on the window only through its last
``N - k`` letters: the norms are computed once per suffix (``L^(N-k)`` of them) from sums of the vectors
``Ad^p b(v)``, chunk by chunk, and looked up per window by index arithmetic. The free part is one mean pass
(:class:`shiftsynth.theory.tube.Tube`). Cost: O(L^N N + L^N n + K n^2 L); no power of Ad per window.

The noise part does not depend on the window (additive noise; for multiplicative noise the mean set
``{Ad^t x0 + Reach_t(0)}`` is the same for every window, so one window's ``e_0`` gives a valid bound for all).
The certified precision of a window is the smaller of

* ``max(max_(k<N) ||m_k|| + nu + fp_k, J)``, ``nu`` the noise part and ``J`` the bound of the free part
  (joint Gaussian bound where it applies), and
* ``eps_0 + c1 ||e_0||`` (Minkowski against the tube from ``e_0 = 0`` with the same letters, ``c1 >= sup_k ||Ad^k||``),

so that it never exceeds the relation's own precision when x0 is exactly an output.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from shiftsynth.core.spec import Inputs, System
from shiftsynth.theory.gaussmax import gaussian_max_sq
from shiftsynth.theory.tube import Tube, gamma
from shiftsynth.theory.tube_noise import Additive

__all__ = ["InitialRows", "initial_rows", "initial_windows", "shared_windows"]

_U = np.finfo(float).eps / 2


@dataclass(frozen=True)
class InitialRows:
    """Per-row result of :func:`initial_rows` (arrays of shape (M,))."""

    epsilon: np.ndarray  # certified bound per row (mean_upper + noise_part + fp)
    mean_sup: np.ndarray  # exact sup over k <= K of ||m_k||_inf per row
    mean_upper: np.ndarray  # mean_sup plus the proven tail
    noise_part: float
    prune_upper: np.ndarray  # eps(e0 = 0) + c1 ||e0||_inf (+ noise): a cheap sound upper bound
    prune_lower: np.ndarray  # ||e0||_inf: a lower bound of the true worst case (k = 0)
    reason: str = ""


def _windowed_start(tube: Tube, E0: np.ndarray, windows: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Run the first N (fixed) steps of each row: ``(max_(k<N) ||m_k||, m_N, normwise rounding bound)``."""
    M = E0.shape[0]
    Wn = np.asarray(windows, int)
    if Wn.shape != (M, tube.N):
        raise ValueError(f"windows must have shape ({M}, {tube.N}); got {Wn.shape}")
    m, pre, werr = E0.copy(), np.zeros(M), np.zeros(M)
    derr = float(np.max(tube._d_err))
    for j in range(tube.N):
        pre = np.maximum(pre, np.abs(m).max(axis=1))
        mn = m @ tube.Ad.T + tube.d[Wn[:, j]]
        werr += gamma(tube.n) * tube._normAd * np.abs(m).max(axis=1) + derr + 2 * _U * np.abs(mn).max(axis=1)
        m = mn
    return pre, m, werr


def initial_rows(tube: Tube, E0: np.ndarray, windows: np.ndarray | None = None) -> InitialRows:
    """The tube from ``e_0`` for many rows at once (K products of an (M, n) block with ``Ad^T``).

    Without ``windows`` the first N leaving letters are free (a bound for every abstract state whose output
    gives this ``e_0``); with ``windows`` (M, N) (the letters of ``x_q0``, oldest first) they are fixed: the
    exact tube for the pair ``(x0, x_q0)``.
    """
    E0 = np.atleast_2d(np.asarray(E0, float))
    M = E0.shape[0]
    base = tube._base
    K, Parr = base["K"], base["P"]
    pre, start, werr = (np.zeros(M), E0, np.zeros(M)) if windows is None else _windowed_start(tube, E0, windows)
    Y, val, enorm = start.copy(), np.full(M, -np.inf), []
    for k in range(K + 1):
        Pk = Parr[k]
        val = np.maximum(val, np.maximum((Y + Pk[None, :, 0]).max(axis=1), (-Y + Pk[None, :, 1]).max(axis=1)))
        enorm.append(np.abs(Y).max(axis=1))
        if k < K:
            Y = Y @ tube.Ad.T
    en = np.array(enorm)  # (K+1, M)
    etail = np.full(M, np.inf)
    if K >= tube.P:
        etail = tube.theta_P * en[K - tube.P + 1 : K + 1].max(axis=0)
    if K > 0 and base["theta_K"] < 1:
        etail = np.minimum(etail, base["theta_K"] * en[1 : K + 1].max(axis=0))
    mean_sup = np.maximum(val, pre)
    mean_upper = np.maximum(mean_sup, float(base["PK"].max()) + base["T_K"] + etail)
    # rounding of the row products Ad^k e0 (normwise, as in Tube._step_err) and of the final additions;
    # an error E in some m_j (j <= N) reaches every later m_k as Ad^(k-j) E: norm <= c1 ||E||
    fp_rows = tube.c1 * gamma(tube.n) * tube._normAd * en.sum(axis=0) * (1 + 1e-6) + 4 * _U * (en.max(axis=0) + float(np.abs(Parr).max()))
    mean_upper = mean_upper + fp_rows + tube.c1 * werr * (1 + 1e-6)
    nres = tube.noise_bound(E0 if np.any(E0) else None)
    npart = nres["noise_part"]
    rho = np.abs(E0).max(axis=1)
    return InitialRows(
        epsilon=mean_upper + npart + base["fp"],
        mean_sup=mean_sup,
        mean_upper=mean_upper,
        noise_part=float(npart),
        prune_upper=base["mean_upper"] + tube.c1 * rho + npart + base["fp"],
        prune_lower=rho,
        reason=nres.get("reason", ""),
    )


# -- every window at once ------------------------------------------------------------------------------
def _powers_of_b(tube: Tube, count: int) -> tuple[np.ndarray, np.ndarray]:
    """``V[p, v] = Ad^p b(v)`` for p < count and a coordinatewise rounding bound per p."""
    V = np.empty((count, tube.L, tube.n))
    err = np.empty((count, tube.n))
    Y, E, acc = tube.b.copy(), np.zeros(tube.n), 0.0
    for p in range(count):
        V[p], err[p] = Y, E
        Y, E, acc = tube._step_err(Y, E, acc)
    return V, err


def _suffix_norms(tube: Tube, V: np.ndarray, c: np.ndarray, k: int, max_rows: int = 1 << 15) -> np.ndarray:
    """``||c - sum_(i=k+1..N) V[N+k-i, u_i]||_inf`` for every suffix ``(u_(k+1)..u_N)`` (index order, u_N least significant)."""
    L, N, n = tube.L, tube.N, tube.n
    m = N - k  # suffix length
    lo = 0  # number of trailing digits in one block table
    while lo < m and L ** (lo + 1) <= max_rows:
        lo += 1
    B = np.zeros((1, n))
    for i in range(N - lo + 1, N + 1):  # trailing digits u_(N-lo+1)..u_N, most significant first
        B = (B[:, None, :] + V[N + k - i][None, :, :]).reshape(-1, n)
    heads = np.zeros((1, n))
    for i in range(k + 1, N - lo + 1):  # leading digits
        heads = (heads[:, None, :] + V[N + k - i][None, :, :]).reshape(-1, n)
    out = np.empty(L**m)
    block = L**lo
    step = max(1, (1 << 22) // (block * n))  # groups of blocks: about 2^22 / n states per numpy call
    for g in range(0, heads.shape[0], step):
        out[g * block : (g + step) * block] = _abs_max_rows(c, heads[g : g + step], B).ravel()
    return out


class InitialWindows:
    """The certified precision from ``x0`` for every abstract initial state, chunk by chunk (see the module notes).

    The window index ``y = sum_i u_i L^(N-i)`` (``u_N`` least significant) is cut into chunks of
    ``R = L^(N-d)`` consecutive states by its ``d`` leading digits. For ``k >= d`` the norm of ``m_k`` depends
    only on the chunk offset, so its maximum over ``k >= d`` is one array of length ``R``, built once by
    broadcasting (a suffix of ``m`` letters repeats ``L`` times in a suffix of ``m + 1``); for ``k < d`` the norms
    are recomputed per chunk from the chunk's leading digits. Every float is computed by the same operations in
    the same order as a whole-array pass, so the values do not depend on the chunk size. Memory: ``O(R n)``.

    Parameters
    ----------
    tube : Tube
    x0 : ndarray, shape (n,)
    eps0 : float
        The tube bound from ``e_0 = 0`` (the relation's certified precision).
    max_rows : int, optional
        Target states per chunk (default: about 2^23 / n, so a chunk's ``(rows, n)`` temporaries stay near 64 MB).
    """

    def __init__(self, tube: Tube, x0: np.ndarray, eps0: float, *, max_rows: int | None = None) -> None:
        L, N, n = tube.L, tube.N, tube.n
        self.tube, self.eps0, self.n_states = tube, float(eps0), L**N
        x0 = np.asarray(x0, float)
        self.V, verr = _powers_of_b(tube, N)
        xs = tube._AdN_xs
        # Ad^N x_s by N plain products: each rounding <= gamma_n ||Ad|| ||Ad^j x_s|| <= gamma_n ||Ad|| c1 ||x_s||, propagated by <= c1
        xs_err = float(tube.c1**2 * gamma(n) * N * tube._normAd * np.abs(tube.x_s).max())
        ax, ax_err = x0.copy(), np.zeros(n)
        self.c, self.fp = [], []
        for k in range(N):
            self.c.append(ax - xs)
            terms = np.abs(ax) + np.abs(xs) + np.abs(self.V[k:N]).max(axis=1).sum(axis=0)
            self.fp.append(float(np.max(ax_err + verr[k:N].sum(axis=0) + gamma(N + 2) * terms)) + xs_err)
            ax, ax_err, _ = tube._step_err(ax[None, :], ax_err, 0.0)
            ax = ax[0]
        self.nu, self.J, self.reason = _free_part(tube, x0)
        self.d = _leading_digits(L, N, max_rows if max_rows is not None else max(1 << 16, (1 << 23) // n))
        self.R = L ** (N - self.d)
        self._tail, self._e0_single = self._tail_max()  # max over k >= d, per chunk offset

    def _tail_max(self) -> tuple[np.ndarray, np.ndarray | None]:
        """``max_(k >= d) (||m_k|| + fp_k)`` over one chunk's offsets (length ``R``); with ``d = 0`` also ``k = 0`` alone."""
        L, N = self.tube.L, self.tube.N
        cur, first = None, None
        for k in range(N - 1, self.d - 1, -1):  # a suffix of N - k letters: L copies of the suffix one shorter
            per = _suffix_norms(self.tube, self.V, self.c[k], k) + self.fp[k]
            cur = per if cur is None else np.maximum(per.reshape(L, -1), cur[None, :]).ravel()
            if k == 0:
                first = per
        return (np.full(self.R, -np.inf) if cur is None else cur), first

    def _leading_norms(self, k: int, h: int) -> np.ndarray:
        """``||m_k|| + fp_k`` over chunk ``h`` for ``k < d`` (the heads/blocks split of :func:`_suffix_norms`)."""
        tube, V, L, N, n = self.tube, self.V, self.tube.L, self.tube.N, self.tube.n
        lo = _trailing_digits(L, N - k)
        digits = np.array(np.unravel_index(h, (L,) * self.d)) if self.d else np.zeros(0, int)
        head = np.zeros(n)
        for i in range(k + 1, self.d + 1):  # the chunk's own leading digits u_(k+1)..u_d, in the order of _suffix_norms
            head = head + V[N + k - i][digits[i - 1]]
        heads = head[None, :]
        for i in range(self.d + 1, N - lo + 1):  # the middle digits
            heads = (heads[:, None, :] + V[N + k - i][None, :, :]).reshape(-1, n)
        B = _trailing_block(tube, V, k, lo)
        c = self.c[k]
        out = np.empty(self.R)
        block = L**lo
        step = max(1, (1 << 22) // (block * n))
        for g in range(0, heads.shape[0], step):
            out[g * block : (g + step) * block] = _abs_max_rows(c, heads[g : g + step], B).ravel()
        return out + self.fp[k]

    def _finish(self, total: np.ndarray, e0norm: np.ndarray) -> np.ndarray:
        dist = np.maximum(total + self.nu, self.J)
        return np.minimum(dist, self.eps0 + self.tube.c1 * e0norm * (1 + 1e-12))

    def chunk(self, h: int) -> np.ndarray:
        """The certified precision of the windows ``[h R, (h + 1) R)`` (random access; :meth:`chunks` reuses work)."""
        total, e0norm = self._tail, self._e0_single
        for k in range(self.d):
            per = self._leading_norms(k, h)
            if k == 0:
                e0norm = per
            total = np.maximum(total, per)
        assert e0norm is not None
        return self._finish(total, e0norm)

    def chunks(self):
        """Yield ``(start, distances)`` for every chunk, each exactly once (not in index order).

        ``||m_k||`` for ``1 <= k < d`` does not depend on the chunk's oldest input ``u_1``: their maximum is
        computed once per ``u_2..u_d`` and shared by the ``L`` chunks that differ in ``u_1``, so all chunks cost
        ``L^N (1 + (d - 1) / L)`` norms instead of ``d L^N``. Values equal :meth:`chunk`'s (max is exact).
        """
        L, d = self.tube.L, self.d
        if d == 0:
            yield 0, self.chunk(0)
            return
        per = L ** (d - 1)
        for rest in range(per):  # the digits u_2..u_d; u_1 = 0 in ``rest`` itself
            later = self._tail
            for k in range(1, d):
                later = np.maximum(later, self._leading_norms(k, rest))
            for u1 in range(L):
                h = u1 * per + rest
                e0norm = self._leading_norms(0, h)
                yield h * self.R, self._finish(np.maximum(e0norm, later), e0norm)


def _abs_max_rows(c: np.ndarray, heads: np.ndarray, B: np.ndarray) -> np.ndarray:
    """``max_r |(c - heads[g]) - B[b]|_r`` for every (g, b), shape (G, len(B)); coordinate by coordinate for small n.

    A reduction over a short last axis is slow in numpy; the per-coordinate loop does the same operations
    on each element (and max is exact), so the values are identical.
    """
    if c.size > 32:
        return np.abs((c[None, None, :] - heads[:, None, :]) - B[None, :, :]).max(axis=2)
    out = None
    for r in range(c.size):
        col = np.abs((c[r] - heads[:, r])[:, None] - B[None, :, r])
        out = col if out is None else np.maximum(out, col, out=out)
    assert out is not None
    return out


def _leading_digits(L: int, N: int, max_rows: int) -> int:
    """Leading digits per chunk: the fewest with ``L^(N-d) <= max_rows``, keeping whole trailing blocks."""
    d = 0
    while d < N and L ** (N - d) > max_rows:
        d += 1
    return max(0, min(d, N - _trailing_digits(L, N)))


def _trailing_digits(L: int, m: int, max_rows: int = 1 << 15) -> int:
    """Trailing digits in one block table of :func:`_suffix_norms` for a suffix of ``m`` letters."""
    lo = 0
    while lo < m and L ** (lo + 1) <= max_rows:
        lo += 1
    return lo


def _trailing_block(tube: Tube, V: np.ndarray, k: int, lo: int) -> np.ndarray:
    """``sum_(i=N-lo+1..N) V[N+k-i, u_i]`` for every trailing block (most significant digit first)."""
    N, n = tube.N, tube.n
    B = np.zeros((1, n))
    for i in range(N - lo + 1, N + 1):
        B = (B[:, None, :] + V[N + k - i][None, :, :]).reshape(-1, n)
    return B


def _free_part(tube: Tube, x0: np.ndarray) -> tuple[float, float, str]:
    """The noise part ``nu`` and the bound ``J`` of the free part from ``m_N = Ad^N (x0 - x_s)`` (window-free)."""
    n, N = tube.n, tube.N
    Y, E = (x0 - tube.x_s)[None, :], np.full(n, 2 * _U * float(np.abs(x0 - tube.x_s).max()))
    acc = 0.0
    for _ in range(N):
        Y, E, acc = tube._step_err(Y, E, acc)
    mN, mN_err = Y[0], E
    free = tube._mean_pass(mN, store=True)
    nres = tube.noise_bound((x0 - tube.hbar((0,) * N))[None, :])
    nu = nres["noise_part"]
    free_fp = free["fp"] + tube.c1 * float(mN_err.max())
    J = free["mean_upper"] + nu + free_fp
    if isinstance(tube.noise, Additive) and tube.noise.gaussian and tube.noise.open_loop and math.isfinite(nu):
        Mb = np.vstack([free["Mbar"], (free["PK"].max(axis=1) + free["T_K"] + free["etail"])[None, :]])
        Mb = np.maximum(Mb, 0.0) + free["fp_vec"][None, :] * 1.01 + tube.c1 * float(mN_err.max())
        J = min(J, math.sqrt(gaussian_max_sq(nres["var"], Mb, minkowski_noise=nu)))
    return float(nu), float(J), nres.get("reason", "")


def initial_windows(tube: Tube, x0: np.ndarray, eps0: float, *, max_rows: int | None = None) -> tuple[np.ndarray, dict]:
    """Certified precision from ``x0`` for every abstract initial state, as one array (see :class:`InitialWindows`).

    Returns
    -------
    distance : ndarray of float64, shape (L^N,)
    info : dict
        ``noise_part`` and ``nearest`` (``min ||x0 - Hbar||``, up to the rounding bound).
    """
    w = InitialWindows(tube, x0, eps0, max_rows=max_rows)
    dist = np.empty(w.n_states)
    for start, d in w.chunks():
        dist[start : start + d.size] = d
    return dist, {"noise_part": w.nu, "reason": w.reason}


#: the last windows built, with the system and inputs they belong to (held, so their ids cannot be reused)
_LAST_WINDOWS: list = []


def shared_windows(
    system: System, inputs: Inputs, tau: float, x_s: np.ndarray, N: int, x0: np.ndarray, eps0: float, tube: Callable[[], Tube]
) -> InitialWindows:
    """The :class:`InitialWindows` of a system's tube from x0, built once for check's summary and the initial state.

    ``check`` (the x0 line of its summary) and ``synthesize``'s choice of the initial state ask for the
    same windows of the same frozen spec; the last ones built are kept with that spec's system and inputs
    and returned when the same objects and numbers ask again. ``tube`` builds the tube on a miss.
    """
    x_s, x0 = np.asarray(x_s, float), np.asarray(x0, float)
    key = (float(tau), x_s.tobytes(), int(N), x0.tobytes(), float(eps0))
    if _LAST_WINDOWS and _LAST_WINDOWS[0] is system and _LAST_WINDOWS[1] is inputs and _LAST_WINDOWS[2] == key:
        return _LAST_WINDOWS[3]
    w = InitialWindows(tube(), x0, float(eps0))
    _LAST_WINDOWS[:] = [system, inputs, key, w]
    return w
