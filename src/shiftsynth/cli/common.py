"""Steps shared by several subcommands: load a spec, certify it, analyse it."""

from __future__ import annotations

import dataclasses
import json
import logging
import sys
from dataclasses import dataclass

import numpy as np

from shiftsynth.abstractor.certificate import Certificate, certificate_from_given, search_certificate
from shiftsynth.abstractor.parameters import analyse
from shiftsynth.core.model import AbstractionParams, Spec
from shiftsynth.core.theorems import Analysis
from shiftsynth.errors import CertificateError, SpecError, UnsupportedError
from shiftsynth.specs.loader import load_spec

__all__ = ["Prepared", "add_spec_argument", "certify", "dump_json", "prepare", "with_overrides"]

logger = logging.getLogger(__name__)


def add_spec_argument(p) -> None:
    """The positional SPEC argument and the overrides every spec command accepts."""
    p.add_argument("spec", metavar="SPEC", help="TOML spec file")
    p.add_argument("--N", type=int, default=None, help="override [abstraction].N")
    p.add_argument("--epsilon", type=float, default=None, help="override [abstraction].epsilon")


def with_overrides(spec: Spec, args) -> Spec:
    """Apply ``--N`` / ``--epsilon`` (and ``--outputs`` / ``--delta`` where offered) to a spec."""
    changes = {}
    for name in ("N", "epsilon", "outputs", "delta"):
        value = getattr(args, name, None)
        if value is not None:
            changes[name] = value
    if not changes:
        return spec
    if changes.get("N", 1) < 1:
        raise SpecError(f"--N must be >= 1; got {changes['N']}")
    for name in ("epsilon", "delta"):
        if name in changes and changes[name] <= 0:
            raise SpecError(f"--{name} must be > 0; got {changes[name]}")
    a = spec.abstraction
    fields = {f: getattr(a, f) for f in a.__dataclass_fields__}
    fields.update(changes)
    if fields["outputs"] == "probabilistic" and fields["delta"] is None:
        raise SpecError("probabilistic outputs need a delta ([abstraction].delta or --delta)")
    return dataclasses.replace(spec, abstraction=AbstractionParams(**fields))


def certify(spec: Spec) -> Certificate:
    """Verify the spec's P, or find one by LMI search.

    Raises
    ------
    CertificateError
        With the spec location of ``certificate.P`` when a given P fails.
    """
    a = spec.abstraction
    c = spec.certificate
    if c.P is not None:
        try:
            return certificate_from_given(c.P, spec.system, spec.inputs, a.tau, kappa=c.kappa, domain=a.domain)
        except CertificateError as err:
            raise CertificateError(f"{spec.where('certificate.P')}: certificate.P: {err}") from None
    return search_certificate(spec.system, spec.inputs, a.tau, domain=a.domain, kappa=c.kappa)


@dataclass
class Prepared:
    """A loaded spec with its certificate and analysis."""

    spec: Spec
    cert: Certificate
    analysis: Analysis


def prepare(path: str, args=None, *, budget: int | None = None) -> Prepared:
    """Load, certify and analyse a spec file."""
    spec = load_spec(path)
    if args is not None:
        spec = with_overrides(spec, args)
    a = spec.abstraction
    if a.N is None and a.epsilon is None:
        raise SpecError("give [abstraction].N or [abstraction].epsilon", path=spec.path, line=spec.lines.get("abstraction"), key="abstraction")
    if spec.system.drift is None:
        raise UnsupportedError("the system has no dynamics")
    cert = certify(spec)
    kwargs = {} if budget is None else {"budget": budget}
    analysis = analyse(spec.system, spec.inputs, a, cert, initial=spec.initial, **kwargs)
    return Prepared(spec, cert, analysis)


def _default(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, np.integer | np.floating | np.bool_):
        return o.item()
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def dump_json(obj, stream=None) -> None:
    """Write ``obj`` as indented JSON (numpy-aware, non-finite floats as null)."""
    stream = stream or sys.stdout
    text = json.dumps(_clean(obj), indent=2, default=_default)
    stream.write(text + "\n")


def _clean(o):
    if isinstance(o, float):
        return o if np.isfinite(o) else None
    if isinstance(o, dict):
        return {str(k): _clean(v) for k, v in o.items()}
    if isinstance(o, list | tuple):
        return [_clean(v) for v in o]
    if isinstance(o, np.floating):
        return _clean(float(o))
    return o
