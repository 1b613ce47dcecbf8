"""Where the game is solved: in this process (``local``), or on a ``dask.distributed`` cluster (``dask``).

The backend comes from, in this order: the ``backend`` override (``--backend``,
or ``shiftsynth.synthesize(..., backend="dask")``), the environment variable
``SHIFTSYNTH_BACKEND``, the spec's ``[run].backend``, and ``local``. The
scheduler address likewise from ``--scheduler``, ``SHIFTSYNTH_SCHEDULER`` and
``[run].scheduler``; without one a ``LocalCluster`` with one single-threaded
worker process per core is started before the abstraction and closed after the solve.

On the workers run the noise-free outputs and their labels (block ranges of the
output tree, gathered into the label array) and the fixpoint solve (every iterate,
chunked over shift states, persisted there); the winning region and the strategy's
layers are then gathered into the in-process layout, so everything after the solve
is the same on both backends, and so are the results, bit for bit.
"""

from __future__ import annotations

import dataclasses
import logging
import os
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

from shiftsynth.core.spec import RunParams, Spec
from shiftsynth.errors import MissingDependencyError, SolverError, SpecError

__all__ = [
    "ENV_BACKEND",
    "ENV_SCHEDULER",
    "INSTALL_HINT",
    "Distributed",
    "dask_arena_factory",
    "open_backend",
    "solver_arena",
    "unordered_map",
    "with_environment",
]

logger = logging.getLogger(__name__)

#: environment variable naming the backend (``local`` or ``dask``)
ENV_BACKEND = "SHIFTSYNTH_BACKEND"
#: environment variable with the address of an existing Dask scheduler
ENV_SCHEDULER = "SHIFTSYNTH_SCHEDULER"
INSTALL_HINT = "install the optional extra: pip install 'shiftsynth[dask]' (it brings dask[distributed])"


def with_environment(spec: Spec, *, environ: dict | None = None) -> Spec:
    """``spec`` with ``[run]`` entries replaced from ``SHIFTSYNTH_BACKEND`` and ``SHIFTSYNTH_SCHEDULER``.

    :func:`~shiftsynth.pipeline.prepare.load_spec` applies it before the overrides,
    which gives the stated order: override, environment, spec file.

    Examples
    --------
    >>> from shiftsynth.core.spec import RunParams
    >>> class S:  # a stand-in with a ``run`` field
    ...     run = RunParams()
    >>> with_environment(S(), environ={}).run.backend
    'local'
    """
    env = os.environ if environ is None else environ
    changes: dict[str, Any] = {}
    if env.get(ENV_BACKEND):
        value = env[ENV_BACKEND].strip().lower()
        if value not in ("local", "dask"):
            raise SpecError(f"{ENV_BACKEND} must be 'local' or 'dask'; got {env[ENV_BACKEND]!r}")
        changes["backend"] = value
    if env.get(ENV_SCHEDULER):
        changes["scheduler"] = env[ENV_SCHEDULER].strip()
    return dataclasses.replace(spec, run=dataclasses.replace(spec.run, **changes)) if changes else spec


def _require_dask() -> None:
    try:
        import dask.array  # noqa: F401
        import distributed  # noqa: F401
    except ImportError as err:
        raise MissingDependencyError(f"the Dask backend needs dask[distributed], which is not installed ({err}); {INSTALL_HINT}") from None


@contextmanager
def _client(scheduler: str | None) -> Iterator[object]:
    from distributed import Client, LocalCluster

    for name in ("distributed", "bokeh", "tornado"):  # their INFO lines would drown the stage lines of -v
        logging.getLogger(name).setLevel(max(logging.WARNING, logging.getLogger(name).getEffectiveLevel()))
    if scheduler:
        try:
            client = Client(scheduler, timeout="20s")
        except OSError as err:
            hint = "check --scheduler, SHIFTSYNTH_SCHEDULER or [run].scheduler, or omit it for a LocalCluster"
            raise SolverError(f"cannot reach the Dask scheduler at {scheduler}: {err}", hint=hint) from None
        with client:
            yield client
        return
    workers = max(1, os.cpu_count() or 1)
    logger.info("dask: starting a LocalCluster of %d single-threaded worker processes", workers)
    cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=":0", silence_logs=logging.ERROR)
    with cluster, Client(cluster) as client:
        logger.info("dask: dashboard at %s", client.dashboard_link)
        yield client


def dask_arena_factory(client: Any, chunk_states: int | None = None) -> Callable:
    """A function turning the in-process arena into the chunked arena on ``client``'s cluster."""
    from shiftsynth.solvers.dask_arena import DaskShiftProductArena

    def make(local):
        arena = DaskShiftProductArena(local, client, chunk_states=chunk_states)
        workers = len(client.scheduler_info().get("workers", {}))
        logger.info("dask: %s product states, %d chunks of %s shift states, %d workers", f"{local.n_states:,}", arena.n_c, f"{arena.S:,}", workers)
        return arena

    return make


def unordered_map(client: Any) -> Callable:
    """``run(fn, items)``: ``fn`` of every item on the workers, results as they finish (each is released then)."""
    from distributed import as_completed

    def run(fn: Callable, items: list) -> Iterator:
        for future in as_completed(client.map(fn, items, pure=False)):
            yield future.result()
            future.release()

    return run


@dataclass(frozen=True, slots=True)
class Distributed:
    """An open Dask backend: what the abstraction and the solver use of it.

    Parameters
    ----------
    arena : callable
        In-process arena -> chunked arena on the cluster (:func:`dask_arena_factory`).
    map : callable
        ``map(fn, items)`` on the workers, results in completion order (:func:`unordered_map`).
    """

    arena: Callable
    map: Callable


@contextmanager
def open_backend(run: RunParams) -> Iterator[Distributed | None]:
    """The backend of ``[run]`` (None for ``local``), with its cluster open for the ``with`` block."""
    if run.backend == "local":
        yield None
        return
    _require_dask()
    with _client(run.scheduler) as client:
        yield Distributed(arena=dask_arena_factory(client, run.chunk_states), map=unordered_map(client))


@contextmanager
def solver_arena(run: RunParams) -> Iterator[Callable | None]:
    """The arena factory of the backend (None for ``local``), with its cluster open for the ``with`` block."""
    with open_backend(run) as backend:
        yield None if backend is None else backend.arena
