"""Named disturbance models for the error dynamics e⁺ = A_cl e + w, each a set W in state units.

* ``paper-box``: the box w̄ of Table I as printed (ranges 0.051–0.052 for p and v, 0.060–0.083 for
  Θ and ω). Readings: which end of each range (``end``) and whether the angular values are deg
  and deg/s (``angle_unit='deg'``, converted to rad) or already rad.
* ``delay-induced``: with the plant receiving u_{k−d}, x⁺ = Ax + Bu_k + B(u_{k−d} − u_k), so
  w = B(u_{k−d} − u_k) with |u_{k−d} − u_k| ≤ min(d̄·Δu_max, u_max − u_min) per channel: the
  zonotope B·box. It has rank 6 in R¹², so no interior.
* ``linearization-residual``: r = Φ(x, u) − [A(x − x̄) + B(u − ū) + Φ(x̄, ū)] sampled over a
  stated region; the box of the largest |r_i| seen (a sampled estimate, reported with its count).
* ``ellipsoidal``: {w : wᵀ diag(w̄²)⁻¹ w ≤ 1}, the paper's W = diag(w̄²) read as an ellipsoid
  (``fit='inscribed'``, a smaller class than the box) or its √n-scaled outer ellipsoid
  (``fit='outer'``, which contains the box).
"""

from __future__ import annotations

import copy
import hashlib
from collections import OrderedDict
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from ..sets import Box, ConvexSet, Ellipsoid, Zonotope
from . import paper_values
from .nominal import nominal_model
from ..spacecraft.plant import Plant
from .scenario import Scenario
from ..spacecraft.state import ATT, NU, NX, POS, RATE, VEL

DISTURBANCE_MODELS: tuple[str, ...] = ("paper-box", "delay-induced", "linearization-residual",
                                       "ellipsoidal")

#: Table I w̄ ranges as printed, per group (position, velocity, attitude, rate).
PAPER_WBAR_RANGES: dict[str, tuple[float, float]] = paper_values.WBAR_RANGES


@dataclass(frozen=True)
class DisturbanceModel:
    """A disturbance set W ⊂ R¹² (state units: m, m/s, rad, rad/s) and how it was made."""

    name: str
    set: ConvexSet
    params: dict[str, Any] = field(default_factory=dict)
    description: str = ""

    @property
    def half_widths(self) -> np.ndarray:
        """w̄: half-widths of the interval hull of W (what a box method sees)."""
        return self.set.extents()


def paper_wbar(end: str = "upper", angle_unit: str = "deg") -> np.ndarray:
    """The Table I w̄ per state (12,), in m, m/s, rad, rad/s, for one reading of the ranges."""
    pick = {"lower": 0, "upper": 1}
    if end not in ("lower", "upper", "mid"):
        raise ValueError(f"paper_wbar: end must be 'lower', 'upper' or 'mid', got {end!r}")
    if angle_unit not in ("deg", "rad"):
        raise ValueError(f"paper_wbar: angle_unit must be 'deg' or 'rad', got {angle_unit!r}")
    w = np.empty(NX)
    for (group, (lo, hi)), sl in zip(PAPER_WBAR_RANGES.items(), (POS, VEL, ATT, RATE)):
        w[sl] = 0.5 * (lo + hi) if end == "mid" else (lo, hi)[pick[end]]
    if angle_unit == "deg":
        w[6:] = np.deg2rad(w[6:])
    return w


def _paper_box(scenario: Scenario, end: str = "upper", angle_unit: str = "deg") -> DisturbanceModel:
    w = paper_wbar(end, angle_unit)
    return DisturbanceModel(
        "paper-box", Box.symmetric(w), {"end": end, "angle_unit": angle_unit, "wbar": w.tolist()},
        f"Table I w̄ as printed ({end} end of each range; attitude and rate values read in "
        f"{angle_unit}{' and converted to rad' if angle_unit == 'deg' else ''})")


def _delay_induced(scenario: Scenario, design=None) -> DisturbanceModel:
    B = np.asarray(design.B if design is not None else nominal_model(scenario).B)
    d = scenario.delay_max
    du = np.minimum(d * np.asarray(scenario.du_max), np.asarray(scenario.u_max) - np.asarray(scenario.u_min))
    W = Zonotope(G=B @ np.diag(du))
    return DisturbanceModel(
        "delay-induced", W, {"delay_max": d, "du_max": list(scenario.du_max), "du_bound": du.tolist(),
                             "rank": int(np.linalg.matrix_rank(B @ np.diag(du))) if np.any(du) else 0},
        f"w = B(u_(k-d) - u_k), d <= {d}, |u_k - u_(k-1)| <= du_max: zonotope B·box (rank <= {NU}, "
        "no interior in R^12)")


#: The last few residual models, keyed by everything they are computed from (``_residual_key``):
#: ``workbench certificates`` asks for the model once per certificate, and each costs 4096
#: plant steps.
_RESIDUALS: "OrderedDict[tuple, DisturbanceModel]" = OrderedDict()
_RESIDUALS_KEPT = 4


def _residual_key(scenario: Scenario, model, samples, seed, region) -> tuple:
    arrays = hashlib.sha256()
    for a in (model.x_op, model.u_op, model.A, model.B, model.x_next_op):
        a = np.ascontiguousarray(np.asarray(a, float))
        arrays.update(f"{a.shape}".encode() + a.tobytes())
    return (scenario, samples, seed, repr(sorted((region or {}).items())), arrays.hexdigest())


def _residual(scenario: Scenario, design=None, samples: int = 4096, seed: int | None = None,
              region: dict[str, float] | None = None) -> DisturbanceModel:
    model = design.model if design is not None else nominal_model(scenario)
    key = _residual_key(scenario, model, samples, seed, region)
    if key in _RESIDUALS:
        _RESIDUALS.move_to_end(key)
        hit = _RESIDUALS[key]
        return replace(hit, params=copy.deepcopy(hit.params))  # callers may edit their params
    out = _residual_model(scenario, model, samples, seed, region)
    _RESIDUALS[key] = replace(out, params=copy.deepcopy(out.params))
    while len(_RESIDUALS) > _RESIDUALS_KEPT:
        _RESIDUALS.popitem(last=False)
    return out


def _residual_model(scenario: Scenario, model, samples: int, seed: int | None,
                    region: dict[str, float] | None) -> DisturbanceModel:
    reg = {"position": 10.0, "velocity": 0.1, "attitude": 0.1, "rate": 0.01, "input_fraction": 1.0}
    reg.update(region or {})
    if samples < 1:
        raise ValueError(f"linearization-residual: samples must be >= 1, got {samples}")
    rng = np.random.default_rng(scenario.seed if seed is None else seed)
    half = np.repeat([reg["position"], reg["velocity"], reg["attitude"], reg["rate"]], 3)
    x = np.asarray(model.x_op) + rng.uniform(-1.0, 1.0, (samples, NX)) * half
    u_lo, u_hi = np.asarray(scenario.u_min), np.asarray(scenario.u_max)
    mid, rad = 0.5 * (u_lo + u_hi), 0.5 * (u_hi - u_lo) * reg["input_fraction"]
    u = mid + rng.uniform(-1.0, 1.0, (samples, NU)) * rad
    plant = Plant.from_scenario(scenario)
    nxt = plant.step(x, u, scenario.Ts)
    lin = (x - model.x_op) @ np.asarray(model.A).T + (u - model.u_op) @ np.asarray(model.B).T + model.x_next_op
    r = nxt - lin
    bound = np.abs(r).max(axis=0)
    return DisturbanceModel(
        "linearization-residual", Box.symmetric(bound),
        {"samples": samples, "seed": int(scenario.seed if seed is None else seed), "region": reg,
         "max_abs_residual": bound.tolist()},
        f"box of the largest one-step residual of the RK4 plant vs its linearisation over "
        f"{samples} uniform samples (|p|<={reg['position']} m, |v|<={reg['velocity']} m/s, "
        f"|Θ|<={reg['attitude']} rad, |ω|<={reg['rate']} rad/s, u in {reg['input_fraction']:g}·U); "
        "a sampled estimate, not a proven bound")


def _ellipsoidal(scenario: Scenario, fit: str = "inscribed", end: str = "upper",
                 angle_unit: str = "deg") -> DisturbanceModel:
    if fit not in ("inscribed", "outer"):
        raise ValueError(f"ellipsoidal: fit must be 'inscribed' or 'outer', got {fit!r}")
    w = paper_wbar(end, angle_unit)
    scale = 1.0 if fit == "inscribed" else float(NX)
    return DisturbanceModel(
        "ellipsoidal", Ellipsoid(Q=scale * np.diag(w**2)), {"fit": fit, "end": end, "angle_unit": angle_unit},
        "wᵀdiag(w̄²)⁻¹w <= 1, the paper's W = diag(w̄²) read as an ellipsoid (inscribed in the box)"
        if fit == "inscribed" else "the √12-scaled ellipsoid through the corners of the paper box (contains it)")


def disturbance_set(name: str | None, scenario: Scenario, design=None, **options: Any) -> DisturbanceModel:
    """The disturbance model ``name`` (default: ``scenario.disturbance_model``) in state units.

    ``options`` are passed to the model: ``end``/``angle_unit`` (paper-box, ellipsoidal), ``fit``
    (ellipsoidal), ``samples``/``seed``/``region`` (linearization-residual).
    """
    name = scenario.disturbance_model if name is None else name
    builders = {"paper-box": _paper_box, "delay-induced": _delay_induced,
                "linearization-residual": _residual, "ellipsoidal": _ellipsoidal}
    if name not in builders:
        raise ValueError(f"disturbance model {name!r} is not one of {list(DISTURBANCE_MODELS)}")
    if name in ("delay-induced", "linearization-residual"):
        options.setdefault("design", design)
    try:
        return builders[name](scenario, **options)
    except TypeError as exc:
        raise ValueError(f"disturbance model {name!r}: bad option ({exc})") from None


__all__ = ["DISTURBANCE_MODELS", "DisturbanceModel", "PAPER_WBAR_RANGES", "disturbance_set", "paper_wbar"]
