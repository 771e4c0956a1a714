"""Issue 13: every bad input a one-line error, every failure recorded, nothing lost.

The table ``CLI_CASES`` drives the command line in-process (``workbench.cli.main``): each case
asserts the exit code, the absence of a traceback, that the message names the culprit (field,
file or path) and that the answer comes within its time limit. ``LIB_CASES`` does the same for
the library (a ``ValueError`` naming the culprit). The fault tests below (corrupt parts, disk
full, concurrent writers, SIGKILL of the parent, Ctrl-C) check that every finished row is kept,
none is duplicated and a rerun completes the work.
"""

from __future__ import annotations

import errno
import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from bad_paths import a_file, readonly_itself, readonly_parent  # tests/bad_paths.py
from cli_errors import assert_refused  # tests/cli_errors.py
from light_reproduce import light_reproduce  # tests/light_reproduce.py

from workbench.cli import main

TESTS = Path(__file__).resolve().parents[1]  # tests/, its shared helpers
ROOT = TESTS.parent
X0_OUT = "x0=[-250, 40.3, -10.5, 0.01, 0.02, 0.04, 0.03, -0.06, 0.01, 0.005, 0.003, 0.002]"
XREF_OUT = "x_ref=[0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 5]"


def _sweep(tmp: Path, text: str, name: str = "s.toml") -> str:
    path = tmp / name
    path.write_text(text)
    return str(path)


def _write(tmp: Path, name: str, data: bytes) -> str:
    path = tmp / name
    path.write_bytes(data)
    return str(path)


SCALAR = 'job = "sweep_jobs:scalar_loop"\nseeds = [0, 1]\n[options]\na = 0.5\n'

# (id, argv builder (tmp_path -> argv), exit code, needles every one of which the message
#  contains, time limit in seconds, one line only)
CLI_CASES = [
    # --- wrong results accepted silently ---
    ("x0-outside-box", lambda t: ["reproduce", "--set", X0_OUT, "--out", str(t / "o")], 2,
     ["Scenario.x0", "state box", "allow_outside_state_box"], 1.0, True),
    ("x_ref-outside-box", lambda t: ["reproduce", "--set", XREF_OUT, "--out", str(t / "o")], 2,
     ["Scenario.x_ref", "state box"], 1.0, True),
    ("bench-all-three", lambda t: ["bench", "--quick", "--set", "foo=1", "--set", "N=abc",
                                   "--scenario", "no-such-file.toml", "--out", str(t / "b")], 2,
     ["no-such-file.toml"], 1.0, True),
    ("bench-unknown-field", lambda t: ["bench", "--quick", "--set", "foo=1", "--out", str(t / "b")],
     2, ["foo"], 1.0, True),
    ("bench-bad-number", lambda t: ["bench", "--quick", "--set", "N=abc", "--out", str(t / "b")],
     2, ["Scenario.N", "abc"], 1.0, True),
    ("N-bool", lambda t: ["diagnose", "--set", "N=true"], 2, ["Scenario.N", "boolean"], 1.0, True),
    ("mass-bool", lambda t: ["diagnose", "--set", "mass=true"], 2, ["Scenario.mass", "boolean"],
     1.0, True),
    ("x0-2x6", lambda t: ["diagnose", "--set", "x0=[[-50, 40.3, -10.5, 0, 0, 0], [0, 0, 0, 0, 0, 0]]"],
     2, ["Scenario.x0", "(2, 6)"], 1.0, True),
    ("delay-constant-above-max", lambda t: ["diagnose", "--set", "delay_constant=9"], 2,
     ["Scenario.delay_constant", "delay_max"], 1.0, True),
    ("sweep-all-rows-error-job", lambda t: ["study", _sweep(t, 'name = "cwd"\njob = "os:getcwd"\n'),
                                            "--allow-import", "--out", str(t / "r")], 1,
     ["1 of 1 rows ended in an error", "os:getcwd"], 10.0, False),
    ("sweep-all-rows-error-controller", lambda t: ["study", _sweep(
        t, 'name = "warp"\njob = "workbench.studies.delay_bound:job"\nseeds = [0, 1]\n'
           '[scenario]\nsim_steps = 3\n[options]\ncontroller = "warp-drive"\n'),
        "--out", str(t / "r")], 1, ["2 of 2 rows ended in an error", "warp-drive"], 20.0, False),
    # --- output lost: the location is checked before computing ---
    ("out-is-a-file", lambda t: ["reproduce", "--out", a_file(t)], 2, ["afile", "not a directory"],
     1.0, True),
    ("out-under-a-file", lambda t: ["reproduce", "--out", a_file(t) + "/sub/dir"], 2,
     ["afile", "is a file"], 1.0, True),
    ("out-read-only-parent", lambda t: ["reproduce", "--out", readonly_parent(t)], 2,
     ["ro", "cannot write"], 1.0, True),
    ("out-read-only", lambda t: ["reproduce", "--out", readonly_itself(t)], 2,
     ["ro2", "read-only"], 1.0, True),
    ("out-system-dir", lambda t: ["reproduce", "--out", "/proc/workbench-out"], 2,
     ["/proc/workbench-out", "cannot write"], 1.0, True),
    ("out-name-300", lambda t: ["reproduce", "--out", str(t / ("n" * 300))], 2,
     ["--out", "300 bytes", "255"], 1.0, True),
    ("study-out-is-a-file", lambda t: ["study", "delay-bound", "--quick", "--out", a_file(t)], 2,
     ["afile"], 2.0, True),
    ("bench-out-is-a-file", lambda t: ["bench", "--quick", "--out", a_file(t)], 2, ["afile"], 1.0,
     True),
    # --- crashes and hangs: sizes refused in under a second ---
    ("N-huge", lambda t: ["reproduce", "--set", "N=100000", "--out", str(t / "o")], 2,
     ["Scenario.N", "size limit 1000", "WORKBENCH_NO_SIZE_LIMITS"], 1.0, True),
    ("substeps-huge", lambda t: ["diagnose", "--set", "substeps=1000000000"], 2,
     ["Scenario.substeps", "size limit", "WORKBENCH_NO_SIZE_LIMITS"], 1.0, True),
    ("gramian-huge", lambda t: ["diagnose", "--set", "gramian_horizon=1000000000"], 2,
     ["Scenario.gramian_horizon", "size limit"], 1.0, True),
    ("sim-steps-huge", lambda t: ["diagnose", "--set", "sim_steps=1000000000"], 2,
     ["Scenario.sim_steps", "size limit"], 1.0, True),
    ("inertia-table-set", lambda t: ["diagnose", "--set", "inertia={a=1}"], 2, ["Scenario.inertia"],
     1.0, True),
    ("inertia-table-toml", lambda t: ["diagnose", "--scenario", _write(t, "i.toml", b"[inertia]\na = 1\n")],
     2, ["Scenario.inertia"], 1.0, True),
    ("seeds-without-count", lambda t: ["study", _sweep(t, 'name = "s"\n' + SCALAR.replace(
        "seeds = [0, 1]", "seeds = {start = 0}")), "--allow-import", "--out", str(t / "r")], 2,
     ["SweepSpec.seeds.count"], 2.0, True),
    # --- unclear messages ---
    ("x0-ragged", lambda t: ["diagnose", "--set", "x0=[[1,2],[3]]"], 2, ["Scenario.x0", "ragged"],
     1.0, True),
    ("r_off-strings", lambda t: ["diagnose", "--set", 'r_off=["a","b","c"]'], 2,
     ["Scenario.r_off", "'a'"], 1.0, True),
    ("inertia-word", lambda t: ["diagnose", "--set", "inertia=abc"], 2, ["Scenario.inertia", "abc"],
     1.0, True),
    ("toml-binary", lambda t: ["diagnose", "--scenario", _write(t, "bin.toml", bytes(range(128, 256)))],
     2, ["bin.toml", "UTF-8"], 1.0, True),
    ("toml-utf16", lambda t: ["diagnose", "--scenario", _write(t, "u16.toml", "N = 30\n".encode("utf-16"))],
     2, ["u16.toml", "UTF-8"], 1.0, True),
    ("toml-malformed", lambda t: ["diagnose", "--scenario", _write(t, "bad.toml", b"N = = 3\n")], 2,
     ["bad.toml", "not valid TOML"], 1.0, True),
    ("sweep-toml-binary", lambda t: ["study", _write(t, "sw.toml", b"\xff\xfe\x00\xc6"), "--out",
                                     str(t / "r")], 2, ["sw.toml", "UTF-8"], 2.0, True),
    # --- security ---
    ("job-import-refused", lambda t: ["study", _sweep(t, 'name = "cwd"\njob = "os:getcwd"\n'),
                                      "--out", str(t / "r")], 2,
     ["os:getcwd", "--allow-import"], 2.0, True),
    ("job-test-import-refused", lambda t: ["study", _sweep(t, 'name = "s"\n' + SCALAR), "--out",
                                           str(t / "r")], 2, ["sweep_jobs:scalar_loop", "--allow-import"],
     2.0, True),
    ("sweep-name-escape", lambda t: ["study", _sweep(t, 'name = "../../escape"\n' + SCALAR),
                                     "--allow-import", "--out", str(t / "r")], 2,
     ["'../../escape'", "file-name-safe"], 2.0, True),
    # --- what already held and must keep holding ---
    ("scheduler-bad", lambda t: ["study", _sweep(t, 'name = "s"\n' + SCALAR), "--allow-import",
                                 "--scheduler", "not-an-address://x", "--out", str(t / "r")], 2,
     ["scheduler", "not-an-address://x"], 30.0, False),
    ("workers-zero", lambda t: ["study", "delay-bound", "--quick", "--workers", "0", "--out",
                                str(t / "r")], 2, ["--workers"], 2.0, True),
    ("workers-word", lambda t: ["study", "delay-bound", "--workers", "two"], 2, ["--workers", "two"],
     1.0, True),
    ("study-unknown", lambda t: ["study", "no-such-study", "--out", str(t / "r")], 2,
     ["no-such-study"], 1.0, True),
    ("sweep-file-missing", lambda t: ["study", str(t / "missing.toml"), "--out", str(t / "r")], 2,
     ["missing.toml"], 1.0, True),
    ("sweep-bad-job-form", lambda t: ["study", _sweep(t, 'name = "s"\njob = "no_colon"\n'),
                                      "--out", str(t / "r")], 2, ["no_colon", "module:function"], 2.0, True),
    ("sweep-with-set", lambda t: ["study", _sweep(t, 'name = "s"\n' + SCALAR), "--set", "N=30",
                                  "--out", str(t / "r")], 2, ["--scenario/--set"], 2.0, True),
    ("study-seed", lambda t: ["study", "delay-bound", "--quick", "--set", "seed=3", "--out",
                              str(t / "r")], 2, ["seed"], 2.0, True),
    ("set-no-equals", lambda t: ["diagnose", "--set", "N"], 2, ["KEY=VALUE"], 1.0, True),
    ("set-unknown-field", lambda t: ["diagnose", "--set", "horizon=3"], 2, ["horizon"], 1.0, True),
    ("scenario-missing", lambda t: ["diagnose", "--scenario", str(t / "none.toml")], 2,
     ["none.toml"], 1.0, True),
    ("Ts-negative", lambda t: ["diagnose", "--set", "Ts=-1"], 2, ["Scenario.Ts"], 1.0, True),
    ("euler-unknown", lambda t: ["diagnose", "--set", "euler=XYZ"], 2, ["Scenario.euler"], 1.0, True),
    ("box-inverted", lambda t: ["diagnose", "--set", "x_min=[1,1,1,1,1,1,1,1,1,1,1,1]"], 2,
     ["Scenario.x_min"], 1.0, True),
    ("override-not-bool", lambda t: ["diagnose", "--set", "allow_outside_state_box=1"], 2,
     ["Scenario.allow_outside_state_box"], 1.0, True),
    ("unknown-command-option", lambda t: ["diagnose", "--no-such-option"], 2,
     ["--no-such-option"], 1.0, True),
]


@pytest.mark.parametrize("case", CLI_CASES, ids=[c[0] for c in CLI_CASES])
def test_cli_bad_input_and_fault_table(case, tmp_path, capsys, monkeypatch):
    name, argv_of, code, needles, limit, one_line = case
    monkeypatch.chdir(tmp_path)  # nothing lands in the checkout, whatever a case writes
    monkeypatch.syspath_prepend(str(TESTS))
    assert_refused(name, argv_of(tmp_path), code, needles, limit, capsys, one_line)


def test_the_table_covers_at_least_forty_cases():
    assert len(CLI_CASES) + len(LIB_CASES) >= 40 and len({c[0] for c in CLI_CASES}) == len(CLI_CASES)


def _lib_cases():
    from workbench.outputs import check_out_dir
    from workbench.paper.scenario import Scenario
    from workbench.sets import Box
    from workbench.sweep import SweepSpec, run_sweep

    base = {"name": "s", "job": "sweep_jobs:scalar_loop", "options": {"a": 0.5}}
    return [
        ("box-empty", lambda t: Box.symmetric(np.zeros(0)), "Box.symmetric"),
        ("box-empty-lo-hi", lambda t: Box(lo=np.zeros(0), hi=np.zeros(0)), "Box"),
        ("scenario-N-bool", lambda t: Scenario(N=True), "Scenario.N"),
        ("scenario-seed-bool", lambda t: Scenario(seed=False), "Scenario.seed"),
        ("scenario-x0-numpy-2d", lambda t: Scenario(x0=np.zeros((2, 6))), "Scenario.x0"),
        ("scenario-inertia-dict", lambda t: Scenario(inertia={"a": 1}), "Scenario.inertia"),
        ("scenario-du-ragged", lambda t: Scenario(du_max=[[1, 2], [3]]), "Scenario.du_max"),
        ("scenario-x0-outside", lambda t: Scenario(x0=(300.0,) + (0.0,) * 11), "Scenario.x0"),
        ("scenario-from-dict-list", lambda t: Scenario.from_dict([1, 2]), "Scenario"),
        ("scenario-toml-utf16", lambda t: Scenario.from_toml(_write(t, "u.toml", "N = 3".encode("utf-16"))),
         "u.toml"),
        ("spec-seeds-no-count", lambda t: SweepSpec.from_dict({**base, "seeds": {"start": 0}}),
         "SweepSpec.seeds.count"),
        ("spec-seeds-bool-count", lambda t: SweepSpec.from_dict({**base, "seeds": {"count": True}}),
         "SweepSpec.seeds.count"),
        ("spec-seeds-string", lambda t: SweepSpec.from_dict({**base, "seeds": "0"}), "SweepSpec.seeds"),
        ("spec-name-escape", lambda t: SweepSpec.from_dict({**base, "name": "../../escape"}),
         "file-name-safe"),
        ("spec-grid-not-table", lambda t: SweepSpec.from_dict({**base, "grid": [1]}), "SweepSpec.grid"),
        ("spec-points-not-tables", lambda t: SweepSpec.from_dict({**base, "points": [1]}),
         "SweepSpec.points"),
        ("run-sweep-import-refused", lambda t: run_sweep({**base, "job": "os:getcwd"}, t, progress=False),
         "allow_import"),
        ("out-dir-file", lambda t: check_out_dir(a_file(t)), "afile"),
    ]


LIB_CASES = [c[0] for c in _lib_cases()]


@pytest.mark.parametrize("index", range(len(LIB_CASES)), ids=LIB_CASES)
def test_library_bad_input_table(index, tmp_path):
    name, call, needle = _lib_cases()[index]
    with pytest.raises(ValueError) as info:
        call(tmp_path)
    assert needle in str(info.value), (name, str(info.value))
    assert "\n" not in str(info.value)


def test_x0_outside_the_box_with_the_override_is_accepted_and_recorded(capsys):
    assert main(["scenario", "--set", X0_OUT, "--set", "allow_outside_state_box=true"]) == 0
    out, err = capsys.readouterr()
    assert "allow_outside_state_box = true" in out and "allow_outside_state_box" in err
    from workbench.paper.scenario import Scenario
    from workbench.sweep import Config

    # the override field does not change the key of existing (default) configurations
    assert Config(job="m:f", scenario={"allow_outside_state_box": False}, options={}, seed=0).key \
        == Config(job="m:f", scenario={}, options={}, seed=0).key
    assert Scenario(x0=(-250.0,) + (0.0,) * 11, allow_outside_state_box=True).x0[0] == -250.0


def test_size_limits_can_be_lifted_explicitly(monkeypatch):
    from workbench.paper.scenario import Scenario

    monkeypatch.setenv("WORKBENCH_NO_SIZE_LIMITS", "1")
    assert Scenario(substeps=20_000).substeps == 20_000


# --------------------------------------------------------------------------- faults

SPEC = {"name": "scalar", "job": "sweep_jobs:scalar_loop", "seeds": [0, 1, 2],
        "grid": {"sim_steps": [20, 60]}, "option_grid": {"a": [0.0, 0.5, -0.9]}}


def _run(spec=SPEC, out=None, **kw):
    from workbench.sweep import run_sweep

    return run_sweep(spec, out, progress=False, allow_import=True, **kw)


def test_imported_job_is_recorded(tmp_path, capsys):
    res = _run(out=tmp_path)
    assert json.loads((res.path.parent / "spec.json").read_text())["imported_job"] == SPEC["job"]
    assert "imported job 'sweep_jobs:scalar_loop'" in capsys.readouterr().err


def test_corrupt_parts_are_named_set_aside_and_rerun(tmp_path, capsys):
    first = _run(out=tmp_path).table
    parts = tmp_path / "scalar" / "parts"
    empty, garbage = sorted(parts.glob("*.json"))[:2]
    empty.write_text("")
    garbage.write_text('{"key": "trunc')
    res = _run(out=tmp_path)
    err = capsys.readouterr().err
    assert empty.name in err and garbage.name in err and "set aside" in err
    assert res.ran == 2 and res.skipped == 16
    assert (parts / (empty.name + ".corrupt")).exists()
    assert res.table["key"].is_unique and len(res.table) == 18
    pd.testing.assert_frame_equal(res.table.drop(columns="git_commit"),
                                  first.drop(columns="git_commit"))


def test_disk_full_in_a_sweep_keeps_the_finished_rows_and_resume_completes(tmp_path, monkeypatch,
                                                                           capsys):
    import workbench.sweep as sweep

    real, calls = sweep._write_part, []

    def full_after_three(parts, row):
        if len(calls) >= 3:
            raise OSError(errno.ENOSPC, "No space left on device")
        calls.append(row["key"])
        real(parts, row)

    monkeypatch.setattr(sweep, "_write_part", full_after_three)
    path = tmp_path / "s.toml"
    path.write_text('name = "scalar"\njob = "sweep_jobs:scalar_loop"\nseeds = [0, 1, 2]\n'
                    '[grid]\nsim_steps = [20, 60]\n[option_grid]\na = [0.0, 0.5, -0.9]\n')
    monkeypatch.syspath_prepend(str(TESTS))
    assert main(["study", str(path), "--allow-import", "--out", str(tmp_path)]) == 1
    err = capsys.readouterr().err
    assert "Traceback" not in err and "No space left on device" in err
    assert "3 of 18 rows kept" in err and "rerun to resume" in err
    assert not list((tmp_path / "scalar" / "parts").glob(".*tmp"))  # nothing torn left behind
    monkeypatch.setattr(sweep, "_write_part", real)
    res = _run(out=tmp_path)
    assert res.skipped == 3 and res.ran == 15 and res.table["key"].is_unique and len(res.table) == 18


@pytest.mark.slow
def test_disk_full_in_reproduce_prints_everything_and_keeps_what_was_written(tmp_path, monkeypatch,
                                                                             capsys):
    """The write function fails for two tables and for the figures (disk full)."""
    import workbench.paper.reproduce as reproduce

    light_reproduce(monkeypatch)

    def no_space(*a, **k):
        raise OSError(errno.ENOSPC, "No space left on device", str(tmp_path / "fig1a.png"))

    monkeypatch.setattr(reproduce, "write_paper_figures", no_space)
    real = reproduce.write_csv  # the one table writer (workbench.precision)

    def full_for_metrics(df, path, *args, **kwargs):
        if "metrics" in Path(path).name or "claims" in Path(path).name:
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(df, path, *args, **kwargs)

    monkeypatch.setattr(reproduce, "write_csv", full_for_metrics)
    code = reproduce.reproduce(reproduce.Scenario(), tmp_path, ablate=False, progress=False)
    out, err = capsys.readouterr()
    assert code == 1
    assert "Traceback" not in err
    assert "# All metrics per case" in out and "# Table III" in out  # every table reached stdout
    assert "2 of" in err and "NOT written" in err and "No space left on device" in err
    assert "figures failed" in err
    assert not (tmp_path / "all_metrics_per_case.csv").exists()  # no empty file
    written = sorted(p.name for p in tmp_path.glob("*.csv"))
    assert "run.csv" in written and all((tmp_path / n).stat().st_size > 0 for n in written)


@pytest.mark.slow
def test_a_fast_path_that_disagrees_with_cvxpy_fails_the_run_and_says_where(tmp_path, monkeypatch,
                                                                           capsys):
    """The cross-check finds a sampled step 1e-3 off cvxpy + Clarabel: reproduce exits 1, the
    "fast path vs cvxpy" part is the failed one (the re-linearisation rows, whose own runs
    agree, are not), and the Run table names the deviation and the step."""
    import workbench.paper.reproduce as reproduce

    light_reproduce(monkeypatch)
    monkeypatch.setattr(reproduce, "write_paper_figures", lambda *a, **k: [])
    bad = {"max_rel_dev": 1e-3, "worst": "tube run, step 7 (optimal)", "steps": 4, "runs": 1,
           "failed_reference": 0}
    monkeypatch.setattr(reproduce, "crosscheck", lambda scenario, runs, per_run: dict(bad) if runs
                        else {})
    code = reproduce.reproduce(reproduce.Scenario(), tmp_path, progress=False)
    err = capsys.readouterr().err
    assert code == 1
    assert "fast path disagrees with cvxpy + Clarabel" in err and "step 7" in err
    run = pd.read_csv(tmp_path / "run.csv").set_index("item")["value"]
    assert run["failed parts"] == "fast path vs cvxpy"
    assert "1.0e-03" in run["fast path vs cvxpy"] and "step 7" in run["fast path vs cvxpy"]


@pytest.mark.slow
def test_reproduce_records_the_state_box_override(tmp_path, monkeypatch, capsys):
    import workbench.paper.reproduce as reproduce

    light_reproduce(monkeypatch)
    monkeypatch.setattr(reproduce, "write_paper_figures", lambda *a, **k: [])
    assert main(["reproduce", "--set", X0_OUT, "--set", "allow_outside_state_box=true",
                 "--out", str(tmp_path)]) == 0
    run = pd.read_csv(tmp_path / "run.csv")
    assert run.loc[run["item"] == "override", "value"].str.contains("allow_outside_state_box").all()
    assert (run["item"] == "override").sum() == 1
    assert "allow_outside_state_box" in capsys.readouterr().err


def test_concurrent_consolidation_of_one_directory_never_collides(tmp_path):
    from workbench.sweep import _consolidate

    rows = [{"key": f"k{i}", "sweep": "s", "label": "", "job": "m:f", "seed": i, "status": "ok",
             "error": "", "v": float(i)} for i in range(50)]
    errors: list[BaseException] = []

    def write():
        try:
            for _ in range(20):
                _consolidate(rows, tmp_path)
        except BaseException as exc:  # noqa: BLE001
            errors.append(exc)

    threads = [threading.Thread(target=write) for _ in range(2)]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    assert not errors, errors
    assert len(pd.read_parquet(tmp_path / "table.parquet")) == 50
    assert not list(tmp_path.glob(".*.tmp"))


def _env() -> dict:
    return {**os.environ, "PYTHONPATH": os.pathsep.join([str(TESTS), str(ROOT)]),
            "OPENBLAS_NUM_THREADS": "1"}


def _sleepy_sweep(tmp: Path, n: int, sleep: float, name: str = "sleepy") -> Path:
    path = tmp / f"{name}.toml"
    path.write_text(f'name = "{name}"\njob = "sweep_jobs:sleepy"\nseeds = {{start = 0, count = {n}}}\n'
                    f'[options]\nsleep = {sleep}\n')
    return path


def _cli(*args: str, **kw) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "workbench", *args], env=_env(), cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw)


@pytest.mark.slow
def test_two_runs_writing_the_same_out_at_once_both_succeed(tmp_path):
    spec = _sleepy_sweep(tmp_path, 6, 0.05)
    procs = [_cli("study", str(spec), "--allow-import", "--out", str(tmp_path / "r"))
             for _ in range(2)]
    for p in procs:
        out, err = p.communicate(timeout=120)
        assert p.returncode == 0, err
        assert "Traceback" not in err
    table = pd.read_parquet(tmp_path / "r" / "sleepy" / "table.parquet")
    assert len(table) == 6 and table["key"].is_unique and (table["status"] == "ok").all()


def _wait_for(cond, timeout: float) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(0.1)
    return False


def _children(pid: int) -> list[int]:
    kids = []
    for task in Path(f"/proc/{pid}/task").glob("*"):
        try:
            kids += [int(k) for k in (task / "children").read_text().split()]
        except OSError:
            pass
    return kids


def _alive(pid: int) -> bool:
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return False
    return "\nState:\tZ" not in status  # a zombie has exited


@pytest.mark.slow
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_workers_exit_when_the_parent_is_killed(tmp_path):
    spec = _sleepy_sweep(tmp_path, 8, 30.0)
    proc = _cli("study", str(spec), "--allow-import", "--workers", "2", "--out",
                str(tmp_path / "r"))
    try:
        assert _wait_for(lambda: len(_children(proc.pid)) >= 2, 60), proc.stderr
        kids = _children(proc.pid)
        proc.kill()
        proc.wait(timeout=10)
        assert _wait_for(lambda: not any(_alive(k) for k in kids), 5), \
            f"workers {[k for k in kids if _alive(k)]} outlived their parent"
    finally:
        proc.kill()
        for k in _children(proc.pid):
            os.kill(k, signal.SIGKILL)


@pytest.mark.slow
@pytest.mark.parametrize("workers", [1, 2])
def test_ctrl_c_is_one_line_exit_130_and_rerun_resumes(tmp_path, workers):
    spec = _sleepy_sweep(tmp_path, 5, 0.3)
    parts = tmp_path / "r" / "sleepy" / "parts"
    proc = _cli("study", str(spec), "--allow-import", "--workers", str(workers), "--out",
                str(tmp_path / "r"), start_new_session=True)
    try:
        assert _wait_for(lambda: parts.is_dir() and len(list(parts.glob("*.json"))) >= 1, 60)
        os.killpg(proc.pid, signal.SIGINT)  # as the terminal does: the whole process group
        out, err = proc.communicate(timeout=30)
    finally:
        proc.kill()
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "KeyboardInterrupt" not in err
    lines = [ln for ln in err.splitlines() if "interrupted" in ln]
    assert len(lines) == 1 and "rows kept" in lines[0] and "rerun to resume" in lines[0], err
    kept = int(lines[0].split("interrupted; ")[1].split(" of ")[0])
    assert kept == len(list(parts.glob("*.json"))) >= 1
    again = _cli("study", str(spec), "--allow-import", "--out", str(tmp_path / "r"))
    out, err = again.communicate(timeout=60)
    assert again.returncode == 0, err
    assert f"{5 - kept} run, {kept} already done" in err
    table = pd.read_parquet(tmp_path / "r" / "sleepy" / "table.parquet")
    assert len(table) == 5 and table["key"].is_unique
