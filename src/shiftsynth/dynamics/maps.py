"""One-period maps of the sampled system, per abstract input letter.

A *letter* is an abstract input: a controlled mode, or a pair (controlled,
adversarial) encoded as ``letter = c * n_adversarial + a``. For linear, affine
and switched affine drifts the noise-free one-period map of letter ``l`` is
affine, ``x -> Ad[l] x + bd[l]``: from ``expm([[A, b], [0, 0]] tau)`` in
continuous time, the given map in discrete time (docs/theory.md, outputs).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from shiftsynth.core._arrays import freeze_fields
from shiftsynth.core.spec import Inputs, NonlinearDrift, System
from shiftsynth.dynamics.dense import expm
from shiftsynth.dynamics.linear import affine_flow, letter_drifts

__all__ = ["AffineMaps", "affine_maps", "letter_names"]


@dataclass(frozen=True, slots=True, eq=False, weakref_slot=True)
class AffineMaps:
    """Per-letter affine one-period maps ``x -> Ad[l] x + bd[l]``.

    Parameters
    ----------
    Ad : ndarray, shape (L, n, n)
    bd : ndarray, shape (L, n)
    A : ndarray, shape (L, n, n)
        The continuous-time (or discrete) drift matrix of each letter.
    b : ndarray, shape (L, n)
        The constant drift term of each letter (``B u + D w + c``).
    shared : bool
        True when every letter has the same ``Ad`` (non-switched systems).
    """

    Ad: np.ndarray
    bd: np.ndarray
    A: np.ndarray
    b: np.ndarray
    shared: bool

    def __post_init__(self) -> None:
        freeze_fields(self, ("Ad", "bd", "A", "b"), float)

    @property
    def n_letters(self) -> int:
        return self.bd.shape[0]

    def step(self, Y: np.ndarray, letter: int) -> np.ndarray:
        """Apply letter ``letter`` to states ``Y`` of shape (M, n)."""
        return Y @ self.Ad[letter].T + self.bd[letter]


def letter_names(inputs: Inputs) -> tuple[str, ...]:
    """Return a display name per letter (``c`` or ``c/a``)."""
    if not inputs.n_adversarial:
        return inputs.names
    return tuple(f"{c}/{a}" for c in inputs.names for a in inputs.adversarial_names)


def affine_maps(system: System, inputs: Inputs, tau: float) -> AffineMaps:
    """Exact one-period maps of a linear, affine or switched affine system.

    Parameters
    ----------
    system : System
        Linear-type drift (not :class:`NonlinearDrift`).
    inputs : Inputs
    tau : float
        Sampling time; ignored in discrete time (one step).

    Returns
    -------
    AffineMaps

    Examples
    --------
    >>> import numpy as np
    >>> from shiftsynth.core.spec import Diffusion, Inputs, LinearDrift, System
    >>> sys_ = System("s", "continuous", "s", 1, LinearDrift(np.array([[-1.0]]), np.eye(1), np.zeros(1)), Diffusion("none"))
    >>> m = affine_maps(sys_, Inputs(("a",), np.array([[1.0]])), 1.0)
    >>> round(float(m.Ad[0, 0, 0]), 6), round(float(m.bd[0, 0]), 6)
    (0.367879, 0.632121)
    """
    if isinstance(system.drift, NonlinearDrift):
        raise TypeError("affine_maps needs a linear or switched drift")
    A, b = letter_drifts(system, inputs)
    L = b.shape[0]
    if system.time == "discrete":
        Ad, bd = A.copy(), b.copy()
    else:
        Ad = np.empty_like(A)
        bd = np.empty_like(b)
        # Ad from expm(A tau) once per distinct A, so letters sharing A share Ad bit for bit;
        # bd from the block exponential [[A, b], [0, 0]].
        ad_cache: dict = {}
        for l in range(L):
            key = A[l].tobytes()
            if key not in ad_cache:
                ad_cache[key] = expm(A[l] * tau)
            Ad[l] = ad_cache[key]
            bd[l] = affine_flow(A[l], b[l], tau)[1]
    shared = bool(np.all(Ad == Ad[0]))
    return AffineMaps(Ad, bd, A, b, shared)
