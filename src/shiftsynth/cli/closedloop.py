"""Closed-loop steps shared by ``shiftsynth run`` and ``shiftsynth simulate``.

After synthesis: refine the solution into a controller, decide the precision the
simulation is compared with (the guarantee that applies from x0), simulate the
controller (with adversarial modes: under random environment sequences and a
greedy boundary-seeking one), simulate any given schedules beside it, and
validate every simulation at the instants where the abstraction claims a set.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from shiftsynth.cli.progress import progress_bar
from shiftsynth.core.controller import FeedbackController, ScheduleController
from shiftsynth.core.shift import ShiftSystem
from shiftsynth.errors import UnsupportedError
from shiftsynth.refine import (
    claimed_instants,
    exact_moments,
    given_schedule,
    noise_free,
    random_environments,
    refine_controller,
    shift_path,
    simulate,
    validate,
    worst_case_environment,
)

__all__ = ["DEFAULT_RUNS", "ClosedLoop", "Guarantee", "Loop", "check_counts", "closed_loop", "guarantee_of", "settings"]

#: Monte Carlo runs when neither the command line nor ``[simulation].runs`` says
DEFAULT_RUNS = 10_000
#: random environment sequences tried against a feedback controller
RANDOM_SEQUENCES = 4


@dataclass
class Guarantee:
    """The precision a closed loop from x0 is compared with, and why."""

    epsilon: float | None
    basis: str
    requested: float | None
    certified: bool
    covered: bool | None
    relation: str | None
    delta: float | None = None

    def to_json(self) -> dict:
        return dict(self.__dict__)


def guarantee_of(syn) -> Guarantee:
    """The certified precision that applies from x0 (see ``docs/run.md``).

    The relation's eps when x0 is covered; the relation grown to reach x0
    (``epsilon_from_x0``) when it is not; for S_q plus the label radius delta.
    """
    rel = syn.prep.analysis.data.get("relation") or {}
    ini = syn.initial
    eps_req = syn.prep.spec.abstraction.epsilon
    delta = rel.get("delta")
    name = rel.get("name")
    eps_rel = rel.get("epsilon")
    certified = eps_rel is not None and (eps_req is None or (eps_rel + (delta or 0.0)) <= eps_req + 1e-12)
    extra = delta or 0.0
    if not rel or eps_rel is None:
        return Guarantee(None, "no sound relation is certified: there is no guarantee", eps_req, False, False, name, delta)
    if ini.get("covered"):
        basis = f"x0 is covered: the relation's precision ({rel.get('title', name)})"
        eps = eps_rel + extra
    elif ini.get("covered") is None:
        basis = "no [initial].state: x0 is the output of the abstract initial state (related at level 0)"
        eps = eps_rel + extra
    elif ini.get("epsilon_from_x0") is not None:
        eps = ini["epsilon_from_x0"] + extra
        basis = f"x0 is NOT covered at the requested eps; the relation grown to reach x0 certifies eps = {eps:.4g} from x0"
    else:
        return Guarantee(None, f"x0 is not covered and no precision from x0 is known: {ini.get('reason')}", eps_req, certified, False, name, delta)
    if delta:
        basis += f" (relation eps {eps - delta:.4g} plus the label radius delta = {delta:g})"
    return Guarantee(float(eps), basis, eps_req, bool(certified), ini.get("covered"), name, delta)


@dataclass
class Loop:
    """One simulated closed loop and its validation."""

    name: str
    key: str
    kind: str
    description: str
    letters: np.ndarray
    environment: np.ndarray | None
    sim: object
    validation: object | None
    comparison: object | None
    exact: object | None
    noise_free: object
    instants: dict
    accepted: bool | None
    seconds: float
    given: bool = False

    @property
    def verdict(self) -> str:
        return "no claims" if self.validation is None else self.validation.verdict


@dataclass
class ClosedLoop:
    """Everything the closed-loop stage produced."""

    guarantee: Guarantee
    controller: object
    x0: np.ndarray
    x0_note: str
    periods: int
    runs: int
    seed: int
    substeps: int
    sets: dict
    loops: list = field(default_factory=list)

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


def check_counts(args) -> None:
    """Refuse ``--runs``, ``--periods`` < 1 and ``--seed`` < 0 before any work."""
    for name in ("runs", "periods"):
        value = getattr(args, name, None)
        if value is not None and value < 1:
            raise UnsupportedError(f"--{name} must be >= 1; got {value}")
    seed = getattr(args, "seed", None)
    if seed is not None and seed < 0:
        raise UnsupportedError(f"--seed must be >= 0; got {seed}")


def settings(spec, args) -> dict:
    """Runs, seed, periods and substeps from the command line, else ``[simulation]``, else defaults."""
    check_counts(args)
    s = spec.simulation

    def pick(name, default):
        value = getattr(args, name, None)
        if value is not None:
            return value
        value = getattr(s, name)
        return default if value is None else value

    return {"runs": int(pick("runs", DEFAULT_RUNS)), "seed": int(pick("seed", 0)), "periods": pick("periods", None), "substeps": int(s.substeps)}


def _default_periods(controller, N: int) -> int:
    if isinstance(controller, ScheduleController):
        return int(min(max(len(controller.prefix) + 2 * len(controller.period), 3 * N, 20), 400))
    return int(min(max(3 * N, 30), 400))


def _concrete_initial(syn, state: int) -> tuple[np.ndarray, str]:
    spec = syn.prep.spec
    if spec.initial is not None:
        return np.asarray(spec.initial, float), "[initial].state"
    ab = syn.built.abstraction
    word = ShiftSystem(ab.n_letters, ab.shift.N).decode(state)
    x_s = np.asarray(ab.x_s, float)
    nf = noise_free(spec.system, spec.inputs, x_s, word, spec.abstraction.tau)
    return nf.states[-1], f"no [initial].state: the noise-free output of abstract state {state} (its N letters from x_s)"


def closed_loop(syn, cfg: dict, *, extra_schedules=(), meter=None) -> ClosedLoop:
    """Refine, simulate and validate (see the module notes).

    Parameters
    ----------
    syn : Synthesized
        A realizable synthesis result.
    cfg : dict
        ``runs``, ``seed``, ``periods`` (None: default), ``substeps`` (see :func:`settings`).
    extra_schedules : sequence of (str, str)
        Given schedules ``(name, text)`` besides ``[simulation].schedules``.
    meter : StageMeter, optional
    """
    spec, sol = syn.prep.spec, syn.solution
    ini = syn.initial
    state = ini.get("state") if ini.get("state") is not None else ini.get("fallback")
    stage = meter.stage if meter is not None else _no_stage
    with stage("refine"):
        ctl = refine_controller(sol, spec.inputs, spec.abstraction.tau, initial_state=state, time_unit=spec.system.time_unit)
        x0, note = _concrete_initial(syn, int(ctl.initial_state))
    g = guarantee_of(syn)
    ab = syn.built.abstraction
    sets = {p.name: p.region for p in spec.propositions if not p.over_inputs}
    K = cfg["periods"] or _default_periods(ctl, ab.shift.N)
    out = ClosedLoop(g, ctl, x0, note, K, cfg["runs"], cfg["seed"], cfg["substeps"], sets)
    jobs = _controller_jobs(syn, ctl, x0, K, cfg, sets)
    for name, text in (*spec.simulation.schedules, *extra_schedules):
        given = given_schedule(name, text, spec.inputs, spec.abstraction.tau, initial_state=int(ctl.initial_state))
        jobs.append((f"given schedule {name!r}", name, "given", given.text(), given.letters(K), None, cfg["runs"], given))
    for i, job in enumerate(jobs):
        with stage(f"simulate: {job[0]}"):
            out.loops.append(_one_loop(syn, out, *job[:6], job[6], cfg["seed"] + i, job[7]))
    return out


def _no_stage(name):
    from contextlib import nullcontext

    return nullcontext()


def _controller_jobs(syn, ctl, x0, K: int, cfg: dict, sets: dict) -> list:
    spec, ab = syn.prep.spec, syn.built.abstraction
    runs = cfg["runs"]
    if isinstance(ctl, ScheduleController):
        return [("refined controller", "controller", "schedule", ctl.text(), ctl.letters(K), None, runs, ctl)]
    assert isinstance(ctl, FeedbackController)
    bits = {name: ab.bit(name) for name in sets}
    jobs = []
    envs = random_environments(ctl.n_adversarial, K, RANDOM_SEQUENCES, cfg["seed"])
    share = max(min(runs, 1000), runs // RANDOM_SEQUENCES)
    for i, env in enumerate(envs):
        desc = "uniform random adversarial modes"
        jobs.append((f"feedback, random environment {i + 1}", f"random_{i + 1}", "feedback", desc, ctl.respond(env), env, share, None))
    worst = worst_case_environment(ctl, spec.system, spec.inputs, x0, K, sets, ab.state_labels, bits)
    desc = (
        "receding horizon: each period the adversarial mode whose next 3 periods push the noise-free state closest to the boundary of a claimed set"
    )
    jobs.append(("feedback, worst-case-seeking environment", "worst", "feedback", desc, ctl.respond(worst), worst, runs, None))
    return jobs


def _one_loop(syn, cl: ClosedLoop, name, key, kind, desc, letters, env, runs, seed, sched) -> Loop:
    spec, ab = syn.prep.spec, syn.built.abstraction
    system, inputs, tau = spec.system, spec.inputs, spec.abstraction.tau
    t0 = time.perf_counter()
    path = shift_path(int(cl.controller.initial_state), letters, n_letters=ab.n_letters, N=ab.shift.N)
    bits = {n: ab.bit(n) for n in cl.sets}
    instants = claimed_instants(ab.state_labels, bits, path)
    claimed = {n: cl.sets[n] for n in cl.sets if instants[n].any()}
    K = len(letters)
    with progress_bar(f"simulating {name}: {runs:,} runs x {K} periods") as update:
        sim = simulate(system, inputs, cl.x0, letters, tau, runs=runs, seed=seed, substeps=cl.substeps, sets=claimed, progress=update)
    nf = noise_free(system, inputs, cl.x0, letters, tau, substeps=cl.substeps)
    ex = exact_moments(system, inputs, cl.x0, letters, tau) if system.is_linear else None
    masks = {n: instants[n] for n in claimed}
    val = comp = None
    g = cl.guarantee
    if claimed and g.epsilon is not None:
        val = validate(sim, g.epsilon, claimed, exact=ex, noise_free=nf, instants=masks)
    if claimed and g.requested is not None and (g.epsilon is None or abs(g.epsilon - g.requested) > 1e-12 * g.requested):
        comp = validate(sim, g.requested, claimed, exact=ex, noise_free=nf, instants=masks)
    accepted = None
    if sched is not None:
        from shiftsynth.cli.synthesize import schedule_word

        pre, cyc = schedule_word(syn, sched, int(cl.controller.initial_state))
        accepted = bool(syn.automaton.accepts_lasso(pre, cyc))
    seconds = time.perf_counter() - t0
    return Loop(name, key, kind, desc, np.asarray(letters), env, sim, val, comp, ex, nf, instants, accepted, seconds, kind == "given")
