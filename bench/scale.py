"""Benchmark: ``shiftsynth synthesize`` in N on the paper's traffic requirement, whole process and per stage.

Run: ``python bench/scale.py [--N 12 14 16] [--big] [--dask]`` (``--big`` adds N = 18: about 3.5 minutes and
11.4 GB; ``--dask`` runs every N a second time with ``--backend dask``, a ``LocalCluster`` of one worker process
per core, and prints it beside the local run).

Problem: ``examples/traffic_noisefree.toml`` (the paper's formula: a 17-state generalized Büchi
automaton, plus the ``prefer`` objective) at N = 12, 14, 16 (18): 3^N shift states.

Each N runs in a fresh ``python -m shiftsynth synthesize ... --json`` process; its wall time and peak
resident memory come from ``os.wait4`` (the whole process: interpreter, imports, every stage), the per-stage
seconds and peaks from the run's own ``stages`` table. The ratio column is the time per state against
N = 14 measured in the same run (the baseline), so the figures compare like with like on any machine.
The results (realizable, winning-state counts) are printed too: they must not depend on speed, nor on
the backend (the Dask rows must repeat the local counts exactly).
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


def run(N: int, backend: str = "local") -> dict:
    """One whole-process run at window N: wall seconds, peak bytes (largest process) and the run's JSON."""
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", PYTHONPATH=str(ROOT / "src"))
    cmd = [sys.executable, "-m", "shiftsynth", "synthesize", str(SPEC), "--N", str(N), "--json", "--backend", backend]
    if 3**N > 3**16:  # above check's default pass budget (3^16 states per pass over the outputs)
        cmd += ["--max-states", str(3**N)]
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, env=env)
    out = proc.stdout.read() if proc.stdout else b""
    _pid, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    if os.waitstatus_to_exitcode(status) != 0:
        raise SystemExit(f"N = {N}: exit code {os.waitstatus_to_exitcode(status)}")
    return {"N": N, "backend": backend, "wall": wall, "peak": usage.ru_maxrss * 1024, "doc": json.loads(out)}


def _mb(b: float) -> str:
    return f"{b / 2**20:,.0f} MB"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--N", type=int, nargs="+", default=[12, 14, 16])
    ap.add_argument("--big", action="store_true", help="add N = 18 (387M states)")
    ap.add_argument("--dask", action="store_true", help="also run every N with --backend dask (LocalCluster)")
    args = ap.parse_args(argv)
    Ns = sorted(set(args.N) | {14} | ({18} if args.big else set()))
    rows = [run(N) for N in Ns]
    _table(rows)
    if args.dask:
        _dask_table(rows, [run(N, "dask") for N in Ns])
    return 0


def _table(rows: list[dict]) -> None:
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


def _dask_table(local: list[dict], remote: list[dict]) -> None:
    """The Dask runs beside the local ones: whole process, the solve stage, their ratios, and the same answer."""
    print()
    head = "| N | chunks | Dask wall | local wall | ratio | cluster start | Dask solve | local solve | ratio | Dask strategy | local strategy |"
    print(head + " same answer |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|")
    for a, b in zip(local, remote, strict=True):
        sa, sb = a["doc"]["stages"]["solve"]["seconds"], b["doc"]["stages"]["solve"]["seconds"]
        start = b["doc"]["stages"].get("start backend", {}).get("seconds", float("nan"))
        ta, tb = (d["doc"]["stages"]["strategy and schedule"]["seconds"] for d in (a, b))
        same = all(a["doc"][k] == b["doc"][k] for k in ("winning_states", "initial_winning_states", "status", "schedule", "preference"))
        chunks = b["doc"].get("backend", {}).get("chunks", "-")
        print(
            f"| {a['N']} | {chunks} | {b['wall']:.1f} s | {a['wall']:.1f} s | {b['wall'] / a['wall']:.2f}x | {start:.2f} s "
            f"| {sb:.2f} s | {sa:.2f} s | {sb / sa:.2f}x | {tb:.2f} s | {ta:.2f} s | {'yes' if same else 'NO'} |"
        )


if __name__ == "__main__":
    raise SystemExit(main())
