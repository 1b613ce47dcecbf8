"""Benchmark: ``shiftsynth synthesize`` in N on the paper's traffic requirement, whole process and per stage.

Run: ``python bench/scale.py [--N 12 14 16] [--big]`` (``--big`` adds N = 18: about 3 minutes and 8 GB).

Problem: ``examples/traffic_noisefree.toml`` (the paper's formula: a 17-state generalized Büchi
automaton, plus the ``prefer`` objective) at N = 12, 14, 16 (18): 3^N shift states.

Each N runs in a fresh ``python -m shiftsynth synthesize ... --json`` process; its wall time and peak
resident memory come from ``os.wait4`` (the whole process: interpreter, imports, every stage), the per-stage
seconds and peaks from the run's own ``stages`` table. The ratio column is the time per state against
N = 14 measured in the same run (the baseline), so the figures compare like with like on any machine.
The results (realizable, winning-state counts) are printed too: they must not depend on speed.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SPEC = ROOT / "examples" / "traffic_noisefree.toml"
STAGES = ("check", "abstract", "solve", "refine initial state", "strategy and schedule")


def run(N: int) -> dict:
    """One whole-process run at window N: wall seconds, peak bytes and the run's JSON."""
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", PYTHONPATH=str(ROOT / "src"))
    cmd = [sys.executable, "-m", "shiftsynth", "synthesize", str(SPEC), "--N", str(N), "--json"]
    if 3**N > 3**16:  # above check's default pass budget (3^16 states per pass over the outputs)
        cmd += ["--max-states", str(3**N)]
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, env=env)
    out = proc.stdout.read() if proc.stdout else b""
    _pid, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    if os.waitstatus_to_exitcode(status) != 0:
        raise SystemExit(f"N = {N}: exit code {os.waitstatus_to_exitcode(status)}")
    return {"N": N, "wall": wall, "peak": usage.ru_maxrss * 1024, "doc": json.loads(out)}


def _mb(b: float) -> str:
    return f"{b / 2**20:,.0f} MB"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--N", type=int, nargs="+", default=[12, 14, 16])
    ap.add_argument("--big", action="store_true", help="add N = 18 (387M states)")
    args = ap.parse_args(argv)
    Ns = sorted(set(args.N) | {14} | ({18} if args.big else set()))
    rows = [run(N) for N in Ns]
    base = next(r for r in rows if r["N"] == 14)
    per_base = base["wall"] / 3**14
    print("| N | states | wall | peak memory | per state vs N = 14 | " + " | ".join(STAGES) + " | winning |")
    print("|---|---:|---:|---:|---:|" + "---:|" * len(STAGES) + "---:|")
    for r in rows:
        st = r["doc"]["stages"]
        cells = [f"{st[s]['seconds']:.2f} s / {_mb(st[s]['peak_bytes'])}" if s in st else "-" for s in STAGES]
        ratio = (r["wall"] / 3 ** r["N"]) / per_base
        print(
            f"| {r['N']} | {3 ** r['N']:,} | {r['wall']:.1f} s | {_mb(r['peak'])} | {ratio:.2f}x | "
            + " | ".join(cells)
            + f" | {r['doc']['initial_winning_states']:,} |"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
