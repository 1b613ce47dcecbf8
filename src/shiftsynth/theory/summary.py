"""JSON-ready summary of an analysis: certificate, eta, criterion, sizes, initial-state coverage."""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from shiftsynth.theory.context import Context

import math

import numpy as np

from shiftsynth.core.relation import Relation, RelationKind, matrix_json
from shiftsynth.theory import as_printed as printed
from shiftsynth.theory.spectrum import spectrum

__all__ = ["relation_in_use", "summary_data"]


def _f(x):
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


def _certificate(ctx) -> dict:
    c, kf = ctx.cert, ctx.kf
    return {
        "origin": c.origin,
        "method": c.method,
        "kappa_verified": c.kappa_max,
        "kappa_used": kf.kappa,
        "kappa_claimed": c.kappa_claimed,
        "claimed_holds": c.claimed_holds,
        "per_mode": [{"matrix": m, "rate": r} for m, r in c.per_mode],
        "scope": c.scope,
        "lambda_min": kf.lmin,
        "lambda_max": kf.lmax,
        "condition": kf.lmax / kf.lmin,
        "c_up": kf.c_up,
        "c_up_exact": kf.c_up_exact,
        "c_up_lower": kf.c_up_lower,
        "c_up_method": kf.c_up_method,
        "P": matrix_json(c.P),
        "notes": list(c.notes),
    }


def _kfunctions(ctx) -> dict:
    kf, pc = ctx.kf, printed.constants(ctx)
    return {
        "sound": {
            "alpha_low": f"{kf.lmin:.6g} r",
            "alpha_up": f"{kf.c_up:.6g} r  (max of e^T P e over the unit infinity ball)",
            "beta": f"{kf.c_up / kf.lmin:.6g} r exp(-{kf.kappa:.6g} s)",
            "rho": "not needed (finite U, equal inputs)" if ctx.mu == 0 else f"{ctx.kf_slack.rho_coef:.6g} r^2",
            "hat_gamma": None if kf.L_D is None else f"{kf.L_D:.6g} r  (on D)",
        },
        "as_printed": {
            "alpha_low": f"{pc.al:.6g} r",
            "alpha_up": f"{pc.au:.6g} r",
            "beta": f"{pc.beta_coef():.6g} r exp(-{pc.kappa:.6g} s)",
            "rho": f"{pc.rho_coef:.6g} r^2",
            "hat_gamma": f"{pc.hat_gamma_paper:.6g} r",
        },
        "alpha_up_ratio": kf.c_up / pc.au,
    }


def _eta(ctx, N: int) -> dict:
    pc = printed.constants(ctx)
    exact = ctx.eta_exact(N)
    op = None if ctx.linear else ctx.output_pass(N)
    return {
        "exact": _f(exact),
        "numerical": None if op is None else op.eta,
        "bound": _f(ctx.eta_lemma1(N)),
        "lemma1": _f(ctx.eta_lemma1(N)),
        "lemma2": _f(ctx.eta_lemma2(N)),
        "lemma1_as_printed": _f(pc.eta_lemma1(N)),
        "P_norm": _f(ctx.eta_P(N)),
        "source": np.asarray(ctx.x_s).tolist(),
        "source_origin": "optimal (Remark: argmin_x max_u V(xibar_{x u}(tau), x))" if isinstance(ctx.params.source, str) else "given",
    }


def _noise(ctx, N: int) -> dict:
    pc = printed.constants(ctx)
    h = ctx.h1(N)
    return {
        "h_one_step": _f(h),
        "h_one_step_meaning": "sup over abstract outputs and inputs of E||xi - xibar||_2^2 after one period (sound, docs/theory.md)",
        "h_as_printed": _f(pc.h((N + 1) * pc.tau)),
        "h_as_printed_meaning": "Lemma 3 as printed, h_{x_s}((N+1) tau), exp(-kappa t) outside the integral",
    }


def _criterion(ctx) -> dict:
    n, L, tau = ctx.system.n, ctx.L, ctx.params.tau
    pc = printed.constants(ctx)
    return {
        "value": L * math.exp(-pc.kappa * tau * n / 2),
        "kappa": pc.kappa,
        "with_kappa_verified": L * math.exp(-ctx.cert.kappa_max * tau * n / 2),
        "meaning": "|U| exp(-kappa tau n / q) <= 1 favours the input-sequence abstraction over a state grid (paper eq. criterion)",
    }


def _grid(ctx, N: int) -> dict:
    D = ctx.params.domain
    if D is None:
        return {"states": None, "reason": "no domain D declared"}
    vol = float(np.prod(D[:, 1] - D[:, 0]))
    n = ctx.system.n
    exact = ctx.eta(N)
    pc = printed.constants(ctx)
    nu_p = pc.eta_lemma1(N)
    return {
        "states": vol / exact**n if exact > 0 else None,
        "nu": exact,
        "nu_meaning": "grid spacing equal to the exact eta at N (the paper's rule nu = eta)",
        "states_as_printed": vol / nu_p**n,
        "nu_as_printed": nu_p,
    }


def _radii(ctx, eps_show) -> dict:
    """The x0 radii of Theorems 5 and 6 (Theorem 5's relate x0 through V: none without a certificate)."""
    out = {"theorem5_radius": None, "theorem5_radius_as_printed": None}
    if ctx.cert.verified and eps_show is not None:
        kf, pc = ctx.kf, printed.constants(ctx)
        out = {"theorem5_radius": eps_show * math.sqrt(kf.lmin / kf.c_up), "theorem5_radius_as_printed": eps_show * math.sqrt(pc.lmin / pc.lmax)}
    return {**out, "theorem6_radius": eps_show}


def _initial(ctx, N: int, theorems: dict, in_use) -> dict:
    x0 = ctx.initial
    if x0 is None:
        return {"covered": None, "reason": "no [initial].state given"}
    op = ctx.output_pass(N)
    out = {"state": np.asarray(x0).tolist()}
    if op is None:
        return {**out, "covered": None, "reason": "outputs not enumerated (over budget); see `shiftsynth abstract`"}
    kf = ctx.kf
    eps_req = ctx.params.epsilon
    out.update(nearest_distance=op.nearest, nearest_state=op.nearest_state, nearest_P=op.nearest_P, nearest_P_state=op.nearest_P_state)
    cert = theorems[in_use].sound.epsilon if in_use else None
    certified = cert is not None and (eps_req is None or cert <= eps_req)
    eps = eps_req if (certified and eps_req is not None) else cert
    radius_sound = None if eps is None else eps * math.sqrt(kf.lmin / kf.c_up)
    out.update(_radii(ctx, eps_req if eps_req is not None else eps))
    if not certified:
        out["covered"] = False
        why = "no sound condition certifies the requested eps" if eps_req is not None else "no relation certified"
        out["reason"] = f"{why}; the nearest abstract output is {op.nearest:.4g} away (infinity norm)"
        if cert is not None:
            ok = op.nearest_P <= kf.lmin * cert**2
            out["covered_at_certified_eps"] = bool(ok)
            out["certified_eps"] = cert
        return out
    if in_use in ("exact_moment", "theorem1", "corollary1"):
        P, op_rel = ctx.P, op
        if in_use == "exact_moment" and ctx.P_moment is not ctx.P:
            P = ctx.P_moment
            op_rel = ctx.output_pass_at(N, P)
        level = float(spectrum(P)[0]) * eps**2
        ok = op_rel.nearest_P <= level
        out.update(
            covered=bool(ok),
            relation=in_use,
            level=level,
            nearest_P=op_rel.nearest_P,
            nearest_P_state=op_rel.nearest_P_state,
            reason=f"(x0 - Hbar)^T P (x0 - Hbar) = {op_rel.nearest_P:.4g} {'<=' if ok else '>'} lambda_min(P) eps^2 = {level:.4g}",
        )
    elif in_use == "tube":
        assert eps is not None
        out.update(_tube_initial(ctx, N, float(eps)))
    elif in_use in ("theorem2", "corollary2"):
        ok = op.nearest <= eps
        out.update(
            covered=bool(ok),
            relation=in_use,
            reason=f"nearest output {op.nearest:.4g} {'<=' if ok else '>'} eps = {eps:.4g} (Theorem 6)",
        )
    else:
        out.update(covered=None, reason="probabilistic-output relations are checked against the moments of H_q in `shiftsynth abstract`")
    del radius_sound
    return out


def _tube_initial(ctx, N: int, eps: float) -> dict:
    """x0 against the tube relation: the certified precision from x0 with the best abstract state."""
    from shiftsynth.theory.coverage import scan_chunks
    from shiftsynth.theory.tube_condition import tube_engine
    from shiftsynth.theory.tube_initial import shared_windows

    eng = tube_engine(ctx)
    windows = shared_windows(ctx.system, ctx.inputs, ctx.params.tau, ctx.x_s, N, ctx.initial, eng.eps(N), lambda: eng.tube(N))
    near = scan_chunks(windows.chunks(), windows.n_states, lambda d: d <= eps, None).nearest
    assert near is not None
    i, d = near.state, near.distance
    ok = bool(d <= eps)
    return {
        "covered": ok,
        "relation": "tube",
        "tube_state": i,
        "tube_epsilon_from_x0": d,
        "reason": f"tube bound from x0 with abstract state {i}: {d:.4g} {'<=' if ok else '>'} eps = {eps:.4g} (exact windows)",
    }


def _without_certificate(ctx, N: int) -> dict:
    """The certificate-dependent parts of :func:`summary_data` when no certificate verified (same keys, no values)."""
    none = "- (no verified certificate)"
    names = ("alpha_low", "alpha_up", "beta", "rho", "hat_gamma")
    exact = ctx.eta_exact(N)
    eta_keys = ("numerical", "bound", "lemma1", "lemma2", "lemma1_as_printed", "P_norm")
    return {
        "kfunctions": {"sound": dict.fromkeys(names, none), "as_printed": dict.fromkeys(names, none), "alpha_up_ratio": None},
        "eta": {"exact": _f(exact), **dict.fromkeys(eta_keys), "source": np.asarray(ctx.x_s).tolist(), "source_origin": "given"},
        "noise": {
            "h_one_step": _f(ctx.h1(N)),
            "h_one_step_meaning": "sup over abstract outputs and inputs of E||xi - xibar||_2^2 after one period",
            "h_as_printed": None,
        },
        "criterion": {"value": None, "kappa": None, "with_kappa_verified": None, "meaning": "needs a verified certificate (a rate kappa)"},
        "grid": {"states": None, "reason": "needs a verified certificate"},
    }


def summary_data(ctx: Context, N: int, theorems: dict, in_use: str | None) -> dict:
    """Assemble the JSON-ready parts of an analysis."""
    L = ctx.L
    if not ctx.cert.verified:
        parts = _without_certificate(ctx, N)
    else:
        parts = {"kfunctions": _kfunctions(ctx), "eta": _eta(ctx, N), "noise": _noise(ctx, N), "criterion": _criterion(ctx), "grid": _grid(ctx, N)}
    return {
        "system": {
            "name": ctx.system.name,
            "n": ctx.system.n,
            "time": ctx.system.time,
            "linear": ctx.linear,
            "noise": ctx.system.diffusion.kind if ctx.noisy else "none",
        },
        "N": N,
        "tau": ctx.params.tau,
        "epsilon_requested": ctx.params.epsilon,
        "n_letters": L,
        "n_states": L**N,
        "n_transitions": L ** (N + 1),
        "certificate": _certificate(ctx),
        **parts,
        "grid_states": parts["grid"]["states"],
        "initial": _initial(ctx, N, theorems, in_use),
        "in_use": in_use,
    }


def relation_in_use(ctx: Context, theorems: dict, in_use: str | None, lower: dict | None = None) -> Relation | None:
    """What downstream stages need of the relation in use (P, level, precision, the lower bound)."""
    lower = lower or {}
    if in_use is None:
        return None
    res = theorems[in_use].sound
    P = ctx.P_moment if in_use.startswith("exact_moment") else ctx.P
    tube = in_use == "tube"
    eps_req = ctx.params.epsilon
    delta = ctx.params.delta if theorems[in_use].abstraction == "probabilistic" else None
    if eps_req is not None and delta is not None:
        eps_req = eps_req - delta  # S_q: the relation gets eps - delta, the labels delta
    eps = res.epsilon
    if eps is not None and eps_req is not None and eps <= eps_req and (in_use.startswith("exact_moment") or tube):
        eps = eps_req  # any larger level of R_c (any larger tube) is invariant too: use the requested precision
    lmin = float(spectrum(P)[0])
    return Relation(
        kind=RelationKind(in_use),
        title=theorems[in_use].title,
        description=theorems[in_use].relation,
        abstraction=theorems[in_use].abstraction,
        epsilon=eps,
        epsilon_certified=res.epsilon,
        P=np.asarray(P),
        x_s=np.asarray(ctx.x_s),
        P_choice=ctx.P_moment_name
        if in_use.startswith("exact_moment")
        else ("none (the tube uses no quadratic weight)" if tube else "certificate P"),
        P_ranking=tuple(tuple(x) for x in ctx.P_moment_ranking) if in_use.startswith("exact_moment") else (),
        level=None if eps is None or tube else lmin * eps**2,
        delta=delta,
        epsilon_lower=None if theorems[in_use].abstraction == "probabilistic" else lower.get("epsilon_lower"),
    )
