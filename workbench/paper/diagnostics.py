"""The paper's numerical diagnostics (Sec. III-B, Sec. VII, Table II) beside the workbench's.

Every quantity is defined here precisely; norms are spectral (2-)norms unless stated:
block norms ‖A_ij‖₂ of the partition (p, v, Θ, ω), largest |entry| of the cross-coupling
blocks, cond₂(A), Euclidean row norms of A, rank of [B, AB, …, A¹¹B], closed-loop poles
λ(A − BK), ρ(A_cl), cond₂(Q), cond₂(R), the extreme eigenvalues of the DARE solution P, and the
QP size N·n_u + (N+1)·n_x.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from ..synthesis.lqr import controllability_gramian, spectral_radius
from ..synthesis.model import controllability_rank
from . import paper_values as PV
from .design import Design, design
from ..spacecraft.linearize import block, largest_coupling
from .nominal import nominal_model
from .scenario import Scenario


@dataclass(frozen=True)
class Row:
    quantity: str
    paper: Any
    workbench: Any
    note: str


def _poles_text(poles: np.ndarray) -> str:
    """Compact cluster text: 'a±bi (×k)' per distinct pair, to 4 decimals."""
    upper = poles[poles.imag >= -1e-12]
    keys: dict[tuple[float, float], int] = {}
    for z in upper:
        k = (round(z.real, 4), round(abs(z.imag), 4))
        keys[k] = keys.get(k, 0) + (2 if abs(z.imag) > 1e-12 else 1)
    return ", ".join(f"{a:.4f}±{b:.4f}i (×{n})" for (a, b), n in sorted(keys.items(), reverse=True))


def _row_norm_text(A: np.ndarray) -> str:
    return ", ".join(f"{v:.3f}" for v in sorted(set(np.round(np.linalg.norm(A, axis=1), 3))))


def diagnostics_rows(scenario: Scenario) -> list[Row]:
    """All Sec. III-B / VII / Table II rows; the note explains each non-reproduction."""
    d: Design = design(scenario)
    A, B = np.asarray(d.A), np.asarray(d.B)
    other = "x0" if scenario.linearization == "target" else "target"
    A_other = np.asarray(nominal_model(scenario.replace(linearization=other)).A)
    at_other = f"at the '{other}' linearisation point"
    ev_P = np.linalg.eigvalsh(d.P)
    Ts, m = scenario.Ts, scenario.mass
    cal = d.calibration
    try:
        controllability_gramian(A, B, None)
        gram_note = "infinite-horizon Gramian exists"
        gram_val = "exists"
    except ValueError:
        gram_val = "no solution"
        gram_note = (f"rho(A) = {spectral_radius(A):.6f}: W = A W A^T + B B^T has no solution; "
                     f"the workbench uses the {scenario.gramian_steps}-step finite Gramian")

    BN = PV.BLOCK_NORMS
    a_pp, a_pv = (float(np.linalg.norm(block(A, "p", c), 2)) for c in ("p", "v"))
    a_tt, a_tw = (float(np.linalg.norm(block(A, "Θ", c), 2)) for c in ("Θ", "ω"))
    b_v, b_w = float(np.linalg.norm(B[3:6], 2)), float(np.linalg.norm(B[9:12], 2))
    rank = controllability_rank(A, B)
    coupling_text = f"{PV.COUPLING_RANGE[0]:g} to {PV.COUPLING_RANGE[1]:g}"
    rows = [
        Row("||A_pp||", BN["A_pp"], a_pp, PV.agreement(BN["A_pp"], a_pp)),
        Row("||A_pv||", BN["A_pv"], a_pv, f"{PV.agreement(BN['A_pv'], a_pv)} (= Ts = {Ts:g} s)"),
        Row("||A_ThTh||", BN["A_ThTh"], a_tt, f"{PV.agreement(BN['A_ThTh'], a_tt)}; "
            f"{np.linalg.norm(block(A_other, 'Θ', 'Θ'), 2):.4f} {at_other}"),
        Row("||A_Thw||", BN["A_Thw"], a_tw, f"{PV.agreement(BN['A_Thw'], a_tw)} (= Ts = {Ts:g} s)"),
        Row("max|A_pTh|", coupling_text, largest_coupling(A, "p", "Θ"),
            "zero at u0 = 0 at any point: dR(Θ)F/dΘ vanishes when F = 0; the paper's value "
            "needs a non-zero operating force"),
        Row("max|A_vw|", coupling_text, largest_coupling(A, "v", "ω"),
            "zero at u0 = 0 for the same reason; "
            f"{largest_coupling(A_other, 'v', 'ω'):.2e} {at_other}"),
        Row("||B_v||", BN["B_v"], b_v, f"{PV.agreement(BN['B_v'], b_v, 0.05)} at the paper's 1-digit "
            f"precision; Ts/m with m = {m:g} kg (unstated mass)"),
        Row("||B_w||", BN["B_w"], b_w, f"{PV.agreement(BN['B_w'], b_w, 0.05)} at the paper's 1-digit "
            f"precision; Ts/J plus the r_off x F column (unstated J)"),
        Row("rank C", PV.RANK_C, rank, PV.agreement(PV.RANK_C, rank, 0.0)),
        Row("cond(A)", PV.COND_A, float(np.linalg.cond(A)),
            f"(1+sqrt2)^2 for Ts=2 double integrators; {np.linalg.cond(A_other):.3f} {at_other}"),
        Row("row norms of A", ", ".join(f"{v:g}" for v in PV.ROW_NORMS), _row_norm_text(A),
            "1.618 = ||[[1, 1], [0, 1]]||_2, the Ts = 1 double integrator; with "
            f"Ts = {Ts:g} the rows are [1, Ts] and [0, 1]; {_row_norm_text(A_other)} {at_other}"),
        Row("Wc = A Wc A^T + B B^T", "solved", gram_val, gram_note),
        Row("q_bias (p, v, Th, w)", "not stated", ", ".join(f"{q:.4g}" for q in d.q_bias),
            ("calibrated to the paper's poles (named step 'calibrate-poles'), "
             f"max pole error {cal.max_pole_error:.1e}") if cal else "given by the scenario"),
        Row("lambda(A_cl)", ", ".join(f"{r:g}±{i:g}i (×6)" for r, i in PV.POLES.values()),
            _poles_text(d.closed_loop_poles),
            "matches by calibration of Q_bias, not independently" if cal and cal.success
            else "Q_bias given, not calibrated" if not cal else "calibration did not converge"),
        Row("rho(A_cl)", PV.TABLE2["rho_A_cl"], d.rho,
            "matches by calibration" if cal and cal.success else "see lambda(A_cl)"),
        Row("cond(Q)", PV.TABLE2["cond_Q"], float(np.linalg.cond(d.Q)),
            "follows from the calibrated Q_bias and the Gramian scaling; not forced"),
        Row("cond(R)", PV.TABLE2["cond_R"], float(np.linalg.cond(d.R)),
            f"{PV.agreement(PV.TABLE2['cond_R'], float(np.linalg.cond(d.R)))}: forces weighted "
            f"{np.linalg.cond(d.R):g}x torques (assumed)"),
        Row("lambda_min(P)", PV.TABLE2["lambda_min_P"], float(ev_P[0]),
            "depends on the unstated absolute scale of R (and of Q); only ratios are comparable"),
        Row("lambda_max(P)", PV.TABLE2["lambda_max_P"], float(ev_P[-1]),
            f"same; cond(P) = {ev_P[-1] / ev_P[0]:.4g} vs the paper's "
            f"{PV.TABLE2['lambda_max_P'] / PV.TABLE2['lambda_min_P']:.4g}"),
        Row("alpha_Q, alpha_R", f"{PV.ALPHA['Q']:g}, {PV.ALPHA['R']:g}", f"{scenario.alpha_Q:g}, {scenario.alpha_R:g}",
            "as stated" if (scenario.alpha_Q, scenario.alpha_R) == (PV.ALPHA["Q"], PV.ALPHA["R"]) else "changed"),
        Row("QP decision variables", PV.TABLE2["decision_variables"], scenario.decision_variables,
            f"{PV.agreement(PV.TABLE2['decision_variables'], scenario.decision_variables, 0.0)}: "
            f"N n_u + (N+1) n_x = {scenario.N}·{B.shape[1]} + {scenario.N + 1}·{A.shape[0]}, counting the initial state"),
    ]
    return rows


def _number(v: Any) -> float:
    """The value as a float, NaN when it is not one number (a range, a list, a word)."""
    if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, float, np.integer, np.floating)):
        return float("nan")
    return float(v)


def _text(v: Any) -> str:
    if isinstance(v, (float, np.floating)):
        return f"{float(v):.6g}"
    return str(v)


#: Columns of ``diagnostics_table``: ``paper`` and ``workbench`` are numeric (NaN where the value
#: is not a single number), ``paper_text`` and ``workbench_text`` always hold the value as text.
COLUMNS = ("quantity", "paper", "paper_text", "workbench", "workbench_text", "note")


def diagnostics_table(scenario: Scenario) -> pd.DataFrame:
    """The rows as a DataFrame with the typed columns ``COLUMNS``."""
    rows = [{"quantity": r.quantity, "paper": _number(r.paper), "paper_text": _text(r.paper),
             "workbench": _number(r.workbench), "workbench_text": _text(r.workbench),
             "note": r.note} for r in diagnostics_rows(scenario)]
    return pd.DataFrame(rows, columns=list(COLUMNS))
