"""The abstract initial state for a concrete x0: related by the relation in use and winning.

Position 0 of the trace is x0 itself (``docs/synthesis.md``), so a winning abstract state must carry
the labels the formula needs at position 0; when every abstract state related to x0 loses, the
specification is *not realizable from x0*, and :func:`choose_initial` names the output proposition
that fails there when one is visible (e.g. ``x0 is 0.679 outside `safe` in x5, more than eps = 0.5``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from shiftsynth.abstractor.montecarlo import lipschitz_constants
from shiftsynth.core.abstraction import Abstraction
from shiftsynth.core.relation import RelationKind
from shiftsynth.dynamics.outputs import one_step
from shiftsynth.pipeline.prepare import Certified
from shiftsynth.theory.coverage import Scan, relatedness
from shiftsynth.theory.initial_mc import monte_carlo_relatedness

__all__ = ["InitialChoice", "choose_initial"]


@dataclass(frozen=True, slots=True, kw_only=True)
class InitialChoice:
    """Which abstract state refinement starts from, and why.

    Parameters
    ----------
    state : int or None
        The abstract initial state (related to x0 and winning), or None.
    covered : bool or None
        Whether x0 is covered at the requested precision (None: no ``[initial].state``).
    reason : str
    metric : {"P", "inf"} or None
        How x0 was compared with the outputs (None when no relation was tested).
    threshold : float or None
        Related when the distance is at most this.
    related_states, related_winning_states : int or None
    distance : float or None
        Distance of x0 to the chosen state's output.
    epsilon_from_x0 : float or None
        The precision the relation certifies from x0 itself, with the nearest winning state, when x0 is not covered.
    fallback : int or None
        The nearest winning state when x0 is not covered (its schedule is shown, with no guarantee from x0).
    fallback_distance : float or None
    from_x0 : bool or None
        False when x0 is related only to losing abstract states (not realizable from x0); True when
        it is related to a winning one; None when untested (no ``[initial].state``, no relation, or
        x0 related to no abstract state).
    failing_proposition : str or None
        With ``from_x0`` False: the output proposition whose value at position 0 no winning
        abstract state shares with the states related to x0, when there is one.
    confidence : float or None
        For the Monte Carlo test of S_q relations of nonlinear systems: the confidence (a sound
        lower bound) that x0 is related to the chosen state; None for the exact tests.
    """

    state: int | None
    covered: bool | None
    reason: str
    metric: str | None = None
    threshold: float | None = None
    related_states: int | None = None
    related_winning_states: int | None = None
    distance: float | None = None
    epsilon_from_x0: float | None = None
    fallback: int | None = None
    fallback_distance: float | None = None
    from_x0: bool | None = None
    failing_proposition: str | None = None
    confidence: float | None = None

    @property
    def start(self) -> int | None:
        """The state a schedule is built from: the chosen one, else the fallback."""
        return self.state if self.state is not None else self.fallback

    def to_json(self) -> dict:
        """JSON-ready dictionary (``initial`` in ``synthesize --json``)."""
        out = {"state": self.state, "covered": self.covered, "reason": self.reason}
        if self.metric is not None:
            out.update(
                metric=self.metric,
                threshold=self.threshold,
                related_states=self.related_states,
                related_winning_states=self.related_winning_states,
            )
        for name in ("distance", "epsilon_from_x0", "fallback", "fallback_distance", "from_x0", "failing_proposition", "confidence"):
            value = getattr(self, name)
            if value is not None:
                out[name] = value
        return out


def choose_initial(certified: Certified, initial_win: np.ndarray, abstraction: Abstraction | None = None) -> InitialChoice:
    """The abstract initial state for ``[initial].state``: related by the relation in use and winning.

    Parameters
    ----------
    certified : Certified
    initial_win : ndarray of bool, shape (n_states,)
        Abstract states winning with the automaton's initial state.
    abstraction : Abstraction, optional
        Its labels name the proposition that fails at position 0 when x0 is related only to losing states.

    Returns
    -------
    InitialChoice
        When x0 is not covered, ``fallback`` names the nearest winning state.
    """
    spec, rel = certified.spec, certified.relation
    if spec.initial is None:
        win = np.flatnonzero(initial_win)
        return InitialChoice(
            state=int(win[0]) if win.size else None,
            covered=None,
            reason="no [initial].state: the lowest-indexed winning abstract state is used",
        )
    if rel is None:
        return InitialChoice(state=None, covered=False, reason="no sound relation is certified, so no abstract state is related to x0")
    r = _relatedness(certified)
    s = r.scan(initial_win)  # one chunked pass: no float array over all states is kept
    tested: dict[str, Any] = {
        "metric": r.metric,
        "threshold": r.threshold,
        "related_states": s.n_related,
        "related_winning_states": s.n_related_winning,
    }
    eps_req, eps_rel = spec.abstraction.epsilon, rel.epsilon
    certified_eps = eps_rel is not None and (eps_req is None or eps_rel <= eps_req + 1e-15)
    if s.best is not None and certified_eps:
        best = s.best.state
        why = f"x0 is related (distance {s.best.distance:.4g} <= {r.threshold:.4g}) to a winning abstract state"
        conf = r.confidence(best) if hasattr(r, "confidence") else None
        if conf is not None:
            why += f" (Monte Carlo over {r.samples:,} samples: confidence at least {conf:.4g})"
        # the relation grown (or shrunk) to x0 itself: a tighter, still sound, guarantee along the run from x0
        eps_x0 = _epsilon_from_x0(rel, r, s.best.distance) if conf is None and r.metric in ("P", "tube") else None
        return InitialChoice(
            state=best, covered=True, distance=s.best.distance, reason=why, from_x0=True, confidence=conf, epsilon_from_x0=eps_x0, **tested
        )
    if s.nearest_winning is None:
        return InitialChoice(state=None, covered=False, reason="no abstract state is winning", **tested)
    if s.nearest_related is not None and certified_eps:
        return _losing(spec, abstraction, s, initial_win, float(eps_rel), tested)
    near, d_near = s.nearest_winning.state, s.nearest_winning.distance
    eps_x0 = _epsilon_from_x0(rel, r, d_near)
    if not certified_eps:
        why = f"the relation certifies eps = {eps_rel:.4g}, not the requested {eps_req:g}" if eps_rel is not None else "no certified relation"
    elif r.threshold is None:
        why = f"the relation in use ({rel.name}) offers no test of a concrete initial state"
    else:
        assert s.nearest is not None
        why = f"x0 is related to no abstract state (nearest distance {s.nearest.distance:.4g} > {r.threshold:.4g})"
    extra = "" if eps_x0 is None else f"; from x0 the relation certifies only eps = {eps_x0:.4g} (with the nearest winning state)"
    return InitialChoice(
        state=None,
        covered=False,
        fallback=near,
        fallback_distance=d_near,
        epsilon_from_x0=eps_x0,
        reason=f"x0 is NOT covered at the requested eps: {why}{extra}",
        **tested,
    )


def _relatedness(certified: Certified):
    """The exact test of x0 (coverage) or, for S_q relations of nonlinear systems, the Monte Carlo one."""
    spec, rel, N = certified.spec, certified.relation, certified.analysis.N
    assert rel is not None and spec.initial is not None  # checked by choose_initial
    params = spec.abstraction
    if rel.kind in (RelationKind.THEOREM3, RelationKind.THEOREM4) and not spec.system.is_linear:
        substeps = int(min(max(one_step(spec.system, spec.inputs, params.tau).substeps, 10), 50))  # as the labels
        L_x, Z = lipschitz_constants(spec.system, spec.inputs, params.domain)
        return monte_carlo_relatedness(
            spec.system, spec.inputs, params.tau, N, spec.initial, rel, samples=params.samples, seed=params.seed, substeps=substeps, L_x=L_x, Z=Z
        )
    return relatedness(spec.system, spec.inputs, params.tau, N, spec.initial, rel)


def _losing(spec, ab, s: Scan, initial_win, eps: float, tested: dict) -> InitialChoice:
    """x0 is related only to losing abstract states: not realizable from x0, with the failing proposition."""
    assert s.nearest_related is not None
    name, text = _position0(spec, ab, s.related, initial_win, eps) if ab is not None else (None, None)
    why = text or "every abstract state related to x0 loses"
    return InitialChoice(
        state=None,
        covered=True,
        reason=f"not realizable from x0: {why}",
        distance=s.nearest_related.distance,
        from_x0=False,
        failing_proposition=name,
        **tested,
    )


def _position0(spec, ab: Abstraction, related: np.ndarray, initial_win: np.ndarray, eps: float) -> tuple[str | None, str | None]:
    """An output proposition that every winning state has one way and every state related to x0 the other."""
    x0 = np.asarray(spec.initial, float)
    for name in ab.output_props:
        has = (ab.state_labels & ab.bit(name)) != 0
        need = np.unique(has[initial_win])
        if need.size != 1 or (has[related] == need[0]).any():
            continue
        region = spec.proposition(name).region
        if need[0]:
            d = float(region.dist_lower(x0))
            return name, f"x0 is {d:.3g} outside `{name}`{_coordinate(region, x0)}, more than eps = {eps:.3g}" if d > eps else (
                f"no abstract state related to x0 carries `{name}` (x0 is {d:.3g} outside it), which every winning state has at position 0"
            )
        d = float(region.depth_lower(x0))
        return name, f"x0 is {d:.3g} inside `{name}`, while the formula needs `!{name}` at position 0"
    return None, None


def _coordinate(region, x0: np.ndarray) -> str:
    """`` in x5`` for a box: the coordinate farthest outside (1-based)."""
    lo, hi = getattr(region, "lo", None), getattr(region, "hi", None)
    if lo is None or hi is None:
        return ""
    gap = np.maximum(lo - x0, x0 - hi)
    return f" in x{int(np.argmax(gap)) + 1}"


def _epsilon_from_x0(rel, r, d_near: float) -> float | None:
    """The precision the relation certifies from x0 paired with a state at distance ``d_near`` (None without a test).

    Quadratic relations: the level set ``R_c`` is invariant for every ``c >= c*``, so from x0 the run keeps
    ``E[e^T P e] <= max(d, c*)``; the tube: the tube bound from x0 itself. Never below the certified eps.
    """
    if rel.epsilon is None or r.threshold is None:
        return None
    floor = rel.epsilon_certified or rel.epsilon
    if r.metric == "P":
        lmin = float(np.linalg.eigvalsh(np.asarray(rel.P, float))[0])
        return max(float(np.sqrt(d_near / lmin)), floor)
    return max(d_near, floor)
