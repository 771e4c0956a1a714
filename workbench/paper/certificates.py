"""Tables for ``workbench certificates``: the conservatism table and the Table I reproduction.

``certificates_table``: one row per certificate × disturbance model, extents per state group in
display units (m, m/s, deg, deg/s: the largest per-coordinate half-width in the group), log-volume,
input range consumed by −KE per channel, verification figures and compute time.
``table1``: w̄ and s̄ by subsystem, paper | workbench | note, for every reading of the paper's
ambiguous Table I (which end of the w̄ ranges, angle units, equation form, semi-axis reading).
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np
import pandas as pd

from ..certificates import CERTIFICATE_NAMES, Certificate, certify
from ..certificates import certify as _certify
from ..certificates.cache import cached_certify
from ..certificates.export import export_certificate
from ..certificates.lyapunov import lyapunov_matrix
from ..certificates.tube_radius import tube_radius
from ..sets import ConvexSet
from ..ties import argmax_tied, argmin_tied
from . import paper_values
from .design import design as _design
from .design import input_consumption
from .disturbances import (
    DISTURBANCE_MODELS,
    PAPER_WBAR_RANGES,
    DisturbanceModel,
    disturbance_set,
    paper_wbar,
)
from .scenario import Scenario
from ..spacecraft.state import GROUP_DISPLAY_SCALE, GROUP_UNITS, GROUPS, INPUT_NAMES

GROUP_COLUMNS = {"position": "position_m", "velocity": "velocity_m_s", "attitude": "attitude_deg",
                 "rate": "rate_deg_s"}
#: Table I s̄ as printed (display units).
PAPER_SBAR = paper_values.SBAR


def group_extents(extents: np.ndarray) -> dict[str, float]:
    """Largest half-width per state group, in display units."""
    return {GROUP_COLUMNS[g]: float(np.max(extents[sl]) * GROUP_DISPLAY_SCALE[g]) for g, sl in GROUPS.items()}


def _summary(params: dict) -> str:
    keys = ("lambda", "s", "alpha", "eps", "rho_abs_Acl", "inf_norm_abs_Acl", "form", "formulation",
            "heuristic_radius", "mrpi_upper", "transient_factor")
    out = []
    for k in keys:
        if k in params and params[k] is not None:
            v = params[k]
            out.append(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}")
    return ", ".join(out)


def certificates_table(scenario: Scenario, certificates=CERTIFICATE_NAMES, disturbances=DISTURBANCE_MODELS,
                       design=None, verify: bool = True, export_dir=None) -> pd.DataFrame:
    """One row per certificate × disturbance model (see the module docstring).

    Each certificate comes from the on-disk cache when it holds it (``cache.cached_certify``:
    the stored set is proved again on read, its sampled falsification record is reused), else
    it is built, proved and falsification-tested. ``export_dir``: also write each certificate
    as JSON there (``workbench.certificates.export.export_certificate``).
    """

    design = design or _design(scenario)
    rows = []
    for dname in disturbances:
        model = disturbance_set(dname, scenario, design)
        for cname in certificates:
            t0 = time.perf_counter()
            row: dict = {"certificate": cname, "disturbance": dname}
            try:
                # verify=True is certify's default: left out, so that the entry is the one
                # tube_policy.tube_certificate stores for the same (A_cl, W)
                cert = cached_certify(cname, design.A_cl, model.set, disturbance=dname,
                                      **({} if verify else {"verify": False}))
            except (ValueError, RuntimeError) as exc:
                row.update(exists=False, label="error", verdict="none", verified=False, status=str(exc))
                rows.append(row)
                continue
            v = cert.verification
            if export_dir is not None:
                row["exported"] = str(export_certificate(cert, export_dir))
            row.update(exists=cert.exists,
                       label=("no set" if not cert.exists else
                              ("heuristic" if cert.heuristic else "rigorous") + (", proved RPI" if cert.verified else "")),
                       verdict=cert.verdict, verified=cert.verified, growth=cert.growth, status=cert.status)
            if cert.proof is not None:
                row["proof"] = cert.proof.method
                row["repair_inflation"] = cert.params.get("repair_inflation")
            if cert.set is not None:
                row.update(group_extents(cert.set.extents()))
                row["log_volume"] = cert.set.log_volume()
                cons = input_consumption(design, cert.set, scenario)
                row.update({f"u_{nm}_consumed": float(c) for nm, c in zip(INPUT_NAMES, cons)})
                row["inputs_fit"] = bool(np.all(cons < 1.0))
            if v is not None:
                row.update(support_violation=v.support_violation_fraction,
                           simulation_violation=v.simulation_violation_fraction,
                           **{f"sampled_excursion_{v.steps}_steps": v.worst_excursion})
            row["compute_time_s"] = cert.compute_time
            row["total_time_s"] = time.perf_counter() - t0
            row["params"] = _summary(cert.params)
            rows.append(row)
    cols = ["certificate", "disturbance", "exists", "label", "verdict", "verified", "growth", *GROUP_COLUMNS.values(),
            "log_volume", *[f"u_{n}_consumed" for n in INPUT_NAMES], "inputs_fit", "proof", "repair_inflation",
            "support_violation", "simulation_violation", *sorted({k for r in rows for k in r if k.startswith("sampled_excursion")}),
            "compute_time_s", "total_time_s", "status", "params", "exported"]
    df = pd.DataFrame(rows)
    return df.reindex(columns=[c for c in cols if c in df.columns])


def lyapunov_readings(A_cl: np.ndarray, wbar: np.ndarray, form: str) -> dict[str, np.ndarray]:
    """s̄ per group (internal units) under two readings of "semi-axes √λ_i(P)".

    'extent': √P_ii, the half-width of the ellipsoid along each coordinate (max over the group);
    'axis': the principal semi-axes √λ_i(P), each assigned to the state group holding most of
    its eigenvector (max over the group).
    """
    P = lyapunov_matrix(A_cl, wbar, form)
    ext = np.sqrt(np.clip(np.diag(P), 0, None))
    lam, V = np.linalg.eigh(P)
    share = np.stack([np.sum(V[sl] ** 2, axis=0) for sl in GROUPS.values()])
    owner = argmax_tied(share, axis=0)  # an eigenvector split evenly goes to the first group
    axis = np.array([np.sqrt(max(lam[owner == g].max(), 0.0)) if np.any(owner == g) else math.nan
                     for g in range(len(GROUPS))])
    return {"extent": np.array([ext[sl].max() for sl in GROUPS.values()]), "axis": axis}


def _best_ratio(row) -> float:
    """workbench/paper at whichever end of the w̄ range is closer to the printed value."""
    lo, hi = row.workbench_lower / row.paper, row.workbench_upper / row.paper
    return lo if abs(math.log(lo)) <= abs(math.log(hi)) else hi


def _fmt_range(a: float, b: float) -> str:
    lo, hi = min(a, b), max(a, b)
    return f"{lo:.3g}" if math.isclose(lo, hi, rel_tol=5e-3) else f"{lo:.3g}–{hi:.3g}"


def table1(scenario: Scenario, design=None) -> pd.DataFrame:
    """Table I: w̄ and s̄ by subsystem, paper | workbench | note, for every reading."""

    design = design or _design(scenario)
    A = np.asarray(design.A_cl)
    rows = []
    groups = list(GROUPS)
    for g in groups:
        lo, hi = PAPER_WBAR_RANGES[g]
        rows.append({"quantity": "wbar", "subsystem": g, "units": GROUP_UNITS[g] if g in ("position", "velocity")
                     else ("deg or rad" if g == "attitude" else "deg/s or rad/s"),
                     "paper": f"{lo:g}–{hi:g}", "workbench": f"{lo:g}–{hi:g}", "workbench_lower": lo,
                     "workbench_upper": hi,
                     "note": "as printed; per-axis values and units of the angular rows are not given: "
                             "both ends and both unit readings are evaluated below"})
    best = None
    for form in ("paper", "covariance"):
        for unit in ("deg", "rad"):
            lo_r = lyapunov_readings(A, paper_wbar("lower", unit), form)
            hi_r = lyapunov_readings(A, paper_wbar("upper", unit), form)
            for reading in ("axis", "extent"):
                for k, g in enumerate(groups):
                    scale = GROUP_DISPLAY_SCALE[g]
                    a, b = lo_r[reading][k] * scale, hi_r[reading][k] * scale
                    err = max(abs(math.log(a / PAPER_SBAR[g])), abs(math.log(b / PAPER_SBAR[g]))) \
                        if a > 0 and b > 0 else math.inf
                    rows.append({"quantity": f"sbar [{form} form, {reading}, angles in {unit}]", "subsystem": g,
                                 "units": GROUP_UNITS[g], "paper": PAPER_SBAR[g], "workbench": _fmt_range(a, b),
                                 "workbench_lower": min(a, b), "workbench_upper": max(a, b), "note": "",
                                 "_key": (form, unit, reading), "_err": min(
                                     abs(math.log(a / PAPER_SBAR[g])) if a > 0 else math.inf,
                                     abs(math.log(b / PAPER_SBAR[g])) if b > 0 else math.inf)})
    df = pd.DataFrame(rows)
    sb = df[df["_key"].notna()]
    worst = sb.groupby("_key")["_err"].max()
    # the reading whose worst group is closest to the print; readings tied (the covariance form
    # has the paper form's spectrum) go to the first key in sorted order, not to round-off
    best = worst.index[argmin_tied(worst.to_numpy())]
    for key, err in worst.items():
        form, unit, reading = key
        what = ("P = A_cl^T P A_cl + W (as printed)" if form == "paper" else "P = A_cl P A_cl^T + W (covariance)")
        how = ("principal semi-axes sqrt(lambda_i(P)) grouped by eigenvector" if reading == "axis"
               else "per-coordinate half-widths sqrt(P_ii)")
        sel = sb[sb["_key"] == key]
        ratios = ", ".join(f"{r.subsystem} x{_best_ratio(r):.3g}" for r in sel.itertuples())
        tag = "closest reading" if key == best else "alternative reading"
        note = (f"{tag}: {what}, {how}; workbench/paper at the better end of each wbar range: {ratios}. "
                "Heuristic: not RPI (see the certificates table)")
        if form == "covariance":
            note += ("; same spectrum as the paper form with position<->velocity and attitude<->rate "
                     "swapped, i.e. the numbers in the physically sensible places")
        if key == best:
            note += "; remaining gaps are plausibly the unstated Q (A_cl is calibrated to the poles only)"
        df.loc[df["_key"] == key, "note"] = note
    # the rigorous extent for the same (upper, deg) box, beside the printed numbers

    W = disturbance_set("paper-box", scenario, design).set
    for cname in ("mrpi-eps", "lmi-logdet"):
        cert = _certify(cname, A, W, disturbance="paper-box", verify=False)
        ext = group_extents(cert.set.extents())
        for g in groups:
            v = ext[GROUP_COLUMNS[g]]
            df.loc[len(df)] = {"quantity": f"sbar [true RPI: {cname}]", "subsystem": g, "units": GROUP_UNITS[g],
                               "paper": PAPER_SBAR[g], "workbench": f"{v:.3g}", "workbench_lower": v,
                               "workbench_upper": v, "_key": None, "_err": None,
                               "note": "rigorous RPI set for the paper box (upper ends, angles in deg): what a "
                                       "tube must actually cover; "
                                       + ("outer eps-approximation of the minimal RPI set" if cname == "mrpi-eps"
                                          else "minimum-volume LMI ellipsoid")}
    df = df.drop(columns=["_key", "_err"])
    return _typed_paper(pd.concat([df, _tube_radius_rows(A, W)], ignore_index=True))


def _typed_paper(df: pd.DataFrame) -> pd.DataFrame:
    """``paper`` as a float column (NaN where the paper prints a range or words) beside
    ``paper_text``, the value as printed."""
    text = df["paper"].map(lambda v: v if isinstance(v, str) else f"{v:g}")
    out = df.assign(paper=pd.to_numeric(df["paper"], errors="coerce").astype(float))
    out.insert(out.columns.get_loc("paper") + 1, "paper_text", text)
    return out


def _tube_radius_rows(A: np.ndarray, W) -> pd.DataFrame:
    """Sec. VII tube radius ‖w‖∞/(1 − ρ) ≈ 3.0668: the heuristic under both w̄ readings, the ‖w‖∞
    it implies, and the rigorous sup ‖e‖∞ for the paper box."""
    p = tube_radius(A, W).params
    rho = p["rho"]
    implied_w_inf = paper_values.TUBE_RADIUS * (1.0 - rho)
    raw = max(hi for _, hi in PAPER_WBAR_RANGES.values())  # 0.083 if the printed numbers are used as-is
    return pd.DataFrame([
        {"quantity": "tube radius ||w||inf/(1-rho)", "subsystem": "all", "units": "mixed",
         "paper": paper_values.TUBE_RADIUS, "workbench": f"{p['heuristic_radius']:.4g}–{raw / (1 - rho):.4g}",
         "workbench_lower": p["heuristic_radius"], "workbench_upper": raw / (1 - rho),
         "note": f"rho = {rho:.5f}; lower: ||wbar||inf = {p['w_inf']:g} (angles in deg, converted), upper: "
                 f"{raw:g} (printed numbers taken as-is); no reading of Table I gives 3.0668"},
        {"quantity": "||w||inf implied by the tube radius", "subsystem": "all", "units": "mixed",
         "paper": f"{min(lo for lo, _ in PAPER_WBAR_RANGES.values()):g}–{raw:g} (Table I)",
         "workbench": f"{implied_w_inf:.4g}", "workbench_lower": implied_w_inf,
         "workbench_upper": implied_w_inf,
         "note": "3.0668·(1 − rho): larger than every printed wbar, so the radius and Table I disagree"},
        {"quantity": "rigorous sup ||e||inf (minimal RPI set)", "subsystem": "all", "units": "mixed",
         "paper": paper_values.TUBE_RADIUS, "workbench": f"{p['mrpi_lower']:.4g}–{p['mrpi_upper']:.4g}",
         "workbench_lower": p["mrpi_lower"], "workbench_upper": p["mrpi_upper"],
         "note": f"F_s ⊆ F_inf ⊆ F(alpha, s) for the paper box; the heuristic omits the transient factor "
                 f"sup_k ||A_cl^k||inf = {p['transient_factor']:.3g} of the non-normal A_cl"},
    ])


__all__ = ["PAPER_SBAR", "certificates_table", "group_extents", "lyapunov_readings", "table1"]


def compute_certificate(name: str, scenario: Scenario, disturbance: str | DisturbanceModel | ConvexSet | None = None,
                        design=None, *, verify: bool = True, verify_options: dict | None = None,
                        **options: Any) -> Certificate:
    """Certificate ``name`` for the scenario's A_cl and a disturbance model (name, model or set)."""
    if name not in CERTIFICATE_NAMES:
        raise ValueError(f"certificate {name!r} is not one of {list(CERTIFICATE_NAMES)}")
    if design is None:
        design = _design(scenario)
    if isinstance(disturbance, ConvexSet):
        W, label = disturbance, "custom"
    else:
        model = disturbance if isinstance(disturbance, DisturbanceModel) else disturbance_set(disturbance, scenario, design)
        W, label = model.set, model.name
    return certify(name, design.A_cl, W, disturbance=label, verify=verify, verify_options=verify_options, **options)
