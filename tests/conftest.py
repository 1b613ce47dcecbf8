"""Shared fixtures: example paths and cached analyses (computed once per session)."""

from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"


def has_module(name: str) -> bool:
    import importlib.util

    return importlib.util.find_spec(name) is not None


storm = pytest.mark.skipif(not has_module("stormpy"), reason="stormpy is not installed")


@pytest.fixture(scope="session")
def examples() -> Path:
    return EXAMPLES


@pytest.fixture(scope="session")
def traffic_prepared():
    from shiftsynth.cli.common import prepare

    return prepare(str(EXAMPLES / "traffic.toml"))
