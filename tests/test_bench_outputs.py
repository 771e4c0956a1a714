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


def test_a_failing_hook_is_a_row_and_its_target_is_missed(monkeypatch):
    def broken(scenario):
        raise RuntimeError("no such solver")

    monkeypatch.setattr(bench, "HOOKS", ((broken, "x", 1.0, "s"),))
    monkeypatch.setattr(bench, "HOOK_STUDIES", ())
    df = bench.bench_hooks(None, bench.BenchConfig(quick=True))
    assert list(df.note) == ["error: RuntimeError: no such solver"]
    t = bench.targets(df)
    rows = t[t.case == "x"]
    assert len(rows) == 1 and not rows.met.any()


def test_every_issue_15_target_is_a_row_even_when_nothing_was_measured():
    t = bench.targets(pd.DataFrame({"section": [], "case": [], "path": []}))
    names = " | ".join(t.case)
    for part in ("LMI min-volume RPI ellipsoid, incl. exact verification", "workbench reproduce",
                 "1000-run Monte Carlo, 2 local workers", "Dask LocalCluster",
                 "exact RPI check per certificate", "test suite, fast tier"):
        assert part in names
    assert set(t.columns) >= {"case", "value", "target", "unit", "met"}
