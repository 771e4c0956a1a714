"""Study 'delay-bound': closed-loop quality against the delay bound d̄ ∈ {0, …, 6}.

Grid: d̄ × schedule {constant d = d̄, random d_k ~ U{0…d̄}} × controller {nominal, tube} ×
predictor {none, linear} × seeds, on the actuator channel of the nonlinear plant, with the
'delay-induced' disturbance model W = B·{|Δ| ≤ min(d̄ Δu_max, u_max − u_min)}, so the certified
tube grows with d̄. The Tube-MPC is tightened by the tube the shared policy picks for that d̄
(``certs.tube_choice`` → ``workbench.paper.tube_policy.choose_tube``: the first proved certificate
that fits), or runs untightened when none fits (d̄ = 0 gives W = {0}); column
``tube_certificate`` says which. Summary per cell: mean and
worst of the Table III attitude errors, effort, constraint violations, failed solves.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping

import numpy as np
import pandas as pd

from ..paper.scenario import Scenario
from ..sweep import SweepSpec
from .base import Study
from .certs import tube_choice
from .common import closed_loop, new_figure, ok_rows, save

SCHEDULES = ("constant", "random")
GROUP = ["scenario.delay_schedule", "scenario.delay_max", "option.controller", "option.predictor"]


def job(scenario: Scenario, options: Mapping[str, Any]) -> dict[str, Any]:
    opts = dict(options)
    name = "-"
    if opts.get("controller") == "tube" and opts.pop("tighten", True):
        cands = opts.pop("tube_candidates", None)
        choice = tube_choice(scenario, None if cands is None else tuple(cands))
        name = choice.certificate if choice.design is not None else "none"
        opts.update(choice.sim_options())  # the tube itself: per-step premises and containment
    row = closed_loop(scenario, opts)
    row["tube_certificate"] = name
    return row


def point_label(schedule: str, d: int, Ts: float = Scenario().Ts) -> str:
    """The reader's name of a grid point, e.g. 'random delay d_k ∈ {0…3} steps (≤ 6 s)'."""
    if d == 0:
        return f"no delay ({schedule} schedule with d̄ = 0)"
    if schedule == "constant":
        return f"constant delay d = {d} steps ({d * Ts:g} s)"
    return f"random delay d_k ∈ {{0…{d}}} steps (≤ {d * Ts:g} s)"


def spec(quick: bool) -> SweepSpec:
    bounds = (0, 3) if quick else tuple(range(7))
    points = [{"label": point_label(s, d), "scenario": {"delay_max": d, "delay_schedule": s,
                                                        "delay_constant": d}}
              for d in bounds for s in SCHEDULES]
    return SweepSpec(
        name="delay-bound-quick" if quick else "delay-bound",
        job=f"{__name__}:job",
        seeds=(0,) if quick else tuple(range(5)),
        scenario={"disturbance_model": "delay-induced", **({"sim_steps": 60} if quick else {})},
        # the quick version considers the cheapest verified candidate only (one SDP per d̄)
        options={"tube_candidates": ["lmi-trace"]} if quick else {},
        option_grid={"controller": ["nominal", "tube"], "predictor": ["none", "linear"]},
        points=tuple(points),
    )


def summarise(table: pd.DataFrame) -> pd.DataFrame:
    """One row per (schedule, d̄, controller, predictor): means over seeds, worst cases, counts."""
    t = ok_rows(table)
    g = t.groupby(GROUP, sort=True)
    out = pd.DataFrame({
        "runs": g.size(),
        "rms_attitude_mean": g["rms_attitude"].mean(),
        "max_attitude_worst": g["max_attitude"].max(),
        "rms_roll_mean": g["rms_roll"].mean(),
        "max_roll_worst": g["max_roll"].max(),
        "rms_effort_mean": g["rms_effort"].mean(),
        "peak_force_worst": g["peak_force"].max(),
        "ss_pos_error_worst": g["ss_pos_error"].max(),
        "input_violations": g["input_violations"].sum(),
        "failed_solves": g["failed_solves"].sum(),
        "tube_certificate": g["tube_certificate"].agg(lambda v: ", ".join(sorted(set(v)))),
    }).reset_index()
    errors = table[table["status"] != "ok"].groupby(GROUP).size()
    out["errors"] = [int(errors.get(tuple(r), 0)) for r in out[GROUP].itertuples(index=False)]
    return out.rename(columns={c: c.split(".", 1)[1] for c in GROUP})


def figures(table: pd.DataFrame, summary: pd.DataFrame, where: Path) -> list[Path]:
    fig, ax = new_figure(ncols=2, nrows=2)
    for j, sched in enumerate(SCHEDULES):
        s = summary[summary["delay_schedule"] == sched]
        for (ctrl, pred), part in s.groupby(["controller", "predictor"]):
            # nominal wide and pale under a thin tube line: where they coincide, both stay visible
            kw = dict(lw=5, alpha=0.35) if ctrl == "nominal" else dict(lw=1.5)
            kw.update(marker="o" if pred == "none" else "s", ls="-" if pred == "none" else "--",
                      label=f"{ctrl}, predictor {pred}")
            ax[0, j].plot(part["delay_max"], np.degrees(part["rms_attitude_mean"]), **kw)
            ax[1, j].plot(part["delay_max"], part["rms_effort_mean"], **kw)
        ax[0, j].set_title(f"{sched} delay")
        ax[0, j].set_ylabel("RMS attitude error (deg)")
        ax[1, j].set_ylabel("RMS control effort")
        for i, col in enumerate(("rms_attitude_mean", "rms_effort_mean")):
            ax[i, j].set_xlabel("delay bound d̄ (samples of 2 s)")
            ax[i, j].grid(alpha=0.3)
            v = pd.to_numeric(s[col], errors="coerce")
            if v.min() > 0 and v.max() / v.min() > 20:  # an unstable cell would flatten the rest
                ax[i, j].set_yscale("log")
    ax[0, 0].legend(fontsize=7)
    return save(fig, where, "delay_bound")


STUDY = Study(name="delay-bound", title="Delay bound d̄ ∈ {0…6}: nominal vs Tube-MPC, ± predictor",
              spec=spec, summarise=summarise, figures=figures)
