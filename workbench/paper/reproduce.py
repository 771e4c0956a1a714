"""``workbench reproduce``: the paper end to end, each number beside the paper's.

Runs, in order: the Sec. III-B/VII diagnostics (Table II), the certificates (Table I), the three
benchmark cases of Sec. VIII-C (Table III and the effort table), the tube-vs-nominal ablation
(docs/paper_reading.md, item 6), fixed vs re-linearised prediction, and writes the figures
(``workbench.paper.figures.FIGURES``) as PNG and PDF into ``out_dir`` together with every table as CSV.
A part whose module is missing, or which fails, prints a clear row saying so; the others still
run, and the exit code is then 1.

Beside them (``ARTIFACTS``): the per-step trajectories of every case (``trajectories.parquet``),
the effective scenario (``scenario.toml``), the versions of every run-time dependency
(``requirements-lock.txt``, ``environment_lock``) and ``manifest.json`` (workbench version, Python
and library versions, SHA-256 of every file written), written last and only when every committed
file was (until then ``manifest.json.incomplete`` marks the directory). Everything committed is a pure function of
the code, the scenario and the library versions, so a rerun on the same machine leaves the
files byte-identical; floats keep 6 significant digits (``workbench.precision``), so that
another CPU's round-off (~1e-12 relative) rarely reaches them, and ``workbench reproduce
--check`` compares a run with the committed files within ``paper_figures/tolerances.toml``.
What changes from run to run goes to two files that are *not* committed (``VOLATILE``, listed in
.gitignore): ``timings.csv`` (solve times, elapsed time per part) and ``provenance.json`` (git
commit, whether the tree was dirty, date, elapsed time).

How the cases run: every closed loop that the cross-check covers (``crosscheck.covers``: the
rigid tube; a fixed model, or one re-linearised about a logged state) runs on the fast path
(``SimOptions(solver='fast')``, ``workbench.control.fastmpc``), and a sample of each run's
steps is solved again by cvxpy + Clarabel (``workbench.paper.crosscheck``; the largest
deviation is in the "Run" table, and one above ``crosscheck.TOLERANCE`` fails the run). A
closed loop is run once per distinct ``SimOptions`` and reused wherever it recurs (a case in
the ablation, the fixed-model re-linearisation row). The one exception is the row
re-linearised about (x_k, u_{k−1}), which stays on cvxpy (``_relinearization_variants`` says
why). By default (``WORKERS = 0``) every part runs in turn in this process: a pool costs CPU
(each forked worker designs, proves its tube certificates and builds its programs again; on
2 shared cores, 28.2 s CPU with two workers against 21.6 s in one process, the same files).
``WORKBENCH_REPRODUCE_WORKERS=2`` runs the re-linearised rows in a pool of two forked
processes from the start, each cross-checked there, and queues the figures, which depend on
the cases only, there once the cases are done; the main process meanwhile runs the ablation
and the cross-check, then draws every figure no worker has started. Each figure is a function of its runs alone, so the files are the
same bytes either way. Certificates come from the on-disk cache
(``workbench.certificates.cache``) when it holds them.
"""

from __future__ import annotations

import ctypes
import datetime
import hashlib
import json
import multiprocessing
import os
import platform
import signal
import subprocess
import sys
import time
import traceback
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace as _replace
from importlib import metadata
from pathlib import Path
from typing import Any, Callable

import pandas as pd
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name
from threadpoolctl import threadpool_limits
from tqdm import tqdm

from .. import __version__, jsonio
from ..certificates import CERTIFICATE_NAMES
from ..outputs import atomic_write, write_failure
from ..precision import quantize_frame, write_csv
from ..report import render
from .cases import (
    RELINEARIZATION_VARIANTS,
    ablation,
    paper_cases,
    relinearization_table,
    run_cases,
    summary_table,
    table3,
    text_claims,
)
from .certificates import table1 as t1
from .crosscheck import TOLERANCE, combine, covers, crosscheck, passed, summary
from .diagnostics import diagnostics_table
from .figures import FIGURES, write_figure, write_paper_figures
from .scenario import Scenario
from .simulate import SimOptions
from .tube_policy import TUBE_POLICY, choose_tube, tube_certificate

#: Closed loops on the fast path (each cross-checked against cvxpy on CROSSCHECK_STEPS steps).
SOLVER = "fast"
CROSSCHECK_STEPS = 4
#: Worker processes for the parts that can run beside the main sequence (0: none, the default:
#: one process costs the least CPU; ``WORKBENCH_REPRODUCE_WORKERS`` overrides it).
WORKERS = 0
#: BLAS threads while ``reproduce`` runs (its bytes must not depend on the machine's threading).
BLAS_THREADS = 1
#: The case runs the figures draw.
FIGURE_RUNS = ("tube_random", "baseline", "nominal_delay")


#: Environment variable: ``1`` prints a failing part's traceback (otherwise one line per part).
DEBUG_ENV = "WORKBENCH_DEBUG"
#: Present in ``out_dir`` from the start of a run until its manifest is written: the directory
#: is not a finished run (the previous run's ``manifest.json`` is removed before any file of
#: the new run is written, and the new one is written last).
INCOMPLETE = "manifest.json.incomplete"


def _phase(name: str) -> None:
    """Called as each phase of ``reproduce`` starts (its parts, then "tables", "run table",
    "timings" and "manifest" while writing). Does nothing: the fault tests replace it to stop
    a run at a named phase."""


def _worker_init() -> None:
    """In each pool worker: exit when the main process dies, even by SIGKILL (Linux
    PR_SET_PDEATHSIG), so that no orphan goes on writing figures into ``out_dir``; Ctrl-C is
    left to the main process."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if sys.platform.startswith("linux"):
        try:
            ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG = 1
        except (OSError, AttributeError):  # pragma: no cover
            pass


def _pool(workers: int):
    """A process pool (fork: the workers inherit the imported modules), or None."""
    if workers <= 0:
        return None

    try:
        ctx = multiprocessing.get_context("fork")
    except ValueError:  # no fork on this platform
        ctx = None
    return ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_worker_init)


def _stop_pool(pool) -> None:
    """Stop a pool at once (the run was interrupted): cancel the queue, terminate the workers."""
    if pool is None:
        return
    for proc in list((getattr(pool, "_processes", None) or {}).values()):
        try:
            proc.terminate()
        except (OSError, ValueError, AttributeError):  # pragma: no cover
            pass
    pool.shutdown(wait=False, cancel_futures=True)


def _relinearization_rows(scenario: Scenario, variants: tuple, known: dict | None = None,
                          checked: tuple = ()) -> tuple[pd.DataFrame, dict]:
    """The rows of ``variants`` (in a pool worker, or in this process with the runs ``known``
    so far) and the cross-check of their fast-path runs not among those ``checked`` already."""
    runs: dict = {}
    df = relinearization_table(scenario, variants=variants, known=known, runs_out=runs)
    seen = {id(r) for r in checked}
    return df, crosscheck(scenario, [r for r in runs.values() if id(r) not in seen],
                          CROSSCHECK_STEPS)


def _relinearization_variants() -> tuple:
    """``cases.RELINEARIZATION_VARIANTS`` on the fast path, except ū = u_{k−1}.

    That row's QPs are re-linearised about states with attitude swings of about 1 rad, and on
    2 of its 150 steps DAQP's set-up fails on the condensed QP (the loop then follows its
    shifted plan, and its numbers change); it is slower on the fast path too (3.9 s against
    3.3 s, most QPs having an active bound). It stays on cvxpy + Clarabel.
    """

    return tuple((label, kw if kw.get("relinearize_input") == "last" else {**kw, "solver": SOLVER})
                 for label, kw in RELINEARIZATION_VARIANTS)


def _figure_inputs(results: dict[str, Any]) -> dict[str, Any]:
    """The runs the figures draw (what a pool worker is sent for a figure)."""
    return {k: results[k] for k in FIGURE_RUNS if k in results}


def _figure_job(name: str, results: dict[str, Any], out_dir: Path, E: Any, scenario: Scenario,
                chosen: dict[str, Any] | None) -> list[Path]:
    """One figure (``figures.write_figure``); the certificate figure gathers its certificates
    here, so that in a pool worker they are looked up (or computed) beside the main process."""
    certificates = _figure_certificates(scenario, chosen) if name == FIGURES[-1] else None
    return write_figure(name, results, out_dir, E, certificates)


def _collect_figures(futures: dict[str, Any], results: dict[str, Any], out_dir: Path, E: Any,
                     scenario: Scenario, chosen: dict[str, Any] | None) -> list[Path]:
    """The figures' files in ``FIGURES`` order. A figure no worker has started yet is drawn
    here instead (last first), so that the main process, once free, shares the drawing."""
    for name in reversed(FIGURES):
        if futures[name].cancel():
            futures[name] = _figure_job(name, _figure_inputs(results), out_dir, E, scenario, chosen)
    return [p for name in FIGURES
            for p in (futures[name] if isinstance(futures[name], list) else futures[name].result())]


def _on_fast_path(options):
    """The options with the fast solver wherever the cross-check covers the run (``covers``)."""
    return options.replace(solver=SOLVER) if covers(options) else options


def _unavailable(what: str, exc: BaseException) -> pd.DataFrame:
    return pd.DataFrame([{"part": what, "status": "failed",
                          "detail": f"{type(exc).__name__}: {str(exc).splitlines()[0][:160]}"}])


def select_tube_certificate(scenario: Scenario) -> tuple[dict[str, Any] | None, Any, pd.DataFrame]:
    """The Tube-MPC case's tube: ``workbench.paper.tube_policy.choose_tube`` with the shared policy.

    Returns (the choice or None: {"certificate", "certificate_disturbance" (names, for labels),
    "tube" (the ``TubeDesign`` the run takes)}, its set E or None, a table of every candidate
    with the reason it was taken or rejected).
    """
    choice = choose_tube(scenario, TUBE_POLICY)
    if choice.design is None:
        return None, None, choice.candidates
    chosen = {"certificate": choice.certificate, "certificate_disturbance": choice.disturbance,
              "tube": choice.design}
    return chosen, choice.design.E, choice.candidates


#: Columns of the per-case metrics that are wall-clock measurements (written to timings.csv).
TIMING_COLUMNS = ("mean_solve_time", "max_solve_time")
#: Per-step columns of the trajectories that are wall-clock measurements (left out of the parquet).
TIMING_FRAME_COLUMNS = ("solve_time",)
#: Files written beside the figures and tables, committed.
ARTIFACTS = ("trajectories.parquet", "scenario.toml", "requirements-lock.txt", "manifest.json")
#: The distribution whose run-time requirements ``requirements-lock.txt`` pins.
DISTRIBUTION = "tube-mpc-workbench"
#: Files written on every run that differ between runs; not committed (see .gitignore).
VOLATILE = ("timings.csv", "provenance.json")
#: Libraries whose versions the manifest records (they decide the numbers and the bytes).
MANIFEST_PACKAGES = ("numpy", "scipy", "cvxpy", "clarabel", "pandas", "matplotlib", "pyarrow",
                     "fonttools")


def _slug(title: str) -> str:
    return "".join(ch if ch.isalnum() else "_" for ch in title.lower()).strip("_")[:60]


def _package_versions() -> dict[str, str]:
    out = {}
    for name in MANIFEST_PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


def environment_lock(root: str = DISTRIBUTION) -> str:
    """The installed version of every package ``root`` needs at run time (its requirements and
    theirs, extras and non-matching markers left out), as a pip constraints file: what
    ``pip install -c requirements-lock.txt -e .`` installs for an exact rerun."""
    versions: dict[str, str] = {}

    def walk(name: str) -> None:
        key = canonicalize_name(name)
        if key in versions:
            return
        try:
            dist = metadata.distribution(name)
        except metadata.PackageNotFoundError:
            return
        versions[key] = dist.version
        for text in dist.requires or []:
            req = Requirement(text)
            if req.marker is None or req.marker.evaluate({"extra": ""}):
                walk(req.name)

    walk(root)
    versions.pop(canonicalize_name(root), None)
    lines = [f"{k}=={v}" for k, v in sorted(versions.items())]
    return ("# The versions that wrote these files (workbench reproduce): an exact rerun is\n"
            "#   pip install -c paper_figures/requirements-lock.txt -e . && workbench reproduce --check\n"
            f"# Python {platform.python_version()}\n" + "\n".join(lines) + "\n")


def _git_state() -> dict[str, Any]:
    """The checkout's commit and whether the work tree differs from it (None outside git)."""

    root = Path(__file__).resolve().parent.parent
    try:
        commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True,
                                text=True, timeout=10, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=root,
                               capture_output=True, text=True, timeout=10, check=True).stdout
        return {"git_commit": commit, "git_dirty": bool(dirty.strip())}
    except (OSError, subprocess.SubprocessError):
        return {"git_commit": None, "git_dirty": None}


def trajectories_frame(results: dict[str, Any]) -> pd.DataFrame:
    """Every case's per-step table, one block per case (column ``case`` first), without the
    wall-clock columns, each float column on the grid of its 6 significant digits
    (``precision.quantize_frame``): the content of ``trajectories.parquet``."""
    parts = []
    for key, r in results.items():
        f = r.frame.drop(columns=[c for c in TIMING_FRAME_COLUMNS if c in r.frame.columns])
        parts.append(f.assign(case=key)[["case", *f.columns]])
    return quantize_frame(pd.concat(parts, ignore_index=True))


def write_artifacts(scenario: Scenario, results: dict[str, Any] | None, out_dir: Path,
                    files: list[Path], *, manifest: bool = True,
                    failed: list[str] | None = None) -> list[Path]:
    """trajectories.parquet, scenario.toml, requirements-lock.txt and (``manifest``) manifest.json
    with the SHA-256 of ``files`` and of these, each written atomically, the manifest last.

    ``failed``: a list to which a write that fails (disk full) is appended as one line (path:
    reason) while the others are still written; the manifest is then not written. Without it
    the first failure raises."""

    out_dir = Path(out_dir)
    written: list[Path] = []
    errors: list[str] = []

    def write(name: str, writer: Callable[[Path], object]) -> None:
        p = out_dir / name
        try:
            atomic_write(p, writer)
        except OSError as exc:
            if failed is None:
                raise
            errors.append(write_failure(p, exc))
        else:
            written.append(p)

    if results:
        frame = trajectories_frame(results)
        write("trajectories.parquet", lambda tmp: frame.to_parquet(
            tmp, index=False, engine="pyarrow", compression="zstd"))
    toml = scenario.to_toml_string(comments=True)
    write("scenario.toml", lambda tmp: tmp.write_text(toml, encoding="utf-8"))
    lock = environment_lock()
    write("requirements-lock.txt", lambda tmp: tmp.write_text(lock, encoding="utf-8"))
    if failed is not None:
        failed.extend(errors)
    if manifest and not errors:
        written.append(write_manifest(out_dir, files + written))
    return written


def write_manifest(out_dir: Path, files: list[Path]) -> Path:
    """``manifest.json``: versions and the SHA-256 of each of ``files`` as it is on disk, written
    atomically; then the ``INCOMPLETE`` marker is removed: the directory is a finished run."""
    out_dir = Path(out_dir)
    manifest = {
        "workbench": __version__,
        "python": platform.python_version(),
        "packages": _package_versions(),
        "command": "workbench reproduce",
        "blas_threads": BLAS_THREADS,
        "note": ("git commit, date and timings are in provenance.json and timings.csv, which "
                 "are not committed: they change on every run"),
        "files": {f.name: hashlib.sha256(f.read_bytes()).hexdigest()
                  for f in sorted(set(files), key=lambda f: f.name)},
    }
    p = jsonio.write(out_dir / "manifest.json", manifest, indent=2, sort_keys=True)
    try:
        os.unlink(out_dir / INCOMPLETE)
    except FileNotFoundError:
        pass
    return p


def _begin(out_dir: Path) -> None:
    """Mark ``out_dir`` incomplete before the run writes anything: the previous manifest is
    removed first, then the ``INCOMPLETE`` marker written (a run killed at any point leaves no
    manifest beside a mix of two runs' files)."""
    try:
        os.unlink(out_dir / "manifest.json")
    except FileNotFoundError:
        pass
    jsonio.write(out_dir / INCOMPLETE, {
        "note": ("workbench reproduce started writing here and has not finished: the files "
                 "beside this one may mix two runs; manifest.json is written when a run "
                 "completes"),
        "started_utc": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
    }, indent=2)


def reproduce(scenario: Scenario, out_dir: Path | str = Path("paper_figures"), fmt: str = "table",
              *, ablate: bool = True, stream=None, progress: bool = True) -> int:
    """Run everything (module docstring); print tables in ``fmt``; return the exit code.

    BLAS runs on ``BLAS_THREADS`` thread(s) meanwhile, whatever the environment says: the
    last digits of a threaded matrix product depend on how it was split, and a rerun must give
    the same bytes (with OpenBLAS's two threads, the trajectories differed by ~1e-14 and one
    PNG by its pixels). On two cores the small products here are faster on one thread too.
    """
    with threadpool_limits(limits=BLAS_THREADS, user_api="blas"):  # inherited by forked workers
        return _reproduce(scenario, Path(out_dir), fmt, ablate=ablate, stream=stream,
                          progress=progress)


def _reproduce(scenario: Scenario, out_dir: Path, fmt: str, *, ablate: bool, stream,
               progress: bool) -> int:
    stream = stream or sys.stdout
    out_dir.mkdir(parents=True, exist_ok=True)
    _begin(out_dir)  # the old manifest goes first: until the new one, the directory is incomplete
    tables: dict[str, pd.DataFrame] = {}
    failures: list[str] = []
    part_times: dict[str, float] = {}
    t_start = time.perf_counter()
    names = ["diagnostics", "certificates", "tube certificate", "benchmark cases",
             *(["ablation", "re-linearisation"] if ablate else []), "figures", "fast path vs cvxpy",
             "artifacts"]
    bar = tqdm(total=len(names), desc="reproduce", file=sys.stderr, disable=not progress,
               bar_format="{l_bar}{bar}| {n_fmt}/{total_fmt} [{elapsed}] {postfix}")

    def part(name: str, fn: Callable[[], Any]) -> Any:
        assert name in names, name  # the bar's total counts exactly these parts
        bar.set_postfix_str(name)
        _phase(name)
        t0 = time.perf_counter()
        try:
            return fn()
        except Exception as exc:  # noqa: BLE001 - one failing part must not hide the others
            failures.append(name)
            tables[f"{name} (unavailable)"] = _unavailable(name, exc)
            print(f"# reproduce: {_failure_line(name, exc, out_dir)}", file=sys.stderr)
            if os.environ.get(DEBUG_ENV, "") not in ("", "0"):
                traceback.print_exc(file=sys.stderr)
            return None
        finally:
            part_times[name] = time.perf_counter() - t0
            bar.update(1)

    def diagnostics():
        tables["Table II and Sec. III-B/VII diagnostics"] = diagnostics_table(scenario)

    def table1():
        tables["Table I: disturbance bounds and RPI extents"] = t1(scenario)

    workers = int(os.environ.get("WORKBENCH_REPRODUCE_WORKERS", WORKERS))
    pool = _pool(workers)
    try:
        relin_futures: dict[str, Any] = {}  # label -> future of its one-row table
        if pool is not None and ablate:  # independent of everything else: start first, collect last
            # only the re-linearised rows (the long ones); the fixed-model row is a run the
            # ablation makes anyway and is taken from it
            relin_futures = {v[0]: pool.submit(_relinearization_rows, scenario, (v,))
                             for v in _relinearization_variants() if v[1].get("relinearize_every")}

        part("diagnostics", diagnostics)
        part("certificates", table1)
        chosen, E, candidates = part("tube certificate", lambda: select_tube_certificate(scenario)) \
            or (None, None, pd.DataFrame())
        if len(candidates):
            tables["Tube-MPC certificate: candidates"] = candidates



        tube_opts = SimOptions(controller="tube", tube=(chosen or {}).get("tube"))
        cases = tuple(_replace(c, options=_on_fast_path(c.options)) for c in paper_cases(scenario, tube_opts))
        results = part("benchmark cases", lambda: run_cases(scenario, cases))
        known: dict = {}  # every closed loop run so far (SimOptions -> SimResult), reused, not rerun
        figure_futures: dict[str, Any] = {}
        timings = pd.DataFrame()
        checked: list = list(results.values()) if results else []
        if results:
            known.update({c.options: results[c.key] for c in cases})
            if pool is not None:  # the figures depend on the cases only: drawn by the pool meanwhile
                figure_futures = {name: pool.submit(_figure_job, name, _figure_inputs(results), out_dir,
                                                    E, scenario, chosen) for name in FIGURES}
            failed = {k: r.metrics["failed_solves"] for k, r in results.items() if r.metrics["failed_solves"]}
            if failed:  # those steps ran the fallback law: uncertified, and the run is not a reproduction
                failures.append("closed loop with failed solves (" +
                                ", ".join(f"{k}: {v} steps" for k, v in failed.items()) + ")")
        if results:
            tables["Table III: attitude tracking and control effort"] = table3(results)
            tables["Sec. VIII claims beside the data"] = text_claims(results)
            summary = summary_table(results, {c.key: c.label for c in cases})
            timed = [c for c in TIMING_COLUMNS if c in summary.columns]
            timings = summary[["case", *timed]].rename(columns=lambda c: c.replace("_time", "_time_s"))
            tables["All metrics per case"] = summary.drop(columns=timed)
        if ablate:
            def _ablation():
                solver = "fast"  # the exact pre-factored path, checked against cvxpy below
                runs: dict = {}
                tables["Ablation: what makes Tube-MPC differ from nominal MPC (same delays)"] = \
                    ablation(scenario, solver=solver, certified=chosen, runs_out=runs, known=known)
                checked.extend(runs.values())
                known.update(runs)

            part("ablation", _ablation)

            def _relinearization():
                variants = _relinearization_variants()
                local = tuple(v for v in variants if v[0] not in relin_futures)
                # the fixed-model row is a run of the ablation, cross-checked with it already
                mine, check = (_relinearization_rows(scenario, local, known, tuple(checked))
                               if local else (None, {}))
                checks = [check]
                if relin_futures:  # one row per variant, in the order of ``variants``
                    rows = iter(range(len(local)))  # mine has local's rows, in order
                    done = {label: fut.result() for label, fut in relin_futures.items()}
                    df = pd.concat([done[label][0] if label in done else mine.iloc[[next(rows)]]
                                    for label, _ in variants], ignore_index=True)
                    checks += [c for _, c in done.values()]
                else:
                    df = mine
                tables["Fixed vs re-linearised prediction (Tube-MPC, random delay)"] = df
                crosscheck_result.update(combine(crosscheck_result, *checks))
                _require_agreement(combine(*checks))  # these rows' own runs
        crosscheck_result: dict = {}

        def _require_agreement(check: dict) -> None:
            if not passed(check):
                raise RuntimeError("the fast path disagrees with cvxpy + Clarabel: "
                                   f"max relative deviation {check['max_rel_dev']:.2e} "
                                   f"(tolerance {TOLERANCE:g}; {check['worst']}), the "
                                   f"reference failed on {check['failed_reference']} steps")

        def _crosscheck():
            crosscheck_result.update(crosscheck(scenario, checked, CROSSCHECK_STEPS))
            _require_agreement(crosscheck_result)

        written: list[Path] = []
        if results:
            part("fast path vs cvxpy", _crosscheck)

            def _figures():
                if figure_futures:
                    return _collect_figures(figure_futures, results, out_dir, E, scenario, chosen)

                return write_paper_figures(results, out_dir, E, _figure_certificates(scenario, chosen))

            written = part("figures", _figures) or []
        else:
            part("figures", lambda: (_ for _ in ()).throw(RuntimeError("no case results")))
            part("fast path vs cvxpy", _crosscheck)
        if ablate:
            part("re-linearisation", _relinearization)
        if pool is not None:
            pool.shutdown(wait=True, cancel_futures=True)
        tube_line = (f"Tube-MPC tightened by {chosen['certificate']!r} for W = "
                     f"{chosen['certificate_disturbance']!r} (proved RPI)" if chosen else
                     "Tube-MPC untightened: no proved certificate with a non-empty tightening")

        # Writing: every file atomically (a temporary file renamed into place), the tables first,
        # then the artifacts, the Run table (which lists what was written), the volatile files and
        # the manifest last: only a run whose every committed file was written gets one.
        _phase("tables")
        unwritten = _write_tables(tables, out_dir)  # one line (path: reason) per failure
        csvs = [out_dir / f"{_slug(title)}.csv" for title in tables
                if not any(u.startswith(f"{out_dir / _slug(title)}.csv:") for u in unwritten)]
        if unwritten:
            failures.append(f"tables ({len(unwritten)} not written)")
        artifacts: list[Path] = []
        artifact_failures: list[str] = []
        artifacts = part("artifacts", lambda: write_artifacts(
            scenario, results, out_dir, [], manifest=False, failed=artifact_failures)) or []
        if artifact_failures:
            failures.append("artifacts (" + ", ".join(Path(u.split(": ")[0]).name
                                                      for u in artifact_failures) + " not written)")
            unwritten += artifact_failures
        complete = not unwritten and "artifacts" not in failures

        def run_table(manifest: bool) -> pd.DataFrame:
            listed = [p.name for p in artifacts] + (["manifest.json"] if manifest else [])
            rows = [
                {"item": "tube set", "value": tube_line},
                {"item": "figures", "value": ", ".join(p.name for p in written) or "none"},
                {"item": "artifacts", "value": ", ".join(listed) or "none"},
                {"item": "closed loops", "value": f"solver {SOLVER!r} wherever the cross-check covers "
                                                  "the run (rigid QP; fixed or re-linearised about "
                                                  "(x_k, 0)); cvxpy + Clarabel for the row "
                                                  "re-linearised about (x_k, u_k-1)"},
                {"item": "fast path vs cvxpy", "value": _crosscheck_line(crosscheck_result)},
                {"item": "failed parts", "value": ", ".join(failures) or "none"},
            ]
            if scenario.allow_outside_state_box:
                rows.append({"item": "override", "value": "allow_outside_state_box = true (x0 / "
                                                          "x_ref outside the state box accepted)"})
            return pd.DataFrame(rows)

        _phase("run table")
        tables["Run"] = run_table(manifest=complete)
        run_failed = _write_tables({"Run": tables["Run"]}, out_dir)
        unwritten += run_failed
        if not run_failed:
            csvs.append(out_dir / "run.csv")
        bar.close()
        elapsed = time.perf_counter() - t_start
        _phase("timings")
        try:
            _write_volatile(out_dir, timings, part_times, elapsed)
        except OSError as exc:
            unwritten.append(write_failure(getattr(exc, "filename", None) or out_dir / "timings.csv",
                                           exc))
        if complete and not run_failed:
            _phase("manifest")
            try:
                write_manifest(out_dir, written + csvs + artifacts)
            except OSError as exc:
                unwritten.append(write_failure(out_dir / "manifest.json", exc))
                failures.append("artifacts (manifest.json not written)")
                tables["Run"] = run_table(manifest=False)  # best effort: the Run table says so
                _write_tables({"Run": tables["Run"]}, out_dir)
        tables["Timings (not committed: timings.csv)"] = _timings_table(timings, part_times, elapsed)
        _print(tables, fmt, stream, out_dir)
        # not a row of the Run table: the committed files must not depend on where they were written
        print(f"# reproduce: outputs in {out_dir}", file=sys.stderr)
        if unwritten:
            attempted = len(tables) - 1 + len(artifacts) + len(artifact_failures) + 2 + complete
            marked = ("; the directory is marked incomplete (no manifest.json)"
                      if not (out_dir / "manifest.json").exists() else "")
            print(f"# reproduce: {len(unwritten)} of {attempted} files NOT written to {out_dir} "
                  f"({'; '.join(unwritten)}){marked}", file=sys.stderr)
        return 1 if failures or unwritten else 0
    except BaseException:  # Ctrl-C (or a crash): no worker goes on writing into out_dir
        _stop_pool(pool)
        raise


def _failure_line(name: str, exc: BaseException, out_dir: Path) -> str:
    """One line for a failed part: the part, the exception type and its message's first line
    (an OSError: the path and the reason)."""
    if isinstance(exc, OSError):  # e.g. disk full
        return f"{name} failed: {exc.filename or out_dir}: {exc.strerror or exc}"
    first = (str(exc).strip().splitlines() or [""])[0][:300]
    return (f"{name} failed: {type(exc).__name__}: {first} (set {DEBUG_ENV}=1 for the "
            f"traceback)")


def _write_tables(tables: dict[str, pd.DataFrame], out_dir: Path) -> list[str]:
    """Each table as ``<slug>.csv``, atomically (never an empty or torn file); the failures,
    one line each (path: reason)."""

    failed = []
    for title, df in tables.items():
        path = out_dir / f"{_slug(title)}.csv"
        try:
            write_csv(df, path)
        except OSError as exc:
            failed.append(write_failure(path, exc))
    return failed


def _timings_table(per_case: pd.DataFrame, part_times: dict[str, float], elapsed: float
                   ) -> pd.DataFrame:
    rows = [{"what": f"part: {k}", "seconds": v} for k, v in part_times.items()]
    rows.append({"what": "total elapsed", "seconds": elapsed})
    for r in per_case.to_dict(orient="records"):
        for k, v in r.items():
            if k != "case":
                rows.append({"what": f"{r['case']}: {k.removesuffix('_s')} per step", "seconds": v})
    return pd.DataFrame(rows, columns=["what", "seconds"])


def _write_volatile(out_dir: Path, per_case: pd.DataFrame, part_times: dict[str, float],
                    elapsed: float) -> None:
    """timings.csv and provenance.json: what changes between runs (not committed), each written
    atomically; an OSError carries the path that failed."""

    table = _timings_table(per_case, part_times, elapsed)
    prov = {**_git_state(), "elapsed_s": round(elapsed, 3),
            "finished_utc": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")}
    for name, writer in (("timings.csv", lambda tmp: table.to_csv(tmp, index=False)),
                         ("provenance.json", lambda tmp: tmp.write_text(
                             jsonio.dumps(prov, indent=2) + "\n", encoding="utf-8"))):
        try:
            atomic_write(out_dir / name, writer)
        except OSError as exc:
            if not exc.filename:
                exc.filename = str(out_dir / name)
            raise


def _figure_certificates(scenario: Scenario, chosen: dict[str, Any] | None) -> list[Any]:
    """Every certificate for the disturbance model of the Tube-MPC case (for the 2-D figure)."""

    model = (chosen or {}).get("certificate_disturbance") or scenario.disturbance_model
    out = []
    for name in CERTIFICATE_NAMES:
        try:
            out.append(tube_certificate(scenario, name, model))
        except (ValueError, RuntimeError):
            continue
    return out


def _crosscheck_line(result: dict) -> str:
    return summary(result) if result else "not run"


def _print(tables: dict[str, pd.DataFrame], fmt: str, stream, out_dir: Path | None = None) -> None:
    """json: one object {title: [rows]}; csv: one CSV, the index of the tables and their files
    (each table is in its own CSV file in out_dir); table: every table under its title."""
    if fmt == "json":
        doc = {title: json.loads(render(df, "json")) for title, df in tables.items()}
        print(jsonio.dumps(doc, indent=2), file=stream)
        return
    if fmt == "csv":
        index = pd.DataFrame([{"table": t, "file": str(Path(out_dir or ".") / (
            "timings.csv" if t.startswith("Timings") else f"{_slug(t)}.csv")), "rows": len(df)}
            for t, df in tables.items()])
        print(render(index, "csv"), end="", file=stream)
        return
    for title, df in tables.items():
        print(f"\n# {title}", file=stream)
        print(render(df, fmt), file=stream)


__all__ = ["ARTIFACTS", "BLAS_THREADS", "MANIFEST_PACKAGES", "TIMING_COLUMNS",
           "VOLATILE", "reproduce", "select_tube_certificate", "trajectories_frame", "write_artifacts"]
