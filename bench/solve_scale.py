"""Benchmark: how the local solver scales in N (issue 12), in one process.

Run: ``python bench/solve_scale.py [--N 12 14 16] [--big] [--old]``.

Problem: ``examples/traffic_noisefree.toml`` (the paper's generalised Büchi requirement and the
``prefer`` objective) at ``N = 12, 14, 16`` (and 18 with ``--big``: 387M shift states, about
4 GB). For each N the abstraction is built first (not timed), then two stages are timed with
their peak resident memory (``VmHWM``, reset through ``/proc/self/clear_refs``):

* ``solve``: the implicit product arena and the fixpoints (``solve_only``);
* ``strategy``: strategy, preference values and schedule (``synthesize`` with the solved game).

Printed per N: seconds and peak MB of both, and time per state relative to N = 14. With ``--old``
the same stages also run with the previous implementations that are kept under private names
(``bits._spread_by_table``, ``ShiftProductArena._lift_by_masks``,
``prefer._preference_values_reference``), and the ratio old / new is printed; the results of both
must agree (the script asserts it).
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):  # as the CLI does, before numpy
    os.environ.setdefault(_var, "1")

import argparse
import contextlib
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

from shiftsynth.pipeline.abstract import abstract
from shiftsynth.pipeline.initial import choose_initial
from shiftsynth.pipeline.prepare import certify
from shiftsynth.pipeline.synthesize import automaton_for, prefer_mask
from shiftsynth.solvers import bits, prefer, product, synthesis

SPEC = ROOT / "examples" / "traffic_noisefree.toml"


def _peak_mb() -> float:
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024
    return 0.0


def _reset_peak() -> None:
    with contextlib.suppress(OSError), open("/proc/self/clear_refs", "w") as fh:
        fh.write("5")


@contextlib.contextmanager
def _old_implementation():
    """Swap the previous implementations in (spread, lift, preference values)."""
    saved = (product.spread, product.ShiftProductArena.lift, synthesis.preference_values)
    product.spread = bits._spread_by_table
    product.ShiftProductArena.lift = product.ShiftProductArena._lift_by_masks
    synthesis.preference_values = prefer._preference_values_reference
    try:
        yield
    finally:
        product.spread, product.ShiftProductArena.lift, synthesis.preference_values = saved


def _timed(problem) -> dict:
    ab, aut, mask, name, x0 = problem
    _reset_peak()
    t0 = time.perf_counter()
    sv = synthesis.solve_only(ab, aut)
    t1 = time.perf_counter()
    m1 = _peak_mb()
    _reset_peak()
    sol = synthesis.synthesize(ab, aut, prefer=mask, prefer_name=name, initial_state=x0, solved=sv)
    t2 = time.perf_counter()
    key = (sv.info["winning_states"], sol.schedule.text() if sol.schedule else None, sol.preference)
    return {"solve": t1 - t0, "solve_mb": m1, "strategy": t2 - t1, "strategy_mb": _peak_mb(), "key": key, "win": sv.result.win}


def _problem(N: int):
    cert = certify(SPEC, N=N)
    aut = automaton_for(cert.spec)
    ab = abstract(cert).abstraction
    first = synthesis.solve_only(ab, aut)
    x0 = choose_initial(cert, first.initial_win, ab).start
    mask, name = prefer_mask(cert.spec)
    del first
    return ab, aut, mask, name, x0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--N", type=int, nargs="+", default=[12, 14, 16])
    ap.add_argument("--big", action="store_true", help="also N = 18 (about 4 GB)")
    ap.add_argument("--old", action="store_true", help="also run the previous implementations and print old / new")
    args = ap.parse_args(argv)
    Ns = sorted(set(args.N) | ({18} if args.big else set()))
    rows, per_state = [], {}
    for N in Ns:
        problem = _problem(N)
        n = problem[0].n_states
        new = _timed(problem)
        old = None
        if args.old:
            with _old_implementation():
                old = _timed(problem)
            assert old["key"] == new["key"] and np.array_equal(old["win"], new["win"]), f"N = {N}: old and new disagree"
        per_state[N] = (new["solve"] + new["strategy"]) / n
        rows.append((N, n, new, old))
        del problem
    ref = per_state.get(14)
    print(f"{'N':>3} {'states':>12} {'solve s':>8} {'MB':>6} {'strategy s':>10} {'MB':>6} {'s/state vs N=14':>16} {'old/new':>14}")
    for N, n, new, old in rows:
        rel = f"{per_state[N] / ref:.2f}" if ref else "-"
        ratio = "-" if old is None else f"{old['solve'] / new['solve']:.1f} / {old['strategy'] / new['strategy']:.1f}"
        print(
            f"{N:>3} {n:>12,} {new['solve']:>8.2f} {new['solve_mb']:>6.0f} {new['strategy']:>10.2f} {new['strategy_mb']:>6.0f} {rel:>16} {ratio:>14}"
        )
    if args.old:
        print("old/new: solve ratio / strategy ratio; the old runs gave the same winning region, schedule and preference")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
