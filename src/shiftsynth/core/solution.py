"""The result of synthesis: status, winning region, strategy, preference objective."""

from __future__ import annotations

import enum
from dataclasses import dataclass, field

import numpy as np

from shiftsynth.core._arrays import freeze_fields
from shiftsynth.core.strategy import Schedule, Strategy

__all__ = ["Preference", "Solution", "Status"]


class Status(enum.Enum):
    """Realizability (a status, not an exception)."""

    REALIZABLE = "realizable"
    UNREALIZABLE = "unrealizable"


@dataclass(frozen=True, slots=True)
class Preference:
    """The preferred-input objective: achieved long-run frequency and an upper bound.

    Parameters
    ----------
    proposition : str
    achieved : float or None
        Frequency of preferred inputs along the chosen schedule's period.
    upper_bound : float
        No winning play from the initial state has a larger long-run frequency.
    horizon : int
        Value-iteration horizon behind the bound.
    patience : int
        Patience of the chosen strategy (steps allowed before pursuing acceptance).
    explanation : str
    tried : tuple of (int, float)
        Frequency achieved for each patience tried.
    """

    proposition: str
    achieved: float | None
    upper_bound: float
    horizon: int
    patience: int
    explanation: str = ""
    tried: tuple = ()

    def to_json(self) -> dict:
        return {
            "proposition": self.proposition,
            "achieved": self.achieved,
            "upper_bound": self.upper_bound,
            "horizon": self.horizon,
            "patience": self.patience,
            "explanation": self.explanation,
            "tried": [list(t) for t in self.tried],
        }


@dataclass(frozen=True, slots=True, eq=False)
class Solution:
    """What :func:`shiftsynth.solvers.synthesize` returns.

    Parameters
    ----------
    status : Status
        Realizable when some shift state wins together with the automaton's initial state.
    objective : str
        Automaton kind solved (``safety``, ``buchi``, ``generalized-buchi``, ``co-buchi``, ``parity``).
    initial_win : ndarray of bool, shape (n_x,)
        Shift states winning together with the automaton's initial state.
    strategy : Strategy or None
        Holds the whole winning region (see :meth:`winning_states`); None for a
        nondeterministic automaton (emptiness check: only a lasso schedule).
    preference : Preference or None
    schedule : Schedule or None
        For controller-only games from a given initial state: the ultimately
        periodic input sequence to apply (the strategy's, or a better lasso).
    initial_state : int or None
        The shift state the schedule starts from.
    info : dict
        Sizes, iteration counts, timings (JSON-ready).
    """

    status: Status
    objective: str
    initial_win: np.ndarray
    strategy: Strategy | None
    preference: Preference | None = None
    schedule: Schedule | None = None
    initial_state: int | None = None
    info: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        freeze_fields(self, ("initial_win",), bool)

    @property
    def realizable(self) -> bool:
        return self.status is Status.REALIZABLE

    def winning_states(self) -> np.ndarray:
        """Boolean array over product states ``(q, x)`` (big-endian shift index), shape (n_q, n_x)."""
        st = self.strategy
        n_x = st.L**st.N
        bits = np.unpackbits(np.ascontiguousarray(st.win).view(np.uint8), axis=1, count=n_x, bitorder="little").view(bool)
        # little-endian digit order -> big-endian: perm[y] = x
        perm = np.zeros(1, np.int64)
        for k in range(1, st.N + 1):
            perm = (perm[:, None] + np.arange(st.L, dtype=np.int64)[None, :] * st.L ** (k - 1)).reshape(-1)
        out = np.empty_like(bits)
        out[:, perm] = bits
        return out
