"""Study 'monte-carlo' (the paper's future work): ≥ 500 randomised closed loops per setting.

Each run (one seed) draws, from its own seeded streams:
  * a random actuator-delay schedule d_k ~ U{0 … d̄} (``workbench.delay.channel``, ``scenario.seed``);
  * an initial-state perturbation x₀ + δ, δ ~ U[−s, s] with ``X0_SPREAD`` s (5 m, 0.01 m/s,
    0.02 rad, 0.002 rad/s per axis);
  * for the 'paper-box' setting, additive disturbances w_k ~ U(W) on the plant state — inside
    the model, since W is that box (Table I w̄ as printed).
Settings (points): 'paper-box' with additive disturbances, and 'delay-induced' (the delay itself
is the modelled disturbance, w = B(u_{k−d} − u_k)); the Tube-MPC is tightened by the
proved certificate the shared tube policy picks (``certs.tube_choice``, ``workbench.paper.tube_policy``),
otherwise run untightened; the row says which.

Containment, per certificate E (columns ``<what>[<certificate>]``):
  * ``model_exits``: steps at which e_k ∉ E for the certified error dynamics e⁺ = A_cl e + w
    driven by extreme disturbances of W (mode random / radial / normal by seed mod 3;
    ``containment``). A verified certificate must show zero — the study checks it.
  * ``loop_exits``: steps at which the closed loop's deviation x_k − x_nom,k ∉ E. The nonlinear
    plant, the actual input increments (against the model's Δu bound) and the linearisation are
    outside what a certificate covers, so non-zero values here are findings, not failures;
    ``du_exceed`` counts steps where |u_k − u_{k−1}| > Δu_max (the delay-induced model's premise).
Membership in the implicit mRPI zonotope (thousands of generators) is one LP per point, so its
two columns are evaluated for seeds < ``EXPENSIVE_SEEDS`` only (NaN elsewhere; the containment
table reports how many runs each figure rests on).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping

import numpy as np
import pandas as pd

from ..paper.design import design
from ..paper.scenario import Scenario
from ..paper.simulate import simulate
from ..spacecraft.state import INPUT_NAMES, STATE_NAMES
from ..sweep import SweepSpec
from .base import Study
from .certs import (
    CERTIFICATES,
    EXPENSIVE_MEMBERSHIP,
    certificate,
    disturbance,
    tube_choice,
)
from .common import (
    TABLE3,
    TIMING_METRICS,
    histogram_bins,
    new_figure,
    ok_rows,
    quantiles,
    save,
    sim_options,
)
from .containment import MODES, deviation_exits, exit_statistics

X0_SPREAD = (5.0,) * 3 + (0.01,) * 3 + (0.02,) * 3 + (0.002,) * 3
EXPENSIVE_SEEDS = {False: 25, True: 1}
SETTINGS = (
    {"label": "paper's box W, additive disturbance w_k ∈ W", "scenario": {"disturbance_model": "paper-box"},
     "options": {"additive": True}},
    {"label": "delay-induced W (the delay is the only disturbance)",
     "scenario": {"disturbance_model": "delay-induced"}, "options": {"additive": False}},
)
RUNS_FULL, RUNS_QUICK = 500, 4
#: The quick version: the delay-induced setting only, 40 steps (its cost is mostly the one-off
#: certificate solves, ~15 s).
QUICK_SETTINGS = SETTINGS[1:]
DISTRIBUTION_METRICS = TABLE3 + ("rms_attitude", "max_attitude", "peak_force", "peak_torque",
                                 "ss_pos_error", "input_violations", "state_violations",
                                 "failed_solves", "du_exceed")


def initial_state(scenario: Scenario, seed: int) -> np.ndarray:
    """x₀ + δ of run ``seed``: δ = U[−1, 1]·``X0_SPREAD`` from its own stream ``default_rng([seed, 20])``
    (the per-run job and the batched rows draw the same state)."""
    rng = np.random.default_rng([int(seed), 20])
    return np.array(scenario.x0, float) + rng.uniform(-1.0, 1.0, len(X0_SPREAD)) * np.array(X0_SPREAD)


def job(scenario: Scenario, options: Mapping[str, Any]) -> dict[str, Any]:
    x0 = initial_state(scenario, scenario.seed)
    W = disturbance(scenario).set
    choice = tube_choice(scenario)
    tube_name = choice.certificate if choice.design is not None else "none"
    # the tube itself, not its margins: the loop then monitors w_k ∈ W and e_k ∈ E per step
    sim: dict[str, Any] = {"controller": "tube", "delay_schedule": "random", **choice.sim_options()}
    if options.get("additive"):
        sim["disturbance_box"] = tuple(np.asarray(W.extents(), float))
    res = simulate(scenario.replace(x0=tuple(x0)), sim_options(sim))
    row: dict[str, Any] = {k: v for k, v in res.metrics.items() if k not in TIMING_METRICS}
    row["rms_attitude"] = float(np.sqrt(sum(row[f"rms_{a}"] ** 2 for a in ("roll", "pitch", "yaw"))))
    row["max_attitude"] = max(row[f"max_{a}"] for a in ("roll", "pitch", "yaw"))
    row["tube_certificate"] = tube_name
    row["tube_note"] = choice.reason
    f = res.frame
    U = f[["u_" + n for n in INPUT_NAMES]].to_numpy()[:-1]
    dU = np.abs(np.diff(np.vstack([np.zeros(U.shape[1]), U]), axis=0))
    row["du_exceed"] = int(np.sum(np.any(dU > np.array(scenario.du_max) + 1e-12, axis=1)))
    dev = (f[list(STATE_NAMES)].to_numpy() - f[["nom_" + n for n in STATE_NAMES]].to_numpy())[:-1]
    A_cl, T = design(scenario).A_cl, len(dev)
    mode = MODES[scenario.seed % len(MODES)]
    row["model_mode"] = mode
    for name in CERTIFICATES:
        cert = certificate(scenario, name)
        row[f"verified[{name}]"] = bool(cert.verified)
        skip = name in EXPENSIVE_MEMBERSHIP and scenario.seed >= options.get("expensive_seeds", 0)
        if cert.set is None or skip:
            for what in ("model_exits", "model_gauge", "loop_exits", "loop_gauge"):
                row[f"{what}[{name}]"] = float("nan")
            continue
        st = exit_statistics(A_cl, W, cert.set, runs=1, steps=T, seed=scenario.seed, mode=mode)
        row[f"model_exits[{name}]"] = st.exit_steps
        row[f"model_gauge[{name}]"] = st.worst_gauge
        n_out, g = deviation_exits(cert.set, dev)
        row[f"loop_exits[{name}]"] = n_out
        row[f"loop_gauge[{name}]"] = g
    return row


def spec(quick: bool) -> SweepSpec:
    runs = RUNS_QUICK if quick else RUNS_FULL
    return SweepSpec(name="monte-carlo-quick" if quick else "monte-carlo", job=f"{__name__}:job",
                     seeds=tuple(range(runs)), points=QUICK_SETTINGS if quick else SETTINGS,
                     options={"expensive_seeds": EXPENSIVE_SEEDS[quick]},
                     scenario={"sim_steps": 40} if quick else {})


def summarise(table: pd.DataFrame) -> pd.DataFrame:
    """Distributions of the closed-loop metrics per setting (mean, p05, p50, p95, max)."""
    rows = []
    for label, part in ok_rows(table).groupby("label", sort=False):
        for m in DISTRIBUTION_METRICS:
            if m in part:
                rows.append({"setting": label, "metric": m, "runs": len(part), **quantiles(part[m])})
    return pd.DataFrame(rows)


def containment_table(table: pd.DataFrame) -> pd.DataFrame:
    """Per setting × certificate: verified?, exit counts and rates, worst gauges."""
    rows = []
    for label, part in ok_rows(table).groupby("label", sort=False):
        steps = int(part["scenario.sim_steps"].iloc[0])
        for name in CERTIFICATES:
            if f"model_exits[{name}]" not in part:
                continue
            me = pd.to_numeric(part[f"model_exits[{name}]"], errors="coerce")
            le = pd.to_numeric(part[f"loop_exits[{name}]"], errors="coerce")
            exists = bool(me.notna().any())
            n = int(me.notna().sum())
            rows.append({
                "setting": label, "certificate": name,
                "verified": bool(part[f"verified[{name}]"].all()), "has_set": exists,
                "runs": n,
                "model_exit_steps": int(me.sum()) if exists else np.nan,
                "model_exit_rate": float(me.sum() / (n * steps)) if exists else np.nan,
                "model_runs_with_exit": int((me > 0).sum()) if exists else np.nan,
                "model_worst_gauge": float(part[f"model_gauge[{name}]"].max()) if exists else np.nan,
                "loop_exit_rate": float(le.sum() / (n * steps)) if exists else np.nan,
                "loop_runs_with_exit": int((le > 0).sum()) if exists else np.nan,
                "loop_worst_gauge": float(part[f"loop_gauge[{name}]"].max()) if exists else np.nan,
                "tube": ", ".join(sorted(set(part["tube_certificate"]))),
            })
    return pd.DataFrame(rows)


def check(table: pd.DataFrame, summary: pd.DataFrame) -> list[str]:
    """A verified certificate must never be left by its own certified error dynamics."""
    c = containment_table(table)
    bad = c[c["verified"] & (c["model_exit_steps"] > 0)]
    return [f"{r.certificate} ({r.setting}) is marked verified but was left at "
            f"{int(r.model_exit_steps)} steps (worst gauge {r.model_worst_gauge:.4f})"
            for r in bad.itertuples()]


def figures(table: pd.DataFrame, summary: pd.DataFrame, where: Path) -> list[Path]:
    t = ok_rows(table)
    fig, ax = new_figure(ncols=3, nrows=1, size=(4.6, 3.4))
    for j, m in enumerate(("rms_roll", "max_attitude", "rms_effort")):
        scale = (lambda v: v) if m == "rms_effort" else np.degrees
        edges = histogram_bins(scale(pd.to_numeric(t[m], errors="coerce")))  # one grid per panel
        for label, part in t.groupby("label", sort=False):
            ax[0, j].hist(scale(pd.to_numeric(part[m], errors="coerce")), bins=edges, alpha=0.55,
                          label=label)
    for j, (m, unit) in enumerate((("RMS roll error", "deg"), ("max attitude error", "deg"),
                                   ("RMS control effort", "N, N·m: 2-norm of u"))):
        ax[0, j].set_xlabel(f"{m} ({unit})")
        ax[0, j].grid(alpha=0.3)
    ax[0, 0].set_ylabel("runs")
    ax[0, 0].legend(fontsize=7)
    paths = save(fig, where, "monte_carlo_metrics")
    c = containment_table(table)
    fig, ax = new_figure(ncols=1, nrows=1, size=(8.0, 3.6))
    c = c[c["has_set"]]
    labels = [f"{r.certificate}\n{r.setting}" + ("\n(verified)" if r.verified else "\n(heuristic)")
              for r in c.itertuples()]
    x = np.arange(len(c))
    ax[0, 0].bar(x - 0.2, c["model_exit_rate"], width=0.4, label="certified error dynamics")
    ax[0, 0].bar(x + 0.2, c["loop_exit_rate"], width=0.4, label="closed-loop x − x_nom")
    ax[0, 0].set_xticks(x, labels, fontsize=6)
    ax[0, 0].set_ylabel("fraction of steps outside E")
    ax[0, 0].legend(fontsize=7)
    ax[0, 0].grid(alpha=0.3, axis="y")
    return paths + save(fig, where, "monte_carlo_containment")


STUDY = Study(name="monte-carlo", title="Monte Carlo validation: metric distributions and exits",
              spec=spec, summarise=summarise, figures=figures, check=check,
              tables={"containment": containment_table})
