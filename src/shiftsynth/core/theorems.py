"""Result types of the parameter engine (what ``shiftsynth check`` reports).

Each bisimulation condition is evaluated "sound" (the corrected formulas of
THEORY.md) and, where the paper prints one, "as printed". A result carries
all its terms so that a report can show why a condition holds or fails.
"""

from __future__ import annotations

from dataclasses import dataclass, field

__all__ = ["Analysis", "Reading", "TheoremResult"]


@dataclass(frozen=True, slots=True)
class Reading:
    """One evaluation of a condition.

    Parameters
    ----------
    applicable : bool
        True when the condition certifies the requested precision at some N
        (or, without a requested precision, certifies some finite precision).
    N : int or None
        Smallest horizon meeting the requested precision (None if none up to ``max_N``).
    epsilon : float or None
        Precision certified at the analysed horizon (None when the condition
        cannot hold for any precision).
    floor : float or None
        A lower bound on the precision this condition can certify at any N.
    reason : str
        Why the condition fails, or what its guarantee means.
    terms : dict
        Every term of the condition (name -> value).
    label : str
        Which reading this is (for readings that differ only in a choice).
    """

    applicable: bool
    N: int | None
    epsilon: float | None
    floor: float | None = None
    reason: str = ""
    terms: dict = field(default_factory=dict)
    label: str = ""

    def to_json(self) -> dict:
        """JSON-ready dictionary."""
        return {
            "applicable": self.applicable,
            "N": self.N,
            "epsilon": self.epsilon,
            "floor": self.floor,
            "reason": self.reason,
            "label": self.label,
            "terms": dict(self.terms),
        }


@dataclass(frozen=True, slots=True)
class TheoremResult:
    """A condition of the paper (or THEORY.md 4b), sound and as printed.

    Parameters
    ----------
    name : str
        ``exact_moment``, ``theorem1`` ... ``theorem4``, ``corollary1``, ``corollary2``.
    title : str
    abstraction : {"noise-free", "probabilistic"}
        Which symbolic model the condition is about (Sbar_q or S_q).
    relation : str
        The relation R it certifies, in words.
    sound : Reading
    as_printed : tuple of Reading
        The paper's printed formula under each reading (empty if not printed).
    """

    name: str
    title: str
    abstraction: str
    relation: str
    sound: Reading
    as_printed: tuple = ()

    def to_json(self) -> dict:
        """JSON-ready dictionary (the sound reading at top level)."""
        out = self.sound.to_json()
        out.update(
            title=self.title,
            abstraction=self.abstraction,
            relation=self.relation,
            as_printed=[r.to_json() for r in self.as_printed],
        )
        return out


@dataclass(frozen=True, slots=True)
class Analysis:
    """Everything ``shiftsynth check`` computes for one spec.

    Parameters
    ----------
    N : int
        The analysed horizon.
    epsilon_requested : float or None
    theorems : dict of str to TheoremResult
    in_use : str or None
        Name of the condition that defines the relation used downstream.
    data : dict
        Certificate, eta, criterion, sizes, initial-state coverage (JSON-ready).
    notes : tuple of str
    """

    N: int
    epsilon_requested: float | None
    theorems: dict
    in_use: str | None
    data: dict
    notes: tuple = ()

    @property
    def epsilon(self) -> float | None:
        """Certified precision of the relation in use at N."""
        if self.in_use is None:
            return None
        return self.theorems[self.in_use].sound.epsilon
