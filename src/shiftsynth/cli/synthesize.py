"""``shiftsynth synthesize SPEC``: solve the game of the spec's formula on the abstraction."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.markup import escape
from rich.table import Table

from shiftsynth.cli.abstract import _atomic
from shiftsynth.cli.common import add_spec_argument, dump_json
from shiftsynth.cli.pipeline import synthesize_spec

__all__ = ["register", "schedule_word", "solution_json"]


def register(sub, parent) -> None:
    p = sub.add_parser(
        "synthesize",
        parents=[parent],
        help="solve the game of the spec's formula on the abstraction (exit 0 realizable, 1 not)",
        description="Build the product of the abstraction with the formula's automaton, solve it, choose the "
        "initial abstract state for [initial], extract the strategy and schedule, optimise the preferred input.",
    )
    add_spec_argument(p)
    p.add_argument("-f", "--formula", default=None, help="use this formula instead of the spec's")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.add_argument("--out", metavar="DIR", default=None, help="write strategy.npz, solution.json, schedule.csv to DIR")
    p.set_defaults(func=run)


def schedule_word(syn, schedule, x0: int) -> tuple[list[int], list[int]]:
    """Automaton letters read along the schedule from ``x0``, as a lasso ``(prefix, cycle)``."""
    from shiftsynth.solvers.product import automaton_letters

    ab = syn.built.abstraction
    ell = automaton_letters(ab, syn.automaton.prop_names)
    L, N = ab.n_letters, ab.shift.N
    p, c = len(schedule.prefix), len(schedule.period)
    x = int(x0)
    word = []
    for a in schedule.letters(p + N + c):
        x = (x % (L ** (N - 1))) * L + int(a)
        word.append(int(ell[x]))
    return word[: p + N], word[p + N :]


def solution_json(syn) -> dict:
    """JSON summary of a synthesis run."""
    sol, spec, aut = syn.solution, syn.prep.spec, syn.automaton
    doc = {
        "spec": spec.path,
        "realizable": sol.realizable,
        "status": sol.status.value,
        "formula": spec.specification.formula if spec.specification else None,
        "automaton": {k: v for k, v in aut.to_json().items() if k in ("kind", "n_states", "n_sets", "acceptance")},
        "objective": sol.objective,
        "N": syn.prep.analysis.N,
        "abstract_states": syn.built.abstraction.n_states,
        **sol.info,
        "initial": syn.initial,
        "epsilon": syn.built.abstraction.epsilon,
        "relation": (syn.prep.analysis.data.get("relation") or {}).get("title"),
        "stages": syn.meter.to_json(),
    }
    if sol.schedule is not None:
        doc["schedule"] = sol.schedule.to_json()
        pre, cyc = schedule_word(syn, sol.schedule, sol.initial_state)
        doc["schedule"]["automaton_accepts"] = bool(aut.accepts_lasso(pre, cyc))
        doc["schedule"]["initial_state"] = sol.initial_state
    if sol.preference is not None:
        doc["preference"] = sol.preference.to_json()
    return doc


def run(args) -> int:
    syn = synthesize_spec(args.spec, args, keep_outputs=False, formula=args.formula)
    doc = solution_json(syn)
    if args.out:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        st = syn.solution.strategy
        if st is not None:
            _atomic(out / "strategy.npz", lambda fh: np.savez_compressed(fh, **st.to_npz_dict()))
        _atomic(out / "solution.json", lambda fh: fh.write(json.dumps(doc, indent=2, default=float).encode()))
        if syn.solution.schedule is not None:
            sch = syn.solution.schedule
            names = sch.names
            rows = ["part,step,letter,mode"] + [f"prefix,{i},{int(a)},{names[a]}" for i, a in enumerate(sch.prefix)]
            rows += [f"period,{i},{int(a)},{names[a]}" for i, a in enumerate(sch.period)]
            _atomic(out / "schedule.csv", lambda fh: fh.write(("\n".join(rows) + "\n").encode()))
    if args.json:
        dump_json(doc)
    else:
        _print(doc)
    return 0 if syn.solution.realizable else 1


def _print(doc: dict) -> None:
    c = Console()
    word = "REALIZABLE" if doc["realizable"] else "NOT realizable"
    c.print(f"[bold]shiftsynth synthesize[/bold] {doc['spec']}: {word}")
    aut = doc["automaton"]
    c.print(f"automaton: {aut['kind']}, {aut['n_states']} states ({doc['automaton_states_kept']} reachable), acceptance {aut['acceptance']}")
    c.print(
        f"arena: {doc['arena_states']:,} product states (implicit); winning {doc['winning_states']:,}; "
        f"abstract states winning from the initial automaton state: {doc['initial_winning_states']:,} of {doc['abstract_states']:,}"
    )
    ini = doc["initial"]
    c.print(f"initial state: {escape(str(ini.get('reason')))}")
    if "schedule" in doc:
        s = doc["schedule"]
        c.print(f"schedule from abstract state {s['initial_state']}: {escape(s['text'])}")
        c.print(f"  the automaton accepts the schedule's label word: {'yes' if s['automaton_accepts'] else 'NO'}")
    if "preference" in doc:
        p = doc["preference"]
        ach = "-" if p["achieved"] is None else f"{p['achieved']:.4g}"
        c.print(f"preferred input {p['proposition']!r}: long-run frequency {ach}, upper bound {p['upper_bound']:.4g}; {escape(p['explanation'])}")
    t = Table(title="stages")
    t.add_column("stage")
    t.add_column("seconds", justify="right")
    t.add_column("peak memory", justify="right")
    for name, st in doc["stages"].items():
        peak = st.get("peak_bytes")
        t.add_row(name, f"{st['seconds']:.3f}", "-" if peak is None else f"{peak / 2**20:.0f} MB")
    c.print(t)
