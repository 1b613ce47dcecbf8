"""The command line's contract (issue 13, item 4 and 5): exit codes, errors without tracebacks, JSON errors, limits.

Exit codes: 0 holds, 1 a negative answer, 2 bad input (paths and too-large requests included),
3 a solver failure with a hint, 4 an internal error. Every refusal names what to change.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from shiftsynth.cli.main import main
from shiftsynth.errors import SolverError


def _spec_with(examples, tmp_path, old: str, new: str, name: str = "spec.toml"):
    text = (examples / "traffic_discrete.toml").read_text(encoding="utf-8")
    assert old in text
    path = tmp_path / name
    path.write_text(text.replace(old, new), encoding="utf-8")
    return path, text.replace(old, new).splitlines().index(new) + 1


@pytest.mark.parametrize("out", ["/proc/nope", "FILE/sub"])
def test_unwritable_out_is_bad_input_before_any_work(examples, tmp_path, capsys, out):
    """``--out /proc/nope`` and ``--out file.toml/sub`` are bad input (exit 2), said in one line, before any work."""
    out = out.replace("FILE", str(examples / "dcdc.toml"))
    code = main(["run", str(examples / "traffic.toml"), "--out", out, "--runs", "10"])
    err = capsys.readouterr().err
    assert code == 2 and "Traceback" not in err
    assert err.startswith("shiftsynth: --out: cannot ") and repr(out) in err
    assert len(err.strip().splitlines()) == 1


def test_huge_N_is_refused_with_the_spec_line_not_an_overflow(examples, tmp_path, capsys):
    """``N = 1000`` raised OverflowError inside the capacity message; ``N = 40`` named neither file nor line."""
    for N in (40, 1000):
        path, line = _spec_with(examples, tmp_path, "N = 12", f"N = {N}", f"n{N}.toml")
        code = main(["check", str(path)])
        err = capsys.readouterr().err
        assert code == 2 and "Traceback" not in err and "OverflowError" not in err
        assert err.startswith(f"shiftsynth: {path}:{line}: abstraction.N: N = {N} gives 3^{N} = ")
        assert "choose a smaller N, or raise --max-states" in err
    code = main(["check", str(examples / "traffic_noisefree.toml"), "--N", "40"])
    assert code == 2 and f"{examples / 'traffic_noisefree.toml'}: --N: N = 40 gives 3^40 = 1.216e+19" in capsys.readouterr().err


def test_json_errors_are_json(examples, tmp_path, capsys):
    """Under ``--json`` a failure is a JSON document on stdout (spec errors with file and line, usage errors too)."""
    path, line = _spec_with(examples, tmp_path, "N = 12", "N = 0")
    assert main(["check", str(path), "--json"]) == 2
    doc = json.loads(capsys.readouterr().out)
    assert doc["exit_code"] == 2 and doc["error"]["type"] == "SpecError" and doc["error"]["line"] == line
    assert doc["error"]["path"] == str(path) and "abstraction.N" in doc["error"]["message"]
    assert main(["synthesize", "--json"]) == 2
    doc = json.loads(capsys.readouterr().out)
    assert doc["error"]["type"] == "UsageError" and "required: SPEC" in doc["error"]["message"]


def test_solver_failure_is_exit_3_with_a_hint(examples, monkeypatch, capsys):
    """A numerical failure (numpy's LinAlgError, cvxpy's SolverError, our SolverError) is exit 3 with a hint."""
    import shiftsynth.pipeline.prepare as prepare

    def fail(*args, **kwargs):
        raise np.linalg.LinAlgError("Eigenvalues did not converge")

    monkeypatch.setattr(prepare, "find_certificate", fail)
    assert main(["check", str(examples / "dcdc.toml")]) == 3
    err = capsys.readouterr().err
    assert err.startswith("shiftsynth: LinAlgError: Eigenvalues did not converge") and "\nhint: " in err and "Traceback" not in err

    def fail2(*args, **kwargs):
        raise SolverError("the SDP solver stopped", hint="give [certificate].P")

    monkeypatch.setattr(prepare, "find_certificate", fail2)
    assert main(["check", str(examples / "dcdc.toml"), "--json"]) == 3
    doc = json.loads(capsys.readouterr().out)
    assert doc["error"] == {"type": "SolverError", "message": "the SDP solver stopped", "exit_code": 3, "hint": "give [certificate].P"}


def test_internal_error_is_exit_4_without_traceback(examples, monkeypatch, capsys):
    import shiftsynth.pipeline.prepare as prepare

    monkeypatch.setattr(prepare, "find_certificate", lambda *a, **k: {}["missing"])
    assert main(["check", str(examples / "dcdc.toml")]) == 4
    err = capsys.readouterr().err
    assert err.startswith("shiftsynth: internal error: KeyError: 'missing'") and "--debug" in err and "Traceback" not in err
    with pytest.raises(KeyError):
        main(["check", str(examples / "dcdc.toml"), "--debug"])


def test_requested_eps_not_certified_is_a_negative_answer(examples, tmp_path, capsys):
    """``run`` exits 1 when the requested eps is not certified (as ``check`` does), and still reports what is certified."""
    argv = ["run", str(examples / "traffic_discrete.toml"), "--epsilon", "0.001", "--runs", "200", "--no-plots", "--out", str(tmp_path)]
    assert main(argv) == 1
    doc = json.loads((tmp_path / "report.json").read_text())
    assert doc["verdict"]["line"].startswith("NOT certified: the requested eps = 0.001 is not certified for the abstraction")
    assert doc["closed_loop"]["guarantee"]["epsilon"] > 0.001  # the certified precision is still validated
    assert main(["check", str(examples / "traffic_discrete.toml"), "--epsilon", "0.001"]) == 1


def test_simulate_one_run_states_no_verdict(examples, capsys):
    """``simulate --runs 1`` said "holds" from one run; a verdict now comes only with a stated confidence."""
    assert main(["simulate", str(examples / "dcdc.toml"), "--runs", "1", "--periods", "5"]) == 0
    text = capsys.readouterr().out
    assert "holds" not in text and "no confidence statement from 1 run (at least 100 are needed)" in text
    assert main(["simulate", str(examples / "dcdc.toml"), "--runs", "300", "--periods", "5"]) == 0
    assert "holds (one-sided confidence 99.87% per claimed instant (CLT, z = 3, 300 runs))" in capsys.readouterr().out


def test_memory_limit_is_a_real_option_named_in_the_refusal(examples, capsys):
    """The refusal names ``--memory-limit``; giving a larger one lets the same request through."""
    spec = str(examples / "traffic_noisefree.toml")
    assert main(["abstract", spec, "--N", "8", "--memory-limit", "0.01"]) == 2
    err = capsys.readouterr().err
    assert "more than the memory limit of 10.2 MB (--memory-limit)" in err and "raise --memory-limit GB" in err
    assert main(["abstract", spec, "--N", "8", "--memory-limit", "100"]) == 0
    capsys.readouterr()
    for cmd in ("check", "abstract", "synthesize", "export", "verify", "run", "simulate"):
        with pytest.raises(SystemExit):
            main([cmd, "--help"])
        assert "--memory-limit GB" in capsys.readouterr().out, cmd


def test_max_states_raises_the_pass_budget(examples, capsys):
    spec = str(examples / "traffic_noisefree.toml")
    assert main(["check", spec, "--N", "10", "--max-states", "1000"]) == 2
    assert "more than the 1,000 that one pass over the outputs may visit" in capsys.readouterr().err
    assert main(["check", spec, "--N", "10", "--max-states", "100000", "--json"]) == 0


def test_nonlinear_outputs_are_guarded_with_an_estimate(examples, capsys):
    """``--N 20`` on the nonlinear example had no guard and ``--N 14`` ran silently for an hour: refused, with the time."""
    for N in (14, 20):
        assert main(["synthesize", str(examples / "nonlinear.toml"), "--N", str(N)]) == 2
        err = capsys.readouterr().err
        assert f"--N: N = {N} gives 3^{N} = " in err and "nonlinear outputs (RK4 over the prefix tree): about " in err
        assert "per pass over the outputs" in err and "choose a smaller N, or raise --max-states" in err


def test_synthesis_is_refused_before_abstracting_with_the_whole_estimate(examples, capsys):
    """The whole pipeline's estimate (labels, game, strategy) is checked before the abstraction is built."""
    from shiftsynth.pipeline.guards import estimate_synthesis

    spec = str(examples / "traffic_noisefree.toml")
    est = estimate_synthesis(3**12, 17, 4)
    limit_gb = (est.total - 2**20) / 2**30  # just below the estimate: refused
    code = main(["synthesize", spec, "--N", "12", "--memory-limit", f"{limit_gb:.6f}", "--json"])
    doc = json.loads(capsys.readouterr().out)
    assert code == 2 and doc["error"]["type"] == "CapacityError"
    msg = doc["error"]["message"]
    assert "--N" in msg and "synthesis on 3^12 = 531,441 abstract states with a 17-state automaton" in msg
    assert "labels" in msg and "strategy and schedule" in msg and "raise --memory-limit GB" in msg  # the larger of game and strategy
    assert main(["synthesize", spec, "--N", "12", "--memory-limit", f"{limit_gb + 0.01:.6f}"]) == 0
