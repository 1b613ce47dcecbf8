"""Validated, immutable model of a spec file: system, inputs, certificate, parameters.

These types are what the spec reader (:mod:`shiftsynth.specs`) produces and what
every later stage consumes. They are plain frozen dataclasses holding read-only
arrays; all validation against the user's file happens in the reader, the
constructors here only check internal consistency (shapes).

Conventions (``docs/theory.md``): the state dimension is ``n``,
the controlled input dimension ``m``, the adversarial input dimension ``d``,
``p`` Brownian motions. Inputs are finite sets of named modes; a mode of a
switched system carries its own dynamics instead of (or as well as) a vector.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from shiftsynth.core._arrays import freeze_fields
from shiftsynth.core.sets import ModeSet, OutputSet
from shiftsynth.errors import ShapeError

__all__ = [
    "AbstractionParams",
    "CertificateSpec",
    "Diffusion",
    "Inputs",
    "LinearDrift",
    "NonlinearDrift",
    "Proposition",
    "SimulationParams",
    "Spec",
    "Specification",
    "SwitchedDrift",
    "System",
]


def _check(name: str, arr, shape) -> None:
    got = np.shape(arr)
    if len(got) != len(shape) or any(s is not None and s != g for s, g in zip(shape, got, strict=False)):
        want = "(" + ", ".join("*" if s is None else str(s) for s in shape) + ")"
        raise ShapeError(f"{name} has shape {got}; expected {want}")


@dataclass(frozen=True, slots=True, eq=False)
class LinearDrift:
    """Affine drift ``A x + B u + D w + c``.

    Parameters
    ----------
    A : ndarray, shape (n, n)
    B : ndarray, shape (n, m)
    c : ndarray, shape (n,)
    D : ndarray, shape (n, d), optional
        How adversarial inputs enter; ``None`` without adversarial modes.
    """

    A: np.ndarray
    B: np.ndarray
    c: np.ndarray
    D: np.ndarray | None = None

    def __post_init__(self) -> None:
        n = np.shape(self.A)[0]
        _check("A", self.A, (n, n))
        _check("B", self.B, (n, None))
        _check("c", self.c, (n,))
        if self.D is not None:
            _check("D", self.D, (n, None))
        freeze_fields(self, ("A", "B", "c", "D"), float)


@dataclass(frozen=True, slots=True, eq=False)
class SwitchedDrift:
    """Switched affine drift: mode ``i`` has ``A[i] x + c[i]`` (plus ``D w``).

    Parameters
    ----------
    A : ndarray, shape (k, n, n)
    c : ndarray, shape (k, n)
    D : ndarray, shape (n, d), optional
    """

    A: np.ndarray
    c: np.ndarray
    D: np.ndarray | None = None

    def __post_init__(self) -> None:
        k, n = np.shape(self.A)[:2]
        _check("A", self.A, (k, n, n))
        _check("c", self.c, (k, n))
        if self.D is not None:
            _check("D", self.D, (n, None))
        freeze_fields(self, ("A", "c", "D"), float)


@dataclass(frozen=True, slots=True, eq=False)
class NonlinearDrift:
    """Nonlinear drift given by one expression per state component.

    Parameters
    ----------
    exprs : tuple of Expr
        ``exprs[i]`` is ``f_i(x, u, w)`` (see :mod:`shiftsynth.core.expr`).
    texts : tuple of str
        The source text of each expression, for reports.
    """

    exprs: tuple
    texts: tuple[str, ...]


Drift = LinearDrift | SwitchedDrift | NonlinearDrift


@dataclass(frozen=True, slots=True, eq=False)
class Diffusion:
    """Diffusion term ``sigma(x) dW``.

    Parameters
    ----------
    kind : {"none", "multiplicative", "additive"}
        ``multiplicative``: ``sum_j G[j] x dW_j``; ``additive``: ``Sigma dW``.
        In discrete time the same matrices scale standard normal increments per step.
    G : ndarray, shape (p, n, n), optional
    Sigma : ndarray, shape (n, p), optional
    """

    kind: Literal["none", "multiplicative", "additive"]
    G: np.ndarray | None = None
    Sigma: np.ndarray | None = None

    def __post_init__(self) -> None:
        freeze_fields(self, ("G", "Sigma"), float)

    @property
    def is_zero(self) -> bool:
        """True when the diffusion vanishes identically."""
        if self.kind == "none":
            return True
        mat = self.G if self.kind == "multiplicative" else self.Sigma
        return not np.any(mat)

    def scaled(self, g: float) -> Diffusion:
        """Return the same diffusion with every matrix multiplied by ``g``."""
        if self.kind == "multiplicative":
            return Diffusion("multiplicative", G=g * self.G)
        if self.kind == "additive":
            return Diffusion("additive", Sigma=g * self.Sigma)
        return self


@dataclass(frozen=True, slots=True, eq=False)
class System:
    """The concrete control system.

    Parameters
    ----------
    name : str
    time : {"continuous", "discrete"}
    time_unit : str
    n : int
        State dimension.
    drift : LinearDrift | SwitchedDrift | NonlinearDrift
    diffusion : Diffusion
    """

    name: str
    time: Literal["continuous", "discrete"]
    time_unit: str
    n: int
    drift: Drift
    diffusion: Diffusion

    @property
    def is_linear(self) -> bool:
        """Linear or affine drift (possibly switched) with linear or additive diffusion."""
        return not isinstance(self.drift, NonlinearDrift)

    def with_diffusion(self, diffusion: Diffusion) -> System:
        """Return a copy with another diffusion term."""
        return System(self.name, self.time, self.time_unit, self.n, self.drift, diffusion)


@dataclass(frozen=True, slots=True, eq=False)
class Inputs:
    """The finite input alphabet.

    Parameters
    ----------
    names : tuple of str
        Controlled mode names, in index order.
    values : ndarray, shape (k, m)
        Input vector of each mode (``m = 0`` for purely switched systems).
    quantization : float
        ``mu`` when the modes come from quantised boxes, else 0.
    boxes : ndarray, shape (b, m, 2), optional
        The boxes that were quantised (for reports and rho).
    adversarial_names : tuple of str
        Environment mode names (empty without adversarial inputs).
    adversarial_values : ndarray, shape (k_a, d)
    """

    names: tuple[str, ...]
    values: np.ndarray
    quantization: float = 0.0
    boxes: np.ndarray | None = None
    adversarial_names: tuple[str, ...] = ()
    adversarial_values: np.ndarray | None = None

    def __post_init__(self) -> None:
        _check("inputs.values", self.values, (len(self.names), None))
        if self.adversarial_values is not None:
            _check(
                "inputs.adversarial.values",
                self.adversarial_values,
                (len(self.adversarial_names), None),
            )
        freeze_fields(self, ("values", "boxes", "adversarial_values"), float)

    @property
    def n_modes(self) -> int:
        """Number of controlled modes."""
        return len(self.names)

    @property
    def n_adversarial(self) -> int:
        """Number of environment modes (0 without adversarial inputs)."""
        return len(self.adversarial_names)

    @property
    def n_letters(self) -> int:
        """Size of the abstract input alphabet (pairs when adversarial)."""
        return self.n_modes * max(self.n_adversarial, 1)


@dataclass(frozen=True, slots=True, eq=False)
class CertificateSpec:
    """The ``[certificate]`` section: given P (to verify) or nothing (LMI search).

    Parameters
    ----------
    kind : {"quadratic"}
    P : ndarray, shape (n, n), optional
    kappa : float, optional
        A claimed rate, verified and reported.
    objective : {"rate", "eps"}
        What an LMI search optimises: the decay rate (paper) or the certified
        precision of the exact-moment relation (docs/theory.md).
    """

    kind: str = "quadratic"
    P: np.ndarray | None = None
    kappa: float | None = None
    objective: Literal["rate", "eps"] = "rate"

    def __post_init__(self) -> None:
        freeze_fields(self, ("P",), float)


@dataclass(frozen=True, slots=True, eq=False)
class AbstractionParams:
    """The ``[abstraction]`` section.

    Parameters
    ----------
    tau : float
        Sampling time (> 0).
    epsilon : float, optional
        Requested precision; exactly one of ``epsilon`` and ``N`` is usually given.
    N : int, optional
        Fixed temporal horizon.
    source : ndarray of float, shape (n,), or "optimal"
    outputs : {"noise-free", "probabilistic"}
    domain : ndarray, shape (n, 2), optional
        Compact set D where a bound needs one.
    labelling : {"point", "robust"}
    delta : float, optional
        Inflation radius for probabilistic (S_q) labels.
    theta : float
        Monte Carlo precision for S_q labels of nonlinear systems.
    samples : int
        Monte Carlo sample count M.
    confidence : float
        Confidence ``1 - pi`` asked of the sample-count theorem.
    seed : int
        Seed of every random stream.
    precision : {"float64", "float32"}
    relation : {"auto", "exact-moment", "tube", "theorem1", "theorem2", "theorem3", "theorem4"}
        Which sound condition defines the relation in use.
    """

    tau: float
    epsilon: float | None = None
    N: int | None = None
    source: np.ndarray | str = "optimal"
    outputs: Literal["noise-free", "probabilistic"] = "noise-free"
    domain: np.ndarray | None = None
    labelling: Literal["point", "robust"] = "point"
    delta: float | None = None
    theta: float = 0.05
    samples: int = 2000
    confidence: float = 0.95
    seed: int = 0
    precision: Literal["float64", "float32"] = "float64"
    relation: str = "auto"
    max_N: int = 200

    def __post_init__(self) -> None:
        if not isinstance(self.source, str):
            freeze_fields(self, ("source",), float)
        freeze_fields(self, ("domain",), float)


@dataclass(frozen=True, slots=True, eq=False)
class Proposition:
    """A named proposition: a set of outputs or a set of modes.

    Parameters
    ----------
    name : str
    region : OutputSet or ModeSet
    text : str
        How the spec file wrote it, for reports.
    """

    name: str
    region: OutputSet | ModeSet
    text: str = ""

    @property
    def over_inputs(self) -> bool:
        """True for mode propositions (they label transitions)."""
        return isinstance(self.region, ModeSet)


@dataclass(frozen=True, slots=True, eq=False)
class Specification:
    """The ``[specification]`` section.

    Parameters
    ----------
    formula : str
        LTL formula over proposition names (parsed by :mod:`shiftsynth.specs`).
    line : int
        Line of the formula in the spec file (for error messages).
    prefer : str, optional
        Mode proposition whose long-run frequency is maximised.
    """

    formula: str
    line: int | None = None
    column: int | None = None
    prefer: str | None = None


@dataclass(frozen=True, slots=True, eq=False)
class SimulationParams:
    """The ``[simulation]`` section: defaults of ``shiftsynth run`` and ``simulate``.

    Parameters
    ----------
    runs : int, optional
        Monte Carlo runs (the command's default when None).
    seed : int, optional
    periods : int, optional
        Sampling periods simulated.
    substeps : int
        Integrator substeps per period (continuous time).
    schedules : tuple of (str, str)
        Named schedules (``"a b (c d)^omega"`` over controlled mode names) simulated
        beside the refined controller, e.g. a schedule printed in a paper.
    """

    runs: int | None = None
    seed: int | None = None
    periods: int | None = None
    substeps: int = 50
    schedules: tuple = ()


@dataclass(frozen=True, slots=True, eq=False)
class RunParams:
    """``[run]``: where the game is solved.

    Parameters
    ----------
    backend : {"local", "dask"}
        ``local`` solves in this process; ``dask`` on a ``dask.distributed`` cluster
        (the optional extra ``shiftsynth[dask]``).
    scheduler : str, optional
        Address of an existing scheduler (``tcp://host:8786``); a ``LocalCluster``
        of this machine's cores when omitted.
    chunk_states : int, optional
        Shift states per chunk on the workers (rounded down to a power of the
        number of letters; default about 2^21).
    """

    backend: str = "local"
    scheduler: str | None = None
    chunk_states: int | None = None


@dataclass(frozen=True, slots=True, eq=False)
class Spec:
    """A whole, validated spec file.

    Parameters
    ----------
    path : str
    system : System
    inputs : Inputs
    certificate : CertificateSpec
    abstraction : AbstractionParams
    propositions : tuple of Proposition
    specification : Specification, optional
    initial : ndarray of float, shape (n,), optional
    lines : dict of str to int
        Line number of every key path (``"system.A"``), for later error messages.
    text : str
        The file's text.
    simulation : SimulationParams
    run : RunParams
    """

    path: str
    system: System
    inputs: Inputs
    certificate: CertificateSpec
    abstraction: AbstractionParams
    propositions: tuple[Proposition, ...] = ()
    specification: Specification | None = None
    initial: np.ndarray | None = None
    lines: dict = field(default_factory=dict)
    text: str = ""
    simulation: SimulationParams = field(default_factory=SimulationParams)
    run: RunParams = field(default_factory=RunParams)

    def __post_init__(self) -> None:
        freeze_fields(self, ("initial",), float)

    def where(self, key: str) -> str:
        """Return ``"path:line"`` for a key path (or the path alone)."""
        line = self.lines.get(key)
        return f"{self.path}:{line}" if line else str(self.path)

    def with_noise_scale(self, g: float) -> Spec:
        """Return the spec with every diffusion matrix multiplied by ``g`` (``g = 0`` removes the noise)."""
        return dataclasses.replace(self, system=self.system.with_diffusion(self.system.diffusion.scaled(g)))

    def proposition(self, name: str) -> Proposition:
        """Return the proposition called ``name``."""
        for p in self.propositions:
            if p.name == name:
                return p
        raise KeyError(name)

    @property
    def prop_names(self) -> tuple[str, ...]:
        """Names of all propositions in file order."""
        return tuple(p.name for p in self.propositions)
