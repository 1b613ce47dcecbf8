"""From a spec to a solved game: certify, translate, abstract, solve, choose the initial state, extract a strategy."""

from __future__ import annotations

import logging
from collections.abc import Iterable
from contextlib import ExitStack
from dataclasses import dataclass
from typing import Any

import numpy as np

from shiftsynth.core.abstraction import Abstraction
from shiftsynth.core.automaton import DeterministicAutomaton, NondeterministicBuchi
from shiftsynth.core.formula import Formula
from shiftsynth.core.memory import StageMeter
from shiftsynth.core.solution import Solution, Status
from shiftsynth.core.spec import Spec
from shiftsynth.core.strategy import Schedule
from shiftsynth.dynamics.outputs import KeptOutputs, kept_outputs
from shiftsynth.errors import SpecError, UnsupportedError
from shiftsynth.ltl import translate as _translate
from shiftsynth.pipeline.abstract import Abstracted, abstract
from shiftsynth.pipeline.backend import Distributed, open_backend
from shiftsynth.pipeline.guards import check_synthesis
from shiftsynth.pipeline.initial import InitialChoice, choose_initial
from shiftsynth.pipeline.prepare import Certified, SpecSource, certify
from shiftsynth.pipeline.progress import SILENT, Progress
from shiftsynth.solvers.emptiness import nba_emptiness
from shiftsynth.solvers.product import trace_letters
from shiftsynth.solvers.synthesis import solve_only
from shiftsynth.solvers.synthesis import synthesize as _solve_and_extract
from shiftsynth.specs import parse_formula

logger = logging.getLogger(__name__)

__all__ = ["Automaton", "Synthesized", "automaton_for", "prefer_mask", "schedule_word", "synthesize", "translate", "unrealizable_reason"]

#: what :func:`translate` returns
Automaton = DeterministicAutomaton | NondeterministicBuchi


def translate(formula: str | Formula | Spec, props: Iterable[str] | None = None, *, deterministic: bool = True) -> Automaton:
    """Translate an LTL formula (text, AST, or a spec's ``[specification]``) into an automaton.

    Parameters
    ----------
    formula : str, Formula or Spec
    props : iterable of str, optional
        The propositions, bit ``i`` of a letter is ``props[i]`` (default: those of
        the formula in order of appearance; a spec's ``[propositions]``).
    deterministic : bool
        See :func:`shiftsynth.ltl.translate`.

    Returns
    -------
    DeterministicAutomaton or NondeterministicBuchi

    Examples
    --------
    >>> aut = translate("G F a & G F b", ("a", "b"))
    >>> aut.kind, aut.n_states
    ('generalized-buchi', 1)
    """
    from shiftsynth.core.formula import formula_props

    if isinstance(formula, Spec):
        spec = formula
        if spec.specification is None:
            raise SpecError("the spec has no [specification] formula", path=spec.path)
        props = spec.prop_names if props is None else props
        formula = parse_formula(spec.specification.formula, props, path=spec.path, line=spec.specification.line)
    elif isinstance(formula, str):
        formula = parse_formula(formula, None if props is None else tuple(props))
    props = formula_props(formula) if props is None else tuple(props)
    return _translate(formula, props, deterministic=deterministic)


def automaton_for(spec: Spec, *, formula: str | None = None) -> Automaton:
    """Translate the spec's formula (or ``formula``) over its propositions.

    A deterministic automaton when the formula is in the deterministic fragment;
    otherwise, without adversarial modes, a nondeterministic Büchi automaton
    (the controller alone resolves its choices); with adversarial modes the
    translator's refusal (naming the construct) stands.
    """
    text = formula if formula is not None else (spec.specification.formula if spec.specification else None)
    if text is None:
        raise SpecError("the spec has no [specification] formula", path=spec.path)
    try:
        return translate(text, spec.prop_names, deterministic=True)
    except UnsupportedError:
        if spec.inputs.n_adversarial:
            raise
        return translate(text, spec.prop_names, deterministic=False)


def prefer_mask(spec: Spec) -> tuple[np.ndarray | None, str]:
    """Controlled modes satisfying ``[specification].prefer`` (a mode or a mode proposition), and its name."""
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


@dataclass(frozen=True, slots=True, eq=False, kw_only=True)
class Synthesized:
    """Everything from loading a spec to a solved game.

    Parameters
    ----------
    abstracted : Abstracted
        The certified spec and its abstraction.
    automaton : DeterministicAutomaton or NondeterministicBuchi
    formula : str
        The formula solved (the spec's, or the one given instead).
    solution : Solution
    initial : InitialChoice
    stages : dict
        Wall time and peak memory per stage (JSON-ready).
    """

    abstracted: Abstracted
    automaton: Automaton
    formula: str
    solution: Solution
    initial: InitialChoice
    stages: dict

    @property
    def certified(self) -> Certified:
        """The certified spec."""
        return self.abstracted.certified

    @property
    def spec(self) -> Spec:
        """The spec (with overrides applied)."""
        return self.abstracted.certified.spec

    @property
    def realizable(self) -> bool:
        """Whether the specification is realizable: some abstract state wins, and, with ``[initial].state``,
        x0 is not related only to losing abstract states (position 0 is x0 itself)."""
        return self.solution.realizable and self.initial.from_x0 is not False

    @property
    def reason(self) -> str:
        """Why the answer is negative (empty when realizable), naming the cause where one is visible."""
        if not self.solution.realizable:
            return unrealizable_reason(self.abstracted.abstraction, self.automaton, self.solution)
        if self.initial.from_x0 is False:
            return self.initial.reason
        return ""


def synthesize(
    source: SpecSource | Certified,
    *,
    formula: str | None = None,
    keep_outputs: bool = False,
    progress: Progress = SILENT,
    meter: StageMeter | None = None,
    **overrides: Any,
) -> Synthesized:
    """Certify, abstract, translate and solve a spec; choose the initial state; extract strategy and schedule.

    Parameters
    ----------
    source : str, Path, Spec or Certified
    formula : str, optional
        Solve this LTL formula instead of the spec's.
    keep_outputs : bool
        Keep every output of the abstraction in memory.
    progress : Progress
    meter : StageMeter, optional
        Records wall time and peak memory per stage (a new one by default).
    **overrides
        See :func:`shiftsynth.load_spec`.

    Returns
    -------
    Synthesized

    Examples
    --------
    >>> import shiftsynth
    >>> r = shiftsynth.synthesize("examples/traffic_noisefree.toml")  # doctest: +SKIP
    >>> r.realizable  # doctest: +SKIP
    True
    """
    meter = StageMeter() if meter is None else meter
    # check's output pass, the labels and the test of x0 sweep the same outputs: the pass is kept until x0's test
    with kept_outputs() as kept:
        return _synthesize(source, formula, keep_outputs, progress, meter, overrides, kept)


def _synthesize(
    source: SpecSource | Certified, formula: str | None, keep_outputs: bool, progress: Progress, meter: StageMeter, overrides: dict, kept: KeptOutputs
) -> Synthesized:
    progress.stage("check: certificate and bisimulation conditions")
    with meter.stage("check"):
        cert = source if isinstance(source, Certified) else certify(source, **overrides)
    spec = cert.spec
    progress.stage("translate: formula to a deterministic automaton")
    with meter.stage("translate"):
        aut = automaton_for(spec, formula=formula)
    text = formula if formula is not None else spec.specification.formula
    check_synthesis(spec.inputs.n_letters, cert.N, aut.n_states, len(spec.propositions), spec=spec, overrides=overrides)
    with ExitStack() as cluster:
        backend = _open_backend(spec, meter, progress, cluster)
        progress.stage(f"abstract: {spec.inputs.n_letters}^{cert.N} symbolic states")
        with meter.stage("abstract"):
            ab = abstract(cert, keep_outputs=keep_outputs, progress=progress, run=None if backend is None else backend.map)
        if isinstance(aut, NondeterministicBuchi):
            if backend is not None:
                logger.warning("the %s backend solves games of deterministic automata; this emptiness check runs in this process", spec.run.backend)
            progress.stage("solve: emptiness of the product with a nondeterministic Büchi automaton")
            sol, initial = _solve_nba(ab, aut, meter)
            return Synthesized(abstracted=ab, automaton=aut, formula=text, solution=sol, initial=initial, stages=meter.to_json())
        progress.stage("solve: the game on the product with the automaton")
        logger.info("plan: product of %d automaton states x %s abstract states (implicit arena)", aut.n_states, f"{ab.abstraction.n_states:,}")
        with meter.stage("solve"):
            first = solve_only(ab.abstraction, aut, arena_factory=None if backend is None else backend.arena)
        progress.stage("relate x0 to an abstract state")
        with meter.stage("refine initial state"):
            initial = choose_initial(cert, first.initial_win, ab.abstraction)
        kept.clear()
        mask, name = prefer_mask(spec)
        progress.stage("strategy, schedule and preferred input")
        with meter.stage("strategy and schedule"):  # the preference values too run on the backend's workers
            sol = _solve_and_extract(ab.abstraction, aut, prefer=mask, prefer_name=name, initial_state=initial.start, solved=first)
    return Synthesized(abstracted=ab, automaton=aut, formula=text, solution=sol, initial=initial, stages=meter.to_json())


def _open_backend(spec: Spec, meter: StageMeter, progress: Progress, stack: ExitStack) -> Distributed | None:
    """The backend of ``spec.run``, open until ``stack`` closes (None for ``local``; a Dask cluster is started)."""
    if spec.run.backend == "local":
        return None
    progress.stage(f"start the {spec.run.backend} backend")
    with meter.stage("start backend"):
        return stack.enter_context(open_backend(spec.run))


def _solve_nba(ab: Abstracted, nba: NondeterministicBuchi, meter: StageMeter) -> tuple[Solution, InitialChoice]:
    with meter.stage("solve"):
        res = nba_emptiness(ab.abstraction, nba)
    with meter.stage("refine initial state"):
        initial = choose_initial(ab.certified, res.winning, ab.abstraction)
    x0 = initial.start
    with meter.stage("strategy and schedule"):
        if x0 is not None and res.winning[x0]:
            res = nba_emptiness(ab.abstraction, nba, x0=x0)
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
    return sol, initial


def unrealizable_reason(ab: Abstraction, aut: Automaton, solution: Solution) -> str:
    """Why no abstract state wins: propositions of the formula labelled on no (or every) state, the losing start.

    Examples
    --------
    ``far`` labels no state of a 2-state abstraction, so ``F far`` loses everywhere:

    >>> from shiftsynth.core.shift import ShiftSystem
    >>> from shiftsynth.solvers.synthesis import synthesize as solve
    >>> ab = Abstraction(ShiftSystem(2, 1), ("far",), np.zeros(2, np.uint8), np.zeros(2, np.uint8))
    >>> aut = translate("F far", ("far",))
    >>> print(unrealizable_reason(ab, aut, solve(ab, aut)))
    not realizable: `far` labels 0 of 2 abstract states; no abstract state wins from the automaton's initial state
    """
    parts = []
    for p in aut.prop_names:
        if p in ab.output_props:
            k = ab.count(p)
            if k in (0, ab.n_states):
                parts.append(f"`{p}` labels {k:,} of {ab.n_states:,} abstract states")
        elif not (ab.letter_labels & ab.bit(p)).any():
            parts.append(f"`{p}` labels none of the {ab.n_letters} inputs")
    parts.append("no abstract state wins from the automaton's initial state")
    return "not realizable: " + "; ".join(parts)


def schedule_word(syn: Synthesized, schedule: Schedule, x0: int) -> tuple[list[int], list[int]]:
    """Automaton letters read along ``schedule`` from abstract state ``x0``, as a lasso ``(prefix, cycle)``.

    Position ``k`` is ``out(x_k) | mode(a_k)``; from position ``len(prefix) + N`` on both the
    input and the shift state repeat with the period.
    """
    ab = syn.abstracted.abstraction
    p, c, N = len(schedule.prefix), len(schedule.period), ab.shift.N
    word = trace_letters(ab, syn.automaton.prop_names, int(x0), schedule.letters(p + N + c))
    return word[: p + N], word[p + N :]
