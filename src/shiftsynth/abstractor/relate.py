"""Which symbolic states a concrete initial state is related to (Theorems 5/6, the exact-moment relation).

A deterministic initial state ``x0`` is related to ``x_q`` by

* the exact-moment relation and Theorem 1's relation when
  ``(x0 - Hbar(x_q))^T P (x0 - Hbar(x_q)) <= level`` (``level = lambda_min(P) eps^2``);
* Theorem 2's relation (Theorem 6's initial set) when ``||x0 - Hbar(x_q)||_inf <= eps``.

The distances of ``x0`` to every output are computed chunk by chunk (no output array is kept).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from shiftsynth.abstractor.outputs import OneStep, iter_outputs

__all__ = ["Relatedness", "initial_distances", "relatedness"]

_P_RELATIONS = ("exact_moment", "theorem1", "corollary1")


@dataclass(frozen=True)
class Relatedness:
    """Distances of x0 to every output and the relation's threshold.

    Parameters
    ----------
    distance : ndarray of float64, shape (n_states,)
        P-weighted squared distance, or infinity-norm distance, per relation kind.
    threshold : float or None
        Related when ``distance <= threshold`` (None: no certified relation).
    metric : str
        ``"P"`` or ``"inf"``.
    """

    distance: np.ndarray
    threshold: float | None
    metric: str

    @property
    def related(self) -> np.ndarray:
        if self.threshold is None:
            return np.zeros(self.distance.shape, bool)
        return self.distance <= self.threshold


def initial_distances(onestep: OneStep, x_s, N: int, x0, *, P=None, max_rows: int = 1 << 16) -> np.ndarray:
    """``(x0 - Hbar)^T P (x0 - Hbar)`` (or ``||x0 - Hbar||_inf`` when P is None) for every state."""
    L = onestep.n_letters
    out = np.empty(L**N, np.float64)
    x0 = np.asarray(x0, float)
    R = None if P is None else np.linalg.cholesky(np.asarray(P, float))
    for start, Y in iter_outputs(onestep, np.asarray(x_s, float), N, max_rows=max_rows):
        diff = Y - x0
        if R is None:
            d = np.abs(diff).max(axis=1)
        else:
            dR = diff @ R
            d = np.sum(dR * dR, axis=1)
        out[start : start + len(Y)] = d
    return out


def relatedness(onestep: OneStep, N: int, x0, relation: dict) -> Relatedness:
    """The states related to ``x0`` under the relation in use (see the module notes)."""
    name = relation.get("name")
    eps = relation.get("epsilon")
    if name in _P_RELATIONS:
        d = initial_distances(onestep, relation["x_s"], N, x0, P=relation["P"])
        return Relatedness(d, relation.get("level"), "P")
    d = initial_distances(onestep, relation["x_s"], N, x0)
    return Relatedness(d, eps if name in ("theorem2", "corollary2") else None, "inf")
