"""Study 'conservatism': every certificate — its size, its validity, and what it does to the loop.

Rows: certificate ∈ {box-iteration, lyapunov-paper, lyapunov-covariance, lmi-trace, lmi-logdet}
plus two baselines ('none': Tube-MPC with untightened QP; 'nominal': nominal MPC), for the
scenario's disturbance model, under the scenario's random delay d_k ∈ [0, d̄] (seeds).

Per row (``job``): the certificate's extents per group (m, m/s, deg, deg/s), position radius
max ‖e_p‖₂ beside the paper's heuristic 3.0668, log-volume, verification figures; the
support-function tightening X ⊖ E, U ⊖ KE (fraction of each input half-range consumed, and
whether anything is left); and, when the tightened sets are non-empty, the closed loop of the
Tube-MPC on the tightened QP: Table III metrics, effort, violations, and the fraction of steps
at which the deviation x − x_nom stays in E. An empty tightened set is a result ("the tube does
not fit inside the actuator box"), never a crash.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping

import numpy as np
import pandas as pd

from ..paper import paper_values
from ..paper.design import design
from ..paper.scenario import Scenario
from ..paper.simulate import simulate
from ..spacecraft.state import STATE_NAMES
from ..paper.tube_policy import tube_for
from ..sweep import SweepSpec
from .base import Study
from .certs import (
    CERTIFICATES,
    certificate,
    certificate_columns,
    disturbance,
    tightening,
)
from .common import new_figure, ok_rows, save, sim_options
from .containment import deviation_exits

BASELINES = ("none", "nominal")
LOOP_METRICS = ("rms_attitude", "max_attitude", "rms_roll", "rms_effort", "peak_effort",
                "peak_force", "peak_torque", "ss_pos_error", "input_violations", "failed_solves")


def heuristic_radius(scenario: Scenario) -> float:
    """The paper's tube radius ‖w̄‖_∞ / (1 − ρ(A_cl)) for the scenario's disturbance model."""

    return float(np.max(disturbance(scenario).set.extents()) / (1.0 - design(scenario).rho))


def job(scenario: Scenario, options: Mapping[str, Any]) -> dict[str, Any]:
    """One certificate (or baseline): size, validity, tightening and closed loop; see module doc."""

    name = options["certificate"]
    row: dict[str, Any] = {"heuristic_radius": heuristic_radius(scenario)}
    sim: dict[str, Any] = {"controller": "nominal" if name == "nominal" else "tube",
                           "delay_schedule": "random"}
    E = None
    if name not in BASELINES:
        cert = certificate(scenario, name)
        row.update(certificate_columns(cert, scenario))
        E = cert.set
        if E is None:
            row.update(tightened=False, tightening_note=f"no set: {cert.status}")
            return row
        t = tightening(scenario, E)
        cons = t.u_consumed
        row.update(u_consumed_force=float(cons[:3].max()), u_consumed_torque=float(cons[3:].max()),
                   tightened=bool(t.feasible), tightening_note=t.reason)
        if not t.feasible:
            return row
        # the set itself, proved or not: per-step premises (E_proved fails for a heuristic set)
        sim.update(tube=tube_for(scenario, name, require_proved=False))
    else:
        row.update(tightened=False, tightening_note="baseline (untightened)")
    if not options.get("closed_loop", True):
        return row
    res = simulate(scenario, sim_options(sim))
    metrics = closed_loop_metrics(res)
    row.update({k: metrics[k] for k in LOOP_METRICS})
    if E is not None:
        f = res.frame
        dev = (f[list(STATE_NAMES)].to_numpy() - f[["nom_" + n for n in STATE_NAMES]].to_numpy())[:-1]
        n_out, g = deviation_exits(E, dev)
        row.update(loop_inside_fraction=1.0 - n_out / len(dev), loop_worst_gauge=g)
    return row


def closed_loop_metrics(res) -> dict[str, Any]:
    out = dict(res.metrics)
    out["rms_attitude"] = float(np.sqrt(sum(out[f"rms_{a}"] ** 2 for a in ("roll", "pitch", "yaw"))))
    out["max_attitude"] = max(out[f"max_{a}"] for a in ("roll", "pitch", "yaw"))
    return out


def spec(quick: bool) -> SweepSpec:
    return SweepSpec(
        name="conservatism-quick" if quick else "conservatism", job=f"{__name__}:job",
        seeds=(0,) if quick else (0, 1, 2),
        scenario={"sim_steps": 60} if quick else {},
        option_grid={"certificate": list(CERTIFICATES + BASELINES)},
    )


SUMMARY_COLUMNS = ("cert_verified", "cert_heuristic", "worst_excursion", "extent_position",
                   "extent_velocity", "extent_attitude", "extent_rate", "radius_position",
                   "heuristic_radius", "log_volume", "u_consumed_force", "u_consumed_torque",
                   "tightened", "tightening_note") + LOOP_METRICS + ("loop_inside_fraction",)


def summarise(table: pd.DataFrame, by: tuple[str, ...] = ("option.certificate",)) -> pd.DataFrame:
    """One row per certificate (and any ``by`` columns): sizes once, closed-loop means over seeds."""
    t = ok_rows(table)
    rows = []
    for keys, part in t.groupby(list(by), sort=False):
        keys = keys if isinstance(keys, tuple) else (keys,)
        row = {b.split(".", 1)[-1]: k for b, k in zip(by, keys)}
        row["runs"] = len(part)
        for c in SUMMARY_COLUMNS:
            if c not in part:
                continue
            col = part[c].dropna()
            if col.empty:
                row[c] = np.nan
            elif all(isinstance(v, (bool, np.bool_)) for v in col) or col.dtype == bool:
                row[c] = bool(col.iloc[0]) if col.nunique() == 1 else float(col.astype(float).mean())
            else:
                num = pd.to_numeric(col, errors="coerce")
                row[c] = col.iloc[0] if num.isna().all() else float(num.mean())
        rows.append(row)
    out = pd.DataFrame(rows)
    out.insert(len(by) + 1, "paper_radius", paper_values.TUBE_RADIUS)
    return out


def figures(table: pd.DataFrame, summary: pd.DataFrame, where: Path) -> list[Path]:
    s = summary[summary["certificate"].isin(CERTIFICATES)].copy()
    fig, ax = new_figure(ncols=2, nrows=1, size=(5.6, 3.8))
    x = np.arange(len(s))
    groups = ("position", "velocity", "attitude", "rate")
    for i, g in enumerate(groups):
        ax[0, 0].bar(x + (i - 1.5) * 0.2, pd.to_numeric(s[f"extent_{g}"], errors="coerce"),
                     width=0.2, label=g)
    ax[0, 0].set_yscale("log")
    ax[0, 0].set_xticks(x, [f"{c}\n{'verified' if v is True or v == 1.0 else 'not RPI'}"
                            for c, v in zip(s["certificate"], s.get("cert_verified", [None] * len(s)))],
                        fontsize=7)
    ax[0, 0].set_title("extent per group (m, m/s, deg, deg/s)")
    ax[0, 0].legend(fontsize=7)
    ax[0, 0].grid(alpha=0.3, axis="y")
    cons = pd.to_numeric(s.get("u_consumed_force"), errors="coerce")
    ax[0, 1].bar(x - 0.2, cons, width=0.4, label="force")
    ax[0, 1].bar(x + 0.2, pd.to_numeric(s.get("u_consumed_torque"), errors="coerce"), width=0.4,
                 label="torque")
    ax[0, 1].axhline(1.0, color="k", lw=1, ls="--")
    ax[0, 1].set_yscale("log")
    ax[0, 1].set_xticks(x, list(s["certificate"]), fontsize=7)
    ax[0, 1].set_title("input half-range consumed by K·E (≥ 1: infeasible)")
    ax[0, 1].legend(fontsize=7)
    ax[0, 1].grid(alpha=0.3, axis="y")
    return save(fig, where, "conservatism")


STUDY = Study(name="conservatism", title="Certificate conservatism and its closed-loop cost",
              spec=spec, summarise=summarise, figures=figures)
