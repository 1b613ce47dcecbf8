"""Result types of the parameter engine (what ``shiftsynth check`` reports).

Each bisimulation condition is evaluated "sound" (the corrected formulas of
docs/theory.md) and, where the paper prints one, "as printed". A result carries
all its terms so that a report can show why a condition holds or fails.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from shiftsynth.core.relation import Relation

__all__ = ["Analysis", "Reading", "TheoremResult", "certified_verdict", "format_number"]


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
    """A condition of the paper (or the exact-moment condition of docs/theory.md), sound and as printed.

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
    relation : Relation or None
        The relation in use (None when no sound condition certifies one).
    notes : tuple of str
    """

    N: int
    epsilon_requested: float | None
    theorems: dict
    in_use: str | None
    data: dict
    relation: Relation | None = None
    notes: tuple = ()

    @property
    def epsilon(self) -> float | None:
        """Certified precision of the relation in use at N."""
        if self.in_use is None:
            return None
        return self.theorems[self.in_use].sound.epsilon


def format_number(x: object, digits: int = 4) -> str:
    """A number as reports print it: ``-`` for None, ``yes``/``no``, ``1,234``, ``0.0123``, ``inf``.

    Examples
    --------
    >>> format_number(None), format_number(True), format_number(43046721), format_number(0.012345678), format_number(float("inf"))
    ('-', 'yes', '43,046,721', '0.01235', 'inf')
    """
    if x is None:
        return "-"
    if isinstance(x, bool | np.bool_):
        return "yes" if x else "no"
    if isinstance(x, int | np.integer):
        return f"{x:,}"
    if isinstance(x, float | np.floating):
        return f"{x:.{digits}g}" if math.isfinite(x) else "inf"
    return str(x)


_g = format_number


def certified_verdict(a: Analysis) -> tuple[bool, str]:
    """Return ``(certified, one-line verdict)``: whether the requested precision is certified, and the numbers."""
    eps_req = a.epsilon_requested
    if a.in_use is None:
        return False, "no sound condition certifies any precision for this system"
    res = a.theorems[a.in_use].sound
    eps = res.epsilon
    if a.relation is not None and a.relation.delta is not None and eps is not None:
        eps = eps + a.relation.delta  # S_q: relation precision plus the label inflation
    if eps_req is None and eps is None:  # a relation asked for by name that certifies nothing here
        reason = f": {res.reason}" if res.reason else ""
        return False, f"NOT certified: {a.theorems[a.in_use].title} certifies no precision at N = {a.N}{reason}"
    if eps_req is None:
        return True, f"certified: eps = {_g(eps)} at N = {a.N} by {a.theorems[a.in_use].title}"
    if eps is not None and eps <= eps_req:
        return True, f"certified: eps = {_g(eps)} <= {eps_req:g} at N = {a.N} by {a.theorems[a.in_use].title}"
    line = f"NOT certified: eps = {eps_req:g} is not met at N = {a.N}; the smallest sound eps here is {_g(eps)} ({a.theorems[a.in_use].title})"
    floor = _floor(a)
    if floor is not None and floor > eps_req:
        kind = a.theorems[a.in_use].abstraction
        line += f"; no N can certify it with {kind} outputs (every sound condition's floor is >= {_g(floor)})"
    return False, line


def _floor(a: Analysis) -> float | None:
    """Least precision any sound condition on the in-use abstraction can certify at any N.

    Conditions that cannot hold on this system (no precision at all, or the
    corollaries on a stochastic system) do not count;
    one condition whose floor is unknown makes the answer unknown (None).
    """
    kind = a.theorems[a.in_use].abstraction
    noisy = a.data.get("system", {}).get("noise", "none") != "none"
    floors = []
    for name, t in a.theorems.items():
        if t.abstraction != kind or (t.sound.epsilon is None and not t.sound.applicable):
            continue
        if noisy and name.startswith("corollary"):  # about the noise-free system, not this one
            continue
        if t.sound.floor is None:
            return None
        floors.append(t.sound.floor)
    return min(floors) if floors else None
