"""Independent reference for the LTL tests: random formulas, random lassos, a direct evaluator.

Formulas are nested tuples, e.g. ``("U", ("ap", "a"), ("not", ("ap", "b")))``;
nothing here uses shiftsynth. ``holds(f, word, p)`` evaluates ``f`` at position 0
of the lasso ``word[:p] (word[p:])^omega`` by computing every subformula's truth
value at every lasso position, with least fixpoints for U, M, F and greatest
ones for R, W, G.
"""

from __future__ import annotations

import random

UNARY = ("not", "X", "F", "G")
BINARY = ("and", "or", "implies", "iff", "U", "W", "R", "M")
TEXT = {"not": "!", "and": "&", "or": "|", "implies": "->", "iff": "<->"}


def render(f) -> str:
    """Fully parenthesised text in shiftsynth's syntax."""
    op = f[0]
    if op == "ap":
        return f[1]
    if op in ("true", "false"):
        return op
    if op in UNARY:
        sym = TEXT.get(op, op)
        return f"{sym}{'' if op == 'not' else ' '}({render(f[1])})"
    return f"({render(f[1])}) {TEXT.get(op, op)} ({render(f[2])})"


def render_storm(f) -> str:
    """Text for Storm's LTL parser (labels in quotes; only ! & | X F G U)."""
    op = f[0]
    r = render_storm
    if op == "ap":
        return f'"{f[1]}"'
    if op in ("true", "false"):  # Storm misreads !(true); spell constants with a label
        return '("a" | !"a")' if op == "true" else '("a" & !"a")'
    if op == "not":
        return f"!({r(f[1])})"
    if op in ("X", "F", "G"):
        return f"{op} ({r(f[1])})"
    a, b = r(f[1]), r(f[2])
    if op == "and":
        return f"({a}) & ({b})"
    if op == "or":
        return f"({a}) | ({b})"
    if op == "implies":
        return f"!({a}) | ({b})"
    if op == "iff":
        return f"(({a}) & ({b})) | (!({a}) & !({b}))"
    if op == "U":
        return f"({a}) U ({b})"
    if op == "W":
        return f"(({a}) U ({b})) | G ({a})"
    if op == "R":
        return f"!((!({a})) U (!({b})))"
    return f"({b}) U (({a}) & ({b}))"  # M


def holds(f, word: list[int], p: int, props: tuple[str, ...]) -> bool:
    """Truth of ``f`` at position 0 of the lasso with prefix ``word[:p]`` and cycle ``word[p:]``."""
    m = len(word)
    nxt = [i + 1 if i + 1 < m else p for i in range(m)]
    return _val(f, word, nxt, props)[0]


def _fix(m, nxt, step, start: bool):
    v = [start] * m
    while True:
        w = [step(i, v[nxt[i]]) for i in range(m)]
        if w == v:
            return v
        v = w


def _val(f, word, nxt, props):
    m, op = len(word), f[0]
    if op == "ap":
        j = props.index(f[1])
        return [bool(word[i] >> j & 1) for i in range(m)]
    if op in ("true", "false"):
        return [op == "true"] * m
    a = _val(f[1], word, nxt, props)
    if op == "not":
        return [not x for x in a]
    if op == "X":
        return [a[nxt[i]] for i in range(m)]
    if op == "F":
        return _fix(m, nxt, lambda i, later: a[i] or later, False)
    if op == "G":
        return _fix(m, nxt, lambda i, later: a[i] and later, True)
    b = _val(f[2], word, nxt, props)
    table = {
        "and": lambda i: a[i] and b[i],
        "or": lambda i: a[i] or b[i],
        "implies": lambda i: (not a[i]) or b[i],
        "iff": lambda i: a[i] == b[i],
    }
    if op in table:
        return [table[op](i) for i in range(m)]
    if op == "U":
        return _fix(m, nxt, lambda i, later: b[i] or (a[i] and later), False)
    if op == "W":
        return _fix(m, nxt, lambda i, later: b[i] or (a[i] and later), True)
    if op == "R":
        return _fix(m, nxt, lambda i, later: b[i] and (a[i] or later), True)
    return _fix(m, nxt, lambda i, later: b[i] and (a[i] or later), False)  # M


def random_formula(rng: random.Random, props, size: int, ops=UNARY + BINARY):
    """A random formula with about ``size`` operators over ``props``."""
    if size <= 0:
        r = rng.random()
        if r < 0.08:
            return (rng.choice(("true", "false")),)
        return ("ap", rng.choice(props))
    op = rng.choice(ops)
    if op in UNARY:
        return (op, random_formula(rng, props, size - 1, ops))
    k = rng.randint(0, size - 1)
    return (op, random_formula(rng, props, k, ops), random_formula(rng, props, size - 1 - k, ops))


def random_lasso(rng: random.Random, n_letters: int, max_prefix=4, max_cycle=4) -> tuple[list[int], list[int]]:
    """A random lasso (prefix, cycle) of letters."""
    prefix = [rng.randrange(n_letters) for _ in range(rng.randint(0, max_prefix))]
    cycle = [rng.randrange(n_letters) for _ in range(rng.randint(1, max_cycle))]
    return prefix, cycle


# -- fragment-shaped formulas ---------------------------------------------------------------
BOOL = ("not", "and", "or", "implies", "iff")


def _boolean(rng, props, size):
    return random_formula(rng, props, size, BOOL)


def safety(rng, props, size):
    """Syntactic safety after NNF: X, G, W, R over Boolean formulas (and negated F, U)."""
    if size <= 0:
        return _boolean(rng, props, rng.randint(0, 1))
    op = rng.choice(("X", "G", "W", "R", "and", "or", "notF", "notU", "implies"))
    if op == "X" or op == "G":
        return (op, safety(rng, props, size - 1))
    if op == "notF":
        return ("not", ("F", guarantee(rng, props, size - 1)))
    if op == "notU":
        return ("not", ("U", guarantee(rng, props, size // 2), guarantee(rng, props, size // 2)))
    if op == "implies":
        return ("implies", _boolean(rng, props, 1), safety(rng, props, size - 1))
    return (op, safety(rng, props, size // 2), safety(rng, props, size - 1 - size // 2))


def guarantee(rng, props, size):
    """Syntactic guarantee after NNF: X, F, U, M over Boolean formulas (and negated G, W)."""
    if size <= 0:
        return _boolean(rng, props, rng.randint(0, 1))
    op = rng.choice(("X", "F", "U", "M", "and", "or", "notG"))
    if op in ("X", "F"):
        return (op, guarantee(rng, props, size - 1))
    if op == "notG":
        return ("not", ("G", safety(rng, props, size - 1)))
    return (op, guarantee(rng, props, size // 2), guarantee(rng, props, size - 1 - size // 2))


def fragment(rng, props, size):
    """A formula of the deterministic fragment: Boolean combination of the four part kinds."""
    r = rng.random()
    if size <= 1 or r < 0.55:
        shape = rng.choice(("safe", "guar", "GF", "FG", "Gguar", "Fsafe", "response", "X"))
        s = max(size - 1, 0)
        if shape == "safe":
            return safety(rng, props, s)
        if shape == "guar":
            return guarantee(rng, props, s)
        if shape == "GF":
            return ("G", ("F", guarantee(rng, props, s)))
        if shape == "FG":
            return ("F", ("G", safety(rng, props, s)))
        if shape == "Gguar":
            return ("G", guarantee(rng, props, s))
        if shape == "Fsafe":
            return ("F", safety(rng, props, s))
        if shape == "response":
            return ("G", ("implies", _boolean(rng, props, 1), ("F", guarantee(rng, props, max(s - 2, 0)))))
        return ("X", fragment(rng, props, s))
    op = rng.choice(("and", "or", "not", "implies"))
    if op == "not":
        return ("not", fragment(rng, props, size - 1))
    half = (size - 1) // 2
    return (op, fragment(rng, props, half), fragment(rng, props, size - 1 - half))


def combination(rng, props, depth):
    """Boolean combinations (with negation) of recurrence, persistence, response, safety, guarantee."""
    if depth <= 0:
        shape = rng.choice(("GF", "FG", "response", "safe", "guar"))
        if shape == "GF":
            return ("G", ("F", guarantee(rng, props, rng.randint(0, 1))))
        if shape == "FG":
            return ("F", ("G", safety(rng, props, rng.randint(0, 1))))
        if shape == "response":
            return ("G", ("implies", ("ap", rng.choice(props)), ("F", _boolean(rng, props, 1))))
        return safety(rng, props, 1) if shape == "safe" else guarantee(rng, props, 1)
    op = rng.choice(("and", "or", "not", "iff", "implies"))
    if op == "not":
        return ("not", combination(rng, props, depth - 1))
    return (op, combination(rng, props, depth - 1), combination(rng, props, rng.randint(0, depth - 1)))
