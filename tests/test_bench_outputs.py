"""workbench bench: where it writes, and the rows of optional modules (no timing asserted)."""

import pandas as pd
import pytest

from workbench import bench


def test_default_output_is_not_the_committed_directory():
    assert bench.resolve_out(None, False) == bench.DEFAULT_OUT
    assert bench.resolve_out(None, True) == bench.COMMITTED
    with pytest.raises(ValueError, match="update-committed"):
        bench.resolve_out(bench.COMMITTED, False)
    with pytest.raises(ValueError, match="update-committed"):
        bench.resolve_out("elsewhere", True)


def test_absent_optional_modules_are_reported_not_measured(monkeypatch):
    monkeypatch.setattr(bench, "HOOKS", (("workbench.no_such_module", "bench_x", "x", 1.0, "s"),))
    monkeypatch.setattr(bench, "HOOK_STUDIES", (("no-such-study", 60.0),))
    df = bench.bench_hooks(None, bench.BenchConfig(quick=True))
    assert list(df.note) == ["not measured: module not present", "not measured: study not present"]
    t = bench.targets(df)
    rows = t[t.case.isin(["x", "no-such-study study --quick"])]
    assert len(rows) == 2 and not rows.met.any()
    assert rows.note.str.startswith("not measured").all()


def test_every_issue_15_target_is_a_row_even_when_nothing_was_measured():
    t = bench.targets(pd.DataFrame({"section": [], "case": [], "path": []}))
    names = " | ".join(t.case)
    for part in ("LMI min-volume RPI ellipsoid, incl. exact verification", "workbench reproduce",
                 "1000-run Monte Carlo, 2 local workers", "Dask LocalCluster",
                 "exact RPI check per certificate", "test suite, fast tier"):
        assert part in names
    assert set(t.columns) >= {"case", "value", "target", "unit", "met"}
