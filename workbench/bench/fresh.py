"""Sections measured in fresh processes, CPU seconds over every process (user + system of the
child and its descendants: ``machine.run_fresh``): ``commands`` (the import cost of each
command, ``workbench diagnose``, ``workbench certificates`` with an empty cache), ``reproduce``
(empty, then warm certificate cache), ``hooks`` (benchmarks kept beside their code, timed
studies) and ``tests`` (``--full``)."""

from __future__ import annotations

import importlib.util
import tempfile
import time
from pathlib import Path

import pandas as pd

from ..paper.delay_certificates import bench_switched_lmi
from ..paper.guarantee import bench_pareto_point
from ..paper.scenario import Scenario
from .common import BenchConfig, _quiet
from .machine import IN_CHECKOUT
from .machine import fresh_env, run_fresh

#: The imports of the first ```python block of README.md (the core example).
CORE_IMPORTS = ("from workbench.sets import Box; from workbench.control import design_tube, tube_mpc; "
                "from workbench.simulation import LinearPlant, closed_loop")

#: (case, modules): what each command imports before it computes (``workbench.cli`` imports
#: them inside the command), timed as ``python -c "import ..."``; the empty interpreter first.
COMMAND_IMPORTS = (
    ("python itself (floor)", "pass"),
    ("imports of workbench diagnose", "import workbench.cli, workbench.report, workbench.paper.diagnostics"),
    ("imports of workbench certificates", "import workbench.cli, workbench.report, "
                                          "workbench.paper.certificates, workbench.paper.delay_certificates"),
    ("imports of workbench reproduce", "import workbench.cli, workbench.report, workbench.paper.reproduce"),
    ("imports of workbench study", "import workbench.cli, workbench.report, workbench.studies"),
    ("imports of workbench bench", "import workbench.cli, workbench.report, workbench.bench"),
)


def _row(section: str, case: str, path: str, got: dict, note: str = "") -> dict:
    rc = got["exit_code"]
    return {"section": section, "case": case, "path": path, "n": 1, "median_ms": got["wall_s"] * 1e3,
            "cpu_ms": got["cpu_s"] * 1e3, "exit_code": rc,
            "note": note if rc == 0 else f"exit {rc}: {got['tail']}"}


def bench_commands(scenario, cfg: BenchConfig) -> pd.DataFrame:
    """Commands in a fresh process: ``--version``, ``scenario``, the core example's imports and
    each command's imports; ``diagnose``; ``certificates`` with an empty certificate cache."""
    rows = []
    with tempfile.TemporaryDirectory(prefix="workbench-bench-") as tmp:
        env = fresh_env(WORKBENCH_CACHE=str(Path(tmp) / "cache"))
        sc = _scenario_args(scenario, tmp)
        for case, args in (("workbench --version", ["-m", "workbench", "--version"]),
                           ("workbench scenario", ["-m", "workbench", "scenario", *sc])):
            rows.append(_row("commands", case, "python -m " + " ".join(["workbench", *args[2:3]]),
                             run_fresh(args, env, 300), "interpreter start and imports included"))
        rows.append(_row("commands", "the README's core example's imports", "python -c import",
                         run_fresh(["-c", CORE_IMPORTS], env, 300), CORE_IMPORTS))
        for case, code in COMMAND_IMPORTS:
            rows.append(_row("commands", case, "python -c import", run_fresh(["-c", code], env, 300), code))
        rows.append(_row("commands", "workbench diagnose", "python -m workbench diagnose",
                         run_fresh(["-m", "workbench", "diagnose", "--format", "csv", *sc], env, 600),
                         "fresh process, end to end"))
        rows.append(_row("commands", "workbench certificates, empty certificate cache",
                         "python -m workbench certificates",
                         run_fresh(["-m", "workbench", "certificates", "--format", "csv", *sc], env, 1800),
                         "fresh process, a private empty WORKBENCH_CACHE"))
    return pd.DataFrame(rows)


def bench_reproduce(scenario, cfg: BenchConfig) -> pd.DataFrame:
    """``python -m workbench reproduce`` in a fresh process: empty certificate cache, then warm.

    The cache is a private temporary directory (``WORKBENCH_CACHE``), so the first run computes
    every certificate and the second finds them on disk; both are new interpreters (imports
    included). Also the bare import time of the heavy dependencies, as a floor.
    """
    rows = []
    with tempfile.TemporaryDirectory(prefix="workbench-bench-") as tmp:
        env = fresh_env(WORKBENCH_CACHE=str(Path(tmp) / "cache"))
        libs = ("cvxpy, scipy.optimize, pandas, matplotlib.pyplot, clarabel, daqp, "
                "workbench.paper.simulate")
        rows.append(_row("reproduce", "imports (fresh process)", "python -c import",
                         run_fresh(["-c", f"import {libs}"], env, 300), libs))
        for label in ("empty certificate cache", "warm certificate cache"):
            got = run_fresh(["-m", "workbench", "reproduce", "--out", str(Path(tmp) / "out"),
                             "--format", "csv", *_scenario_args(scenario, tmp)], env, 1800)
            rows.append(_row("reproduce", f"workbench reproduce, fresh process, {label}",
                             "python -m workbench reproduce", got,
                             "CPU over the process and its worker pool"))
    return pd.DataFrame(rows)


#: Benchmarks that live beside the code they time: (function, case, target, unit). Each takes the
#: scenario and returns a row {case, value, target, unit, met} (its own wall-clock target).
HOOKS = (
    (bench_switched_lmi, "switched-delay LMI, dbar = 3", 5.0, "s"),
    (bench_pareto_point, "one Pareto point of the tube co-design", 2.0, "s"),
)
#: Studies timed end to end in a fresh process (``workbench study NAME --quick``).
HOOK_STUDIES = (("certified-delay", 60.0),)


def bench_hooks(scenario, cfg: BenchConfig) -> pd.DataFrame:
    """Rows from the bench functions kept beside their code (``HOOKS``) and the timed studies;
    ``cpu_ms``: the CPU time of the hook's call (in this process) or of the study's process."""
    rows = []
    for fn, case, target, unit in HOOKS:
        row = {"section": "hooks", "case": case, "path": f"{fn.__module__}.{fn.__name__}",
               "target": target, "unit": unit}
        c = time.process_time()
        try:
            with _quiet():
                got = dict(fn(scenario))
            rows.append({**row, **{k: got[k] for k in ("case", "value", "target", "unit", "met") if k in got},
                         "cpu_ms": (time.process_time() - c) * 1e3, "note": str(got.get("note", ""))})
        except Exception as exc:  # noqa: BLE001 - a failing hook is a row
            rows.append({**row, "note": f"error: {type(exc).__name__}: {exc}"[:160]})
    for name, target in HOOK_STUDIES:
        row = {"section": "hooks", "case": f"{name} study --quick", "path": f"workbench study {name} --quick",
               "target": target, "unit": "s"}
        with tempfile.TemporaryDirectory(prefix="workbench-bench-") as tmp:
            got = run_fresh(["-m", "workbench", "study", name, "--quick", "--out", tmp, "--format", "csv",
                             *_scenario_args(scenario, tmp)], fresh_env(), 1800)
        rc, wall = got["exit_code"], got["wall_s"]
        rows.append({**row, "value": wall, "cpu_ms": got["cpu_s"] * 1e3, "met": rc == 0 and wall <= target,
                     "note": "fresh process, end to end" + ("" if rc == 0 else f"; exit {rc}: {got['tail']}")})
    return pd.DataFrame(rows)


def _scenario_args(scenario, tmp: str) -> list[str]:
    """``--scenario FILE`` for a subprocess when the bench runs a scenario other than the default."""
    if scenario is None or scenario == Scenario():
        return []
    path = Path(tmp) / "bench-scenario.toml"
    scenario.to_toml(path)
    return ["--scenario", str(path)]


def bench_tests(scenario, cfg: BenchConfig) -> pd.DataFrame:
    """Wall time of the fast test tier (one process) and of the full suite (``-n 2`` with
    pytest-xdist), ``--full`` only, as ``.ci/run`` runs them."""
    if not cfg.full or not IN_CHECKOUT:
        why = ("opt-in (--full); .ci/run runs both tiers" if not cfg.full else
               "the test suite lives in a checkout, and this workbench runs from an installed package")
        return pd.DataFrame([{"section": "tests", "case": c, "path": "pytest", "note": f"not measured: {why}"}
                             for c in ("fast tier (-m 'not slow')", "full suite")])
    env = fresh_env(OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1")
    rows = []
    for case, args in (("fast tier (-m 'not slow')", ["-m", "not slow"]), ("full suite", _xdist_args())):
        got = run_fresh(["-m", "pytest", "-q", "-p", "no:cacheprovider", *args], env, 1800)
        rows.append({**_row("tests", case, "pytest", got), "note": got["tail"]})
    return pd.DataFrame(rows)


def _xdist_args() -> list[str]:
    """``-n 2`` when pytest-xdist (an optional test dependency) is installed."""
    return ["-n", "2"] if importlib.util.find_spec("xdist") is not None else []


__all__ = ["COMMAND_IMPORTS", "CORE_IMPORTS", "HOOKS", "HOOK_STUDIES", "bench_commands", "bench_hooks",
           "bench_reproduce", "bench_tests"]
