"""Spec files (TOML), drift expressions, and LTL formulas -> automata.

``parse_formula`` and ``translate`` are the LTL entry points (``docs/ltl.md``);
``read_hoa`` reads automata written by Spot, Owl or shiftsynth.
"""

from shiftsynth.specs.hoa import read_hoa as read_hoa
from shiftsynth.specs.ltl import Formula as Formula
from shiftsynth.specs.ltl import Span as Span
from shiftsynth.specs.ltl import format_formula as format_formula
from shiftsynth.specs.ltl import formula_props as formula_props
from shiftsynth.specs.ltl import parse_formula as parse_formula
from shiftsynth.specs.translate import translate as translate

__all__ = ("Formula", "Span", "format_formula", "formula_props", "parse_formula", "read_hoa", "translate")
