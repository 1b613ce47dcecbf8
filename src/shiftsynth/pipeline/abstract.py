"""Build the labelled abstraction of a certified spec (``shiftsynth abstract``)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from shiftsynth.abstractor.build import build_abstraction
from shiftsynth.core.abstraction import Abstraction
from shiftsynth.pipeline.prepare import Certified, SpecSource, certify
from shiftsynth.pipeline.progress import SILENT, Progress

__all__ = ["Abstracted", "abstract"]


@dataclass(frozen=True, slots=True, eq=False, kw_only=True)
class Abstracted:
    """A certified spec and its labelled abstraction.

    Parameters
    ----------
    certified : Certified
    abstraction : Abstraction
    outputs : ndarray, shape (n_states, n), or None
        Noise-free outputs (means for S_q), when kept.
    variances : ndarray, shape (n_states, n), or None
        Output variances (S_q, linear systems), when kept.
    stats : dict
        Label statistics, timings and memory (JSON-ready).
    """

    certified: Certified
    abstraction: Abstraction
    outputs: np.ndarray | None
    variances: np.ndarray | None
    stats: dict


def abstract(
    source: SpecSource | Certified,
    *,
    keep_outputs: bool = False,
    memory_limit: int | None = None,
    progress: Progress = SILENT,
    run: Callable | None = None,
    **overrides: Any,
) -> Abstracted:
    """Compute the labels (and optionally the outputs) of all ``|U|^N`` symbolic states.

    Parameters
    ----------
    source : str, Path, Spec or Certified
        A spec (certified first, with ``overrides``) or a certified one.
    keep_outputs : bool
        Keep every output in memory (exports, ``abstract --out``).
    memory_limit : int, optional
        Bytes allowed (default: 90 % of the available memory); a request
        estimated above it is refused before anything is allocated.
    progress : Progress
    run : callable, optional
        ``run(fn, items)`` on the workers of an open Dask backend (``Distributed.map`` of
        :mod:`shiftsynth.pipeline.backend`): noise-free outputs and labels are computed there.
    **overrides
        See :func:`shiftsynth.load_spec`.

    Returns
    -------
    Abstracted
    """
    cert = source if isinstance(source, Certified) else certify(source, **overrides)
    spec, a, rel = cert.spec, cert.analysis, cert.relation
    x_s = rel.x_s if rel is not None else np.asarray(a.data["eta"]["source"], float)
    weight = rel.P if rel is not None else cert.certificate.P
    with progress.bar(f"abstracting {spec.inputs.n_letters}^{a.N} states") as update:
        built = build_abstraction(
            spec.system,
            spec.inputs,
            spec.abstraction,
            spec.propositions,
            a.N,
            x_s=x_s,
            relation=rel,
            weight=weight,
            keep_outputs=keep_outputs,
            memory_limit=memory_limit,
            progress=update,
            run=run,
        )
    return Abstracted(certified=cert, abstraction=built.abstraction, outputs=built.outputs, variances=built.variances, stats=built.stats)
