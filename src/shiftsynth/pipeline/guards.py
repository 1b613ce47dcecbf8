"""Size guards: refuse a request that cannot finish in reasonable memory or time, before the work starts.

Each guard estimates the request, logs the plan (``-v`` shows it) and raises a
:class:`~shiftsynth.errors.CapacityError` that names what set the size (the spec
file and line of ``[abstraction].N``, or ``--N``) and the option that raises the
limit (``--memory-limit GB`` for memory, ``--max-states S`` for work).

* :func:`check_outputs` (before certifying): nonlinear outputs are integrated by
  RK4 over the whole prefix tree, in every pass over the outputs; the cost per
  state is measured on a small probe and extrapolated.
* :func:`check_synthesis` (before abstracting): the whole synthesis, labels, the game
  on the product and the strategy, at bytes per state measured by ``bench/scale.py``.
* :func:`check_verify` (before exporting for Storm): the product model and
  Storm's copy of it, at bytes per state and choice measured on the 3^14 traffic
  product (8.4 GB peak for 8 x 3^14 product states and 3 choices each).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Mapping
from typing import Any

import numpy as np

from shiftsynth.core.memory import BASE_BYTES, MemoryEstimate, check_fits, format_count, max_states
from shiftsynth.core.spec import NonlinearDrift, Spec
from shiftsynth.dynamics.outputs import one_step
from shiftsynth.errors import CapacityError

__all__ = [
    "NONLINEAR_MAX_STATES",
    "check_outputs",
    "check_synthesis",
    "check_verify",
    "estimate_synthesis",
    "estimate_verify",
    "locate",
    "nonlinear_seconds",
]

logger = logging.getLogger(__name__)

#: abstract states with nonlinear outputs allowed by default (about ten minutes of RK4 on this machine kind)
NONLINEAR_MAX_STATES = 3**12
#: passes over all outputs a synthesis makes (the parameter engine about three, abstraction and initial state one each)
PASSES = 5
#: bytes per (state + choice) of the product model we build and of Storm's model and check, per state of the full
#: product (automaton states kept x abstract states): ``verify`` on the 3^14 traffic product peaked at 8.4 GB
OURS_BYTES, STORM_BYTES = 15, 40
#: peak bytes, above the interpreter and the labels, of the game solver per product state (automaton states x
#: abstract states) and of strategy and schedule extraction per abstract state (the solver's results included):
#: measured by bench/scale.py on traffic_noisefree (17 automaton states, N = 16: 1.28 and 26.5), times 1.5
SOLVE_DECIBYTES, STRATEGY_BYTES = 19, 40  # 1.9 bytes per product state (integers: no float overflow for any N)


def locate(err: CapacityError, spec: Spec, overrides: Mapping[str, Any]) -> CapacityError:
    """The refusal ``err`` located at what set N: ``--N``, ``[abstraction].N`` or ``[abstraction].epsilon``.

    Parameters
    ----------
    err : CapacityError
    spec : Spec
    overrides : mapping
        The command-line overrides (``N``, ``epsilon``, ...).

    Returns
    -------
    CapacityError
    """
    if overrides.get("N") is not None:
        return err.located(path=spec.path, key="--N")
    for key in ("abstraction.N", "abstraction.epsilon"):
        line = spec.lines.get(key)
        if line is not None:
            return err.located(path=spec.path, line=line, key=key)
    return err.located(path=spec.path)


def nonlinear_seconds(spec: Spec, N: int, *, probe_rows: int = 2048) -> float:
    """Estimated seconds of one pass over the ``|U|^N`` nonlinear outputs (measured on ``probe_rows`` states).

    Parameters
    ----------
    spec : Spec
    N : int
    probe_rows : int

    Returns
    -------
    float
    """
    a, L = spec.abstraction, spec.inputs.n_letters
    step = one_step(spec.system, spec.inputs, a.tau)
    rng = np.random.default_rng(0)
    Y = rng.normal(scale=1e-3, size=(probe_rows, spec.system.n))
    t0 = time.perf_counter()
    step.step_all(Y)
    per_row_letter = (time.perf_counter() - t0) / (probe_rows * L)
    nodes = sum(L**k for k in range(1, N + 1))  # every node of the prefix tree is one integration
    return nodes * per_row_letter


def _seconds(s: float) -> str:
    if s < 120:
        return f"{s:.0f} s"
    if s < 7200:
        return f"{s / 60:.0f} min"
    if s < 2 * 86400:
        return f"{s / 3600:.1f} h"
    return f"{s / 86400:.3g} days"


def check_outputs(spec: Spec, overrides: Mapping[str, Any]) -> None:
    """Refuse nonlinear outputs of more states than allowed, with the estimated time (before any work).

    The limit is ``--max-states`` (:func:`shiftsynth.core.memory.limits`), else
    :data:`NONLINEAR_MAX_STATES`. Linear systems are guarded by the parameter
    engine's pass budget and the abstraction's memory estimate instead.

    Parameters
    ----------
    spec : Spec
    overrides : mapping
        The command-line overrides (for the location of the refusal).

    Raises
    ------
    CapacityError
    """
    N = spec.abstraction.N
    if N is None or not isinstance(spec.system.drift, NonlinearDrift):
        return
    L = spec.inputs.n_letters
    states = L**N
    limit = max_states() or NONLINEAR_MAX_STATES
    if states <= min(limit, 3**8):
        return
    seconds = nonlinear_seconds(spec, N) if N < 40 else float("inf")
    est = f"about {_seconds(seconds)} per pass over the outputs, {PASSES} passes" if np.isfinite(seconds) else "far too long"
    logger.info("plan: nonlinear outputs by RK4 for %s^%d = %s states: %s", L, N, format_count(states), est)
    if states > limit:
        err = CapacityError(
            f"N = {N} gives {L}^{N} = {format_count(states)} abstract states with nonlinear outputs (RK4 over the prefix tree): "
            f"{est}; more than the {format_count(limit)} states allowed for nonlinear outputs; "
            "choose a smaller N, or raise --max-states"
        )
        raise locate(err, spec, overrides)


def estimate_synthesis(n_states: int, n_automaton_states: int, n_props: int) -> MemoryEstimate:
    """Peak memory of a synthesis (abstraction, game, strategy), an upper estimate from measured rates.

    Parameters
    ----------
    n_states : int
        Abstract states ``L^N``.
    n_automaton_states : int
    n_props : int
        Propositions labelled (the label width).

    Returns
    -------
    MemoryEstimate

    Examples
    --------
    >>> estimate_synthesis(3**16, 17, 4).describe()
    '1.84 GB (interpreter 200 MB, labels 41.1 MB, strategy and schedule 1.6 GB)'
    """
    label_bytes = 1 if n_props <= 8 else 2 if n_props <= 16 else 4 if n_props <= 32 else 8
    game = n_states * n_automaton_states * SOLVE_DECIBYTES // 10
    strategy = n_states * STRATEGY_BYTES
    # the stages run one after the other: the peak is the larger of the two (the strategy's figure includes the game's results)
    stage = {"game on the product": game} if game >= strategy else {"strategy and schedule": strategy}
    return MemoryEstimate({"interpreter": BASE_BYTES, "labels": n_states * label_bytes, **stage})


def check_synthesis(n_letters: int, N: int, n_automaton_states: int, n_props: int, *, spec: Spec, overrides: Mapping[str, Any]) -> MemoryEstimate:
    """Refuse a synthesis whose estimated peak memory exceeds the limit (before abstracting), and log the plan.

    Raises
    ------
    CapacityError
        Naming the spec file and line of N (or ``--N``) and ``--memory-limit``.
    """
    states = n_letters**N
    est = estimate_synthesis(states, n_automaton_states, n_props)
    logger.info(
        "plan: %d^%d = %s abstract states, product with %d automaton states: estimated peak %s",
        n_letters,
        N,
        format_count(states),
        n_automaton_states,
        est.describe(),
    )
    what = f"synthesis on {n_letters}^{N} = {format_count(states)} abstract states with a {n_automaton_states}-state automaton"
    try:
        check_fits(est, what=what, suggestion="choose a smaller N")
    except CapacityError as err:
        raise locate(err, spec, overrides) from None
    return est


def estimate_verify(n_product_states: int, n_letters: int) -> MemoryEstimate:
    """Peak memory of checking a product with Storm (our model plus Storm's), an upper estimate.

    Parameters
    ----------
    n_product_states : int
        Automaton states kept times abstract states.
    n_letters : int
        Choices per state.

    Returns
    -------
    MemoryEstimate

    Examples
    --------
    >>> estimate_verify(8 * 3**14, 3).describe()
    '7.84 GB (product model (ours) 2.14 GB, Storm model and check 5.7 GB)'
    """
    items = n_product_states * (1 + n_letters)
    return MemoryEstimate({"product model (ours)": items * OURS_BYTES, "Storm model and check": items * STORM_BYTES})


def check_verify(n_automaton_states: int, n_states: int, n_letters: int, *, spec: Spec, overrides: Mapping[str, Any]) -> MemoryEstimate:
    """Refuse a Storm check whose estimated memory exceeds the limit (before exporting anything).

    Parameters
    ----------
    n_automaton_states : int
        Reachable automaton states of the product.
    n_states : int
        Abstract states.
    n_letters : int
    spec : Spec
    overrides : mapping

    Returns
    -------
    MemoryEstimate

    Raises
    ------
    CapacityError
    """
    est = estimate_verify(n_automaton_states * n_states, n_letters)
    logger.info("plan: product of %d automaton states x %s abstract states for Storm: about %s", n_automaton_states, f"{n_states:,}", est.describe())
    what = f"checking the product ({n_automaton_states} x {n_states:,} states) with Storm"
    try:
        check_fits(est, what=what, suggestion="choose a smaller N")
    except CapacityError as err:
        raise locate(err, spec, overrides) from None
    return est
