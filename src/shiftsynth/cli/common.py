"""Arguments shared by the subcommands: the spec, its overrides, the limits; logging for ``-v``/``-vv``."""

from __future__ import annotations

import argparse
import logging
from contextlib import AbstractContextManager, nullcontext

__all__ = ["add_backend_arguments", "add_spec_argument", "configure_logging", "limits_of", "log_solver_details", "overrides"]

logger = logging.getLogger("shiftsynth.cli")


def _positive_int(text: str) -> int:
    try:
        value = int(text.replace("_", "").replace(",", ""))
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a positive integer; got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be a positive integer; got {text!r}")
    return value


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a positive number; got {text!r}") from None
    if not value > 0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"must be a positive number; got {text!r}")
    return value


def add_spec_argument(p: argparse.ArgumentParser) -> None:
    """The positional SPEC argument, the overrides every spec command accepts, and the limits of the request."""
    p.add_argument("spec", metavar="SPEC", help="TOML spec file")
    p.add_argument("--N", type=int, default=None, help="override [abstraction].N")
    p.add_argument("--epsilon", type=float, default=None, help="override [abstraction].epsilon")
    p.add_argument(
        "--memory-limit",
        type=_positive_float,
        default=None,
        metavar="GB",
        help="refuse requests estimated to need more memory than this (default: 90%% of the memory available)",
    )
    p.add_argument(
        "--max-states",
        type=_positive_int,
        default=None,
        metavar="S",
        help="abstract states one pass over all outputs may visit (default 3^16; 3^12 for nonlinear outputs)",
    )


def add_backend_arguments(p: argparse.ArgumentParser) -> None:
    """``--backend``, ``--scheduler`` and ``--chunk-states``: where the game is solved (overriding ``[run]``)."""
    p.add_argument(
        "--backend",
        choices=("local", "dask"),
        default=None,
        help="solve in this process (local, the default) or on a dask.distributed cluster (dask; pip install 'shiftsynth[dask]'); "
        "overrides SHIFTSYNTH_BACKEND and [run].backend",
    )
    p.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="address of an existing Dask scheduler (tcp://host:8786); default: a LocalCluster of this machine's cores",
    )
    p.add_argument(
        "--chunk-states", dest="chunk_states", type=_positive_int, default=None, metavar="S",
        help="shift states per chunk on the Dask workers (rounded down to a power of the number of letters; default about 2^21)",
    )  # fmt: skip


_OVERRIDE_NAMES = ("N", "epsilon", "outputs", "delta", "backend", "scheduler", "chunk_states")


def overrides(args: argparse.Namespace) -> dict:
    """The spec overrides given on the command line (``--N``, ``--epsilon``, ``--outputs``, ``--delta``, the backend)."""
    return {name: getattr(args, name) for name in _OVERRIDE_NAMES if getattr(args, name, None) is not None}


def limits_of(args: argparse.Namespace) -> AbstractContextManager:
    """The limits of ``--memory-limit`` and ``--max-states`` for the whole command (see :func:`shiftsynth.core.memory.limits`)."""
    gb, states = getattr(args, "memory_limit", None), getattr(args, "max_states", None)
    if gb is None and states is None:
        return nullcontext()
    from shiftsynth.core.memory import limits

    return limits(memory=None if gb is None else int(gb * 2**30), max_states=states)


def configure_logging(verbose: int) -> None:
    """``-v``: stage plans and timings (INFO of shiftsynth); ``-vv``: solver details (DEBUG, and the solvers' own INFO)."""
    if verbose <= 0:
        logging.getLogger("shiftsynth").setLevel(logging.WARNING)
        return
    from rich.logging import RichHandler

    from shiftsynth.cli.progress import stderr_console

    handler = RichHandler(console=stderr_console(), show_time=False, show_level=verbose > 1, show_path=False, markup=False, rich_tracebacks=False)
    handler.setFormatter(logging.Formatter("%(message)s" if verbose == 1 else "%(name)s: %(message)s"))
    root = logging.getLogger()
    root.handlers[:] = [handler]
    root.setLevel(logging.WARNING if verbose == 1 else logging.INFO)
    logging.getLogger("shiftsynth").setLevel(logging.INFO if verbose == 1 else logging.DEBUG)


def log_solver_details(check: dict, synthesis: dict | None = None) -> None:
    """``-vv``: the certificate search and the game solver's own figures (iterations, seconds, arena size)."""
    cert = check.get("certificate", {})
    logger.debug(
        "certificate: %s, verified rate kappa = %s, cond(P) = %s; notes: %s",
        cert.get("origin"), cert.get("kappa_verified"), cert.get("condition"), "; ".join(cert.get("notes", [])) or "-",
    )  # fmt: skip
    if synthesis is not None:
        keys = ("objective", "arena_states", "winning_states", "iterations", "seconds")
        logger.debug("game solver: %s", ", ".join(f"{k} = {synthesis[k]}" for k in keys if k in synthesis))
