"""What the study jobs share: one closed loop → a row of deterministic metrics, and plotting.

``closed_loop(scenario, options)`` runs ``workbench.paper.simulate.simulate`` with the job options
that are ``SimOptions`` fields and returns its metrics without the wall-clock ones (so two
runs with the same seeds give identical rows), plus derived columns:

    rms_attitude = √(rms_roll² + rms_pitch² + rms_yaw²)   (rad; RMS of ‖Θ_k − Θ_ref‖₂ over k)
    max_attitude = max(max_roll, max_pitch, max_yaw)      (rad)
"""

from __future__ import annotations

import math
from dataclasses import fields
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import pandas as pd

from ..outputs import atomic_write
from ..paper.scenario import Scenario
from ..paper.simulate import SimOptions, simulate

#: Metrics that are wall-clock measurements: kept out of sweep rows (rows must be reproducible).
TIMING_METRICS = ("mean_solve_time", "max_solve_time")
#: The Table III metrics, in the paper's order.
TABLE3 = ("rms_roll", "rms_pitch", "rms_yaw", "max_roll", "max_pitch", "max_yaw",
          "rms_effort", "peak_effort")
#: The solver path studies use: the pre-factored exact path (agreement with cvxpy + Clarabel
#: is tested by the MPC module); "CLARABEL" is the reference.
STUDY_SOLVER = "fast"


def sim_options(options: Mapping[str, Any]):
    """The ``SimOptions`` part of a job's options (other keys belong to the study)."""

    names = {f.name for f in fields(SimOptions)}
    kw = {k: (tuple(v) if isinstance(v, list) else v) for k, v in options.items() if k in names}
    kw.setdefault("solver", STUDY_SOLVER)
    return SimOptions(**kw)


def closed_loop(scenario: Scenario, options: Mapping[str, Any]) -> dict[str, Any]:
    """Metrics of one closed loop (``workbench.paper.metrics``) plus ``rms_attitude``/``max_attitude``."""

    res = simulate(scenario, sim_options(options))
    out = {k: v for k, v in res.metrics.items() if k not in TIMING_METRICS}
    out["rms_attitude"] = math.sqrt(sum(out[f"rms_{a}"] ** 2 for a in ("roll", "pitch", "yaw")))
    out["max_attitude"] = max(out[f"max_{a}"] for a in ("roll", "pitch", "yaw"))
    return out


def ok_rows(table: pd.DataFrame) -> pd.DataFrame:
    return table[table["status"] == "ok"]


def save(fig, where: Path, stem: str) -> list[Path]:
    """Write a ``matplotlib.figure.Figure`` as PNG and PDF; return the paths."""
    paths = []
    for ext in ("png", "pdf"):
        p = Path(where) / f"{stem}.{ext}"
        atomic_write(p, lambda tmp, ext=ext: fig.savefig(tmp, format=ext, dpi=130,
                                                         bbox_inches="tight"))
        paths.append(p)
    return paths


def new_figure(ncols: int = 1, nrows: int = 1, size: tuple[float, float] = (5.0, 3.6)):
    """A pyplot-free figure (works on any backend, headless included)."""
    from matplotlib.figure import Figure  # local: only plotting pays matplotlib's import time

    fig = Figure(figsize=(size[0] * ncols, size[1] * nrows), layout="constrained")
    axes = fig.subplots(nrows, ncols, squeeze=False)
    return fig, axes


def histogram_bins(values, *, max_bins: int = 80) -> np.ndarray:
    """Bin edges for a histogram of ``values``: the Freedman–Diaconis width
    h = 2·IQR·n^(−1/3), or ⌈√n⌉ equal bins when the IQR is 0 (most values equal) or when the
    rule would give more than ``max_bins``; one bin of width 1 around a constant sample."""
    v = pd.to_numeric(pd.Series(np.asarray(values).ravel()), errors="coerce").to_numpy(dtype=float)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return np.array([0.0, 1.0])
    lo, hi = float(v.min()), float(v.max())
    if hi == lo:
        return np.array([lo - 0.5, hi + 0.5])
    iqr = float(np.subtract(*np.quantile(v, [0.75, 0.25])))
    sqrt_n = int(math.ceil(math.sqrt(v.size)))
    n = sqrt_n if iqr == 0 else int(math.ceil((hi - lo) / (2.0 * iqr * v.size ** (-1.0 / 3.0))))
    return np.linspace(lo, hi, max(1, min(n if n <= max_bins else sqrt_n, max_bins)) + 1)


def quantiles(x: pd.Series) -> dict[str, float]:
    v = pd.to_numeric(x, errors="coerce").to_numpy(dtype=float)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return {"mean": math.nan, "p05": math.nan, "p50": math.nan, "p95": math.nan, "max": math.nan}
    return {"mean": float(v.mean()), "p05": float(np.quantile(v, 0.05)),
            "p50": float(np.quantile(v, 0.5)), "p95": float(np.quantile(v, 0.95)),
            "max": float(v.max())}


__all__ = ["STUDY_SOLVER", "TABLE3", "TIMING_METRICS", "closed_loop", "histogram_bins", "new_figure", "ok_rows",
           "quantiles", "save", "sim_options"]
