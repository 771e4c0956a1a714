"""Shared fixtures: the paper scenario and its design are computed once per session."""

import os
import pickle
import shutil
import tempfile
from pathlib import Path

try:
    import fcntl
except ImportError:  # not POSIX: each process computes its own copy
    fcntl = None
try:
    from xdist.scheduler import WorkStealingScheduling
except ImportError:  # no pytest-xdist: one process, nothing to schedule
    WorkStealingScheduling = None

os.environ.setdefault("MPLBACKEND", "Agg")
#: One scratch directory per test session, shared by every process of the session: pytest-xdist's
#: workers and the subprocesses and notebook kernels the tests start inherit it from the first
#: process (xdist's controller loads this file before it starts the workers). It holds the
#: on-disk certificate cache (``workbench.certificates.cache``, keyed by content and by the
#: source of the certificate code): it starts empty, so each session still computes what it
#: checks, but once, not once per process. Removed when the session that made it ends. The
#: cache's own tests point WORKBENCH_CACHE at their own temporary directory.
SESSION_DIR_ENV = "WORKBENCH_TEST_SESSION_DIR"
_OWN_SESSION_DIR = SESSION_DIR_ENV not in os.environ
if _OWN_SESSION_DIR:
    os.environ[SESSION_DIR_ENV] = tempfile.mkdtemp(prefix="workbench-tests-")
SESSION_DIR = Path(os.environ[SESSION_DIR_ENV])
os.environ["WORKBENCH_CACHE"] = str(SESSION_DIR / "cache")

import pytest

from workbench.paper.scenario import Scenario
from workbench.paper.design import design


#: The slow tier is the marker ``slow``, set on each test that runs the 12-state pipeline
#: (certificates, closed loops, studies, notebooks, reproduce) with ``@pytest.mark.slow`` on the
#: test itself, chosen from ``pytest --durations=0`` (>= 1 s on the shared 2-core machine). The
#: fast tier is ``-m "not slow"``; ``.ci/run`` runs both, each test once.


def pytest_unconfigure(config):
    if _OWN_SESSION_DIR:
        shutil.rmtree(SESSION_DIR, ignore_errors=True)


def computed_once(name: str, compute):
    """``compute()``, evaluated once per session however many xdist workers ask for it.

    For the module fixtures that compute the 12-state pipeline: load scheduling splits a module's
    tests over both workers, and each would compute the fixture. The first process to ask
    computes it and pickles it into ``SESSION_DIR`` under an exclusive lock; a process that asks
    meanwhile waits for it (it would have spent as long computing the same value) and then, like
    any later one, loads the pickle. ``name`` must identify the value within the session.
    """
    path = SESSION_DIR / f"{name}.pkl"
    if fcntl is None:
        return compute()
    with open(SESSION_DIR / f"{name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if path.exists():
            return pickle.loads(path.read_bytes())
        value = compute()
        tmp = path.with_suffix(".tmp")
        tmp.write_bytes(pickle.dumps(value))
        os.replace(tmp, path)
        return value


@pytest.fixture(scope="session")
def once():
    """``computed_once`` for module fixtures: ``once(name, compute)``."""
    return computed_once


@pytest.fixture
def cache_dir(tmp_path, monkeypatch):
    """A private on-disk certificate cache (``WORKBENCH_CACHE``) for one test; its entries dir."""
    from workbench.certificates import cache

    monkeypatch.setenv(cache.ENV, str(tmp_path))
    return tmp_path / "certificates"


@pytest.fixture(scope="session")
def session_dir() -> Path:
    """The session's shared scratch directory (see ``SESSION_DIR``)."""
    return SESSION_DIR


#: The longest tests of the slow tier (``--durations``, 10-30 s each on 2 cores), in the order
#: they start: first, so that the many short tests fill in around them on the other worker
#: (longest-processing-time-first; with a long test last, one worker idles while it runs).
LONG_FIRST = (
    "test_release.py::test_wheel_builds_passes_twine_and_runs_outside_the_checkout",
    "test_figures.py::test_reproduce_reruns_are_byte_identical_and_timings_stay_out",
    "test_notebooks.py::test_notebook_executes_and_its_stored_numbers_are_current",
    "test_paper_certificates.py::test_reproduce_exits_non_zero_and_says_why_when_solves_fail",
)


#: Tests that read a value another (long) test computes first (``computed_once``): they run
#: last, so that no worker waits on the lock while the other computes it.
LAST = (
    "test_figures.py::test_reproduce_writes_figures_and_machine_readable_tables",
    "test_figures.py::test_paper_figures_are_written",
)


def _long_rank(item) -> int:
    path, _, name = item.nodeid.partition("::")
    key = f"{path.rsplit('/', 1)[-1]}::{name.split('[')[0]}"
    if key in LAST:
        return len(LONG_FIRST) + 1
    return LONG_FIRST.index(key) if key in LONG_FIRST else len(LONG_FIRST)


def pytest_collection_modifyitems(config, items):
    items.sort(key=_long_rank)  # stable: the rest keep their order


if WorkStealingScheduling is not None:
    def pytest_xdist_make_scheduler(config, log):
        """Work stealing instead of xdist's default load scheduling (``-n 2`` alone): a worker
        that runs out takes half of the other's queue, so the long tests placed first
        (``LONG_FIRST``) spread over both workers. An explicit ``--dist`` mode is kept."""
        if config.getoption("dist") != "load":
            return None
        return WorkStealingScheduling(config, log)


@pytest.fixture(scope="session")
def scenario() -> Scenario:
    return Scenario()


@pytest.fixture(scope="session")
def paper_design(scenario):
    return design(scenario)
