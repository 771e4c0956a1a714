"""What every section shares: the run's configuration, per-step statistics, quiet solvers, and
the clocks of one measured block (wall and CPU seconds side by side)."""

from __future__ import annotations

import time
import warnings
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Iterator

import numpy as np

HORIZONS = (15, 30, 45, 90, 180)


@dataclass(frozen=True)
class BenchConfig:
    """What to run: ``quick`` shortens every section (one replay, fewer horizons and runs)."""

    quick: bool = False
    full: bool = False
    """Opt-in long cases: the 10,000-run Dask Monte Carlo and the test-suite timings."""

    @property
    def steps(self) -> int | None:
        """Closed-loop steps whose QPs ``solve`` replays: the scenario's (150) in every mode.

        ``--quick`` once replayed only the first 40, and the first 29 QPs of the certified tube
        have an active input bound: its median was then an active-bound step (0.146 ms) where
        the full run's, over 150 steps with 121 unconstrained, is an unconstrained one (0.020
        ms). Both modes now time the same QPs; ``--quick`` replays them once instead of 3 times.
        """
        return None

    @property
    def horizons(self) -> tuple[int, ...]:
        return (15, 45, 90) if self.quick else HORIZONS

    @property
    def scaling_steps(self) -> int:
        return 20 if self.quick else 60

    @property
    def repeats(self) -> int:
        """Replays per solver path (each step's minimum kept)."""
        return 3

    @property
    def replay_budget_s(self) -> float | None:
        """``--quick``: no further replay of a path once its replays took this long, so the
        fast path and the direct solvers (well under a second a replay) are replayed 3 times
        as in the full run, the same statistic, and the cvxpy paths (3-30 ms a step) once."""
        return 1.0 if self.quick else None

    @property
    def mc_runs(self) -> int:
        """Runs of the 1-worker Monte Carlo rate (the single-process reference)."""
        return 8 if self.quick else 100

    @property
    def mc_runs_2(self) -> int:
        """Runs with 2 local workers: the 1000 asked for, measured, except with ``quick``."""
        return 24 if self.quick else 1000

    @property
    def dask_runs(self) -> int:
        """Runs on a Dask LocalCluster of 2 workers: 10,000 with ``full``, else a smaller count."""
        return 10000 if self.full else (40 if self.quick else 400)

    @property
    def loop_repeats(self) -> int:
        return 1 if self.quick else 3


# ---------------------------------------------------------------------- timing helpers
def _stats_ms(times: list[float] | np.ndarray) -> dict[str, float]:
    t = np.asarray(times, float) * 1e3
    return {"n": int(t.size), "median_ms": float(np.median(t)), "p90_ms": float(np.percentile(t, 90)),
            "max_ms": float(t.max())}


@contextmanager
def _quiet() -> Iterator[None]:
    """Solver and cvxpy warnings off (statuses are checked instead)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        yield



@contextmanager
def clocks() -> Iterator[dict[str, float]]:
    """Wall (``perf_counter``) and CPU (``process_time``: user + system, every thread of this
    process) seconds of the block, in the dict yielded (filled when the block ends)."""
    out: dict[str, float] = {}
    c, t = time.process_time(), time.perf_counter()
    try:
        yield out
    finally:
        out["wall_s"] = time.perf_counter() - t
        out["cpu_s"] = time.process_time() - c


__all__ = ["BenchConfig", "HORIZONS", "clocks"]
