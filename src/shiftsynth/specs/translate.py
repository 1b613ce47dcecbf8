"""LTL formula -> automaton: the entry point of the translation.

Examples
--------
>>> aut = translate("G F a & G F b", ("a", "b"))
>>> aut.kind, aut.n_states, aut.acceptance_formula()
('generalized-buchi', 1, 'Inf(0)&Inf(1)')
>>> aut.accepts_lasso([], [1, 2]), aut.accepts_lasso([], [1])
(True, False)
>>> nba = translate("F G a", ("a",), deterministic=False)
>>> nba.accepts_lasso([0, 0], [1])
True
"""

from __future__ import annotations

from collections.abc import Iterable

from shiftsynth.core.automaton import MAX_PROPS, DeterministicAutomaton, NondeterministicBuchi
from shiftsynth.errors import SpecError, SpecNameError, UnsupportedError
from shiftsynth.specs.acceptance import to_automaton
from shiftsynth.specs.det import build_product, decompose
from shiftsynth.specs.ltl import Formula, format_formula, formula_props, parse_formula
from shiftsynth.specs.ltlnorm import Factory
from shiftsynth.specs.nba import build_nba
from shiftsynth.specs.progress import Progression

__all__ = ["translate"]


def translate(formula: Formula | str, props: Iterable[str], *, deterministic: bool = True) -> DeterministicAutomaton | NondeterministicBuchi:
    """Translate an LTL formula into an automaton over the valuations of ``props``.

    Parameters
    ----------
    formula : Formula or str
        A parsed formula (:func:`~shiftsynth.specs.ltl.parse_formula`) or its text.
    props : iterable of str
        The propositions; bit ``i`` of a letter is ``props[i]``. May list
        propositions the formula does not use.
    deterministic : bool
        True: a deterministic automaton for the fragment of ``docs/ltl.md``
        (safety, Büchi, generalised Büchi, co-Büchi or parity), minimised.
        False: a nondeterministic Büchi automaton for any formula.

    Returns
    -------
    DeterministicAutomaton or NondeterministicBuchi

    Raises
    ------
    SpecNameError
        When the formula uses a proposition not in ``props``.
    SpecError
        When ``props`` lists a name twice.
    UnsupportedError
        With ``deterministic=True`` for a formula outside the deterministic
        fragment (naming the subformula), for more than 16 propositions, or
        when an automaton would exceed a million transitions.

    Examples
    --------
    >>> translate("G (a -> F b)", ("a", "b")).kind
    'buchi'
    >>> translate("G F a -> G F b", ("a", "b")).kind
    'parity'
    """
    props = tuple(props)
    if len(set(props)) != len(props):
        dup = next(p for p in props if props.count(p) > 1)
        raise SpecError(f"proposition {dup!r} is listed twice in props")
    if isinstance(formula, str):
        formula = parse_formula(formula, props)
    if len(props) > MAX_PROPS:
        raise UnsupportedError(f"{len(props)} propositions; shiftsynth's automata support at most {MAX_PROPS} (65536 letters)")
    missing = [p for p in formula_props(formula) if p not in props]
    if missing:
        declared = ", ".join(props) if props else "(none)"
        raise SpecNameError(f"unknown proposition {missing[0]!r}; declared propositions are: {declared}")
    fac = Factory()
    root = fac.from_ast(formula, {p: i for i, p in enumerate(props)})
    name = format_formula(formula)
    if not deterministic:
        return build_nba(fac, root, props, name)
    prog = Progression(fac, len(props))
    tree = decompose(fac, root, props)
    delta, acceptance = build_product(fac, prog, tree)
    return to_automaton(props, delta, 0, acceptance, name)
