"""Load a spec, find or verify its certificate, and evaluate every bisimulation condition.

This is what ``shiftsynth check`` computes; every later step starts from its
:class:`Certified` result.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from shiftsynth.core.analysis import Analysis, certified_verdict
from shiftsynth.core.memory import max_states
from shiftsynth.core.relation import Relation
from shiftsynth.core.spec import AbstractionParams, LinearDrift, Spec, System
from shiftsynth.dynamics.jacobians import drift_matrices
from shiftsynth.errors import CapacityError, CertificateError, NotCertifiableError, ShiftsynthError, SolverError, SpecError, UnsupportedError
from shiftsynth.pipeline.backend import with_environment
from shiftsynth.pipeline.cache import CertificateCache, cache_enabled, cached_certificate
from shiftsynth.pipeline.guards import check_outputs, locate
from shiftsynth.specs.loader import load_spec as _read_spec
from shiftsynth.theory.certificate import Certificate, certificate_from_given, find_certificate_auto, no_certificate
from shiftsynth.theory.parameters import analyse, noise_tolerance

__all__ = ["Certified", "SpecSource", "certify", "find_certificate", "load_spec", "max_noise", "with_overrides"]

#: what the pipeline's entry points accept as a spec: a path, or a loaded :class:`Spec`
SpecSource = str | Path | Spec

_OVERRIDES = ("N", "epsilon", "outputs", "delta", "backend", "scheduler", "chunk_states")
_RUN_OVERRIDES = ("backend", "scheduler", "chunk_states")


def load_spec(source: SpecSource, **overrides: Any) -> Spec:
    """Read a spec file (or take a :class:`Spec`) and apply overrides.

    Parameters
    ----------
    source : str, Path or Spec
        A TOML spec file, or an already loaded spec.
    **overrides
        ``N``, ``epsilon``, ``outputs`` and ``delta`` replace the ``[abstraction]``
        entries of the same name, ``backend``, ``scheduler`` and ``chunk_states``
        those of ``[run]`` (None leaves an entry as it is).

    Returns
    -------
    Spec

    Raises
    ------
    SpecError
        With ``file:line`` of the offending key for a bad file, or naming the
        override for a bad override.
    """
    spec = source if isinstance(source, Spec) else _read_spec(source)
    return with_overrides(with_environment(spec), **overrides)


def with_overrides(spec: Spec, **overrides: Any) -> Spec:
    """Return ``spec`` with ``[abstraction]`` entries replaced (see :func:`load_spec`)."""
    unknown = sorted(set(overrides) - set(_OVERRIDES))
    if unknown:
        raise TypeError(f"unknown override {unknown[0]!r}; overrides are: {', '.join(_OVERRIDES)}")
    changes = {k: v for k, v in overrides.items() if v is not None and k not in _RUN_OVERRIDES}
    spec = _with_run(spec, {k: v for k, v in overrides.items() if v is not None and k in _RUN_OVERRIDES})
    if not changes:
        return spec
    if changes.get("N", 1) < 1:
        raise SpecError(f"--N must be >= 1; got {changes['N']}")
    for name in ("epsilon", "delta"):
        if name in changes and changes[name] <= 0:
            raise SpecError(f"--{name} must be > 0; got {changes[name]}")
    a = spec.abstraction
    fields = {f.name: getattr(a, f.name) for f in dataclasses.fields(a)}
    fields.update(changes)
    if fields["outputs"] == "probabilistic" and fields["delta"] is None:
        raise SpecError("probabilistic outputs need a delta ([abstraction].delta or --delta)")
    return dataclasses.replace(spec, abstraction=AbstractionParams(**fields))


def _with_run(spec: Spec, changes: dict) -> Spec:
    """``spec`` with ``[run]`` entries replaced (``backend``, ``scheduler``, ``chunk_states``)."""
    if not changes:
        return spec
    if changes.get("backend", "local") not in ("local", "dask"):
        raise SpecError(f"--backend must be 'local' or 'dask'; got {changes['backend']!r}")
    if changes.get("chunk_states", 1) < 1:
        raise SpecError(f"--chunk-states must be >= 1; got {changes['chunk_states']}")
    return dataclasses.replace(spec, run=dataclasses.replace(spec.run, **changes))


def find_certificate(spec: Spec, system: System | None = None, *, cache: bool = True) -> Certificate:
    """Verify the spec's ``[certificate].P``, or find a certificate (Lyapunov equation, cheap candidates, LMI).

    Parameters
    ----------
    spec : Spec
    system : System, optional
        The system to certify instead of ``spec.system`` (used to scale the noise).
    cache : bool
        Look the certificate up in (and store it into) the disk cache of
        :mod:`shiftsynth.pipeline.cache`; a cached P is re-verified before use.

    Returns
    -------
    Certificate

    Raises
    ------
    CertificateError
        With the spec location of ``certificate.P`` when a given P fails.
    NotCertifiableError
        When no certificate exists (an unstable mode; exit code 1).
    SolverError
        When a stable system's certificate does not verify numerically (exit code 3).
    """
    a, c = spec.abstraction, spec.certificate
    system = spec.system if system is None else system
    if c.P is not None:
        try:
            return certificate_from_given(c.P, system, spec.inputs, a.tau, kappa=c.kappa, domain=a.domain)
        except CertificateError as err:
            raise CertificateError(f"{spec.where('certificate.P')}: certificate.P: {err}") from None
    use_cache = cache and cache_enabled()
    mats = drift_matrices(system, spec.inputs, a.domain) if use_cache else []
    return cached_certificate(
        lambda: find_certificate_auto(system, spec.inputs, a.tau, domain=a.domain, kappa=c.kappa),
        mats,
        system,
        a.tau,
        kappa=c.kappa,
        cache=CertificateCache() if use_cache else None,
    )


@dataclass(frozen=True, slots=True, eq=False, kw_only=True)
class Certified:
    """A spec with its verified certificate and the evaluation of every condition.

    Parameters
    ----------
    spec : Spec
    certificate : Certificate
    analysis : Analysis
        Every condition sound and as printed, the horizon N, the relation in use.
    """

    spec: Spec
    certificate: Certificate
    analysis: Analysis

    @property
    def N(self) -> int:
        """The analysed horizon."""
        return self.analysis.N

    @property
    def relation(self) -> Relation | None:
        """The relation in use (None when no sound condition certifies one)."""
        return self.analysis.relation

    @property
    def certified(self) -> bool:
        """True when a sound condition certifies the requested precision (or some precision, when none is requested)."""
        return certified_verdict(self.analysis)[0]


def certify(source: SpecSource, *, budget: int | None = None, cache: bool = True, **overrides: Any) -> Certified:
    """Load a spec, certify its system and evaluate every bisimulation condition.

    Parameters
    ----------
    source : str, Path or Spec
    budget : int, optional
        Largest number of abstract states a pass over outputs may visit (default:
        :func:`shiftsynth.core.memory.limits`' ``max_states``, else the parameter engine's).
    cache : bool
        Use the disk cache of verified certificates (see :func:`find_certificate`).
    **overrides
        See :func:`load_spec`.

    Returns
    -------
    Certified

    Examples
    --------
    >>> import shiftsynth
    >>> c = shiftsynth.certify("examples/traffic_noisefree.toml")  # doctest: +SKIP
    >>> c.relation.kind, round(c.relation.epsilon_certified, 6)  # doctest: +SKIP
    (<RelationKind.EXACT_MOMENT: 'exact_moment'>, 0.000206)
    """
    spec = load_spec(source, **overrides)
    a = spec.abstraction
    if a.N is None and a.epsilon is None:
        raise SpecError("give [abstraction].N or [abstraction].epsilon", path=spec.path, line=spec.lines.get("abstraction"), key="abstraction")
    if spec.system.drift is None:
        raise UnsupportedError("the system has no dynamics")
    check_outputs(spec, overrides)
    cert, failure = _certificate_or_tube(spec, cache)
    budget = max_states() if budget is None else budget
    kwargs = {} if budget is None else {"budget": budget}
    try:
        analysis = analyse(spec.system, spec.inputs, a, cert, initial=spec.initial, **kwargs)
    except CapacityError as err:
        raise locate(err, spec, overrides) from None
    if failure is not None and analysis.in_use != "tube":
        raise failure  # the relation chosen needs the certificate that failed
    return Certified(spec=spec, certificate=cert, analysis=analysis)


def _tube_may_serve(spec: Spec) -> bool:
    """True when the exact tube (which needs no certificate) can be the relation in use."""
    a = spec.abstraction
    return a.outputs == "noise-free" and a.relation in ("tube", "auto") and isinstance(spec.system.drift, LinearDrift)


def _certificate_or_tube(spec: Spec, cache: bool) -> tuple[Certificate, ShiftsynthError | None]:
    """The verified certificate; or, when it fails but the tube may serve, a placeholder and the failure.

    An unstable system (:class:`NotCertifiableError`) is never excused: the tube fails there too.
    Nor is a given ``[certificate].P`` that fails to verify: the spec states something false, which
    is bad input whichever relation is used.
    """
    try:
        return find_certificate(spec, cache=cache), None
    except NotCertifiableError:
        raise
    except (SolverError, CertificateError) as err:
        if spec.certificate.P is not None or not _tube_may_serve(spec):
            raise
        return no_certificate(spec.system.n, str(err)), err


def max_noise(certified: Certified) -> dict:
    """The largest diffusion scale g for which the relation in use certifies the requested eps at N.

    Returns
    -------
    dict
        See :func:`shiftsynth.theory.parameters.noise_tolerance`, plus ``relation``, ``N``, ``epsilon``.

    Raises
    ------
    UnsupportedError
        Without a diffusion term or without a requested eps.
    """
    spec, a = certified.spec, certified.analysis
    if spec.system.diffusion.kind == "none":
        raise UnsupportedError("--max-noise needs a diffusion term to scale ([system.diffusion] kind is 'none')")
    eps = spec.abstraction.epsilon
    if eps is None:
        raise UnsupportedError("--max-noise needs [abstraction].epsilon")
    relation = a.in_use or ("exact_moment" if spec.system.is_linear else "theorem1")
    if relation.startswith("corollary"):
        relation = "exact_moment" if spec.system.is_linear else "theorem1"
    res = noise_tolerance(spec.system, spec.inputs, spec.abstraction, lambda system: find_certificate(spec, system, cache=False), relation, a.N, eps)
    res.update(relation=relation, N=a.N, epsilon=eps)
    return res
