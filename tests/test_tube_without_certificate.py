"""The exact tube needs no certificate: a certificate that fails to verify must not stop check or synthesize.

Issue 14: ``check`` exited 3 when the certificate failed although the tube relation (THEORY 4c) needs
none. Under ``relation = "tube"`` the failure is a note; under ``auto`` the tube is chosen and the
failure is a note; a relation that needs the certificate still fails (exit 3 for a solver failure,
exit 1 for an unstable system). A given ``[certificate].P`` that does not verify is bad input (exit 2)
under every relation, the tube included: the spec states something false.
"""

from __future__ import annotations

import json

import pytest
from tests.test_lyapunov import no_certificate_verifies

from shiftsynth.cli.main import main
from shiftsynth.errors import SolverError


def _solver_fails(monkeypatch):
    import shiftsynth.pipeline.prepare as prepare

    def fail(*args, **kwargs):
        raise SolverError("no certificate verified in double precision", hint="give [certificate].P")

    monkeypatch.setattr(prepare, "find_certificate", fail)


def _spec(examples, tmp_path, relation: str | None = None, extra: str = "") -> str:
    text = (examples / "traffic_discrete.toml").read_text(encoding="utf-8")
    if relation is not None:
        assert "[abstraction]\n" in text and "relation =" not in text
        text = text.replace("[abstraction]\n", f'[abstraction]\nrelation = "{relation}"\n')
    path = tmp_path / "spec.toml"
    path.write_text(text + extra, encoding="utf-8")
    return str(path)


def _check(args, capsys) -> tuple[int, dict]:
    code = main(["check", *args, "--json", "--no-cache"])
    return code, json.loads(capsys.readouterr().out)


@pytest.mark.parametrize("relation", [None, "tube"])
def test_solver_failure_of_the_certificate_leaves_the_tube(examples, tmp_path, monkeypatch, capsys, relation):
    """auto and tube: exit 0, the tube in use with the very eps of a run whose certificate verified, the failure a note."""
    spec = _spec(examples, tmp_path, relation)
    code, good = _check([spec], capsys)
    assert code == 0 and good["in_use"] == "tube"
    _solver_fails(monkeypatch)
    code, doc = _check([spec], capsys)
    assert code == 0, doc
    assert doc["in_use"] == "tube" and doc["certified"] is True
    assert doc["epsilon_certified"] == good["epsilon_certified"]
    assert doc["certificate"]["origin"] == "none"
    assert any("no certificate verified in double precision" in n and "tube needs none" in n for n in doc["notes"])
    for name in ("theorem1", "theorem2", "corollary1", "exact_moment"):
        assert doc["theorems"][name]["epsilon"] is None
        assert "needs a verified certificate" in doc["theorems"][name]["reason"]


def test_synthesize_goes_on_with_the_tube(examples, tmp_path, monkeypatch, capsys):
    """synthesize under auto: the same realizability and winning states as with a verified certificate."""
    spec = _spec(examples, tmp_path)
    assert main(["synthesize", spec, "--json", "--out", str(tmp_path / "a")]) == 0
    good = json.loads(capsys.readouterr().out)
    _solver_fails(monkeypatch)
    assert main(["synthesize", spec, "--json", "--out", str(tmp_path / "b")]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["realizable"] is True and doc["winning_states"] == good["winning_states"]
    assert doc["initial_winning_states"] == good["initial_winning_states"]


def test_a_relation_that_needs_the_certificate_still_fails(examples, tmp_path, monkeypatch, capsys):
    """exact-moment (and theorem1) need P: a solver failure stays exit 3 with its hint."""
    _solver_fails(monkeypatch)
    for relation in ("exact-moment", "theorem1"):
        code, doc = _check([_spec(examples, tmp_path, relation)], capsys)
        assert code == 3 and doc["error"]["type"] == "SolverError" and doc["error"]["hint"] == "give [certificate].P"


def test_a_given_P_that_does_not_verify_is_bad_input_for_every_relation(examples, tmp_path, capsys):
    """A wrong [certificate].P is exit 2 naming certificate.P, also under relation = "tube" (which would not use it)."""
    bad = "\n[certificate]\nP = [[1, 0, 0, 0, 0], [0, 1, 0, 0, 0], [0, 0, 1, 0, 0], [0, 0, 0, 1, 0], [0, 0, 0, 0, -1]]\n"
    for relation in ("tube", "auto", "theorem1"):
        code, doc = _check([_spec(examples, tmp_path, relation, bad)], capsys)
        assert code == 2 and "not positive definite" in doc["error"]["message"] and "certificate.P" in doc["error"]["message"]


SCALED = """
[system]
time = "continuous"
A = [[-1.0, 1e12], [0.0, -2.0]]
B = [[1.0], [0.0]]

[inputs]
modes = {{ a = [0.0], b = [1.0] }}

[abstraction]
tau = 0.5
N = 3
relation = "{relation}"
source = [0.0, 0.0]

[propositions]
ok = {{ box = [[-10, 10], [-10, 10]] }}

[specification]
formula = "G ok"
"""



def test_cli_numerical_certificate_failure_is_exit_3_with_a_hint_when_the_relation_needs_it(tmp_path, monkeypatch, capsys):
    """A stable system whose certificate fails numerically: exit 3 with the hint (never bad input) for exact-moment;
    under auto the tube is chosen and the failure is a note (exit 0)."""
    no_certificate_verifies(monkeypatch)
    p = tmp_path / "scaled.toml"
    p.write_text(SCALED.format(relation="exact-moment"), encoding="utf-8")
    assert main(["check", str(p), "--no-cache"]) == 3
    err = capsys.readouterr().err
    assert "SOLVER failure" in err and "[certificate].P" in err and "rescale the state" in err and "Traceback" not in err
    p.write_text(SCALED.format(relation="auto"), encoding="utf-8")
    code, doc = _check([str(p)], capsys)
    assert code == 0 and doc["in_use"] == "tube" and doc["certificate"]["origin"] == "none"
    assert any("SOLVER failure" in n for n in doc["notes"])


NEAR_ONE = """
[system]
time = "discrete"
A = [[0.99999999999999, 0.0], [0.0, 0.5]]
B = [[1.0, 0.0], [0.0, 1.0]]

[inputs]
modes = { a = [0.001, 0.0], b = [0.0, 0.001] }

[abstraction]
tau = 1
N = 4
relation = "tube"
source = [0.0, 0.0]

[propositions]
safe = { box = [[-10, 10], [-10, 10]] }

[specification]
formula = "G safe"
"""


def test_a_named_relation_that_certifies_nothing_is_not_certified(tmp_path, capsys):
    """relation = "tube" where the tube gives no eps (Ad contracts too slowly) said 'certified: eps = -' and exit 0."""
    p = tmp_path / "near_one.toml"
    p.write_text(NEAR_ONE, encoding="utf-8")
    code, doc = _check([str(p)], capsys)
    assert code == 1 and doc["in_use"] == "tube" and doc["epsilon_certified"] is None and doc["certified"] is False
    assert doc["verdict"].startswith("NOT certified: exact tube") and "not stable enough" in doc["verdict"]
