"""A tube certified for the nonlinear plant: residual fixed point, Pareto curve, export, Monte Carlo.

Error dynamics on the nonlinear plant. With the nominal model x⁺ ≈ A x + B u (linearised at the
target at rest, Φ(0, 0) = 0), the Tube-MPC law u = u_nom − K e, e = x − x_nom, and the plant
x⁺ = Φ(x, u_applied) + w,

    e⁺ = (A − BK) e + [B(u_applied − u) + w] + r(x, u_applied),

r the linearisation residual (``workbench.spacecraft.residual``). So E is certified for the nonlinear plant
when it is RPI for W = W_model ⊕ Box(r̄) with r̄ a *proved* bound of r over the region the
closed loop can occupy:

    region R(E) = X_nom ⊕ hull(E)  (states),     U_R = min(1, σ + f)·U  (inputs),

X_nom the box the nominal MPC is constrained to (``NominalRegion``: |Θ| ≤ a, |ω| ≤ b; p and v
enter Φ affinely, so their range does not change r), σ the nominal input fraction per group and
f the tightening fraction (|K e| ≤ f·u_max on E). R depends on E, E on W, W on R: the fixed point

    r̄₀ = 0;   E_k = codesign(W_model ⊕ Box((1 + δ) r̄_k), f);   r̄_{k+1} = proved bound over R(E_k)

(default ``residual_form='correlated'``: r̄_{k+1} = min per component of that box bound and the
correlated bound over the set the loop occupies, x = z + e, u = v − K e + δ with e ∈ E_k
(``occupied_set``, ``workbench.spacecraft.residual.proved_residual_bound_correlated``))
stops, **certified**, at the first k with r̄_{k+1} ≤ (1 + δ) r̄_k componentwise (then the W that
E_k was proved RPI for contains the true one), or reports that it does not converge (the tube
leaves the state box, pitch reaches ±π/2, the LMI is infeasible, or ``max_iter`` is reached).

Tube structure (default 'axis'): E = Π_b E_b, one 2-D ellipsoid per axis and subsystem
((p_i, v_i; F_i), (Θ_i, ω_i; τ_i)), K block-diagonal, each block co-designed by its own LMI (own
contraction λ_b) and proved by the exact check of A_bb E_b ⊕ hull(Σ_{c≠b} A_bc E_c) ⊕ proj_b W ⊆ E_b
(``certificates.codesign.exact_check_product``). One shared ellipsoid with one λ ('joint') is
≈ 1.5–7× larger per axis on the default scenario, which is what stopped the fixed point before.

Outcome on the default scenario (delay-induced W, d̄ = 3, T_s = 2 s), correlated default, f = 0.3:
the smallest region of ``REGION_GRID`` converges (iteration 6), the other eight and the study's
region (which holds the paper's x0) diverge. With the box bound alone: no nominal region of
``REGION_GRID`` × f converges — already at iteration 0 the proved attitude residual (≈ 4e-3 rad
for the smallest region) exceeds the attitude part of W_model (3.6e-3 rad), and the loop gain of
r̄ → E → r̄ through |Θ|·|ω| exceeds 1. With Δu_max / 10 and the region (0.02 rad, 0.002 rad/s, 5 %
force, 1 % torque) it converges in 3 iterations (``tests/tools/test_guarantee.py``).

The paper's box W (Table I as printed) fails before any residual: the co-design is infeasible for
it at iteration 0 for every f ≤ 0.7. ``largest_certified_fraction`` brackets the largest scale s of
W_s = s·W that is certified — on the linear model and on the nonlinear plant (study
'tube-codesign', table 'certified fraction').

Assumptions of the certificate (counted in the Monte Carlo): the nominal state stays in X_nom and
the nominal input in σ·U (constraints of the nominal MPC, so a violation is a failed solve); for
the delay-induced model, |u_k − u_{k−1}| ≤ Δu_max per channel; e₀ ∈ E.
"""

from __future__ import annotations

import math
import resource
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..certificates.codesign import (
    ProductTube,
    add_box,
    codesign_product,
    exact_check_product,
    reduce_generators,
    repair_product,
)
from ..delay.channel import newest_arrived
from ..sets import Box, Zonotope
from ..simulation.engine import run_lockstep, step_rows
from ..ties import argmax_tied, exceeds
from .controllers import build_controller
from .design import design
from .disturbances import disturbance_set
from .nominal import nominal_model
from ..spacecraft.partition import AXIS_BLOCKS, JOINT_BLOCKS
from ..spacecraft.plant import Plant
from ..spacecraft.residual import (
    proved_residual_bound,
    proved_residual_bound_correlated,
    sampled_residual,
    sampled_residual_correlated,
)
from .scenario import Scenario
from ..spacecraft.state import ATT, GROUPS, NU, NX, RATE

#: Disturbance models the co-design is run for (``workbench.paper.disturbances`` names).
MODELS = ("paper-box", "delay-induced")
F_GRID = (0.2, 0.25, 0.3, 0.4, 0.5, 0.7)
F_GRID_QUICK = (0.2, 0.3)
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


#: The residual bound of the fixed point: 'correlated' (default) — over the set the loop occupies,
#: x = z + e, u = v − K e + δ (``occupied_set``); 'box' — over R(E) with x and u independent.
RESIDUAL_FORMS = ("correlated", "box")


def occupied_set(scenario: Scenario, model: str, region: NominalRegion, tube: ProductTube,
                 w_scale: float = 1.0) -> dict[str, Any]:
    """The arguments of ``proved_residual_bound_correlated`` for the tube loop: x = z + e, e ∈ E,
    z ∈ X_nom (|Θ| ≤ a, |ω| ≤ b; p, v: x_max − extent of E, the nominal MPC's bounds), torque
    τ = v − K_τ e + δ_τ with v ∈ σ_τ·U and |δ| ≤ s·min(d̄Δu_max, u_max − u_min) (delay-induced model:
    δ = u_applied − c_k, the held command's deviation from the current one, under the rate premise;
    paper-box model: no delay, δ = 0).

    The force channels are taken as the box |F| ≤ min(1, σ + f)·u_max of ``region_boxes``
    (``box_inputs``): F = v − K_F e couples to the translational error only, which enters Φ
    affinely, so correlating it buys nothing, while δ_F would widen it. Every (x, u_applied) is
    also required in the box R(E) (``u_clip``), the premise the box form has.
    """
    u_max, x_max = np.array(scenario.u_max), np.array(scenario.x_max)
    ext, cons = tube.extents(), tube.consumption() / u_max
    _, _, u_lo, u_hi = region_boxes(scenario, region, ext, cons)
    z_hi = np.maximum(x_max - ext, 0.0)
    z_hi[ATT], z_hi[RATE] = region.attitude, region.rate
    v_hi = region.input_fraction() * u_max
    v_hi[:3] = u_hi[:3]
    d_hi = np.zeros(NU)
    if model == "delay-induced":
        du = np.minimum(scenario.delay_max * np.asarray(scenario.du_max, float),
                        u_max - np.asarray(scenario.u_min, float))
        d_hi[3:] = float(w_scale) * du[3:]
    return {"K": tube.K, "z_lo": -z_hi, "z_hi": z_hi,
            "ellipsoids": [(sx, Q) for (sx, _), Q in zip(tube.blocks, tube.Qs)],
            "v_lo": -v_hi, "v_hi": v_hi, "d_lo": -d_hi, "d_hi": d_hi, "box_inputs": (0, 1, 2),
            "u_clip": (u_lo, u_hi)}


@dataclass
class FixedPoint:
    """The outcome of the residual–tube fixed point for one (model, f, region, structure).

    Two flags, never merged: ``proved_model`` — the last tube passed the exact check for the W it
    was designed for (W_model ⊕ Box(r_in), r_in = (1 + δ)·r̄ of the previous iterate; at
    iteration 0 that is W_model alone, i.e. a linear-model certificate); ``certified_nonlinear`` —
    additionally the fixed point converged, so that W contains the proved residual over R(E).
    """

    model: str
    f: float | None
    gain: str
    structure: str
    converged: bool
    reason: str
    iterations: list[dict] = field(default_factory=list)
    tube: ProductTube | None = None
    K: np.ndarray | None = None
    W: Any = None
    proof: Any = None
    r_in: np.ndarray | None = None
    residual: np.ndarray | None = None
    sampled: np.ndarray | None = None
    region_box: tuple | None = None
    lam: float = math.nan
    seconds: float = 0.0
    #: 'correlated' or 'box': the residual bound the fixed point used (``residual_bound``)
    residual_form: str = "box"
    #: the box-form and the correlated-form bound over the last region (``compare_box``), else None
    residual_box: np.ndarray | None = None
    residual_correlated: np.ndarray | None = None
    #: the correlated bound's occupied set (``ResidualBound.occupied``), the premises it adds
    occupied: dict | None = None

    @property
    def proved_model(self) -> bool:
        return bool(self.tube is not None and self.proof is not None and self.proof.proved)

    @property
    def certified_nonlinear(self) -> bool:
        return bool(self.converged and self.proved_model)

    def row(self, scenario: Scenario, region: NominalRegion) -> dict[str, Any]:
        """Flat metrics: tube size (max_i extent_i / x_max,i), group extents, input consumed, fit."""
        out: dict[str, Any] = {"model": self.model, "gain": self.gain, "structure": self.structure,
                               "f": self.f if self.f is not None else math.nan,
                               "region_attitude": region.attitude, "region_rate": region.rate,
                               "region_force": region.force_fraction, "region_torque": region.torque_fraction,
                               "converged": self.converged, "reason": self.reason,
                               "iterations": len(self.iterations),
                               "proved_model": self.proved_model,
                               "certified_nonlinear": self.certified_nonlinear,
                               "lambda": self.lam, "seconds": self.seconds,
                               "residual_form": self.residual_form}
        if self.tube is None:
            return out
        ext = self.tube.extents()
        xmax = np.array(scenario.x_max)
        out["tube_size"] = float(np.max(ext / xmax))
        for g, sl in GROUPS.items():
            out[f"extent_{g}"] = float(np.max(ext[sl]))
        cons = self.tube.consumption() / np.array(scenario.u_max)
        out["input_consumed"] = float(cons.max())
        out["input_consumed_force"] = float(cons[:3].max())
        out["input_consumed_torque"] = float(cons[3:].max())
        room = xmax.copy()
        room[ATT] -= region.attitude
        room[RATE] -= region.rate
        fits_x = bool(np.all(ext < room))
        fits_u = bool(np.all(region.input_fraction() + cons <= 1.0))
        out["fits"] = fits_x and fits_u
        out["growth_upper"] = float(self.proof.growth) if self.proof is not None else math.nan
        if self.r_in is not None:
            for g, sl in GROUPS.items():
                out[f"r_in_{g}"] = float(np.max(self.r_in[sl]))
        with_r = [it for it in self.iterations if "r_out" in it]  # the last iterate with a proved residual
        r_out = np.asarray(with_r[-1]["r_out"] if with_r else [math.nan] * NX)
        for g, sl in GROUPS.items():
            out[f"residual_{g}"] = float(np.max(r_out[sl]))
        if self.residual_box is not None:  # the comparison: each form over the same region
            for g, sl in GROUPS.items():
                out[f"residual_box_{g}"] = float(np.max(self.residual_box[sl]))
                out[f"residual_correlated_{g}"] = float(np.max(self.residual_correlated[sl]))
        return out


def scaled_disturbance(W, s: float):
    """W_s = c + s·(W − c), c the centre of the box or zonotope W (the paper box is centred at 0).

    For s ≤ 1 and a centrally symmetric W (box, zonotope), W_s ⊆ W: a set RPI for W is RPI for W_s.
    """
    s = float(s)
    if not (math.isfinite(s) and s > 0):
        raise ValueError(f"scaled_disturbance: the scale s must be finite and > 0, got {s!r}")
    if isinstance(W, Box):
        return Box.symmetric(s * np.asarray(W.radius, float), W.center)
    if isinstance(W, Zonotope):
        return Zonotope(c=W.center, G=s * np.asarray(W.G, float))
    raise ValueError(f"scaled_disturbance: W must be a Box or Zonotope, got {type(W).__name__}")


def fixed_point(scenario: Scenario, model: str, f: float | None, region: NominalRegion = NominalRegion(), *,
                lqr: bool = False, structure: str = "axis", max_iter: int = 8, margin: float = 0.05,
                splits: dict | None = None, sample_check: int = 0, torque_cap: float = TORQUE_CAP,
                w_scale: float = 1.0, residual_form: str = "correlated", compare_box: bool = True) -> FixedPoint:
    """The residual–tube fixed point of the module docstring for one disturbance model and f.

    ``structure``: 'axis' — E a product of 2-D ellipsoids, one per axis and subsystem
    (``workbench.spacecraft.partition.AXIS_BLOCKS``; proved per block with the exact cross-coupling hull);
    'joint' — one 12-D ellipsoid. ``lqr``: keep the design's LQR gain (the Pareto marker; f is
    then not imposed). Each iterate is proved by the exact check (repaired by the smallest
    inflation, else rejected). ``w_scale`` s > 0: W_model replaced by c + s(W_model − c), c its
    centre (``scaled_disturbance``; 1 leaves it unchanged). ``residual_form``: 'correlated'
    (default: r̄ = min(correlated bound over ``occupied_set``, box bound over ``region_boxes``)
    per component, both sound on the loop's set; ``splits`` then in the correlated groups) or
    'box' (the box bound alone, as before). ``compare_box``: keep both forms of the last region
    (``FixedPoint.residual_box``, ``residual_correlated``; the row's ``residual_box_*``,
    ``residual_correlated_*``). ``sample_check`` n > 0: the sampled residual over the same set
    (n points, for 'correlated' also a local optimiser), ``FixedPoint.sampled``.
    """
    if residual_form not in RESIDUAL_FORMS:
        raise ValueError(f"fixed_point: residual_form must be one of {RESIDUAL_FORMS}, got {residual_form!r}")

    if structure not in ("axis", "joint"):
        raise ValueError(f"fixed_point: structure must be 'axis' or 'joint', got {structure!r}")
    blocks = AXIS_BLOCKS if structure == "axis" else JOINT_BLOCKS
    t0 = time.perf_counter()
    d = design(scenario)
    lin = nominal_model(scenario)
    plant = Plant.from_scenario(scenario)
    W_model = disturbance_set(model, scenario, d).set
    if w_scale != 1.0:
        W_model = scaled_disturbance(W_model, w_scale)
    u_max, x_max = np.array(scenario.u_max), np.array(scenario.x_max)
    fp = FixedPoint(model=model, f=None if lqr else f, gain="lqr" if lqr else "codesign", structure=structure,
                    converged=False, reason="", residual_form=residual_form)
    r = np.zeros(NX)
    for k in range(max_iter):
        r_in = (1.0 + margin) * r
        W = reduce_generators(add_box(W_model, r_in)) if structure == "joint" else add_box(W_model, r_in)
        fv = None if lqr else np.r_[[f] * 3, [min(f, torque_cap)] * 3]
        try:
            tube0, results = codesign_product(d.A, d.B, W, fv, u_max, x_max, blocks=blocks,
                                              K_fixed=np.array(d.K) if lqr else None, K_ref=np.array(d.K))
        except (RuntimeError, ValueError) as exc:
            fp.iterations.append({"iteration": k, "r_in": r_in.tolist(), "lmi_status": "infeasible"})
            fp.reason = f"iteration {k}: LMI infeasible ({exc})"
            break
        A_cl = np.asarray(d.A) - np.asarray(d.B) @ tube0.K
        tube, chk, scale = repair_product(tube0, A_cl, W)
        it = {"iteration": k, "r_in": r_in.tolist(), "lmi_status": ",".join(sorted({x.status for x in results})),
              "lambda": [x.lam for x in results], "solves": int(sum(x.solves for x in results)),
              "check": chk.verdict, "growth_upper": chk.growth, "repair_scale": np.asarray(scale).tolist()}
        if tube is None:
            fp.iterations.append(it)
            fp.reason = f"iteration {k}: the LMI tube fails the exact check (growth {chk.growth:.6f})"
            break
        ext = tube.extents()
        cons = tube.consumption() / u_max
        x_lo, x_hi, u_lo, u_hi = region_boxes(scenario, region, ext, cons)
        it.update(extent_attitude=float(ext[ATT].max()), extent_rate=float(ext[RATE].max()),
                  extent_position=float(ext[:3].max()), extent_velocity=float(ext[3:6].max()),
                  input_consumed=float(cons.max()), input_consumed_force=float(cons[:3].max()),
                  input_consumed_torque=float(cons[3:].max()))
        fp.tube, fp.K, fp.W, fp.proof, fp.r_in = tube, tube.K, W, chk, r_in
        fp.lam = float(np.mean([x.lam for x in results]))
        if x_hi[7] >= 0.5 * math.pi - 1e-3 or np.any(ext[6:] > x_max[6:]):
            fp.iterations.append(it)
            fp.reason = (f"iteration {k}: the tube leaves the state box (attitude {x_hi[7]:.3f} rad, "
                         f"rate {x_hi[10]:.3f} rad/s); the residual grows faster than the tube can absorb it")
            break
        if residual_form == "correlated":
            # both enclose r on the loop's set (its premises include (x, u_applied) ∈ R(E)), so the
            # smaller per component does; the correlated form alone is kept beside it
            occ = occupied_set(scenario, model, region, tube, w_scale)
            rb = proved_residual_bound_correlated(plant, lin, splits=splits, **occ)
            rbox = proved_residual_bound(plant, lin, x_lo, x_hi, u_lo, u_hi)
            fp.occupied = occ
            r_new, seconds = np.minimum(rb.bound, rbox.bound), rb.seconds + rbox.seconds
            it.update(r_out_correlated=rb.bound.tolist(), r_out_box=rbox.bound.tolist())
        else:
            rb = proved_residual_bound(plant, lin, x_lo, x_hi, u_lo, u_hi, splits=splits)
            r_new, seconds = rb.bound, rb.seconds
        it.update(r_out=r_new.tolist(), residual_seconds=seconds, residual_boxes=rb.boxes)
        fp.iterations.append(it)
        fp.region_box = (x_lo, x_hi, u_lo, u_hi)
        if k > 0 and np.all(r_new <= r_in):
            fp.converged, fp.residual = True, r_new
            fp.reason = (f"converged at iteration {k}: proved r̄ over R(E) ≤ the (1 + {margin:g})·r̄ "
                         "E was certified for")
            break
        r = r_new
    else:
        fp.reason = f"no convergence in {max_iter} iterations"
    if compare_box and residual_form != "box" and fp.region_box is not None:
        last = [it for it in fp.iterations if "r_out" in it][-1]
        fp.residual_box = np.asarray(last["r_out_box"])
        fp.residual_correlated = np.asarray(last["r_out_correlated"])
    if sample_check and fp.region_box is not None:
        if residual_form == "correlated":
            fp.sampled = sampled_residual_correlated(plant, lin, samples=2 * sample_check, **fp.occupied)
        else:
            fp.sampled = sampled_residual(plant, lin, *fp.region_box, samples=sample_check, corners=sample_check)
        if fp.residual is None:  # the proved bound over the same region (last iterate with a region)
            fp.residual = np.asarray([it for it in fp.iterations if "r_out" in it][-1]["r_out"])
    fp.seconds = time.perf_counter() - t0
    return fp


def export(fp: FixedPoint, scenario: Scenario) -> dict[str, Any]:
    """One JSON document for a certificate (the shared export format)."""

    d = design(scenario)
    A_cl = np.asarray(d.A) - np.asarray(d.B) @ fp.K if fp.K is not None else None
    W = fp.W
    if isinstance(W, Box):
        wj = {"type": "box", "center": W.center.tolist(), "radius": W.radius.tolist()}
    elif isinstance(W, Zonotope):
        wj = {"type": "zonotope", "center": W.center.tolist(), "generators": W.G.tolist()}
    else:
        wj = None
    if fp.certified_nonlinear:
        status = "certified-nonlinear"
    elif fp.proved_model:
        status = "proved for W_model + r_in only; NOT certified for the nonlinear plant (fixed point not converged)"
    else:
        status = "not certified"
    return {
        "certificate": f"codesign-{fp.gain}-{fp.structure}" + (f"-f{fp.f:g}" if fp.f is not None else ""),
        "disturbance": f"{fp.model} + proved linearisation residual",
        "status": status, "proved_model": fp.proved_model, "certified_nonlinear": fp.certified_nonlinear,
        "A_cl": None if A_cl is None else A_cl.tolist(),
        "K": None if fp.K is None else np.asarray(fp.K).tolist(),
        "W": wj,
        "set": None if fp.tube is None else fp.tube.to_json(),
        "proof": None if fp.proof is None else fp.proof.to_json(),
        "residual_bound": None if fp.residual is None else np.asarray(fp.residual).tolist(),
        # 'correlated': min per component of the bound over the occupied set and over the box R(E)
        "residual_form": fp.residual_form,
        "occupied": None if fp.occupied is None else {
            k: (np.asarray(v).tolist() if k != "ellipsoids" else
                [{"states": list(idx), "Q": np.asarray(Q).tolist()} for idx, Q in v])
            for k, v in fp.occupied.items() if k not in ("u_clip",)},
        "region": None if fp.region_box is None else {k: np.asarray(v).tolist() for k, v in
                                                       zip(("x_lo", "x_hi", "u_lo", "u_hi"), fp.region_box)},
        "fixed_point": {"converged": fp.converged, "reason": fp.reason, "iterations": fp.iterations},
    }


def pareto(scenario: Scenario, model: str, f_grid=F_GRID, region: NominalRegion = NominalRegion(), **kw) -> list[FixedPoint]:
    """The Pareto curve (tube size against input fraction) for one model; the LQR marker last."""
    pts = [fixed_point(scenario, model, f, region, **kw) for f in f_grid]
    pts.append(fixed_point(scenario, model, None, region, lqr=True, **kw))
    return pts


#: The region grid of the search (nominal attitude rad, rate rad/s, force fraction), torque fraction 0.02.
REGION_GRID = tuple(NominalRegion(a, b, s, 0.02) for a, b in ((0.1, 0.01), (0.06, 0.005), (0.02, 0.002))
                    for s in (0.5, 0.2, 0.05))


def region_search(scenario: Scenario, model: str, f_grid=(0.3, 0.5), regions=REGION_GRID, **kw) -> list[dict]:
    """Rows of ``fixed_point`` over regions × f (largest region first); 'converged' marks success."""
    rows = []
    for reg in regions:
        for f in f_grid:
            fp = fixed_point(scenario, model, f, reg, **kw)
            rows.append(fp.row(scenario, reg))
    return rows


# ------------------------------------------------------------------------------ largest certified fraction of W

#: The input fractions of the certified-fraction search (linear model; the nonlinear plant uses a subset).
FRACTION_F_GRID = (0.2, 0.3, 0.5, 0.7)
FRACTION_F_GRID_QUICK = (0.3,)
#: Relative slack on the input budget |K_j e| ≤ f·u_max,j: the SDP solver meets the LMI to ~1e-8, so
#: a consumption within 1e-6 relative of the budget is the budget (a repair inflation is not).
BUDGET_RTOL = 1e-6
#: Failure reasons of one evaluation (``FractionEvaluation.reason``).
FRACTION_REASONS = ("certified", "infeasible", "exact-check", "input-budget", "state-box", "diverged")


@dataclass(frozen=True)
class FractionEvaluation:
    """One evaluation of the co-design at W_s = s·W (centre kept): certified or the reason it failed.

    ``reason``: 'certified'; 'infeasible' — the co-design LMI is infeasible on every contraction
    λ of its grid (at ``iteration`` 0 for the linear model: W_s itself is too large for the input
    budget f); 'exact-check' — the LMI tube (after the smallest repair inflation ≤ 1.2) is not
    proved RPI by the exact check (refuted or undecided); 'input-budget' — it is proved but
    consumes more than f·u_max on some channel (the repair inflated it); 'state-box' — it leaves
    the state box; 'diverged' — nonlinear only: the residual–tube fixed point did not converge
    (``detail`` says how: the LMI became infeasible at ``iteration`` k ≥ 1 for W_s ⊕ Box((1 + δ) r̄_k),
    or the iterations ran out). ``input_consumed`` = max_j max_{e∈E} |K_j e| / u_max,j, the largest
    channel share of u_max the tube uses (exact for a product of ellipsoids); ``tube_size`` =
    max_i extent_i / x_max,i; both of the last tube made (NaN when there is none).
    """

    s: float
    certified: bool
    reason: str
    detail: str
    iteration: int
    tube_size: float = math.nan
    input_consumed: float = math.nan
    growth_upper: float = math.nan

    def to_json(self) -> dict[str, Any]:
        return {"s": self.s, "certified": self.certified, "reason": self.reason, "detail": self.detail,
                "iteration": self.iteration, "tube_size": self.tube_size,
                "input_consumed": self.input_consumed, "growth_upper": self.growth_upper}


@dataclass(frozen=True)
class FractionBracket:
    """The certified fraction of W for one input fraction f: proved at ``s_certified``, not
    certified by this construction at ``s_failed`` (``failure``: why), every evaluation in
    ``evaluations`` (in the order made).

    What is claimed is about those two points only: at s_certified the tube ``tube`` (gain ``K``)
    is proved RPI for s_certified·W by the exact check (``on='nonlinear'``: for
    s_certified·W ⊕ Box((1 + δ) r̄) with the fixed point converged, so r̄ bounds the proved
    residual over the region), within the budget |K_j e| ≤ f·u_max,j; at s_failed the co-design
    did not certify. Between them, and below s_certified where not evaluated, nothing is claimed:
    the construction (LMI optimum, repair, fixed point) is not proved monotone in s. ``s_certified``
    None: no evaluated s was certified; ``s_failed`` None: s = 1 (the full W) was certified.
    ``cpu_seconds``: user + system CPU of the search (this process; the SDP solver runs in it).
    """

    model: str
    f: float
    on: str
    region: NominalRegion | None
    s_certified: float | None
    s_failed: float | None
    failure: FractionEvaluation | None
    evaluations: tuple[FractionEvaluation, ...]
    tol: float
    max_evals: int
    tube: ProductTube | None = None
    K: np.ndarray | None = None
    W: Any = None
    cpu_seconds: float = 0.0

    @property
    def certified(self) -> FractionEvaluation | None:
        return next((e for e in self.evaluations if e.s == self.s_certified and e.certified), None)

    def row(self) -> dict[str, Any]:
        """Flat: bracket, failure reason, and every evaluated s as 's:reason' in evaluation order."""
        c, fl = self.certified, self.failure
        out: dict[str, Any] = {
            "model": self.model, "on": self.on, "f": self.f,
            "s_certified": math.nan if self.s_certified is None else self.s_certified,
            "s_failed": math.nan if self.s_failed is None else self.s_failed,
            "failure_reason": "none (the full W is certified)" if fl is None else fl.reason,
            "failure_iteration": -1 if fl is None else fl.iteration,
            "failure_detail": "" if fl is None else fl.detail,
            "tube_size_certified": math.nan if c is None else c.tube_size,
            "input_consumed_certified": math.nan if c is None else c.input_consumed,
            "evaluations": len(self.evaluations),
            "evaluated": "; ".join(f"{e.s:g}:{e.reason}" for e in self.evaluations),
            "tol": self.tol, "max_evals": self.max_evals}
        if self.region is not None:
            out.update(region_attitude=self.region.attitude, region_rate=self.region.rate,
                       region_force=self.region.force_fraction, region_torque=self.region.torque_fraction)
        return out


def _tube_checks(scenario: Scenario, tube: ProductTube, fv: np.ndarray) -> tuple[str, str, float, float]:
    """(reason, detail, tube size, input share) of a proved tube: the budget and the state box."""
    u_max, x_max = np.array(scenario.u_max), np.array(scenario.x_max)
    cons, ext = tube.consumption(), tube.extents()
    size, share = float(np.max(ext / x_max)), float(np.max(cons / u_max))
    over = exceeds(cons, fv * u_max, rtol=BUDGET_RTOL)
    if np.any(over):
        j = int(np.flatnonzero(over)[0])
        return ("input-budget", f"max_E |K_{j} e| = {cons[j] / u_max[j]:.6g}·u_max > f = {fv[j]:g} (repair inflation)",
                size, share)
    if np.any(ext >= x_max):
        return "state-box", f"tube extent / x_max up to {size:.6g} (≥ 1)", size, share
    return "certified", "", size, share


def evaluate_fraction(scenario: Scenario, model: str, f: float, s: float, *, on: str = "linear",
                      region: NominalRegion = NominalRegion(), max_iter: int = 8,
                      torque_cap: float = TORQUE_CAP) -> tuple[FractionEvaluation, Any]:
    """One evaluation of ``largest_certified_fraction``: (verdict, (tube, K, W) or None).

    'linear': the per-axis co-design for W_s = s·W_model with the input budget f
    (``codesign_product``), repaired and proved by ``exact_check_product`` — iteration 0 of
    ``fixed_point`` exactly — then the budget and the state box. 'nonlinear': ``fixed_point`` with
    ``w_scale = s``; certified when ``certified_nonlinear`` and its last tube passes the same budget
    and box checks.
    """
    if on not in ("linear", "nonlinear"):
        raise ValueError(f"evaluate_fraction: on must be 'linear' or 'nonlinear', got {on!r}")
    fv = np.r_[[f] * 3, [min(f, torque_cap)] * 3]
    if on == "nonlinear":
        fp = fixed_point(scenario, model, f, region, max_iter=max_iter, w_scale=s, torque_cap=torque_cap)
        k = len(fp.iterations) - 1
        if fp.certified_nonlinear:
            reason, detail, size, share = _tube_checks(scenario, fp.tube, fv)
            ev = FractionEvaluation(s, reason == "certified", reason, detail or fp.reason, k, size, share,
                                    float(fp.proof.growth))
            return ev, ((fp.tube, fp.K, fp.W) if ev.certified else None)
        last = fp.iterations[-1] if fp.iterations else {}
        if last.get("lmi_status") == "infeasible":
            # at iteration 0 W_s alone is too large for the budget; later, W_s ⊕ Box((1 + δ) r̄_k) is:
            # the residual grew with the tube until no tube fits — the fixed point diverged
            reason = "infeasible" if k == 0 else "diverged"
        elif "check" in last and last["check"] != "proved":
            reason = "exact-check"
        elif "r_out" not in last:  # proved, but no residual bound: the tube left the state box
            reason = "state-box"
        else:
            reason = "diverged"
        size = math.nan if fp.tube is None else float(np.max(fp.tube.extents() / np.array(scenario.x_max)))
        return FractionEvaluation(s, False, reason, fp.reason, k, size,
                                  math.nan if fp.tube is None else
                                  float(np.max(fp.tube.consumption() / np.array(scenario.u_max))),
                                  math.nan if fp.proof is None else float(fp.proof.growth)), None
    d = design(scenario)
    W = scaled_disturbance(disturbance_set(model, scenario, d).set, s)
    try:
        tube0, _ = codesign_product(d.A, d.B, W, fv, np.array(scenario.u_max), np.array(scenario.x_max),
                                    blocks=AXIS_BLOCKS, K_ref=np.array(d.K))
    except (RuntimeError, ValueError) as exc:
        return FractionEvaluation(s, False, "infeasible", f"iteration 0: LMI infeasible ({exc})", 0), None
    A_cl = np.asarray(d.A) - np.asarray(d.B) @ tube0.K
    tube, chk, _ = repair_product(tube0, A_cl, W)
    if tube is None:
        return FractionEvaluation(s, False, "exact-check",
                                  f"iteration 0: the LMI tube fails the exact check ({chk.verdict}, growth "
                                  f"{chk.growth:.6f})", 0, growth_upper=float(chk.growth)), None
    reason, detail, size, share = _tube_checks(scenario, tube, fv)
    ev = FractionEvaluation(s, reason == "certified", reason, detail, 0, size, share, float(chk.growth))
    return ev, ((tube, tube.K, W) if ev.certified else None)


def _cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def largest_certified_fraction(scenario: Scenario, model: str = "paper-box", f_grid=FRACTION_F_GRID, *,
                               on: str = "linear", tol: float = 0.02, max_evals: int = 8,
                               region: NominalRegion = NominalRegion(), max_iter: int = 8,
                               torque_cap: float = TORQUE_CAP) -> list[FractionBracket]:
    """Per input fraction f, the largest s ∈ (0, 1] found at which the co-design certifies W_s = s·W.

    W_s = c + s(W_model − c) (``scaled_disturbance``; the paper box is centred at 0, so W_s ⊆ W).
    Search per f: s = 1 first; if it fails, bisection on [0, 1] (midpoints 1/2, then 1/4 or 3/4, …:
    dyadic, so no s is a round-off value) until s_failed − s_certified ≤ ``tol`` (absolute, in
    units of the full W) or ``max_evals`` evaluations. ``on='linear'``: certified = the co-designed
    tube is proved RPI for W_s on x⁺ = Ax + Bu + w by the exact check, within the input budget
    f·u_max and the state box (``evaluate_fraction``); ``on='nonlinear'``: additionally the
    residual–tube fixed point converges for the nominal ``region`` (``FixedPoint.certified_nonlinear``).

    Monotonicity. For one block with no coupling input (a translation axis), the co-design LMI at a
    fixed λ feasible for (s, f) is feasible for every (s' ≤ s, f' ≥ f): scaling G by t = s'/s is the
    congruence diag(I, tI, I) with μ → t²μ (Σμ only decreases), and the budget LMI
    [[f² u², Y_j], [Y_jᵀ, X]] ⪰ 0 relaxes as f grows. The rotation blocks see the translation
    gain's consumption through the thruster offset, which depends on the LMI optimum; the repair,
    the budget after repair and the fixed point (whose region grows with f and with E) carry no
    such guarantee. So the bracket is a statement about the two evaluated points, not about the
    interval: every evaluated s is returned.
    """
    if on not in ("linear", "nonlinear"):
        raise ValueError(f"largest_certified_fraction: on must be 'linear' or 'nonlinear', got {on!r}")
    if model not in MODELS:
        raise ValueError(f"largest_certified_fraction: model must be one of {MODELS}, got {model!r}")
    if not (0 < tol < 1):
        raise ValueError(f"largest_certified_fraction: tol must be in (0, 1), got {tol!r}")
    if int(max_evals) < 1:
        raise ValueError(f"largest_certified_fraction: max_evals must be ≥ 1, got {max_evals!r}")
    fs = [float(f) for f in f_grid]
    if not fs or not all(math.isfinite(f) and 0 < f <= 1 for f in fs):
        raise ValueError(f"largest_certified_fraction: every f of f_grid must be in (0, 1], got {f_grid!r}")
    out = []
    for f in fs:
        c0 = _cpu()
        evals: list[FractionEvaluation] = []
        best = None
        lo, hi, fail = 0.0, 1.0, None
        s = 1.0
        while True:
            ev, found = evaluate_fraction(scenario, model, f, s, on=on, region=region, max_iter=max_iter,
                                          torque_cap=torque_cap)
            evals.append(ev)
            if ev.certified:
                lo, best = s, found
            else:
                hi, fail = s, ev
            if lo == 1.0 or len(evals) >= max_evals or hi - lo <= tol:
                break
            s = 0.5 * (lo + hi)
        tube, K, W = best if best is not None else (None, None, None)
        out.append(FractionBracket(model=model, f=f, on=on, region=region if on == "nonlinear" else None,
                                   s_certified=lo if best is not None else None,
                                   s_failed=hi if fail is not None else None, failure=fail,
                                   evaluations=tuple(evals), tol=float(tol), max_evals=int(max_evals), tube=tube, K=K, W=W,
                                   cpu_seconds=_cpu() - c0))
    return out


# ------------------------------------------------------------------------------ Monte Carlo

def _initial_state(scenario: Scenario, region: NominalRegion) -> tuple[np.ndarray, float]:
    """The scenario's x0, its attitude and rate scaled by s ≤ 1 into the nominal region (s reported)."""
    x0 = np.array(scenario.x0, float)
    need = max(np.max(np.abs(x0[ATT])) / region.attitude, np.max(np.abs(x0[RATE])) / region.rate, 1.0)
    s = 1.0 / need * (1 - 1e-6) if need > 1.0 else 1.0
    x0[6:] *= s
    return x0, s


class _NominalModel:
    """x⁺ = A x + B u on one state: the nominal linear model as the engine's plant.

    Not batched: the engine calls it row by row, so each step is the matrix–vector product it
    always was (a stacked X Aᵀ is a matrix product, whose rows need not carry the same bits).
    Not ``simulation.closed_loop.LinearPlant``: its ``+ w`` with w = 0 turns −0.0 into +0.0.
    """

    def __init__(self, A: np.ndarray, B: np.ndarray) -> None:
        self.A, self.B = np.asarray(A), np.asarray(B)

    def step(self, x: np.ndarray, u: np.ndarray, Ts: float) -> np.ndarray:
        return self.A @ x + self.B @ u


class _NominalRun:
    """The nominal MPC on its own model as one ``engine.Run``: e = 0, so the tube law's command is
    u_nom and the state follows the nominal trajectory exactly; records x_nom, u_nom, fallbacks."""

    def __init__(self, ctrl: Any, x0: np.ndarray, steps: int) -> None:
        self.ctrl, self.steps, self.done = ctrl, int(steps), False
        self.x = x0
        self.xs, self.us, self.status = np.zeros((steps + 1, NX)), np.zeros((steps, NU)), []
        self.xs[0] = x0

    def command(self, k: int) -> np.ndarray:
        step = self.ctrl.command(self.x)
        self.us[k] = step.u_nom
        self.status.append(step.fallback)
        return step.u_nom

    def advance(self, k: int, x_next: np.ndarray) -> None:
        self.x = x_next
        self.xs[k + 1] = x_next


def nominal_policy(scenario: Scenario, fp: FixedPoint, region: NominalRegion):
    """(x_nom (T+1, 12), u_nom (T, 6), bounds, status, x0 scale): the rigid Tube-MPC nominal trajectory.

    The nominal MPC runs on the nominal model with the state bounds X_nom (attitude, rate of the
    region; p, v: x_max − extent of E) and input bounds σ·U; in the rigid tube the nominal
    trajectory does not depend on the disturbance, so it is computed once per initial state.
    When the paper's x0 lies outside the nominal region, its attitude and rate are scaled into it
    (the scale is returned and reported: the certificate then covers a smaller manoeuvre).
    """

    ext = fp.tube.extents()
    x_hi = np.array(scenario.x_max, float) - ext
    x_hi[ATT], x_hi[RATE] = region.attitude, region.rate
    u_hi = region.input_fraction() * np.array(scenario.u_max)
    bounds = {"x_min": -x_hi, "x_max": x_hi, "u_min": -u_hi, "u_max": u_hi}
    ctrl = build_controller(scenario, kind="tube", solver="CLARABEL", K=fp.K, bounds=bounds)
    lin = nominal_model(scenario)
    x0, scale = _initial_state(scenario, region)
    run = _NominalRun(ctrl, x0, scenario.sim_steps)
    run_lockstep(_NominalModel(lin.A, lin.B), [run], scenario.Ts)
    return run.xs, run.us, bounds, run.status, scale


class _TubeBatch:
    """R nonlinear closed loops of the tube policy as one batched ``engine.Run`` (x: (R, 12)).

    command(k): c_k = u_nom,k − K e_k; the applied index a_k = max(a_{k−1}, k − d_k)
    (``newest_arrived``; adversarial: the admissible a_k with the largest next gauge); the input
    held u_k = c_{a_k} (0 while a_k < 0); the premise counters on (x_k, u_k).
    advance(k, Φ(x_k, u_k)): x_{k+1} = Φ + w_k (paper-box model), e_{k+1}, its gauge, exits.
    """

    def __init__(self, *, plant: Any, tube: ProductTube, K: np.ndarray, x_nom: np.ndarray, u_nom: np.ndarray,
                 runs: int, rng: np.random.Generator, W_model: Any, additive: bool, dbar: int, delays: str,
                 disturbance: str, du_max: np.ndarray, u_max: np.ndarray, boxes: tuple, Ts: float,
                 record: bool, occupied: dict | None = None) -> None:
        self.plant, self.tube, self.K, self.x_nom, self.u_nom = plant, tube, K, x_nom, u_nom
        self.rng, self.W_model, self.additive, self.dbar = rng, W_model, additive, dbar
        self.delays, self.disturbance, self.du_max, self.u_max, self.Ts = delays, disturbance, du_max, u_max, Ts
        self.x_lo, self.x_hi, self.u_lo, self.u_hi = boxes
        # the correlated residual's further premises: e_k ∈ E and δ = u_applied − c_k in its box
        self.occupied = occupied
        self.steps = T = len(u_nom)
        self.done = False
        self.e = np.zeros((runs, NX))
        self.x = x_nom[0][None, :] + self.e
        self.cmds = np.zeros((runs, T, NU))
        self.applied_idx = np.full(runs, -1)
        self.exits = np.zeros(runs, int)
        self.worst = 0.0
        self.du_viol = self.input_viol = self.region_viol = 0
        # the command in force before k = 0: the channel applies the zero input until the first
        # command arrives (u = 0 while a_k < 0), so |c_0 - 0| is checked, not assumed away
        self.prev_u = np.zeros((runs, NU))
        self.rows = np.arange(runs)
        self.Qinv = [np.linalg.inv(Q) for Q in tube.Qs]
        self.trace: dict[str, list] | None = (
            {"x": [self.x], "u_applied": [], "applied_index": [], "gauge": []} if record else None)

    def _held(self, idx: np.ndarray) -> np.ndarray:
        """u = c_idx per run (idx (..., R)), the zero input where nothing has arrived (idx < 0)."""
        return np.where(idx[..., None] >= 0, self.cmds[self.rows, np.maximum(idx, 0)], 0.0)

    def _applied_index(self, k: int) -> np.ndarray:
        if self.delays == "none" or self.dbar == 0:
            return newest_arrived(self.applied_idx, k, 0)
        if self.delays == "random":
            return newest_arrived(self.applied_idx, k, self.rng.integers(0, self.dbar + 1, len(self.rows)))
        # adversarial: every admissible index (d = 0 … d̄), all successors in one plant call
        cands = newest_arrived(self.applied_idx[None, :], k, np.arange(self.dbar + 1)[:, None])  # (d̄+1, R)
        X = np.broadcast_to(self.x, cands.shape + (NX,)).reshape(-1, NX)
        succ = step_rows(self.plant, X, self._held(cands).reshape(-1, NU), self.Ts).reshape(cands.shape + (NX,))
        best, bestg = cands[0], np.full(len(self.rows), -np.inf)
        for cnd, xn in zip(cands, succ):
            g = self.tube.gauge(xn - self.x_nom[k + 1])
            better = exceeds(g, bestg)  # a tie keeps the earlier (least delayed) index
            best, bestg = np.where(better, cnd, best), np.where(better, g, bestg)
        return best

    def command(self, k: int) -> np.ndarray:
        c = self.u_nom[k][None, :] - self.e @ self.K.T
        self.cmds[:, k] = c
        idx = self.applied_idx = self._applied_index(k)
        ua = self._held(idx)
        if self.dbar > 0:
            self.du_viol += int(np.sum(np.any(np.abs(c - self.prev_u) > self.du_max + 1e-12, axis=1)))
        self.prev_u = c
        self.input_viol += int(np.sum(np.any(np.abs(ua) > self.u_max + 1e-9, axis=1)))
        out_x = np.any((self.x < self.x_lo - 1e-12) | (self.x > self.x_hi + 1e-12), axis=1)
        out_u = np.any((ua < self.u_lo - 1e-12) | (ua > self.u_hi + 1e-12), axis=1)
        if self.occupied is not None:
            occ, dlt = self.occupied, ua - c
            corr = [j for j in range(NU) if j not in occ["box_inputs"]]
            out_u |= np.any((dlt[:, corr] < occ["d_lo"][corr] - 1e-12) | (dlt[:, corr] > occ["d_hi"][corr] + 1e-12),
                            axis=1)
            out_x |= self.tube.gauge(self.e) > 1.0 + 1e-9
        self.region_viol += int(np.sum(out_x | out_u))
        if self.trace is not None:
            self.trace["u_applied"].append(ua)
            self.trace["applied_index"].append(idx)
        return ua

    def _additive(self, k: int, xn: np.ndarray) -> np.ndarray:
        """w_k ∈ W_model: uniform, or the vertex along the outward normal of the block of E with the
        largest gauge at the successor (a random direction where that normal vanishes)."""
        W, rng = self.W_model, self.rng
        if self.disturbance != "adversarial":
            return W.center + W.radius * rng.uniform(-1, 1, (len(self.rows), NX))
        y = xn - self.x_nom[k + 1]
        dirs = np.zeros_like(y)
        blocks = list(zip(self.tube.blocks, self.Qinv))
        gb = np.stack([np.einsum("ij,jk,ik->i", y[:, list(sx)], Qi, y[:, list(sx)]) for (sx, _), Qi in blocks],
                      axis=1)
        worst_b = argmax_tied(gb, axis=1)  # tied blocks: the first, not round-off's
        for b, ((sx, _), Qi) in enumerate(blocks):
            sel = worst_b == b
            dirs[np.ix_(sel, list(sx))] = y[np.ix_(sel, list(sx))] @ Qi
        small = np.linalg.norm(dirs, axis=1) < 1e-14
        dirs[small] = rng.standard_normal((int(small.sum()), NX))
        return np.atleast_2d(W.support_point(dirs))

    def advance(self, k: int, x_next: np.ndarray) -> None:
        if self.additive:
            x_next = x_next + self._additive(k, x_next)
        self.x = x_next
        self.e = x_next - self.x_nom[k + 1]
        g = self.tube.gauge(self.e)
        self.exits += g > 1.0 + 1e-9
        self.worst = max(self.worst, float(g.max()))
        if self.trace is not None:
            self.trace["x"].append(x_next)
            self.trace["gauge"].append(g)


def monte_carlo(scenario: Scenario, fp: FixedPoint, region: NominalRegion, *, runs: int = 500, seed: int = 0,
                delays: str = "random", disturbance: str = "random", x_nom=None, u_nom=None,
                record: bool = False) -> dict[str, Any]:
    """``runs`` nonlinear closed loops of the tube policy u = u_nom − K e in one batch.

    Plant: ``Plant.step`` (RK4) on all runs at once; e₀ = 0. Delays (actuator, newest-arrived
    rule of ``workbench.delay.channel``): 'none', 'random' d_k ~ U{0…d̄}, or 'adversarial' (per run and
    step, the admissible applied command — any of the last d̄ + 1 not older than the one in
    force — that maximises the next gauge). Additive w (paper-box model only): 'random' uniform
    in W_model, or 'adversarial' (the vertex along the outward normal of the block of E with the
    largest gauge at the successor). Counts, per step: exits (gauge > 1 + 1e-9) and every
    assumption of the certificate — Δu: |c_k − c_{k−1}| ≤ Δu_max (delay-induced model only; c_{−1} = 0,
    the zero input the channel applies before the first command arrives),
    nominal: x_nom in X_nom and u_nom in σ·U, input: |u_applied| ≤ u_max, region: (x, u_applied)
    inside the box R(E) the residual was proved on and, for the correlated bound, e_k ∈ E and
    δ = u_applied − c_k inside its box (``occupied_set``).

    The runs are one batched ``engine.Run`` stepped by ``run_lockstep``. ``record``: the result
    also holds the trajectories — 'x' (T+1, R, 12), 'u_applied' (T, R, 6), 'commands' c (R, T, 6),
    'applied_index' a_k (T, R) and 'gauge' of e_{k+1} (T, R).
    """

    d = design(scenario)
    plant = Plant.from_scenario(scenario)
    if x_nom is None:
        x_nom, u_nom, _, _, _ = nominal_policy(scenario, fp, region)
    additive = fp.model == "paper-box"
    dbar = scenario.delay_max if fp.model != "paper-box" else 0
    u_max = np.array(scenario.u_max)
    if fp.region_box is not None:
        boxes = fp.region_box
    else:
        boxes = region_boxes(scenario, region, fp.tube.extents(), fp.tube.consumption() / u_max)
    batch = _TubeBatch(plant=plant, tube=fp.tube, K=np.asarray(fp.K), x_nom=x_nom, u_nom=u_nom, runs=runs,
                       rng=np.random.default_rng([seed, 7]), W_model=disturbance_set(fp.model, scenario, d).set,
                       additive=additive, dbar=dbar, delays=delays, disturbance=disturbance,
                       du_max=np.array(scenario.du_max), u_max=u_max, boxes=boxes, Ts=scenario.Ts,
                       record=record, occupied=fp.occupied if fp.residual_form == "correlated" else None)
    run_lockstep(plant, [batch], scenario.Ts)
    T = batch.steps
    nom_x = int(np.sum(np.any(np.abs(x_nom[1:, ATT]) > region.attitude + 1e-9, axis=1)
                       | np.any(np.abs(x_nom[1:, RATE]) > region.rate + 1e-9, axis=1)))
    nom_u = int(np.sum(np.any(np.abs(u_nom) > region.input_fraction() * u_max + 1e-9, axis=1)))
    out = {"runs": runs, "steps": T, "delays": delays if dbar else "none (not in the model)",
           "disturbance": disturbance if additive else "none (not in the model)",
           "exit_steps": int(batch.exits.sum()), "runs_with_exit": int((batch.exits > 0).sum()),
           "worst_gauge": batch.worst, "du_violations": batch.du_viol, "input_violations": batch.input_viol,
           "region_violations": batch.region_viol, "nominal_violations": nom_x + nom_u,
           "run_steps": runs * T}
    if batch.trace is not None:
        out.update({key: np.array(v) for key, v in batch.trace.items()}, commands=batch.cmds)
    return out


# ------------------------------------------------------------------------------ benchmark

def bench_pareto_point(scenario: Scenario | None = None) -> dict[str, Any]:
    """One Pareto point: the per-axis co-design (``codesign_product``: six 2-D LMI line searches,
    identical axes solved once) and its exact per-block check, for the delay-induced model plus a
    residual box of the size the fixed point reaches, f = 0.3; target ≤ 2 s (a benchmark row)."""

    s = scenario or Scenario()
    d = design(s)
    W = add_box(disturbance_set("delay-induced", s, d).set,
                np.r_[[2.5e-3] * 3, [3e-3] * 3, [4.5e-3] * 3, [1e-9] * 3])
    t0 = time.perf_counter()
    tube, res = codesign_product(d.A, d.B, W, 0.3, np.array(s.u_max), np.array(s.x_max), blocks=AXIS_BLOCKS,
                                 K_ref=np.array(d.K))
    chk = exact_check_product(tube, np.asarray(d.A) - np.asarray(d.B) @ tube.K, W)
    dt = time.perf_counter() - t0
    solves = sum(r.solves for r in {id(r): r for r in res}.values())
    return {"case": f"pareto point (per-axis codesign f=0.3, delay-induced + residual, {solves} SDPs + exact "
                    f"check: {chk.verdict})", "value": dt, "target": 2.0, "unit": "s", "met": bool(dt <= 2.0)}


__all__ = ["BUDGET_RTOL", "F_GRID", "FRACTION_F_GRID", "FRACTION_REASONS", "FixedPoint", "FractionBracket",
           "FractionEvaluation", "MODELS", "NominalRegion", "bench_pareto_point", "evaluate_fraction", "export",
           "fixed_point", "largest_certified_fraction", "monte_carlo", "nominal_policy", "occupied_set", "pareto",
           "RESIDUAL_FORMS", "region_boxes", "region_search", "REGION_GRID", "scaled_disturbance"]
