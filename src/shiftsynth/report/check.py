"""Render an :class:`~shiftsynth.core.analysis.Analysis` as JSON and as rich tables."""

from __future__ import annotations

from typing import TYPE_CHECKING

from shiftsynth.core.analysis import Analysis, certified_verdict
from shiftsynth.core.analysis import format_number as _g
from shiftsynth.report.eps import METRIC, EpsRow, eps_rows

if TYPE_CHECKING:  # rich is imported only to print tables (``check --json`` does not need it)
    from rich.console import Console
    from rich.table import Table


def escape(text: str) -> str:
    """rich markup escaping (imported on first use)."""
    from rich.markup import escape as _escape

    return _escape(text)


__all__ = ["analysis_json", "eps_json", "print_analysis"]


def analysis_json(a: Analysis, spec_path: str) -> dict:
    """The JSON document of ``shiftsynth check --json``."""
    d = a.data
    ok, line = certified_verdict(a)
    lower = d.get("lower_bound") or {}
    low = lower.get("epsilon_lower")
    theorems = {k: t.to_json() for k, t in a.theorems.items()}
    for t in theorems.values():  # tightness of every noise-free condition against the same lower bound
        t["tightness"] = t["epsilon"] / low if (low and t["epsilon"] is not None and t["abstraction"] == "noise-free") else None
    return {
        "spec": spec_path,
        "system": d["system"],
        "N": a.N,
        "tau": d["tau"],
        "epsilon_requested": a.epsilon_requested,
        "epsilon_certified": a.epsilon,
        "epsilon_lower": None if a.relation is None else a.relation.epsilon_lower,
        "tightness": None if a.relation is None else a.relation.tightness,
        "lower_bound": lower,
        "certified": ok,
        "verdict": line,
        "in_use": a.in_use,
        "certificate": d["certificate"],
        "kfunctions": d["kfunctions"],
        "eta": d["eta"],
        "noise": d["noise"],
        "theorems": theorems,
        "criterion": d["criterion"]["value"],
        "criterion_detail": d["criterion"],
        "n_letters": d["n_letters"],
        "n_states": d["n_states"],
        "n_transitions": d["n_transitions"],
        "grid_states": d["grid_states"],
        "grid": d["grid"],
        "initial": d["initial"],
        "relation": None if a.relation is None else a.relation.to_json(),
        "notes": list(a.notes),
    }


def eps_json(rows: list[EpsRow]) -> list[dict]:
    """The eps table as JSON (``eps`` in ``check --json``, ``synthesize --json`` and ``report.json``)."""
    return [{"quantity": r.quantity, "epsilon": r.value, "relation": r.relation, "note": r.note, "metric": METRIC} for r in rows]


def _printed_cell(t) -> str:
    if not t.as_printed:
        return "(not in the paper)"
    parts = []
    for r in t.as_printed:
        if r.epsilon is None and not r.applicable:
            parts.append(f"{r.label}: inapplicable ({r.reason})")
        else:
            parts.append(f"{r.label}: N = {_g(r.N)}, eps(N) = {_g(r.epsilon)}")
    return "\n".join(parts)


def print_analysis(a: Analysis, spec_path: str, console: Console | None = None, *, verbose: int = 0) -> None:
    """Print the human-readable check report (the eps table last, before the verdict)."""
    from rich.console import Console

    from shiftsynth.report.console import print_eps

    c = console or Console()
    _print_header(a, spec_path, c)
    c.print(_parameters_table(a))
    _print_conditions(a, c)
    doc = analysis_json(a, spec_path)
    _print_lower(a, c)
    _print_initial(doc, c)
    print_eps(eps_rows(doc), c, check=doc, verbose=verbose)
    ok, line = certified_verdict(a)
    c.print(("[green]" if ok else "[red]") + escape(line) + ("[/green]" if ok else "[/red]"))


def _print_header(a: Analysis, spec_path: str, c: Console) -> None:
    d = a.data
    cert = d["certificate"]
    c.print(
        f"[bold]shiftsynth check[/bold] {spec_path}: system {d['system']['name']!r}, n = {d['system']['n']}, "
        f"{d['system']['time']} time, noise: {d['system']['noise']}"
    )
    claim = ""
    if cert["kappa_claimed"] is not None:
        claim = f"; claimed kappa = {cert['kappa_claimed']:g} {'holds' if cert['claimed_holds'] else 'does NOT hold'}"
    if cert["origin"] == "none":
        c.print("certificate: none verified (the exact tube needs none; the conditions that need one are not evaluated)")
    else:
        c.print(
            f"certificate ({cert['origin']}): largest verified rate kappa = {_g(cert['kappa_verified'], 6)}{claim}; "
            f"cond(P) = {_g(cert['condition'])}; scope: {cert['scope']}"
        )
    for note in cert["notes"]:
        c.print(f"  note: {escape(note)}")


def _parameters_table(a: Analysis) -> Table:
    from rich.table import Table

    d = a.data
    cert = d["certificate"]
    t = Table(title=f"parameters at N = {a.N}, tau = {d['tau']:g}", show_lines=False)
    t.add_column("quantity")
    t.add_column("sound", justify="right")
    t.add_column("as printed", justify="right")
    eta, kf, noise = d["eta"], d["kfunctions"], d["noise"]
    t.add_row("alpha_low(r)", kf["sound"]["alpha_low"], kf["as_printed"]["alpha_low"])
    ratio = kf["alpha_up_ratio"]
    t.add_row("alpha_up(r)", kf["sound"]["alpha_up"], kf["as_printed"]["alpha_up"] + ("" if ratio is None else f"  (too small by {ratio:.3g}x)"))
    t.add_row("beta(r, s)", kf["sound"]["beta"], kf["as_printed"]["beta"])
    hat = kf["sound"]["hat_gamma"]
    t.add_row("hat_gamma(r)", escape("- (needs [abstraction].domain)") if hat is None else str(hat), kf["as_printed"]["hat_gamma"])
    t.add_row("eta (exact)", _g(eta["exact"]), "")
    t.add_row("eta bound (Lemma 1)", _g(eta["lemma1"]), _g(eta["lemma1_as_printed"]))
    t.add_row(
        "noise mismatch h",
        _g(noise["h_one_step"]) + "  (one period, sup over outputs)",
        _g(noise["h_as_printed"]) + "  (h_xs((N+1)tau))",
    )
    crit = d["criterion"]
    t.add_row(
        "criterion |U| e^(-kappa tau n/q)",
        _g(crit["with_kappa_verified"]) + f" (kappa {cert['kappa_verified']:.4g})",
        _g(crit["value"]) + ("" if crit["kappa"] is None else f" (kappa {crit['kappa']:g})"),
    )
    t.add_row("abstract states |U|^N", _g(d["n_states"]), "")
    g = d["grid"]
    if g.get("states") is not None:
        t.add_row(
            escape(f"state grid vol(D)/nu^{d['system']['n']} (D = [abstraction].domain)"),
            f"{g['states']:.4g} (nu = eta exact)",
            f"{g['states_as_printed']:.4g} (nu = {g['nu_as_printed']:.3g})",
        )
    return t


def _print_conditions(a: Analysis, c: Console) -> None:
    c.rule("bisimulation conditions (sound; as printed)")
    for name, res in a.theorems.items():
        sd = res.sound
        mark = "  [bold](in use)[/bold]" if name == a.in_use else ""
        c.print(f"[bold]{res.title}[/bold] - {res.abstraction} outputs{mark}")
        c.print(
            f"  sound: eps at N = {a.N}: {_g(sd.epsilon)}; smallest N for the requested eps: {_g(sd.N)}"
            + (f"; no N certifies less than {_g(sd.floor)}" if sd.floor else "")
        )
        if sd.reason:
            c.print(f"    {escape(sd.reason)}")
        for r in res.as_printed:
            if r.epsilon is None and not r.applicable:
                c.print(f"  as printed ({escape(r.label)}): inapplicable: {escape(r.reason)}")
            else:
                c.print(f"  as printed ({escape(r.label)}): N = {_g(r.N)}, eps(N = {a.N}) = {_g(r.epsilon)}")


def _print_lower(a: Analysis, c: Console) -> None:
    low = a.data.get("lower_bound") or {}
    if low.get("epsilon_lower") is None:
        return
    rel = a.relation
    tight = "" if rel is None or rel.tightness is None else f"; tightness of the relation in use (certified / lower) = {rel.tightness:.4g}"
    c.print(f"lower bound on the worst case (any relation): eps >= {_g(low['epsilon_lower'])} ({escape(str(low.get('method', '')))}){tight}")


def _print_initial(doc: dict, c: Console) -> None:
    """x0 against the outputs, in the infinity norm (the P-level comparison is in the verbose eps lines)."""
    ini = doc["initial"]
    if ini.get("state") is None:
        c.print(f"initial state: {escape(str(ini.get('reason', 'no [initial].state given')))}")
        return
    cov = ini.get("covered")
    word = "covered" if cov else ("NOT covered" if cov is False else "not checked")
    near = ini.get("nearest_distance")
    where = "" if near is None else f"; the nearest abstract output is {_g(near)} away (infinity norm)"
    if ini.get("level") is None or cov is None:
        where += f"; {ini.get('reason', '')}" if ini.get("reason") and "nearest" not in str(ini.get("reason")) else ""
    c.print(f"initial state: {word}{escape(where)}")
    if ini.get("theorem5_radius") is not None:
        c.print(
            f"  Theorem 5 radius: {_g(ini['theorem5_radius'])} sound, {_g(ini['theorem5_radius_as_printed'])} as printed "
            "(x0 within this infinity-norm distance of an output is covered)"
        )
