"""Issue 25, results integrity (items 5-10, 14, 17): faults that must never leave a result that
looks complete and is not.

Each row of ``FAST_CASES`` is one case in its own words, run in-process in well under a second:
a tampered committed file, the mode of written files, a sweep directory of another code
version, a stale table after a killed rerun, a sweep name with a trailing newline, the local
workers bound, the study jobs allowed from plain Python, a failing bench section, a full disk
in bench and in reproduce, a failing reproduce part as one line. ``KILLS`` runs
``workbench reproduce --set sim_steps=21`` over a complete earlier run (sim_steps=20) and
stops it by a signal as a named phase starts (``reproduce._phase``, replaced in the child
process only) or after the n-th figure file: the directory must hold the complete earlier
result or be marked incomplete (no manifest.json), never a mix that looks complete.
"""

from __future__ import annotations

import errno
import hashlib
import io
import json
import os
import shutil
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pandas as pd
import pytest
from light_reproduce import light_reproduce  # tests/light_reproduce.py

TESTS = Path(__file__).resolve().parents[1]  # tests/, its shared helpers
ROOT = TESTS.parent
SCALAR = {"name": "scalar", "job": "sweep_jobs:scalar_loop", "seeds": [0, 1],
          "options": {"a": 0.5}, "scenario": {"sim_steps": 5}}


@pytest.fixture(autouse=True)
def _importable_jobs(monkeypatch):
    monkeypatch.syspath_prepend(str(TESTS))


def _sweep(spec, out, **kw):
    from workbench.sweep import run_sweep

    return run_sweep(spec, out, progress=False, allow_import=True, **kw)


def _enospc_on(names: set[str]):
    """A writer that creates the file and then fails as a full disk does (what a plain write
    leaves: an empty file)."""
    def fail(path) -> None:
        Path(path).touch()
        raise OSError(errno.ENOSPC, "No space left on device")

    def matches(path) -> bool:
        name = Path(path).name
        return any(name == n or name.startswith(f".{n}.") for n in names)

    return fail, matches


# --------------------------------------------------------------------------- the cases

def case_tampered_committed_file(tmp):
    """A committed file whose bytes no longer match the committed manifest's SHA-256 is a
    difference, even when the run now has the same (tampered) bytes."""
    from workbench.paper.check import Tolerances, check_outputs

    for d in ("committed", "now"):
        (tmp / d).mkdir()
        (tmp / d / "t.csv").write_text("k,v\na,1\n")
        digest = hashlib.sha256(b"k,v\na,1\n").hexdigest()
        (tmp / d / "manifest.json").write_text(json.dumps({"files": {"t.csv": digest}}))
    (tmp / "committed" / "t.csv").write_text("k,v\na,2\n")  # edited after its run wrote it
    (tmp / "now" / "t.csv").write_text("k,v\na,2\n")
    res = check_outputs(tmp / "now", tmp / "committed", Tolerances(rtol=0, atol=0, image_rms=0))
    assert not res.ok and "t.csv" in set(res.differences["file"]), res.differences
    assert "manifest" in " ".join(res.differences.astype(str).to_numpy().ravel())


def case_results_get_the_mode_open_gives(tmp):
    """Under umask 022 a written table is 0644 like a figure (mkstemp alone gives 0600); under
    077 it is 0600."""
    from workbench.precision import write_csv

    for mask, mode in ((0o022, 0o644), (0o077, 0o600)):
        old = os.umask(mask)
        try:
            path = write_csv(pd.DataFrame({"a": [1.0]}), tmp / f"t{mask:o}.csv")
        finally:
            os.umask(old)
        assert path.stat().st_mode & 0o777 == mode, (oct(mask), oct(path.stat().st_mode))


def case_sweep_of_another_code_version_is_refused(tmp):
    """A rerun into a directory whose rows another code version computed is refused with one
    line naming the directory and the way out (a new --out, or delete it), not mixed."""
    _sweep(SCALAR, tmp)
    part = sorted((tmp / "scalar" / "parts").glob("*.json"))[0]
    row = json.loads(part.read_text())
    row["code_hash"] = "0" * 16  # as an older checkout wrote it
    part.write_text(json.dumps(row))
    with pytest.raises(ValueError) as info:
        _sweep({**SCALAR, "seeds": [0, 1, 2]}, tmp)
    msg = str(info.value)
    assert "\n" not in msg and str(tmp / "scalar") in msg and "--out" in msg and "delete" in msg


def case_killed_rerun_with_more_seeds_leaves_no_silent_stale_table(tmp, monkeypatch):
    """A rerun with more seeds is killed after one new row: spec.json and table.parquet no
    longer agree, and load_table says the table is stale, instead of returning the old rows."""
    import workbench.sweep as sweep

    _sweep(SCALAR, tmp)
    real, calls = sweep._write_part, []

    def killed_after_one(parts, row):
        if calls:
            raise KeyboardInterrupt
        calls.append(row)
        real(parts, row)

    monkeypatch.setattr(sweep, "_write_part", killed_after_one)
    with pytest.raises(KeyboardInterrupt):
        _sweep({**SCALAR, "seeds": [0, 1, 2, 3]}, tmp)
    monkeypatch.setattr(sweep, "_write_part", real)
    with pytest.raises(ValueError, match="stale or incomplete"):
        sweep.load_table(tmp, "scalar")
    assert len(_sweep({**SCALAR, "seeds": [0, 1, 2, 3]}, tmp).table) == 4  # the rerun completes
    assert len(sweep.load_table(tmp, "scalar")) == 4


def case_sweep_name_with_a_trailing_newline_is_refused(tmp):
    """'scalar\\n' passed a `$` check and made a directory whose name ends in a newline."""
    from workbench.sweep import SweepSpec

    for bad in ("scalar\n", "sca\nlar"):
        with pytest.raises(ValueError, match="file-name-safe"):
            SweepSpec.from_dict({**SCALAR, "name": bad})
    with pytest.raises(ValueError, match="module:function"):
        SweepSpec.from_dict({**SCALAR, "job": "sweep_jobs:scalar_loop\n"})


def case_local_workers_above_the_cpu_count_are_refused(tmp):
    """A local pool above the CPU count is refused at once, naming --workers, the count and
    the fix; nothing is started."""
    cpus = os.cpu_count() or 1
    t0 = time.perf_counter()
    with pytest.raises(ValueError) as info:
        _sweep(SCALAR, tmp, workers=cpus + 1)
    msg = str(info.value)
    assert "--workers" in msg and f"{cpus} CPUs" in msg and f"--workers {cpus} or fewer" in msg
    assert time.perf_counter() - t0 < 2 and not (tmp / "scalar").exists()


def case_a_pool_starts_at_most_one_process_per_task(tmp, monkeypatch):
    """Two workers for one configuration start no pool (and never more processes than tasks)."""
    import concurrent.futures as cf

    sizes = []
    real = cf.ProcessPoolExecutor

    class Recording(real):
        def __init__(self, max_workers=None, **kw):
            sizes.append(max_workers)
            super().__init__(max_workers=max_workers, **kw)

    monkeypatch.setattr(cf, "ProcessPoolExecutor", Recording)
    _sweep({**SCALAR, "seeds": [0]}, tmp, workers=min(2, os.cpu_count() or 1))
    assert all(n <= 1 for n in sizes), sizes


def case_cli_workers_a_million_is_one_line_exit_2(tmp, capsys, monkeypatch):
    """`workbench study monte-carlo --quick --workers 1000000`: one line, exit 2, in seconds."""
    from workbench.cli import main

    monkeypatch.chdir(tmp)
    t0 = time.perf_counter()
    code = main(["study", "monte-carlo", "--quick", "--workers", "1000000", "--out", str(tmp)])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "--workers 1000000" in err, err
    assert time.perf_counter() - t0 < 10


def case_study_jobs_are_allowed_from_plain_python(tmp):
    """Without importing workbench.studies (nor the CLI), run_sweep accepts every registered
    study job; the sweep layer's table matches the studies'."""
    code = textwrap.dedent("""
        import sys
        from workbench.sweep import registered_jobs
        assert "workbench.studies" not in sys.modules
        assert "workbench.studies.delay_bound:job" in registered_jobs(), registered_jobs()
        import workbench.studies as s
        assert {f"workbench.studies.{m}:job" for m in s.MODULES.values()} <= registered_jobs()
        from workbench.sweep import STUDY_JOBS
        assert {f"workbench.studies.{m}:job" for m in s.MODULES.values()} == set(STUDY_JOBS)
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=ROOT, timeout=60)
    assert out.returncode == 0, out.stderr


def _bench(monkeypatch, tmp, failing: str | None = None):
    import workbench.bench as bench

    row = lambda sec: pd.DataFrame([{"section": sec, "case": "c", "path": "p", "note": ""}])  # noqa: E731

    def broken(*a, **k):
        raise RuntimeError("solver exploded\nsecond line")

    monkeypatch.setattr(bench, "bench_certificates", broken if failing == "certificates"
                        else lambda *a, **k: row("certificates"))
    monkeypatch.setattr(bench, "bench_loop", lambda *a, **k: row("loop"))
    return bench


def case_a_failing_bench_section_exits_1_naming_it(tmp, monkeypatch, capsys):
    """A section that raises is not a note in an exit-0 run: exit 1, the section named on
    stderr, the other sections' rows kept in bench.csv."""
    bench = _bench(monkeypatch, tmp, failing="certificates")
    code = bench.run_benchmarks(True, tmp, "csv", progress=False, sections=("certificates", "loop"))
    err = capsys.readouterr().err
    assert code == 1 and "certificates" in err and "RuntimeError: solver exploded" in err, err
    assert "second line" not in err
    sections = set(pd.read_csv(tmp / "bench.csv")["section"])
    assert {"loop", "certificates"} <= sections


def case_bench_on_a_full_disk_names_the_path_and_what_was_kept(tmp, monkeypatch):
    """The second write of bench.csv fails (disk full): the message names the file and what
    was kept (bench.csv with the first section), and no temporary file is left."""
    from workbench.outputs import OutputError

    bench = _bench(monkeypatch, tmp)
    real, writes = Path.write_text, []

    def write_text(self, *a, **k):
        if self.name.startswith(".bench.csv.") and len(writes) >= 1:
            self.touch()
            raise OSError(errno.ENOSPC, "No space left on device")
        if self.name.startswith(".bench.csv."):
            writes.append(self)
        return real(self, *a, **k)

    monkeypatch.setattr(Path, "write_text", write_text)
    with pytest.raises(OSError) as info:
        bench.run_benchmarks(True, tmp, "csv", progress=False, sections=("certificates", "loop"))
    msg = str(info.value)
    assert isinstance(info.value, OutputError), msg
    assert str(tmp / "bench.csv") in msg and "No space left on device" in msg and "certificates" in msg
    assert not [p.name for p in tmp.iterdir() if p.name.startswith(".")], list(tmp.iterdir())
    assert set(pd.read_csv(tmp / "bench.csv")["section"]) == {"certificates"}


def case_reproduce_on_a_full_disk_lists_only_what_was_written(tmp, monkeypatch, capsys):
    """trajectories.parquet and timings.csv cannot be written (disk full): neither is left as
    an empty file, the Run table does not list trajectories.parquet and its "failed parts" says
    so, and the directory is marked incomplete (no manifest.json)."""
    reproduce, _ = light_reproduce(monkeypatch, artifacts=True)
    fail, matches = _enospc_on({"trajectories.parquet", "timings.csv"})
    real_parquet, real_csv = pd.DataFrame.to_parquet, pd.DataFrame.to_csv
    monkeypatch.setattr(pd.DataFrame, "to_parquet", lambda self, path, *a, **k: fail(path)
                        if matches(path) else real_parquet(self, path, *a, **k))
    monkeypatch.setattr(pd.DataFrame, "to_csv", lambda self, path=None, *a, **k: fail(path)
                        if path is not None and matches(path) else real_csv(self, path, *a, **k))
    code = reproduce.reproduce(reproduce.Scenario(), tmp, ablate=False, progress=False,
                               stream=io.StringIO())
    err = capsys.readouterr().err
    assert code == 1 and "Traceback" not in err
    assert "trajectories.parquet" in err and "No space left on device" in err
    assert not [p.name for p in tmp.iterdir() if p.stat().st_size == 0 or p.name.startswith(".")]
    run = pd.read_csv(tmp / "run.csv").set_index("item")["value"]
    assert "trajectories.parquet" not in run["artifacts"] and "manifest.json" not in run["artifacts"]
    assert "trajectories.parquet" in run["failed parts"], run["failed parts"]
    assert not (tmp / "manifest.json").exists() and (tmp / reproduce.INCOMPLETE).exists()


def case_failing_reproduce_parts_are_one_line_each(tmp, monkeypatch, capsys):
    """Three failing parts give three lines (part, exception type, first line of the message)
    and no traceback, unless WORKBENCH_DEBUG=1 asks for it."""
    reproduce, _ = light_reproduce(monkeypatch, artifacts=True)

    def bad(kind):
        def fn(*a, **k):
            raise kind("Scenario.r_off: the first line\nand a second one")
        return fn

    monkeypatch.setattr(reproduce, "diagnostics_table", bad(ValueError))
    monkeypatch.setattr(reproduce, "t1", bad(RuntimeError))
    monkeypatch.setattr(reproduce, "ablation", bad(ZeroDivisionError))
    code = reproduce.reproduce(reproduce.Scenario(), tmp, progress=False, stream=io.StringIO())
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if " failed: " in ln]
    assert code == 1 and "Traceback" not in err and "second one" not in err, err
    assert len(lines) == 3, err
    for part, kind in (("diagnostics", "ValueError"), ("certificates", "RuntimeError"),
                       ("ablation", "ZeroDivisionError")):
        assert any(f"{part} failed: {kind}: Scenario.r_off: the first line" in ln for ln in lines)
    monkeypatch.setenv("WORKBENCH_DEBUG", "1")
    reproduce.reproduce(reproduce.Scenario(), tmp, progress=False, stream=io.StringIO())
    assert capsys.readouterr().err.count("Traceback") == 3


FAST_CASES = [
    case_tampered_committed_file,
    case_results_get_the_mode_open_gives,
    case_sweep_of_another_code_version_is_refused,
    case_killed_rerun_with_more_seeds_leaves_no_silent_stale_table,
    case_sweep_name_with_a_trailing_newline_is_refused,
    case_local_workers_above_the_cpu_count_are_refused,
    case_a_pool_starts_at_most_one_process_per_task,
    case_cli_workers_a_million_is_one_line_exit_2,
    case_study_jobs_are_allowed_from_plain_python,
    case_a_failing_bench_section_exits_1_naming_it,
    case_bench_on_a_full_disk_names_the_path_and_what_was_kept,
    case_reproduce_on_a_full_disk_lists_only_what_was_written,
    case_failing_reproduce_parts_are_one_line_each,
]


@pytest.mark.parametrize("case", FAST_CASES, ids=[c.__name__[5:] for c in FAST_CASES])
def test_fault_table(case, tmp_path, request):
    wanted = case.__code__.co_varnames[:case.__code__.co_argcount]
    case(tmp_path, *(request.getfixturevalue(n) for n in wanted[1:]))


# --------------------------------------------------------------------------- kills

#: The child: ``workbench reproduce ARGS`` with a signal sent to itself as a named phase starts
#: (``reproduce._phase``), or after the n-th figure file ("figure:n", figures drawn in this
#: process). "light": the computing parts are replaced by small tables that depend on the
#: scenario and four small figures under the real figures' names (the writing logic is the real one, and it takes a second).
#: Only this process is patched.
KILLER = textwrap.dedent("""
    import os, signal, sys, time
    import matplotlib.pyplot as plt
    import pandas as pd
    import workbench.paper.figures as figures
    import workbench.paper.reproduce as reproduce
    mode, phase, sig = sys.argv[1], sys.argv[2], getattr(signal, sys.argv[3])

    def stop():
        os.kill(os.getpid(), sig)
        time.sleep(60)  # the signal arrives here

    if mode == "light":
        from workbench.paper.simulate import SimOptions

        class Run:
            metrics = {"failed_solves": 0}
            options = SimOptions()

        # tables that differ between the two runs (sim_steps=20 / 21 in the arguments)
        table = lambda *a, **k: pd.DataFrame({"metric": ["set"], "value": [" ".join(sys.argv[4:])]})
        for name in ("diagnostics_table", "t1", "table3", "text_claims", "ablation",
                     "relinearization_table"):
            setattr(reproduce, name, table)
        reproduce.select_tube_certificate = lambda s: (None, None, table(s))
        reproduce.paper_cases = lambda s, t: []
        reproduce.run_cases = lambda s, c: {"case": Run()}
        reproduce.summary_table = lambda *a, **k: pd.DataFrame({"case": ["case"], "v": [1.0]})
        reproduce.trajectories_frame = lambda results: pd.DataFrame({"step": list(range(50))})

        def draw(results, out_dir, *a, **k):
            paths = []
            for i, name in enumerate(figures.FIGURES[:4]):  # the real runs' file names
                fig = plt.figure(figsize=(2, 2))
                fig.add_subplot().plot([0, 1], [0, i])
                fig.suptitle(" ".join(sys.argv[4:]), fontsize=4)  # differs between the runs
                paths += figures.save(fig, out_dir, name)
            return paths
        reproduce.write_paper_figures = draw
    if phase.startswith("figure:"):
        n, real, saved = int(phase.split(":")[1]), figures.save, []

        def save(*a, **k):
            out = real(*a, **k)
            saved.extend(out)
            if len(saved) >= n:
                stop()
            return out
        figures.save = save
    elif phase != "none":
        reproduce._phase = lambda name: stop() if name == phase else None
    from workbench.cli import main
    sys.exit(main(sys.argv[4:]))
""")
#: (mode, phase, signal): every phase that writes, each signal at least twice; one real run.
KILLS = [("light", "diagnostics", "SIGINT"), ("light", "figure:3", "SIGKILL"),
         ("light", "figure:5", "SIGTERM"), ("light", "tables", "SIGTERM"),
         ("light", "artifacts", "SIGINT"), ("light", "run table", "SIGKILL"),
         ("light", "timings", "SIGINT"), ("light", "manifest", "SIGTERM"),
         ("real", "figure:3", "SIGKILL")]


def _env(**extra: str) -> dict:
    return {**os.environ, "PYTHONPATH": os.pathsep.join([str(TESTS), str(ROOT)]),
            "OPENBLAS_NUM_THREADS": "1", "MPLBACKEND": "Agg", "WORKBENCH_REPRODUCE_WORKERS": "0",
            **extra}


def _child(mode: str, phase: str, sig: str, out: Path, steps: int) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", KILLER, mode, phase, sig, "reproduce", "--set",
                           f"sim_steps={steps}", "--out", str(out)], env=_env(), cwd=ROOT,
                          capture_output=True, text=True, timeout=300)


@pytest.fixture(scope="module")
def earlier_run(tmp_path_factory) -> Path:
    """A complete (light) run with sim_steps = 20."""
    out = tmp_path_factory.mktemp("earlier") / "run"
    done = _child("light", "none", "SIGINT", out, 20)
    assert done.returncode == 0, done.stderr[-2000:]
    return out


def _verified(out: Path) -> bool:
    """Whether ``out`` has a manifest and every file it lists has the listed bytes."""
    try:
        files = json.loads((out / "manifest.json").read_text())["files"]
    except (OSError, ValueError):
        return False
    return all((out / f).is_file() and hashlib.sha256((out / f).read_bytes()).hexdigest() == h
               for f, h in files.items())


@pytest.mark.slow
@pytest.mark.parametrize("mode,phase,sig", KILLS, ids=[f"{m}-{p}-{s}" for m, p, s in KILLS])
def test_a_killed_rerun_leaves_the_earlier_result_or_a_directory_marked_incomplete(
        earlier_run, tmp_path, mode, phase, sig):
    """`workbench reproduce --set sim_steps=21` over a complete run with sim_steps = 20, stopped
    by ``sig`` in ``phase``: the complete earlier result (its manifest, every file with its
    bytes) or no manifest and the incomplete marker; never a mix that looks complete."""
    from workbench.paper.reproduce import INCOMPLETE

    out = tmp_path / "run"
    shutil.copytree(earlier_run, out)
    assert _verified(out)
    proc = _child(mode, phase, sig, out, 21)
    assert proc.returncode != 0, f"the run was not stopped at {phase}: {proc.stderr[-1500:]}"
    if (out / "manifest.json").exists():  # then it is the complete earlier result, untouched
        assert _verified(out), f"{phase}/{sig}: a manifest beside files it does not list"
        assert (out / "scenario.toml").read_bytes() == (earlier_run / "scenario.toml").read_bytes()
    else:
        assert (out / INCOMPLETE).exists(), sorted(p.name for p in out.iterdir())
    if sig == "SIGINT":
        assert proc.returncode == 130 and "Traceback" not in proc.stderr, proc.stderr[-1500:]
