"""Build the labelled abstraction: outputs and labels in chunks, never all states' floats at once.

:func:`build_abstraction` is the abstractor's entry point for later stages. It
estimates the memory first (and refuses before allocating), then walks the
prefix tree chunk by chunk, labelling each chunk's outputs and discarding them
unless asked to keep them.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from shiftsynth.abstractor.estimate import estimate_abstraction
from shiftsynth.abstractor.labels import LabelStats, label_letters, label_moments, label_points
from shiftsynth.abstractor.parallel import label_ranges
from shiftsynth.abstractor.rounding import float32_error_bound
from shiftsynth.core.abstraction import Abstraction, label_dtype
from shiftsynth.core.memory import StageMeter, check_fits, format_count
from shiftsynth.core.relation import Relation
from shiftsynth.core.shift import ShiftSystem
from shiftsynth.core.spec import AbstractionParams, Inputs, Proposition, System
from shiftsynth.dynamics.maps import letter_names
from shiftsynth.dynamics.moments import noise_maps
from shiftsynth.dynamics.outputs import iter_outputs, one_step
from shiftsynth.dynamics.random_outputs import iter_moments
from shiftsynth.errors import UnsupportedError

__all__ = ["Built", "build_abstraction"]

logger = logging.getLogger(__name__)

#: rows per chunk of outputs (a few MB of float64 per chunk)
CHUNK_ROWS = 1 << 16


@dataclass
class Built:
    """An abstraction with the data that produced it.

    Parameters
    ----------
    abstraction : Abstraction
    outputs : ndarray, shape (n_states, n), or None
        Noise-free outputs (means for S_q), when kept.
    variances : ndarray, shape (n_states, n), or None
        Output variances (S_q, linear systems), when kept.
    stats : dict
        Label statistics, timings and memory (JSON-ready).
    """

    abstraction: Abstraction
    outputs: np.ndarray | None
    variances: np.ndarray | None
    stats: dict


def build_abstraction(
    system: System,
    inputs: Inputs,
    params: AbstractionParams,
    propositions: tuple[Proposition, ...],
    N: int,
    *,
    x_s: np.ndarray,
    relation: Relation | None = None,
    weight: np.ndarray | None = None,
    keep_outputs: bool = False,
    memory_limit: int | None = None,
    progress: Callable[[float], None] | None = None,
    run: Callable | None = None,
) -> Built:
    """Compute labels (and optionally outputs) of all ``L^N`` symbolic states.

    Parameters
    ----------
    system : System
    inputs : Inputs
    params : AbstractionParams
        ``outputs``, ``labelling``, ``delta``, ``precision``, ``source`` are used.
    propositions : tuple of Proposition
    N : int
    x_s : ndarray, shape (n,)
        Source state of the outputs.
    relation : Relation, optional
        The relation in use (from :mod:`shiftsynth.theory`); None when no sound
        condition certifies one (labels are then only about outputs).
    weight : ndarray, shape (n, n), optional
        Quadratic weight of the float32 rounding bound (default: the relation's P).
    keep_outputs : bool
        Keep all outputs in memory (for exports, refinement, ``--out``).
    memory_limit : int, optional
        Bytes allowed (default: 90 % of the available memory).
    progress : callable, optional
        Called with the fraction of states done.
    run : callable, optional
        ``run(fn, items)`` evaluating ``fn`` on every item elsewhere (the Dask backend's
        workers), results in any order: noise-free outputs and their labels are then
        computed there, block range by block range, with the same floats
        (:mod:`shiftsynth.abstractor.parallel`). Kept outputs and probabilistic
        outputs are computed in this process.

    Returns
    -------
    Built

    Raises
    ------
    CapacityError
        Before allocating, when the estimate exceeds the limit.
    """
    L = inputs.n_letters
    shift = ShiftSystem(L, N, inputs.n_modes, inputs.n_adversarial, letter_names(inputs))
    names, out_props, out_bits, mode_props, mode_bits = _split_propositions(propositions)
    dt = label_dtype(len(names))
    itemsize = 4 if params.precision == "float32" else 8
    est = _check_memory(system, params, L, N, len(names), keep_outputs, itemsize, memory_limit)
    meter = StageMeter()
    x_s = np.asarray(x_s, float)
    eps = None if relation is None else relation.epsilon
    with meter.stage("maps"):
        onestep = one_step(system, inputs, params.tau, probe=x_s[None])
    labels = np.zeros(L**N, dt)
    outputs = np.empty((L**N, system.n), np.float32 if itemsize == 4 else np.float64) if keep_outputs else None
    variances, round_err = None, 0.0
    stats = LabelStats([n for n, _ in out_props])
    if params.outputs == "probabilistic":
        labelling, variances = _label_probabilistic(
            system, inputs, params, onestep, x_s, N, out_props, out_bits, labels, outputs, stats, meter, keep_outputs, progress
        )
    else:
        if itemsize == 4:
            round_err = _float32_bound(onestep, x_s, _rounding_weight(system, relation, weight), N)
        labelling = params.labelling
        robust = _robust_radius(params, eps, round_err)
        with meter.stage("outputs and labels"):
            _label_points(onestep, x_s, N, itemsize, out_props, out_bits, robust, stats, labels, outputs, progress, run)
    letters = label_letters(mode_props, mode_bits, inputs.n_modes, inputs.n_adversarial, dt)
    eps_total = None if eps is None else eps + round_err
    notes = _notes(params, stats, out_props, eps_total, params.outputs == "probabilistic", labelling)
    info = {
        "n_states": L**N,
        "n_transitions": L ** (N + 1),
        "memory_estimate_bytes": est.total,
        "memory_estimate": est.describe(),
        "rounding_error": round_err,
        "precision_dtype": params.precision,
        "stages": meter.to_json(),
        "labels": stats.to_json(),
    }
    ab = Abstraction(
        shift, names, labels, letters, epsilon=eps_total, output_props=tuple(n for n, _ in out_props),
        letter_names=shift.letter_names, relation=relation, labelling=labelling, label_notes=notes, x_s=x_s,
        tau=params.tau, info=info,
    )  # fmt: skip
    return Built(ab, outputs, variances, info)


def _split_propositions(propositions) -> tuple:
    """``(names, output props, their bits, mode props, their bits)``; bit ``i`` is ``names[i]``."""
    names = tuple(p.name for p in propositions)
    out_props = [(p.name, p.region) for p in propositions if not p.over_inputs]
    mode_props = [(p.name, p.region) for p in propositions if p.over_inputs]
    out_bits = [1 << names.index(n) for n, _ in out_props]
    mode_bits = [1 << names.index(n) for n, _ in mode_props]
    return names, out_props, out_bits, mode_props, mode_bits


def _rounding_weight(system, relation, weight):
    """The quadratic weight of the float32 bound: given, else the relation's P, else the identity."""
    if weight is not None:
        return weight
    return np.eye(system.n) if relation is None else relation.P


def _float32_bound(onestep, x_s, weight, N: int) -> float:
    """A-priori bound on the rounding error of float32 outputs (linear-type systems only)."""
    if onestep.affine is None:
        raise UnsupportedError("float32 outputs are supported for linear-type systems only (the bound uses the affine maps)")
    return float32_error_bound(onestep.affine, x_s, np.asarray(weight, float), N)


def _check_memory(system, params, L: int, N: int, n_props: int, keep: bool, itemsize: int, limit):
    """Estimate the request and refuse it before allocating when it cannot fit."""
    est = estimate_abstraction(
        n_letters=L,
        N=N,
        n=system.n,
        n_props=n_props,
        keep_outputs=keep,
        itemsize=itemsize,
        chunk_rows=min(CHUNK_ROWS, L**N),
        outputs=params.outputs,
        samples=params.samples,
        linear=system.is_linear,
    )
    rows = min(CHUNK_ROWS, L**N)
    logger.info(
        "plan: abstracting %s^%d = %s states in %s chunks of %s rows; estimated peak %s",
        L,
        N,
        format_count(L**N),
        format_count(-(-(L**N) // rows)),
        f"{rows:,}",
        est.describe(),
    )
    check_fits(est, limit=limit, what=f"abstracting {L}^{N} = {format_count(L**N)} states", suggestion=_suggestion(L, N, keep, itemsize))
    return est


def _robust_radius(params: AbstractionParams, eps, round_err: float):
    """The ball radius of robust labels (None for point labels)."""
    if params.labelling != "robust":
        return None
    if eps is None:
        raise UnsupportedError("robust labels need a certified precision; no sound condition certifies one")
    return eps + round_err


def _label_points(onestep, x_s, N: int, itemsize: int, out_props, out_bits, robust, stats, labels, outputs, progress, run=None) -> None:
    """Label the noise-free outputs chunk by chunk (and keep them when ``outputs`` is given); on workers with ``run``."""
    dtype = np.float32 if itemsize == 4 else np.float64
    if run is not None and outputs is None:
        label_ranges(
            run, onestep, x_s, N, labels, stats, max_rows=CHUNK_ROWS, dtype=dtype, props=out_props, bits=out_bits, robust=robust, progress=progress
        )
        return
    total = len(labels)
    done = 0
    for start, Y in iter_outputs(onestep, x_s, N, max_rows=CHUNK_ROWS, dtype=dtype):
        chunk = label_points(Y, out_props, out_bits, robust_eps=robust, stats=stats)
        labels[start : start + len(Y)] = chunk.astype(labels.dtype)
        if outputs is not None:
            outputs[start : start + len(Y)] = Y
        done += len(Y)
        if progress is not None:
            progress(done / total)


def _label_probabilistic(system, inputs, params, onestep, x_s, N, out_props, out_bits, labels, outputs, stats, meter, keep, progress):
    if params.delta is None:
        raise UnsupportedError("probabilistic outputs need [abstraction].delta")
    if not system.is_linear:
        from shiftsynth.abstractor.montecarlo import label_monte_carlo

        with meter.stage("Monte Carlo outputs and labels"):
            return label_monte_carlo(system, inputs, params, onestep, x_s, N, out_props, out_bits, labels, outputs, stats), None
    noise = noise_maps(onestep.affine, system.diffusion, params.tau, discrete=system.time == "discrete")
    variances = np.empty((len(labels), system.n)) if keep else None
    total = len(labels)
    with meter.stage("moments and labels"):
        done = 0
        for start, mean, var in iter_moments(onestep, noise, x_s, N, max_rows=1 << 15):
            trace = var.sum(axis=1)
            chunk = label_moments(mean, var, trace, out_props, out_bits, delta=params.delta, stats=stats)
            labels[start : start + len(mean)] = chunk.astype(labels.dtype)
            if outputs is not None:
                outputs[start : start + len(mean)] = mean
                variances[start : start + len(mean)] = var
            done += len(mean)
            if progress is not None:
                progress(done / total)
    return "moment-bound", variances


def _notes(params: AbstractionParams, stats: LabelStats, out_props, eps, probabilistic: bool, labelling: str) -> dict:
    notes = {}
    e = "eps" if eps is None else f"eps = {eps:.4g}"
    for name, _ in out_props:
        if probabilistic:
            if stats.count[name] == 0:
                lower = stats.min_std
                if np.isfinite(lower) and lower > params.delta:
                    notes[name] = (
                        f"no state is labelled {name}: the output standard deviation is at least {lower:.3g} "
                        f"for every state, which exceeds delta = {params.delta:g}, so d(H_q(x), {name}) > delta"
                    )
                else:
                    best = stats.min_upper.get(name, np.inf)
                    notes[name] = f"no state is labelled {name}: the smallest distance bound is {best:.3g} > delta = {params.delta:g}"
            elif labelling == "monte-carlo":
                sc = getattr(stats, "sample_count", {}).get(name, {})
                notes[name] = (
                    f"{name} on states with the Monte Carlo estimate d^r_M(H_q(x), {name}) <= delta - theta = "
                    f"{params.delta - params.theta:g}; the sample-count theorem asks M = 10^{sc.get('log10_M_required', 0):.1f} "
                    f"samples for confidence {params.confidence:g}; the {params.samples} samples used give confidence "
                    f"{sc.get('confidence_with_M', 0):.3g} (Euler-Maruyama bias not included)"
                )
            else:
                notes[name] = (
                    f"{name} on states with d(H_q(x), {name}) <= delta = {params.delta:g} (exact-moment upper bound "
                    f"sqrt(tr Cov + dist_2(m, A)^2)); the concrete system is then within {e} + delta of {name}"
                )
        elif params.labelling == "robust":
            notes[name] = f"{name} on states whose output's {e} ball lies in {name}: guarantees {name} itself (noise-free systems)"
        else:
            notes[name] = f"{name} on states whose output lies in {name}: guarantees the {e} inflation of {name}"
    return notes


def _suggestion(L: int, N: int, keep: bool, itemsize: int) -> str:
    tips = [f"a smaller N ({L}^{N - 1} = {format_count(L ** (N - 1))} states needs about 1/{L} of this)"]
    if keep:
        tips.append("not keeping all outputs (labels are computed in chunks)")
        if itemsize == 8:
            tips.append("precision = 'float32'")
    return "try " + ", or ".join(tips)
