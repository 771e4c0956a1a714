"""A tube certified for the nonlinear plant: residual fixed point, Pareto curve, export, Monte Carlo.

Error dynamics on the nonlinear plant. With the nominal model x⁺ ≈ A x + B u (linearised at the
target at rest, Φ(0, 0) = 0), the Tube-MPC law u = u_nom − K e, e = x − x_nom, and the plant
x⁺ = Φ(x, u_applied) + w,

    e⁺ = (A − BK) e + [B(u_applied − u) + w] + r(x, u_applied),

r the linearisation residual (``workbench.residual``). So E is certified for the nonlinear plant
when it is RPI for W = W_model ⊕ Box(r̄) with r̄ a *proved* bound of r over the region the
closed loop can occupy:

    region R(E) = X_nom ⊕ hull(E)  (states),     U_R = min(1, σ + f)·U  (inputs),

X_nom the box the nominal MPC is constrained to (``NominalRegion``: |Θ| ≤ a, |ω| ≤ b; p and v
enter Φ affinely, so their range does not change r), σ the nominal input fraction per group and
f the tightening fraction (|K e| ≤ f·u_max on E). R depends on E, E on W, W on R: the fixed point

    r̄₀ = 0;   E_k = codesign(W_model ⊕ Box((1 + δ) r̄_k), f);   r̄_{k+1} = proved bound over R(E_k)

stops, **certified**, at the first k with r̄_{k+1} ≤ (1 + δ) r̄_k componentwise (then the W that
E_k was proved RPI for contains the true one), or reports that it does not converge (the tube
leaves the state box, pitch reaches ±π/2, the LMI is infeasible, or ``max_iter`` is reached).

Assumptions of the certificate (counted in the Monte Carlo): the nominal state stays in X_nom and
the nominal input in σ·U (constraints of the nominal MPC, so a violation is a failed solve); for
the delay-induced model, |u_k − u_{k−1}| ≤ Δu_max per channel; e₀ ∈ E.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from .certificates.codesign import add_box, codesign, exact_check, reduce_generators, repair
from .linearize import nominal_model
from .plant import Plant
from .residual import proved_residual_bound, sampled_residual
from .scenario import Scenario
from .sets import Box, Ellipsoid, Zonotope
from .state import ATT, GROUPS, NU, NX, RATE

#: Disturbance models the co-design is run for (``workbench.disturbances`` names).
MODELS = ("paper-box", "delay-induced")
F_GRID = (0.1, 0.15, 0.2, 0.25, 0.3, 0.4)
F_GRID_QUICK = (0.15, 0.3)
#: The torque channels' tightening is capped at min(f, TORQUE_CAP): torque authority enlarges the
#: attitude residual (ω changes by τ·Ts/J within a sample). 1.0: no cap (caps 0.05 and 0.1 made
#: the LMI infeasible or the attitude tube ~1 rad on the default scenario).
TORQUE_CAP = 1.0


@dataclass(frozen=True)
class NominalRegion:
    """Where the nominal MPC may steer (x_nom, u_nom): |Θ_i| ≤ attitude (rad), |ω_i| ≤ rate
    (rad/s), |F_i| ≤ force_fraction·u_max, |τ_i| ≤ torque_fraction·u_max. Enforced as the nominal
    MPC's state and input bounds; the paper's manoeuvre needs |Θ| ≤ 0.06, |ω| ≤ 0.005,
    |F| ≤ 10.1 N, |τ| ≤ 0.19 N·m (nominal run from the paper's x0)."""

    attitude: float = 0.1
    rate: float = 0.01
    force_fraction: float = 0.6
    torque_fraction: float = 0.05

    def scaled(self, s: float) -> "NominalRegion":
        return NominalRegion(self.attitude * s, self.rate * s, self.force_fraction, self.torque_fraction)

    def input_fraction(self) -> np.ndarray:
        return np.repeat([self.force_fraction, self.torque_fraction], 3)


def region_boxes(scenario: Scenario, region: NominalRegion, E_ext: np.ndarray, f_used: np.ndarray):
    """(x_lo, x_hi, u_lo, u_hi) of R(E): nominal box ⊕ interval hull of E; inputs min(1, σ + f)·U."""
    x_hi = np.array(scenario.x_max, float).copy()
    x_hi[ATT] = region.attitude + E_ext[ATT]
    x_hi[RATE] = region.rate + E_ext[RATE]
    x_hi[:6] = np.array(scenario.x_max)[:6]  # p, v: affine in Φ, any range gives the same bound
    u_hi = np.minimum(1.0, region.input_fraction() + f_used) * np.array(scenario.u_max)
    return -x_hi, x_hi, -u_hi, u_hi


@dataclass
class FixedPoint:
    model: str
    f: float | None
    gain: str
    converged: bool
    reason: str
    iterations: list[dict] = field(default_factory=list)
    E: Ellipsoid | None = None
    K: np.ndarray | None = None
    W: Any = None
    proof: Any = None
    residual: np.ndarray | None = None
    sampled: np.ndarray | None = None
    lam: float = math.nan
    seconds: float = 0.0

    def row(self, scenario: Scenario, region: NominalRegion) -> dict[str, Any]:
        """Flat metrics: tube size (max_i extent_i / x_max,i), group extents, input consumed, fit."""
        out: dict[str, Any] = {"model": self.model, "gain": self.gain, "f": self.f if self.f is not None else math.nan,
                               "converged": self.converged, "reason": self.reason,
                               "iterations": len(self.iterations), "proved": bool(self.proof is not None and self.proof.proved),
                               "lambda": self.lam, "seconds": self.seconds}
        if self.E is None:
            return out
        ext = self.E.extents()
        xmax = np.array(scenario.x_max)
        out["tube_size"] = float(np.max(ext / xmax))
        for g, sl in GROUPS.items():
            out[f"extent_{g}"] = float(np.max(ext[sl]))
        cons = np.sqrt(np.einsum("ij,jk,ik->i", self.K, self.E.Q, self.K)) / np.array(scenario.u_max)
        out["input_consumed"] = float(cons.max())
        out["input_consumed_force"] = float(cons[:3].max())
        out["input_consumed_torque"] = float(cons[3:].max())
        room = xmax.copy()
        room[ATT] -= region.attitude
        room[RATE] -= region.rate
        fits_x = bool(np.all(ext < room))
        fits_u = bool(np.all(region.input_fraction() + cons <= 1.0))
        out["fits"] = fits_x and fits_u
        out["growth_upper"] = float(self.proof.growth_upper) if self.proof is not None else math.nan
        if self.residual is not None:
            for g, sl in GROUPS.items():
                out[f"residual_{g}"] = float(np.max(self.residual[sl]))
        return out


def fixed_point(scenario: Scenario, model: str, f: float | None, region: NominalRegion = NominalRegion(), *,
                lqr: bool = False, max_iter: int = 8, margin: float = 0.05, splits: dict | None = None,
                sample_check: int = 0, torque_cap: float = TORQUE_CAP) -> FixedPoint:
    """The residual–tube fixed point of the module docstring for one disturbance model and f.

    ``lqr``: keep the design's LQR gain (the Pareto marker; f is then not imposed). Each iterate
    is proved by ``exact_check`` (repaired by the smallest inflation, else rejected).
    """
    from .disturbances import disturbance_set
    from .synthesis import design

    t0 = time.perf_counter()
    d = design(scenario)
    lin = nominal_model(scenario)
    plant = Plant.from_scenario(scenario)
    W_model = disturbance_set(model, scenario, d).set
    u_max, x_max = np.array(scenario.u_max), np.array(scenario.x_max)
    fp = FixedPoint(model=model, f=None if lqr else f, gain="lqr" if lqr else "codesign",
                    converged=False, reason="")
    r = np.zeros(NX)
    for k in range(max_iter):
        W = reduce_generators(add_box(W_model, (1.0 + margin) * r))
        try:
            fv = None if lqr else np.r_[[f] * 3, [min(f, torque_cap)] * 3]
            res = codesign(d.A, d.B, W, fv, u_max, x_max,
                           K_fixed=np.array(d.K) if lqr else None, K_ref=np.array(d.K))
        except (RuntimeError, ValueError) as exc:
            fp.reason = f"iteration {k}: LMI infeasible ({exc})"
            break
        A_cl = np.asarray(d.A) - np.asarray(d.B) @ res.K
        E0 = Ellipsoid(Q=res.X)
        E, chk, scale = repair(E0, A_cl, W)
        it = {"iteration": k, "r_in": ((1.0 + margin) * r).tolist(), "lmi_status": res.status,
              "lambda": res.lam, "solves": res.solves, "check": chk.verdict,
              "growth_upper": chk.growth_upper, "repair_scale": scale}
        if E is None:
            fp.iterations.append(it)
            fp.reason = f"iteration {k}: the LMI ellipsoid fails the exact check (growth {chk.growth_upper:.6f})"
            break
        ext = E.extents()
        cons = np.sqrt(np.einsum("ij,jk,ik->i", res.K, E.Q, res.K)) / u_max
        x_lo, x_hi, u_lo, u_hi = region_boxes(scenario, region, ext, cons)
        it.update(extent_attitude=float(ext[ATT].max()), extent_rate=float(ext[RATE].max()),
                  extent_position=float(ext[:3].max()), extent_velocity=float(ext[3:6].max()),
                  input_consumed=float(cons.max()))
        fp.E, fp.K, fp.W, fp.proof, fp.lam = E, res.K, W, chk, res.lam
        if x_hi[7] >= 0.5 * math.pi - 1e-3 or np.any(ext[6:] > x_max[6:]):
            fp.iterations.append(it)
            fp.reason = (f"iteration {k}: the tube leaves the state box (attitude {x_hi[7]:.3f} rad, "
                         f"rate {x_hi[10]:.3f} rad/s); the residual grows faster than the tube can absorb it")
            fp.E = None
            break
        rb = proved_residual_bound(plant, lin, x_lo, x_hi, u_lo, u_hi, splits=splits)
        r_new = rb.bound
        it.update(r_out=r_new.tolist(), residual_seconds=rb.seconds, residual_boxes=rb.boxes)
        fp.iterations.append(it)
        if np.all(r_new <= (1.0 + margin) * r + 1e-300) and k > 0:
            fp.converged, fp.residual = True, r_new
            fp.reason = (f"converged at iteration {k}: proved r̄ over R(E) ≤ the (1 + {margin:g})·r̄ "
                         "E was certified for")
            if sample_check:
                fp.sampled = sampled_residual(plant, lin, x_lo, x_hi, u_lo, u_hi, samples=sample_check,
                                              corners=sample_check)
            break
        r = r_new
    else:
        fp.reason = f"no convergence in {max_iter} iterations"
    if not fp.converged:
        fp.E = fp.E if fp.E is not None and fp.reason.startswith("no convergence") else fp.E
    fp.seconds = time.perf_counter() - t0
    return fp


def export(fp: FixedPoint, scenario: Scenario) -> dict[str, Any]:
    """One JSON document for a certificate (the shared export format)."""
    from .synthesis import design

    d = design(scenario)
    A_cl = np.asarray(d.A) - np.asarray(d.B) @ fp.K if fp.K is not None else None
    W = fp.W
    if isinstance(W, Box):
        wj = {"type": "box", "center": W.center.tolist(), "radius": W.radius.tolist()}
    elif isinstance(W, Zonotope):
        wj = {"type": "zonotope", "center": W.center.tolist(), "generators": W.G.tolist()}
    else:
        wj = None
    return {
        "certificate": f"codesign-{fp.gain}" + (f"-f{fp.f:g}" if fp.f is not None else ""),
        "disturbance": f"{fp.model} + proved linearisation residual",
        "status": "certified-nonlinear" if fp.converged and fp.proof is not None and fp.proof.proved else "not certified",
        "A_cl": None if A_cl is None else A_cl.tolist(),
        "K": None if fp.K is None else np.asarray(fp.K).tolist(),
        "W": wj,
        "set": None if fp.E is None else {"type": "ellipsoid", "center": fp.E.center.tolist(), "shape": fp.E.Q.tolist()},
        "proof": None if fp.proof is None else fp.proof.to_json(),
        "residual_bound": None if fp.residual is None else fp.residual.tolist(),
        "fixed_point": {"converged": fp.converged, "reason": fp.reason, "iterations": fp.iterations},
    }


def pareto(scenario: Scenario, model: str, f_grid=F_GRID, region: NominalRegion = NominalRegion(), **kw) -> list[FixedPoint]:
    """The Pareto curve (tube size against input fraction) for one model; the LQR marker last."""
    pts = [fixed_point(scenario, model, f, region, **kw) for f in f_grid]
    pts.append(fixed_point(scenario, model, None, region, lqr=True, **kw))
    return pts


# ------------------------------------------------------------------------------ Monte Carlo

def nominal_policy(scenario: Scenario, fp: FixedPoint, region: NominalRegion):
    """(x_nom (T+1, 12), u_nom (T, 6), bounds, status): the rigid Tube-MPC nominal trajectory.

    The nominal MPC runs on the nominal model with the state bounds X_nom (attitude, rate of the
    region; p, v: x_max − extent of E) and input bounds σ·U; in the rigid tube the nominal
    trajectory does not depend on the disturbance, so it is computed once per initial state.
    """
    from .mpc import build_controller

    ext = fp.E.extents()
    x_hi = np.array(scenario.x_max, float) - ext
    x_hi[ATT], x_hi[RATE] = region.attitude, region.rate
    u_hi = region.input_fraction() * np.array(scenario.u_max)
    bounds = {"x_min": -x_hi, "x_max": x_hi, "u_min": -u_hi, "u_max": u_hi}
    ctrl = build_controller(scenario, kind="tube", solver="CLARABEL", K=fp.K, bounds=bounds)
    T = scenario.sim_steps
    xs, us, st = np.zeros((T + 1, NX)), np.zeros((T, NU)), []
    x = np.array(scenario.x0, float)
    xs[0] = x
    for k in range(T):
        step = ctrl.command(x)  # e = 0: x follows the nominal exactly
        us[k] = step.u_nom
        st.append(step.fallback)
        lin = nominal_model(scenario)
        x = np.asarray(lin.A) @ x + np.asarray(lin.B) @ step.u_nom
        xs[k + 1] = x
    return xs, us, bounds, st


def monte_carlo(scenario: Scenario, fp: FixedPoint, region: NominalRegion, *, runs: int = 500, seed: int = 0,
                delays: str = "random", disturbance: str = "random", x_nom=None, u_nom=None) -> dict[str, Any]:
    """``runs`` nonlinear closed loops of the tube policy u = u_nom − K e in one batch.

    Plant: ``Plant.step`` (RK4) on all runs at once; e₀ = 0. Delays (actuator, newest-arrived
    rule of ``workbench.delay``): 'none', 'random' d_k ~ U{0…d̄}, or 'adversarial' (per run and
    step, the admissible applied command — any of the last d̄ + 1 not older than the one in
    force — that maximises the next gauge). Additive w (paper-box model only): 'random' uniform
    in W_model, or 'adversarial' (the vertex along the outward normal of E at the successor).
    Counts: steps outside E (gauge > 1 + 1e-9), and assumption violations (Δu bound for the
    delay-induced model; nominal out of X_nom or U_nom).
    """
    from .disturbances import disturbance_set
    from .synthesis import design

    d = design(scenario)
    plant = Plant.from_scenario(scenario)
    A, B = np.asarray(d.A), np.asarray(d.B)
    K, E = np.asarray(fp.K), fp.E
    Pinv = np.linalg.inv(E.Q)
    if x_nom is None:
        x_nom, u_nom, _, _ = nominal_policy(scenario, fp, region)
    T = len(u_nom)
    rng = np.random.default_rng([seed, 7])
    W_model = disturbance_set(fp.model, scenario, d).set
    additive = fp.model == "paper-box"
    dbar = scenario.delay_max if fp.model != "paper-box" else 0
    du_max = np.array(scenario.du_max)
    e = np.zeros((runs, NX))
    x = x_nom[0][None, :] + e
    cmds = np.zeros((runs, T, NU))
    applied_idx = np.full(runs, -1)
    exits = np.zeros(runs, int)
    worst = 0.0
    du_viol = 0
    prev_u = np.zeros((runs, NU))
    for k in range(T):
        c = u_nom[k][None, :] - e @ K.T
        cmds[:, k] = c
        if delays == "none" or dbar == 0:
            idx = np.full(runs, k)
        elif delays == "random":
            dk = rng.integers(0, dbar + 1, runs)
            idx = np.maximum(applied_idx, k - dk)
        else:  # adversarial: try every admissible index, keep the worst next gauge (linear prediction)
            cands = [np.maximum(applied_idx, k - j) for j in range(dbar + 1)]
            best, bestg = cands[0], np.full(runs, -np.inf)
            for cnd in cands:
                ua = np.where(cnd[:, None] >= 0, cmds[np.arange(runs), np.maximum(cnd, 0)], 0.0)
                xn = plant.step(x, ua, scenario.Ts)
                en = xn - x_nom[k + 1]
                g = np.einsum("ij,jk,ik->i", en, Pinv, en)
                better = g > bestg
                best, bestg = np.where(better, cnd, best), np.where(better, g, bestg)
            idx = best
        applied_idx = idx
        ua = np.where(idx[:, None] >= 0, cmds[np.arange(runs), np.maximum(idx, 0)], 0.0)
        if dbar > 0:
            du_viol += int(np.sum(np.any(np.abs(c - prev_u) > du_max + 1e-12, axis=1)))
        prev_u = c
        xn = plant.step(x, ua, scenario.Ts)
        if additive:
            if disturbance == "adversarial":
                y = xn - x_nom[k + 1]
                dirs = y @ Pinv
                small = np.linalg.norm(dirs, axis=1) < 1e-14
                dirs[small] = rng.standard_normal((int(small.sum()), NX))
                w = np.atleast_2d(W_model.support_point(dirs))
            else:
                w = W_model.center + W_model.radius * rng.uniform(-1, 1, (runs, NX))
            xn = xn + w
        x = xn
        e = x - x_nom[k + 1]
        g = np.sqrt(np.maximum(np.einsum("ij,jk,ik->i", e, Pinv, e), 0.0))
        exits += g > 1.0 + 1e-9
        worst = max(worst, float(g.max()))
    return {"runs": runs, "steps": T, "delays": delays if dbar else "none (not in the model)",
            "disturbance": disturbance if additive else "none (not in the model)",
            "exit_steps": int(exits.sum()), "runs_with_exit": int((exits > 0).sum()),
            "worst_gauge": worst, "du_violations": du_viol,
            "nominal_violations": int(np.sum(np.any(np.abs(x_nom[1:, 6:9]) > region.attitude + 1e-9, axis=1))
                                      + np.sum(np.any(np.abs(x_nom[1:, 9:12]) > region.rate + 1e-9, axis=1)))}


# ------------------------------------------------------------------------------ benchmark

def bench_pareto_point() -> dict[str, Any]:
    """One Pareto point (co-design LMI line search + exact check) at the converged W of the
    delay-induced model, f = 0.3; target ≤ 2 s (a benchmark row, not a timed test)."""
    from .disturbances import disturbance_set
    from .synthesis import design

    s = Scenario()
    d = design(s)
    W = reduce_generators(add_box(disturbance_set("delay-induced", s, d).set,
                                  np.r_[[5e-4] * 3, [6e-4] * 3, [3e-4] * 3, [1e-9] * 3]))
    t0 = time.perf_counter()
    res = codesign(d.A, d.B, W, 0.3, np.array(s.u_max), np.array(s.x_max), K_ref=np.array(d.K))
    chk = exact_check(Ellipsoid(Q=res.X), np.asarray(d.A) - np.asarray(d.B) @ res.K, W)
    dt = time.perf_counter() - t0
    return {"case": f"pareto point (codesign f=0.3, delay-induced, {res.solves} SDPs + exact check: {chk.verdict})",
            "value": dt, "target": 2.0, "unit": "s", "met": bool(dt <= 2.0)}


__all__ = ["F_GRID", "FixedPoint", "MODELS", "NominalRegion", "bench_pareto_point", "export", "fixed_point",
           "monte_carlo", "nominal_policy", "pareto", "region_boxes"]
