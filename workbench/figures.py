"""Equivalents of the paper's Figures 1a, 1b, 2 and 3 from simulation results (headless).

Fig. 1a  Tube-MPC under random delay: positions (solid) and velocities (dashed) on the left,
         angles and rates on the right (deg, deg/s), nominal trajectory dotted.
Fig. 1b  Deviation norms against the bounds: ‖p − p_ref‖₂ and ‖Θ − Θ_ref‖₂ (the paper's
         "translational/rotational error"), the deviation ‖e_p‖₂, ‖e_Θ‖₂ of e = x − x_nom,
         the paper's heuristic radius 3.0668 and, when a certified set E is given, its bounds
         max_{e∈E} ‖e_p‖₂ ≤ ‖half-widths of E on p‖₂ and the same on Θ.
Fig. 2   Delay-free nominal MPC (the baseline).
Fig. 3   Nominal MPC under the constant two-step delay, with the baseline dashed for contrast.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg", force=False)  # headless unless a backend was chosen explicitly
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .metrics import PAPER_TUBE_RADIUS  # noqa: E402
from .simulate import SimResult  # noqa: E402
from .state import ATT, POS, RATE, VEL  # noqa: E402

DEG = 180.0 / np.pi
_AX = ("x", "y", "z")
_ROT = ("roll", "pitch", "yaw")
_COLORS = ("tab:blue", "tab:orange", "tab:green")


def _states_panel(axes, r: SimResult, *, nominal: bool, angle_unit: str = "deg",
                  ghost: SimResult | None = None) -> None:
    t = r.frame["time"].to_numpy()
    X = r.states()
    Xn = r.states("nom_") if nominal else None
    scale = DEG if angle_unit == "deg" else 1.0
    left, right = axes
    for i in range(3):
        c = _COLORS[i]
        left.plot(t, X[:, POS][:, i], color=c, label=f"p{_AX[i]}")
        left.plot(t, X[:, VEL][:, i] * 10, color=c, ls="--", label=f"10·v{_AX[i]}")
        right.plot(t, X[:, ATT][:, i] * scale, color=c, label=_ROT[i])
        right.plot(t, X[:, RATE][:, i] * scale * 10, color=c, ls="--", label=f"10·ω{_AX[i]}")
        if Xn is not None:
            left.plot(t[:-1], Xn[:-1, POS][:, i], color="k", ls=":", lw=0.8)
            right.plot(t[:-1], Xn[:-1, ATT][:, i] * scale, color="k", ls=":", lw=0.8)
        if ghost is not None:
            G = ghost.states()
            right.plot(ghost.frame["time"], G[:, ATT][:, i] * scale, color=c, ls="-.", lw=0.8,
                       alpha=0.6)
    unit = "deg" if angle_unit == "deg" else "rad"
    left.set(title="Translation", xlabel="t (s)", ylabel="p (m), 10·v (m/s)")
    right.set(title="Rotation", xlabel="t (s)", ylabel=f"Θ ({unit}), 10·ω ({unit}/s)")
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, ncol=2)
    if Xn is not None:
        left.plot([], [], color="k", ls=":", lw=0.8, label="nominal")
        left.legend(fontsize=7, ncol=2)
    if ghost is not None:
        right.plot([], [], color="gray", ls="-.", lw=0.8, label="delay-free")
        right.legend(fontsize=7, ncol=2)


def fig1a(tube: SimResult) -> plt.Figure:
    fig, axes = plt.subplots(1, 2, figsize=(11, 4), constrained_layout=True)
    _states_panel(axes, tube, nominal=True)
    fig.suptitle("Fig. 1a — Tube-MPC, random actuator delay d_k ∈ [0, %d]" % tube.scenario.delay_max)
    return fig


def position_bound(E: Any) -> float:
    """An upper bound on max_{e ∈ E} ‖e_p‖₂: the 2-norm of E's half-widths on p (m)."""
    return float(np.linalg.norm(np.asarray(E.extents())[POS]))


def attitude_bound(E: Any) -> float:
    """An upper bound on max_{e ∈ E} ‖e_Θ‖₂: the 2-norm of E's half-widths on Θ (rad)."""
    return float(np.linalg.norm(np.asarray(E.extents())[ATT]))


def fig1b(tube: SimResult, E: Any = None, radius: float = PAPER_TUBE_RADIUS) -> plt.Figure:
    t = tube.frame["time"].to_numpy()
    X, Xn = tube.states(), tube.states("nom_")
    x_ref = np.array(tube.scenario.x_ref)
    fig, ax = plt.subplots(figsize=(7, 4), constrained_layout=True)
    ax.semilogy(t, np.linalg.norm((X - x_ref)[:, POS], axis=1), color="tab:blue",
                label="‖p − p_ref‖ (m)")
    ax.semilogy(t, np.linalg.norm((X - x_ref)[:, ATT], axis=1), color="tab:orange",
                label="‖Θ − Θ_ref‖ (rad)")
    e = X[:-1] - Xn[:-1]
    ax.semilogy(t[:-1], np.maximum(np.linalg.norm(e[:, POS], axis=1), 1e-7), color="tab:blue",
                ls=":", label="‖p − p_nom‖ (m)")
    ax.semilogy(t[:-1], np.maximum(np.linalg.norm(e[:, ATT], axis=1), 1e-7), color="tab:orange",
                ls=":", label="‖Θ − Θ_nom‖ (rad)")
    ax.axhline(radius, color="red", ls="--", label=f"paper's heuristic radius {radius:g}")
    if E is not None:
        ax.axhline(position_bound(E), color="darkred", ls="-.", label="certified bound on ‖e_p‖ (m)")
        ax.axhline(attitude_bound(E), color="saddlebrown", ls="-.",
                   label="certified bound on ‖e_Θ‖ (rad)")
    entry = tube.metrics.get("entry_time", float("nan"))
    if np.isfinite(entry):
        ax.axvline(entry, color="gray", lw=0.8)
        ax.annotate(f"enters at t = {entry:g} s", (entry, radius), fontsize=8,
                    xytext=(5, 8), textcoords="offset points")
    ax.set_ylim(bottom=1e-6)  # e_0 = 0 exactly for the rigid tube; the floor keeps the scale readable
    ax.set(xlabel="t (s)", ylabel="norm", title="Fig. 1b — deviation norms and invariant bounds")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7)
    return fig


def fig2(baseline: SimResult) -> plt.Figure:
    fig, axes = plt.subplots(1, 2, figsize=(11, 4), constrained_layout=True)
    _states_panel(axes, baseline, nominal=False)
    fig.suptitle("Fig. 2 — nominal MPC without delay (baseline)")
    return fig


def fig3(delayed: SimResult, baseline: SimResult | None = None) -> plt.Figure:
    fig, axes = plt.subplots(1, 2, figsize=(11, 4), constrained_layout=True)
    _states_panel(axes, delayed, nominal=False, angle_unit="rad", ghost=baseline)
    fig.suptitle("Fig. 3 — nominal MPC, constant %d-step actuator delay"
                 % delayed.scenario.delay_constant)
    return fig


def save(fig: plt.Figure, out_dir: Path, name: str) -> list[Path]:
    """Write ``name``.png and ``name``.pdf into out_dir; closes the figure."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for ext in ("png", "pdf"):
        p = out_dir / f"{name}.{ext}"
        fig.savefig(p, dpi=130)
        paths.append(p)
    plt.close(fig)
    return paths


def write_paper_figures(results: dict[str, SimResult], out_dir: Path, E: Any = None) -> list[Path]:
    """Figures 1a, 1b, 2, 3 from ``cases.run_cases`` results, as PNG and PDF."""
    paths = []
    paths += save(fig1a(results["tube_random"]), out_dir, "fig1a_tube_states")
    paths += save(fig1b(results["tube_random"], E), out_dir, "fig1b_deviation_norms")
    paths += save(fig2(results["baseline"]), out_dir, "fig2_baseline")
    paths += save(fig3(results["nominal_delay"], results["baseline"]), out_dir,
                  "fig3_nominal_delay2")
    return paths


__all__ = ["attitude_bound", "fig1a", "fig1b", "fig2", "fig3", "position_bound", "save",
           "write_paper_figures"]
