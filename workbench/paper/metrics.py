"""Closed-loop metrics, each defined exactly (Sec. VIII and Table III; docs/paper_reading.md, item 8).

Over a run with samples k = 0 … T (states x_k; inputs u_k for k < T, the *applied* inputs):

* ``rms_<axis>``   = √( (1/(T+1)) Σ_k (Θ_axis,k − Θ_ref,axis)² )  (rad), axis ∈ roll, pitch, yaw
* ``max_<axis>``   = max_k |Θ_axis,k − Θ_ref,axis|  (rad)
* ``rms_effort``   = √( (1/T) Σ_k ‖u_k‖₂² ), all six channels in SI (N and N·m mixed, as the
  paper's single "control effort" number must be)
* ``peak_effort``  = max_k ‖u_k‖₂
* ``peak_force``   = max_k max_i |F_i,k| (N)   — the paper's |u_F|max, per-channel magnitude
* ``peak_torque``  = max_k max_i |τ_i,k| (N·m) — the paper's |u_τ|max
* ``ss_pos_error`` = max over the last ``tail`` samples of ‖p_k − p_ref‖₂ (m); ``ss_att_error``
  the same for ‖Θ_k − Θ_ref‖₂ (rad); ``tail`` = max(1, ⌈T/10⌉)
* ``entry_time``   = first t_k after which ‖p_j − p_ref‖₂ ≤ ``bound`` for every j ≥ k (s);
  NaN if it never enters for good. ``bound`` defaults to the paper's 3.0668 (Sec. VII).
* ``contained_fraction`` = mean of 1[x_k − x_nom,k ∈ E] over the steps k < T whose QP solved
  (a fallback step never counts; NaN without a set); ``certified_steps`` / ``uncertified_steps``
  count the steps on which every premise of the tube's certificate was monitored and held
  (``simulate.TUBE_PREMISES``: solved QP, proved set, the tube law, w_k ∈ W, e_k ∈ E), and the
  rest of the steps of a loop with a tube set
* ``qp_violations`` / ``set_violations`` / ``tube_law_violations`` / ``w_violations`` /
  ``e_violations``: steps k < T of a loop with a tube set on which that premise failed (the QP
  did not solve, the set is not proved, the command was not the tube law, the realised w_k left
  W, e_k ∉ E or not evaluated); a step can break several. ``max_w_hull_ratio`` = max_k of
  ``w_hull_ratio`` (w_k in units of W's half-widths: > 1 outside a box W; NaN without a set)
* ``dv_violations`` / ``delay_violations`` / ``law_violations`` / ``residual_violations``: steps
  k < T breaking one premise of the switched delay certificate (``simulate`` module docstring:
  |v_k − v_{k−1}| ≤ du_max with v_{−1} = 0, the command in force before step 0; d_k ≤ d̄; the
  unclipped rigid tube law; the linear-model residual);
  ``assumption_violations`` the steps breaking any; ``delay_certified_steps`` /
  ``delay_uncertified_steps`` the steps whose premises held on every step so far, and the rest
  (both 0 for a loop the switched certificate does not model). Absent columns count 0.
* ``input_violations`` / ``state_violations`` = number of steps with any applied input / any
  state outside the scenario's box by more than 1e-9 (relative); ``max_*_violation`` the size
* ``failed_solves`` = steps whose solver status was not a usable optimum
* ``mean_solve_time``, ``max_solve_time`` (s, wall clock; never used in tests)
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from ..control.qp import OK_STATUSES
from ..precision import relative_change
from . import paper_values
from .scenario import Scenario
from ..spacecraft.state import ATT, INPUT_NAMES, POS, STATE_NAMES

ATTITUDE_AXES = ("roll", "pitch", "yaw")

#: Unit of every metric ``compute_metrics`` returns (the columns of ``all_metrics_per_case.csv``
#: and of the study tables; the same table is in docs/units.md). Attitude metrics are in rad, as
#: the paper's Table III is.
METRIC_UNITS: dict[str, str] = {
    **{f"{kind}_{axis}": "rad" for kind in ("rms", "max") for axis in ATTITUDE_AXES},
    "rms_effort": "SI (N and N·m in one 2-norm)", "peak_effort": "SI (N and N·m in one 2-norm)",
    "peak_force": "N", "peak_torque": "N·m", "ss_pos_error": "m", "ss_att_error": "rad",
    "entry_time": "s", "contained_fraction": "1 (fraction of steps)",
    "input_violations": "steps", "state_violations": "steps",
    "max_input_violation": "N or N·m (the channel's unit)",
    "max_state_violation": "m, m/s, rad or rad/s (the state's unit)",
    "failed_solves": "steps", "fallback_steps": "steps", "certified_steps": "steps",
    "uncertified_steps": "steps",
    **{k: "steps" for k in ("qp_violations", "set_violations", "tube_law_violations", "w_violations",
                            "e_violations")},
    "max_w_hull_ratio": "1 (w_k over W's half-widths)",
    **{k: "steps" for k in ("dv_violations", "delay_violations", "law_violations", "residual_violations",
                            "assumption_violations", "delay_certified_steps", "delay_uncertified_steps")},
    "mean_solve_time": "s (wall clock)", "max_solve_time": "s (wall clock)",
}


def entry_time(time: np.ndarray, norm: np.ndarray, bound: float) -> float:
    """First time after which ``norm`` stays ≤ bound for good (NaN if the last sample is outside)."""
    outside = np.flatnonzero(~(np.asarray(norm) <= bound))
    if outside.size == 0:
        return float(time[0])
    last = int(outside[-1])
    return float(time[last + 1]) if last + 1 < len(time) else float("nan")


def compute_metrics(frame: pd.DataFrame, scenario: Scenario,
                    bound: float = paper_values.TUBE_RADIUS) -> dict[str, float]:
    """All metrics of the module docstring for one run's table (``simulate`` layout)."""
    X = frame[list(STATE_NAMES)].to_numpy()
    U = frame[["u_" + n for n in INPUT_NAMES]].to_numpy()[:-1]
    x_ref = np.array(scenario.x_ref)
    E = X - x_ref
    t = frame["time"].to_numpy()
    T = len(U)
    out: dict[str, float] = {}
    att = E[:, ATT]
    for i, axis in enumerate(ATTITUDE_AXES):
        out[f"rms_{axis}"] = float(np.sqrt(np.mean(att[:, i] ** 2)))
        out[f"max_{axis}"] = float(np.max(np.abs(att[:, i])))
    unorm = np.linalg.norm(U, axis=1)
    out["rms_effort"] = float(np.sqrt(np.mean(unorm ** 2)))
    out["peak_effort"] = float(np.max(unorm))
    out["peak_force"] = float(np.max(np.abs(U[:, 0:3])))
    out["peak_torque"] = float(np.max(np.abs(U[:, 3:6])))
    tail = max(1, math.ceil(T / 10))
    pos_norm = np.linalg.norm(E[:, POS], axis=1)
    out["ss_pos_error"] = float(np.max(pos_norm[-tail:]))
    out["ss_att_error"] = float(np.max(np.linalg.norm(att, axis=1)[-tail:]))
    out["entry_time"] = entry_time(t, pos_norm, bound)
    c = frame["contained"].to_numpy()[:-1]
    counted = np.isfinite(c)  # the QP solved on this step
    cert = frame["certified"].to_numpy()[:-1] if "certified" in frame else np.where(counted, 1.0, np.nan)
    has_set = np.isfinite(cert) | counted
    certified = cert == 1.0
    out["contained_fraction"] = float(np.mean(c[counted])) if counted.any() else float("nan")
    out["certified_steps"] = int(certified.sum())
    out["uncertified_steps"] = int((has_set & ~certified).sum())
    for col, key in (("qp_solved", "qp_violations"), ("E_proved", "set_violations"),
                     ("tube_law_ok", "tube_law_violations"), ("w_in_W", "w_violations"),
                     ("contained", "e_violations")):
        v = frame[col].to_numpy()[:-1] if col in frame else np.ones(T)  # absent: counts 0
        out[key] = int(np.sum(has_set & (v != 1.0)))  # NaN (not evaluated) is not a held premise
    ratio = frame["w_hull_ratio"].to_numpy()[:-1] if "w_hull_ratio" in frame else np.full(T, np.nan)
    seen = has_set & np.isfinite(ratio)
    out["max_w_hull_ratio"] = float(np.max(ratio[seen])) if seen.any() else float("nan")
    def _count_bad(col: str) -> int:
        if col not in frame:
            return 0
        v = frame[col].to_numpy()[:-1]
        return int(np.sum(np.isfinite(v) & (v != 1.0)))

    for col, key in (("dv_ok", "dv_violations"), ("delay_ok", "delay_violations"),
                     ("law_ok", "law_violations"), ("residual_ok", "residual_violations"),
                     ("assumption_ok", "assumption_violations")):
        out[key] = _count_bad(col)
    dc = frame["delay_certified"].to_numpy()[:-1] if "delay_certified" in frame else np.full(T, np.nan)
    out["delay_certified_steps"] = int(np.sum(dc == 1.0))
    out["delay_uncertified_steps"] = int(np.sum(np.isfinite(dc) & (dc != 1.0)))
    u_lo, u_hi = np.array(scenario.u_min), np.array(scenario.u_max)
    x_lo, x_hi = np.array(scenario.x_min), np.array(scenario.x_max)
    uv = np.maximum(np.maximum(U - u_hi, u_lo - U), 0.0) / (1.0 + np.abs(u_hi))
    xv = np.maximum(np.maximum(X - x_hi, x_lo - X), 0.0) / (1.0 + np.abs(x_hi))
    out["input_violations"] = int(np.sum(np.any(uv > 1e-9, axis=1)))
    out["state_violations"] = int(np.sum(np.any(xv > 1e-9, axis=1)))
    out["max_input_violation"] = float(np.max(uv * (1.0 + np.abs(u_hi)))) if T else 0.0
    out["max_state_violation"] = float(np.max(xv * (1.0 + np.abs(x_hi))))
    st = frame["status"].to_numpy()[:-1]
    out["failed_solves"] = int(sum(s not in OK_STATUSES for s in st))
    out["fallback_steps"] = int(np.sum(frame["fallback"].to_numpy()[:-1] != "none"))
    stime = frame["solve_time"].to_numpy()[:-1]
    out["mean_solve_time"] = float(np.nanmean(stime)) if T else float("nan")
    out["max_solve_time"] = float(np.nanmax(stime)) if T else float("nan")
    return out


def improvement(baseline: float, tube: float) -> float:
    """The paper's formula: 100 % · (baseline − tube) / baseline; exactly 0 when the two agree to
    ``precision.ZERO_RTOL`` (identical runs differ only by round-off)."""
    return relative_change(baseline, tube)


__all__ = ["ATTITUDE_AXES", "compute_metrics", "entry_time", "improvement"]
