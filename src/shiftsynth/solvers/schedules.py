"""Short periodic schedules that beat the strategy's own schedule on the preferred-input objective.

For controller-only games the achieved frequency is the mean of a schedule's
period. The strategy's schedule is valid but may waste steps on detours. This
search tries periodic words of preferred-rich letters: follow the strategy's
schedule for ``t`` steps, then repeat the word forever; the lasso is kept when
every product state it visits is winning and the marks on its cycle are accepting
for the objective (every set for generalized Büchi, none of set 0 for co-Büchi,
an even largest priority for parity, nothing more for safety). Such a lasso satisfies the specification on the
abstraction; the caller re-checks it with the automaton.
"""

from __future__ import annotations

import itertools
import time

import numpy as np

from shiftsynth.core.strategy import Schedule, Strategy

__all__ = ["accepting", "improve_schedule"]


def _canonical_words(C: int, max_len: int):
    """Words over ``C`` letters up to ``max_len``, one per rotation class (the least rotation), primitive only."""
    for n in range(1, max_len + 1):
        for w in itertools.product(range(C), repeat=n):
            if min(w[i:] + w[:i] for i in range(n)) != w:
                continue
            if any(n % p == 0 and w == w[:p] * (n // p) for p in range(1, n)):
                continue
            yield w


def accepting(st: Strategy, inf: int) -> bool:
    """Whether a cycle whose edges carry the union ``inf`` of marks is accepting for ``st``'s objective."""
    if st.kind == "safety":
        return True
    if st.kind == "buchi":
        full = (1 << st.n_sets) - 1
        return inf & full == full
    if st.kind == "co-buchi":
        return not inf & 1
    if st.kind == "parity":  # marks are 1 << priority: the largest priority is the highest bit
        return inf > 0 and (inf.bit_length() - 1) % 2 == 0
    raise ValueError(f"unknown strategy kind {st.kind!r}")


def _lasso_ok(st: Strategy, q: int, x: int, word, limit: int):
    """Repeat ``word`` from ``(q, x)``; return the cycle's start index and visited states, or None."""
    seen: dict = {}
    path = []
    marks_on = []
    for step in range(limit):
        key = (q, x, step % len(word))
        if key in seen:
            k = seen[key]
            inf = 0
            for m in marks_on[k:]:
                inf |= m
            return (k, path) if accepting(st, inf) else None
        seen[key] = step
        if not st.winning(q, x):
            return None
        qn, xn, m = st.step(q, x, word[step % len(word)])
        path.append((q, x))
        marks_on.append(m)
        q, x = qn, xn
    return None


def improve_schedule(
    st: Strategy, x0: int, weight: np.ndarray, base: Schedule, *, max_len: int = 8, max_prefix: int = 24, budget: float = 1.5
) -> Schedule | None:
    """Search a lasso ``(strategy prefix) word^omega`` with a larger preferred frequency than ``base``.

    Parameters
    ----------
    st : Strategy
        Controller-only strategy (its winning region and transitions are used).
    x0 : int
        Initial shift state.
    weight : ndarray of bool, shape (L,)
        Preferred letters.
    base : Schedule
        The strategy's own schedule (its prefix provides the lead-in).
    max_len : int
        Longest word tried.
    max_prefix : int
        Longest lead-in tried.
    budget : float
        Seconds allowed.

    Returns
    -------
    Schedule or None
    """
    t0 = time.perf_counter()
    best = base.frequency(weight)
    words = sorted(_canonical_words(st.C, max_len), key=lambda w: (-np.mean(weight[list(w)]), len(w)))
    lead = base.letters(max_prefix)
    for w in words:
        freq = float(np.mean(weight[list(w)]))
        if freq <= best + 1e-12 or time.perf_counter() - t0 > budget:
            break
        q, x = st.initial_q, int(x0)
        for t in range(max_prefix + 1):
            res = _lasso_ok(st, q, x, w, limit=4 * (st.N + len(w)) * max(len(st.succ), 1))
            if res is not None:
                k, path = res
                prefix = list(lead[:t]) + [w[i % len(w)] for i in range(k)]
                period = [w[(k + i) % len(w)] for i in range(len(path) - k)]
                return Schedule(np.array(prefix), np.array(period), st.letter_names) if period else None
            if t < max_prefix:
                q, x, _ = st.step(q, x, int(lead[t]))
                if not st.winning(q, x):
                    break
    return None
