"""Benchmark: 100,000 closed-loop runs of the low-noise traffic model under the paper's schedule.

Run: ``python bench/simulate.py [--runs R] [--periods K] [--chunk C] [--substeps S]``. Defaults: 100,000
runs, 3 periods of the paper's schedule (42 sampling periods), 50 substeps per period, the safe set
W = [0, 16]^5 streamed (inter-sample statistics on). Time is wall-clock; memory is the peak resident
set size of the process during the run (``VmHWM``, reset before the run) minus the resident size
before it, and the peak of numpy's traced allocations (``tracemalloc``).
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):  # as the CLI does, before numpy
    os.environ.setdefault(_var, "1")

import argparse
import sys
import time
import tracemalloc
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

from shiftsynth.core.sets import BoxSet
from shiftsynth.refine import exact_moments, simulate, validate
from shiftsynth.specs.loader import load_spec

PAPER = [0, 0, 0, 2, 1, 0, 0, 2, 1, 0, 0, 2, 1, 2]


def _status(key: str) -> int:
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith(key):
                return int(line.split()[1]) * 1024
    return 0


def _reset_hwm() -> None:
    with open("/proc/self/clear_refs", "w") as fh:
        fh.write("5")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=100_000)
    ap.add_argument("--periods", type=int, default=3, help="repetitions of the 14-letter schedule")
    ap.add_argument("--substeps", type=int, default=50)
    ap.add_argument("--chunk", type=int, default=16 * 1024)
    ap.add_argument("--spec", default=str(ROOT / "examples" / "traffic_lownoise.toml"))
    ap.add_argument("--no-inter-sample", action="store_true", help="skip the between-sample statistics")
    args = ap.parse_args()
    spec = load_spec(args.spec)
    s, inputs, tau = spec.system, spec.inputs, spec.abstraction.tau
    letters = PAPER * args.periods
    W = BoxSet(np.zeros(5), np.full(5, 16.0))
    simulate(s, inputs, spec.initial, letters[:2], tau, runs=10, seed=0, sets={"safe": W})  # warm up imports
    before = _status("VmRSS:")
    _reset_hwm()
    tracemalloc.start()
    t = time.perf_counter()
    options = dict(seed=0, substeps=args.substeps, chunk=args.chunk, sets={"safe": W}, inter_sample=not args.no_inter_sample)
    sim = simulate(s, inputs, spec.initial, letters, tau, runs=args.runs, **options)
    elapsed = time.perf_counter() - t
    _, traced = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    rss = _status("VmHWM:") - before
    ex = exact_moments(s, inputs, spec.initial, letters, tau)
    v = validate(sim, spec.abstraction.epsilon or 0.5, {"safe": W}, exact=ex)
    st = sim.stats("safe")
    inter = "off" if args.no_inter_sample else "on"
    size = f"{args.runs:,} runs x {len(letters)} periods x {args.substeps} substeps"
    print(f"model {s.name}: {size}, chunk {args.chunk:,}, inter-sample statistics {inter}")
    print(f"time {elapsed:.2f} s ({elapsed / args.runs * 1e6:.1f} us per run)")
    print(f"peak memory: {rss / 2**20:.0f} MB resident above baseline, {traced / 2**20:.0f} MB traced allocations")
    rel = np.abs(np.trace(sim.covariance[1:], axis1=1, axis2=2) / np.trace(ex.covariance[1:], axis1=1, axis2=2) - 1)
    z_mean = np.abs(sim.mean[1:] - ex.mean[1:]) / sim.mean_se[1:]
    z_second = np.abs(sim.second_moment[1:] - ex.second_moment[1:]) / sim.second_moment_se[1:]
    print(
        f"against the exact moments: mean within {z_mean.max():.2f}, second moment within {z_second.max():.2f} standard errors "
        f"(max over instants and entries); trace of covariance within {rel.max():.2%}"
    )
    print(f"validation: {v.lines()[0]}")
    if st.between_max is not None:
        print(
            f"between samples: {st.ever_outside:.1%} of runs leave W (at sampling instants: {st.ever_outside_sampled:.1%}); "
            f"largest excursion {st.between_max.max():.1f}"
        )


if __name__ == "__main__":
    main()
