"""JSON documents of the pipeline's results: abstraction, synthesis, closed loop, the whole run (``report.json``)."""

from __future__ import annotations

import platform
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from shiftsynth import __version__
from shiftsynth.core.spec import Spec
from shiftsynth.pipeline.abstract import Abstracted
from shiftsynth.pipeline.synthesize import Synthesized, schedule_word
from shiftsynth.report.check import analysis_json, eps_json
from shiftsynth.report.eps import eps_rows

if TYPE_CHECKING:  # the closed loop (refine, simulation) is imported only by the commands that run it
    from shiftsynth.pipeline.closedloop import ClosedLoop, Loop

__all__ = ["abstraction_summary", "closed_loop_json", "loop_json", "run_json", "solution_json"]


def abstraction_summary(abstracted: Abstracted) -> dict:
    """JSON summary of an abstraction (``abstract --json``)."""
    ab, a = abstracted.abstraction, abstracted.certified.analysis
    rel = abstracted.certified.relation
    return {
        "spec": abstracted.certified.spec.path,
        "N": a.N,
        "n_letters": ab.n_letters,
        "letters": list(ab.letter_names),
        "n_states": ab.n_states,
        "n_transitions": ab.shift.n_transitions,
        "eta": {"exact": a.data["eta"]["exact"], "bound": a.data["eta"]["bound"]},
        "relation": {} if rel is None else {k: v for k, v in rel.to_json().items() if k not in ("P", "P_ranking")},
        "epsilon": ab.epsilon,
        "outputs": abstracted.certified.spec.abstraction.outputs,
        "labelling": ab.labelling,
        "label_counts": {name: ab.count(name) for name in ab.output_props},
        "letter_labels": {
            name: [ab.letter_names[i] for i in np.nonzero(ab.letter_labels & ab.bit(name))[0]]
            for name in ab.prop_names
            if name not in ab.output_props
        },
        "label_notes": ab.label_notes,
        **{k: v for k, v in abstracted.stats.items() if k not in ("n_states", "n_transitions")},
    }


def solution_json(syn: Synthesized, stages: dict | None = None) -> dict:
    """JSON summary of a synthesis run (``synthesize --json``); ``stages`` default to the synthesis stages."""
    sol, spec, aut = syn.solution, syn.spec, syn.automaton
    rel = syn.certified.relation
    doc = {
        "spec": spec.path,
        "realizable": syn.realizable,
        "status": sol.status.value,
        "reason": syn.reason,
        "formula": syn.formula,
        "formula_source": "spec" if spec.specification is not None and syn.formula == spec.specification.formula else "-f",
        "automaton": {k: v for k, v in aut.to_json().items() if k in ("kind", "n_states", "n_sets", "acceptance")},
        "objective": sol.objective,
        "N": syn.certified.N,
        "abstract_states": syn.abstracted.abstraction.n_states,
        **sol.info,
        "initial": syn.initial.to_json(),
        "epsilon": syn.abstracted.abstraction.epsilon,
        "relation": None if rel is None else rel.title,
        "stages": syn.stages if stages is None else stages,
    }
    if sol.schedule is not None:
        doc["schedule"] = sol.schedule.to_json()
        pre, cyc = schedule_word(syn, sol.schedule, sol.initial_state)
        doc["schedule"]["automaton_accepts"] = bool(aut.accepts_lasso(pre, cyc))
        doc["schedule"]["initial_state"] = sol.initial_state
    if sol.preference is not None:
        doc["preference"] = sol.preference.to_json()
    reason = getattr(sol, "reason", None) or (sol.info.get("reason") if isinstance(sol.info, dict) else None)
    if reason:
        doc["reason"] = reason
    doc["eps"] = eps_json(eps_rows(analysis_json(syn.certified.analysis, spec.path), synthesis=doc))
    return doc


def _num(x):
    if x is None:
        return None
    x = float(x)
    return x if np.isfinite(x) else None


def _between(lp) -> dict:
    """Between-sample behaviour of each claimed set (the guarantee is about sampling instants only)."""
    out = {}
    if lp.validation is None and lp.comparison is None:
        return out
    v = lp.validation or lp.comparison
    for s in v.sets:
        st = lp.sim.stats(s.name)
        out[s.name] = {
            "ever_outside": st.ever_outside,
            "ever_outside_sampled": st.ever_outside_sampled,
            "max_between_outside": None if st.between_outside is None else _num(st.between_outside.max()),
            "max_between_excursion": None if st.between_max is None else _num(st.between_max.max()),
            "max_between_mean_excursion": None if st.between_mean_max is None else _num(st.between_mean_max.max()),
            "noise_free_max_sampled": s.noise_free_max_sampled,
            "noise_free_max_between": s.noise_free_max_between,
        }
    return out


def _modes(names, letters, E: int) -> list:
    return [names[int(a) // E] for a in letters]


def loop_json(lp: Loop, spec: Spec) -> dict:
    """One simulated closed loop: what was applied, the statistics, the verdicts."""
    inputs = spec.inputs
    E = max(inputs.n_adversarial, 1)
    doc = {
        "name": lp.name,
        "kind": lp.kind,
        "given": lp.given,
        "description": lp.description,
        "periods": len(lp.letters),
        "runs": lp.sim.runs,
        "seed": lp.sim.seed,
        "substeps": lp.sim.substeps,
        "method": lp.sim.method,
        "modes": _modes(inputs.names, lp.letters, E),
        "environment": None if lp.environment is None else [inputs.adversarial_names[int(e)] for e in lp.environment],
        "automaton_accepts": lp.accepted,
        "claimed_instants": {name: int(mask.sum()) for name, mask in lp.instants.items()},
        "verdict": lp.verdict,
        "validation": None if lp.validation is None else lp.validation.to_json(),
        "validation_lines": [] if lp.validation is None else list(lp.validation.lines()),
        "comparison": None if lp.comparison is None else lp.comparison.to_json(),
        "comparison_lines": [] if lp.comparison is None else list(lp.comparison.lines()),
        "between_samples": _between(lp),
        "mean": lp.sim.mean.tolist(),
        "seconds": lp.seconds,
    }
    if lp.exact is not None:
        doc["exact_mean"] = lp.exact.mean.tolist()
    return doc


def closed_loop_json(cl: ClosedLoop, spec: Spec) -> dict:
    """The closed-loop part of the report."""
    return {
        "guarantee": cl.guarantee.to_json(),
        "controller": cl.controller.to_json(),
        "x0": {"state": cl.x0.tolist(), "source": cl.x0_note},
        "settings": {"runs": cl.runs, "seed": cl.seed, "periods": cl.periods, "substeps": cl.substeps, "z": 3.0},
        "verdict": cl.verdict,
        "simulations": [loop_json(lp, spec) for lp in cl.loops],
    }


def run_json(syn: Synthesized, cl: ClosedLoop | None, *, exit_code: int, line: str, stages: dict, files: Sequence[str] = ()) -> dict:
    """Everything ``shiftsynth run`` knows, JSON-ready (``report.json``)."""
    spec = syn.spec
    analysis = syn.certified.analysis
    doc = {
        "shiftsynth": __version__,
        "python": platform.python_version(),
        "numpy": np.__version__,
        "spec": spec.path,
        "check": analysis_json(analysis, spec.path),
        "abstraction": abstraction_summary(syn.abstracted),
        "synthesis": solution_json(syn, stages),
        "closed_loop": None if cl is None else closed_loop_json(cl, spec),
        "verdict": {
            "certified": analysis_json(analysis, spec.path)["certified"],
            "realizable": syn.solution.realizable,
            "simulation": None if cl is None else cl.verdict,
            "exit_code": exit_code,
            "line": line,
        },
        "stages": stages,
        "files": list(files),
    }
    return doc
