"""Start-up: ``shiftsynth --help`` and ``check`` import only what they use (issue 14, deliver 5).

Each case runs in a fresh interpreter and inspects ``sys.modules`` afterwards.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
HEAVY = ("cvxpy", "matplotlib", "stormpy", "rich", "scipy.optimize", "scipy.sparse.csgraph", "networkx")
#: the command line's own light modules (standard library only): parser, errors and exit codes, progress display
LIGHT = ("shiftsynth.cli.main", "shiftsynth.cli.common", "shiftsynth.cli.errors", "shiftsynth.cli.progress")


def _modules_after(code: str) -> set[str]:
    probe = code + "\nimport json, sys\nprint('MODULES=' + json.dumps(sorted(sys.modules)))\n"
    out = subprocess.run([sys.executable, "-c", probe], cwd=ROOT, capture_output=True, text=True, check=True).stdout
    line = next(x for x in out.splitlines() if x.startswith("MODULES="))
    return set(json.loads(line.removeprefix("MODULES=")))


def test_help_imports_no_numerics():
    mods = _modules_after(
        "import contextlib, io\nfrom shiftsynth.cli.main import main\n"
        "with contextlib.redirect_stdout(io.StringIO()), contextlib.suppress(SystemExit):\n    main(['--help'])"
    )
    assert "numpy" not in mods and "scipy" not in mods and "shiftsynth.pipeline" not in mods
    assert not [m for m in HEAVY if m in mods]
    assert not [m for m in mods if m.startswith("shiftsynth.cli.") and m not in LIGHT]


def test_check_json_imports_only_what_it_uses():
    mods = _modules_after(
        "import contextlib, io\nfrom shiftsynth.cli.main import main\n"
        "with contextlib.redirect_stdout(io.StringIO()):\n    main(['check', 'examples/traffic_discrete.toml', '--json', '--no-cache'])"
    )
    assert not [m for m in HEAVY if m in mods]
    stages = {m.split(".")[1] for m in mods if m.startswith("shiftsynth.") and m.count(".") >= 1}
    assert not stages & {"solvers", "refine", "abstractor", "exporters"}
    assert not [m for m in mods if m.startswith("shiftsynth.cli.") and m not in (*LIGHT, "shiftsynth.cli.check")]


@pytest.mark.parametrize("name", ["check", "abstract", "translate", "synthesize", "export", "verify", "simulate", "run"])
def test_summaries_match_the_commands(name):
    """The help lines main.py shows without importing the commands are the commands' own."""
    import importlib

    from shiftsynth.cli.main import SUMMARIES

    parser = argparse.ArgumentParser()
    sub = parser.add_subparsers()
    importlib.import_module(f"shiftsynth.cli.{name}").register(sub, argparse.ArgumentParser(add_help=False))
    (action,) = [a for a in sub._choices_actions if a.dest == name]
    assert action.help == SUMMARIES[name]


def test_the_api_loads_lazily_and_keeps_functions():
    mods = _modules_after("import shiftsynth")
    assert "shiftsynth.pipeline.synthesize" not in mods and "numpy" not in mods
    # loading a step's module later must not replace the API function of the same name
    code = "import shiftsynth.pipeline.synthesize, shiftsynth, shiftsynth.pipeline as p; print(callable(p.synthesize), shiftsynth.synthesize is p.synthesize)"
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True).stdout.split()
    assert out == ["True", "True"]


def test_synthesize_of_a_small_automaton_imports_no_sparse_graphs_or_closed_loop(tmp_path):
    """QUEST's traffic safety game: no scipy.sparse (small automata use dense reachability), no closed loop or plots."""
    mods = _modules_after(
        "import contextlib, io\nfrom shiftsynth.cli.main import main\n"
        "with contextlib.redirect_stdout(io.StringIO()):\n"
        f"    main(['synthesize', 'examples/quest_traffic.toml', '--N', '6', '--json', '--out', {str(tmp_path)!r}])"
    )
    assert not [m for m in (*HEAVY, "scipy.sparse") if m in mods and m != "rich"]
    assert not {"shiftsynth.pipeline.closedloop", "shiftsynth.refine"} & mods
