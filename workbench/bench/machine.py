"""The machine a benchmark ran on, its clocks, and a baseline measured in the same run.

Two machines (or one machine at two loads) are compared by the ratios of the same run, never by
absolute times: every timing row carries ``x_baseline`` = its CPU time / the CPU time of
``baseline()``, a fixed workload of the two kinds of work the workbench does (numpy calls on
small arrays, where interpreter overhead dominates, and dense BLAS products), measured at the
start and at the end of the run.

CPU seconds are user + system time: ``time.process_time`` (every thread of this process) for
in-process rows, ``resource.getrusage(RUSAGE_CHILDREN)`` for a fresh process (the child and
every descendant it waited for, e.g. ``reproduce``'s worker pool). A shared machine inflates
wall time by the time other processes hold the core; CPU time only by what they do to caches
and clock rates, so CPU is the figure to compare.
"""

from __future__ import annotations

import os
import platform
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

#: The checkout's root (fresh processes start there, so ``python -m workbench`` runs its code).
ROOT = Path(__file__).resolve().parents[2]
#: Whether this package runs from a checkout (the committed results and the test suite live
#: there) rather than from an installed wheel.
IN_CHECKOUT = (ROOT / "pyproject.toml").is_file() and (ROOT / "benchmarks").is_dir()


def cpu_model() -> str:
    """The CPU's name from /proc/cpuinfo ('model name'), or platform.processor() elsewhere."""
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def blas_info() -> str:
    """numpy's BLAS as threadpoolctl sees it: library, version, kernel architecture, threads."""
    try:
        from threadpoolctl import threadpool_info  # optional dependency (scikit-learn's helper)
    except ImportError:
        return "unknown (threadpoolctl not installed)"
    libs = [i for i in threadpool_info() if i.get("user_api") == "blas"]
    if not libs:
        return "unknown (no BLAS loaded)"
    numpy_libs = [i for i in libs if "numpy" in str(i.get("filepath", ""))] or libs
    i = numpy_libs[0]
    return (f"{i.get('internal_api', '?')} {i.get('version', '?')}, kernel "
            f"{i.get('architecture', '?')}, {i.get('num_threads', '?')} thread(s)")


def load_average() -> tuple[float, float, float]:
    try:
        return os.getloadavg()
    except OSError:  # not on every platform
        return (float("nan"),) * 3


def _small_ops(reps: int = 400) -> None:
    """numpy calls on 270-vectors (the fast path's regime: call overhead, not arithmetic)."""
    rng = np.random.default_rng(0)
    M = rng.standard_normal((40, 270))
    v, lo, hi = rng.standard_normal(270), -np.ones(270), np.ones(270)
    idx = np.arange(0, 270, 7)
    for _ in range(reps):
        w = v - rng.standard_normal(40) @ M
        bool((w >= lo).all() and (w <= hi).all())
        w.take(idx).sum()
        np.concatenate((w, v)).reshape(20, 27)


def _blas(reps: int = 6) -> None:
    """Dense 300 x 300 products (the set-up and the certificates' regime)."""
    A = np.random.default_rng(1).standard_normal((300, 300))
    for _ in range(reps):
        A = (A @ A.T) / 300.0


def baseline(repeats: int = 5) -> dict[str, float]:
    """CPU milliseconds of the fixed reference workload (median of ``repeats``; ~20 ms each)."""
    small, blas = [], []
    for _ in range(repeats):
        c = time.process_time()
        _small_ops()
        small.append(time.process_time() - c)
        c = time.process_time()
        _blas()
        blas.append(time.process_time() - c)
    s, b = float(np.median(small)) * 1e3, float(np.median(blas)) * 1e3
    return {"small_ops_ms": s, "blas_ms": b, "total_ms": s + b}


def machine_info() -> dict[str, str]:
    """What the header of bench.md and the 'machine' rows state about where the run happened."""
    return {"cpu model": cpu_model(), "cores": str(os.cpu_count()), "blas": blas_info(),
            "OPENBLAS_NUM_THREADS": os.environ.get("OPENBLAS_NUM_THREADS", "unset"),
            "python": platform.python_version(), "numpy": np.__version__,
            "platform": platform.platform()}


def children_cpu() -> float:
    """User + system seconds of every waited-for child process so far (RUSAGE_CHILDREN)."""
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def run_fresh(args: list[str], env: dict[str, str], timeout: float) -> dict:
    """``python *args`` in a new interpreter from the checkout's root: wall seconds, CPU seconds
    of the child and its descendants, the exit code and the last line it printed."""
    c0, t0 = children_cpu(), time.perf_counter()
    try:
        p = subprocess.run([sys.executable, *args], env=env, capture_output=True, text=True,
                           timeout=timeout, cwd=str(ROOT))
        rc, tail = p.returncode, (p.stderr or p.stdout).strip().splitlines()[-1:] or [""]
    except subprocess.TimeoutExpired:
        rc, tail = -1, [f"timed out after {timeout:.0f} s"]
    wall = time.perf_counter() - t0
    return {"wall_s": wall, "cpu_s": children_cpu() - c0, "exit_code": rc, "tail": tail[0][:160]}


def fresh_env(**extra: str) -> dict[str, str]:
    """The environment of a benchmarked fresh process: one BLAS thread, no display."""
    return {**os.environ, "OPENBLAS_NUM_THREADS": os.environ.get("OPENBLAS_NUM_THREADS", "1"),
            "MPLBACKEND": "Agg", **extra}


__all__ = ["ROOT", "baseline", "blas_info", "children_cpu", "cpu_model", "fresh_env",
           "load_average", "machine_info", "run_fresh"]
