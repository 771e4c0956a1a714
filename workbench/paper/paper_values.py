"""Every number the reference paper prints, in one registry (the paper layer reads them from here).

*Delay-Robust Tube Model-Predictive Control for Six-DOF Spacecraft Rendezvous and Docking*:
Sec. III-B (block norms, rank), Sec. VII (tube radius, poles, bounds, peaks, conditioning),
Table I (w̄, s̄), Table II (conditioning), Table III and the control-effort table. Values are as
printed, in the paper's units; ranges are (low, high) tuples. Nothing here is computed.
"""

from __future__ import annotations

import math

#: Sec. VII: "tube radius ≈ ‖w‖∞/(1 − ρ) ≈ 3.0668" (the bound drawn in Fig. 1b).
TUBE_RADIUS = 3.0668

#: Sec. VII: closed-loop poles, (modulus of the real part, imaginary part) per cluster (×6 each).
POLES = {"translation": (0.9639, 0.0182), "rotation": (0.8507, 0.0682)}

#: Sec. III-B: block norms and controllability rank; Sec. VII: cond(A) and the row norms.
BLOCK_NORMS = {"A_pp": 1.00, "A_pv": 2.00, "A_ThTh": 1.00, "A_Thw": 2.00, "B_v": 4e-3, "B_w": 2e-2}
COUPLING_RANGE = (1e-3, 1e-2)  # "entries of order 10⁻³–10⁻²" of A_pΘ and A_vω
RANK_C = 12
COND_A = 5.83
ROW_NORMS = (0.999, 1.618, 2.236)

#: Table II.
TABLE2 = {"cond_Q": 3.20e3, "cond_R": 10.0, "lambda_min_P": 0.0398, "lambda_max_P": 528.68,
          "rho_A_cl": 0.964, "decision_variables": 822}

#: Sec. VII: tuning multipliers α_Q, α_R.
ALPHA = {"Q": 20.0, "R": 1.0}

#: Table I: w̄ ranges per group and s̄ (m, m/s, deg, deg/s).
WBAR_RANGES: dict[str, tuple[float, float]] = {
    "position": (0.051, 0.052), "velocity": (0.051, 0.052),
    "attitude": (0.060, 0.083), "rate": (0.060, 0.083),
}
SBAR = {"position": 0.16, "velocity": 6.67, "attitude": 0.09, "rate": 0.74}

#: Table III: metric -> (nominal, tube, improvement %), errors in rad.
TABLE3: dict[str, tuple[float, float, float]] = {
    "rms_roll": (0.0306, 0.0234, 23.3), "rms_pitch": (0.0258, 0.0198, 23.4),
    "rms_yaw": (0.0189, 0.0171, 9.2), "max_roll": (0.0761, 0.0647, 15.0),
    "max_pitch": (0.0667, 0.0600, 10.0), "max_yaw": (0.0521, 0.0511, 1.9),
}
#: The control-effort trade-off table: metric -> (nominal, tube).
EFFORT: dict[str, tuple[float, float]] = {"rms_effort": (1.4157, 2.2030), "peak_effort": (6.3394, 10.5778)}
#: Sec. VII peaks: |u_F|max = 7.58 N, |u_τ|max = 0.13 N·m (the paper does not say which case).
PEAKS: dict[str, float] = {"peak_force": 7.58, "peak_torque": 0.13}

#: Sec. III-B: the literal operating point x0 (p, v, Θ, ω) and the force/torque bounds.
X0: tuple[float, ...] = (-50.0, 40.3, -10.5, 0.01, 0.02, 0.04, 0.03, -0.06, 0.01, 0.005, 0.003, 0.002)
U_MAX: tuple[float, ...] = (20.0, 20.0, 20.0, 5.0, 5.0, 5.0)
TS = 2.0
HORIZON = 45
DELAY_RANGE = (0, 3)  # "d_k ∈ [0, 3]" steps


def agreement(paper: float, workbench: float, rtol: float = 0.01) -> str:
    """'reproduces' when |workbench/paper − 1| ≤ rtol, else 'differs (×ratio)': computed, never typed."""
    if not (math.isfinite(paper) and math.isfinite(workbench)):
        return "not comparable"
    if paper == 0:
        return "reproduces" if abs(workbench) <= rtol else f"differs ({workbench:.3g} vs 0)"
    ratio = workbench / paper
    return "reproduces" if abs(ratio - 1.0) <= rtol else f"differs (x{ratio:.3g})"


__all__ = ["ALPHA", "BLOCK_NORMS", "COND_A", "COUPLING_RANGE", "DELAY_RANGE", "EFFORT", "HORIZON", "PEAKS",
           "POLES", "RANK_C", "ROW_NORMS", "SBAR", "TABLE2", "TABLE3", "TS", "TUBE_RADIUS", "U_MAX",
           "WBAR_RANGES", "X0", "agreement"]
