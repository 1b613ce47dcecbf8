"""The ``shiftsynth`` command: the only orchestrator of the pipeline and the only place with exit codes.

Exit codes: 0 success (realizable, certified), 1 a negative answer (not
realizable, not certified, disagreement), 2 bad input (argparse uses 2 too),
3 a solver failure. A :class:`~shiftsynth.errors.ShiftsynthError` prints as one
``shiftsynth: <message>`` block on stderr without a traceback; ``--debug``
re-raises it.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys
from collections.abc import Sequence

from shiftsynth import __version__
from shiftsynth.errors import ShiftsynthError

__all__ = ["entry", "limit_blas_threads", "main"]

#: subcommand modules under ``shiftsynth.cli``; each defines ``register(subparsers, parent)``
COMMANDS = ("check", "abstract", "translate", "synthesize", "export", "verify", "simulate", "run")


def _parser() -> argparse.ArgumentParser:
    parent = argparse.ArgumentParser(add_help=False)
    parent.add_argument("-v", "--verbose", action="count", default=0, help="more log output (repeatable)")
    parent.add_argument("--debug", action="store_true", help="show tracebacks of errors")
    parser = argparse.ArgumentParser(
        prog="shiftsynth",
        description="Provably correct controller synthesis for incrementally stable stochastic systems.",
        parents=[parent],
    )
    parser.add_argument("--version", action="version", version=f"shiftsynth {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS:
        try:
            module = importlib.import_module(f"shiftsynth.cli.{name}")
        except ModuleNotFoundError as err:
            if err.name == f"shiftsynth.cli.{name}":
                continue
            raise
        module.register(sub, parent)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line and return its exit code.

    Parameters
    ----------
    argv : sequence of str, optional
        Arguments without the program name (default: ``sys.argv[1:]``).

    Returns
    -------
    int
    """
    parser = _parser()
    args = parser.parse_args(argv)
    if not getattr(args, "command", None):
        parser.print_help()
        return 2
    level = logging.WARNING - 10 * min(args.verbose, 2)
    logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s")
    try:
        return int(args.func(args) or 0)
    except ShiftsynthError as err:
        if args.debug:
            raise
        print(f"shiftsynth: {err}", file=sys.stderr)
        return err.exit_code
    except KeyboardInterrupt:
        print("shiftsynth: interrupted", file=sys.stderr)
        return 130


def limit_blas_threads() -> None:
    """Use one BLAS thread unless the user chose otherwise (call before numpy is imported).

    shiftsynth's matrix products are small (state dimension n) and many; a second BLAS
    thread only adds synchronisation, and on a busy 2-core machine it made ``check`` 3.5x
    slower (2.7 s with one thread, 9.4 s with two, measured on the low-noise traffic example).
    """
    import os

    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")


def entry() -> None:
    """Console-script entry point."""
    limit_blas_threads()
    sys.exit(main())
