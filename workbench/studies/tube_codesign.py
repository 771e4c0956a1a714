"""Study 'tube-codesign': a tube certified for the nonlinear plant, and its price.

One row per (disturbance model, input fraction f) plus the LQR marker per model: the
residual–tube fixed point of ``workbench.paper.guarantee`` (co-designed K and E, proved residual bound,
exact check of every iterate), its tube size (max_i extent_i / x_max,i), the input authority it
consumes, whether it fits the scenario's bounds, and — for a certified point — a batched nonlinear
Monte Carlo of the tube policy (random and adversarial delays/disturbances inside the model):
exits from E and assumption violations. ``check``: a point certified for the nonlinear plant must
show 0 exits, or the study names the assumption that failed and on how many steps.

Further table 'certified fraction' (rows with ``kind = 'fraction'``, kept out of the summary): per
input fraction f, the largest scale s of the paper's box W (W_s = s·W) at which the co-design
certifies a tube — on the linear model, and on the nonlinear plant for the smallest nominal region
of the grid — as the bracket [s_certified, s_failed] of ``guarantee.largest_certified_fraction``
with every evaluated s. ``check``: each bracket is consistent (certified at s_certified, failed at
s_failed, s_certified < s_failed, width ≤ tol unless the evaluations ran out).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import pandas as pd

from .. import jsonio
from ..paper.guarantee import (
    F_GRID,
    F_GRID_QUICK,
    FRACTION_F_GRID,
    FRACTION_F_GRID_QUICK,
    MODELS,
    REGION_GRID,
    NominalRegion,
    fixed_point,
    largest_certified_fraction,
    monte_carlo,
    nominal_policy,
)
from ..paper.scenario import Scenario
from ..spacecraft.state import GROUPS
from ..sweep import SweepSpec
from ..ties import order_tied
from .base import Study
from .common import new_figure, ok_rows, save

#: The nominal region of the study (see ``guarantee.NominalRegion``): contains the paper's x0.
REGION = {"attitude": 0.07, "rate": 0.006, "force_fraction": 0.1, "torque_fraction": 0.02}


def job(scenario: Scenario, options: Mapping[str, Any]) -> dict[str, Any]:
    """One fixed point (model, f, region) and, when asked (``mc``), the nonlinear Monte Carlo.

    Flags, kept apart: ``proved_model`` — E passed the exact check for the W it was designed for
    (at iteration 0 that is W_model alone: a linear-model certificate); ``certified_nonlinear`` —
    the fixed point converged as well. The Monte Carlo runs for a certified point, or for a point
    with ``mc`` set (the best linear-model-proved tube), labelled by ``mc_status``.
    """


    region = NominalRegion(**{**REGION, **dict(options.get("region", {}))})
    if options.get("fraction"):
        return fraction_job(scenario, options, region)
    lqr = bool(options.get("lqr", False))
    fp = fixed_point(scenario, options["model"], None if lqr else float(options["f"]), region, lqr=lqr,
                     structure=str(options.get("structure", "joint" if lqr else "axis")),
                     max_iter=int(options.get("max_iter", 8)),
                     sample_check=int(options.get("sample_check", 2048)))
    row = fp.row(scenario, region)
    row.pop("seconds", None)  # rows hold no wall-clock values
    row["f"] = float(options["f"]) if not lqr else row.get("input_consumed", math.nan)
    row["iterations_json"] = jsonio.dumps([{k: v for k, v in it.items() if k not in ("residual_seconds",)}
                                         for it in fp.iterations], default=float)
    if fp.sampled is not None and fp.residual is not None:
        for g, sl in GROUPS.items():
            row[f"sampled_{g}"] = float(np.max(fp.sampled[sl]))
            row[f"proved_{g}"] = float(np.max(fp.residual[sl]))
        ratio = fp.residual[:9] / np.maximum(fp.sampled[:9], 1e-300)
        row["proved_over_sampled_max"] = float(np.max(ratio))
        row["sample_exceeds_proof"] = int(np.sum(fp.sampled > fp.residual))
    runs = int(options.get("mc_runs", 0))
    want = fp.certified_nonlinear or (bool(options.get("mc", False)) and fp.proved_model)
    if want and runs > 0:
        row["mc_status"] = ("certified for the nonlinear plant" if fp.certified_nonlinear else
                            "not certified for the nonlinear plant (proved for the linear model + r_in only)")
        xs, us, _, st, x0_scale = nominal_policy(scenario, fp, region)
        row["nominal_fallbacks"] = int(sum(s != "none" for s in st))
        row["x0_scale"] = x0_scale
        tot = {"exit_steps": 0, "runs_with_exit": 0, "du_violations": 0, "input_violations": 0,
               "region_violations": 0, "run_steps": 0}
        for mode in ("random", "adversarial"):
            mc = monte_carlo(scenario, fp, region, runs=runs, seed=scenario.seed, delays=mode,
                             disturbance=mode, x_nom=xs, u_nom=us)
            for key in tot:
                row[f"mc_{key}[{mode}]"] = mc[key]
                tot[key] += mc[key]
            row[f"mc_worst_gauge[{mode}]"] = mc["worst_gauge"]
            row["mc_nominal_violations"] = mc["nominal_violations"]
        row["mc_runs"] = 2 * runs
        for key, v in tot.items():
            row[f"mc_{key}"] = v
    return row


def fraction_job(scenario: Scenario, options: Mapping[str, Any], region: NominalRegion) -> dict[str, Any]:
    """One row of the 'certified fraction' table: the bracket for one (model, on, f)."""
    b, = largest_certified_fraction(scenario, options["model"], (float(options["f"]),), on=str(options["fraction"]),
                                    tol=float(options["tol"]), max_evals=int(options["max_evals"]), region=region,
                                    max_iter=int(options.get("max_iter", 8)))
    row = {"kind": "fraction", **b.row()}
    if b.on == "linear":  # the region plays no part on the linear model
        for k in ("region_attitude", "region_rate", "region_force", "region_torque"):
            row[k] = math.nan
    row["evaluations_json"] = jsonio.dumps([e.to_json() for e in b.evaluations], default=float)
    row["cpu_seconds"] = b.cpu_seconds  # measured, not stored (results.TIMING drops it)
    return row


def _region_options(r) -> dict:
    return {"attitude": r.attitude, "rate": r.rate, "force_fraction": r.force_fraction,
            "torque_fraction": r.torque_fraction}


#: Reader names of the disturbance models in row labels.
MODEL_NAMES = {"paper-box": "paper's box W", "delay-induced": "delay-induced W"}


def region_words(r) -> str:
    """A nominal region in words with units: '|Θ| ≤ 0.07 rad, |ω| ≤ 0.006 rad/s, |F| ≤ 10 % of u_max'."""
    return (f"|Θ| ≤ {r.attitude:g} rad, |ω| ≤ {r.rate:g} rad/s, "
            f"|F| ≤ {100 * r.force_fraction:g} % of u_max")


def spec(quick: bool) -> SweepSpec:
    models = ("delay-induced",) if quick else MODELS
    fs = F_GRID_QUICK if quick else F_GRID
    points = [{"label": f"{MODEL_NAMES[m]}, co-designed gain, input fraction f = {f:g}",
               "options": {"model": m, "f": f, "mc": (m == "delay-induced" and f == 0.3)}}
              for m in models for f in fs]
    points += [{"label": f"{MODEL_NAMES[m]}, LQR gain", "options": {"model": m, "f": 0.0, "lqr": True}}
               for m in models]
    grid = REGION_GRID[-1:] if quick else REGION_GRID
    fr = (0.3,) if quick else (0.3, 0.5)
    points += [{"label": f"{MODEL_NAMES['delay-induced']}, f = {f:g}, nominal region {region_words(r)}",
                "options": {"model": "delay-induced", "f": f, "region": _region_options(r)}}
               for r in grid for f in fr]
    # the largest certified fraction of the paper box (further table 'certified fraction')
    # (linear model: every f of the Pareto grid, ~0.6 s CPU each; nonlinear plant: 15-60 s CPU each)
    ffs = FRACTION_F_GRID_QUICK if quick else FRACTION_F_GRID
    tol, evals = (0.05, 5) if quick else (0.02, 8)
    small = REGION_GRID[-1]
    points += [{"label": f"{MODEL_NAMES['paper-box']} scaled by s: largest certified s on the linear model, "
                         f"input fraction f = {f:g}",
                "options": {"model": "paper-box", "f": f, "fraction": "linear", "tol": tol, "max_evals": evals}}
               for f in fs]
    points += [{"label": f"{MODEL_NAMES['paper-box']} scaled by s: largest certified s on the nonlinear plant, "
                         f"input fraction f = {f:g}, nominal region {region_words(small)}",
                "options": {"model": "paper-box", "f": f, "fraction": "nonlinear", "tol": tol, "max_evals": evals,
                            "region": _region_options(small), "max_iter": 8}}
               for f in ffs]
    return SweepSpec(name="tube-codesign-quick" if quick else "tube-codesign", job=f"{__name__}:job",
                     seeds=(0,), points=tuple(points),
                     options={"mc_runs": 25 if quick else 500, "sample_check": 512 if quick else 4096,
                              "max_iter": 4 if quick else 8},
                     scenario={"sim_steps": 30} if quick else {"sim_steps": 60})


SUMMARY_COLUMNS = ("model", "gain", "structure", "f", "region_attitude", "region_rate", "region_force",
                   "proved_model", "certified_nonlinear", "converged", "iterations", "tube_size",
                   "extent_position", "extent_velocity", "extent_attitude", "extent_rate", "input_consumed",
                   "fits", "r_in_velocity", "r_in_attitude", "residual_velocity", "residual_attitude",
                   "proved_over_sampled_max", "mc_status", "mc_runs", "mc_exit_steps", "mc_runs_with_exit",
                   "mc_du_violations", "mc_input_violations", "mc_region_violations", "mc_nominal_violations",
                   "mc_run_steps", "reason")


def _points(table: pd.DataFrame) -> pd.DataFrame:
    """The fixed-point rows (not the certified-fraction rows), with the column types they have alone."""
    t = ok_rows(table)
    if "kind" not in t:
        return t
    t = t[t["kind"].isna() | (t["kind"] != "fraction")].copy()
    for c in ("proved_model", "certified_nonlinear", "converged"):  # bool once the fraction rows' NA are gone
        if c in t and t[c].notna().all():
            t[c] = t[c].astype(bool)
    if "iterations" in t and t["iterations"].notna().all():
        t["iterations"] = t["iterations"].astype("int64")
    return t


def summarise(table: pd.DataFrame) -> pd.DataFrame:
    """The Pareto curve: one row per point (tube size, input authority consumed, proof, exits)."""
    t = _points(table)
    cols = [c for c in SUMMARY_COLUMNS if c in t]
    return t[cols].reset_index(drop=True)


FRACTION_COLUMNS = ("model", "on", "f", "region_attitude", "region_rate", "region_force", "region_torque",
                    "s_certified", "s_failed", "failure_reason", "failure_iteration", "tube_size_certified",
                    "input_consumed_certified", "evaluations", "max_evals", "tol", "evaluated", "failure_detail")


def certified_fraction(table: pd.DataFrame) -> pd.DataFrame:
    """Per (on, f): the bracket [s_certified, s_failed] of the paper box's certified scale, the
    reason at s_failed and every evaluated s ('s:reason', in evaluation order)."""
    t = ok_rows(table)
    if "kind" not in t:
        return pd.DataFrame(columns=list(FRACTION_COLUMNS))
    t = t[t["kind"] == "fraction"][[c for c in FRACTION_COLUMNS if c in table]].reset_index(drop=True)
    for c in ("failure_iteration", "evaluations", "max_evals"):  # counts (float in the mixed table)
        if c in t:
            t[c] = t[c].astype("int64")
    return t


def check_fraction(frac: pd.DataFrame) -> list[str]:
    """A bracket must be what it claims: certified at s_certified, failed at s_failed (both among the
    evaluated s), s_certified < s_failed, and s_failed − s_certified ≤ tol unless the evaluations ran out."""
    out = []
    for r in frac.itertuples():
        ev = dict(item.rsplit(":", 1) for item in str(r.evaluated).split("; ") if item)
        name = f"certified fraction ({r.on}, f={r.f:g})"
        sc, sf = r.s_certified, r.s_failed
        if pd.notna(sc) and ev.get(f"{sc:g}") != "certified":
            out.append(f"{name}: s_certified = {sc:g} is not a certified evaluation")
        if pd.notna(sf) and ev.get(f"{sf:g}") != r.failure_reason:
            out.append(f"{name}: s_failed = {sf:g} is not an evaluation failing with {r.failure_reason!r}")
        if pd.notna(sc) and pd.notna(sf) and not sc < sf:
            out.append(f"{name}: s_certified = {sc:g} is not below s_failed = {sf:g}")
        lo = sc if pd.notna(sc) else 0.0
        if pd.notna(sf) and sf - lo > r.tol * (1 + 1e-9) and r.evaluations < r.max_evals:
            out.append(f"{name}: bracket width {sf - lo:g} > tol {r.tol:g} with evaluations left")
    return out


def check(table: pd.DataFrame, summary: pd.DataFrame) -> list[str]:
    """A set certified for the nonlinear plant with exits fails the study unless an assumption of
    the certificate failed (then the failing assumption and its step count are named)."""
    out = check_fraction(certified_fraction(table))
    if "mc_exit_steps" not in summary:
        return out
    for r in summary.itertuples():
        if bool(getattr(r, "certified_nonlinear", False)) and pd.notna(r.mc_exit_steps) and r.mc_exit_steps > 0:
            out.append(f"{r.model} {r.gain} f={r.f:.3g}: {int(r.mc_exit_steps)} exit steps from a set certified for "
                       f"the nonlinear plant; assumption violations (steps): du {int(r.mc_du_violations)}, "
                       f"input {int(r.mc_input_violations)}, region {int(r.mc_region_violations)}, "
                       f"nominal {int(r.mc_nominal_violations)}")
    return out


def figures(table: pd.DataFrame, summary: pd.DataFrame, where: Path) -> list[Path]:
    fig, ax = new_figure(size=(5.5, 3.8))
    a = ax[0, 0]
    for model, part in summary.groupby("model", sort=False):
        if "tube_size" not in part:
            continue
        base = part[part["region_force"] == REGION["force_fraction"]] if "region_force" in part else part
        cd = base[(base["gain"] == "codesign") & base["proved_model"].astype(bool)]
        cd = cd.iloc[order_tied(cd["input_consumed"].to_numpy(float))]  # tied x: row order, as drawn anywhere
        a.plot(cd["input_consumed"], cd["tube_size"], "o-", label=f"{model} (proved, linear model + r_in)")
        nl = cd[cd["certified_nonlinear"].astype(bool)]
        if len(nl):
            a.plot(nl["input_consumed"], nl["tube_size"], "gs", mfc="none", ms=10, label=f"{model} certified nonlinear")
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
              spec=spec, summarise=summarise, figures=figures, check=check,
              tables={"certified fraction": certified_fraction})
