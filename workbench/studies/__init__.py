"""Studies: thin layers on the sweep runner, one module per study.

``delay-bound``        closed loop against the delay bound d̄ (``delay_bound``)
``disturbance-model``  each disturbance model: certificates, tightening, closed loop (``disturbance_model``)
``monte-carlo``        2 × 500 randomised runs; metric distributions and exits from each set (``monte_carlo``)
``conservatism``       every certificate: its size and what it does to the closed loop (``conservatism``)
``certified-delay``    certified delay margin of the lifted switched model; Monte Carlo (``certified_delay``)
``tube-codesign``      co-designed tube certified for the nonlinear plant, Pareto curve (``tube_codesign``)

``run_study`` is what ``workbench study NAME`` calls; a path to a sweep TOML file instead of a
name runs that sweep and prints its table. The full studies' results are committed as small tidy
tables in ``studies/results/`` (``results.export``, written by
``python scripts/compute_study_results.py``); notebooks read them with ``results.read_results``.
"""

from __future__ import annotations

import importlib
import json
import sys
from pathlib import Path

from .. import jsonio
from ..precision import write_csv
from ..report import render
from ..sweep import STUDY_JOBS, run_sweep
from .base import (
    Study,
    StudyResult,
    execute,
    load_or_run,
    scenario_overrides,
    stored,
    study_spec,
    sweep_name,
)

#: Study name → module (imported lazily: each pulls in the parts of the workbench it needs).
MODULES = {
    "delay-bound": "delay_bound",
    "disturbance-model": "disturbance_model",
    "monte-carlo": "monte_carlo",
    "conservatism": "conservatism",
    "certified-delay": "certified_delay",
    "tube-codesign": "tube_codesign",
}
# The runner accepts the studies' jobs without allow_import through its own table of them
# (``workbench.sweep.STUDY_JOBS``, data: the sweep layer never imports the studies); a study
# added here must be added there too.
_missing = {f"{__name__}.{m}:job" for m in MODULES.values()} - STUDY_JOBS
if _missing:  # pragma: no cover - a programming error, caught by the first import
    raise ImportError(f"workbench.sweep.STUDY_JOBS lacks {sorted(_missing)}")


def get_study(name: str) -> Study:
    if name not in MODULES:
        raise ValueError(f"study {name!r} is not one of {list(MODULES)} (or a sweep .toml file)")
    return importlib.import_module(f"{__name__}.{MODULES[name]}").STUDY


def run_study(name: str, quick: bool = False, workers: int = 1, scheduler: str | None = None,
              out_dir: str | Path = "results", fmt: str = "table", *, progress: bool = True,
              scenario=None, allow_import: bool = False) -> int:
    """Run a study (or a sweep TOML), print its summary in ``fmt``; exit code 0, or 1 when a
    claim the study checks fails (e.g. a verified certificate was left) or any row ended in
    an error (the count is printed on stderr).

    ``allow_import``: a sweep file may name a job other than the registered study jobs.

    ``scenario``: a base ``Scenario`` (``--scenario`` / ``--set``); its non-default fields apply
    to every run except those the study sets itself, which are named on stderr.
    """

    if name.endswith(".toml"):
        if not Path(name).is_file():
            raise ValueError(f"sweep file {name!r} does not exist")
        if scenario_overrides(scenario):
            raise ValueError("--scenario/--set: a sweep file states its own scenario overrides; "
                             "put them in its [scenario] table")
        res = run_sweep(name, out_dir, workers=workers, scheduler=scheduler, progress=progress,
                        allow_import=allow_import)
        print(render(res.table, fmt))
        print(f"# {len(res.table)} rows ({res.ran} run, {res.skipped} already done, "
              f"{res.errors} errors) -> {res.path}", file=sys.stderr)
        return _report_errors(res.table)
    study = get_study(name)
    own = study.spec(quick)
    sets_itself = set(own.scenario) | set(own.grid) | {k for p in own.points for k in p["scenario"]}
    for k in sorted(sets_itself & set(scenario_overrides(scenario))):
        print(f"# note: the study sets {k!r} itself; the scenario's value is not used", file=sys.stderr)
    res = execute(study, quick=quick, workers=workers, scheduler=scheduler, out_dir=out_dir,
                  progress=progress, scenario=scenario)
    _print_result(res, fmt)
    print(f"# {name}: {len(res.table)} runs ({res.sweep.ran} run now, {res.sweep.skipped} "
          f"already done, {res.sweep.errors} errors) -> {res.directory}", file=sys.stderr)
    for p in res.figures:
        print(f"# figure: {p}", file=sys.stderr)
    for f in res.failures:
        print(f"# CHECK FAILED: {f}", file=sys.stderr)
    return max(1 if res.failures else 0, _report_errors(res.table))


def _report_errors(table) -> int:
    """1 (and one line saying how many, with the first message) when any row errored, else 0."""
    bad = table[table["status"] != "ok"]
    if not len(bad):
        return 0
    first = str(bad["error"].iloc[0]).splitlines()[0][:200] if "error" in bad else ""
    print(f"# ERRORS: {len(bad)} of {len(table)} rows ended in an error (first: {first}); "
          f"see the 'error' column", file=sys.stderr)
    return 1


def _print_result(res: StudyResult, fmt: str) -> None:
    """The summary and the study's other tables: one document per format.

    json: one object {"summary": [rows], "<table name>": [rows], ...}; csv: the summary only,
    each other table written beside the results as ``<slug>.csv`` (named on stderr); table: all
    of them, each under its name.
    """


    if fmt == "json":
        doc = {"summary": json.loads(render(res.summary, "json"))}
        doc.update({t: json.loads(render(df, "json")) for t, df in res.tables.items()})
        print(jsonio.dumps(doc, indent=2))
    elif fmt == "csv":
        print(render(res.summary, "csv"), end="")
        for tname, df in res.tables.items():
            slug = "".join(ch if ch.isalnum() else "_" for ch in tname.lower()).strip("_")[:60]
            path = res.directory / f"{slug}.csv"
            write_csv(df, path)
            print(f"# table {tname!r}: {path}", file=sys.stderr)
    else:
        print(render(res.summary, fmt))
        for tname, df in res.tables.items():
            print(f"\n{tname}:")
            print(render(df, fmt))


__all__ = ["MODULES", "Study", "StudyResult", "execute", "get_study", "load_or_run", "run_study",
           "scenario_overrides", "stored", "study_spec", "sweep_name"]
