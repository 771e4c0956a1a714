"""workbench bench: where it writes, its rows, columns, machine record and targets file, on
synthetic rows and a tiny run with replaced sections (no timing asserted)."""

from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest

from workbench import bench
from workbench.bench import fresh, machine
from workbench.bench.solve import QPSequence, replay


def test_default_output_is_not_the_committed_directory():
    assert bench.resolve_out(None, False) == bench.DEFAULT_OUT
    assert bench.resolve_out(None, True) == bench.COMMITTED
    assert bench.COMMITTED.parent.name == "benchmarks" and (bench.COMMITTED.parent / "README.md").is_file()
    with pytest.raises(ValueError, match="update-committed"):
        bench.resolve_out(bench.COMMITTED, False)
    with pytest.raises(ValueError, match="update-committed"):
        bench.resolve_out("elsewhere", True)


def test_a_failing_hook_is_a_row_and_its_target_is_missed(monkeypatch):
    def broken(scenario):
        raise RuntimeError("no such solver")

    monkeypatch.setattr(fresh, "HOOKS", ((broken, "x", 1.0, "s"),))
    monkeypatch.setattr(fresh, "HOOK_STUDIES", ())
    df = bench.bench_hooks(None, bench.BenchConfig(quick=True))
    assert list(df.note) == ["error: RuntimeError: no such solver"]
    t = bench.targets(df)
    rows = t[t.case == "x"]
    assert len(rows) == 1 and not rows.met.any()


def test_every_target_is_a_row_even_when_nothing_was_measured():
    t = bench.targets(pd.DataFrame({"section": [], "case": [], "path": []}))
    names = " | ".join(t.case)
    for part in ("LMI min-volume RPI ellipsoid, incl. exact verification", "workbench reproduce",
                 "1000-run Monte Carlo, 2 local workers", "Dask LocalCluster",
                 "exact RPI check per certificate", "test suite, fast tier",
                 "workbench reproduce, empty certificate cache (fresh process), CPU",
                 "workbench certificates, empty certificate cache (fresh process), CPU",
                 "workbench diagnose (fresh process), CPU", "workbench --version (fresh process), CPU",
                 "the README's core example's imports (fresh process), CPU",
                 "switched-delay LMI, dbar = 3, CPU"):
        assert part in names, part
    assert set(t.columns) >= {"case", "value", "target", "unit", "met", "clock"}
    assert not t.met.any() and t.value.isna().all()
    assert set(t.clock) == {"wall", "cpu", "-"}


def test_every_limit_is_read_from_the_targets_file():
    file = bench.load_targets()
    assert set(bench.targets.__globals__["KEYS"]) <= set(file)
    cases = ("tube", "tube-active-box", "nominal", "warm certificate cache", "empty certificate cache")
    limits = {t.name.replace("{case}", c): t.limit for t in file.values() for c in cases}
    t = bench.targets(pd.DataFrame({"section": [], "case": [], "path": []}))
    for _, row in t.iterrows():  # each row's target is the file's limit for its name
        assert row.case in limits and row.target == limits[row.case], row.case


def _commands_rows(cpu_s: dict[str, float]) -> pd.DataFrame:
    paths = {"workbench --version": "python -m workbench --version",
             "the README's core example's imports": "python -c import",
             "workbench diagnose": "python -m workbench diagnose",
             "workbench certificates, empty certificate cache": "python -m workbench certificates"}
    return pd.DataFrame([{"section": "commands", "case": c, "path": paths[c], "median_ms": 9e9,
                          "cpu_ms": v * 1e3, "exit_code": 0} for c, v in cpu_s.items()])


def test_the_cpu_targets_read_the_cpu_column_not_the_wall_column(tmp_path):
    df = _commands_rows({"workbench --version": 0.3, "the README's core example's imports": 2.0,
                         "workbench diagnose": 1.0, "workbench certificates, empty certificate cache": 4.0})
    t = bench.targets(df).set_index("case")
    assert t.loc["workbench --version (fresh process), CPU", "value"] == pytest.approx(0.3)
    assert t.loc["workbench --version (fresh process), CPU", "met"]
    core = t.loc["the README's core example's imports (fresh process), CPU"]
    assert not core.met and core.factor == pytest.approx(2.0 / 1.5) and "missed by 1.33x" in core.note
    # a limit is data: the same rows against a file with a looser limit are met
    text = bench.TARGETS_FILE.read_text(encoding="utf-8")
    looser = tmp_path / "targets.toml"
    looser.write_text(text.replace('[import-core]\nname = "the README\'s core example\'s imports '
                                   '(fresh process), CPU"\nlimit = 1.5',
                                   '[import-core]\nname = "the README\'s core example\'s imports '
                                   '(fresh process), CPU"\nlimit = 2.5'), encoding="utf-8")
    t2 = bench.targets(df, path=looser).set_index("case")
    assert t2.loc["the README's core example's imports (fresh process), CPU", "met"]
    assert t2.loc["the README's core example's imports (fresh process), CPU", "target"] == 2.5


def test_a_bad_targets_file_names_the_table_and_the_field(tmp_path):
    bad = tmp_path / "t.toml"
    bad.write_text('[step-median]\nname = "x"\nlimit = 0.5\nunit = "ms"\nclok = "wall"\n', encoding="utf-8")
    with pytest.raises(ValueError, match=r"targets \[step-median\]: unknown field\(s\) \['clok'\]"):
        bench.load_targets(bad)
    bad.write_text('[step-median]\nname = "x"\nlimit = -1\nunit = "ms"\n', encoding="utf-8")
    with pytest.raises(ValueError, match=r"\[step-median\]: limit must be a finite number > 0"):
        bench.load_targets(bad)
    bad.write_text('[step-median]\nname = "x"\nlimit = 1\nunit = "ms"\n', encoding="utf-8")
    with pytest.raises(ValueError, match="lacks the target"):
        bench.targets(pd.DataFrame({"section": [], "case": [], "path": []}), path=bad)
    with pytest.raises(ValueError, match="does not exist"):
        bench.load_targets(tmp_path / "absent.toml")


class _FakePath:
    name = "fake"

    def __init__(self, data):
        self.calls = 0

    def solve(self, x):
        self.calls += 1
        return np.zeros(1), True


def test_a_replay_row_has_both_clocks_and_the_active_step_statistics():
    X = np.zeros((7, 2))
    active = np.array([True, True, False, False, False, True, False])
    seq = QPSequence("c", None, {}, X, "note", active)
    row = replay(seq, _FakePath, None, repeats=2)
    assert row["n"] == 7 and row["repeats"] == 2 and row["active_steps"] == 3 and row["failed"] == 0
    for col in ("median_ms", "p90_ms", "max_ms", "cpu_ms", "median_active_ms", "setup_ms"):
        assert np.isfinite(row[col]) and row[col] >= 0, col


def test_quick_and_full_replay_the_same_closed_loop_steps():
    quick, full = bench.BenchConfig(quick=True), bench.BenchConfig()
    assert quick.steps == full.steps is None  # the scenario's steps in both
    assert quick.repeats == full.repeats == 3 and full.replay_budget_s is None
    assert quick.replay_budget_s > 0


def test_a_replay_stops_repeating_once_its_budget_is_spent():
    seq = QPSequence("c", None, {}, np.zeros((3, 2)), "note", None)
    assert replay(seq, _FakePath, None, repeats=3, budget_s=None)["repeats"] == 3
    assert replay(seq, _FakePath, None, repeats=3, budget_s=0.0)["repeats"] == 1


def test_a_tiny_run_records_the_machine_the_baseline_and_x_baseline(monkeypatch, tmp_path):
    row = pd.DataFrame([{"section": "loop", "case": "c", "path": "p", "median_ms": 2.0, "cpu_ms": 1.5}])
    monkeypatch.setattr(bench, "bench_loop", lambda *a, **k: row)
    assert bench.run_benchmarks(True, tmp_path, "csv", progress=False, sections=("loop",)) == 0
    df = pd.read_csv(tmp_path / "bench.csv")
    m = df[df.section == "machine"].set_index("case")
    for key in ("cpu model", "blas", "cores", "OPENBLAS_NUM_THREADS", "load average at start",
                "load average at end", "baseline at start", "baseline at end"):
        assert key in m.index, key
    assert m.loc["cpu model", "note"] == machine.cpu_model()
    base = 0.5 * (m.loc["baseline at start", "cpu_ms"] + m.loc["baseline at end", "cpu_ms"])
    loop = df[df.section == "loop"].iloc[0]
    assert loop.x_baseline == pytest.approx(1.5 / base)
    md = (tmp_path / "bench.md").read_text(encoding="utf-8")
    head = md.split("## ")[0]
    assert machine.cpu_model() in head and "BLAS" in head and "at the start" in head and "at the end" in head
    assert "## Machine and baseline" in md and "## Performance targets" in md


def test_a_fresh_process_row_carries_exit_code_wall_and_cpu():
    got = machine.run_fresh(["-c", "import sys; print('last line'); sys.exit(3)"], machine.fresh_env(), 60)
    assert got["exit_code"] == 3 and got["tail"] == "last line"
    assert got["wall_s"] >= 0 and got["cpu_s"] >= 0
    row = fresh._row("commands", "c", "p", got)
    assert row["note"] == "exit 3: last line" and row["cpu_ms"] == got["cpu_s"] * 1e3


def test_the_core_imports_row_runs_the_readme_core_example_imports():
    from pathlib import Path
    readme = (Path(bench.COMMITTED).parents[1] / "README.md").read_text(encoding="utf-8")
    block = readme.split("```python", 1)[1].split("```", 1)[0]
    imports = [ln.strip() for ln in block.splitlines() if ln.startswith("from workbench")]
    assert imports and fresh.CORE_IMPORTS == "; ".join(imports)


def test_an_installed_package_refuses_to_update_the_committed_results_and_still_has_its_targets(monkeypatch):
    """Outside a checkout there is no benchmarks/results/ to refresh (it would land in
    site-packages) and no test suite to time; the targets are package data, so they are there."""
    monkeypatch.setattr(bench, "IN_CHECKOUT", False)
    with pytest.raises(ValueError, match=r"--update-committed: .*installed package"):
        bench.resolve_out(None, True)
    assert bench.resolve_out(None, False) == bench.DEFAULT_OUT
    monkeypatch.setattr(fresh, "IN_CHECKOUT", False)
    rows = fresh.bench_tests(None, SimpleNamespace(full=True))
    assert rows["note"].str.contains("installed package").all() and "value" not in rows
    assert bench.TARGETS_FILE.parent == Path(bench.__file__).parent  # shipped with the package
    assert {"reproduce-cpu-empty", "certificates-cpu-empty", "import-version"} <= set(bench.load_targets())
