"""Per-set streaming statistics of the closed loop: at sampling instants and between them."""

from __future__ import annotations

import numpy as np

from shiftsynth.core.sets import BoxSet
from shiftsynth.refine._project import objective
from shiftsynth.refine._stats import Moments

__all__ = ["SetAccumulator"]


class SetAccumulator:
    """Statistics of one output set over all runs, fed chunk by chunk.

    At sampling instant ``k`` the features of each run are the distance lower
    bound ``dist(x, A)``, its square, the outside indicator, and
    ``||x - a_c||_inf^2`` for each candidate ``a_c`` of ``candidates[k]``.
    Between instants (interior substeps of period ``k``) each run keeps its
    largest distance and whether it left the set.

    Parameters
    ----------
    region : OutputSet
    candidates : ndarray of float, shape (K + 1, c, n)
    n_periods : int
        ``K``.
    inter_sample : bool
        Whether between-sample statistics are collected.
    """

    def __init__(self, region, candidates: np.ndarray, n_periods: int, inter_sample: bool) -> None:
        self.region = region
        self.candidates = candidates
        self.moments = Moments(n_periods + 1, 3 + candidates.shape[1])
        self.inter_sample = inter_sample
        self.between_count = np.zeros(n_periods)
        self.between_max = np.zeros(n_periods)
        self.between_sum_max = np.zeros(n_periods)
        self.ever_sampled = 0
        self.ever = 0
        self._run_max = self._run_out = self._ever_sampled = self._ever = None
        # a closed box holds exactly the points at distance 0: skip the second pass over the runs
        self._closed_box = isinstance(region, BoxSet) and region.closed

    def _dist_out(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        d = self.region.dist_lower(X)
        return d, (d > 0.0 if self._closed_box else ~self.region.contains(X))

    def start_chunk(self, R: int) -> None:
        """Reset the per-run flags for a chunk of ``R`` runs."""
        self._ever_sampled = np.zeros(R, bool)
        self._ever = np.zeros(R, bool)

    def end_chunk(self) -> None:
        """Fold the per-run flags of the chunk into the counts."""
        self.ever_sampled += int(np.count_nonzero(self._ever_sampled))
        self.ever += int(np.count_nonzero(self._ever))

    def sample(self, k: int, X: np.ndarray) -> None:
        """Record sampling instant ``k`` for the runs ``X`` (R, n)."""
        d, out = self._dist_out(X)
        self._ever_sampled |= out
        self._ever |= out
        V = np.empty((X.shape[0], self.moments.mean.shape[1]))
        V[:, 0] = d
        V[:, 1] = d * d
        V[:, 2] = out
        V[:, 3:] = objective(X, self.candidates[k])
        self.moments.add(k, V)

    def start_period(self, R: int) -> None:
        """Reset the per-run maxima before the substeps of a period."""
        self._run_max = np.zeros(R)
        self._run_out = np.zeros(R, bool)

    def between(self, X: np.ndarray) -> None:
        """Record an interior substep for the runs ``X`` (R, n)."""
        d, out = self._dist_out(X)
        np.maximum(self._run_max, d, out=self._run_max)
        self._run_out |= out

    def end_period(self, k: int) -> None:
        """Fold the per-run maxima of period ``k`` into the statistics."""
        self.between_count[k] += np.count_nonzero(self._run_out)
        self.between_max[k] = max(self.between_max[k], float(self._run_max.max(initial=0.0)))
        self.between_sum_max[k] += float(self._run_max.sum())
        self._ever |= self._run_out
