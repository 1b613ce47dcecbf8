"""The pipeline steps after ``check``: automaton, abstraction, related initial state, synthesis.

Shared by ``synthesize``, ``export``, ``verify``, ``run`` and ``simulate``; each
step records its wall time and peak memory.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from shiftsynth.abstractor.memory import StageMeter
from shiftsynth.abstractor.outputs import one_step
from shiftsynth.abstractor.relate import Relatedness, relatedness
from shiftsynth.cli.abstract import abstract_from
from shiftsynth.cli.common import Prepared, prepare
from shiftsynth.errors import SpecError, UnsupportedError

__all__ = ["Synthesized", "automaton_for", "choose_initial", "prefer_mask", "synthesize_spec"]


@dataclass
class Synthesized:
    """Everything from loading a spec to a solved game."""

    prep: Prepared
    built: object
    automaton: object
    solution: object
    initial: dict
    meter: StageMeter = field(default_factory=StageMeter)


def automaton_for(spec, *, formula: str | None = None):
    """Translate the spec's formula (or ``formula``) over its propositions.

    A deterministic automaton when the formula is in the deterministic fragment;
    otherwise, without adversarial modes, a nondeterministic Büchi automaton
    (the controller alone resolves its choices); with adversarial modes the
    translator's refusal (naming the construct) stands.
    """
    from shiftsynth.specs import translate

    text = formula if formula is not None else (spec.specification.formula if spec.specification else None)
    if text is None:
        raise SpecError("the spec has no [specification] formula", path=spec.path)
    try:
        return translate(text, spec.prop_names, deterministic=True)
    except UnsupportedError:
        if spec.inputs.n_adversarial:
            raise
        return translate(text, spec.prop_names, deterministic=False)


def prefer_mask(spec) -> tuple[np.ndarray | None, str]:
    """Controlled modes satisfying ``[specification].prefer`` (a mode or a mode proposition)."""
    s = spec.specification
    if s is None or s.prefer is None:
        return None, ""
    name = s.prefer
    mask = np.zeros(spec.inputs.n_modes, bool)
    if name in spec.inputs.names and name not in spec.prop_names:
        mask[spec.inputs.names.index(name)] = True
        return mask, name
    region = spec.proposition(name).region
    if region.player != "controller":
        raise UnsupportedError(f"prefer = {name!r} refers to adversarial modes; the controller can only prefer its own")
    return region.mask(spec.inputs.n_modes), name


def choose_initial(prep: Prepared, initial_win: np.ndarray) -> dict:
    """The abstract initial state for ``[initial].state``: related by the relation in use and winning.

    Returns a dict with ``state`` (or None), ``covered`` and the reason; when x0 is
    not covered, ``fallback`` names the nearest winning state (used to show a
    schedule, with no guarantee from x0).
    """
    spec, a = prep.spec, prep.analysis
    rel = a.data.get("relation")
    if spec.initial is None:
        win = np.flatnonzero(initial_win)
        return {
            "state": int(win[0]) if win.size else None,
            "covered": None,
            "reason": "no [initial].state: the lowest-indexed winning abstract state is used",
        }
    if rel is None:
        return {
            "state": None,
            "covered": False,
            "reason": "no sound relation is certified, so no abstract state is related to x0",
        }
    onestep = one_step(spec.system, spec.inputs, spec.abstraction.tau)
    if rel.get("name") == "exact_moment_q":
        r = _probabilistic_relatedness(spec, onestep, a.N, rel)
    else:
        r = relatedness(onestep, a.N, spec.initial, rel)
    related = r.related
    good = related & initial_win
    out = {
        "metric": r.metric,
        "threshold": r.threshold,
        "related_states": int(np.count_nonzero(related)),
        "related_winning_states": int(np.count_nonzero(good)),
    }
    eps_req, eps_rel = spec.abstraction.epsilon, rel.get("epsilon")
    certified = eps_rel is not None and (eps_req is None or eps_rel <= eps_req + 1e-15)
    if good.any() and certified:
        idx = np.flatnonzero(good)
        best = int(idx[np.argmin(r.distance[idx])])
        out.update(
            state=best,
            covered=True,
            distance=float(r.distance[best]),
            reason=f"x0 is related (distance {r.distance[best]:.4g} <= {r.threshold:.4g}) to a winning abstract state",
        )
        return out
    idx = np.flatnonzero(initial_win)
    if idx.size == 0:
        out.update(state=None, covered=False, reason="no abstract state is winning")
        return out
    near = int(idx[np.argmin(r.distance[idx])])
    d_near = float(r.distance[near])
    if eps_rel is not None and r.threshold is not None:
        # the precision the relation certifies from x0 itself: the relation's level grown to reach x0
        if r.metric == "P":
            lmin = float(np.linalg.eigvalsh(np.asarray(rel["P"], float))[0])
            out["epsilon_from_x0"] = max(float(np.sqrt(d_near / lmin)), rel.get("epsilon_certified") or eps_rel)
        else:
            out["epsilon_from_x0"] = max(d_near, rel.get("epsilon_certified") or eps_rel)
    if not certified:
        why = f"the relation certifies eps = {eps_rel}, not the requested {eps_req}" if eps_rel is not None else "no certified relation"
    elif related.any():
        why = "x0 is related only to losing abstract states"
    elif r.threshold is None:
        why = f"the relation in use ({rel.get('name')}) offers no test of a concrete initial state"
    else:
        why = f"x0 is related to no abstract state (nearest distance {r.distance.min():.4g} > {r.threshold:.4g})"
    extra = ""
    if "epsilon_from_x0" in out:
        extra = f"; from x0 the relation certifies only eps = {out['epsilon_from_x0']:.4g} (with the nearest winning state)"
    out.update(
        state=None,
        covered=False,
        fallback=near,
        fallback_distance=d_near,
        reason=f"x0 is NOT covered at the requested eps: {why}{extra}",
    )
    return out


def _probabilistic_relatedness(spec, onestep, N: int, rel: dict) -> Relatedness:
    """x0 against the random outputs H_q (exact-moment relation of S_q, linear systems).

    ``E[(x0 - H)^T P (x0 - H)] = (x0 - m)^T P (x0 - m) + tr(P Cov H) <= (x0 - m)^T P (x0 - m) + lambda_max(P) tr(Cov H)``,
    a sound upper bound from the means and the component variances of every output.
    """
    from shiftsynth.abstractor.moments import noise_maps
    from shiftsynth.abstractor.qoutputs import iter_moments

    P = np.asarray(rel["P"], float)
    R = np.linalg.cholesky(P)
    lmax = float(np.linalg.eigvalsh(P)[-1])
    noise = noise_maps(onestep.affine, spec.system.diffusion, spec.abstraction.tau, discrete=spec.system.time == "discrete")
    out = np.empty(onestep.n_letters**N)
    x0 = np.asarray(spec.initial, float)
    for start, mean, var in iter_moments(onestep, noise, np.asarray(rel["x_s"], float), N):
        dR = (mean - x0) @ R
        out[start : start + len(mean)] = np.sum(dR * dR, axis=1) + lmax * var.sum(axis=1)
    return Relatedness(out, rel.get("level"), "P")


def synthesize_spec(
    path: str, args=None, *, keep_outputs: bool = False, formula: str | None = None, on_stage=None
) -> Synthesized:
    """Load, certify, analyse, abstract, translate and solve a spec file.

    ``on_stage(text)``, when given, is called as each stage starts (for a status line).
    """
    from shiftsynth.solvers.synthesis import synthesize

    tell = on_stage or (lambda text: None)
    meter = StageMeter()
    tell("check: certificate and bisimulation conditions")
    with meter.stage("check"):
        prep = prepare(path, args)
    spec = prep.spec
    tell("translate: formula to a deterministic automaton")
    with meter.stage("translate"):
        aut = automaton_for(spec, formula=formula)
    tell(f"abstract: {spec.inputs.n_letters}^{prep.analysis.N} symbolic states")
    with meter.stage("abstract"):
        built = abstract_from(prep, keep_outputs=keep_outputs)
    if not hasattr(aut, "delta"):  # nondeterministic Büchi: emptiness check with a lasso
        tell("solve: emptiness of the product with a nondeterministic Büchi automaton")
        return _synthesize_nba(prep, built, aut, meter)
    tell("solve: the game on the product with the automaton")
    with meter.stage("solve"):
        from shiftsynth.solvers.synthesis import solve_only

        first = solve_only(built.abstraction, aut)
    tell("relate x0 to an abstract state")
    with meter.stage("refine initial state"):
        initial = choose_initial(prep, first.initial_win)
    mask, name = prefer_mask(spec)
    x0 = initial.get("state") if initial.get("state") is not None else initial.get("fallback")
    tell("strategy, schedule and preferred input")
    with meter.stage("strategy and schedule"):
        sol = synthesize(built.abstraction, aut, prefer=mask, prefer_name=name, initial_state=x0, solved=first)
    return Synthesized(prep, built, aut, sol, initial, meter)


def _synthesize_nba(prep, built, nba, meter) -> Synthesized:
    from shiftsynth.core.solution import Solution, Status
    from shiftsynth.solvers.emptiness import nba_emptiness

    with meter.stage("solve"):
        res = nba_emptiness(built.abstraction, nba)
    with meter.stage("refine initial state"):
        initial = choose_initial(prep, res.winning)
    x0 = initial.get("state") if initial.get("state") is not None else initial.get("fallback")
    with meter.stage("strategy and schedule"):
        if x0 is not None and res.winning[x0]:
            res = nba_emptiness(built.abstraction, nba, x0=x0)
    status = Status.REALIZABLE if res.nonempty else Status.UNREALIZABLE
    info = {
        "automaton_states": nba.n_states,
        "automaton_states_kept": nba.n_states,
        "arena_states": res.info["product_states"],
        "winning_states": int(np.count_nonzero(res.winning)),
        "initial_winning_states": int(np.count_nonzero(res.winning)),
        "iterations": {"components": res.info["components"]},
        "seconds": {},
    }
    sol = Solution(status, "nondeterministic-buchi", res.winning, None, None, res.schedule, res.x0, info)
    return Synthesized(prep, built, nba, sol, initial, meter)
