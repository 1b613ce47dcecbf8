"""Every bad-input path of the spec reader: exact message, file:line, exit code 2, no traceback."""

from __future__ import annotations

import pytest

from shiftsynth.cli.main import main
from shiftsynth.errors import SpecError, SpecNameError, SpecSyntaxError
from shiftsynth.specs.loader import loads_spec

BASE = """\
[system]
name = "tiny"
A = [[-1.0, 0.0], [0.0, -2.0]]
B = [[1.0], [0.0]]

[inputs]
modes = { lo = [0.0], hi = [1.0] }

[abstraction]
tau = 0.5
epsilon = 0.1
source = [0.0, 0.0]

[propositions]
safe = { box = [[-1, 2], [-1, 2]] }
go = { modes = ["hi"] }

[specification]
formula = "G safe & G F go"
"""


def test_base_is_valid():
    spec = loads_spec(BASE, path="tiny.toml")
    assert spec.system.n == 2 and spec.inputs.names == ("lo", "hi")
    assert [p.name for p in spec.propositions] == ["safe", "go"]


CASES = [
    # (replace old, with new, error class, exact message)
    ("tau = 0.5", "tau = = 0.5", SpecSyntaxError, "tiny.toml:10:7: TOML syntax error: invalid value"),
    (
        'name = "tiny"',
        'name = "tiny"\ncolour = "red"',
        SpecError,
        "tiny.toml:3: system.colour: unknown key 'colour'; allowed keys in [system] are: name, time, time_unit, A, B, c, D, drift, constants, diffusion",
    ),
    (
        "A = [[-1.0, 0.0], [0.0, -2.0]]",
        "A = [[-1.0, 0.0, 1.0], [0.0, -2.0, 1.0]]",
        SpecError,
        "tiny.toml:3: system.A: has shape (2, 3); expected a square matrix",
    ),
    ("B = [[1.0], [0.0]]", "B = [[1.0], [0.0], [3.0]]", SpecError, "tiny.toml:4: system.B: has shape (3, 1); expected (2, *)"),
    (
        "A = [[-1.0, 0.0], [0.0, -2.0]]",
        "A = [[-1.0, nan], [0.0, -2.0]]",
        SpecError,
        "tiny.toml:3: system.A: entry [0, 1] is not finite (nan)",
    ),
    ("tau = 0.5", "tau = 0.0", SpecError, "tiny.toml:10: abstraction.tau: must be > 0; got 0.0"),
    ("tau = 0.5", "tau = -1", SpecError, "tiny.toml:10: abstraction.tau: must be > 0; got -1"),
    ("tau = 0.5", "tau = inf", SpecError, "tiny.toml:10: abstraction.tau: must be finite; got inf"),
    (
        'go = { modes = ["hi"] }',
        'go = { modes = ["high"] }',
        SpecNameError,
        "tiny.toml:16: propositions.go.modes: unknown mode 'high'; declared modes are: lo, hi",
    ),
    (
        'go = { modes = ["hi"] }',
        'go = { union = ["saf"] }',
        SpecNameError,
        "tiny.toml:16: propositions.go.union: unknown proposition 'saf'; declared propositions are: safe, go",
    ),
    (
        "modes = { lo = [0.0], hi = [1.0] }",
        "modes = { lo = [0.0], hi = [1.0, 2.0] }",
        SpecError,
        "tiny.toml:7: inputs.modes.hi: has shape (2,); expected (1,)",
    ),
    (
        "safe = { box = [[-1, 2], [-1, 2]] }",
        "safe = { box = [[-1, 2]] }",
        SpecError,
        "tiny.toml:15: propositions.safe.box: has shape (1, 2); expected (2, 2)",
    ),
    (
        "source = [0.0, 0.0]",
        'source = "best"',
        SpecError,
        "tiny.toml:12: abstraction.source: must be a vector of 2 numbers or 'optimal'; got 'best'",
    ),
    (
        "[abstraction]",
        '[abstraction]\noutputs = "random"',
        SpecError,
        "tiny.toml:10: abstraction.outputs: must be one of 'noise-free', 'probabilistic'; got 'random'",
    ),
    (
        'formula = "G safe & G F go"',
        'formula = "G safe & G F go"\nprefer = "fast"',
        SpecNameError,
        "tiny.toml:20: specification.prefer: unknown mode or mode proposition 'fast'; declared are: go, lo, hi",
    ),
    (
        '[system]\nname = "tiny"\nA = [[-1.0, 0.0], [0.0, -2.0]]\nB = [[1.0], [0.0]]',
        '[system]\nname = "tiny"\ndrift = ["-x0 + u0", "-2*x1 + sin(x9)"]',
        SpecNameError,
        "tiny.toml:3:13: system.drift[1]: unknown name 'x9' in expression; allowed are: x0..x1, u0..u0",
    ),
    (
        '[system]\nname = "tiny"\nA = [[-1.0, 0.0], [0.0, -2.0]]\nB = [[1.0], [0.0]]',
        '[system]\nname = "tiny"\ndrift = ["-x0 + u0", "-2*x1 +* x0"]',
        SpecSyntaxError,
        "tiny.toml:3:8: system.drift[1]: expression does not parse: '-2*x1 +* x0'",
    ),
    (
        "[abstraction]",
        '[abstraction]\nlabelling = "fuzzy"',
        SpecError,
        "tiny.toml:10: abstraction.labelling: must be one of 'point', 'robust'; got 'fuzzy'",
    ),
    (
        "[inputs]",
        "[inputs]\nboxes = [[[0, 1]]]\nquantization = 0.5",
        SpecError,
        "tiny.toml:6: inputs: give exactly one of 'modes' or 'boxes' (with 'quantization')",
    ),
]


@pytest.mark.parametrize("old,new,cls,message", CASES, ids=[c[3].split(": ")[1][:50] for c in CASES])
def test_error_message(old, new, cls, message):
    text = BASE.replace(old, new, 1)
    assert text != BASE
    with pytest.raises(cls) as info:
        loads_spec(text, path="tiny.toml")
    assert str(info.value).splitlines()[0] == message


def test_cli_bad_input_exits_2_without_traceback(tmp_path, capsys):
    path = tmp_path / "bad.toml"
    path.write_text(BASE.replace("tau = 0.5", "tau = 0.0"))
    assert main(["check", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"shiftsynth: {path}:10: abstraction.tau: must be > 0")
    assert "Traceback" not in err


def test_cli_missing_file(tmp_path, capsys):
    assert main(["check", str(tmp_path / "nope.toml")]) == 2
    assert "cannot read spec file" in capsys.readouterr().err


def test_cli_debug_reraises(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text(BASE.replace("tau = 0.5", "tau = 0.0"))
    with pytest.raises(SpecError):
        main(["check", "--debug", str(path)])


def test_symmetric_P_required():
    text = BASE + "\n[certificate]\nP = [[1.0, 0.5], [0.0, 1.0]]\n"
    with pytest.raises(SpecError, match=r"certificate\.P: must be symmetric; P\[0\]\[1\] = 0\.5 but P\[1\]\[0\] = 0\.0"):
        loads_spec(text, path="tiny.toml")
