"""Stage boundaries (STYLE.md section 2): walk every module's imports with ast."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src" / "shiftsynth"

ALLOWED = {
    "core": {"core", "errors"},
    "errors": set(),
    "specs": {"core", "errors", "specs"},
    "abstractor": {"core", "errors", "abstractor"},
    "solvers": {"core", "errors", "solvers"},
    "exporters": {"core", "errors", "exporters"},
    "refine": {"core", "errors", "refine"},
    "report": {"core", "errors", "report"},
}


def _stage(path: Path) -> str:
    rel = path.relative_to(SRC)
    return rel.parts[0].removesuffix(".py")


def _imports(path: Path):
    tree = ast.parse(path.read_text(encoding="utf-8"))
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                yield a.name
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            yield node.module


MODULES = sorted(p for p in SRC.rglob("*.py") if _stage(p) in ALLOWED)


@pytest.mark.parametrize("path", MODULES, ids=lambda p: str(p.relative_to(SRC)))
def test_stage_imports_only_what_it_may(path):
    stage = _stage(path)
    for name in _imports(path):
        if not name.startswith("shiftsynth"):
            continue
        parts = name.split(".")
        target = parts[1] if len(parts) > 1 else ""
        assert target in ALLOWED[stage], f"{path.relative_to(SRC)} imports {name}; {stage} may import only {sorted(ALLOWED[stage])}"


def test_files_stay_small():
    big = [(p.relative_to(SRC), n) for p in SRC.rglob("*.py") if (n := len(p.read_text().splitlines())) > 700]
    assert not big, f"files over 700 lines: {big}"
