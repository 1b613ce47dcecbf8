"""Which symbolic states a concrete initial state is related to (Theorems 5/6, the exact-moment relation, the tube).

A deterministic initial state ``x0`` is related to ``x_q`` by

* the exact-moment relation and Theorem 1's relation when
  ``(x0 - Hbar(x_q))^T P (x0 - Hbar(x_q)) <= level`` (``level = lambda_min(P) eps^2``);
* Theorem 2's relation (Theorem 6's initial set) when ``||x0 - Hbar(x_q)||_inf <= eps``;
* the tube relation when the tube bound from ``e_0 = x0 - Hbar(x_q)`` (the first N leaving letters fixed by
  ``x_q``: exact windows) is at most eps. The distance of each state is that certified precision from x0
  (:func:`shiftsynth.theory.tube_initial.initial_windows`), so ``max(nearest distance, certified eps)`` is
  exactly the tube's guarantee from x0.

The distances of ``x0`` to every output are computed chunk by chunk (no output array is kept).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from shiftsynth.core.relation import Relation, RelationKind
from shiftsynth.core.spec import Inputs, System
from shiftsynth.dynamics.moments import noise_maps
from shiftsynth.dynamics.outputs import OneStep, iter_outputs, one_step
from shiftsynth.dynamics.random_outputs import iter_moments

__all__ = ["Nearest", "Relatedness", "Scan", "initial_distances", "iter_initial_distances", "relatedness", "scan_chunks"]


@dataclass(frozen=True, slots=True)
class Nearest:
    """The first state (in index order) of least distance within a set, and that distance."""

    state: int
    distance: float


@dataclass(frozen=True, slots=True, eq=False)
class Scan:
    """One pass over the distances of x0 to every output, against the winning states.

    Parameters
    ----------
    related : ndarray of bool, shape (n_states,)
    nearest, nearest_winning, nearest_related, best : Nearest or None
        Least distance over all states, the winning ones, the related ones, and the related winning ones
        (None when the set is empty); ties go to the lowest index, as ``argmin`` does.
    n_related, n_related_winning : int
    """

    related: np.ndarray
    nearest: Nearest | None
    nearest_winning: Nearest | None
    nearest_related: Nearest | None
    best: Nearest | None
    n_related: int
    n_related_winning: int


def scan_chunks(
    chunks: Iterable[tuple[int, np.ndarray]], n_states: int, is_related: Callable[[np.ndarray], np.ndarray], win: np.ndarray | None
) -> Scan:
    """:class:`Scan` from ``(start, distances)`` chunks covering ``0 .. n_states - 1`` once each, in any order.

    Only the ``related`` booleans are kept: memory is one byte per state plus one chunk.
    """
    related = np.zeros(n_states, bool)
    found: list[Nearest | None] = [None, None, None, None]
    counts = [0, 0]
    for start, d in chunks:
        stop = start + d.size
        rel = is_related(d)
        related[start:stop] = rel
        w = None if win is None else win[start:stop]
        masks = (None, w, rel, None if w is None else (rel & w))
        counts[0] += int(np.count_nonzero(rel))
        counts[1] += 0 if masks[3] is None else int(np.count_nonzero(masks[3]))
        for slot, mask in enumerate(masks):
            if slot in (1, 3) and mask is None:
                continue
            found[slot] = _better(found[slot], d, start, mask)
    return Scan(related, found[0], found[1], found[2], found[3], counts[0], counts[1])


def _better(cur: Nearest | None, d: np.ndarray, start: int, mask: np.ndarray | None) -> Nearest | None:
    if mask is None:
        i = int(np.argmin(d)) if d.size else -1
    else:
        idx = np.flatnonzero(mask)
        i = int(idx[np.argmin(d[idx])]) if idx.size else -1
    if i < 0 or (cur is not None and (cur.distance, cur.state) <= (float(d[i]), start + i)):
        return cur  # ties go to the lowest index whatever the order of the chunks
    return Nearest(start + i, float(d[i]))


@dataclass(frozen=True, eq=False)
class Relatedness:
    """Distances of x0 to every output (computed chunk by chunk, on demand) and the relation's threshold.

    Parameters
    ----------
    chunks : callable
        Returns a fresh iterator of ``(start, distances)`` covering every state once (in any order): P-weighted
        squared distance, infinity-norm distance, or the certified tube precision from x0, per relation kind.
    n_states : int
    threshold : float or None
        Related when ``distance <= threshold`` (None: no certified relation).
    metric : str
        ``"P"``, ``"inf"`` or ``"tube"``.
    """

    chunks: Callable[[], Iterable[tuple[int, np.ndarray]]]
    n_states: int
    threshold: float | None
    metric: str

    def is_related(self, d: np.ndarray) -> np.ndarray:
        if self.threshold is None:
            return np.zeros(d.shape, bool)
        return d <= self.threshold

    def scan(self, win: np.ndarray | None = None) -> Scan:
        """One pass: related states and the nearest ones (see :class:`Scan`)."""
        return scan_chunks(self.chunks(), self.n_states, self.is_related, win)

    @property
    def distance(self) -> np.ndarray:
        """Every distance as one float64 array (8 bytes per state: for small abstractions and tests)."""
        out = np.empty(self.n_states)
        for start, d in self.chunks():
            out[start : start + d.size] = d
        return out

    @property
    def related(self) -> np.ndarray:
        return self.scan().related


def iter_initial_distances(
    onestep: OneStep, x_s: ArrayLike, N: int, x0: ArrayLike, *, P: np.ndarray | None = None, max_rows: int = 1 << 16
) -> Iterator[tuple[int, np.ndarray]]:
    """Yield ``(start, d)``: ``(x0 - Hbar)^T P (x0 - Hbar)`` (or ``||x0 - Hbar||_inf`` when P is None) per state."""
    x0 = np.asarray(x0, float)
    R = None if P is None else np.linalg.cholesky(np.asarray(P, float))
    for start, Y in iter_outputs(onestep, np.asarray(x_s, float), N, max_rows=max_rows):
        diff = Y - x0
        if R is None:
            yield start, np.abs(diff).max(axis=1)
        else:
            dR = diff @ R
            yield start, np.sum(dR * dR, axis=1)


def initial_distances(onestep: OneStep, x_s: ArrayLike, N: int, x0: ArrayLike, *, P: np.ndarray | None = None, max_rows: int = 1 << 16) -> np.ndarray:
    """``(x0 - Hbar)^T P (x0 - Hbar)`` (or ``||x0 - Hbar||_inf`` when P is None) for every state, as one array."""
    out = np.empty(onestep.n_letters**N, np.float64)
    for start, d in iter_initial_distances(onestep, x_s, N, x0, P=P, max_rows=max_rows):
        out[start : start + d.size] = d
    return out


def relatedness(system: System, inputs: Inputs, tau: float, N: int, x0: ArrayLike, relation: Relation) -> Relatedness:
    """The states related to ``x0`` under ``relation`` (see the module notes).

    Parameters
    ----------
    system : System
    inputs : Inputs
    tau : float
    N : int
    x0 : ndarray, shape (n,)
    relation : Relation

    Returns
    -------
    Relatedness
    """
    onestep = one_step(system, inputs, tau)
    kind = relation.kind
    if kind is RelationKind.EXACT_MOMENT_Q:
        return _probabilistic_relatedness(system, tau, onestep, N, x0, relation)
    if kind is RelationKind.TUBE:
        return _tube_relatedness(system, inputs, tau, onestep, N, x0, relation)
    n_states = onestep.n_letters**N
    if kind.metric == "P":
        return Relatedness(lambda: iter_initial_distances(onestep, relation.x_s, N, x0, P=relation.P), n_states, relation.level, "P")
    threshold = relation.epsilon if kind.tests_initial_state else None
    return Relatedness(lambda: iter_initial_distances(onestep, relation.x_s, N, x0), n_states, threshold, "inf")


def _probabilistic_relatedness(system: System, tau: float, onestep: OneStep, N: int, x0, relation: Relation) -> Relatedness:
    """x0 against the random outputs H_q (exact-moment relation of S_q, linear systems).

    ``E[(x0 - H)^T P (x0 - H)] = (x0 - m)^T P (x0 - m) + tr(P Cov H) <= (x0 - m)^T P (x0 - m) + lambda_max(P) tr(Cov H)``,
    a sound upper bound from the means and the component variances of every output.
    """
    P = np.asarray(relation.P, float)
    R = np.linalg.cholesky(P)
    lmax = float(np.linalg.eigvalsh(P)[-1])
    noise = noise_maps(onestep.affine, system.diffusion, tau, discrete=system.time == "discrete")
    x0 = np.asarray(x0, float)
    x_s = np.asarray(relation.x_s, float)

    def chunks() -> Iterator[tuple[int, np.ndarray]]:
        for start, mean, var in iter_moments(onestep, noise, x_s, N):
            dR = (mean - x0) @ R
            yield start, np.sum(dR * dR, axis=1) + lmax * var.sum(axis=1)

    return Relatedness(chunks, onestep.n_letters**N, relation.level, "P")


def _tube_relatedness(system: System, inputs: Inputs, tau: float, onestep: OneStep, N: int, x0, relation: Relation) -> Relatedness:
    """The certified tube precision from x0 for every abstract state (exact windows)."""
    from shiftsynth.theory.tube_condition import TubeEngine
    from shiftsynth.theory.tube_initial import shared_windows

    x_s = np.asarray(relation.x_s, float)
    eng = TubeEngine(system, inputs, tau, x_s, onestep)
    eps0 = relation.epsilon_certified if relation.epsilon_certified is not None else eng.eps(N)
    windows = shared_windows(system, inputs, tau, x_s, N, x0, float(eps0), lambda: eng.tube(N))
    return Relatedness(windows.chunks, windows.n_states, relation.epsilon, "tube")
