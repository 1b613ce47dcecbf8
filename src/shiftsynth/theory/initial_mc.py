"""x0 against the random outputs of S_q for any system: a confidence-qualified Monte Carlo test.

The relations of the probabilistic-output abstraction S_q (the paper's Theorems 3 and 4 and
their initial sets, the theorems after Corollary 2) relate a deterministic x0 to ``x_q`` when

* Theorem 4: ``E ||x0 - H_q(x_q)||^2 <= eps^2`` (infinity norm, q = 2);
* Theorem 3: ``E[V(x0, H_q(x_q))] = E[(x0 - H_q)^T P (x0 - H_q)] <= level``.

For linear systems the moments of ``H_q`` are exact (:mod:`shiftsynth.theory.coverage`). For
any other system ``H_q(x_q)`` is sampled: ``M`` Euler-Maruyama paths from ``x_s`` through the
prefix tree, the same paths (same seed) the Monte Carlo labels use. With ``Y = ||x0 - H_q||^2``
(or ``V``) and its sample mean ``Ybar``, Cantelli's inequality gives, for ``t > 0``,

    P(E Y >= Ybar + t) <= s^2 / (s^2 + M t^2),     s^2 >= Var Y,

so the test ``Ybar < threshold`` holds with confidence at least
``1 - s^2 / (s^2 + M (threshold - Ybar)^2)``. The variance bound is the paper's moment bound
(its sample-count theorem, from Kloeden and Platen, Theorem 4.5.4):
``Var Y <= E ||x0 - H_q||^4 <= b(x0, 4) = (1 + ||x_s - x0||^4) exp(20 max(L_x, Z) N tau)``
(times ``c_up^2`` for ``V <= c_up ||.||^2``, ``c_up <= n lambda_max(P)``). It is sound and,
for stiff systems, astronomically large: the confidence is then reported as it is (near 0),
never rounded up. Everything is computed in logarithms.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from shiftsynth.core.relation import Relation, RelationKind
from shiftsynth.core.spec import Inputs, System
from shiftsynth.dynamics.random_outputs import monte_carlo_outputs
from shiftsynth.theory.coverage import Scan, scan_chunks

__all__ = ["MonteCarloRelatedness", "moment_bound_log", "monte_carlo_relatedness"]


@dataclass(frozen=True, slots=True, eq=False)
class MonteCarloRelatedness:
    """Estimated second moments of x0 against every random output, and the test's confidence.

    Parameters
    ----------
    distance : ndarray of float64, shape (n_states,)
        ``Ybar``: the sample mean of ``||x0 - H_q||_inf^2`` (Theorem 4) or of ``V(x0, H_q)`` (Theorem 3).
    threshold : float
        Related when ``distance < threshold`` (``eps^2`` or the relation's level).
    metric : {"moment", "P"}
    samples : int
        ``M``.
    log_variance_bound : float
        ``log s^2``, the sound bound on ``Var Y``.
    """

    distance: np.ndarray
    threshold: float
    metric: str
    samples: int
    log_variance_bound: float

    @property
    def related(self) -> np.ndarray:
        return self.distance < self.threshold

    def scan(self, win: np.ndarray | None = None) -> Scan:
        """Related states and the nearest ones, as :meth:`shiftsynth.theory.coverage.Relatedness.scan`."""
        return scan_chunks([(0, self.distance)], self.distance.size, lambda d: d < self.threshold, win)

    def confidence(self, state: int) -> float:
        """Lower bound on the probability that ``state`` is really related to x0 (0 when the estimate is not below the threshold)."""
        t = self.threshold - float(self.distance[state])
        if t <= 0:
            return 0.0
        # 1 - s^2 / (s^2 + M t^2) = 1 / (1 + exp(log s^2 - log(M t^2)))
        z = self.log_variance_bound - math.log(self.samples) - 2 * math.log(t)
        return 0.0 if z > 700 else 1.0 / (1.0 + math.exp(z))


def moment_bound_log(x0: ArrayLike, x_s: ArrayLike, *, L_x: float, Z: float, N: int, tau: float, p: int = 4) -> float:
    """``log b(x0, p)``, the paper's bound on ``E ||H_q - x0||^p`` (infinity norm).

    Examples
    --------
    >>> round(moment_bound_log([1.0, 0.0], [0.0, 0.0], L_x=0.0, Z=0.0, N=3, tau=0.5), 6)  # log(1 + 1)
    0.693147
    """
    far = float(np.abs(np.asarray(x0, float) - np.asarray(x_s, float)).max())
    return math.log1p(far**p) + p * (p + 1) * max(L_x, Z) * N * tau


def _second_moments(samples: np.ndarray, x0: np.ndarray, P: np.ndarray | None, block: int = 1 << 12) -> np.ndarray:
    """Per state: the mean over samples of ``||x0 - xi||_inf^2`` (P None) or ``(x0 - xi)^T P (x0 - xi)``."""
    S = samples.shape[0]
    out = np.empty(S)
    for s0 in range(0, S, block):  # chunks of states keep the (block, M, n) temporaries small
        e = samples[s0 : s0 + block] - x0
        y = np.abs(e).max(axis=2) ** 2 if P is None else np.einsum("smi,ij,smj->sm", e, P, e)
        out[s0 : s0 + block] = y.mean(axis=1)
    return out


def monte_carlo_relatedness(
    system: System,
    inputs: Inputs,
    tau: float,
    N: int,
    x0: ArrayLike,
    relation: Relation,
    *,
    samples: int,
    seed: int,
    substeps: int,
    L_x: float,
    Z: float,
) -> MonteCarloRelatedness:
    """The Monte Carlo test of x0 against every random output of S_q (see the module notes).

    Parameters
    ----------
    system, inputs : System, Inputs
    tau : float
    N : int
    x0 : ndarray, shape (n,)
    relation : Relation
        Theorem 3 (quadratic level) or Theorem 4 (moment distance eps).
    samples, seed, substeps : int
        ``M``, the seed and Euler-Maruyama substeps per period (those of the labels: the same paths).
    L_x, Z : float
        Infinity-norm Lipschitz constants of the drift (on the domain) and of the diffusion.

    Returns
    -------
    MonteCarloRelatedness
    """
    if relation.epsilon is None:
        raise ValueError("monte_carlo_relatedness: the relation certifies no eps, so nothing is related to x0")
    x0 = np.asarray(x0, float)
    xi = monte_carlo_outputs(system, inputs, np.asarray(relation.x_s, float), N, tau, samples=samples, substeps=substeps, seed=seed)
    log_b = moment_bound_log(x0, relation.x_s, L_x=L_x, Z=Z, N=N, tau=tau)
    if relation.kind is RelationKind.THEOREM3:
        P = np.asarray(relation.P, float)
        c_up = system.n * float(np.linalg.eigvalsh(P)[-1])  # V <= c_up ||e||_inf^2, so Var V <= c_up^2 b(x0, 4)
        level = float(relation.level) if relation.level is not None else float(np.linalg.eigvalsh(P)[0]) * float(relation.epsilon) ** 2
        return MonteCarloRelatedness(_second_moments(xi, x0, P), level, "P", samples, log_b + 2 * math.log(c_up))
    eps = float(relation.epsilon)
    return MonteCarloRelatedness(_second_moments(xi, x0, None), eps * eps, "moment", samples, log_b)
