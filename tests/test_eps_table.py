"""One eps table everywhere (issue 13, item 3): requested, certified for the abstraction, guaranteed from x0.

Each in the infinity-norm moment metric, with the relation that gives it, in check, synthesize, run,
simulate and report.md; quadratic P-levels (``distance 8.27e+04 > 7e+04`` for a point 0.101 away in the
infinity norm) only with ``-v``, next to the eps they mean.
"""

from __future__ import annotations

import json

import pytest

from shiftsynth.cli.main import main
from shiftsynth.report.eps import eps_rows, initial_sentence

#: traffic_lownoise with the exact-moment relation forced: x0 is not covered by its P-level set
MOMENT_ROWS = [("requested", 0.5), ("certified for the abstraction", 0.489), ("guaranteed from x0", 0.5435)]
#: traffic_lownoise as bundled: the exact tube is in use and covers x0
TUBE_ROWS = [("requested", 0.5), ("certified for the abstraction", 0.1044), ("guaranteed from x0", 0.2101)]


def _exact_moment_spec(examples, tmp_path) -> str:
    text = (examples / "traffic_lownoise.toml").read_text().replace("[abstraction]\n", '[abstraction]\nrelation = "exact-moment"\n', 1)
    path = tmp_path / "traffic_lownoise_moment.toml"
    path.write_text(text)
    return str(path)


def _values(rows) -> list[tuple[str, float]]:
    return [(r["quantity"], round(r["epsilon"], 4)) for r in rows]


def test_check_prints_the_table_without_p_levels(examples, tmp_path, capsys):
    spec = _exact_moment_spec(examples, tmp_path)
    assert main(["check", spec]) == 0
    text = " ".join(capsys.readouterr().out.split())
    assert "each as the moment distance inf_a (E||x - a||_inf^2)^(1/2)" in text
    assert "requested 0.5" in text and "certified for the abstraction 0.489 exact-moment condition: at N = 14" in text
    assert "guaranteed from x0 0.5435 exact-moment condition: x0 is NOT covered" in text
    assert "8.27e+04" not in text and "lambda_min(P) eps^2" not in text
    assert main(["-v", "check", spec]) == 0
    verbose = " ".join(capsys.readouterr().out.split())
    assert "(x0 - H)^T P (x0 - H) = 8.27e+04 vs the level lambda_min(P) eps^2 = 7e+04" in verbose
    assert "eps from x0 = eps sqrt(8.27e+04 / 7e+04) = 0.5435" in verbose
    assert main(["check", spec, "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert _values(doc["eps"]) == MOMENT_ROWS and {r["metric"] for r in doc["eps"]} == {"moment distance inf_a (E||x - a||_inf^2)^(1/2)"}
    assert doc["epsilon_certified"] == pytest.approx(0.489, abs=1e-3)  # the existing keys stay


def test_the_same_table_in_run_report_and_synthesize(example_run, examples, capsys):
    _code, out, doc = example_run("traffic_lownoise")
    rows = eps_rows(doc["check"], synthesis=doc["synthesis"], guarantee=doc["closed_loop"]["guarantee"])
    assert [(r.quantity, round(r.value, 4)) for r in rows] == TUBE_ROWS
    md = (out / "report.md").read_text()
    assert "| eps (moment distance inf_a (E\\|\\|x - a\\|\\|_inf^2)^(1/2)) | value | relation | note |" in md  # pipes escaped
    assert "| guaranteed from x0 | 0.2101 | exact tube |" in md
    assert _values(doc["synthesis"]["eps"]) == TUBE_ROWS


def test_initial_sentence_drops_p_levels():
    ini = {
        "reason": "x0 is NOT covered at the requested eps: x0 is related to no abstract state (nearest distance 8.27e+04 > 7e+04); "
        "from x0 the relation certifies only eps = 0.5435 (with the nearest winning state)",
        "metric": "P",
        "threshold": 7e4,
        "fallback_distance": 8.27e4,
    }
    text = initial_sentence(ini, {"epsilon": 0.5})
    assert "8.27e+04" not in text and "(reaching x0 needs eps = 0.5435 > 0.5)" in text


def test_synthesize_json_reports_the_formula_solved(examples, capsys):
    """``synthesize --json -f FORMULA`` reported the spec's formula instead of the one it solved."""
    assert main(["synthesize", str(examples / "traffic_noisefree.toml"), "--N", "6", "-f", "G safe", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["formula"] == "G safe" and doc["formula_source"] == "-f"
