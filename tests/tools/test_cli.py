"""CLI plumbing shared by every command: scenario files, --set overrides, clean errors."""

import os
import subprocess
import sys
import tomllib

import pytest

from workbench.cli import _parse_set, main
from workbench.paper.scenario import Scenario


def test_scenario_command_prints_a_template_that_round_trips(tmp_path, capsys):
    assert main(["scenario", "--set", "N=30", "--set", "r_off=[0.0, 0.0, 0.02]"]) == 0
    text = capsys.readouterr().out
    path = tmp_path / "s.toml"
    path.write_text(text)
    s = Scenario.from_toml(path)
    assert s == Scenario(N=30, r_off=(0.0, 0.0, 0.02))
    assert "unstated in the paper" in text  # undocumented paper parameters are flagged
    assert tomllib.loads(text)["mpc"]["N"] == 30  # written in the nested layout


def test_set_values_are_toml_literals():
    assert _parse_set(["N=30", "linearization=x0", "x0=[1, 2]", "mass=5e2"]) == {
        "N": 30, "linearization": "x0", "x0": [1, 2], "mass": 500.0}
    with pytest.raises(ValueError, match="KEY=VALUE"):
        _parse_set(["N"])


@pytest.mark.parametrize("argv, needle", [
    (["diagnose", "--set", "Ts=-1"], "Scenario.Ts"),
    (["diagnose", "--set", "horizon=3"], "no field"),
    (["diagnose", "--scenario", "/nonexistent.toml"], "--scenario"),
])
def test_bad_input_is_one_clean_line(argv, needle, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert needle in err and err.count("\n") == 1


def test_version(capsys):
    import workbench

    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0
    assert capsys.readouterr().out.strip() == f"workbench {workbench.__version__}"


def test_table_output_fits_100_columns_with_numbered_footnotes(capsys):
    assert main(["diagnose"]) == 0
    out = capsys.readouterr().out
    assert max(len(line) for line in out.splitlines()) <= 100
    assert "[1]" in out and "\n[1] " in out  # a marker in the table and its note below it
    assert main(["diagnose", "--wide"]) == 0
    wide = capsys.readouterr().out
    assert max(len(line) for line in wide.splitlines()) > 100  # today's layout, notes inline
    assert "[1]" not in wide


def test_narrow_table_splits_wide_tables_into_blocks():
    import pandas as pd

    from workbench.report import render

    df = pd.DataFrame([{"key": f"row{i}", **{f"column_{j}": 1.0 / (i + j + 1) for j in range(30)},
                        "note": "a long note that cannot fit into a narrow column " * 2}
                       for i in range(3)])
    out = render(df, "table", width=100)
    assert max(len(line) for line in out.splitlines()) <= 100
    assert out.count("row1") >= 2  # the key column is repeated in every block
    assert "column_29" in out and "[1] a long note" in out
    assert max(len(line) for line in render(df, "table", width=None).splitlines()) > 100


def test_study_json_is_one_document_and_csv_one_table(tmp_path, capsys):
    import json

    import pandas as pd

    from workbench.studies import _print_result

    class Res:  # the part of StudyResult that is printed
        summary = pd.DataFrame({"a": [1.0, float("nan")], "b": ["x", "y"]})
        tables = {"Exits per set": pd.DataFrame({"set": ["E"], "exits": [0]})}
        directory = tmp_path

    _print_result(Res(), "json")
    doc = json.loads(capsys.readouterr().out)  # fails on two concatenated documents
    assert doc["summary"][1] == {"a": None, "b": "y"} and doc["Exits per set"] == [{"set": "E", "exits": 0}]
    _print_result(Res(), "csv")
    cap = capsys.readouterr()
    assert pd.read_csv(__import__("io").StringIO(cap.out)).columns.tolist() == ["a", "b"]
    assert (tmp_path / "exits_per_set.csv").is_file() and "exits_per_set.csv" in cap.err


def test_bench_measures_the_scenario_of_set(monkeypatch, tmp_path):
    """``workbench bench`` honours --set like every other command: the scenario reaches the runner."""
    import workbench.bench
    import workbench.cli as cli

    seen = {}
    monkeypatch.setattr(workbench.bench, "run_benchmarks", lambda **kw: seen.update(kw) or 0)
    assert cli.main(["bench", "--quick", "--set", "N=30", "--set", "delay.max=2",
                     "--out", str(tmp_path / "b")]) == 0
    assert seen["scenario"].N == 30 and seen["scenario"].delay_max == 2


def test_commands_run_blas_on_one_thread_unless_the_caller_says_otherwise():
    """Before numpy loads, the command sets OPENBLAS_NUM_THREADS=1, and a value the caller set
    is kept (threadpoolctl reads what OpenBLAS actually uses)."""
    code = (
        "import os, sys\n"
        "from workbench import cli\n"
        "cli._one_blas_thread_by_default()\n"
        "import numpy, threadpoolctl\n"
        "n = {i['num_threads'] for i in threadpoolctl.threadpool_info() if i['internal_api'] == 'openblas'}\n"
        "print(os.environ['OPENBLAS_NUM_THREADS'], sorted(n))\n")
    env = {k: v for k, v in os.environ.items() if k not in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS")}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["1", "[1]"]
    out = subprocess.run([sys.executable, "-c", code], env={**env, "OPENBLAS_NUM_THREADS": "2"},
                         capture_output=True, text=True, timeout=120)
    assert out.stdout.split()[0] == "2"
