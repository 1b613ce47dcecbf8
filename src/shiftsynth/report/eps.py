"""One eps table for every command: requested, certified for the abstraction, guaranteed from x0.

Every precision is in the same metric, the paper's moment distance with the
infinity norm, ``d(xi, A) = inf_a (E ||xi - a||_inf^2)^(1/2)`` (q = 2), and each
row names the relation that gives it. The quadratic relations test a point
against a level set of ``(x - H)^T P (x - H)``; those P-levels are not distances,
and they appear only in verbose output (:func:`p_level_lines`), beside their
meaning in the infinity-norm metric. Everything here reads the JSON documents
(``check --json``, ``synthesize --json``, ``report.json``), so the terminal, the
Markdown report and the JSON files cannot disagree.

Examples
--------
>>> chk = {"epsilon_requested": 0.5, "epsilon_certified": 0.489, "N": 14, "initial": {},
...        "relation": {"title": "exact-moment condition", "epsilon": 0.5, "epsilon_certified": 0.489}}
>>> [r.quantity for r in eps_rows(chk)]
['requested', 'certified for the abstraction', 'guaranteed from x0']
>>> eps_rows(chk)[1].value
0.489
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

from shiftsynth.core.analysis import format_number as _g

__all__ = ["METRIC", "EpsRow", "eps_rows", "initial_sentence", "markdown_eps_table", "p_level_lines"]

#: the metric of every eps in the table
METRIC = "moment distance inf_a (E||x - a||_inf^2)^(1/2)"


def _short(title: str | None) -> str:
    """A relation's title without its parenthesised scope (``exact-moment condition (linear systems)`` -> ``exact-moment condition``)."""
    if not title:
        return "-"
    return title.split(" (")[0]


@dataclass(frozen=True, slots=True)
class EpsRow:
    """One row of the eps table: what, the value, the relation that gives it, and a note."""

    quantity: str
    value: float | None
    relation: str
    note: str = ""


def _delta(rel: dict) -> float:
    return float(rel.get("delta") or 0.0)


def _certified_row(chk: dict) -> EpsRow:
    rel = chk.get("relation") or {}
    title = _short(rel.get("title")) if rel.get("title") else "no sound condition certifies a precision"
    cert = chk.get("epsilon_certified")
    delta = _delta(rel)
    value = None if cert is None else cert + delta
    notes = [f"at N = {chk.get('N')}"]
    if delta:
        notes.append(f"relation eps {_g(cert)} plus the label radius delta = {_g(delta)}")
    used = rel.get("epsilon")
    if used is not None and cert is not None and used > cert * (1 + 1e-9):
        notes.append(f"labels and x0 test use eps = {_g(used + delta)}, the requested (any larger level is invariant too)")
    lower = chk.get("epsilon_lower", rel.get("epsilon_lower"))
    if lower is not None:
        tight = chk.get("tightness", rel.get("tightness"))
        notes.append(f"the true worst case is at least {_g(lower)}" + ("" if tight is None else f" (tightness {_g(tight)})"))
    return EpsRow("certified for the abstraction", value, title, "; ".join(notes))


def _from_check(chk: dict) -> EpsRow:
    """From x0 as ``check`` sees it: related to its nearest abstract state (whether that state wins is synthesize's)."""
    ini, rel = chk.get("initial") or {}, chk.get("relation") or {}
    title = _short(rel.get("title"))
    if ini.get("state") is None:
        return EpsRow("guaranteed from x0", None, "-", "no [initial].state: refinement starts from an abstract state's own output")
    eps = rel.get("epsilon")
    if eps is None:
        return EpsRow("guaranteed from x0", None, title, "no sound relation is certified")
    eps += _delta(rel)
    level, nearest = ini.get("level"), ini.get("nearest_P")
    if level and nearest is not None:  # quadratic relation: grow the level until it reaches x0
        value = eps * max(1.0, math.sqrt(nearest / level)) if level > 0 else None
        ok = nearest <= level
    elif ini.get("covered") is not None:
        value, ok = (eps if ini["covered"] else None), bool(ini["covered"])
    else:
        return EpsRow("guaranteed from x0", None, title, str(ini.get("reason", "not checked")))
    note = "x0 is covered" if ok else "x0 is NOT covered at the relation's eps: the relation grown to reach x0"
    note += f"; its nearest abstract output is {_g(ini.get('nearest_distance'))} away (infinity norm); whether that state wins: synthesize"
    return EpsRow("guaranteed from x0", value, title, note)


def _from_synthesis(syn: dict, chk: dict) -> EpsRow:
    ini, rel = syn.get("initial") or {}, chk.get("relation") or {}
    title = _short(rel.get("title"))
    eps = rel.get("epsilon")
    if eps is None:
        return EpsRow("guaranteed from x0", None, title, "no sound relation is certified")
    eps += _delta(rel)
    if ini.get("covered") is None:
        return EpsRow("guaranteed from x0", eps, title, "no [initial].state: x0 is the output of the abstract initial state")
    if ini.get("covered"):
        tight = ini.get("epsilon_from_x0")
        if tight is not None and tight + _delta(rel) < eps:
            return EpsRow("guaranteed from x0", tight + _delta(rel), title, "x0 is related to a winning abstract state; the relation from x0 itself")
        return EpsRow("guaranteed from x0", eps, title, "x0 is related to a winning abstract state")
    if ini.get("epsilon_from_x0") is not None:
        return EpsRow(
            "guaranteed from x0",
            ini["epsilon_from_x0"] + _delta(rel),
            title,
            "x0 is NOT covered at the requested eps: the relation grown to reach x0",
        )
    return EpsRow("guaranteed from x0", None, title, initial_sentence(ini, rel))


def eps_rows(check: dict, *, synthesis: dict | None = None, guarantee: dict | None = None) -> list[EpsRow]:
    """The eps table of a check document (with a synthesis document and a closed-loop guarantee when there are).

    Parameters
    ----------
    check : dict
        ``check --json`` (``report.json["check"]``).
    synthesis : dict, optional
        ``synthesize --json`` (``report.json["synthesis"]``): x0 against the winning states.
    guarantee : dict, optional
        ``report.json["closed_loop"]["guarantee"]``: the precision the simulation is validated against.

    Returns
    -------
    list of EpsRow
    """
    req = check.get("epsilon_requested")
    rows = [EpsRow("requested", req, "-", "[abstraction].epsilon" if req is not None else "none requested ([abstraction].N is given)")]
    rows.append(_certified_row(check))
    if guarantee is not None:
        title = _short((check.get("relation") or {}).get("title"))
        rows.append(EpsRow("guaranteed from x0", guarantee.get("epsilon"), title, str(guarantee.get("basis", ""))))
    elif synthesis is not None:
        rows.append(_from_synthesis(synthesis, check))
    else:
        rows.append(_from_check(check))
    return rows


def markdown_eps_table(rows: list[EpsRow]) -> list[str]:
    """The eps table as Markdown lines (with the metric in the header; ``|`` in cells escaped)."""

    def cell(text: str) -> str:
        return str(text).replace("|", "\\|")

    out = [f"| eps ({cell(METRIC)}) | value | relation | note |", "|---|---:|---|---|"]
    out += [f"| {cell(r.quantity)} | {_g(r.value)} | {cell(r.relation)} | {cell(r.note)} |" for r in rows]
    return out


_P_PAREN = re.compile(r"\s*\((?:nearest )?distance [-+0-9.e]+ [<>]=? [-+0-9.e]+\)")


def initial_sentence(ini: dict, rel: dict | None = None) -> str:
    """The initial-state reason of a synthesis document, without P-levels (those are in :func:`p_level_lines`).

    A P-metric test's ``(distance 8.27e+04 > 7e+04)`` compares quadratic levels,
    not distances; it is replaced by the precision from x0 in the table's metric.
    """
    text = str(ini.get("reason", "-"))
    if ini.get("metric") != "P":
        return text
    d = ini.get("distance", ini.get("fallback_distance"))
    thr = ini.get("threshold")
    eps = (rel or {}).get("epsilon")
    repl = ""
    if d is not None and thr and eps is not None:
        if d <= thr:
            repl = f" (inside the relation's level set at eps = {_g(eps)})"
        else:
            repl = f" (reaching x0 needs eps = {_g(eps * math.sqrt(d / thr))} > {_g(eps)})"
    return _P_PAREN.sub(repl, text, count=1)


def p_level_lines(check: dict, synthesis: dict | None = None) -> list[str]:
    """Verbose lines: the P-levels of the quadratic x0 tests, each next to its infinity-norm meaning."""
    rel = check.get("relation") or {}
    eps, level = rel.get("epsilon"), rel.get("level")
    if eps is None or not level:
        return []
    lines = []
    ini = check.get("initial") or {}
    if ini.get("nearest_P") is not None and ini.get("level"):
        p, lv = ini["nearest_P"], ini["level"]
        lines.append(
            f"check: x0 against its nearest abstract output: (x0 - H)^T P (x0 - H) = {p:.4g} vs the level lambda_min(P) eps^2 = {lv:.4g}; "
            f"in the moment metric: eps from x0 = eps sqrt({p:.4g} / {lv:.4g}) = {eps * math.sqrt(p / lv):.4g} "
            f"(the output itself is {_g(ini.get('nearest_distance'))} away in the infinity norm; a P-level set is not an infinity-norm ball)"
        )
    sini = (synthesis or {}).get("initial") or {}
    if sini.get("metric") == "P" and sini.get("threshold"):
        d = sini.get("distance", sini.get("fallback_distance"))
        if d is not None:
            t = sini["threshold"]
            lines.append(
                f"synthesize: x0 against the chosen winning abstract state: P-level {d:.4g} vs {t:.4g}; "
                f"in the moment metric: eps from x0 = {eps * math.sqrt(d / t):.4g}; raw reason: {sini.get('reason')}"
            )
    return lines
