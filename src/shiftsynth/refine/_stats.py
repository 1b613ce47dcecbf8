"""Streaming statistics over chunks of runs (Chan, Golub and LeVeque's pairwise update).

Each accumulator keeps, per time step, the count, the mean and the sum of
squared deviations of a batch of features, and merges a new chunk with the
parallel update, which is exact in exact arithmetic and numerically stable
(no ``E[x^2] - E[x]^2`` cancellation). So the result over all runs equals the
one computed from stored samples up to rounding, whatever the chunk size.

References
----------
T. F. Chan, G. H. Golub, R. J. LeVeque, "Algorithms for computing the sample
variance: analysis and recommendations", The American Statistician 37(3), 1983.
"""

from __future__ import annotations

import numpy as np

__all__ = ["CoMoments", "Moments"]


class Moments:
    """Elementwise mean and variance of ``n_features`` features at ``n_times`` times.

    Parameters
    ----------
    n_times : int
    n_features : int
    """

    def __init__(self, n_times: int, n_features: int) -> None:
        self.count = np.zeros(n_times)
        self.mean = np.zeros((n_times, n_features))
        self.m2 = np.zeros((n_times, n_features))

    def add(self, k: int, V: np.ndarray) -> None:
        """Merge the rows of ``V`` (R, n_features) into time step ``k``."""
        nb = V.shape[0]
        mb = V.mean(axis=0)
        dev = V - mb
        m2b = np.einsum("rf,rf->f", dev, dev)
        na = self.count[k]
        n = na + nb
        delta = mb - self.mean[k]
        self.mean[k] += delta * (nb / n)
        self.m2[k] += m2b + delta * delta * (na * nb / n)
        self.count[k] = n

    def std(self) -> np.ndarray:
        """Sample standard deviation (``ddof = 1``; 0 for a single sample), shape (n_times, n_features)."""
        denom = np.maximum(self.count - 1.0, 1.0)[:, None]
        return np.sqrt(self.m2 / denom)


class CoMoments:
    """Mean vector and covariance matrix of an ``n``-vector at ``n_times`` times.

    Parameters
    ----------
    n_times : int
    n : int
    """

    def __init__(self, n_times: int, n: int) -> None:
        self.count = np.zeros(n_times)
        self.mean = np.zeros((n_times, n))
        self.comoment = np.zeros((n_times, n, n))

    def add(self, k: int, X: np.ndarray) -> None:
        """Merge the rows of ``X`` (R, n) into time step ``k``."""
        nb = X.shape[0]
        mb = X.mean(axis=0)
        dev = X - mb
        cb = dev.T @ dev
        na = self.count[k]
        n = na + nb
        delta = mb - self.mean[k]
        self.mean[k] += delta * (nb / n)
        self.comoment[k] += cb + np.outer(delta, delta) * (na * nb / n)
        self.count[k] = n

    def covariance(self) -> np.ndarray:
        """Population covariance ``E[(x - m)(x - m)^T]`` of the runs (``ddof = 0``), shape (n_times, n, n)."""
        return self.comoment / np.maximum(self.count, 1.0)[:, None, None]
