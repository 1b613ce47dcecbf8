"""Render an :class:`~shiftsynth.core.theorems.Analysis` as JSON and as rich tables."""

from __future__ import annotations

import math

from rich.console import Console
from rich.markup import escape
from rich.table import Table

from shiftsynth.core.theorems import Analysis

__all__ = ["analysis_json", "print_analysis", "verdict"]


def _g(x, digits: int = 4) -> str:
    if x is None:
        return "-"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, int):
        return f"{x:,}"
    if not math.isfinite(x):
        return "inf"
    return f"{x:.{digits}g}"


def verdict(a: Analysis) -> tuple[bool, str]:
    """Return (certified, one-line verdict)."""
    eps_req = a.epsilon_requested
    if a.in_use is None:
        return False, "no sound condition certifies any precision for this system"
    res = a.theorems[a.in_use].sound
    eps = res.epsilon
    rel = a.data.get("relation") or {}
    if rel.get("delta") is not None and eps is not None:
        eps = eps + rel["delta"]  # S_q: relation precision plus the label inflation
    if eps_req is None:
        return True, f"certified: eps = {_g(eps)} at N = {a.N} by {a.theorems[a.in_use].title}"
    if eps is not None and eps <= eps_req:
        return True, f"certified: eps = {_g(eps)} <= {eps_req:g} at N = {a.N} by {a.theorems[a.in_use].title}"
    line = f"NOT certified: eps = {eps_req:g} is not met at N = {a.N}; the smallest sound eps here is {_g(eps)} ({a.theorems[a.in_use].title})"
    floor = _floor(a)
    if floor is not None and floor > eps_req:
        kind = a.theorems[a.in_use].abstraction
        line += f"; no N can certify it with {kind} outputs (every sound condition's floor is >= {_g(floor)})"
    return False, line


def _floor(a: Analysis) -> float | None:
    """Least precision any sound condition on the in-use abstraction can certify at any N.

    Conditions that cannot hold on this system (no precision at all, or the
    corollaries on a stochastic system) do not count;
    one condition whose floor is unknown makes the answer unknown (None).
    """
    kind = a.theorems[a.in_use].abstraction
    noisy = a.data.get("system", {}).get("noise", "none") != "none"
    floors = []
    for name, t in a.theorems.items():
        if t.abstraction != kind or (t.sound.epsilon is None and not t.sound.applicable):
            continue
        if noisy and name.startswith("corollary"):  # about the noise-free system, not this one
            continue
        if t.sound.floor is None:
            return None
        floors.append(t.sound.floor)
    return min(floors) if floors else None


def analysis_json(a: Analysis, spec_path: str) -> dict:
    """The JSON document of ``shiftsynth check --json``."""
    d = a.data
    ok, line = verdict(a)
    return {
        "spec": spec_path,
        "system": d["system"],
        "N": a.N,
        "tau": d["tau"],
        "epsilon_requested": a.epsilon_requested,
        "epsilon_certified": a.epsilon,
        "certified": ok,
        "verdict": line,
        "in_use": a.in_use,
        "certificate": d["certificate"],
        "kfunctions": d["kfunctions"],
        "eta": d["eta"],
        "noise": d["noise"],
        "theorems": {k: t.to_json() for k, t in a.theorems.items()},
        "criterion": d["criterion"]["value"],
        "criterion_detail": d["criterion"],
        "n_letters": d["n_letters"],
        "n_states": d["n_states"],
        "n_transitions": d["n_transitions"],
        "grid_states": d["grid_states"],
        "grid": d["grid"],
        "initial": d["initial"],
        "relation": d["relation"],
        "notes": list(a.notes),
    }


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


def print_analysis(a: Analysis, spec_path: str, console: Console | None = None) -> None:
    """Print the human-readable check report."""
    c = console or Console()
    d = a.data
    cert = d["certificate"]
    c.print(
        f"[bold]shiftsynth check[/bold] {spec_path}: system {d['system']['name']!r}, n = {d['system']['n']}, "
        f"{d['system']['time']} time, noise: {d['system']['noise']}"
    )
    claim = ""
    if cert["kappa_claimed"] is not None:
        claim = f"; claimed kappa = {cert['kappa_claimed']:g} {'holds' if cert['claimed_holds'] else 'does NOT hold'}"
    c.print(
        f"certificate ({cert['origin']}): largest verified rate kappa = {_g(cert['kappa_verified'], 6)}{claim}; "
        f"cond(P) = {_g(cert['condition'])}; scope: {cert['scope']}"
    )
    for note in cert["notes"]:
        c.print(f"  note: {escape(note)}")

    t = Table(title=f"parameters at N = {a.N}, tau = {d['tau']:g}", show_lines=False)
    t.add_column("quantity")
    t.add_column("sound", justify="right")
    t.add_column("as printed", justify="right")
    eta, kf, noise = d["eta"], d["kfunctions"], d["noise"]
    t.add_row("alpha_low(r)", kf["sound"]["alpha_low"], kf["as_printed"]["alpha_low"])
    t.add_row("alpha_up(r)", kf["sound"]["alpha_up"], kf["as_printed"]["alpha_up"] + f"  (too small by {kf['alpha_up_ratio']:.3g}x)")
    t.add_row("beta(r, s)", kf["sound"]["beta"], kf["as_printed"]["beta"])
    t.add_row("hat_gamma(r)", str(kf["sound"]["hat_gamma"]), kf["as_printed"]["hat_gamma"])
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
        _g(crit["value"]) + f" (kappa {crit['kappa']:g})",
    )
    t.add_row("abstract states |U|^N", _g(d["n_states"]), "")
    g = d["grid"]
    if g.get("states") is not None:
        t.add_row(
            "state grid (16/nu)^n-style size",
            f"{g['states']:.4g} (nu = eta exact)",
            f"{g['states_as_printed']:.4g} (nu = {g['nu_as_printed']:.3g})",
        )
    c.print(t)

    c.rule("bisimulation conditions (sound; as printed)")
    for name, res in a.theorems.items():
        sd = res.sound
        mark = "  [bold](in use)[/bold]" if name == a.in_use else ""
        c.print(f"[bold]{res.title}[/bold] - {res.abstraction} outputs{mark}")
        c.print(f"  sound: eps at N = {a.N}: {_g(sd.epsilon)}; smallest N for the requested eps: {_g(sd.N)}"
                + (f"; no N certifies less than {_g(sd.floor)}" if sd.floor else ""))
        if sd.reason:
            c.print(f"    {escape(sd.reason)}")
        for r in res.as_printed:
            if r.epsilon is None and not r.applicable:
                c.print(f"  as printed ({escape(r.label)}): inapplicable: {escape(r.reason)}")
            else:
                c.print(f"  as printed ({escape(r.label)}): N = {_g(r.N)}, eps(N = {a.N}) = {_g(r.epsilon)}")
    ini = d["initial"]
    if ini.get("covered") is not None or "reason" in ini:
        cov = ini.get("covered")
        word = "covered" if cov else ("NOT covered" if cov is False else "not checked")
        c.print(f"initial state: {word}; {escape(ini.get('reason', ''))}")
        if ini.get("theorem5_radius") is not None:
            c.print(
                f"  Theorem 5 radius: {_g(ini['theorem5_radius'])} sound, {_g(ini['theorem5_radius_as_printed'])} as printed; "
                f"nearest abstract output {_g(ini.get('nearest_distance'))} away"
            )
    ok, line = verdict(a)
    c.print(("[green]" if ok else "[red]") + escape(line) + ("[/green]" if ok else "[/red]"))
