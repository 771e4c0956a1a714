"""The paper's three benchmark cases (Sec. VIII-C), Table III beside the paper, and the ablation
of docs/paper_reading.md, item 6: what makes Tube-MPC and nominal MPC differ at all.

Cases (all on the nonlinear plant from x0, actuator delay unless the scenario says otherwise):
  baseline       nominal MPC, no delay                               (Fig. 2)
  nominal_delay  nominal MPC, constant delay d = scenario.delay_constant (2)   (Fig. 3)
  tube_random    Tube-MPC, random d_k ∈ [0, d̄] (seeded)              (Fig. 1)
  nominal_random nominal MPC under the *same* random realisation — the like-for-like
                 comparison the paper's bullet list describes ("the same delay realization")

The paper's Table III compares a "Nominal" and a "Tube-MPC" column; we put its nominal column
beside both of ours (constant 2-step delay, and the same random realisation) and compute the
paper's improvement formula 100·(nominal − tube)/nominal on each.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np
import pandas as pd

from ..precision import ZERO_RTOL, format_float
from . import paper_values
from .metrics import ATTITUDE_AXES, improvement
from .scenario import Scenario
from .simulate import SimOptions, SimResult, certification_summary, simulate_many
from ..spacecraft.state import INPUT_NAMES

#: Table III, the control-effort table and the Sec. VII peaks as printed (``paper_values``).
PAPER_TABLE3, PAPER_EFFORT, PAPER_PEAKS = paper_values.TABLE3, paper_values.EFFORT, paper_values.PEAKS

Progress = Callable[[str], None] | None


@dataclass(frozen=True)
class BenchmarkCase:
    key: str
    label: str
    options: SimOptions


def paper_cases(scenario: Scenario, tube: SimOptions | None = None) -> tuple[BenchmarkCase, ...]:
    """The three cases of Sec. VIII-C plus the same-realisation nominal run.

    ``tube`` overrides the Tube-MPC options (certificate, gain, variant …); its delay schedule
    is always the seeded random one, shared by ``nominal_random``.
    """
    t = (tube or SimOptions(controller="tube")).replace(controller="tube", delay_schedule="random")
    d, dbar = scenario.delay_constant, scenario.delay_max
    return (
        BenchmarkCase("baseline", "nominal MPC, no delay", SimOptions(delay_schedule="none")),
        BenchmarkCase("nominal_delay", f"nominal MPC, constant {d}-step delay",
                      SimOptions(delay_schedule="constant")),
        BenchmarkCase("tube_random", f"Tube-MPC, random d_k in [0, {dbar}]", t),
        BenchmarkCase("nominal_random", f"nominal MPC, same random d_k in [0, {dbar}]",
                      t.replace(controller="nominal", tube=None, x_tighten=None,
                                u_tighten=None, ancillary_q_scale=1.0, ancillary_r_scale=1.0)),
    )


def run_cases(scenario: Scenario, cases: tuple[BenchmarkCase, ...] | None = None,
              progress: Progress = None) -> dict[str, SimResult]:
    """Simulate every case in lockstep (``simulate_many``); each is deterministic for the seed."""
    cases = cases or paper_cases(scenario)
    results = _run_unique(scenario, [c.options for c in cases])
    if progress:
        progress("cases")
    return {c.key: results[c.options] for c in cases}


def _run_unique(scenario: Scenario, options: list[SimOptions],
                known: dict[SimOptions, SimResult] | None = None) -> dict[SimOptions, SimResult]:
    """Each distinct option set simulated once, all of them sharing the batched plant step.

    ``known``: runs of this scenario already simulated (SimOptions -> SimResult); they are taken
    as they are (a closed loop is deterministic for its options and seed, and a run's numbers
    do not depend on which runs share its batched plant step), the others are simulated.
    """
    unique = list(dict.fromkeys(options))
    known = {o: r for o, r in (known or {}).items() if r.scenario == scenario}
    todo = [o for o in unique if o not in known]
    new = dict(zip(todo, simulate_many(scenario, todo))) if todo else {}
    return {o: known[o] if o in known else new[o] for o in unique}


def _applied(r: SimResult) -> np.ndarray:
    return r.frame[["u_" + n for n in INPUT_NAMES]].to_numpy()[:-1]


def input_gap(a: SimResult, b: SimResult) -> float:
    """max_k ‖u_a,k − u_b,k‖_∞ of the applied inputs (N or N·m); exactly 0 when it is below
    ``precision.ZERO_RTOL`` times the largest applied input (identical loops up to round-off)."""
    ua, ub = _applied(a), _applied(b)
    scale = max(float(np.max(np.abs(ua), initial=0.0)), float(np.max(np.abs(ub), initial=0.0)))
    gap = float(np.max(np.abs(ua - ub), initial=0.0))
    return 0.0 if gap <= ZERO_RTOL * scale else gap


def _tube_reason(tr: SimResult, nr: SimResult) -> str:
    """Why tube and nominal MPC differ (or not) under the same delay realisation, from the data."""
    gap = input_gap(tr, nr)
    if gap < 1e-6:
        shown = "0 up to round-off" if gap == 0 else format_float(gap, 2)
        return ("tube and nominal MPC apply identical inputs under the same delays (max |du| = "
                f"{shown}): LQR ancillary gain, DARE terminal cost and no active bound give "
                f"u = -Kx for both (docs/paper_reading.md, item 6); the gap to the d = "
                f"{tr.scenario.delay_constant} column is the delay schedule")
    b = tr.qp_bounds
    box = (f"; the tightened QP box is |F| <= {np.min(b['u_max'][:3]):.3g} N, "
           f"|tau| <= {np.min(b['u_max'][3:]):.3g} N m against an unconstrained LQR peak of "
           f"{nr.metrics['peak_force']:.3g} N") if b is not None else ""
    return (f"tube and nominal MPC differ under the same delays (max |du| = {gap:.3g}) because "
            f"the tube's tightening is active ({tr.tube_source or 'explicit'}){box}")


def _row_note(key: str, pi: float, recomputed: float, results: dict[str, SimResult]) -> list[str]:
    note = []
    if abs(recomputed - pi) > 0.05:
        note.append(f"the paper's own columns give {recomputed:.1f} %, not {pi} %")
    if key.startswith("max_"):
        axis = key[4:]
        x0 = abs(results["baseline"].states()[0, 6 + ATTITUDE_AXES.index(axis)])
        if all(abs(r.metrics[key] - x0) < 1e-12 for r in results.values()):
            note.append(f"the maximum is the initial |{axis}_0| = {x0:g} rad in every case: no "
                        "controller can change it")
    return note


def table3(results: dict[str, SimResult]) -> pd.DataFrame:
    """Table III and the effort table: paper | workbench (both nominal readings) | note."""
    nd, tr, nr = results["nominal_delay"], results["tube_random"], results["nominal_random"]
    why = _tube_reason(tr, nr)
    rows = []
    for key, (pn, pt, pi) in PAPER_TABLE3.items():
        recomputed = improvement(pn, pt)
        wn, wt, wr = nd.metrics[key], tr.metrics[key], nr.metrics[key]
        note = _row_note(key, pi, recomputed, results) + [why]
        rows.append({"metric": f"{key.replace('_', ' ')} (rad)", "paper nominal": pn,
                     "paper tube": pt, "paper impro %": pi, "paper impro % (recomputed)": recomputed,
                     "wb nominal d=2": wn, "wb tube random": wt,
                     "wb impro % vs d=2": improvement(wn, wt),
                     "wb nominal same d_k": wr, "wb impro % same d_k": improvement(wr, wt),
                     "note": "; ".join(note)})
    effort_notes = {
        "rms_effort": ("RMS over the run of ||u_k||_2 (all six channels; the paper defines no "
                       "metric). " + ("The tube uses less effort: its tightened box caps the "
                                      "nominal plan, the opposite of the paper's trade-off"
                                      if tr.metrics["rms_effort"] < nr.metrics["rms_effort"] else
                                      "The tube uses at least as much effort as nominal MPC")),
        "peak_effort": ("max_k ||u_k||_2; the paper's 6.34 is below its own |u_F|max = 7.58 N, "
                        "impossible for any norm over channels that include F (docs/paper_reading.md, item 8)"),
    }
    for key, (pn, pt) in PAPER_EFFORT.items():
        wn, wt, wr = nd.metrics[key], tr.metrics[key], nr.metrics[key]
        rows.append({"metric": f"{key.replace('_', ' ')} (SI, 2-norm of u)", "paper nominal": pn,
                     "paper tube": pt, "paper impro %": float("nan"),
                     "paper impro % (recomputed)": improvement(pn, pt),
                     "wb nominal d=2": wn, "wb tube random": wt,
                     "wb impro % vs d=2": improvement(wn, wt), "wb nominal same d_k": wr,
                     "wb impro % same d_k": improvement(wr, wt), "note": effort_notes[key]})
    first = np.abs(results["baseline"].frame[["u_Fx", "u_Fy", "u_Fz"]].to_numpy()[0]).max()
    peak_notes = {
        "peak_force": (f"max_k max_i |F_i,k|; nominal MPC's peak is its first input -K x0 "
                       f"({first:.3g} N): it scales with the unstated mass and weights"
                       + ("; the tube's is capped by its tightened box" if tr.qp_bounds is not None and
                          tr.metrics["peak_force"] < nr.metrics["peak_force"] - 1e-6 else "")),
        "peak_torque": ("max_k max_i |tau_i,k|; set by r_off x F and the attitude transient, "
                        "with r_off unstated (1 cm per axis here)"),
    }
    for key, p in PAPER_PEAKS.items():
        unit = "N" if key == "peak_force" else "N m"
        rows.append({"metric": f"{key.replace('_', ' ')} ({unit})", "paper nominal": p,
                     "paper tube": p, "paper impro %": float("nan"),
                     "paper impro % (recomputed)": float("nan"),
                     "wb nominal d=2": nd.metrics[key], "wb tube random": tr.metrics[key],
                     "wb impro % vs d=2": float("nan"), "wb nominal same d_k": nr.metrics[key],
                     "wb impro % same d_k": float("nan"), "note": peak_notes[key]})
    c = tr.metrics["contained_fraction"]
    rows.append({"metric": "fraction of steps with x - x_nom in E", "paper nominal": float("nan"),
                 "paper tube": 1.0, "paper impro %": float("nan"),
                 "paper impro % (recomputed)": float("nan"), "wb nominal d=2": float("nan"),
                 "wb tube random": c, "wb impro % vs d=2": float("nan"),
                 "wb nominal same d_k": float("nan"), "wb impro % same d_k": float("nan"),
                 "note": ("paper: 'remain confined within the certified ellipsoidal tube'; "
                          + (tr.notes[0] if tr.notes else "")) if np.isfinite(c) else
                         "no certified set was used for the tube case"})
    return pd.DataFrame(rows)


def text_claims(results: dict[str, SimResult]) -> pd.DataFrame:
    """The quantitative claims of Sec. VIII (figures and text) beside what the data shows."""
    b, nd, tr, nr = (results[k] for k in ("baseline", "nominal_delay", "tube_random",
                                          "nominal_random"))
    rows = []

    def add(claim: str, paper: str, wb: str, note: str) -> None:
        rows.append({"claim (paper)": claim, "paper": paper, "workbench": wb, "note": note})

    sc = tr.scenario
    p0 = float(np.linalg.norm(np.array(sc.x0[:3]) - np.array(sc.x_ref[:3])))
    add(f"Fig. 1b: ||p - p_ref|| enters the radius {paper_values.TUBE_RADIUS:g} and stays", "t ~ 200 s",
        f"tube {tr.metrics['entry_time']:g} s, nominal (same d_k) {nr.metrics['entry_time']:g} s, "
        f"delay-free {b.metrics['entry_time']:g} s",
        f"set by the translational poles {sc.pole_translation[0]:g} +/- {sc.pole_translation[1]:g}i "
        f"({'calibrated' if sc.q_bias_mode == 'calibrate-poles' else 'given Q_bias'}) and "
        f"|p0 - p_ref| = {p0:.3g} m; the tube's tightened force box slows the approach when it is active")
    X = tr.states() - np.array(tr.scenario.x_ref)
    ratio = np.max(np.linalg.norm(X[:, 6:9], axis=1)) / np.max(np.linalg.norm(X[:, 0:3], axis=1))
    add("Fig. 1b: rotational deviations an order of magnitude smaller", "<= 0.1",
        f"max ||Theta|| / max ||p|| = {ratio:.2g}", "rad against m: a units-dependent comparison")
    x0 = np.abs(b.states()[0, 6:9])
    parts = []
    for i, a in enumerate(("roll", "pitch")):
        peak = nd.metrics[f"max_{a}"]
        if abs(peak - x0[i]) < 1e-12:
            parts.append(f"{a}'s maximum is its initial value {x0[i]:g} rad")
        else:
            parts.append(f"{a} overshoots to {peak:.3g} rad (delay-free {b.metrics[f'max_{a}']:.3g})")
    above = nd.metrics["max_roll"] > 0.10 or nd.metrics["max_pitch"] > 0.10
    add(f"Fig. 3: roll and pitch peaks under a {nd.scenario.delay_constant}-step delay", "> 0.10 rad",
        f"max roll {nd.metrics['max_roll']:.3g}, max pitch {nd.metrics['max_pitch']:.3g} rad",
        "; ".join(parts) + ("; above 0.10 as in the paper" if above else
                            "; both stay below 0.10 rad with the stated parameters"))
    impro = [improvement(nr.metrics[f"max_{a}"], tr.metrics[f"max_{a}"]) for a in ATTITUDE_AXES]
    add("Sec. VIII-C: the tube reduces the transient peaks", "by 10-15 %",
        ", ".join(f"{a} {v:+.1f} %" for a, v in zip(ATTITUDE_AXES, impro)),
        "same delay realisation; " + _tube_reason(tr, nr).split(" because ")[0])
    add("Sec. VIII-C: steady-state offsets eliminated for both", "~0",
        f"attitude {nr.metrics['ss_att_error']:.2g} / {tr.metrics['ss_att_error']:.2g} rad, position "
        f"{nr.metrics['ss_pos_error']:.2g} / {tr.metrics['ss_pos_error']:.2g} m (nominal / tube)",
        f"max over the last 10 % of the {len(tr.frame) - 1} x {tr.scenario.Ts:g} s run; the "
        f"slowest closed-loop pole is {tr.scenario.pole_translation[0]:g} per sample, so position "
        "converges last")
    c = tr.metrics["contained_fraction"]
    unc, cer = tr.metrics["uncertified_steps"], tr.metrics["certified_steps"]
    premises = certification_summary(tr)
    if not np.isfinite(c):
        wb = premises or ("no solved step" if unc else "no certified set used")
    else:
        wb = f"x - x_nom in E on {100 * c:.0f} % of the solved steps; {premises}"
        if not cer:
            wb += " (none certified)"
    if tr.metrics["failed_solves"]:
        wb += f"; {tr.metrics['failed_solves']} failed solves"
    add("Fig. 1a: the state remains inside the certified tube", "always", wb,
        (tr.notes[0] if tr.notes else "") + ("; a step is certified only when every premise of "
                                            "the tube's certificate held on it: a solved QP, a "
                                            "proved set, the tube law, w_k = x_(k+1) - A x_k - B c_k "
                                            "in W, e_k in E" if np.isfinite(c) or unc else ""))
    return pd.DataFrame(rows)


def summary_table(results: dict[str, SimResult], labels: dict[str, str] | None = None) -> pd.DataFrame:
    """Every metric of every case, one row per case (for the report and the studies)."""
    rows = []
    for key, r in results.items():
        rows.append({"case": key, "label": (labels or {}).get(key, key), **r.metrics})
    return pd.DataFrame(rows)


# ---------------------------------------------------------------------- ablation (docs/paper_reading.md, item 6)
def ablation_variants(scenario: Scenario, certified: dict | None = None
                      ) -> tuple[tuple[str, SimOptions, SimOptions], ...]:
    """(label, nominal options, tube options) pairs under the same random delay realisation.

    Each pair changes one thing the paper does not state. Input margins below are explicit,
    named numbers (not a certificate): they shrink the QP's input box until it is active.
    ``certified`` (``reproduce.select_tube_certificate``'s choice: the certificate's and the
    disturbance model's names and the ``tube`` itself) adds the certified-tube pair.
    """
    base = SimOptions(delay_schedule="random")
    tube = base.replace(controller="tube")
    u_active = (15.0, 15.0, 15.0, 4.88, 4.88, 4.88)  # QP box: |F| <= 5 N, |tau| <= 0.12 N m
    w = "paper-box"
    extra = ()
    if certified:
        label = (f"certified tube: {certified.get('certificate')} for W = "
                 f"{certified.get('certificate_disturbance') or scenario.disturbance_model}")
        extra = ((label, base, tube.replace(tube=certified["tube"])),
                 (label + f", with additive '{w}' disturbance", base.replace(disturbance=w),
                  tube.replace(disturbance=w, tube=certified["tube"])))
    return extra + (
        ("as stated: LQR ancillary gain, no active constraint", base, tube),
        ("ancillary gain from 10 Q (stiffer error feedback)", base,
         tube.replace(ancillary_q_scale=10.0)),
        ("ancillary gain from 0.1 Q (softer; (cQ, R) and (Q, R/c) give one gain)", base,
         tube.replace(ancillary_q_scale=0.1)),
        ("tightened input box active (|F|<=5 N, |tau|<=0.12 N m in the QP)", base,
         tube.replace(u_tighten=u_active)),
        (f"additive disturbance '{w}', same realisation", base.replace(disturbance=w),
         tube.replace(disturbance=w)),
        (f"disturbance '{w}' + active tightened input box", base.replace(disturbance=w),
         tube.replace(disturbance=w, u_tighten=u_active)),
        ("linear predictor (d_hat = 2) on the tube only", base,
         tube.replace(predictor="linear", predictor_delay=2)),
        ("linear predictor (d_hat = 2) on both", base.replace(predictor="linear", predictor_delay=2),
         tube.replace(predictor="linear", predictor_delay=2)),
        ("constant d = 2: tube with linear predictor (d_hat = 2) vs nominal without",
         base.replace(delay_schedule="constant"),
         tube.replace(delay_schedule="constant", predictor="linear", predictor_delay=2)),
    )


def ablation(scenario: Scenario, variants=None, progress: Progress = None,
             solver: str | None = None, certified: dict | None = None,
             runs_out: dict | None = None, known: dict | None = None) -> pd.DataFrame:
    """For each pair: how much the applied inputs differ and what it does to Table III's metrics.

    ``solver`` overrides every variant's solver path (e.g. 'fast', tested against Clarabel).
    ``runs_out``, if given, receives every run (SimOptions -> SimResult), e.g. to cross-check.
    ``known``: runs already simulated (SimOptions -> SimResult), reused instead of rerun.
    """
    pairs = []
    for label, nom_opts, tube_opts in variants or ablation_variants(scenario, certified):
        if solver is not None:
            nom_opts, tube_opts = nom_opts.replace(solver=solver), tube_opts.replace(solver=solver)
        pairs.append((label, nom_opts, tube_opts))
    runs = _run_unique(scenario, [o for _, n, t in pairs for o in (n, t)], known)
    if runs_out is not None:
        runs_out.update(runs)
    rows = []
    for label, nom_opts, tube_opts in pairs:
        nom, tube = runs[nom_opts], runs[tube_opts]
        row = {"variant": label, "max |u_tube - u_nom|": input_gap(tube, nom)}
        for axis in ATTITUDE_AXES:
            row[f"rms {axis} nom"] = nom.metrics[f"rms_{axis}"]
            row[f"rms {axis} tube"] = tube.metrics[f"rms_{axis}"]
            row[f"impro rms {axis} %"] = improvement(nom.metrics[f"rms_{axis}"],
                                                     tube.metrics[f"rms_{axis}"])
        row["impro max roll %"] = improvement(nom.metrics["max_roll"], tube.metrics["max_roll"])
        note = ""
        if nom.metrics["rms_effort"] > 0:
            row["effort ratio tube/nom"] = tube.metrics["rms_effort"] / nom.metrics["rms_effort"]
        else:  # e.g. one step under a delay: no command has arrived, the plant applies u = 0
            row["effort ratio tube/nom"] = float("nan")
            note = (f"effort ratio undefined (NaN): the nominal run applied u = 0 on all of its "
                    f"{len(nom.frame) - 1} step(s), so its rms effort is 0")
        row["tube failed solves"] = tube.metrics["failed_solves"]
        row["tube steps with x - x_nom in E"] = tube.metrics["contained_fraction"]
        row["tube uncertified steps"] = tube.metrics["uncertified_steps"]
        if note:  # the column appears only when some row needs it
            row["note"] = note
        rows.append(row)
        if progress:
            progress(label)
    return pd.DataFrame(rows)


RELINEARIZATION_VARIANTS: tuple[tuple[str, dict], ...] = (
    ("fixed (A_nom, B_nom)", {}),
    ("re-linearised about (x_k, 0) every step", {"relinearize_every": 1}),
    ("re-linearised about (x_k, u_k-1) every step", {"relinearize_every": 1,
                                                      "relinearize_input": "last"}),
)


def relinearization_table(scenario: Scenario, controller: str = "tube",
                          progress: Progress = None, variants=None,
                          known: dict | None = None, runs_out: dict | None = None) -> pd.DataFrame:
    """Fixed vs re-linearised prediction (Methodology step 4) under the seeded random delay.

    ``variants`` default to ``RELINEARIZATION_VARIANTS``; pass e.g. ``(("every 5", {"relinearize_every":
    5}),)`` for other schedules (each re-linearised run costs one batched FD Jacobian per update).

    The tube's K, P and tightening stay on (A_nom, B_nom) in every row; only the QP's
    prediction model changes (A, B, c are Parameters, so nothing is recompiled). ``known``:
    runs already simulated (SimOptions -> SimResult), reused instead of rerun; ``runs_out``, if
    given, receives every run (SimOptions -> SimResult), e.g. to cross-check.
    """
    variants = variants or RELINEARIZATION_VARIANTS
    opts = [SimOptions(controller=controller, delay_schedule="random", **kw) for _, kw in variants]
    runs = _run_unique(scenario, opts, known)
    if runs_out is not None:
        runs_out.update(runs)
    rows = []
    for (label, _), o in zip(variants, opts):
        m = runs[o].metrics
        rows.append({"prediction model": label, **{f"rms {a}": m[f"rms_{a}"] for a in ATTITUDE_AXES},
                     "max roll": m["max_roll"], "max pitch": m["max_pitch"],
                     "rms effort": m["rms_effort"], "peak torque": m["peak_torque"],
                     "ss pos error (m)": m["ss_pos_error"], "entry time (s)": m["entry_time"],
                     "failed solves": m["failed_solves"]})
        if progress:
            progress(label)
    return pd.DataFrame(rows)


__all__ = [
    "BenchmarkCase", "PAPER_EFFORT", "PAPER_PEAKS", "PAPER_TABLE3", "ablation",
    "RELINEARIZATION_VARIANTS", "ablation_variants", "input_gap", "paper_cases",
    "relinearization_table", "run_cases", "summary_table", "table3", "text_claims",
]
