"""Every ``examples/*.toml`` through ``shiftsynth run``, compared with golden results.

The goldens (``tests/golden/examples/<stem>.json``) hold a stable subset of each
``report.json``: verdicts, certified eps, N, sizes, winning counts, schedule text,
preference value and bound, initial-state coverage and the simulation's verdicts
and largest distances (fixed seed, ``EXAMPLE_RUNS`` runs). Floats are compared
with tolerances (see ``_close``). Regenerate them only deliberately, after checking
that a change of numbers is intended:

    SHIFTSYNTH_REGENERATE=1 PYTHONPATH=src python -m pytest tests/test_examples.py

(see ``tests/golden/examples/README.md``).
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"
GOLDEN = ROOT / "tests" / "golden" / "examples"
REGENERATE = os.environ.get("SHIFTSYNTH_REGENERATE") == "1"
STEMS = sorted(p.stem for p in EXAMPLES.glob("*.toml"))
PNG = b"\x89PNG\r\n\x1a\n"

#: relative tolerance of analysis numbers (LMI solutions may differ in late digits across solver versions)
ANALYSIS_RTOL = 1e-4
#: relative tolerance of simulated statistics (seeded; differences come from floating-point summation order)
SIMULATION_RTOL = 1e-2


def _sim_subset(sim: dict) -> dict:
    out = {"name": sim["name"], "verdict": sim["verdict"], "runs": sim["runs"], "periods": sim["periods"]}
    for part in ("validation", "comparison"):
        v = sim[part]
        out[part] = None
        if v is not None:
            out[part] = {
                "eps": v["eps"],
                "verdict": v["verdict"],
                "sets": {
                    name: {k: s[k] for k in ("verdict", "claimed_instants", "max_upper", "max_dist_mean", "max_dist_rms", "max_exact")}
                    for name, s in v["sets"].items()
                },
            }
    out["automaton_accepts"] = sim["automaton_accepts"]
    return out


def golden_subset(doc: dict) -> dict:
    """The stable part of a ``report.json`` compared with the goldens."""
    chk, ab, syn, cl = doc["check"], doc["abstraction"], doc["synthesis"], doc["closed_loop"]
    ini = syn["initial"]
    pref = syn.get("preference")
    out = {
        "exit_code": doc["verdict"]["exit_code"],
        "check": {k: chk[k] for k in ("certified", "in_use", "N", "epsilon_requested", "epsilon_certified", "n_states")},
        "abstraction": {"n_states": ab["n_states"], "labelling": ab["labelling"], "label_counts": ab["label_counts"]},
        "automaton": syn["automaton"],
        "realizable": syn["realizable"],
        "winning_states": syn.get("winning_states"),
        "initial_winning_states": syn.get("initial_winning_states"),
        "initial": {k: ini.get(k) for k in ("covered", "state", "fallback", "epsilon_from_x0")},
        "schedule": syn.get("schedule", {}).get("text"),
        "preference": None if pref is None else {k: pref[k] for k in ("proposition", "achieved", "upper_bound")},
        "closed_loop": None,
    }
    if cl is not None:
        out["closed_loop"] = {
            "guarantee": {k: cl["guarantee"][k] for k in ("epsilon", "certified", "covered", "relation", "delta")},
            "controller": cl["controller"]["kind"],
            "controller_text": cl["controller"].get("text"),
            "verdict": cl["verdict"],
            "simulations": [_sim_subset(s) for s in cl["simulations"]],
        }
    return out


def _close(got, want, path: str, rtol: float) -> None:
    sim = "closed_loop.simulations" in path and path.rsplit(".", 1)[-1].startswith("max_")
    tol = SIMULATION_RTOL if sim else rtol
    if isinstance(want, dict):
        assert isinstance(got, dict) and sorted(got) == sorted(want), f"{path}: keys {sorted(got)} != {sorted(want)}"
        for k in want:
            _close(got[k], want[k], f"{path}.{k}", rtol)
    elif isinstance(want, list):
        assert isinstance(got, list) and len(got) == len(want), f"{path}: {got!r} != {want!r}"
        for i, (g, w) in enumerate(zip(got, want, strict=True)):
            _close(g, w, f"{path}[{i}]", rtol)
    elif isinstance(want, float) and not isinstance(want, bool):
        assert isinstance(got, int | float), f"{path}: {got!r} != {want!r}"
        assert math.isclose(got, want, rel_tol=tol, abs_tol=1e-12), f"{path}: {got!r} != {want!r} (rtol {tol:g})"
    else:
        assert got == want, f"{path}: {got!r} != {want!r}"


@pytest.mark.parametrize("stem", STEMS)
def test_example_matches_golden(example_run, stem):
    code, _out, doc = example_run(stem)
    got = golden_subset(doc)
    assert code == got["exit_code"]
    path = GOLDEN / f"{stem}.json"
    if REGENERATE:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(got, indent=2, sort_keys=True) + "\n", encoding="utf-8")
        pytest.skip(f"regenerated {path.name}")
    assert path.exists(), f"no golden for {stem}; run SHIFTSYNTH_REGENERATE=1 pytest tests/test_examples.py"
    _close(got, json.loads(path.read_text(encoding="utf-8")), stem, ANALYSIS_RTOL)


@pytest.mark.parametrize("stem", STEMS)
def test_example_writes_report_and_plots(example_run, stem):
    pytest.importorskip("matplotlib")
    _code, out, doc = example_run(stem)
    files = doc["files"]
    for name in ("report.json", "report.md", "controller.json", "controller.csv", "realizations.png", "moment_distance.png", "schedule.png"):
        assert name in files, f"{stem}: {name} missing from {files}"
    for name in files:
        data = (out / name).read_bytes()
        if name.endswith(".csv"):  # a header and at least one row per scheduled letter (or feedback step)
            assert len(data.decode().strip().splitlines()) >= 2, f"{stem}: {name} has no rows"
            continue
        assert len(data) > 100, f"{stem}: {name} is nearly empty ({len(data)} bytes)"
        if name.endswith(".png"):
            assert data.startswith(PNG) and len(data) > 5000, f"{stem}: {name} is not a PNG with content"
    md = (out / "report.md").read_text(encoding="utf-8")
    assert doc["verdict"]["line"] in md and "## Closed-loop simulation" in md and "Between sampling instants" in md
    assert not [p.name for p in out.iterdir() if p.name.startswith(".")], "temporary files left behind"


def test_every_example_is_documented():
    for path in EXAMPLES.glob("*.toml"):
        first = path.read_text(encoding="utf-8").splitlines()[0]
        assert first.startswith("# "), f"{path.name} must start with a comment saying what it shows"


def test_golden_files_match_examples():
    if REGENERATE:
        pytest.skip("regenerating")
    assert sorted(p.stem for p in GOLDEN.glob("*.json")) == STEMS
