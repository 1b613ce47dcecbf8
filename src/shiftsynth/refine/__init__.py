"""Refinement stage: closed-loop simulation of the concrete system and validation.

So far this stage holds the closed-loop simulator and the validation metrics
(issue 7, part A); the refinement of strategies into controllers follows.

Representation: an input sequence is an array of *letters*, one per sampling
period (``letters[k]`` acts on ``[k tau, (k + 1) tau)``), a letter being a
controlled mode index or, with adversarial modes, the pair ``(c, e)`` encoded
``c * n_adversarial + e``. :func:`simulate` streams statistics over all runs
(mean, covariance, distances to named output sets, the moment-distance bound,
between-sample excursions) and keeps a few full trajectories; exact moments of
linear systems (:func:`exact_moments`) are the reference it is checked against;
:func:`validate` compares a simulation with a certified precision.

Examples
--------
>>> import numpy as np
>>> from shiftsynth.core.model import Diffusion, Inputs, LinearDrift, System
>>> from shiftsynth.core.sets import BoxSet
>>> sys_ = System("s", "continuous", "s", 1, LinearDrift(-np.eye(1), np.eye(1), np.zeros(1)),
...               Diffusion("multiplicative", G=0.2 * np.eye(1)[None]))
>>> inputs = Inputs(("off", "on"), np.array([[0.0], [1.0]]))
>>> safe = {"safe": BoxSet(np.array([0.0]), np.array([1.0]))}
>>> sim = simulate(sys_, inputs, np.zeros(1), [1, 1, 0, 1], 0.5, runs=4000, seed=0, sets=safe)
>>> exact = exact_moments(sys_, inputs, np.zeros(1), [1, 1, 0, 1], 0.5)
>>> bool(np.all(np.abs(sim.mean - exact.mean) <= 4 * sim.mean_se + 1e-12))
True
>>> validate(sim, 0.3, safe, exact=exact).verdict
'holds'
"""

from shiftsynth.refine.exact import ExactMoments as ExactMoments
from shiftsynth.refine.exact import exact_moments as exact_moments
from shiftsynth.refine.exact import moment_distance_bound as moment_distance_bound
from shiftsynth.refine.metrics import SetValidation as SetValidation
from shiftsynth.refine.metrics import Validation as Validation
from shiftsynth.refine.metrics import validate as validate
from shiftsynth.refine.simulate import NoiseFree as NoiseFree
from shiftsynth.refine.simulate import SetStats as SetStats
from shiftsynth.refine.simulate import Simulation as Simulation
from shiftsynth.refine.simulate import noise_free as noise_free
from shiftsynth.refine.simulate import simulate as simulate

__all__ = (
    "ExactMoments",
    "NoiseFree",
    "SetStats",
    "SetValidation",
    "Simulation",
    "Validation",
    "exact_moments",
    "moment_distance_bound",
    "noise_free",
    "simulate",
    "validate",
)
