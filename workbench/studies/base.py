"""What a study is: a sweep specification, a job, a summary table and figures.

A study module defines ``STUDY = Study(...)``; ``execute`` runs its sweep through the runner
(restartable, any executor), writes ``summary.csv`` and the figures beside the sweep table in
``<out_dir>/<sweep name>/``, and returns everything as a ``StudyResult``. Figures are drawn on
``matplotlib.figure.Figure`` objects (no pyplot), so any backend, headless included, works.
"""

from __future__ import annotations

import contextlib
import hashlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import pandas as pd

try:
    import fcntl
except ImportError:  # not POSIX: concurrent readers may each run the study
    fcntl = None

from .. import jsonio
from ..outputs import OutputError
from ..precision import write_csv
from ..paper.scenario import Scenario
from ..sweep import SweepResult, SweepSpec, code_hash, code_version, load_table, run_sweep

Summary = Callable[[pd.DataFrame], pd.DataFrame]
Figures = Callable[[pd.DataFrame, pd.DataFrame, Path], list[Path]]


@dataclass(frozen=True)
class Study:
    """A named study: ``spec(quick)`` builds its sweep; ``summarise`` and ``figures`` read the table."""

    name: str
    title: str
    spec: Callable[[bool], SweepSpec]
    summarise: Summary
    figures: Figures | None = None
    check: Callable[[pd.DataFrame, pd.DataFrame], list[str]] | None = None
    """Claims the data must satisfy (e.g. zero exits from verified sets); returns failures."""
    tables: dict[str, Callable[[pd.DataFrame], pd.DataFrame]] = field(default_factory=dict)
    """Further named tables from the sweep table (each written as ``<name>.csv``)."""


@dataclass(frozen=True)
class StudyResult:
    name: str
    sweep: SweepResult
    summary: pd.DataFrame
    figures: tuple[Path, ...]
    failures: tuple[str, ...]
    tables: dict[str, pd.DataFrame] = field(default_factory=dict)

    @property
    def table(self) -> pd.DataFrame:
        return self.sweep.table

    @property
    def directory(self) -> Path:
        return self.sweep.path.parent


def sweep_name(study: Study, quick: bool) -> str:
    return f"{study.name}-quick" if quick else study.name


def scenario_overrides(scenario: Scenario | None) -> dict[str, Any]:
    """The fields of ``scenario`` that differ from the defaults (what a study run should apply)."""
    if scenario is None:
        return {}
    ref, got = Scenario().to_dict(), scenario.to_dict()
    out = {k: v for k, v in got.items() if v != ref[k]}
    if "seed" in out:
        raise ValueError("scenario.seed: a study sets its own seeds; remove 'seed' from the "
                         "scenario overrides")
    return out


def study_spec(study: Study, quick: bool, scenario: Scenario | None = None) -> SweepSpec:
    """The study's sweep on top of a base scenario. Fields the study sets itself (its grid and
    fixed overrides) keep the study's values; a non-default base gives the sweep its own name
    (``<name>-<hash>``) so its table never overwrites the default study's."""
    spec = study.spec(quick)
    base = scenario_overrides(scenario)
    if not base:
        return spec
    tag = hashlib.sha256(jsonio.dumps(base, sort_keys=True, default=str, tag=True).encode()).hexdigest()[:8]
    data = spec.to_dict()
    data.update(name=f"{spec.name}-{tag}", scenario={**base, **spec.scenario})
    return SweepSpec.from_dict(data)


def execute(study: Study, *, quick: bool = False, workers: int = 1, scheduler: Any = None,
            out_dir: str | Path = "results", progress: bool = True, figures: bool = True,
            scenario: Scenario | None = None) -> StudyResult:
    spec = study_spec(study, quick, scenario)
    res = run_sweep(spec, out_dir, workers=workers, scheduler=scheduler, progress=progress)
    summary = study.summarise(res.table)
    where = res.path.parent
    tables = {name: fn(res.table) for name, fn in study.tables.items()}
    try:
        for fname, df in {"summary": summary, **tables}.items():
            write_csv(df, where / f"{fname}.csv")
    except OSError as exc:
        raise OutputError(f"study {study.name!r}: cannot write {fname}.csv in {where} "
                          f"({exc.strerror or exc}); every row is kept in {where / 'parts'}; "
                          f"rerun to write the tables", exc.errno) from None
    paths: list[Path] = []
    if figures and study.figures is not None:
        try:
            paths = list(study.figures(res.table, summary, where))
        except OSError as exc:
            raise OutputError(f"study {study.name!r}: cannot write its figures in {where} "
                              f"({exc.strerror or exc}); the rows and tables are kept; rerun "
                              f"to draw them", exc.errno) from None
    failures = tuple(study.check(res.table, summary)) if study.check else ()
    return StudyResult(name=study.name, sweep=res, summary=summary, figures=tuple(paths),
                       failures=failures, tables=tables)


def _this_code(table: pd.DataFrame) -> bool:
    """Whether every row of ``table`` was computed by this code (version and source hash)."""
    if "code_version" not in table.columns or "code_hash" not in table.columns:
        return False
    return bool(((table["code_version"] == code_version()[0])
                 & (table["code_hash"] == code_hash())).all())


def stored(study: Study, out_dir: str | Path = "results") -> tuple[pd.DataFrame, str] | None:
    """(table, 'full' | 'quick') of a stored, complete run of the study, preferring the full
    one; None when neither is on disk. Complete means: the table matches its ``spec.json``
    (``sweep.load_table``), every row comes from this code version, and every configuration
    of the current spec has its row (a stale, partial or other version's table is not used)."""
    for quick in (False, True):
        try:
            table = load_table(out_dir, sweep_name(study, quick))
        except ValueError:  # absent, stale or incomplete: not a stored result
            continue
        if not _this_code(table):
            continue
        keys = {c.key for c in study.spec(quick).configurations()}
        if keys <= set(table["key"]):
            return table[table["key"].isin(keys)].reset_index(drop=True), \
                ("quick" if quick else "full")
    return None


@contextlib.contextmanager
def _exclusive(path: Path):
    """An exclusive advisory lock on ``path`` (POSIX ``flock``; a no-op elsewhere)."""
    if fcntl is None:
        yield
        return
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "a") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def load_or_run(study: Study, out_dir: str | Path = "results", *, workers: int = 1,
                progress: bool = False) -> tuple[pd.DataFrame, pd.DataFrame, str]:
    """(table, summary, source) for interactive use: the stored study in ``out_dir`` if present,
    else a quick run now (stored too, so the next reader finds it). ``source`` says which it was.
    The committed notebooks read the committed full results instead (``results.read_results``).

    Readers of one ``out_dir`` take turns on a lock file beside the study's results, so that
    two notebooks (or processes) asking for a study not yet stored run it once: the second
    waits for the first and then reads what it stored.
    """
    found = stored(study, out_dir)
    if found is None:
        with _exclusive(Path(out_dir) / f".{sweep_name(study, True)}.lock"):
            found = stored(study, out_dir)
            if found is None:
                res = execute(study, quick=True, workers=workers, out_dir=out_dir,
                              progress=progress)
                return res.table, res.summary, f"quick run just now (stored in {res.directory})"
    table, kind = found
    return table, study.summarise(table), f"stored {kind} run in {out_dir}"
