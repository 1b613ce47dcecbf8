"""Sets named by propositions: regions of the output space and sets of input modes.

Every output set answers four vectorised questions about a batch of points
``Y`` (shape ``(M, n)``), all in the infinity norm unless said otherwise:

``contains(Y)``
    exact membership (open and closed bounds respected);
``dist_lower(Y)``
    a lower bound on the distance from each point to the set (0 inside);
``depth_lower(Y)``
    a lower bound on the distance from each point to the complement (0 outside);
``dist2_upper(Y)``
    an upper bound on the *Euclidean* distance to the set (``inf`` when no cheap
    bound exists); used for labelling random outputs by their moments.

Lower and upper bounds are exact for boxes and for complements of boxes and of
single polytopes; for unions, intersections and nested complements they are
sound (never on the wrong side), which is what labelling needs: a state is only
labelled when the bound proves it.

Examples
--------
>>> import numpy as np
>>> box = BoxSet(lo=np.zeros(2), hi=np.ones(2))
>>> box.contains(np.array([[0.5, 0.5], [1.5, 0.0]]))
array([ True, False])
>>> box.depth_lower(np.array([[0.5, 0.25]]))
array([0.25])
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from shiftsynth.core._arrays import freeze_fields

__all__ = [
    "BoxSet",
    "ComplementSet",
    "IntersectionSet",
    "ModeSet",
    "OutputSet",
    "PolytopeSet",
    "UnionSet",
]


class _Base:
    closed: bool

    def robust_contains(self, Y: np.ndarray, eps: float) -> np.ndarray:
        """Return True where the closed eps-ball around the point lies inside the set."""
        depth = self.depth_lower(Y)
        return depth >= eps if self.closed else depth > eps

    def __and__(self, other):
        return IntersectionSet((self, other))

    def __or__(self, other):
        return UnionSet((self, other))

    def __invert__(self):
        return ComplementSet(self)


@dataclass(frozen=True, slots=True, eq=False)
class BoxSet(_Base):
    """Axis-aligned box ``lo <= y <= hi`` (strict where ``lo_open``/``hi_open``).

    Parameters
    ----------
    lo, hi : ndarray of float, shape (n,)
        Bounds; ``-inf``/``inf`` allowed.
    lo_open, hi_open : ndarray of bool, shape (n,), optional
        Which bounds are strict. Default: all closed.
    """

    lo: np.ndarray
    hi: np.ndarray
    lo_open: np.ndarray = None
    hi_open: np.ndarray = None

    def __post_init__(self) -> None:
        n = np.shape(self.lo)[0]
        if self.lo_open is None:
            object.__setattr__(self, "lo_open", np.zeros(n, bool))
        if self.hi_open is None:
            object.__setattr__(self, "hi_open", np.zeros(n, bool))
        freeze_fields(self, ("lo", "hi"), float)
        freeze_fields(self, ("lo_open", "hi_open"), bool)

    @property
    def closed(self) -> bool:
        return not (self.lo_open.any() or self.hi_open.any())

    @property
    def dim(self) -> int:
        return self.lo.shape[0]

    def contains(self, Y):
        Y = np.asarray(Y)
        if Y.ndim == 2 and Y.shape[1] <= 64:  # column by column: a reduction over a short last axis is slow
            ok = np.ones(Y.shape[0], bool)
            for i in range(Y.shape[1]):
                col = Y[:, i]
                ok &= (col > self.lo[i]) if self.lo_open[i] else (col >= self.lo[i])
                ok &= (col < self.hi[i]) if self.hi_open[i] else (col <= self.hi[i])
            return ok
        lo_ok = np.where(self.lo_open, Y > self.lo, Y >= self.lo)
        hi_ok = np.where(self.hi_open, Y < self.hi, Y <= self.hi)
        return np.all(lo_ok & hi_ok, axis=-1)

    def dist_lower(self, Y):
        Y = np.asarray(Y)
        gap = np.maximum(self.lo - Y, Y - self.hi)
        return np.maximum(gap.max(axis=-1), 0.0)

    def depth_lower(self, Y):
        Y = np.asarray(Y)
        room = np.minimum(Y - self.lo, self.hi - Y)
        return np.maximum(room.min(axis=-1), 0.0)

    def dist2_upper(self, Y):
        Y = np.asarray(Y)
        gap = np.maximum(np.maximum(self.lo - Y, Y - self.hi), 0.0)
        return np.sqrt(np.einsum("...i,...i->...", gap, gap))

    def depth2_upper(self, Y):
        """Euclidean distance to the complement (exact: the nearest exit is along one axis)."""
        return self.depth_lower(Y)


@dataclass(frozen=True, slots=True, eq=False)
class PolytopeSet(_Base):
    """Polyhedron ``H y <= h`` (``H y < h`` when ``strict``).

    Parameters
    ----------
    H : ndarray of float, shape (k, n)
    h : ndarray of float, shape (k,)
    strict : bool
        Strict inequalities (an open set).
    """

    H: np.ndarray
    h: np.ndarray
    strict: bool = False
    _norm1: np.ndarray = field(init=False, repr=False)
    _norm2: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        freeze_fields(self, ("H", "h"), float)
        object.__setattr__(self, "_norm1", np.abs(self.H).sum(axis=1))
        object.__setattr__(self, "_norm2", np.linalg.norm(self.H, axis=1))

    @property
    def closed(self) -> bool:
        return not self.strict

    @property
    def dim(self) -> int:
        return self.H.shape[1]

    def _slack(self, Y):
        return self.h - np.asarray(Y) @ self.H.T

    def contains(self, Y):
        s = self._slack(Y)
        return np.all(s > 0 if self.strict else s >= 0, axis=-1)

    def dist_lower(self, Y):
        # moving a point by d changes H_i y by at most ||H_i||_1 ||d||_inf
        viol = -self._slack(Y) / self._norm1
        return np.maximum(viol.max(axis=-1), 0.0)

    def depth_lower(self, Y):
        room = self._slack(Y) / self._norm1
        return np.maximum(room.min(axis=-1), 0.0)

    def dist2_upper(self, Y):
        s = self._slack(Y)
        inside = np.all(s >= 0, axis=-1)
        if self.H.shape[0] == 1:
            return np.maximum(-s[..., 0] / self._norm2[0], 0.0)
        return np.where(inside, 0.0, np.inf)

    def depth2_upper(self, Y):
        room = self._slack(Y) / self._norm2
        return np.maximum(room.min(axis=-1), 0.0)


@dataclass(frozen=True, slots=True, eq=False)
class UnionSet(_Base):
    """Union of output sets."""

    parts: tuple

    @property
    def closed(self) -> bool:
        return all(p.closed for p in self.parts)

    @property
    def dim(self) -> int:
        return self.parts[0].dim

    def contains(self, Y):
        return np.logical_or.reduce([p.contains(Y) for p in self.parts])

    def dist_lower(self, Y):
        return np.minimum.reduce([p.dist_lower(Y) for p in self.parts])

    def depth_lower(self, Y):
        return np.maximum.reduce([p.depth_lower(Y) for p in self.parts])

    def dist2_upper(self, Y):
        return np.minimum.reduce([p.dist2_upper(Y) for p in self.parts])

    def depth2_upper(self, Y):
        # distance to the complement of a union: at least the largest part depth is a
        # *lower* bound, so no cheap upper bound exists in general
        return np.where(self.contains(Y), np.inf, 0.0)


@dataclass(frozen=True, slots=True, eq=False)
class IntersectionSet(_Base):
    """Intersection of output sets."""

    parts: tuple

    @property
    def closed(self) -> bool:
        return all(p.closed for p in self.parts)

    @property
    def dim(self) -> int:
        return self.parts[0].dim

    def contains(self, Y):
        return np.logical_and.reduce([p.contains(Y) for p in self.parts])

    def dist_lower(self, Y):
        return np.maximum.reduce([p.dist_lower(Y) for p in self.parts])

    def depth_lower(self, Y):
        return np.minimum.reduce([p.depth_lower(Y) for p in self.parts])

    def dist2_upper(self, Y):
        if all(isinstance(p, BoxSet) for p in self.parts):
            lo = np.maximum.reduce([p.lo for p in self.parts])
            hi = np.minimum.reduce([p.hi for p in self.parts])
            if np.all(lo <= hi):
                return BoxSet(lo, hi).dist2_upper(Y)
            return np.full(np.shape(Y)[:-1], np.inf)
        return np.where(self.contains(Y), 0.0, np.inf)

    def depth2_upper(self, Y):
        return np.minimum.reduce([p.depth2_upper(Y) for p in self.parts])


@dataclass(frozen=True, slots=True, eq=False)
class ComplementSet(_Base):
    """Complement of an output set."""

    inner: object

    @property
    def closed(self) -> bool:
        return not self.inner.closed

    @property
    def dim(self) -> int:
        return self.inner.dim

    def contains(self, Y):
        return ~self.inner.contains(Y)

    def dist_lower(self, Y):
        return self.inner.depth_lower(Y)

    def depth_lower(self, Y):
        return self.inner.dist_lower(Y)

    def dist2_upper(self, Y):
        return self.inner.depth2_upper(Y)

    def depth2_upper(self, Y):
        return self.inner.dist2_upper(Y)


OutputSet = BoxSet | PolytopeSet | UnionSet | IntersectionSet | ComplementSet


@dataclass(frozen=True, slots=True, eq=False)
class ModeSet:
    """A set of input modes; labels transitions (the input taken), not outputs.

    Parameters
    ----------
    player : {"controller", "environment"}
        Whose modes the indices refer to.
    indices : ndarray of int
        Mode indices (into ``Inputs.names`` or ``Inputs.adversarial_names``).
    """

    player: str
    indices: np.ndarray

    def __post_init__(self) -> None:
        freeze_fields(self, ("indices",), np.intp)

    def mask(self, n_modes: int) -> np.ndarray:
        """Return a boolean mask of length ``n_modes``."""
        m = np.zeros(n_modes, bool)
        m[self.indices] = True
        return m
