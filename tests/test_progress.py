"""Progress on long work (issue 13, item 5): live stages and bars, verify's Storm load and check, -v plans, -vv details."""

from __future__ import annotations

import io
import sys
from contextlib import contextmanager

import pytest

from conftest import storm
from shiftsynth.cli.main import main


class Recorder:
    """A Progress that remembers every stage and bar."""

    def __init__(self) -> None:
        self.events: list[tuple[str, str]] = []

    def stage(self, text: str) -> None:
        self.events.append(("stage", text))

    @contextmanager
    def bar(self, description: str):
        self.events.append(("bar", description))
        yield lambda fraction: None


@storm
def test_verify_reports_storm_load_and_check(examples):
    """``verify`` at N = 14 ran 190 s with no output; every write, Storm load and Storm check is now a bar."""
    import shiftsynth

    rec = Recorder()
    res = shiftsynth.verify(str(examples / "traffic_noisefree.toml"), N=4, formats="umb,drn", progress=rec)
    assert res.agree
    bars = [text for kind, text in rec.events if kind == "bar"]
    assert any(b.startswith("Storm: loading product_umb.umb") for b in bars)
    assert any(b.startswith("Storm: loading product_drn.drn") for b in bars)
    assert sum(b.startswith("Storm: checking ") for b in bars) >= 4 and all(len(b) < 90 for b in bars)
    stages = [text for kind, text in rec.events if kind == "stage"]
    assert stages[0].startswith("check:") and any(s.startswith("verify: the product (") for s in stages)


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_terminal_shows_the_running_stage(examples, monkeypatch):
    """On a terminal the running stage is shown live (after DELAY), and nothing of it stays behind."""
    tty = _Terminal()
    monkeypatch.setattr(sys, "stderr", tty)
    monkeypatch.setattr("shiftsynth.cli.progress.DELAY", 0.0)  # the check takes well under the default second now
    assert main(["abstract", str(examples / "traffic_noisefree.toml"), "--json"]) == 0
    drawn = tty.getvalue()
    assert "check: certificate and bisimulation conditions" in drawn and "0:00:0" in drawn  # description, elapsed time
    assert "\x1b[" in drawn  # a live (transient) display, erased when the work ends


def test_verbose_logs_plans_and_timings_and_vv_solver_details(examples, capsys):
    spec = str(examples / "traffic_noisefree.toml")
    assert main(["-v", "synthesize", spec, "--N", "6"]) == 0
    err = " ".join(capsys.readouterr().err.split())
    assert "plan: abstracting 3^6 = 729 states in 1 chunks of 729 rows; estimated peak" in err
    assert "plan: product of 17 automaton states x 729 abstract states (implicit arena)" in err
    assert "check: certificate and bisimulation conditions: " in err and " s " in err
    assert "game solver:" not in err
    assert main(["-vv", "synthesize", spec, "--N", "6"]) == 0
    err = " ".join(capsys.readouterr().err.split())
    assert "game solver: objective = " in err and ("certificate: given" in err or "certificate: lmi" in err)
    assert main(["synthesize", spec, "--N", "6"]) == 0
    assert capsys.readouterr().err == ""  # silent without -v off a terminal


@pytest.mark.parametrize("runs", [300])
def test_run_plans_the_simulation(examples, tmp_path, capsys, runs):
    argv = ["run", str(examples / "rooms_sq.toml"), "--runs", str(runs), "--periods", "6", "--no-plots", "--out", str(tmp_path), "-v"]
    assert main(argv) == 0
    err = " ".join(capsys.readouterr().err.split())
    assert f"plan: refined controller: {runs} runs x 6 periods (300 integrator steps); claimed sets: comfort" in err
