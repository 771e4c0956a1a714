"""Studies: thin layers on the sweep runner, one module per study.

``delay-bound``        closed loop against the delay bound d̄ (``delay_bound``)
``disturbance-model``  each disturbance model: certificates, tightening, closed loop (``disturbance_model``)
``monte-carlo``        ≥ 500 randomised runs; metric distributions and exits from each set (``monte_carlo``)
``conservatism``       every certificate: its size and what it does to the closed loop (``conservatism``)
``tube-codesign``      co-designed tube certified for the nonlinear plant, Pareto curve (``tube_codesign``)

``run_study`` is what ``workbench study NAME`` calls; a path to a sweep TOML file instead of a
name runs that sweep and prints its table.
"""

from __future__ import annotations

import importlib
import sys
from pathlib import Path
from .base import (Study, StudyResult, execute, load_or_run, scenario_overrides, stored,
                   study_spec, sweep_name)

#: Study name → module (imported lazily: each pulls in the parts of the workbench it needs).
MODULES = {
    "delay-bound": "delay_bound",
    "disturbance-model": "disturbance_model",
    "monte-carlo": "monte_carlo",
    "conservatism": "conservatism",
    "tube-codesign": "tube_codesign",
}


def get_study(name: str) -> Study:
    if name not in MODULES:
        raise ValueError(f"study {name!r} is not one of {list(MODULES)} (or a sweep .toml file)")
    return importlib.import_module(f"{__name__}.{MODULES[name]}").STUDY


def run_study(name: str, quick: bool = False, workers: int = 1, scheduler: str | None = None,
              out_dir: str | Path = "results", fmt: str = "table", *, progress: bool = True,
              scenario=None) -> int:
    """Run a study (or a sweep TOML), print its summary in ``fmt``; exit code 0, or 1 when a
    claim the study checks fails (e.g. a verified certificate was left).

    ``scenario``: a base ``Scenario`` (``--scenario`` / ``--set``); its non-default fields apply
    to every run except those the study sets itself, which are named on stderr.
    """
    from ..report import render

    if name.endswith(".toml"):
        from ..sweep import run_sweep

        if not Path(name).is_file():
            raise ValueError(f"sweep file {name!r} does not exist")
        if scenario_overrides(scenario):
            raise ValueError("--scenario/--set: a sweep file states its own scenario overrides; "
                             "put them in its [scenario] table")
        res = run_sweep(name, out_dir, workers=workers, scheduler=scheduler, progress=progress)
        print(render(res.table, fmt))
        print(f"# {len(res.table)} rows ({res.ran} run, {res.skipped} already done, "
              f"{res.errors} errors) -> {res.path}", file=sys.stderr)
        return 0
    study = get_study(name)
    own = study.spec(quick)
    sets_itself = set(own.scenario) | set(own.grid) | {k for p in own.points for k in p["scenario"]}
    for k in sorted(sets_itself & set(scenario_overrides(scenario))):
        print(f"# note: the study sets {k!r} itself; the scenario's value is not used", file=sys.stderr)
    res = execute(study, quick=quick, workers=workers, scheduler=scheduler, out_dir=out_dir,
                  progress=progress, scenario=scenario)
    print(render(res.summary, fmt))
    for tname, df in res.tables.items():
        if fmt == "table":
            print(f"\n{tname}:")
        print(render(df, fmt))
    print(f"# {name}: {len(res.table)} runs ({res.sweep.ran} run now, {res.sweep.skipped} "
          f"already done, {res.sweep.errors} errors) -> {res.directory}", file=sys.stderr)
    for p in res.figures:
        print(f"# figure: {p}", file=sys.stderr)
    for f in res.failures:
        print(f"# CHECK FAILED: {f}", file=sys.stderr)
    return 1 if res.failures else 0


__all__ = ["MODULES", "Study", "StudyResult", "execute", "get_study", "load_or_run", "run_study",
           "scenario_overrides", "stored", "study_spec", "sweep_name"]
