"""Read a TOML spec file into a validated :class:`~shiftsynth.core.spec.Spec`.

Every key is documented in ``docs/spec-format.md``. Errors name the file, the
line and the dotted key (``myspec.toml:7: system.A: has shape (5, 4);
expected (5, 5)``) and never carry a traceback to the user.
"""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

import numpy as np

from shiftsynth.core.spec import (
    AbstractionParams,
    CertificateSpec,
    Diffusion,
    Inputs,
    LinearDrift,
    NonlinearDrift,
    RunParams,
    SimulationParams,
    Spec,
    Specification,
    SwitchedDrift,
    System,
)
from shiftsynth.errors import SpecError, SpecSyntaxError
from shiftsynth.specs.expr import parse_expression
from shiftsynth.specs.locate import key_positions
from shiftsynth.specs.props import read_propositions
from shiftsynth.specs.reader import Reader

__all__ = ["load_spec", "loads_spec"]

_TOP = ("system", "inputs", "certificate", "abstraction", "propositions", "specification", "initial", "simulation", "run")
_RUN = ("backend", "scheduler", "chunk_states")
_SYSTEM = ("name", "time", "time_unit", "A", "B", "c", "D", "drift", "constants", "diffusion")
_DIFFUSION = ("kind", "G", "Sigma", "scale")
_INPUTS = ("modes", "boxes", "quantization", "adversarial")
_ADVERSARIAL = ("modes",)
_MODE_TABLE = ("A", "c")  # a switched mode is its dynamics; "u" was accepted and silently ignored
_CERT = ("kind", "P", "kappa", "objective")
_ABSTRACTION = (
    "tau",
    "epsilon",
    "N",
    "source",
    "outputs",
    "domain",
    "labelling",
    "delta",
    "theta",
    "samples",
    "confidence",
    "seed",
    "precision",
    "relation",
    "max_N",
)
_SPECIFICATION = ("formula", "prefer")
_INITIAL = ("state",)
_SIMULATION = ("runs", "seed", "periods", "substeps", "schedules")
_RELATIONS = ("auto", "exact-moment", "tube", "theorem1", "theorem2", "theorem3", "theorem4")
_TOML_POS = re.compile(r"\(at line (\d+), column (\d+)\)")


def load_spec(path: str | Path) -> Spec:
    """Load and validate a spec file.

    Parameters
    ----------
    path : str or Path
        The TOML file.

    Returns
    -------
    Spec

    Raises
    ------
    SpecError
        For any invalid content, with ``path``, ``line`` and ``key`` set.
    """
    path = str(path)
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as err:
        raise SpecError(f"cannot read spec file: {err.strerror}", path=path) from None
    return loads_spec(text, path=path)


def loads_spec(text: str, *, path: str = "<string>") -> Spec:
    """Validate a spec given as text (see :func:`load_spec`)."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        msg = str(err)
        m = _TOML_POS.search(msg)
        line, col = (int(m.group(1)), int(m.group(2))) if m else (None, None)
        msg = _TOML_POS.sub("", msg).strip()
        raise SpecSyntaxError(f"TOML syntax error: {msg[0].lower() + msg[1:]}", path=path, line=line, column=col) from None
    r = Reader(path, data, key_positions(text))
    r.text = text
    r.check_keys("", _TOP)
    system = _read_system(r)
    inputs = _read_inputs(r, system)
    system = _attach_switched(r, system, inputs)
    certificate = _read_certificate(r, system.n)
    abstraction = _read_abstraction(r, system.n)
    propositions = read_propositions(r, system.n, inputs)
    specification = _read_specification(r, propositions)
    initial = None
    if r.has("initial"):
        r.check_keys("initial", _INITIAL)
        initial = r.array("initial.state", (system.n,))
    simulation = _read_simulation(r, inputs)
    run = _read_run(r)
    lines = {k: v[0] for k, v in r.positions.items()}
    return Spec(
        path=path,
        system=system,
        inputs=inputs,
        certificate=certificate,
        abstraction=abstraction,
        propositions=propositions,
        specification=specification,
        initial=initial,
        lines=lines,
        text=text,
        simulation=simulation,
        run=run,
    )


def _read_run(r: Reader) -> RunParams:
    if not r.has("run"):
        return RunParams()
    r.check_keys("run", _RUN)
    return RunParams(
        backend=r.string("run.backend", "local", choices=("local", "dask")),
        scheduler=r.string("run.scheduler", None),
        chunk_states=r.number("run.chunk_states", None, positive=True, integer=True),
    )


# -- [system] ------------------------------------------------------------------
def _read_system(r: Reader) -> System:
    r.check_keys("system", _SYSTEM)
    name = r.string("system.name", "unnamed")
    time = r.string("system.time", "continuous", ("continuous", "discrete"))
    unit = r.string("system.time_unit", "s")
    if r.has("system.drift"):
        for k in ("A", "B", "c"):
            if r.has(f"system.{k}"):
                raise r.error(f"system.{k}", "give either a linear drift (A, B, c) or 'drift' expressions, not both")
        texts = r.raw("system.drift")
        if not isinstance(texts, list) or not texts or not all(isinstance(t, str) for t in texts):
            raise r.error("system.drift", "must be a non-empty list of expression strings, one per state")
        n = len(texts)
        drift = NonlinearDrift(exprs=(), texts=tuple(texts))  # parsed once input sizes are known
    elif r.has("system.A"):
        A = r.array("system.A", (None, None))
        n = A.shape[0]
        if A.shape != (n, n):
            raise r.error("system.A", f"has shape {A.shape}; expected a square matrix")
        B = r.array("system.B", (n, None), None)
        c = r.array("system.c", (n,), np.zeros(n))
        D = r.array("system.D", (n, None), None)
        drift = LinearDrift(A, B if B is not None else np.zeros((n, 0)), c, D)
    else:
        drift = None  # switched system: dynamics come with the modes
        n = None
    diffusion = _read_diffusion(r, n)
    return System(name, time, unit, n if n is not None else 0, drift, diffusion)


def _read_diffusion(r: Reader, n: int | None) -> Diffusion:
    if not r.has("system.diffusion"):
        return Diffusion("none")
    r.check_keys("system.diffusion", _DIFFUSION)
    kind = r.string("system.diffusion.kind", None, ("none", "multiplicative", "additive"))
    if kind is None:
        raise r.error("system.diffusion.kind", "required key is missing; use 'none', 'multiplicative' or 'additive'")
    scale = r.number("system.diffusion.scale", 1.0, nonnegative=True)
    if kind == "none":
        for k in ("G", "Sigma"):
            if r.has(f"system.diffusion.{k}"):
                raise r.error(f"system.diffusion.{k}", "not allowed with kind = 'none'")
        return Diffusion("none")
    if kind == "multiplicative":
        if r.has("system.diffusion.Sigma"):
            raise r.error("system.diffusion.Sigma", "belongs to kind = 'additive'; multiplicative noise uses G")
        G = r.array("system.diffusion.G", (None, n, n))
        return Diffusion("multiplicative", G=scale * G)
    if r.has("system.diffusion.G"):
        raise r.error("system.diffusion.G", "belongs to kind = 'multiplicative'; additive noise uses Sigma")
    Sigma = r.array("system.diffusion.Sigma", (n, None))
    return Diffusion("additive", Sigma=scale * Sigma)


# -- [inputs] ------------------------------------------------------------------
def _read_inputs(r: Reader, system: System) -> Inputs:
    r.check_keys("inputs", _INPUTS)
    has_modes, has_boxes = r.has("inputs.modes"), r.has("inputs.boxes")
    if has_modes == has_boxes:
        raise r.error("inputs", "give exactly one of 'modes' or 'boxes' (with 'quantization')")
    adv_names, adv_values = (), None
    if r.has("inputs.adversarial"):
        r.check_keys("inputs.adversarial", _ADVERSARIAL)
        adv = r.raw("inputs.adversarial.modes")
        if not isinstance(adv, dict) or not adv:
            raise r.error("inputs.adversarial.modes", "must be a non-empty table of name = vector")
        adv_names = tuple(adv)
        d = None
        rows = []
        for name in adv_names:
            v = r.array(f"inputs.adversarial.modes.{name}", (d,))
            d = v.shape[0] if d is None else d
            rows.append(v)
        adv_values = np.array(rows)
    if has_modes:
        names, values = _read_modes(r, system)
        mu, boxes = 0.0, None
    else:
        names, values, mu, boxes = _read_boxes(r, system)
    dup = set(names) & set(adv_names)
    if dup:
        raise r.error("inputs.adversarial.modes", f"mode names must be distinct from controlled modes; {sorted(dup)[0]!r} is both")
    return Inputs(names, values, mu, boxes, adv_names, adv_values)


def _read_modes(r: Reader, system: System):
    modes = r.raw("inputs.modes")
    if not isinstance(modes, dict) or not modes:
        raise r.error("inputs.modes", "must be a non-empty table of name = vector (or name = {A, c} for switched systems)")
    names = tuple(modes)
    for name in names:
        if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", name):
            raise r.error(f"inputs.modes.{name}", f"mode name {name!r} must be an identifier (letters, digits, _)")
    tables = [isinstance(modes[k], dict) for k in names]
    if any(tables):
        if not all(tables):
            k = names[tables.index(False)]
            raise r.error(f"inputs.modes.{k}", "mix of vector and table modes; switched systems give every mode as a table {A, c}")
        return names, np.zeros((len(names), 0))  # dynamics attached by _attach_switched
    m = system.drift.B.shape[1] if isinstance(system.drift, LinearDrift) else None
    if system.drift is None:
        raise r.error("system", "no dynamics: give A and B, drift expressions, or switched modes as tables {A, c}")
    rows = [r.array(f"inputs.modes.{k}", (m,)) for k in names]
    m = rows[0].shape[0]
    for k, row in zip(names, rows, strict=False):
        if row.shape[0] != m:
            raise r.error(f"inputs.modes.{k}", f"has {row.shape[0]} entries; every mode needs {m}")
    if isinstance(system.drift, LinearDrift) and system.drift.B.shape[1] == 0 and m:
        raise r.error("system.B", "required key is missing (modes are input vectors)")
    return names, np.array(rows)


def _read_boxes(r: Reader, system: System):
    boxes = r.array("inputs.boxes", (None, None, 2))
    if np.any(boxes[..., 0] > boxes[..., 1]):
        raise r.error("inputs.boxes", "every interval must have lo <= hi")
    mu = r.number("inputs.quantization", positive=True)
    span = float(np.min(boxes[..., 1] - boxes[..., 0]))
    if span > 0 and mu > span:
        raise r.error("inputs.quantization", f"mu = {mu!r} exceeds the span {span!r} of the input set (the paper needs mu <= span(U))")
    points = []
    for box in boxes:
        axes = [np.arange(np.ceil(lo / mu - 1e-9), np.floor(hi / mu + 1e-9) + 1) * mu for lo, hi in box]
        grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, len(box))
        points.append(grid)
    pts = np.unique(np.round(np.concatenate(points), 12), axis=0)
    if len(pts) == 0:
        raise r.error("inputs.boxes", "the quantised input set is empty")
    if isinstance(system.drift, LinearDrift) and system.drift.B.shape[1] != pts.shape[1]:
        raise r.error("inputs.boxes", f"boxes have dimension {pts.shape[1]}; B has {system.drift.B.shape[1]} columns")
    names = tuple("u_" + "_".join(f"{v:g}".replace("-", "m").replace(".", "p") for v in p) for p in pts)
    return names, pts, float(mu), boxes


def _attach_switched(r: Reader, system: System, inputs: Inputs) -> System:
    drift = system.drift
    if isinstance(drift, NonlinearDrift):
        m = inputs.values.shape[1]
        d = 0 if inputs.adversarial_values is None else inputs.adversarial_values.shape[1]
        consts = _read_constants(r)
        exprs = []
        for i, text in enumerate(drift.texts):
            try:
                exprs.append(parse_expression(text, n=system.n, m=m, d=d, constants=consts))
            except SpecError as err:
                raise err.located(path=r.path, line=r.line_of("system.drift"), key=f"system.drift[{i}]") from None
        return System(system.name, system.time, system.time_unit, system.n, NonlinearDrift(tuple(exprs), drift.texts), system.diffusion)
    if drift is not None:
        if inputs.adversarial_values is not None and drift.D is None:
            raise r.error("system.D", "required with adversarial modes: how the disturbance enters (n x d)")
        if drift.D is not None and inputs.adversarial_values is not None and drift.D.shape[1] != inputs.adversarial_values.shape[1]:
            raise r.error("system.D", f"has {drift.D.shape[1]} columns; adversarial modes have {inputs.adversarial_values.shape[1]} entries")
        return system
    modes = r.raw("inputs.modes")
    A_list, c_list, n = [], [], None
    for name in inputs.names:
        key = f"inputs.modes.{name}"
        r.check_keys(key, _MODE_TABLE)
        A = r.array(f"{key}.A", (n, n) if n else (None, None))
        n = A.shape[0]
        if A.shape != (n, n):
            raise r.error(f"{key}.A", f"has shape {A.shape}; expected a square matrix")
        c = r.array(f"{key}.c", (n,), np.zeros(n))
        A_list.append(A)
        c_list.append(c)
    del modes
    D = r.array("system.D", (n, None), None)
    diffusion = system.diffusion if system.n else _read_diffusion(r, n)
    return System(system.name, system.time, system.time_unit, n, SwitchedDrift(np.array(A_list), np.array(c_list), D), diffusion)


def _read_constants(r: Reader) -> dict:
    consts = r.raw("system.constants", {})
    if not isinstance(consts, dict):
        raise r.error("system.constants", "must be a table of name = number")
    return {k: r.number(f"system.constants.{k}") for k in consts}


# -- [certificate], [abstraction], [specification] -----------------------------
def _read_certificate(r: Reader, n: int) -> CertificateSpec:
    if not r.has("certificate"):
        return CertificateSpec()
    r.check_keys("certificate", _CERT)
    kind = r.string("certificate.kind", "quadratic", ("quadratic",))
    P = r.array("certificate.P", (n, n), None)
    if P is not None:
        if not np.allclose(P, P.T, rtol=1e-9, atol=1e-12 * max(1.0, np.abs(P).max())):
            i, j = np.unravel_index(np.argmax(np.abs(P - P.T)), P.shape)
            raise r.error("certificate.P", f"must be symmetric; P[{i}][{j}] = {float(P[i, j])!r} but P[{j}][{i}] = {float(P[j, i])!r}")
        P = (P + P.T) / 2
    kappa = r.number("certificate.kappa", None, positive=True)
    objective = r.string("certificate.objective", "rate", ("rate", "eps"))
    return CertificateSpec(kind, P, kappa, objective)


def _read_abstraction(r: Reader, n: int) -> AbstractionParams:
    r.check_keys("abstraction", _ABSTRACTION)
    tau = r.number("abstraction.tau", positive=True)
    eps = r.number("abstraction.epsilon", None, positive=True)
    N = r.number("abstraction.N", None, positive=True, integer=True)
    source = r.raw("abstraction.source", "optimal")
    if isinstance(source, str):
        if source != "optimal":
            raise r.error("abstraction.source", f"must be a vector of {n} numbers or 'optimal'; got {source!r}")
    else:
        source = r.array("abstraction.source", (n,))
    outputs = r.string("abstraction.outputs", "noise-free", ("noise-free", "probabilistic"))
    domain = r.array("abstraction.domain", (n, 2), None)
    if domain is not None and np.any(domain[:, 0] >= domain[:, 1]):
        i = int(np.argmax(domain[:, 0] >= domain[:, 1]))
        raise r.error("abstraction.domain", f"interval {i} must have lo < hi; got {domain[i].tolist()}")
    labelling = r.string("abstraction.labelling", "point", ("point", "robust"))
    delta = r.number("abstraction.delta", None, positive=True)
    if delta is not None and eps is not None and delta >= eps:
        raise r.error("abstraction.delta", f"must be smaller than epsilon = {eps!r} (the abstraction gets eps - delta)")
    if outputs == "probabilistic" and delta is None:
        raise r.error("abstraction.delta", "required with outputs = 'probabilistic' (labels use d(H_q(x), A) <= delta - theta)")
    return AbstractionParams(
        tau=tau,
        epsilon=eps,
        N=N,
        source=source,
        outputs=outputs,
        domain=domain,
        labelling=labelling,
        delta=delta,
        theta=r.number("abstraction.theta", 0.05, positive=True),
        samples=r.number("abstraction.samples", 2000, positive=True, integer=True),
        confidence=_confidence(r),
        seed=r.number("abstraction.seed", 0, nonnegative=True, integer=True),
        precision=r.string("abstraction.precision", "float64", ("float64", "float32")),
        relation=r.string("abstraction.relation", "auto", _RELATIONS),
        max_N=r.number("abstraction.max_N", 200, positive=True, integer=True),
    )


def _confidence(r: Reader) -> float:
    c = r.number("abstraction.confidence", 0.95, positive=True)
    if c >= 1:
        raise r.error("abstraction.confidence", f"must be in (0, 1); got {c!r}")
    return c


def _read_specification(r: Reader, propositions) -> Specification | None:
    if not r.has("specification"):
        return None
    r.check_keys("specification", _SPECIFICATION)
    formula = r.string("specification.formula")
    pos = r.positions.get("specification.formula", (None, None))
    # parse the formula now, so its errors point into the file: file:line:column of the offending token
    from shiftsynth.errors import SpecError as _SpecError
    from shiftsynth.specs.formula import formula_origin, parse_formula

    text = getattr(r, "text", None)
    if text is None and pos[0] is not None:
        try:  # the Reader does not carry the text; the file does (checked against the parsed value)
            text = Path(r.path).read_text(encoding="utf-8")
        except OSError:
            text = None
    lines = text.splitlines() if text is not None else []
    src = lines[pos[0] - 1] if pos[0] is not None and pos[0] <= len(lines) else None
    origin = formula_origin(src, pos[1], formula)
    if origin is None and src is None and pos[1] is not None and "\n" not in formula:
        # text given in memory (loads_spec): assume the usual layout `formula = "..."`
        origin = (0, pos[1] + len('formula = "'))
    line = None if pos[0] is None else pos[0] + (origin[0] if origin else 0)
    try:
        parse_formula(formula, [p.name for p in propositions], path=r.path, line=line, column=origin and origin[1])
    except _SpecError as err:
        if origin is None:  # position inside the string unknown: report the line only
            raise type(err)(err.message, path=r.path, line=pos[0], context=err.context) from None
        raise
    prefer = r.string("specification.prefer", None)
    if prefer is not None:
        names = [p.name for p in propositions if p.over_inputs]
        names += [m for m in r.raw("inputs.modes", {}) if m not in names]
        if prefer not in names:
            from shiftsynth.errors import SpecNameError

            raise r.error(
                "specification.prefer",
                f"unknown mode or mode proposition {prefer!r}; declared are: " + (", ".join(names) or "(none)"),
                SpecNameError,
            )
    return Specification(formula, pos[0], pos[1], prefer)


def _read_simulation(r: Reader, inputs: Inputs) -> SimulationParams:
    if not r.has("simulation"):
        return SimulationParams()
    from shiftsynth.core.controller import parse_schedule

    r.check_keys("simulation", _SIMULATION)
    given = r.raw("simulation.schedules", {})
    if not isinstance(given, dict):
        raise r.error("simulation.schedules", 'must be a table of name = "a b (c d)^omega" over controlled mode names')
    schedules = []
    for name, text in given.items():
        try:
            parse_schedule(text, inputs.names)
        except SpecError as err:
            raise r.error(f"simulation.schedules.{name}", err.message) from None
        schedules.append((name, text))
    return SimulationParams(
        runs=r.number("simulation.runs", None, positive=True, integer=True),
        seed=r.number("simulation.seed", None, nonnegative=True, integer=True),
        periods=r.number("simulation.periods", None, positive=True, integer=True),
        substeps=r.number("simulation.substeps", 50, positive=True, integer=True),
        schedules=tuple(schedules),
    )
