"""The LTL modules' docstring examples run, and every public name is documented."""

from __future__ import annotations

import doctest
import importlib
import inspect

import pytest

MODULES = [
    "shiftsynth.core.automaton",
    "shiftsynth.specs.ltl",
    "shiftsynth.specs.ltlerr",
    "shiftsynth.specs.ltlnorm",
    "shiftsynth.specs.progress",
    "shiftsynth.specs.det",
    "shiftsynth.specs.acceptance",
    "shiftsynth.specs.minimize",
    "shiftsynth.specs.nba",
    "shiftsynth.specs.translate",
    "shiftsynth.specs.hoa",
    "shiftsynth.exporters.hoa",
    "shiftsynth.cli.translate",
]


@pytest.mark.parametrize("name", MODULES)
def test_doctests(name):
    result = doctest.testmod(importlib.import_module(name), optionflags=doctest.ELLIPSIS)
    assert result.failed == 0


@pytest.mark.parametrize("name", MODULES)
def test_public_names_have_docstrings(name):
    module = importlib.import_module(name)
    assert module.__doc__
    for attr in module.__all__:
        obj = getattr(module, attr)
        if inspect.isfunction(obj) or inspect.isclass(obj):
            assert obj.__doc__, f"{name}.{attr} has no docstring"
            for meth, fn in vars(obj).items() if inspect.isclass(obj) else ():
                if inspect.isfunction(fn) and not meth.startswith("_"):
                    assert fn.__doc__, f"{name}.{attr}.{meth} has no docstring"
