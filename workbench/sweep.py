"""Sweep runner: a grid of scenario overrides × job options × seeds, run on any executor.

A sweep is data (a ``SweepSpec``, from a dict or a TOML file). It expands to the Cartesian
product

    configurations = (scenario grid) × (option grid) × (explicit points) × (seeds),

each a ``Config`` identified by ``key`` = SHA-256 of the canonical JSON of the *full*
configuration (job, every field of the resolved ``Scenario``, options, seed). A job is a
picklable, importable function ``job(scenario, options) -> {metric: scalar}``; the seed is
``scenario.seed``. Jobs run on a ``concurrent.futures`` executor: in-process for
``workers=1``, a ``ProcessPoolExecutor`` for ``workers>1``, or a Dask ``distributed`` cluster
when a scheduler address is given.

Every finished row is written at once, atomically, as ``<out>/<name>/parts/<key>.json``; a
sweep that is killed and restarted skips the keys already on disk and loses none. A job that
raises is recorded as a row (``status='error'``, ``error=<message>``) and never stops the
sweep; a broken executor stops it with the finished rows kept. The consolidated table
(``table.parquet`` and ``table.csv``) has one row per configuration, in configuration order,
and each row carries the full configuration and the code version. No wall-clock time enters
a row, so two runs with the same seeds give identical rows.
"""

from __future__ import annotations

import concurrent.futures as cf
import ctypes
import hashlib
import importlib
import math
import os
import re
import signal
import subprocess
import sys
import threading
from dataclasses import dataclass, field, fields
from functools import lru_cache
from itertools import product
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping, Sequence

import numpy as np
import pandas as pd
from tqdm.auto import tqdm

from . import __version__, jsonio
from .outputs import (
    Interrupted,
    OutputError,
    RunStopped,
    atomic_write,
    atomic_write_text,
)
from .paper.scenario import FLAT as SCENARIO_FLAT
from .paper.scenario import KEY_STABLE_DEFAULTS, Scenario, read_toml

Job = Callable[[Scenario, Mapping[str, Any]], Mapping[str, Any]]

#: Dask settings for workers that run long, CPU-bound tasks (closed loops, LMIs). Dask's defaults
#: suit short tasks watched on a dashboard: a stack-sampling profiler every 10 ms and an
#: event-loop tick every 20 ms, each taking the GIL from the task's thread. On a 1-worker
#: LocalCluster running 100 closed loops per task, the task ran at 5.7 runs/s with the
#: defaults, 7.4 with the profiler off and 7.3-8.8 with the ticks slowed as well, against
#: 8.2-9.7 for the same loops on the worker's main thread (``client.run``). Use it as
#: ``dask.config.set(DASK_CPU_BOUND)`` around ``LocalCluster(...)``, or, for ``dask worker``
#: processes, as the environment variables in ``DASK_CPU_BOUND_ENV``.
DASK_CPU_BOUND: dict[str, Any] = {
    "distributed.worker.profile.enabled": False,
    "distributed.admin.tick.interval": "1s",
    "distributed.admin.system-monitor.interval": "5s",
    "distributed.worker.memory.monitor-interval": "1s",
}
DASK_CPU_BOUND_ENV: dict[str, str] = {
    "DASK_" + key.upper().replace(".", "__").replace("-", "_"): str(value)
    for key, value in DASK_CPU_BOUND.items()
}

#: Columns the runner owns; a job's metrics must not reuse these names.
RESERVED = ("key", "sweep", "label", "job", "seed", "status", "error", "code_version", "code_hash",
            "git_commit")
SCENARIO_PREFIX = "scenario."
OPTION_PREFIX = "option."
_SCENARIO_FIELDS = frozenset(SCENARIO_FLAT)
#: Matched with ``fullmatch`` (``$`` would also accept a trailing newline).
_NAME_RE = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]*")
_JOB_RE = re.compile(r"[A-Za-z_][\w.]*:[A-Za-z_]\w*")

#: The job of every study of ``workbench.studies``, as data: a sweep may name these without
#: ``allow_import`` from plain Python, before (or without) ``workbench.studies`` being imported.
#: The runner never imports the studies above it (tests/tools/test_architecture.py); the studies'
#: table ``workbench.studies.MODULES`` must match this one (tests/tools/test_sweep.py checks it).
STUDY_JOBS: frozenset[str] = frozenset(
    f"workbench.studies.{module}:job" for module in (
        "delay_bound", "disturbance_model", "monte_carlo", "conservatism", "certified_delay",
        "tube_codesign"))

#: Further jobs a sweep may name without ``allow_import`` (``register_job``). Anything else is
#: an arbitrary import, refused unless asked for explicitly.
REGISTERED_JOBS: set[str] = set()


def registered_jobs() -> set[str]:
    """The jobs a sweep runs without ``allow_import``: ``STUDY_JOBS`` and any ``register_job``
    accepted."""
    return set(STUDY_JOBS) | REGISTERED_JOBS


def register_job(job: str | Callable) -> str:
    """Accept ``job`` ('module:function' or the function) in sweeps without ``allow_import``."""
    path = job if isinstance(job, str) else job_path(job)
    REGISTERED_JOBS.add(path)
    return path


# --------------------------------------------------------------------------- configuration

def _seed_range(seeds: Mapping[str, Any]) -> range:
    extra = sorted(set(seeds) - {"start", "count"})
    if extra:
        raise ValueError(f"SweepSpec.seeds: unknown keys {extra} (allowed: start, count)")
    if "count" not in seeds:
        raise ValueError("SweepSpec.seeds.count: missing; write seeds = {start = 0, count = N}")
    vals = {"start": seeds.get("start", 0), "count": seeds["count"]}
    for k, v in vals.items():
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < (1 if k == "count" else 0):
            raise ValueError(f"SweepSpec.seeds.{k}: expected an integer >= "
                             f"{1 if k == 'count' else 0}, got {v!r}")
    return range(int(vals["start"]), int(vals["start"]) + int(vals["count"]))


def _plain(value: Any) -> Any:
    """JSON-ready copy: tuples/arrays → lists, numpy scalars → Python scalars."""
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple, np.ndarray)):
        return [_plain(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    return value


def _canonical(value: Any) -> str:
    # tagged: inf and nan stay distinct (and distinct from None) in keys and cells
    return jsonio.dumps(_plain(value), sort_keys=True, separators=(",", ":"), tag=True)


@dataclass(frozen=True)
class Config:
    """One point of a sweep: the job, the scenario overrides, the job options and the seed."""

    job: str
    scenario: Mapping[str, Any]
    options: Mapping[str, Any]
    seed: int
    label: str = ""

    def resolved(self) -> Scenario:
        """The full scenario this configuration runs (overrides on the defaults, seed set)."""
        return Scenario(**dict(self.scenario), seed=self.seed)

    @property
    def key(self) -> str:
        """Hash of the full configuration; independent of the label and of the code version."""
        scen = self.resolved().to_dict()
        for k, default in KEY_STABLE_DEFAULTS.items():  # fields newer than the stored keys
            if scen.get(k) == default:
                del scen[k]
        full = {"job": self.job, "scenario": scen,
                "options": dict(self.options), "seed": self.seed}
        return hashlib.sha256(_canonical(full).encode()).hexdigest()[:20]


def _axes(where: str, grid: Mapping[str, Any]) -> dict[str, list]:
    out = {}
    for name, values in dict(grid).items():
        if isinstance(values, (str, bytes)) or not isinstance(values, Iterable):
            raise ValueError(f"SweepSpec.{where}[{name!r}]: expected a list of values, got {values!r}")
        values = list(values)
        if not values:
            raise ValueError(f"SweepSpec.{where}[{name!r}]: the list of values is empty")
        out[str(name)] = values
    return out


def _check_scenario_names(where: str, names: Iterable[str]) -> None:
    unknown = sorted(set(names) - _SCENARIO_FIELDS)
    if unknown:
        raise ValueError(f"SweepSpec.{where}: {unknown} are not Scenario fields "
                         f"(job options go in 'options' / 'option_grid')")
    if "seed" in set(names):
        raise ValueError(f"SweepSpec.{where}: set seeds with SweepSpec.seeds, not as a scenario override")


@dataclass(frozen=True)
class SweepSpec:
    """A sweep described as data.

    ``scenario`` / ``options`` are fixed overrides; ``grid`` (scenario fields) and
    ``option_grid`` (job options) are axes of the Cartesian product; ``points`` is an optional
    explicit axis of ``{"label", "scenario", "options"}`` bundles for non-Cartesian designs;
    ``seeds`` is the innermost axis.
    """

    name: str
    job: str
    seeds: tuple[int, ...] = (0,)
    scenario: Mapping[str, Any] = field(default_factory=dict)
    grid: Mapping[str, Sequence[Any]] = field(default_factory=dict)
    options: Mapping[str, Any] = field(default_factory=dict)
    option_grid: Mapping[str, Sequence[Any]] = field(default_factory=dict)
    points: tuple[Mapping[str, Any], ...] = ()

    def __post_init__(self) -> None:
        set_ = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731  (frozen dataclass)
        if not isinstance(self.name, str) or not _NAME_RE.fullmatch(self.name):
            raise ValueError(f"SweepSpec.name: {self.name!r} must be a non-empty file-name-safe "
                             f"string (letters, digits, '_', '-', '.')")
        if not callable(self.job) and not (isinstance(self.job, str) and _JOB_RE.fullmatch(self.job)):
            raise ValueError(f"SweepSpec.job: {self.job!r} must be 'package.module:function'")
        if callable(self.job):
            set_("job", job_path(self.job))
        seeds = self.seeds
        if isinstance(seeds, Mapping):  # {start = 0, count = 500}
            seeds = _seed_range(seeds)
        if isinstance(seeds, (str, bytes)) or not isinstance(seeds, Iterable):
            raise ValueError(f"SweepSpec.seeds: expected a list of integers or {{start, count}}, "
                             f"got {seeds!r}")
        seeds = tuple(seeds)
        if not seeds or any(isinstance(s, bool) or not isinstance(s, (int, np.integer)) or s < 0
                            for s in seeds):
            raise ValueError(f"SweepSpec.seeds: expected a non-empty list of integers >= 0, got {seeds!r}")
        if len(set(seeds)) != len(seeds):
            raise ValueError("SweepSpec.seeds: seeds must be distinct")
        set_("seeds", tuple(int(s) for s in seeds))
        set_("scenario", dict(self.scenario))
        set_("options", dict(self.options))
        set_("grid", _axes("grid", self.grid))
        set_("option_grid", _axes("option_grid", self.option_grid))
        _check_scenario_names("scenario", self.scenario)
        _check_scenario_names("grid", self.grid)
        clash = sorted(set(self.options) & set(self.option_grid))
        if clash:
            raise ValueError(f"SweepSpec.option_grid: {clash} are also fixed in 'options'")
        points = []
        for i, p in enumerate(self.points):
            extra = set(p) - {"label", "scenario", "options"}
            if extra:
                raise ValueError(f"SweepSpec.points[{i}]: unknown keys {sorted(extra)} "
                                 f"(allowed: label, scenario, options)")
            _check_scenario_names(f"points[{i}].scenario", p.get("scenario", {}))
            points.append({"label": str(p.get("label", "")), "scenario": dict(p.get("scenario", {})),
                           "options": dict(p.get("options", {}))})
        set_("points", tuple(points))

    # --- construction from data ---
    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> "SweepSpec":
        if not isinstance(data, Mapping):
            raise ValueError(f"SweepSpec: expected a table of fields, got {type(data).__name__}")
        for k in ("scenario", "grid", "options", "option_grid"):
            if k in data and not isinstance(data[k], Mapping):
                raise ValueError(f"SweepSpec.{k}: expected a table, got {data[k]!r}")
        if "points" in data and (isinstance(data["points"], (str, bytes, Mapping))
                                 or not isinstance(data["points"], Iterable)
                                 or not all(isinstance(p, Mapping) for p in data["points"])):
            raise ValueError("SweepSpec.points: expected a list of tables "
                             "({label, scenario, options})")
        unknown = set(data) - {f.name for f in fields(cls)}
        if unknown:
            raise ValueError(f"SweepSpec has no field(s) {sorted(unknown)}")
        data = dict(data)
        if "points" in data:
            data["points"] = tuple(data["points"])
        return cls(**data)

    @classmethod
    def from_toml(cls, path: str | Path) -> "SweepSpec":
        return cls.from_dict(read_toml(path, "sweep file"))

    def to_dict(self) -> dict[str, Any]:
        return _plain({f.name: getattr(self, f.name) for f in fields(self)})

    # --- expansion ---
    def configurations(self) -> list[Config]:
        """Every configuration, in a fixed order; validated (bad overrides raise here)."""
        g_names, o_names = list(self.grid), list(self.option_grid)
        points = self.points or ({"label": "", "scenario": {}, "options": {}},)
        out: list[Config] = []
        for g_vals in product(*self.grid.values()):
            for o_vals in product(*self.option_grid.values()):
                for p in points:
                    scen = {**self.scenario, **dict(zip(g_names, g_vals)), **p["scenario"]}
                    opts = {**self.options, **dict(zip(o_names, o_vals)), **p["options"]}
                    for seed in self.seeds:
                        out.append(Config(job=self.job, scenario=_plain(scen), options=_plain(opts),
                                          seed=seed, label=p["label"]))
        keys: dict[str, Config] = {}
        for c in out:
            try:
                k = c.key
            except ValueError as exc:
                raise ValueError(f"SweepSpec {self.name!r}: configuration {dict(c.scenario)} is "
                                 f"invalid: {exc}") from None
            if k in keys:
                raise ValueError(f"SweepSpec {self.name!r}: two points give the same configuration "
                                 f"({dict(c.scenario)}, {dict(c.options)}, seed {c.seed}); "
                                 f"remove the duplicate")
            keys[k] = c
        return out


# --------------------------------------------------------------------------- jobs and rows

def job_path(fn: Callable) -> str:
    """'module:function' for an importable top-level function (what the spec and rows record)."""
    mod, name = getattr(fn, "__module__", None), getattr(fn, "__qualname__", "")
    if not mod or "." in name or "<" in name or mod == "__main__":
        raise ValueError(f"SweepSpec.job: {fn!r} must be a top-level function of an importable "
                         f"module (workers import it by name)")
    return f"{mod}:{name}"


def resolve_job(path: str) -> Job:
    mod, _, name = path.partition(":")
    try:
        fn = getattr(importlib.import_module(mod), name)
    except (ImportError, AttributeError) as exc:
        raise ValueError(f"SweepSpec.job: cannot import {path!r}: {exc}") from None
    if not callable(fn):
        raise ValueError(f"SweepSpec.job: {path!r} is not callable")
    return fn


@lru_cache(maxsize=1)
def code_version() -> tuple[str, str]:
    """(workbench.__version__, git commit of the package with '+dirty' for local edits, or '')."""
    here = Path(__file__).resolve().parent
    try:
        head = subprocess.run(["git", "-C", str(here), "rev-parse", "--short=12", "HEAD"],
                              capture_output=True, text=True, timeout=10, check=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(here), "status", "--porcelain",
                                "--untracked-files=no", "--", str(here)],
                               capture_output=True, text=True, timeout=10, check=True).stdout.strip()
        return __version__, head + ("+dirty" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        return __version__, ""


@lru_cache(maxsize=1)
def code_hash() -> str:
    """SHA-256 (first 16 hex digits) of the source of the whole ``workbench`` package: a job's
    rows depend on any of it, so a change anywhere makes a new code version of the rows (the
    certificate cache hashes its part the same way, ``workbench.certificates.cache``)."""
    root = Path(__file__).resolve().parent
    h = hashlib.sha256()
    for f in sorted(root.rglob("*.py")):
        h.update(f.relative_to(root).as_posix().encode())
        h.update(b"\0")
        h.update(f.read_bytes())
    return h.hexdigest()[:16]


def _row_version(row: Mapping[str, Any]) -> str:
    return f"{row.get('code_version')}+{row.get('code_hash') or 'unhashed'}"


def _scalar(name: str, v: Any) -> Any:
    if isinstance(v, np.generic):
        v = v.item()
    if v is None or isinstance(v, (bool, int, str)):
        return v
    if isinstance(v, float):
        return v
    raise TypeError(f"metric {name!r} is a {type(v).__name__}; jobs must return scalars "
                    f"(float, int, bool, str or None)")


def config_columns(config: Config) -> dict[str, Any]:
    """The configuration part of a row: every scenario field and every option, flattened."""
    row: dict[str, Any] = {}
    for k, v in config.resolved().to_dict().items():
        row[SCENARIO_PREFIX + k] = _canonical(v) if isinstance(v, list) else v
    for k, v in sorted(config.options.items()):
        row[OPTION_PREFIX + k] = _canonical(v) if isinstance(v, (list, dict)) else v
    return row


def run_config(config: Config, sweep: str = "", version: tuple[str, str] | None = None,
               source: str | None = None) -> dict[str, Any]:
    """Run one configuration and return its row (a job error becomes an error row)."""
    version = version or code_version()
    source = source or code_hash()
    row: dict[str, Any] = {"key": config.key, "sweep": sweep, "label": config.label,
                           "job": config.job, "seed": config.seed}
    row.update(config_columns(config))
    try:
        metrics = resolve_job(config.job)(config.resolved(), dict(config.options))
        if not isinstance(metrics, Mapping):
            raise TypeError(f"job returned {type(metrics).__name__}, expected a dict of metrics")
        clean = {}
        for k, v in metrics.items():
            k = str(k)
            if k in RESERVED or k.startswith((SCENARIO_PREFIX, OPTION_PREFIX)):
                raise ValueError(f"metric name {k!r} is reserved by the sweep runner")
            clean[k] = _scalar(k, v)
        row.update(clean)
        row.update(status="ok", error="")
    except Exception as exc:  # noqa: BLE001  (a failing job is data, not a crash)
        row.update(status="error", error=f"{type(exc).__name__}: {exc}")
    row.update(code_version=version[0], code_hash=source, git_commit=version[1])
    return row


# --------------------------------------------------------------------------- storage

def sweep_dir(out_dir: str | Path, name: str) -> Path:
    return Path(out_dir) / name


def _write_json(tmp: Path, row: Mapping[str, Any]) -> None:
    with open(tmp, "w") as fh:
        fh.write(jsonio.dumps(row, tag=True))  # tagged: an inf metric reads back as inf
        fh.flush()
        os.fsync(fh.fileno())


def _write_part(parts: Path, row: Mapping[str, Any]) -> None:
    """Atomic (unique temporary name, then ``os.replace``): a killed writer leaves at most a
    '.tmp' file, which readers ignore; a failed write (disk full) leaves nothing."""
    atomic_write(parts / f"{row['key']}.json", lambda tmp: _write_json(tmp, row))


def _load_part(path: Path) -> dict | None:
    """The row stored in ``path``, or None when it is empty, corrupt or not this key's row."""
    try:
        with open(path) as fh:
            row = jsonio.loads(fh.read())
    except (OSError, ValueError):
        return None
    return row if isinstance(row, dict) and row.get("key") == path.stem else None


def _set_aside(path: Path, reason: str) -> None:
    """Rename a corrupt part out of the way (kept for inspection) and say so on stderr."""
    n, target = 0, path.with_name(path.name + ".corrupt")
    while target.exists():
        n += 1
        target = path.with_name(f"{path.name}.corrupt{n}")
    try:
        os.replace(path, target)
        kept = f"set aside as {target.name}"
    except OSError:
        kept = "could not be set aside"
    print(f"# sweep: {path} is {reason}; {kept}; its configuration runs again", file=sys.stderr)


def _valid_parts(parts: Path) -> dict[str, dict]:
    """key -> row of every readable part; empty or corrupt ones are set aside (named on stderr)."""
    out: dict[str, dict] = {}
    if not parts.is_dir():
        return out
    for p in sorted(parts.glob("*.json")):
        row = _load_part(p)
        if row is None:
            _set_aside(p, "empty or corrupt" if p.exists() else "missing")
        else:
            out[p.stem] = row
    return out


def finished_keys(out_dir: str | Path, name: str) -> set[str]:
    """Keys of the rows on disk (corrupt parts are set aside and do not count)."""
    return set(_valid_parts(sweep_dir(out_dir, name) / "parts"))


def _read_parts(parts: Path, keys: Sequence[str]) -> list[dict]:
    rows = []
    for k in keys:
        p = parts / f"{k}.json"
        if p.exists():
            row = _load_part(p)
            if row is None:
                _set_aside(p, "empty or corrupt")
            else:
                rows.append(row)
    return rows


def _keys_digest(keys: Iterable[str]) -> str:
    return hashlib.sha256("\n".join(keys).encode()).hexdigest()


def _read_spec(where: Path) -> dict | None:
    try:
        doc = jsonio.loads((where / "spec.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return doc if isinstance(doc, dict) else None


def load_table(out_dir: str | Path, name: str) -> pd.DataFrame:
    """The consolidated table of a finished sweep (``table.parquet``).

    A ``ValueError`` when the table does not hold exactly the configurations ``spec.json``
    describes (a rerun, e.g. with more seeds, stopped before it wrote the new table): the
    table is stale or incomplete, and rerunning the sweep completes it."""
    where = sweep_dir(out_dir, name)
    path = where / "table.parquet"
    if not path.exists():
        raise ValueError(f"no sweep table at {path}; run the sweep first")
    table = pd.read_parquet(path)
    spec = _read_spec(where) or {}
    expected = spec.get("run", {}).get("keys_sha256") if isinstance(spec.get("run"), dict) else None
    if expected is not None and ("key" not in table.columns
                                 or _keys_digest(map(str, table["key"])) != expected):
        n = spec["run"].get("configurations", "?")
        raise ValueError(f"{path} is stale or incomplete: {where / 'spec.json'} describes {n} "
                         f"configurations, the table holds {len(table)} rows of another set "
                         f"(a run of the sweep stopped before it wrote its table); rerun the "
                         f"sweep to complete it")
    return table


def _homogenise(df: pd.DataFrame) -> pd.DataFrame:
    """Columns mixing Python types (e.g. an option that is a bool in one row and a string in
    another) become JSON strings, so the parquet schema is one type per column."""
    for c in df.columns:
        if df[c].dtype != object:
            continue
        kinds = {type(v) for v in df[c] if v is not None and not (isinstance(v, float) and math.isnan(v))}
        if len(kinds - {int, float}) > 1 or (kinds - {int, float} and kinds & {int, float}):
            df[c] = [None if v is None else (v if isinstance(v, str) else _canonical(v)) for v in df[c]]
    return df


def _consolidate(rows: list[dict], where: Path) -> pd.DataFrame:
    df = _homogenise(pd.DataFrame(rows))
    front = [c for c in RESERVED if c in df.columns]
    conf = [c for c in df.columns if c.startswith((SCENARIO_PREFIX, OPTION_PREFIX))]
    metrics = [c for c in df.columns if c not in front and c not in conf]
    df = df[front[:5] + metrics + front[5:] + conf].reset_index(drop=True)
    # unique temporary names: two runs consolidating the same directory cannot collide
    atomic_write(where / "table.parquet", lambda tmp: df.to_parquet(tmp, index=False))
    atomic_write(where / "table.csv", lambda tmp: df.to_csv(tmp, index=False))
    return df


# --------------------------------------------------------------------------- running

@dataclass(frozen=True)
class SweepResult:
    """A finished sweep: the table (one row per configuration) and what this call did."""

    table: pd.DataFrame
    path: Path
    ran: int
    """Configurations executed by this call."""
    skipped: int
    """Configurations already on disk from an earlier (possibly killed) run."""

    @property
    def errors(self) -> int:
        return int((self.table["status"] != "ok").sum())


#: Seconds between a worker's checks that the process which started it is still alive.
WATCHDOG_PERIOD = 0.5


def _worker_init(parent_pid: int) -> None:
    """In each local worker process: leave Ctrl-C to the parent (which stops the sweep and says
    what was kept), and exit as soon as the parent dies, even by SIGKILL: PR_SET_PDEATHSIG on
    Linux, and a watchdog thread polling ``os.getppid()`` everywhere."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if sys.platform.startswith("linux") and os.getppid() == parent_pid:
        try:
            ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG = 1
        except (OSError, AttributeError):  # pragma: no cover
            pass
    started_by = os.getppid()

    def watch() -> None:
        while True:
            if os.getppid() != started_by:  # re-parented: the parent is gone
                os._exit(70)
            threading.Event().wait(WATCHDOG_PERIOD)

    threading.Thread(target=watch, name="workbench-parent-watchdog", daemon=True).start()


def _kill_pool(ex: cf.ProcessPoolExecutor) -> None:
    """Stop at once (Ctrl-C): cancel what is queued, terminate running workers."""
    for proc in list(getattr(ex, "_processes", {}).values()):
        try:
            proc.terminate()
        except (OSError, ValueError):  # pragma: no cover
            pass
    ex.shutdown(wait=False, cancel_futures=True)


def _make_executor(workers: int, scheduler: Any) -> tuple[cf.Executor | None, Callable[[], None]]:
    if scheduler is not None:
        try:
            from distributed import Client  # optional dependency (extra 'distributed')
        except ImportError:  # pragma: no cover
            raise ValueError("scheduler: the Dask 'distributed' package is not installed "
                             "(pip install 'dask[distributed]')") from None
        if isinstance(scheduler, Client):
            client = scheduler
        else:
            try:
                client = Client(scheduler, timeout=15)
            except (OSError, TimeoutError, ValueError, TypeError) as exc:
                raise ValueError(f"scheduler: cannot connect to {scheduler!r} ({exc}); start one "
                                 f"with `dask scheduler` and pass its tcp://host:port") from None
        ex = client.get_executor(pure=False)
        return ex, (lambda: None) if client is scheduler else client.close
    if workers <= 1:
        return None, lambda: None
    ex = cf.ProcessPoolExecutor(max_workers=workers, initializer=_worker_init,
                                initargs=(os.getpid(),))
    return ex, lambda: ex.shutdown(wait=True, cancel_futures=True)


def run_sweep(spec: SweepSpec | Mapping[str, Any] | str | Path, out_dir: str | Path = "results", *,
              workers: int = 1, scheduler: Any = None, progress: bool = True,
              retry_errors: bool = False, allow_import: bool = False) -> SweepResult:
    """Run every configuration not already on disk, then write the consolidated table.

    ``workers=1`` runs in this process; ``workers>1`` uses local processes; ``scheduler`` (a
    Dask address such as ``tcp://host:8786``, or a ``distributed.Client``) uses that cluster,
    whose workers must be able to import the job. ``retry_errors`` re-runs rows that
    previously ended with ``status='error'``. Only the registered study jobs
    (``registered_jobs()``) run by default; any other job is an arbitrary import and needs
    ``allow_import=True``, and the run records it (``spec.json`` → ``imported_job``, stderr).

    Ctrl-C raises ``Interrupted`` and a failed write (disk full) ``OutputError``; a broken
    executor ``RunStopped``. Each message says how many rows are kept; rerunning resumes.
    """
    if isinstance(spec, (str, Path)):
        spec = SweepSpec.from_toml(spec)
    elif not isinstance(spec, SweepSpec):
        spec = SweepSpec.from_dict(spec)
    if isinstance(workers, bool) or not isinstance(workers, (int, np.integer)) or workers < 1:
        raise ValueError(f"workers: expected an integer >= 1, got {workers!r}")
    cpus = os.cpu_count() or 1
    if scheduler is None and workers > cpus:  # a Dask cluster keeps its own sizing
        raise ValueError(f"--workers {workers}: more than the {cpus} CPUs of this machine (a "
                         f"local pool starts one process per worker); pass --workers {cpus} or "
                         f"fewer, or a Dask --scheduler for a larger cluster")
    allowed = registered_jobs()
    imported = spec.job not in allowed
    if imported and not allow_import:
        raise ValueError(f"SweepSpec.job: {spec.job!r} is not a registered study job "
                         f"({sorted(allowed)}); importing and running any other "
                         f"function needs an explicit --allow-import (allow_import=True)")
    configs = spec.configurations()
    resolve_job(spec.job)  # fail before any work if the job cannot be imported
    where = sweep_dir(out_dir, spec.name)
    parts = where / "parts"
    version, source = code_version(), code_hash()
    mine = f"{version[0]}+{source}"
    on_disk = _valid_parts(parts)
    foreign = sorted({_row_version(r) for r in on_disk.values()} - {mine})
    before = (_read_spec(where) or {}).get("run")
    if isinstance(before, dict) and before.get("code") not in (None, mine):
        foreign = sorted(set(foreign) | {str(before["code"])})
    if foreign:
        n = sum(_row_version(r) != mine for r in on_disk.values())
        raise ValueError(f"sweep {spec.name!r}: {where} holds {n} rows of another code version "
                         f"({', '.join(foreign)}; this code is {mine}), and rows of two versions "
                         f"are never mixed in one table: pass a new --out, or delete {where} to "
                         f"recompute them")
    parts.mkdir(parents=True, exist_ok=True)
    keys = [c.key for c in configs]
    record = spec.to_dict()
    # what the table will hold once this run finishes: load_table compares (a killed run leaves
    # a table that does not match, and says so)
    record["run"] = {"code": mine, "configurations": len(keys), "keys_sha256": _keys_digest(keys)}
    if imported:
        record["imported_job"] = spec.job
        print(f"# sweep {spec.name!r}: imported job {spec.job!r} (allowed explicitly)",
              file=sys.stderr)
    atomic_write_text(where / "spec.json", jsonio.dumps(record, indent=2, sort_keys=True, tag=True))

    done = set(on_disk)
    if retry_errors:
        done -= {r["key"] for r in _read_parts(parts, sorted(done & set(keys)))
                 if r.get("status") != "ok"}
    todo = [c for c, k in zip(configs, keys) if k not in done]


    def kept() -> str:
        n = len(set(keys) & set(_valid_parts(parts)))
        return f"{n} of {len(keys)} rows kept in {parts}"

    # a local pool starts at most one process per configuration to run
    executor, close = (_make_executor(min(int(workers), len(todo)), scheduler) if todo
                       else (None, lambda: None))
    bar = tqdm(total=len(configs), initial=len(configs) - len(todo), desc=spec.name,
               unit="run", disable=not progress, leave=False)
    try:
        if executor is None:
            for c in todo:
                _write_part(parts, run_config(c, spec.name, version, source))
                bar.update()
        else:
            futures = [executor.submit(run_config, c, spec.name, version, source) for c in todo]
            for fut in cf.as_completed(futures):
                try:
                    row = fut.result()
                except Exception as exc:  # the executor broke, not the job: keep rows, stop
                    raise RunStopped(f"sweep {spec.name!r} stopped by its executor "
                                     f"({type(exc).__name__}: {exc}); {kept()}; "
                                     f"rerun to resume") from exc
                _write_part(parts, row)
                bar.update()
    except KeyboardInterrupt:
        if isinstance(executor, cf.ProcessPoolExecutor):
            _kill_pool(executor)
            close = lambda: None  # noqa: E731  (already stopped)
        raise Interrupted(f"interrupted; {kept()}; rerun to resume") from None
    except OSError as exc:
        raise OutputError(f"sweep {spec.name!r}: cannot write a row ({exc.strerror or exc}); "
                          f"{kept()}; rerun to resume", exc.errno) from None
    finally:
        bar.close()
        close()
    rows = _read_parts(parts, keys)
    if len(rows) != len(keys):  # a part vanished or was corrupted under us
        raise RunStopped(f"sweep {spec.name!r}: {len(keys) - len(rows)} rows missing in {parts}; "
                         f"rerun to compute them")
    try:
        table = _consolidate(rows, where)
    except OSError as exc:
        raise OutputError(f"sweep {spec.name!r}: cannot write the table in {where} "
                          f"({exc.strerror or exc}); every row is kept in {parts}; rerun to "
                          f"write it", exc.errno) from None
    return SweepResult(table=table, path=where / "table.parquet", ran=len(todo),
                       skipped=len(configs) - len(todo))


def metric_columns(table: pd.DataFrame) -> list[str]:
    """Columns a job produced (everything that is neither bookkeeping nor configuration)."""
    return [c for c in table.columns if c not in RESERVED
            and not c.startswith((SCENARIO_PREFIX, OPTION_PREFIX))]


__all__ = [
    "Config", "Job", "REGISTERED_JOBS", "STUDY_JOBS", "registered_jobs", "SweepResult", "SweepSpec",
    "code_hash", "code_version",
    "config_columns", "finished_keys", "job_path", "load_table", "metric_columns",
    "register_job", "resolve_job", "run_config", "run_sweep", "sweep_dir",
]
