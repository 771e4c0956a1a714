"""`workbench diagnose`: every paper row present, machine-readable, and the key values right."""

import json
import subprocess
import sys

import numpy as np
import pytest

from workbench.cli import main
from workbench.paper.diagnostics import diagnostics_table

REQUIRED = [
    "||A_pp||", "||A_pv||", "||A_ThTh||", "||A_Thw||", "max|A_pTh|", "max|A_vw|", "||B_v||",
    "||B_w||", "rank C", "cond(A)", "row norms of A", "lambda(A_cl)", "rho(A_cl)", "cond(Q)",
    "cond(R)", "lambda_min(P)", "lambda_max(P)", "QP decision variables",
]


def test_diagnose_json_is_a_list_of_rows_with_every_quantity(capsys):
    assert main(["diagnose", "--format", "json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert all(set(r) == {"quantity", "paper", "paper_text", "workbench", "workbench_text", "note"}
               for r in rows)
    # typed columns: numbers or null in paper/workbench, the printed value as text beside them
    assert all(r["paper"] is None or isinstance(r["paper"], float) for r in rows)
    assert all(isinstance(r["paper_text"], str) and r["paper_text"] for r in rows)
    by_name = {r["quantity"]: r for r in rows}
    assert set(REQUIRED) <= set(by_name)
    assert round(by_name["rho(A_cl)"]["workbench"], 3) == 0.964
    assert by_name["QP decision variables"]["workbench"] == 822
    assert by_name["rank C"]["workbench"] == 12
    assert by_name["cond(A)"]["workbench"] == pytest.approx((1 + np.sqrt(2)) ** 2)
    assert by_name["||B_v||"]["workbench"] == pytest.approx(4e-3, rel=1e-6)
    assert by_name["cond(R)"]["workbench"] == pytest.approx(10.0)
    assert all(r["note"] for r in rows)  # every row says whether and why it reproduces


def test_diagnose_reports_the_gramian_that_does_not_exist(scenario):
    df = diagnostics_table(scenario).set_index("quantity")
    assert df.loc["Wc = A Wc A^T + B B^T", "workbench_text"] == "no solution"
    assert np.isnan(df.loc["Wc = A Wc A^T + B B^T", "workbench"])


@pytest.mark.slow
def test_bad_scenario_file_gives_one_line_error_naming_the_field(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("mass = -5.0\n")
    proc = subprocess.run([sys.executable, "-m", "workbench.cli", "diagnose", "--scenario", str(bad)],
                          capture_output=True, text=True)
    assert proc.returncode == 2
    assert proc.stderr.strip().count("\n") == 0
    assert "Scenario.mass" in proc.stderr and "Traceback" not in proc.stderr


def test_notes_are_computed_from_the_data_not_typed():
    """'reproduces' follows the numbers: doubling the mass halves ‖B_v‖ and the note says so."""
    from workbench.paper.diagnostics import diagnostics_table
    from workbench.paper.scenario import Scenario

    base = diagnostics_table(Scenario()).set_index("quantity")
    heavy = diagnostics_table(Scenario(mass=1000.0)).set_index("quantity")
    assert base.loc["||B_v||", "note"].startswith("reproduces")
    assert heavy.loc["||B_v||", "note"].startswith("differs (x0.5)")
    assert base.loc["QP decision variables", "note"].startswith("reproduces")
    short = diagnostics_table(Scenario(N=30)).set_index("quantity")
    assert short.loc["QP decision variables", "note"].startswith("differs")
