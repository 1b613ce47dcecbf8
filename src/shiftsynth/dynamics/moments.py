"""Exact one-period maps of first and second moments (docs/theory.md: outputs, exact-moment condition).

For linear drift ``A x + b`` with multiplicative diffusion ``sum_j G_j x dW_j``
(or additive ``Sigma dW``) the mean ``m`` and second moment ``S`` of the state
obey linear ODEs. Over one period the noise contributes

    x(tau) = Ad x(0) + bd + w,     E[w | F_0] = 0,
    vec E[w w^T] = K vec E[x x^T] + F E[x] + f,

with row-major ``vec``. ``K, F, f`` are read off the exponential of the stacked
system for ``(D, Sbar, m, 1)`` where ``D = S - Sbar`` is the noise part and
``Sbar`` the noise-free second moment; reading ``D`` directly avoids the
cancellation ``S - Ad S Ad^T`` when the noise is small. In discrete time the
noise per step is ``sum_j G_j x w_j`` (or ``Sigma w``), ``w ~ N(0, I)``.

Weighting by a matrix ``P`` gives ``E[w^T P w] = tr(Q E[x x^T]) + 2 q^T E[x] + r``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from shiftsynth.core._arrays import freeze_fields
from shiftsynth.core.spec import Diffusion
from shiftsynth.dynamics.dense import expm
from shiftsynth.dynamics.linear import moment_generator
from shiftsynth.dynamics.maps import AffineMaps

__all__ = ["NoiseMaps", "NoiseModel", "WeightedNoise", "noise_maps", "propagate_moments", "weighted_noise"]


class NoiseModel(Protocol):
    """What the moment computations need of the one-period noise (:class:`NoiseMaps` or a structured form)."""

    @property
    def zero(self) -> bool: ...

    def covariance(self, m: np.ndarray, S: np.ndarray, letter: int) -> np.ndarray: ...

    def homogeneous(self, S: np.ndarray, letter: int) -> np.ndarray: ...

    def weighted(self, P: np.ndarray) -> WeightedNoise: ...


@dataclass(frozen=True, slots=True, eq=False)
class NoiseMaps:
    """Per-letter noise moments of one period.

    Parameters
    ----------
    K : ndarray, shape (L, n*n, n*n)
    F : ndarray, shape (L, n*n, n)
    f : ndarray, shape (L, n*n)
    zero : bool
        True when the diffusion vanishes (all maps are zero).
    """

    K: np.ndarray
    F: np.ndarray
    f: np.ndarray
    zero: bool

    def __post_init__(self) -> None:
        freeze_fields(self, ("K", "F", "f"), float)

    def covariance(self, m: np.ndarray, S: np.ndarray, letter: int) -> np.ndarray:
        """Return ``E[w w^T]`` for states with mean ``m`` (M, n) and second moment ``S`` (M, n, n)."""
        n = m.shape[-1]
        vec = S.reshape(-1, n * n) @ self.K[letter].T + m @ self.F[letter].T + self.f[letter]
        C = vec.reshape(-1, n, n)
        return 0.5 * (C + np.swapaxes(C, -1, -2))

    def homogeneous(self, S: np.ndarray, letter: int) -> np.ndarray:
        """``K_l(S)``: the part of ``E[w w^T]`` driven by the second moment ``S`` (n, n) alone."""
        n = self.F.shape[2]
        return (self.K[letter] @ np.asarray(S, float).reshape(-1)).reshape(n, n)

    def weighted(self, P: np.ndarray) -> WeightedNoise:
        """Contract the maps with ``P``: ``E[w^T P w] = tr(Q S) + 2 q^T m + r``."""
        L, _, n = self.F.shape
        vP = np.asarray(P, float).reshape(-1)
        Q = np.einsum("lij,i->lj", self.K, vP).reshape(L, n, n)
        Q = 0.5 * (Q + np.swapaxes(Q, 1, 2))
        q = 0.5 * np.einsum("lij,i->lj", self.F, vP)
        r = self.f @ vP
        return WeightedNoise(Q, q, r)


@dataclass(frozen=True, slots=True, eq=False)
class WeightedNoise:
    """``E[w^T P w] = tr(Q S) + 2 q^T m + r`` per letter.

    Parameters
    ----------
    Q : ndarray, shape (L, n, n)
    q : ndarray, shape (L, n)
    r : ndarray, shape (L,)
    """

    Q: np.ndarray
    q: np.ndarray
    r: np.ndarray
    Q_zero: tuple = ()

    def __post_init__(self) -> None:
        freeze_fields(self, ("Q", "q", "r"), float)
        object.__setattr__(self, "Q_zero", tuple(not np.any(Ql) for Ql in self.Q))

    def from_point(self, Y: np.ndarray, letter: int) -> np.ndarray:
        """``E[w^T P w]`` for deterministic start points ``Y`` (M, n)."""
        Q, q, r = self.Q[letter], self.q[letter], self.r[letter]
        if self.Q_zero[letter]:  # additive or no noise: no quadratic term (O(n^2) per row saved at large n)
            return 2 * Y @ q + r
        return np.einsum("ij,jk,ik->i", Y, Q, Y) + 2 * Y @ q + r


def noise_maps(maps: AffineMaps, diffusion: Diffusion, tau: float, *, discrete: bool = False) -> NoiseMaps:
    """Compute ``K, F, f`` for every letter.

    Parameters
    ----------
    maps : AffineMaps
        One-period maps (their continuous-time ``A``, ``b`` are used).
    diffusion : Diffusion
    tau : float
    discrete : bool
        Discrete-time semantics (noise per step).

    Returns
    -------
    NoiseMaps
    """
    L, n = maps.bd.shape
    n2 = n * n
    K = np.zeros((L, n2, n2))
    F = np.zeros((L, n2, n))
    f = np.zeros((L, n2))
    if diffusion.is_zero:
        return NoiseMaps(K, F, f, True)
    if discrete:
        if diffusion.kind == "multiplicative":
            K[:] = sum(np.kron(G, G) for G in diffusion.G)
        else:
            f[:] = (diffusion.Sigma @ diffusion.Sigma.T).reshape(-1)
        return NoiseMaps(K, F, f, False)
    n2s = slice(0, n2)
    for l in range(L):
        Phi = expm(moment_generator(maps.A[l], maps.b[l], diffusion) * tau)
        K[l] = Phi[n2s, n2 : 2 * n2]
        F[l] = Phi[n2s, 2 * n2 : 2 * n2 + n]
        f[l] = Phi[n2s, 2 * n2 + n]
    return NoiseMaps(K, F, f, False)


def weighted_noise(noise: NoiseModel, P: np.ndarray) -> WeightedNoise:
    """Contract the noise with ``P``: ``E[w^T P w] = tr(Q S) + 2 q^T m + r``.

    ``noise`` is a :class:`NoiseMaps` or any object with the same methods (for example
    :class:`shiftsynth.dynamics.noise.StructuredNoise`, which needs no ``n^2 x n^2`` maps).
    """
    return noise.weighted(P)


def propagate_moments(maps: AffineMaps, noise: NoiseModel, m: np.ndarray, S: np.ndarray, letter: int) -> tuple[np.ndarray, np.ndarray]:
    """Apply one period of ``letter`` to first and second moments.

    Parameters
    ----------
    maps : AffineMaps
    noise : NoiseMaps
    m : ndarray, shape (M, n)
    S : ndarray, shape (M, n, n)
        Second moments ``E[x x^T]``.
    letter : int

    Returns
    -------
    m_next : ndarray, shape (M, n)
    S_next : ndarray, shape (M, n, n)
    """
    Ad, bd = maps.Ad[letter], maps.bd[letter]
    m_next = m @ Ad.T + bd
    Am = m @ Ad.T
    S_next = Ad @ S @ Ad.T + Am[:, :, None] * bd[None, None, :] + bd[None, :, None] * Am[:, None, :] + np.outer(bd, bd)
    if not noise.zero:
        S_next = S_next + noise.covariance(m, S, letter)
    return m_next, S_next
