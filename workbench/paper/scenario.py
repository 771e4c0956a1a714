"""The scenario: every parameter of the paper's setup in one frozen, validated object of six parts.

Parts (each a frozen dataclass, validated on construction): ``plant`` (the chaser, RK4 and the
linearisation), ``synthesis`` (weights, calibration), ``disturbance`` (the model of W), ``delay``
(the channel), ``mpc`` (horizon, reference, boxes) and ``simulation`` (x0, length, seed).
Defaults are the paper's values where it states them (Sections III-B, VII) and documented
choices where it does not (see ``docs/paper_reading.md``); each unstated one says so in
``UNSTATED`` so reports can flag it. Construct with keyword overrides, ``Scenario(N=30)``,
derive with ``scenario.replace(mass=600.0)``, persist with ``to_toml`` / ``from_toml`` (one TOML
table per part). ``FLAT`` maps the flat names (files written before the parts, ``--set``, sweep
keys, ``scenario.mass``) to their part and field.
"""

from __future__ import annotations

import dataclasses
import math
import operator
import os
import tomllib
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any, ClassVar, Literal

import numpy as np

from .. import jsonio
from . import paper_values
from ..spacecraft.state import NU, NX, STATE_NAMES

#: The paper's literal initial state (Section III-B), SI units and rad.
PAPER_X0: tuple[float, ...] = paper_values.X0

LinearizationPoint = Literal["target", "x0"]
QBiasMode = Literal["calibrate-poles", "given"]
DelayChannel = Literal["actuator", "measurement"]
DelaySchedule = Literal["none", "constant", "random", "alternating"]
DisturbanceModel = Literal["paper-box", "delay-induced", "linearization-residual", "ellipsoidal"]

_CHOICES: dict[str, tuple[str, ...]] = {
    "euler": ("ZYX",),
    "linearization": ("target", "x0"),
    "q_bias_mode": ("calibrate-poles", "given"),
    "delay_channel": ("actuator", "measurement"),
    "delay_schedule": ("none", "constant", "random", "alternating"),
    "disturbance_model": ("paper-box", "delay-induced", "linearization-residual", "ellipsoidal"),
}

#: Parameters the paper does not state, with the reason for the default (docs/paper_reading.md, items 9-15).
UNSTATED: dict[str, str] = {
    "mass": "from ||B_v|| ~ Ts/m ~ 4e-3 (Sec. III-B)",
    "inertia": "isotropic 100 kg m^2, from ||B_w|| ~ Ts/J ~ 2e-2 (Sec. III-B)",
    "r_off": "order of a centimetre per axis, suggested by the 0.13 N m peak torque",
    "euler": "ZYX (yaw-pitch-roll) convention, not stated",
    "linearization": "target at rest; the paper's literal x0 contradicts its own 'at rest' text",
    "q_bias": "not stated; calibrated to the paper's closed-loop poles by default",
    "r_weights": "only cond(R) = 10 is stated; forces weighted 10x torques",
    "x_min": "state bounds not stated; generous box that is inactive on the paper's manoeuvre",
    "du_max": "bound on input change per step for the delay-induced disturbance model",
}


#: Size limits: a scenario beyond one is refused at once (the run would exhaust memory or take
#: hours). ``WORKBENCH_NO_SIZE_LIMITS=1`` in the environment lifts them.
SIZE_LIMITS: dict[str, int] = {
    "N": 1000,                 # condensed QP ~ 8·(N+1)·12·N·6 bytes: 0.58 GB at N = 1000
    "sim_steps": 100_000,      # one QP per step
    "substeps": 10_000,        # RK4 sub-steps per sample, x36 for the finite differences
    "gramian_horizon": 10_000,  # one 12x12 product per step, repeated by the pole calibration
    "delay_max": 100,          # delay buffers and the delay-induced disturbance set
}
SIZE_LIMITS_ENV = "WORKBENCH_NO_SIZE_LIMITS"

#: Physical ranges (lo, hi): a value outside is refused at once, naming the field and the range,
#: instead of failing deep inside (a Gramian that underflows, an RK4 step that overflows, a DARE
#: on a pair that looks unstabilisable). The limits are wide, from a 1 g, 1 mg·m² particle to a
#: 10,000 t station sampled at 0.1 ms to 17 min; ``WORKBENCH_NO_RANGE_LIMITS=1`` in the
#: environment lifts them (never positivity, finiteness, symmetry or definiteness).
RANGE_LIMITS: dict[str, tuple[float, float]] = {
    "Ts": (1e-4, 1e3),        # s
    "mass": (1e-3, 1e7),      # kg
    "fd_step": (0.0, 1e-2),   # relative; > 0 (strict) is checked as a positivity
    "inertia": (1e-6, 1e10),  # kg m^2: each principal moment (eigenvalue) and |J_ij|
}
#: Largest accepted condition number of the inertia (ratio of the principal moments).
INERTIA_MAX_CONDITION = 1e8
RANGE_LIMITS_ENV = "WORKBENCH_NO_RANGE_LIMITS"

#: Fields added after sweep keys were first published, with their defaults: a sweep key omits
#: them while they hold the default, so stored results keep their keys.
KEY_STABLE_DEFAULTS: dict[str, Any] = {"allow_outside_state_box": False}


def _short(value: Any, limit: int = 60) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _numbers(name: str, value: Any) -> np.ndarray:
    """``value`` as a float array; booleans, strings, tables and ragged nesting are errors that
    name the field (numpy would coerce or fail without saying which field)."""
    def walk(v: Any) -> None:
        if isinstance(v, (list, tuple, np.ndarray)):
            for item in v:
                walk(item)
        elif isinstance(v, (bool, np.bool_)) or not isinstance(
                v, (int, float, np.integer, np.floating)):
            kind = "a boolean" if isinstance(v, (bool, np.bool_)) else type(v).__name__
            where = "" if v is value else f" in {_short(value)}"
            raise ValueError(f"Scenario.{name}: expected numbers, got {kind} {_short(v)}{where}")

    walk(value)
    try:
        return np.array(value, dtype=float)
    except (ValueError, TypeError):
        raise ValueError(f"Scenario.{name}: a ragged array (rows of different lengths): "
                         f"{_short(value)}") from None


def _vec(name: str, value: Any, n: int) -> tuple[float, ...]:
    arr = _numbers(name, value)
    if arr.ndim != 1 or arr.size != n:
        got = ("a scalar" if arr.ndim == 0 else f"length {arr.size}" if arr.ndim == 1
               else f"an array of shape {arr.shape}")
        raise ValueError(f"Scenario.{name}: expected a vector of length {n}, got {got}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"Scenario.{name}: every entry must be finite (no NaN or inf)")
    return tuple(float(a) for a in arr)


def _positive(name: str, value: Any, *, integer: bool = False, minimum: float = 0.0,
              strict: bool = True) -> Any:
    if isinstance(value, (bool, np.bool_)):
        raise ValueError(f"Scenario.{name}: expected a number, got the boolean {value!r}")
    if isinstance(value, (str, bytes)):
        raise ValueError(f"Scenario.{name}: expected a number, got the string {_short(value)}")
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"Scenario.{name}: expected a number, got {_short(value)}") from None
    ok = math.isfinite(v) and (v > minimum if strict else v >= minimum)
    if integer and (not ok or v != int(v)):
        rel = ">" if strict else ">="
        raise ValueError(f"Scenario.{name}: expected an integer {rel} {minimum:g}, got {value!r}")
    if not ok:
        rel = ">" if strict else ">="
        raise ValueError(f"Scenario.{name}: must be finite and {rel} {minimum:g}, got {value!r}")
    return int(v) if integer else v


def _lifted(env: str) -> bool:
    """Whether the environment variable ``env`` lifts its limits (1, true, yes or on)."""
    return os.environ.get(env, "").strip().lower() in ("1", "true", "yes", "on")


def size_limits_enabled() -> bool:
    return not _lifted(SIZE_LIMITS_ENV)


def range_limits_enabled() -> bool:
    return not _lifted(RANGE_LIMITS_ENV)


def _check_range(name: str, value: float, what: str = "", unit: str = "") -> None:
    lo, hi = RANGE_LIMITS[name]
    if (value < lo or value > hi) and range_limits_enabled():
        left = "(" if lo == 0 else "["
        raise ValueError(f"Scenario.{name}: {what}{value:g}{unit} is outside the accepted range "
                         f"{left}{lo:g}, {hi:g}]{unit}; set {RANGE_LIMITS_ENV}=1 in the "
                         f"environment to run it anyway")


def _check_size(name: str, value: int) -> None:
    limit = SIZE_LIMITS[name]
    if value > limit and size_limits_enabled():
        extra = ""
        if name == "N":
            gb = 8.0 * (value + 1) * NX * value * NU / 1e9
            extra = f" (the condensed QP alone would need ~{gb:.3g} GB)"
        raise ValueError(f"Scenario.{name}: {value} exceeds the size limit {limit}{extra}; "
                         f"set {SIZE_LIMITS_ENV}=1 in the environment to run it anyway")


def _validate(name: str, value: Any) -> Any:
    """One field, by its flat name, validated and normalised (tuples of floats, ints)."""
    if name in _VECTORS:
        v = _vec(name, value, _VECTORS[name])
        if name == "r_weights" and min(v) <= 0:
            raise ValueError("Scenario.r_weights: every entry must be > 0 (R must be positive definite)")
        if name == "q_bias" and min(v) <= 0:
            raise ValueError("Scenario.q_bias: every entry must be > 0")
        if name == "du_max" and min(v) < 0:
            raise ValueError("Scenario.du_max: every entry must be >= 0")
        return v
    if name in _CHOICES:
        if value not in _CHOICES[name]:
            raise ValueError(f"Scenario.{name}: {value!r} is not one of {list(_CHOICES[name])}")
        return value
    if name in _NUMBERS:
        integer, minimum, strict = _NUMBERS[name]
        v = _positive(name, value, integer=integer, minimum=minimum, strict=strict)
        if name in SIZE_LIMITS:
            _check_size(name, v)
        if name in RANGE_LIMITS:
            _check_range(name, v, unit=_UNITS.get(name, ""))
        return v
    if name == "inertia":
        J = _numbers("inertia", value)
        if J.shape != (3, 3):
            raise ValueError(f"Scenario.inertia: expected a 3x3 matrix, got shape {J.shape}")
        if not np.all(np.isfinite(J)):
            raise ValueError("Scenario.inertia: every entry must be finite (no NaN or inf)")
        if not np.allclose(J, J.T, rtol=1e-12, atol=1e-12 * np.abs(J).max()):
            raise ValueError("Scenario.inertia: must be symmetric (J = J^T)")
        lam = np.linalg.eigvalsh(0.5 * (J + J.T))
        if lam.min() <= 0:
            raise ValueError(f"Scenario.inertia: must be positive definite (all eigenvalues > 0), "
                             f"got principal moments {', '.join(f'{x:.3g}' for x in lam)}")
        big = float(np.abs(J).max())
        _check_range("inertia", big, "the largest entry |J_ij| = ", " kg m^2")
        _check_range("inertia", float(lam.min()), "the smallest principal moment ", " kg m^2")
        _check_range("inertia", float(lam.max()), "the largest principal moment ", " kg m^2")
        if lam[2] > (lam[0] + lam[1]) * (1 + 1e-9):
            raise ValueError(f"Scenario.inertia: principal moments {', '.join(f'{x:.3g}' for x in lam)} "
                             f"violate the triangle inequality J_3 <= J_1 + J_2 that holds for "
                             f"every rigid body")
        if lam.max() > INERTIA_MAX_CONDITION * lam.min() and range_limits_enabled():
            raise ValueError(f"Scenario.inertia: condition number {lam.max() / lam.min():.3g} "
                             f"(largest / smallest principal moment) exceeds "
                             f"{INERTIA_MAX_CONDITION:g}; set {RANGE_LIMITS_ENV}=1 in the "
                             f"environment to run it anyway")
        return tuple(tuple(float(a) for a in row) for row in J)
    if name in ("pole_translation", "pole_rotation"):
        a, b = _vec(name, value, 2)
        if not math.hypot(a, b) < 1.0:
            raise ValueError(f"Scenario.{name}: |a ± bi| must be < 1 (a stable pole), got {a:g} ± {b:g}i")
        return (a, b)
    if name == "allow_outside_state_box":
        if not isinstance(value, (bool, np.bool_)):
            raise ValueError(f"Scenario.allow_outside_state_box: expected true or false, got {_short(value)}")
        return bool(value)
    raise AssertionError(name)  # every field of FLAT is one of the kinds above


_VECTORS = {"r_off": 3, "x0": NX, "x_ref": NX, "u_min": NU, "u_max": NU, "x_min": NX, "x_max": NX,
            "r_weights": NU, "q_bias": 4, "du_max": NU}
#: name -> (integer, minimum, strict)
_NUMBERS = {"mass": (False, 0.0, True), "Ts": (False, 0.0, True), "substeps": (True, 1, False),
            "fd_step": (False, 0.0, True), "sim_steps": (True, 1, False), "N": (True, 1, False),
            "gramian_horizon": (True, 0.0, False), "gramian_eps": (False, 0.0, False),
            "alpha_Q": (False, 0.0, True), "alpha_R": (False, 0.0, True),
            "delay_max": (True, 0.0, False), "delay_constant": (True, 0.0, False),
            "seed": (True, 0.0, False)}
_UNITS = {"Ts": " s", "mass": " kg"}


class _Part:
    """A configuration part: a frozen dataclass whose fields are validated on construction."""

    def __post_init__(self) -> None:
        for f in fields(self):
            object.__setattr__(self, f.name, _validate(_FLAT_NAME[(self.PART, f.name)], getattr(self, f.name)))
        for lo_name, hi_name in _ORDERED.get(self.PART, ()):
            lo, hi = getattr(self, lo_name), getattr(self, hi_name)
            bad = [i for i in range(len(lo)) if not lo[i] < hi[i]]
            if bad:
                i = bad[0]
                raise ValueError(f"Scenario.{_FLAT_NAME[(self.PART, lo_name)]}: entry {i} ({lo[i]:g}) must be "
                                 f"below {_FLAT_NAME[(self.PART, hi_name)]}[{i}] ({hi[i]:g})")

    def replace(self, **overrides: Any):
        """A copy with some fields replaced (validated again)."""
        unknown = set(overrides) - {f.name for f in fields(self)}
        if unknown:
            raise ValueError(f"{type(self).__name__} has no field(s) {sorted(unknown)}")
        return dataclasses.replace(self, **overrides)


@dataclass(frozen=True)
class PlantConfig(_Part):
    """The chaser, its integration and its linearisation (Sec. III; SI units, rad)."""

    PART: ClassVar[str] = "plant"
    mass: float = 500.0
    """Chaser mass m (kg), accepted in [1e-3, 1e7] kg (``RANGE_LIMITS``). Unstated; from
    ‖B_v‖ ≈ Ts/m ≈ 4e-3."""
    inertia: tuple[tuple[float, float, float], ...] = ((100.0, 0, 0), (0, 100.0, 0), (0, 0, 100.0))
    """Inertia J (kg·m²), symmetric positive definite with principal moments that satisfy the
    triangle inequality J_3 ≤ J_1 + J_2 (every rigid body does); each principal moment and each
    |J_ij| in [1e-6, 1e10] kg·m², condition number (largest / smallest principal moment) ≤ 1e8
    (``RANGE_LIMITS``, ``INERTIA_MAX_CONDITION``). Unstated; from ‖B_ω‖ ≈ Ts/J."""
    r_off: tuple[float, float, float] = (0.01, 0.01, 0.01)
    """Thruster offset (m): torque coupling τ_c = r_off × F_body. Unstated."""
    euler: str = "ZYX"
    """Euler convention: R(Θ) = Rz(ψ) Ry(θ) Rx(φ). Only ZYX is implemented."""
    Ts: float = paper_values.TS
    """Sampling period (s), accepted in [1e-4, 1e3] s (``RANGE_LIMITS``)."""
    substeps: int = 20
    """Fixed-step RK4 sub-steps per sample (h = Ts/substeps)."""
    fd_step: float = 1e-5
    """Relative central finite-difference step for the Jacobians, accepted in (0, 1e-2]
    (``RANGE_LIMITS``: a larger step measures the nonlinearity, not the derivative)."""
    linearization: str = "target"
    """'target': the docking equilibrium at rest; 'x0': the paper's literal x0 (docs/paper_reading.md, item 1)."""


@dataclass(frozen=True)
class SynthesisConfig(_Part):
    """Weights and LQR synthesis (Sec. V, VII)."""

    PART: ClassVar[str] = "synthesis"
    alpha_Q: float = paper_values.ALPHA["Q"]
    alpha_R: float = paper_values.ALPHA["R"]
    r_weights: tuple[float, ...] = (10.0, 10.0, 10.0, 1.0, 1.0, 1.0)
    """Diagonal of R before α_R; cond(R) = 10 as in Table II."""
    q_bias_mode: str = "calibrate-poles"
    """'calibrate-poles': fit Q_bias to the paper's poles (a named step); 'given': use q_bias."""
    q_bias: tuple[float, float, float, float] = (1.0, 1.0, 1.0, 1.0)
    """Q_bias per group (position, velocity, attitude, rate); initial guess when calibrating."""
    pole_translation: tuple[float, float] = paper_values.POLES["translation"]
    """Target closed-loop pole a ± bi for the translational pairs (Sec. VII)."""
    pole_rotation: tuple[float, float] = paper_values.POLES["rotation"]
    """Target closed-loop pole a ± bi for the rotational pairs (Sec. VII)."""
    gramian_horizon: int = 0
    """Steps of the finite-horizon Gramian; 0 means the MPC horizon N (docs/paper_reading.md, item 2)."""
    gramian_eps: float = 1e-9
    """Regularisation ε in S = diag(1/√(diag W_c + ε))."""


@dataclass(frozen=True)
class DisturbanceConfig(_Part):
    """The disturbance model W of the error dynamics (Sec. II, VIII)."""

    PART: ClassVar[str] = "disturbance"
    model: str = "paper-box"
    du_max: tuple[float, ...] = (0.5, 0.5, 0.5, 0.05, 0.05, 0.05)
    """Bound on |u_k − u_{k−1}| per channel for the 'delay-induced' model (N, N·m)."""


#: The paper's constant delay (Fig. 3), in samples: the default of ``delay_constant`` while the
#: bound ``delay_max`` allows it.
DEFAULT_DELAY_CONSTANT = 2


def default_delay_constant(delay_max: int) -> int:
    """The default ``delay_constant`` for a bound: min(2, delay_max)."""
    return min(DEFAULT_DELAY_CONSTANT, int(delay_max))


@dataclass(frozen=True)
class DelayConfig(_Part):
    """The delay channel (Sec. II, VIII): bound d̄ (samples), where it acts, and its schedule."""

    PART: ClassVar[str] = "delay"
    max: int = 3
    """Delay bound d̄ (samples)."""
    channel: str = "actuator"
    schedule: str = "random"
    constant: int | None = None
    """Delay used by the 'constant' schedule (the paper's Fig. 3 case) and by the paper's
    constant-delay case whatever the schedule; within [0, max]. Default (None): the paper's
    d = 2, or ``max`` when the bound is below 2 (``DEFAULT_DELAY_CONSTANT``), so that
    ``delay_max = 1`` alone is a valid scenario. The default moves with the bound: replacing
    ``max`` re-derives a constant that holds its default value."""

    def __post_init__(self) -> None:
        if self.constant is None:
            object.__setattr__(self, "constant", default_delay_constant(_validate("delay_max", self.max)))
        super().__post_init__()
        if self.constant > self.max:
            raise ValueError(f"Scenario.delay_constant: {self.constant} exceeds delay_max = {self.max} "
                             f"(the constant delay must lie within the bound)")

    def replace(self, **overrides: Any):
        """A copy with some fields replaced; a new ``max`` carries a default ``constant`` along."""
        if "max" in overrides and "constant" not in overrides \
                and self.constant == default_delay_constant(self.max):
            overrides = {**overrides, "constant": None}
        return super().replace(**overrides)


@dataclass(frozen=True)
class MPCConfig(_Part):
    """The MPC problem (Sec. IV, VII): horizon, reference and the state and input boxes."""

    PART: ClassVar[str] = "mpc"
    x_ref: tuple[float, ...] = (0.0,) * NX
    """Reference: the docking equilibrium at the origin."""
    u_min: tuple[float, ...] = tuple(-u for u in paper_values.U_MAX)
    u_max: tuple[float, ...] = paper_values.U_MAX
    x_min: tuple[float, ...] = (-200.0,) * 3 + (-2.0,) * 3 + (-1.0,) * 3 + (-0.2,) * 3
    """State lower bounds. Unstated; inactive on the paper's manoeuvre."""
    x_max: tuple[float, ...] = (200.0,) * 3 + (2.0,) * 3 + (1.0,) * 3 + (0.2,) * 3
    N: int = paper_values.HORIZON
    """MPC horizon (steps)."""


@dataclass(frozen=True)
class SimulationConfig(_Part):
    """The manoeuvre and the closed-loop run (Sec. III-B, VII)."""

    PART: ClassVar[str] = "simulation"
    x0: tuple[float, ...] = PAPER_X0
    """Initial state (the paper's literal x0)."""
    sim_steps: int = 150
    """Closed-loop simulation length in samples (150 × 2 s = 300 s)."""
    seed: int = 0
    allow_outside_state_box: bool = False
    """Accept x0 / x_ref outside [x_min, x_max] (an explicit override; otherwise an error)."""


#: The parts of a scenario, in order.
PARTS: dict[str, type] = {"plant": PlantConfig, "synthesis": SynthesisConfig, "disturbance": DisturbanceConfig,
                          "delay": DelayConfig, "mpc": MPCConfig, "simulation": SimulationConfig}

#: The flat names (scenario files written before the nested layout, ``--set``, sweep grids and
#: keys, attribute access ``scenario.mass``) and the (part, field) each one means. The order is
#: that of the flat layout, so flat dictionaries and the sweep keys hashed from them are unchanged.
FLAT: dict[str, tuple[str, str]] = {
    "mass": ("plant", "mass"), "inertia": ("plant", "inertia"), "r_off": ("plant", "r_off"),
    "euler": ("plant", "euler"), "Ts": ("plant", "Ts"), "substeps": ("plant", "substeps"),
    "fd_step": ("plant", "fd_step"), "linearization": ("plant", "linearization"),
    "x0": ("simulation", "x0"), "x_ref": ("mpc", "x_ref"), "u_min": ("mpc", "u_min"),
    "u_max": ("mpc", "u_max"), "x_min": ("mpc", "x_min"), "x_max": ("mpc", "x_max"),
    "sim_steps": ("simulation", "sim_steps"), "N": ("mpc", "N"),
    "alpha_Q": ("synthesis", "alpha_Q"), "alpha_R": ("synthesis", "alpha_R"),
    "r_weights": ("synthesis", "r_weights"), "q_bias_mode": ("synthesis", "q_bias_mode"),
    "q_bias": ("synthesis", "q_bias"), "pole_translation": ("synthesis", "pole_translation"),
    "pole_rotation": ("synthesis", "pole_rotation"), "gramian_horizon": ("synthesis", "gramian_horizon"),
    "gramian_eps": ("synthesis", "gramian_eps"),
    "delay_max": ("delay", "max"), "delay_channel": ("delay", "channel"),
    "delay_schedule": ("delay", "schedule"), "delay_constant": ("delay", "constant"),
    "disturbance_model": ("disturbance", "model"), "du_max": ("disturbance", "du_max"),
    "seed": ("simulation", "seed"), "allow_outside_state_box": ("simulation", "allow_outside_state_box"),
}
_FLAT_NAME = {v: k for k, v in FLAT.items()}
_ORDERED = {"mpc": (("u_min", "u_max"), ("x_min", "x_max"))}


def _flat_key(key: str) -> str:
    """A flat name, or ``part.field`` (the nested name) mapped to its flat name."""
    if key in FLAT:
        return key
    part, _, name = key.partition(".")
    if (part, name) in _FLAT_NAME:
        return _FLAT_NAME[(part, name)]
    raise ValueError(f"Scenario has no field(s) {[key]}")


@dataclass(frozen=True, init=False)
class Scenario:
    """Every parameter of the paper's setup (SI units, angles in rad), in six typed parts.

    ``Scenario(N=30)`` and ``scenario.replace(mass=600.0)`` take the flat names of ``FLAT`` (or
    ``"plant.mass"``-style nested ones); ``Scenario(plant=PlantConfig(...))`` takes whole parts.
    ``scenario.mass`` reads ``scenario.plant.mass``. Values are validated on construction; a bad
    value raises ``ValueError`` naming the field and its allowed range.
    """

    plant: PlantConfig
    synthesis: SynthesisConfig
    disturbance: DisturbanceConfig
    delay: DelayConfig
    mpc: MPCConfig
    simulation: SimulationConfig

    def __init__(self, plant: PlantConfig | None = None, synthesis: SynthesisConfig | None = None,
                 disturbance: DisturbanceConfig | None = None, delay: DelayConfig | None = None,
                 mpc: MPCConfig | None = None, simulation: SimulationConfig | None = None,
                 **flat: Any) -> None:
        given = {"plant": plant, "synthesis": synthesis, "disturbance": disturbance, "delay": delay,
                 "mpc": mpc, "simulation": simulation}
        unknown = set(flat) - set(FLAT)
        if unknown:
            raise ValueError(f"Scenario has no field(s) {sorted(unknown)}")
        for name, cls in PARTS.items():
            part = given[name]
            over = {FLAT[k][1]: v for k, v in flat.items() if FLAT[k][0] == name}
            if part is None:
                part = cls(**over)
            elif isinstance(part, cls):
                part = part.replace(**over) if over else part
            else:
                raise ValueError(f"Scenario.{name}: expected a {cls.__name__}, got {type(part).__name__}")
            object.__setattr__(self, name, part)
        self._check_state_box()

    def _check_state_box(self) -> None:
        if self.allow_outside_state_box:
            return
        for name in ("x0", "x_ref"):
            v = getattr(self, name)
            out = [i for i in range(NX) if not self.x_min[i] <= v[i] <= self.x_max[i]]
            if out:
                i = out[0]
                raise ValueError(
                    f"Scenario.{name}: entry {i} ({STATE_NAMES[i]}) = {v[i]:g} is outside the "
                    f"state box [{self.x_min[i]:g}, {self.x_max[i]:g}] ({len(out)} of {NX} "
                    f"entries outside); widen x_min/x_max, or set allow_outside_state_box = "
                    f"true to accept it (recorded in the output)")


    # --- convenience views (numpy copies; the scenario itself stays immutable) ---
    @property
    def J(self) -> np.ndarray:
        return np.array(self.inertia)

    @property
    def R_weight(self) -> np.ndarray:
        """Input weight R = α_R diag(r_weights)."""
        return self.alpha_R * np.diag(self.r_weights)

    @property
    def gramian_steps(self) -> int:
        return self.gramian_horizon or self.N

    @property
    def decision_variables(self) -> int:
        """QP size counting the initial state as a variable: N·n_u + (N+1)·n_x."""
        return self.N * NU + (self.N + 1) * NX

    def parts(self) -> dict[str, Any]:
        """The six parts by name (``PARTS`` order)."""
        return {name: getattr(self, name) for name in PARTS}

    def replace(self, **overrides: Any) -> "Scenario":
        """A copy with some fields replaced: flat names (``FLAT``), ``part.field`` names or whole
        parts; validated again."""
        parts = {k: overrides.pop(k) for k in list(overrides) if k in PARTS}
        unknown = [k for k in overrides if k not in FLAT and (*k.partition(".")[::2],) not in _FLAT_NAME]
        if unknown:
            raise ValueError(f"Scenario has no field(s) {sorted(unknown)}")
        flat = {_flat_key(k): v for k, v in overrides.items()}
        return Scenario(**{**self.parts(), **parts}, **flat)

    def to_dict(self) -> dict[str, Any]:
        """The flat layout (``FLAT`` names and order, plain lists): what sweep keys are hashed from."""
        return {name: _plain(getattr(self, name)) for name in FLAT}

    def to_nested_dict(self) -> dict[str, dict[str, Any]]:
        """``{part: {field: value}}``, the layout of scenario files."""
        return {name: {f.name: _plain(getattr(part, f.name)) for f in fields(part)}
                for name, part in self.parts().items()}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> "Scenario":
        """A scenario from the nested layout (``{part: {field: value}}``), from the flat layout of
        files written before it (the names of ``FLAT``), or from both mixed."""
        if not isinstance(data, dict):
            raise ValueError(f"Scenario: expected a table of fields, got {type(data).__name__}")
        flat, unknown = {}, []
        for key, value in data.items():
            if key in PARTS:
                if not isinstance(value, dict):
                    raise ValueError(f"Scenario.{key}: expected a table of fields, got {type(value).__name__}")
                for name, v in value.items():
                    if (key, name) in _FLAT_NAME:
                        flat[_FLAT_NAME[(key, name)]] = v
                    else:
                        unknown.append(f"{key}.{name}")
            elif key in FLAT:
                flat[key] = value
            else:
                unknown.append(key)
        if unknown:
            raise ValueError(f"Scenario has no field(s) {sorted(unknown)}")
        return cls(**flat)

    def to_toml_string(self, comments: bool = False) -> str:
        """One ``[part]`` table per part; with ``comments``, unstated parameters are marked."""
        lines = []
        for name, values in self.to_nested_dict().items():
            lines.append(f"[{name}]")
            for key, value in values.items():
                line = f"{key} = {_toml_value(value)}"
                flat = _FLAT_NAME[(name, key)]
                if comments and flat in UNSTATED:
                    line += f"  # unstated in the paper: {UNSTATED[flat]}"
                lines.append(line)
            lines.append("")
        return "\n".join(lines)

    def to_toml(self, path: str | Path) -> None:
        Path(path).write_text(self.to_toml_string())

    @classmethod
    def from_toml(cls, path: str | Path) -> "Scenario":
        return cls.from_dict(read_toml(path, "scenario file"))


for _name, (_part, _field) in FLAT.items():  # scenario.mass reads scenario.plant.mass
    setattr(Scenario, _name, property(operator.attrgetter(f"{_part}.{_field}"),
                                      doc=f"``{_part}.{_field}`` under its flat name."))


def read_toml(path: str | Path, what: str = "TOML file") -> dict[str, Any]:
    """A TOML file as a dict; unreadable, non-UTF-8 or malformed files are a ``ValueError``
    that names the file."""
    try:
        with open(path, "rb") as fh:
            return tomllib.load(fh)
    except UnicodeDecodeError as exc:
        raise ValueError(f"{what} {str(path)!r}: not UTF-8 text (byte {exc.start}: "
                         f"{exc.reason}); save it as UTF-8 TOML") from None
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{what} {str(path)!r}: not valid TOML ({exc})") from None
    except IsADirectoryError:
        raise ValueError(f"{what} {str(path)!r}: is a directory, not a file") from None
    except OSError as exc:
        raise ValueError(f"{what} {str(path)!r}: cannot be read ({exc.strerror or exc})") from None


def _toml_value(value: Any) -> str:
    """Inline TOML for the scenario's value types (numbers, strings, nested lists)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(value)
    if isinstance(value, str):
        return jsonio.dumps(value)  # a JSON string is a valid TOML basic string
    if isinstance(value, list):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise TypeError(f"cannot write {type(value).__name__} to TOML")


def _plain(value: Any) -> Any:
    if isinstance(value, tuple):
        return [_plain(v) for v in value]
    return value
