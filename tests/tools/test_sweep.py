"""Sweep runner: expansion, keys, determinism, restart after a kill, executors, error rows."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import workbench
from workbench.paper.scenario import Scenario
from workbench.sweep import (
    Config, SweepSpec, finished_keys, load_table, metric_columns, run_config, run_sweep,
)

TESTS = Path(__file__).resolve().parents[1]  # tests/, its shared helpers
ROOT = TESTS.parent

SPEC = {
    "name": "scalar",
    "job": "sweep_jobs:scalar_loop",
    "seeds": [0, 1, 2],
    "scenario": {"Ts": 1.0},
    "grid": {"sim_steps": [20, 60]},
    "options": {"wbar": 0.5},
    "option_grid": {"a": [0.0, 0.5, -0.9]},
}


def _comparable(df: pd.DataFrame) -> pd.DataFrame:
    return df.drop(columns=["git_commit"]).reset_index(drop=True)


def test_expansion_is_the_cartesian_product_in_a_fixed_order():
    spec = SweepSpec.from_dict(SPEC)
    cfgs = spec.configurations()
    assert len(cfgs) == 2 * 3 * 3
    assert [(c.scenario["sim_steps"], c.options["a"], c.seed) for c in cfgs[:4]] == [
        (20, 0.0, 0), (20, 0.0, 1), (20, 0.0, 2), (20, 0.5, 0)]
    assert len({c.key for c in cfgs}) == len(cfgs)
    assert all(c.options["wbar"] == 0.5 and c.scenario["Ts"] == 1.0 for c in cfgs)


def test_key_hashes_the_full_resolved_configuration():
    base = Config(job="m:f", scenario={}, options={"a": 1}, seed=0)
    # overriding a field with its default is the same configuration
    assert Config(job="m:f", scenario={"N": 45}, options={"a": 1}, seed=0).key == base.key
    assert Config(job="m:f", scenario={}, options={"a": 1}, seed=0, label="x").key == base.key
    # list vs tuple spelling of a vector field is the same configuration
    x0 = list(Scenario().x0)
    assert Config(job="m:f", scenario={"x0": x0}, options={"a": 1}, seed=0).key == base.key
    for other in (Config(job="m:f", scenario={"N": 44}, options={"a": 1}, seed=0),
                  Config(job="m:f", scenario={}, options={"a": 2}, seed=0),
                  Config(job="m:f", scenario={}, options={"a": 1}, seed=1),
                  Config(job="m:g", scenario={}, options={"a": 1}, seed=0)):
        assert other.key != base.key


@settings(max_examples=25, deadline=None)
@given(N=st.integers(1, 80), steps=st.integers(1, 300), seed=st.integers(0, 10**6))
def test_key_is_order_independent_and_seed_is_the_scenario_seed(N, steps, seed):
    a = Config(job="m:f", scenario={"N": N, "sim_steps": steps}, options={"p": 1, "q": "z"}, seed=seed)
    b = Config(job="m:f", scenario={"sim_steps": steps, "N": N}, options={"q": "z", "p": 1}, seed=seed)
    assert a.key == b.key
    assert a.resolved() == Scenario(N=N, sim_steps=steps, seed=seed)


def test_toml_and_dict_describe_the_same_sweep(tmp_path):
    text = """
name = "scalar"
job = "sweep_jobs:scalar_loop"
seeds = {start = 0, count = 3}
[scenario]
Ts = 1.0
[grid]
sim_steps = [20, 60]
[options]
wbar = 0.5
[option_grid]
a = [0.0, 0.5, -0.9]
"""
    (tmp_path / "s.toml").write_text(text)
    from_toml = SweepSpec.from_toml(tmp_path / "s.toml").configurations()
    assert [c.key for c in from_toml] == [c.key for c in SweepSpec.from_dict(SPEC).configurations()]


@pytest.mark.parametrize("bad, match", [
    ({"grid": {"not_a_field": [1]}}, "not Scenario fields"),
    ({"grid": {"seed": [1, 2]}}, "SweepSpec.seeds"),
    ({"grid": {"sim_steps": []}}, "empty"),
    ({"grid": {"sim_steps": 5}}, "list of values"),
    ({"job": "no_colon"}, "package.module:function"),
    ({"seeds": [0, 0]}, "distinct"),
    ({"seeds": [-1]}, "integers >= 0"),
    ({"name": "../up"}, "file-name-safe"),
    ({"grid": {"N": [0]}}, "Scenario.N"),
    ({"options": {"a": 1}}, "also fixed"),
])
def test_bad_specs_raise_a_clear_value_error(bad, match):
    with pytest.raises(ValueError, match=match):
        SweepSpec.from_dict({**SPEC, **bad}).configurations()


def test_unimportable_job_and_bad_workers_fail_before_any_work(tmp_path):
    with pytest.raises(ValueError, match="cannot import"):
        run_sweep({**SPEC, "job": "nowhere_module:f"}, tmp_path, progress=False, allow_import=True)
    with pytest.raises(ValueError, match="workers"):
        run_sweep(SPEC, tmp_path, workers=0, progress=False, allow_import=True)
    assert not finished_keys(tmp_path, "scalar")


def test_rows_carry_configuration_version_and_respect_the_rpi_bound(tmp_path):
    res = run_sweep(SPEC, tmp_path, progress=False, allow_import=True)
    df = res.table
    assert res.ran == 18 and res.skipped == 0 and res.errors == 0
    assert len(df) == 18 and df["key"].is_unique
    assert (df["code_version"] == workbench.__version__).all()
    assert (df["scenario.sim_steps"] == df["steps"]).all()
    assert (df["scenario.Ts"] == 1.0).all() and (df["option.wbar"] == 0.5).all()
    # the full scenario is present, vectors as JSON
    assert json.loads(df["scenario.x0"].iloc[0]) == list(Scenario().x0)
    assert {"peak", "bound", "final", "steps", "contracting"} <= set(metric_columns(df))
    # mathematics of the job survives the round trip: reachable set within w̄/(1−|a|)
    assert (df["peak"] <= df["bound"] + 1e-12).all()
    assert np.allclose(df.loc[df["option.a"] == 0.0, "peak"] <= 0.5, True)
    # the consolidated table on disk is the returned one
    pd.testing.assert_frame_equal(load_table(tmp_path, "scalar"), df)
    assert (tmp_path / "scalar" / "table.csv").exists()


def test_same_seeds_give_identical_rows_serial_processes_and_rerun(tmp_path):
    a = run_sweep(SPEC, tmp_path / "a", progress=False, allow_import=True).table
    b = run_sweep(SPEC, tmp_path / "b", workers=2, progress=False, allow_import=True).table
    pd.testing.assert_frame_equal(_comparable(a), _comparable(b))
    again = run_sweep(SPEC, tmp_path / "a", progress=False, allow_import=True)
    assert again.ran == 0 and again.skipped == 18
    pd.testing.assert_frame_equal(again.table, a)


def test_a_failing_job_becomes_an_error_row_and_the_sweep_finishes(tmp_path):
    spec = {**SPEC, "points": [{"label": "ok"}, {"label": "bad", "options": {"fail": True}}]}
    res = run_sweep(spec, tmp_path, progress=False, allow_import=True)
    df = res.table
    assert len(df) == 36 and res.errors == 18
    bad = df[df["label"] == "bad"]
    assert (bad["status"] == "error").all()
    assert bad["error"].str.startswith("ValueError: requested failure").all()
    assert (df.loc[df["label"] == "ok", "status"] == "ok").all()
    # errors are deterministic, so a restart keeps them unless asked to retry
    assert run_sweep(spec, tmp_path, progress=False, allow_import=True).ran == 0
    assert run_sweep(spec, tmp_path, progress=False, retry_errors=True, allow_import=True).ran == 18


@pytest.mark.parametrize("job, match", [("sweep_jobs:not_a_dict", "expected a dict"),
                                        ("sweep_jobs:array_metric", "must return scalars")])
def test_malformed_job_output_is_recorded_not_raised(job, match):
    row = run_config(Config(job=job, scenario={}, options={}, seed=0))
    assert row["status"] == "error" and match in row["error"]


@pytest.mark.slow
def test_killed_sweep_restarts_and_completes_with_one_row_per_configuration(tmp_path):
    log = tmp_path / "calls.log"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(TESTS), str(ROOT)]),
           "SWEEP_TEST_LOG": str(log), "SWEEP_TEST_CRASH_SEED": "2"}
    code = ("import sys; from workbench.sweep import run_sweep; "
            f"run_sweep({SPEC!r}, sys.argv[1], progress=False, allow_import=True)")
    proc = subprocess.run([sys.executable, "-c", code, str(tmp_path)], env=env, cwd=ROOT,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 9, proc.stderr  # died abruptly inside the third job
    assert len(finished_keys(tmp_path, "scalar")) == 2
    # a write torn by the kill leaves only a temporary file, which the restart ignores
    (tmp_path / "scalar" / "parts" / ".deadbeef.123.tmp").write_text('{"key": "deadb')
    os.environ["SWEEP_TEST_LOG"] = str(log)
    try:
        res = run_sweep(SPEC, tmp_path, progress=False, allow_import=True)
    finally:
        del os.environ["SWEEP_TEST_LOG"]
    assert res.skipped == 2 and res.ran == 16
    df = res.table
    cfgs = SweepSpec.from_dict(SPEC).configurations()
    assert list(df["key"]) == [c.key for c in cfgs]  # exactly one row per configuration, in order
    assert (df["status"] == "ok").all()
    calls = log.read_text().splitlines()
    # each configuration ran once, except the one killed mid-job, which ran again
    assert len(calls) == 18 + 1 and calls.count(calls[2]) == 2
    fresh = run_sweep(SPEC, tmp_path / "fresh", progress=False, allow_import=True).table
    pd.testing.assert_frame_equal(_comparable(df), _comparable(fresh))


@pytest.mark.slow
def test_dask_local_cluster_gives_the_same_table_as_the_local_executor(tmp_path):
    distributed = pytest.importorskip("distributed")
    local = run_sweep(SPEC, tmp_path / "local", progress=False, allow_import=True).table
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False,
                                  dashboard_address=None) as cluster:
        remote = run_sweep(SPEC, tmp_path / "dask", scheduler=cluster.scheduler_address,
                           progress=False, allow_import=True).table
    pd.testing.assert_frame_equal(_comparable(local), _comparable(remote))


def test_an_unreachable_scheduler_is_a_clear_error(tmp_path):
    pytest.importorskip("distributed")
    with pytest.raises(ValueError, match="cannot connect"):
        run_sweep(SPEC, tmp_path, scheduler="not-an-address://x", progress=False, allow_import=True)


def test_dask_cpu_bound_environment_means_the_same_settings():
    """The ``dask worker`` environment variables set exactly DASK_CPU_BOUND."""
    pytest.importorskip("distributed")  # registers the distributed.* defaults
    dask_config = pytest.importorskip("dask.config")
    from workbench.sweep import DASK_CPU_BOUND, DASK_CPU_BOUND_ENV

    with dask_config.set(dask_config.collect_env(DASK_CPU_BOUND_ENV)):
        assert {key: dask_config.get(key) for key in DASK_CPU_BOUND} == DASK_CPU_BOUND
    defaults = {key: dask_config.get(key) for key in DASK_CPU_BOUND}
    assert defaults != DASK_CPU_BOUND  # the settings change something
