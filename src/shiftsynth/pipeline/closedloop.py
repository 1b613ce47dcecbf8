"""Refinement and the closed loop: controller, guarantee from x0, Monte Carlo simulation, validation.

After synthesis: refine the solution into a controller, decide the precision the
simulation is compared with (the guarantee that applies from x0), simulate the
controller (with adversarial modes: under random environment sequences and a
greedy boundary-seeking one), simulate any given schedules beside it, and
validate every simulation at the instants where the abstraction claims a set.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

import numpy as np

from shiftsynth.core.controller import FeedbackController, ScheduleController
from shiftsynth.core.memory import StageMeter
from shiftsynth.core.sets import OutputSet
from shiftsynth.core.shift import ShiftSystem
from shiftsynth.core.spec import Spec
from shiftsynth.errors import UnsupportedError
from shiftsynth.pipeline.progress import SILENT, Progress
from shiftsynth.pipeline.synthesize import Synthesized, schedule_word
from shiftsynth.refine import (
    ExactMoments,
    NoiseFree,
    Simulation,
    Validation,
    claimed_instants,
    exact_moments,
    given_schedule,
    noise_free,
    random_environments,
    refine_controller,
    shift_path,
    validate,
    worst_case_environment,
)
from shiftsynth.refine import simulate as _simulate

__all__ = [
    "DEFAULT_RUNS",
    "ClosedLoop",
    "Guarantee",
    "Loop",
    "Outcome",
    "SimulationJob",
    "SimulationSettings",
    "check_counts",
    "guarantee_of",
    "outcome",
    "refine",
    "simulate",
    "simulation_settings",
]

logger = logging.getLogger(__name__)

#: Monte Carlo runs when neither the caller nor ``[simulation].runs`` says
DEFAULT_RUNS = 10_000
#: random environment sequences tried against a feedback controller
RANDOM_SEQUENCES = 4

Controller = ScheduleController | FeedbackController


@dataclass(frozen=True, slots=True, kw_only=True)
class Guarantee:
    """The precision a closed loop from x0 is compared with, and why.

    Parameters
    ----------
    epsilon : float or None
        The certified precision from x0 (None: no guarantee).
    basis : str
        Why this is the precision that applies.
    requested : float or None
    certified : bool
        Whether the requested precision is certified for the abstraction.
    covered : bool or None
        Whether x0 is covered at the requested precision.
    relation : str or None
        Name of the relation in use.
    delta : float or None
        Label radius of S_q (included in ``epsilon``).
    """

    epsilon: float | None
    basis: str
    requested: float | None
    certified: bool
    covered: bool | None
    relation: str | None
    delta: float | None = None

    def to_json(self) -> dict:
        """JSON-ready dictionary."""
        return {
            "epsilon": self.epsilon,
            "basis": self.basis,
            "requested": self.requested,
            "certified": self.certified,
            "covered": self.covered,
            "relation": self.relation,
            "delta": self.delta,
        }


def guarantee_of(syn: Synthesized) -> Guarantee:
    """The certified precision that applies from x0 (see ``docs/run.md``).

    The relation's eps when x0 is covered; the relation grown to reach x0
    (``epsilon_from_x0``) when it is not; for S_q plus the label radius delta.
    """
    rel = syn.certified.relation
    ini = syn.initial
    eps_req = syn.spec.abstraction.epsilon
    if rel is None or rel.epsilon is None:
        name = None if rel is None else rel.name
        delta = None if rel is None else rel.delta
        return Guarantee(
            epsilon=None, basis="no sound relation is certified: there is no guarantee", requested=eps_req,
            certified=False, covered=False, relation=name, delta=delta,
        )  # fmt: skip
    delta, extra = rel.delta, rel.delta or 0.0
    certified = eps_req is None or (rel.epsilon + extra) <= eps_req + 1e-12
    if ini.covered:
        basis, eps = "x0 is covered (related to a winning abstract state)", rel.epsilon + extra
        if ini.epsilon_from_x0 is not None and ini.epsilon_from_x0 < rel.epsilon:
            eps = ini.epsilon_from_x0 + extra
            basis += f"; the relation from x0 itself certifies eps = {ini.epsilon_from_x0:.4g} (below the relation's {rel.epsilon:.4g})"
        if ini.confidence is not None:  # the Monte Carlo test of S_q (nonlinear systems)
            basis += f", with confidence at least {ini.confidence:.4g} (Monte Carlo test of x0)"
    elif ini.covered is None:
        basis = "no [initial].state: x0 is the output of the abstract initial state"
        eps = rel.epsilon + extra
    elif ini.epsilon_from_x0 is not None:
        eps = ini.epsilon_from_x0 + extra
        basis = "x0 is NOT covered at the requested eps: the relation grown to reach x0"
    else:
        basis = f"x0 is not covered and no precision from x0 is known: {ini.reason}"
        return Guarantee(epsilon=None, basis=basis, requested=eps_req, certified=certified, covered=False, relation=rel.name, delta=delta)
    if delta:
        basis += f" (relation eps {eps - delta:.4g} plus the label radius delta = {delta:g})"
    return Guarantee(
        epsilon=float(eps), basis=basis, requested=eps_req, certified=bool(certified), covered=ini.covered, relation=rel.name, delta=delta
    )


@dataclass(frozen=True, slots=True, kw_only=True)
class SimulationSettings:
    """Monte Carlo settings of a closed-loop simulation.

    Parameters
    ----------
    runs : int
    seed : int
    periods : int or None
        Sampling periods simulated (None: prefix + 2 periods, at least 3N).
    substeps : int
        Integrator substeps per period (continuous time).
    """

    runs: int = DEFAULT_RUNS
    seed: int = 0
    periods: int | None = None
    substeps: int = 50

    def __post_init__(self) -> None:
        check_counts(runs=self.runs, periods=self.periods, seed=self.seed)


def simulation_settings(spec: Spec, *, runs: int | None = None, seed: int | None = None, periods: int | None = None) -> SimulationSettings:
    """Runs, seed and periods from the arguments, else ``[simulation]``, else the defaults."""
    s = spec.simulation

    def pick(value, name, default):
        if value is not None:
            return value
        value = getattr(s, name)
        return default if value is None else value

    return SimulationSettings(
        runs=int(pick(runs, "runs", DEFAULT_RUNS)), seed=int(pick(seed, "seed", 0)), periods=pick(periods, "periods", None), substeps=int(s.substeps)
    )


@dataclass(frozen=True, slots=True, eq=False, kw_only=True)
class SimulationJob:
    """One closed loop to simulate.

    Parameters
    ----------
    name : str
        For reports (``refined controller``, ``given schedule 'paper'``, ...).
    key : str
        For file names.
    kind : {"schedule", "feedback", "given"}
    description : str
    letters : ndarray of int
        The abstract input applied in every period.
    environment : ndarray of int or None
        The adversarial mode of every period (feedback controllers).
    runs : int
    schedule : ScheduleController or None
        The schedule simulated (its automaton acceptance is checked).
    """

    name: str
    key: str
    kind: str
    description: str
    letters: np.ndarray
    environment: np.ndarray | None
    runs: int
    schedule: ScheduleController | None = None


@dataclass(frozen=True, slots=True, eq=False, kw_only=True)
class Loop:
    """One simulated closed loop and its validation."""

    job: SimulationJob
    sim: Simulation
    validation: Validation | None
    comparison: Validation | None
    exact: ExactMoments | None
    noise_free: NoiseFree
    instants: dict
    accepted: bool | None
    seconds: float

    @property
    def name(self) -> str:
        return self.job.name

    @property
    def key(self) -> str:
        return self.job.key

    @property
    def kind(self) -> str:
        return self.job.kind

    @property
    def description(self) -> str:
        return self.job.description

    @property
    def letters(self) -> np.ndarray:
        return self.job.letters

    @property
    def environment(self) -> np.ndarray | None:
        return self.job.environment

    @property
    def given(self) -> bool:
        return self.job.kind == "given"

    @property
    def verdict(self) -> str:
        return "no claims" if self.validation is None else self.validation.verdict


@dataclass(frozen=True, slots=True, eq=False, kw_only=True)
class ClosedLoop:
    """Everything the closed-loop stage produced."""

    guarantee: Guarantee
    controller: Controller
    x0: np.ndarray
    x0_note: str
    settings: SimulationSettings
    periods: int
    sets: dict
    loops: tuple = field(default=())

    @property
    def runs(self) -> int:
        return self.settings.runs

    @property
    def seed(self) -> int:
        return self.settings.seed

    @property
    def substeps(self) -> int:
        return self.settings.substeps

    @property
    def controller_loops(self) -> list:
        return [lp for lp in self.loops if not lp.given]

    @property
    def verdict(self) -> str:
        """Over the controller's loops: violated > inconclusive > holds (``no guarantee`` without one)."""
        if self.guarantee.epsilon is None:
            return "no guarantee"
        verdicts = {lp.verdict for lp in self.controller_loops}
        if "violated" in verdicts:
            return "violated"
        if verdicts <= {"holds"}:
            return "holds"
        return "inconclusive" if "inconclusive" in verdicts else "no claims"


def refine(syn: Synthesized) -> Controller:
    """The controller of a realizable synthesis result (a schedule, or feedback on adversarial modes)."""
    spec = syn.spec
    return refine_controller(syn.solution, spec.inputs, spec.abstraction.tau, initial_state=syn.initial.start, time_unit=spec.system.time_unit)


def _default_periods(controller: Controller, N: int) -> int:
    if isinstance(controller, ScheduleController):
        return int(min(max(len(controller.prefix) + 2 * len(controller.period), 3 * N, 20), 400))
    return int(min(max(3 * N, 30), 400))


def _concrete_initial(syn: Synthesized, state: int) -> tuple[np.ndarray, str]:
    spec = syn.spec
    if spec.initial is not None:
        return np.asarray(spec.initial, float), "[initial].state"
    ab = syn.abstracted.abstraction
    word = ShiftSystem(ab.n_letters, ab.shift.N).decode(state)
    nf = noise_free(spec.system, spec.inputs, np.asarray(ab.x_s, float), word, spec.abstraction.tau)
    return nf.states[-1], f"no [initial].state: the noise-free output of abstract state {state} (its N letters from x_s)"


def simulate(
    syn: Synthesized,
    settings: SimulationSettings | None = None,
    *,
    schedules: tuple = (),
    meter: StageMeter | None = None,
    progress: Progress = SILENT,
) -> ClosedLoop:
    """Refine, simulate and validate (see the module notes).

    Parameters
    ----------
    syn : Synthesized
        A realizable synthesis result.
    settings : SimulationSettings, optional
        Default: :func:`simulation_settings` of the spec.
    schedules : sequence of (str, str)
        Given schedules ``(name, text)`` simulated besides ``[simulation].schedules``.
    meter : StageMeter, optional
    progress : Progress

    Returns
    -------
    ClosedLoop
    """
    spec, meter = syn.spec, StageMeter() if meter is None else meter
    settings = simulation_settings(spec) if settings is None else settings
    with meter.stage("refine"):
        ctl = refine(syn)
        x0, note = _concrete_initial(syn, int(ctl.initial_state))
    ab = syn.abstracted.abstraction
    sets = {p.name: p.region for p in spec.propositions if not p.over_inputs}
    K = settings.periods or _default_periods(ctl, ab.shift.N)
    jobs = _controller_jobs(syn, ctl, x0, K, settings, sets)
    for name, text in (*spec.simulation.schedules, *schedules):
        given = given_schedule(name, text, spec.inputs, spec.abstraction.tau, initial_state=int(ctl.initial_state))
        job = SimulationJob(
            name=f"given schedule {name!r}", key=name, kind="given", description=given.text(), letters=given.letters(K),
            environment=None, runs=settings.runs, schedule=given,
        )  # fmt: skip
        jobs.append(job)
    cl = ClosedLoop(guarantee=guarantee_of(syn), controller=ctl, x0=x0, x0_note=note, settings=settings, periods=K, sets=sets)
    loops = []
    for i, job in enumerate(jobs):
        with meter.stage(f"simulate: {job.name}"):
            loops.append(_one_loop(syn, cl, job, settings.seed + i, progress))
    return ClosedLoop(guarantee=cl.guarantee, controller=ctl, x0=x0, x0_note=note, settings=settings, periods=K, sets=sets, loops=tuple(loops))


def _controller_jobs(syn: Synthesized, ctl: Controller, x0: np.ndarray, K: int, settings: SimulationSettings, sets: dict) -> list:
    spec, ab = syn.spec, syn.abstracted.abstraction
    runs = settings.runs
    if isinstance(ctl, ScheduleController):
        return [
            SimulationJob(
                name="refined controller", key="controller", kind="schedule", description=ctl.text(), letters=ctl.letters(K),
                environment=None, runs=runs, schedule=ctl,
            )
        ]  # fmt: skip
    bits = {name: ab.bit(name) for name in sets}
    jobs = []
    envs = random_environments(ctl.n_adversarial, K, RANDOM_SEQUENCES, settings.seed)
    share = max(min(runs, 1000), runs // RANDOM_SEQUENCES)
    for i, env in enumerate(envs):
        jobs.append(
            SimulationJob(
                name=f"feedback, random environment {i + 1}", key=f"random_{i + 1}", kind="feedback",
                description="uniform random adversarial modes", letters=ctl.respond(env), environment=env, runs=share,
            )
        )  # fmt: skip
    worst = worst_case_environment(ctl, spec.system, spec.inputs, x0, K, sets, ab.state_labels, bits)
    desc = (
        "receding horizon: each period the adversarial mode whose next 3 periods push the noise-free state closest to the boundary of a claimed set"
    )
    jobs.append(
        SimulationJob(
            name="feedback, worst-case-seeking environment", key="worst", kind="feedback", description=desc,
            letters=ctl.respond(worst), environment=worst, runs=runs,
        )
    )  # fmt: skip
    return jobs


def _claims(syn: Synthesized, cl: ClosedLoop, letters: np.ndarray) -> tuple[dict, dict[str, OutputSet]]:
    """Instants at which each output proposition is claimed along the path, and the sets claimed at all."""
    ab = syn.abstracted.abstraction
    path = shift_path(int(cl.controller.initial_state), letters, n_letters=ab.n_letters, N=ab.shift.N)
    bits = {n: ab.bit(n) for n in cl.sets}
    instants = claimed_instants(ab.state_labels, bits, path)
    return instants, {n: cl.sets[n] for n in cl.sets if instants[n].any()}


def _one_loop(syn: Synthesized, cl: ClosedLoop, job: SimulationJob, seed: int, progress: Progress) -> Loop:
    spec = syn.spec
    system, inputs, tau = spec.system, spec.inputs, spec.abstraction.tau
    t0 = time.perf_counter()
    instants, claimed = _claims(syn, cl, job.letters)
    K = len(job.letters)
    steps = K * (1 if system.time == "discrete" else cl.substeps)
    logger.info(
        "plan: %s: %s runs x %d periods (%s integrator steps); claimed sets: %s",
        job.name,
        f"{job.runs:,}",
        K,
        f"{steps:,}",
        ", ".join(claimed) or "none",
    )
    with progress.bar(f"simulating {job.name}: {job.runs:,} runs x {K} periods") as update:
        sim = _simulate(system, inputs, cl.x0, job.letters, tau, runs=job.runs, seed=seed, substeps=cl.substeps, sets=claimed, progress=update)
    nf = noise_free(system, inputs, cl.x0, job.letters, tau, substeps=cl.substeps)
    ex = exact_moments(system, inputs, cl.x0, job.letters, tau) if system.is_linear else None
    masks = {n: instants[n] for n in claimed}
    val = comp = None
    g = cl.guarantee
    if claimed and g.epsilon is not None:
        val = validate(sim, g.epsilon, claimed, exact=ex, noise_free=nf, instants=masks)
    if claimed and g.requested is not None and (g.epsilon is None or abs(g.epsilon - g.requested) > 1e-12 * g.requested):
        comp = validate(sim, g.requested, claimed, exact=ex, noise_free=nf, instants=masks)
    accepted = None
    if job.schedule is not None:
        pre, cyc = schedule_word(syn, job.schedule, int(cl.controller.initial_state))
        accepted = bool(syn.automaton.accepts_lasso(pre, cyc))
    return Loop(
        job=job, sim=sim, validation=val, comparison=comp, exact=ex, noise_free=nf, instants=instants, accepted=accepted,
        seconds=time.perf_counter() - t0,
    )  # fmt: skip


def check_counts(*, runs: int | None = None, periods: int | None = None, seed: int | None = None) -> None:
    """Refuse runs or periods < 1 and seeds < 0 (before any work is done)."""
    for name, value in (("runs", runs), ("periods", periods)):
        if value is not None and value < 1:
            raise UnsupportedError(f"--{name} must be >= 1; got {value}")
    if seed is not None and seed < 0:
        raise UnsupportedError(f"--seed must be >= 0; got {seed}")


@dataclass(frozen=True, slots=True, kw_only=True)
class Outcome:
    """The verdict of a run: realizable, the requested eps certified, a guarantee from x0, no simulated violation.

    Parameters
    ----------
    ok : bool
    line : str
        One line saying so, with the numbers.
    reason : str or None
        Why the answer is negative (None when ``ok``).
    """

    ok: bool
    line: str
    reason: str | None = None

    @property
    def exit_code(self) -> int:
        """0 when ``ok``, else 1 (a negative answer)."""
        return 0 if self.ok else 1


def _confidence(cl: ClosedLoop) -> str:
    """The confidence of the controller loops' verdicts, in words (the first loop with a validation)."""
    for lp in cl.controller_loops:
        if lp.validation is not None:
            return lp.validation.confidence
    return "nothing claimed at any sampling instant"


def _simulation_words(cl: ClosedLoop) -> str:
    words = {"holds": "holds", "violated": "VIOLATED", "inconclusive": "inconclusive", "no claims": "no claims"}.get(cl.verdict, cl.verdict)
    return f"simulation: {words} ({_confidence(cl)})"


def outcome(syn: Synthesized, cl: ClosedLoop | None) -> Outcome:
    """Whether the run holds: realizable, the requested eps certified, a precision guaranteed from x0, no simulated violation.

    A negative answer (exit code 1) is any of: not realizable on the abstraction;
    the requested eps not certified for the abstraction (the run still refines
    and validates the precision that is certified, and reports it); nothing
    guaranteed from x0; a simulation that contradicts the guarantee. When the
    requested eps is certified but x0 is not covered at it, the precision
    guaranteed from x0 (larger) is what the line states and what is validated.
    """
    chk = syn.certified.analysis
    eps_req = syn.spec.abstraction.epsilon
    if not syn.realizable:
        return Outcome(ok=False, line="NOT " + syn.reason.removeprefix("not "), reason="not realizable")
    if cl is None or cl.guarantee.epsilon is None:
        why = "no sound relation is certified" if cl is None else cl.guarantee.basis
        return Outcome(
            ok=False, line=f"realizable on the abstraction, but nothing is guaranteed from x0 ({why})", reason="nothing guaranteed from x0"
        )
    g = cl.guarantee
    line = f"realizable; guaranteed from x0: eps = {g.epsilon:.4g}"
    if eps_req is not None and not g.certified:
        line = (
            f"NOT certified: the requested eps = {eps_req:g} is not certified for the abstraction (certified: {chk.epsilon:.4g}); "
            f"realizable, guaranteed from x0: eps = {g.epsilon:.4g}; {_simulation_words(cl)}"
        )
        return Outcome(ok=False, line=line, reason="requested eps not certified")
    if eps_req is not None and g.epsilon > eps_req * (1 + 1e-12):
        line += f" (the requested eps = {eps_req:g} is certified for the abstraction, but x0 is not covered at it)"
    line += f"; {_simulation_words(cl)}"
    if cl.verdict == "violated":
        return Outcome(ok=False, line=line + "; a simulation contradicts the guarantee", reason="simulation contradicts the guarantee")
    return Outcome(ok=True, line=line)
