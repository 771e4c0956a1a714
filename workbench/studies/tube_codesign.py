"""Study 'tube-codesign' (issue 11): a tube certified for the nonlinear plant, and its price.

One row per (disturbance model, input fraction f) plus the LQR marker per model: the
residual–tube fixed point of ``workbench.guarantee`` (co-designed K and E, proved residual bound,
exact check of every iterate), its tube size (max_i extent_i / x_max,i), the input authority it
consumes, whether it fits the scenario's bounds, and — for a certified point — a batched nonlinear
Monte Carlo of the tube policy (random and adversarial delays/disturbances inside the model):
exits from E and assumption violations. ``check``: a point certified for the nonlinear plant must
show 0 exits, or the study names the assumption that failed and on how many steps.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import pandas as pd

from ..scenario import Scenario
from ..sweep import SweepSpec
from .base import Study
from .common import new_figure, ok_rows, save

#: The nominal region of the study (see ``guarantee.NominalRegion``): contains the paper's x0.
REGION = {"attitude": 0.07, "rate": 0.006, "force_fraction": 0.1, "torque_fraction": 0.02}


def job(scenario: Scenario, options: Mapping[str, Any]) -> dict[str, Any]:
    from ..guarantee import NominalRegion, fixed_point, monte_carlo, nominal_policy

    region = NominalRegion(**{**REGION, **dict(options.get("region", {}))})
    lqr = bool(options.get("lqr", False))
    fp = fixed_point(scenario, options["model"], None if lqr else float(options["f"]), region, lqr=lqr,
                     sample_check=int(options.get("sample_check", 2048)))
    row = fp.row(scenario, region)
    row.pop("seconds", None)  # rows hold no wall-clock values
    row["f"] = float(options["f"]) if not lqr else row.get("input_consumed", math.nan)
    if fp.sampled is not None and fp.residual is not None:
        ratio = fp.residual / np.maximum(fp.sampled, 1e-300)
        row["proved_over_sampled_max"] = float(np.max(ratio[:9]))
        row["sample_exceeds_proof"] = int(np.sum(fp.sampled > fp.residual))
    runs = int(options.get("mc_runs", 0))
    row["certified"] = bool(fp.converged and row.get("proved", False))
    if row["certified"] and runs > 0:
        xs, us, _, st = nominal_policy(scenario, fp, region)
        row["nominal_fallbacks"] = int(sum(s != "none" for s in st))
        tot_exit = tot_du = 0
        for mode in ("random", "adversarial"):
            mc = monte_carlo(scenario, fp, region, runs=runs, seed=scenario.seed, delays=mode,
                             disturbance=mode, x_nom=xs, u_nom=us)
            row[f"mc_exit_steps[{mode}]"] = mc["exit_steps"]
            row[f"mc_worst_gauge[{mode}]"] = mc["worst_gauge"]
            row[f"mc_du_violations[{mode}]"] = mc["du_violations"]
            tot_exit += mc["exit_steps"]
            tot_du += mc["du_violations"]
        row["mc_runs"] = 2 * runs
        row["mc_exit_steps"] = tot_exit
        row["mc_du_violations"] = tot_du
    return row


def spec(quick: bool) -> SweepSpec:
    from ..guarantee import F_GRID, F_GRID_QUICK, MODELS

    models = ("delay-induced",) if quick else MODELS
    fs = F_GRID_QUICK if quick else F_GRID
    points = [{"label": f"{m} f={f:g}", "options": {"model": m, "f": f}} for m in models for f in fs]
    points += [{"label": f"{m} LQR", "options": {"model": m, "f": 0.0, "lqr": True}} for m in models]
    return SweepSpec(name="tube-codesign-quick" if quick else "tube-codesign", job=f"{__name__}:job",
                     seeds=(0,), points=tuple(points),
                     options={"mc_runs": 50 if quick else 500, "sample_check": 1024 if quick else 4096},
                     scenario={"sim_steps": 30} if quick else {"sim_steps": 60})


SUMMARY_COLUMNS = ("model", "gain", "f", "certified", "proved", "converged", "iterations", "tube_size",
                   "extent_position", "extent_velocity", "extent_attitude", "extent_rate", "input_consumed",
                   "fits", "residual_velocity", "residual_attitude", "proved_over_sampled_max",
                   "mc_runs", "mc_exit_steps", "mc_du_violations", "reason")


def summarise(table: pd.DataFrame) -> pd.DataFrame:
    """The Pareto curve: one row per point (tube size, input authority consumed, proof, exits)."""
    t = ok_rows(table)
    cols = [c for c in SUMMARY_COLUMNS if c in t]
    return t[cols].reset_index(drop=True)


def check(table: pd.DataFrame, summary: pd.DataFrame) -> list[str]:
    out = []
    if "mc_exit_steps" not in summary:
        return out
    for r in summary.itertuples():
        if bool(getattr(r, "certified", False)) and pd.notna(r.mc_exit_steps) and r.mc_exit_steps > 0:
            du = getattr(r, "mc_du_violations", 0)
            out.append(f"{r.model} {r.gain} f={r.f:.3g}: {int(r.mc_exit_steps)} exit steps from a set certified for "
                       f"the nonlinear plant; assumption |u_k - u_(k-1)| <= du_max failed on {int(du)} steps")
    return out


def figures(table: pd.DataFrame, summary: pd.DataFrame, where: Path) -> list[Path]:
    fig, ax = new_figure(size=(5.5, 3.8))
    a = ax[0, 0]
    for model, part in summary.groupby("model", sort=False):
        if "tube_size" not in part:
            continue
        cd = part[(part["gain"] == "codesign") & part["certified"].astype(bool)]
        a.plot(cd["input_consumed"], cd["tube_size"], "o-", label=f"{model} (certified)")
        lq = part[part["gain"] == "lqr"]
        if len(lq) and "input_consumed" in lq and pd.notna(lq["input_consumed"]).any():
            a.plot(lq["input_consumed"], lq["tube_size"], "k*", ms=10, label=f"{model} LQR")
    a.set_xlabel("input authority consumed, max_j |K_j e| / u_max,j")
    a.set_ylabel("tube size, max_i extent_i / x_max,i")
    a.set_yscale("log")
    a.grid(alpha=0.3)
    a.legend(fontsize=7)
    return save(fig, where, "tube_codesign_pareto")


STUDY = Study(name="tube-codesign", title="Tube co-design certified for the nonlinear plant",
              spec=spec, summarise=summarise, figures=figures, check=check)
