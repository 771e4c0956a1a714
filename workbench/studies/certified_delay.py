"""Study 'certified-delay': the delay margin that is proved for the loop that runs, and its test.

Rows of the sweep:

* ``margin``: the certified delay margin per approach (``workbench.paper.delay_certificates.delay_margin_table``)
  — the lifted switched model (common quadratic Lyapunov function, every delay sequence), the
  constant-delay spectral test, and the 'delay-induced' W — beside the paper's d_k ∈ [0, 3], with
  the JSR bounds of each d̄.
* ``mc`` (one row per seed = a batch of runs): the linear plant x⁺ = Ax + Bu driven through the
  delay channel's own rule a_k = max(a_{k−1}, k − d_k) by the tube law c_k = v_k − K(x_k − z_k),
  z⁺ = Az + Bv; the R runs of a row are one batched run of the time loop
  (``workbench.simulation.engine.run_lockstep`` on ``workbench.simulation.linear.BatchedLinearPlant``).
  Delay schedules: 'random' (d_k ~ U{0…d̄}, out-of-order arrivals included) and 'adversarial' (at
  each step the admissible age σ_k ≤ σ_{k−1}+1, realised by d_k = σ_k, and the vertex Δv of the
  increment box that maximise ηᵀPη of the successor). Nominal increments Δv are drawn inside
  the bound ('inside') or, to show the monitor at work, from a box 1.5× too large ('exceeding').
* opt-in (``spec(quick, delay_aware=True)``: its co-design takes minutes per d̄), the delay-aware
  law (``workbench.certificates.delay_aware``): its margin is the table's last row, and its
  ``mc`` rows run c_k = v_k − K_η η_k at d̄ = ``D_MC_AWARE`` (random and adversarial delays,
  |Δv| inside the bound) through the same batched run, counted the same way, against its own
  proved ellipsoid (the adversary maximises that ellipsoid's ηᵀPη over the law's modes).

Assumptions the certificate rests on, each **monitored on every step**: |Δv_k| ≤ Δv_max
(``dv_violations``), d_k ≤ d̄ (``delay_violations``), the applied input inside U so the plant
stays linear (``saturation_violations``). A step at or after the first violation of a run is
uncertified; ``exits_certified`` counts steps with η_k ∉ E among certified steps (must be 0 for a
proved set; the study checks it), ``exits_uncertified`` the rest. For the delay-induced set the
premise |c_k − c_{k−1}| ≤ du_max on the issued commands is monitored the same way
(``di_violations``) and e_k = x_k − z_k is tested against its set.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping

import numpy as np
import pandas as pd

from ..delay.channel import BatchedActuatorChannel
from ..certificates.delay_aware import delay_aware_modes
from ..delay.lifted import lifted_error_modes
from ..paper.delay_certificates import (
    DELAY_AWARE_APPROACH,
    constant_delay_spectral,
    delay_aware_certificate,
    delay_induced_certificate,
    delay_margin_table,
    switched_certificate,
)
from ..paper.design import design
from ..paper.scenario import Scenario
from ..simulation.engine import run_lockstep
from ..simulation.linear import BatchedLinearPlant
from ..sweep import SweepSpec
from ..ties import argmax_tied, exceeds
from .base import Study
from .common import new_figure, ok_rows, save

D_RANGE = tuple(range(0, 7))
D_MC = 3
#: d̄ of the delay-aware law's Monte Carlo: its largest certified d̄ (the margin row). 4 is proved;
#: d̄ = 5 was not solved when this was set (its LMI ran > 19 min of CPU), so ``check`` compares it
#: with the margin the study computes and flags a difference.
D_MC_AWARE = 4
LAWS = ("rigid", "delay-aware")
RUNS_PER_ROW = {False: 100, True: 100}
SEEDS = {False: 12, True: 11}      # rows per MC point: 11 × 100 = 1100 runs per point in quick too
STEPS = {False: 150, True: 60}


def _vertices(m: int) -> np.ndarray:
    return np.array(np.meshgrid(*([[-1.0, 1.0]] * m), indexing="ij")).reshape(m, -1).T


def lifted_monte_carlo(scenario: Scenario, d_max: int, *, runs: int, steps: int, schedule: str,
                       increments: str, seed: int, law: str = "rigid") -> dict[str, Any]:
    """Runs of the linear plant through the delay channel (module docstring): one batched
    ``engine.Run`` of R runs stepped by ``engine.run_lockstep``.

    ``law='rigid'``: the tube law c = v − K e and its switched certificate (with the delay-induced
    set beside it). ``law='delay-aware'``: c = v − K_η η, K_η co-designed for d̄
    (``delay_aware_certificate``), and its own proved ellipsoid; the same runs, premises and counts
    (no delay-induced set: ``di_*`` stay 0).
    """

    if law not in LAWS:
        raise ValueError(f"lifted_monte_carlo: law must be one of {LAWS}, got {law!r}")
    d = design(scenario)
    plant = BatchedLinearPlant(d.A, d.B)
    if law == "rigid":
        cert, di, K_eta = switched_certificate(scenario, d_max), delay_induced_certificate(scenario, d_max), None
    else:
        aware, cert = delay_aware_certificate(scenario, d_max)
        if cert is None:
            raise RuntimeError(f"lifted_monte_carlo: no delay-aware law for d̄ = {d_max}: {aware.reason}")
        di, K_eta = None, aware.K_eta
    batch = _LiftedRuns(scenario, plant, np.asarray(d.K), cert, di, d_max, runs=runs, steps=steps,
                        schedule=schedule, increments=increments, seed=seed, K_eta=K_eta)
    run_lockstep(plant, [batch], float(scenario.Ts))
    out = batch.out
    out.update(runs=batch.R, steps=batch.steps, proved=bool(cert.proved),
               di_proved=bool(di is not None and di.proved), lifted_dimension=cert.lifted_dimension)
    if law != "rigid":
        out.update(law=law, d_max=int(d_max))
    return out


class _LiftedRuns:
    """R runs of ``lifted_monte_carlo`` as one batched ``engine.Run`` (x of shape (R, n)).

    ``command(k)`` chooses Δv_k and d_k (schedule, adversary), issues c_k = v_k − K(x_k − z_k)
    (or c_k = v_k − K_η η_k for a delay-aware ``K_eta``, its modes the adversary's),
    applies the newest arrived command (a_k = max(a_{k−1}, k − d_k), ``delay.channel.BatchedActuatorChannel``)
    and counts the premises and the membership of η_k; ``advance`` takes x_{k+1} from the plant
    and moves the nominal z_{k+1} = A z_k + B v_k.
    """

    done = False

    def __init__(self, scenario: Scenario, plant: BatchedLinearPlant, K: np.ndarray, cert: Any, di: Any,
                 d_max: int, *, runs: int, steps: int, schedule: str, increments: str, seed: int,
                 K_eta: np.ndarray | None = None) -> None:
        A = plant.A
        n, m = plant.B.shape
        self.plant, self.K, self.d_max, self.schedule, self.m = plant, K, d_max, schedule, m
        self.K_eta = K_eta
        if K_eta is None:
            modes, F = lifted_error_modes(A, plant.B, K, d_max)
        else:
            modes, F = delay_aware_modes(A, plant.B, K_eta, d_max)
        self.dv_max = np.asarray(scenario.du_max, float)
        self.u_lo, self.u_hi = np.asarray(scenario.u_min), np.asarray(scenario.u_max)
        self.rng = rng = np.random.default_rng([seed, 31])
        self.R, self.steps = R, T = int(runs), int(steps)
        self.scale = scale = 1.5 if increments == "exceeding" else 1.0
        self.Pinv = None if cert.set is None else np.linalg.inv(cert.set.Q)
        C = None if self.Pinv is None else np.linalg.cholesky(self.Pinv).T
        self.Pdi = None if di is None or di.set is None else np.linalg.inv(di.set.Q)
        self.x = rng.uniform(-1, 1, (R, n)) * 0.0
        self.z = self.x.copy()
        self.v = np.zeros((R, m))                     # v_{−1} = 0
        self.channel = BatchedActuatorChannel(R, m, T, history=d_max)  # c_j = 0 for j < 0
        self.sigma_prev = np.zeros(R, int)
        self.sigma = self.sigma_prev
        self.Vx = _vertices(m) * self.dv_max * scale  # candidate increments (adversary)
        self.c_prev = np.zeros((R, m))
        self.cert_ok = np.ones(R, bool)               # no violation so far (switched premise)
        self.di_ok = np.ones(R, bool)
        self.out: dict[str, Any] = dict(
            dv_violations=0, delay_violations=0, saturation_violations=0, di_violations=0,
            exits_certified=0, exits_uncertified=0, certified_steps=0, worst_gauge=0.0,
            di_exits_certified=0, di_certified_steps=0, di_worst_gauge=0.0, out_of_order=0)
        self.delays_random = rng.integers(0, d_max + 1, (T, R))
        if C is not None:
            # the adversary's ηᵀPη of A_σ η + F Δv_j as ‖b + f_j‖² = ‖b‖² + 2 b·f_j + ‖f_j‖², with
            # b = C A_σ η and f_j = C F Δv_j: one (R × 30)(30 × 64) product per mode instead of an
            # (R × 64 × 30) tensor (the same maximiser; ‖f_j‖² = ‖f_−j‖² stays an exact tie)
            self.MC = [modes[s_].T @ C.T for s_ in range(d_max + 1)]
            self.FC = self.Vx @ F.T @ C.T
            self.FC2 = np.sum(self.FC ** 2, axis=1)

    def _adversary(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        """(Δv_k, d_k) maximising ηᵀPη of the successor A_σ η + F Δv over the admissible σ and the
        vertices Δv; d_k = σ_k realises the age (a_k = k − σ_k ≥ a_{k−1})."""
        R, m = self.R, self.m
        eta = _eta(self.x - self.z, self.channel, k, self.v, self.d_max)   # b relative to v_{k−1}
        best = np.full(R, -np.inf)
        best_s, best_dv = np.zeros(R, int), np.zeros((R, m))
        for s_ in range(self.d_max + 1):
            allowed = s_ <= self.sigma_prev + 1
            b = eta @ self.MC[s_]                      # ηᵀPη = ‖Cη‖², CᵀC = P
            val = np.sum(b ** 2, axis=1)[:, None] + 2.0 * (b @ self.FC.T) + self.FC2[None, :]
            j = argmax_tied(val, axis=1)  # v and −v tie at η = 0: the first vertex
            vmax = val[np.arange(R), j]
            better = allowed & exceeds(vmax, best)  # a tie keeps the smaller σ
            best[better], best_s[better], best_dv[better] = vmax[better], s_, self.Vx[j[better]]
        return best_dv, best_s

    def command(self, k: int) -> np.ndarray:
        """The input the plant applies at step k (the newest arrived command), premises counted."""
        R, d_max, dv_max, out = self.R, self.d_max, self.dv_max, self.out
        x, z, K = self.x, self.z, self.K
        # nominal increment Δv_k = v_k − v_{k−1} (chosen now, before the step's command)
        if self.schedule == "adversarial" and self.Pinv is not None and k > 0:
            dv, delays = self._adversary(k)
        else:
            dv = self.rng.uniform(-1, 1, (R, self.m)) * dv_max * self.scale if k > 0 else \
                self.rng.uniform(-1, 1, (R, self.m)) * dv_max * min(self.scale, 1.0)
            if self.schedule == "adversarial":
                delays = np.minimum(self.sigma_prev + 1, d_max)
            else:
                delays = self.delays_random[k]
        v_new = np.clip(self.v + dv, 0.5 * self.u_lo, 0.5 * self.u_hi)   # |Δv| only shrinks by the clip
        dv = v_new - self.v
        self.v = v = v_new
        bad_dv = np.any(np.abs(dv) > dv_max * (1 + 1e-12), axis=1)
        bad_delay = (delays > d_max) | (delays < 0)
        if self.K_eta is None:
            c = v - (x - z) @ K.T
        else:  # η_k from the commands issued before this one (b_{k,j} = c_{k−j} − v_k)
            c = v - _eta(x - z, self.channel, k, v, d_max) @ self.K_eta.T
        applied, a = self.channel.push(c, delays)
        out["out_of_order"] = self.channel.out_of_order
        self.sigma = k - a
        bad_sat = np.any((applied < self.u_lo - 1e-9) | (applied > self.u_hi + 1e-9), axis=1)
        bad_di = np.any(np.abs(c - self.c_prev) > dv_max * (1 + 1e-12), axis=1)
        self.c_prev = c
        for key, bad in (("dv_violations", bad_dv), ("delay_violations", bad_delay),
                         ("saturation_violations", bad_sat), ("di_violations", bad_di)):
            out[key] += int(bad.sum())
        cert_ok, di_ok = self.cert_ok, self.di_ok
        cert_ok &= ~(bad_dv | bad_delay)
        di_ok &= ~(bad_di | bad_delay)
        # membership of η_k (b_{k,j} = c_{k−j} − v_k) before the plant step
        eta = _eta(x - z, self.channel, k, v, d_max)
        if self.Pinv is not None:
            g = np.sqrt(np.maximum(np.einsum("ri,ij,rj->r", eta, self.Pinv, eta), 0))
            out_now = g > 1 + 1e-9
            out["exits_certified"] += int(np.sum(out_now & cert_ok))
            out["exits_uncertified"] += int(np.sum(out_now & ~cert_ok))
            out["certified_steps"] += int(cert_ok.sum())
            if cert_ok.any():
                out["worst_gauge"] = max(out["worst_gauge"], float(g[cert_ok].max()))
        if self.Pdi is not None:
            e = x - z
            gd = np.sqrt(np.maximum(np.einsum("ri,ij,rj->r", e, self.Pdi, e), 0))
            out["di_exits_certified"] += int(np.sum((gd > 1 + 1e-9) & di_ok))
            out["di_certified_steps"] += int(di_ok.sum())
            if di_ok.any():
                out["di_worst_gauge"] = max(out["di_worst_gauge"], float(gd[di_ok].max()))
        cert_ok &= ~bad_sat
        return applied

    def advance(self, k: int, x_next: np.ndarray) -> None:
        """x_{k+1} from the plant; z_{k+1} = A z_k + B v_k by the same plant map (no disturbance)."""
        self.x = x_next
        self.z = self.plant.step(self.z, self.v)
        self.sigma_prev = self.sigma


def _eta(e: np.ndarray, channel: BatchedActuatorChannel, k: int, v: np.ndarray, d_max: int) -> np.ndarray:
    """η_k = [e; c_{k−1} − v; …; c_{k−d̄} − v] for all runs (the channel's issued commands, zero
    for j < 0)."""
    parts = [e] + [channel.issued(k - j) - v for j in range(1, d_max + 1)]
    return np.concatenate(parts, axis=1)


def job(scenario: Scenario, options: Mapping[str, Any]) -> dict[str, Any]:
    kind = options.get("kind")
    if kind == "margin":
        rows = delay_margin_table(scenario, tuple(options.get("d_range", D_RANGE)),
                                  delay_aware=bool(options.get("delay_aware", False)))
        row: dict[str, Any] = {}
        for r in rows:
            key = r["approach"].split(" (")[0].split(" W")[0].replace(" ", "_").replace("-", "_")
            row[f"margin[{key}]"] = r["certified_delay_margin"]
            row[f"note[{key}]"] = r["note"]
        for d in options.get("d_range", D_RANGE):
            if d == 0:
                continue
            c = switched_certificate(scenario, d)
            row[f"status[d={d}]"] = c.status
            row[f"jsr_lower[d={d}]"] = c.jsr_lower.value
            row[f"jsr_lower_constrained[d={d}]"] = c.jsr_lower_constrained.value
            row[f"jsr_upper[d={d}]"] = c.jsr_upper
            row[f"rho_constant[d={d}]"] = constant_delay_spectral(scenario, d)
            if c.set is not None:
                row[f"position_extent_m[d={d}]"] = float(np.max(c.set.extents()[:3]))
        aware_rows = [r["certified_delay_margin"] for r in rows if r["approach"] == DELAY_AWARE_APPROACH]
        aware_margin = aware_rows[0] if aware_rows else -2  # not asked for: no aware_* columns
        for d in options.get("d_range", D_RANGE):
            if 0 < d <= aware_margin + 1:   # the d̄ the margin computed (cached): up to the first failure
                law, c = delay_aware_certificate(scenario, d)
                row[f"aware_status[d={d}]"] = law.status if c is None else c.status
                row[f"aware_cpu_s[d={d}]"] = law.cpu_time
                row[f"aware_lmi_lambda[d={d}]"] = np.nan if law.lam is None else law.lam
                row[f"aware_gain_max[d={d}]"] = np.nan if law.K_eta is None else float(np.abs(law.K_eta).max())
        return row
    law = options.get("law", "rigid")
    kw = {} if law == "rigid" else {"law": law}
    return lifted_monte_carlo(scenario, int(options.get("d_max", D_MC)), runs=int(options["runs"]),
                              steps=int(options["steps"]), schedule=options["schedule"],
                              increments=options["increments"], seed=scenario.seed, **kw)


#: Reader names of the Monte Carlo settings (delay schedule, nominal increments Δv).
MC_SETTING_NAMES = {
    ("random", "inside"): f"random delays d_k ∈ {{0…{D_MC}}} steps, |Δv| within du_max",
    ("random", "exceeding"): f"random delays d_k ∈ {{0…{D_MC}}} steps, |Δv| up to 1.5 × du_max",
    ("adversarial", "inside"): "adversarial delays and Δv, |Δv| within du_max",
    ("adversarial", "exceeding"): "adversarial delays and Δv, |Δv| up to 1.5 × du_max",
}
#: The delay-aware law's settings (|Δv| within du_max, d̄ = D_MC_AWARE).
MC_AWARE_NAMES = {
    "random": f"delay-aware law, random delays d_k ∈ {{0…{D_MC_AWARE}}} steps, |Δv| within du_max",
    "adversarial": f"delay-aware law, adversarial delays (d̄ = {D_MC_AWARE}) and Δv, |Δv| within du_max",
}


def spec(quick: bool, delay_aware: bool = False) -> SweepSpec:
    """The sweep: the margin table and the Monte Carlo settings. ``delay_aware=True`` adds the
    delay-aware law's margin row and its two Monte Carlo settings at d̄ = ``D_MC_AWARE``: opt-in,
    since its co-design takes minutes per d̄ on the spacecraft (``delay_margin_table``)."""
    margin = {"kind": "margin", "d_range": list(range(0, 5)) if quick else list(D_RANGE)}
    if delay_aware:
        margin["delay_aware"] = True
    points = [{"label": "certified delay margin per approach", "options": margin, "scenario": {}}]
    for sched in ("random", "adversarial"):
        for inc in ("inside", "exceeding"):
            points.append({"label": MC_SETTING_NAMES[(sched, inc)], "scenario": {},
                           "options": {"kind": "mc", "schedule": sched, "increments": inc,
                                       "runs": RUNS_PER_ROW[quick], "steps": STEPS[quick], "d_max": D_MC}})
    for sched in ("random", "adversarial") if delay_aware else ():
        points.append({"label": MC_AWARE_NAMES[sched], "scenario": {},
                       "options": {"kind": "mc", "law": "delay-aware", "schedule": sched, "increments": "inside",
                                   "runs": RUNS_PER_ROW[quick], "steps": STEPS[quick], "d_max": D_MC_AWARE}})
    name = "certified-delay" + ("-aware" if delay_aware else "") + ("-quick" if quick else "")
    return SweepSpec(name=name, job=f"{__name__}:job",
                     seeds=tuple(range(SEEDS[quick])), points=tuple(points))


def _margin_rows(table: pd.DataFrame) -> pd.DataFrame:
    return table[(table["option.kind"] == "margin") & (table["status"] == "ok")]


def summarise(table: pd.DataFrame) -> pd.DataFrame:
    """The delay-margin table (one row per approach) beside the paper's claim."""
    t = _margin_rows(table)
    if t.empty:
        return pd.DataFrame()
    r = t.iloc[0]
    names = {"lifted_switched_model": "lifted switched model (CQLF, every delay sequence)",
             "polytopic_box_bound_under_switching": "polytopic box bound under switching",
             "constant_delay_spectral_test": "constant-delay spectral test",
             "delay_induced": "delay-induced W = B·box(d̄·du_max)",
             "delay_aware_lifted_state_feedback": DELAY_AWARE_APPROACH}
    top = max(int(c.split("=")[1].rstrip("]")) for c in t.columns if c.startswith("status[d="))
    rows = []
    for key, label in names.items():
        if f"margin[{key}]" not in r:   # a table stored before the delay-aware row
            continue
        v = int(r[f"margin[{key}]"])
        rows.append({"approach": label, "certified_delay_margin": v,
                     "shown": f">= {v} (every d̄ tested)" if v >= top else str(v),
                     "paper_claim": "d_k in [0, 3] (Ts = 2 s)",
                     "covers_paper_claim": v >= 3,
                     "guarantee_for_running_loop": {"lifted_switched_model":
                                                    "linear plant: yes (assumptions monitored); nonlinear "
                                                    "plant: no (the linearisation residual is not in W)",
                                                    "polytopic_box_bound_under_switching":
                                                    "only where it exists (same premises as the CQLF)",
                                                    "constant_delay_spectral_test": "constant delays only",
                                                    "delay_induced": "no (premise broken, see Monte Carlo)",
                                                    "delay_aware_lifted_state_feedback":
                                                    "linear plant: yes (assumptions monitored, its own "
                                                    "Monte Carlo); nonlinear plant: not analysed"}[key],
                     "note": r[f"note[{key}]"]})
    return pd.DataFrame(rows)


def jsr_table(table: pd.DataFrame) -> pd.DataFrame:
    t = _margin_rows(table)
    if t.empty:
        return pd.DataFrame()
    r = t.iloc[0]
    ds = sorted(int(c.split("=")[1].rstrip("]")) for c in t.columns if c.startswith("status[d="))
    return pd.DataFrame([{"d_max": d, "status": r[f"status[d={d}]"],
                          "jsr_lower_arbitrary": r[f"jsr_lower[d={d}]"],
                          "jsr_lower_constrained": r[f"jsr_lower_constrained[d={d}]"],
                          "jsr_upper_cqlf": r[f"jsr_upper[d={d}]"],
                          "rho_constant_delay": r[f"rho_constant[d={d}]"],
                          "position_extent_m": r.get(f"position_extent_m[d={d}]", np.nan)} for d in ds])


def monte_carlo_table(table: pd.DataFrame) -> pd.DataFrame:
    t = ok_rows(table) if "runs" in table else table
    t = t[t["option.kind"] != "margin"]
    rows = []
    for label, part in t.groupby("label", sort=False):
        cs = part["certified_steps"].sum()
        dcs = part["di_certified_steps"].sum()
        aware = "law" in part and (part["law"] == "delay-aware").any()
        name = f"delay-aware-cqlf d̄={int(part['d_max'].iloc[0])}" if aware else f"switched-cqlf d̄={D_MC}"
        rows.append({"setting": label, "runs": int(part["runs"].sum()), "steps_per_run": int(part["steps"].iloc[0]),
                     "set": name, "proved": bool(part["proved"].all()),
                     "certified_steps": int(cs), "exits_certified": int(part["exits_certified"].sum()),
                     "exit_rate_certified": float(part["exits_certified"].sum() / max(cs, 1)),
                     "exits_uncertified": int(part["exits_uncertified"].sum()),
                     "worst_gauge_certified": float(part["worst_gauge"].max()),
                     "dv_violations": int(part["dv_violations"].sum()),
                     "delay_violations": int(part["delay_violations"].sum()),
                     "saturation_violations": int(part["saturation_violations"].sum()),
                     "out_of_order_arrivals": int(part["out_of_order"].sum()),
                     "delay_induced_premise_violations": int(part["di_violations"].sum()),
                     "delay_induced_certified_steps": int(dcs),
                     "delay_induced_exits_certified": int(part["di_exits_certified"].sum())})
    return pd.DataFrame(rows)


def check(table: pd.DataFrame, summary: pd.DataFrame) -> list[str]:
    """Zero exits from a proved set on certified steps; at least 1000 runs per setting."""
    mc = monte_carlo_table(table)
    bad = [f"{r.setting}: {r.exits_certified} exits from the proved set on certified steps"
           for r in mc.itertuples() if r.proved and r.exits_certified > 0]
    bad += [f"{r.setting}: only {r.runs} runs (< 1000)" for r in mc.itertuples() if r.runs < 1000]
    bad += [f"{r.setting}: the delay-aware set is not proved" for r in mc.itertuples()
            if r.set.startswith("delay-aware") and not r.proved]
    t = _margin_rows(table)
    key = "margin[delay_aware_lifted_state_feedback]"
    if not t.empty and key in t and not mc.empty and mc["set"].str.startswith("delay-aware").any():
        top = max(int(c.split("=")[1].rstrip("]")) for c in t.columns if c.startswith("status[d="))
        got = int(t.iloc[0][key])
        if got != D_MC_AWARE and not (got >= top and D_MC_AWARE >= top):
            bad.append(f"the delay-aware Monte Carlo runs at d̄ = {D_MC_AWARE}, its certified margin is {got}")
    return bad


def figures(table: pd.DataFrame, summary: pd.DataFrame, where: Path) -> list[Path]:
    j = jsr_table(table)
    fig, ax = new_figure(ncols=2, nrows=1, size=(4.8, 3.4))
    if not j.empty:
        ax[0, 0].plot(j["d_max"], j["jsr_lower_constrained"], "o-", label="JSR lower (channel switching)")
        ax[0, 0].plot(j["d_max"], j["jsr_upper_cqlf"].where(np.isfinite(j["jsr_upper_cqlf"])), "s--",
                      label="JSR upper (CQLF)")
        ax[0, 0].plot(j["d_max"], j["rho_constant_delay"], "^:", label="ρ, constant delay d")
        ax[0, 0].axhline(1.0, color="k", lw=0.8)
        ax[0, 0].axvline(3, color="r", lw=0.8, ls="--", label="paper: d_k ≤ 3")
        ax[0, 0].set_xlabel("delay bound d̄ (samples of 2 s)")
        ax[0, 0].set_ylabel("spectral growth per step")
        ax[0, 0].legend(fontsize=7)
        ax[0, 0].grid(alpha=0.3)
    mc = monte_carlo_table(table)
    if not mc.empty:
        x = np.arange(len(mc))
        ax[0, 1].bar(x - 0.2, mc["exits_certified"], width=0.4, label="exits, certified steps")
        ax[0, 1].bar(x + 0.2, mc["exits_uncertified"], width=0.4, label="exits, uncertified steps")
        ax[0, 1].set_xticks(x, [s.replace(", ", ",\n") for s in mc["setting"]], fontsize=6)
        ax[0, 1].set_ylabel("steps with η ∉ E")
        ax[0, 1].legend(fontsize=7)
        ax[0, 1].grid(alpha=0.3, axis="y")
    return save(fig, where, "certified_delay")


STUDY = Study(name="certified-delay", title="Certified delay margin of the lifted switched model; Monte Carlo",
              spec=spec, summarise=summarise, figures=figures, check=check,
              tables={"jsr": jsr_table, "monte_carlo": monte_carlo_table})
