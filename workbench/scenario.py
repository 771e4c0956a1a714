"""The scenario: every parameter of the paper's setup in one frozen, validated object.

Defaults are the paper's values where it states them (Sections III-B, VII) and documented
choices where it does not (see ``docs/paper_reading.md``); each unstated one says so in
``UNSTATED`` so reports can flag it. Construct with keyword overrides, ``Scenario(N=30)``,
derive with ``scenario.replace(mass=600.0)``, persist with ``to_toml`` / ``from_toml``.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import tomllib
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any, Literal

import numpy as np

from . import paper_values
from .state import NU, NX, STATE_NAMES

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


def size_limits_enabled() -> bool:
    return os.environ.get(SIZE_LIMITS_ENV, "").strip().lower() not in ("1", "true", "yes", "on")


def _check_size(name: str, value: int) -> None:
    limit = SIZE_LIMITS[name]
    if value > limit and size_limits_enabled():
        extra = ""
        if name == "N":
            gb = 8.0 * (value + 1) * NX * value * NU / 1e9
            extra = f" (the condensed QP alone would need ~{gb:.3g} GB)"
        raise ValueError(f"Scenario.{name}: {value} exceeds the size limit {limit}{extra}; "
                         f"set {SIZE_LIMITS_ENV}=1 in the environment to run it anyway")


@dataclass(frozen=True)
class Scenario:
    """Every parameter of the paper's setup (SI units, angles in rad).

    Attributes are validated on construction; a bad value raises ``ValueError`` naming the
    field and its allowed range.
    """

    # --- plant (Sec. III-A) ---
    mass: float = 500.0
    """Chaser mass m (kg). Unstated; from ‖B_v‖ ≈ Ts/m ≈ 4e-3."""
    inertia: tuple[tuple[float, float, float], ...] = ((100.0, 0, 0), (0, 100.0, 0), (0, 0, 100.0))
    """Inertia J (kg·m²), symmetric positive definite. Unstated; from ‖B_ω‖ ≈ Ts/J."""
    r_off: tuple[float, float, float] = (0.01, 0.01, 0.01)
    """Thruster offset (m): torque coupling τ_c = r_off × F_body. Unstated."""
    euler: str = "ZYX"
    """Euler convention: R(Θ) = Rz(ψ) Ry(θ) Rx(φ). Only ZYX is implemented."""

    # --- discretisation and integration (Sec. III-B) ---
    Ts: float = paper_values.TS
    """Sampling period (s)."""
    substeps: int = 20
    """Fixed-step RK4 sub-steps per sample (h = Ts/substeps)."""
    fd_step: float = 1e-5
    """Relative central finite-difference step for the Jacobians."""
    linearization: str = "target"
    """'target': the docking equilibrium at rest; 'x0': the paper's literal x0 (docs/paper_reading.md, item 1)."""

    # --- manoeuvre (Sec. II, III-B, VII) ---
    x0: tuple[float, ...] = PAPER_X0
    """Initial state (the paper's literal x0)."""
    x_ref: tuple[float, ...] = (0.0,) * NX
    """Reference: the docking equilibrium at the origin."""
    u_min: tuple[float, ...] = tuple(-u for u in paper_values.U_MAX)
    u_max: tuple[float, ...] = paper_values.U_MAX
    x_min: tuple[float, ...] = (-200.0,) * 3 + (-2.0,) * 3 + (-1.0,) * 3 + (-0.2,) * 3
    """State lower bounds. Unstated; inactive on the paper's manoeuvre."""
    x_max: tuple[float, ...] = (200.0,) * 3 + (2.0,) * 3 + (1.0,) * 3 + (0.2,) * 3
    sim_steps: int = 150
    """Closed-loop simulation length in samples (150 × 2 s = 300 s)."""

    # --- weights and synthesis (Sec. V, VII) ---
    N: int = paper_values.HORIZON
    """MPC horizon (steps)."""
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

    # --- delay and disturbance (Sec. II, VIII) ---
    delay_max: int = 3
    """Delay bound d̄ (samples)."""
    delay_channel: str = "actuator"
    delay_schedule: str = "random"
    delay_constant: int = 2
    """Delay used by the 'constant' schedule (the paper's Fig. 3 case)."""
    disturbance_model: str = "paper-box"
    du_max: tuple[float, ...] = (0.5, 0.5, 0.5, 0.05, 0.05, 0.05)
    """Bound on |u_k − u_{k−1}| per channel for the 'delay-induced' model (N, N·m)."""
    seed: int = 0
    allow_outside_state_box: bool = False
    """Accept x0 / x_ref outside [x_min, x_max] (an explicit override; otherwise an error)."""

    def __post_init__(self) -> None:
        set_ = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731  (frozen dataclass)
        set_("mass", _positive("mass", self.mass))
        J = _numbers("inertia", self.inertia)
        if J.shape != (3, 3):
            raise ValueError(f"Scenario.inertia: expected a 3x3 matrix, got shape {J.shape}")
        if not np.all(np.isfinite(J)):
            raise ValueError("Scenario.inertia: every entry must be finite (no NaN or inf)")
        if not np.allclose(J, J.T, rtol=1e-12, atol=1e-12 * max(1.0, np.abs(J).max())):
            raise ValueError("Scenario.inertia: must be symmetric (J = J^T)")
        if np.linalg.eigvalsh(J).min() <= 0:
            raise ValueError("Scenario.inertia: must be positive definite (all eigenvalues > 0)")
        set_("inertia", tuple(tuple(float(a) for a in row) for row in J))
        set_("r_off", _vec("r_off", self.r_off, 3))
        for name, choices in _CHOICES.items():
            if getattr(self, name) not in choices:
                raise ValueError(
                    f"Scenario.{name}: {getattr(self, name)!r} is not one of {list(choices)}"
                )
        set_("Ts", _positive("Ts", self.Ts))
        set_("substeps", _positive("substeps", self.substeps, integer=True, minimum=1, strict=False))
        set_("fd_step", _positive("fd_step", self.fd_step))
        set_("sim_steps", _positive("sim_steps", self.sim_steps, integer=True, minimum=1,
                                    strict=False))
        set_("N", _positive("N", self.N, integer=True, minimum=1, strict=False))
        set_("gramian_horizon", _positive("gramian_horizon", self.gramian_horizon, integer=True,
                                          strict=False))
        set_("gramian_eps", _positive("gramian_eps", self.gramian_eps, strict=False))
        set_("alpha_Q", _positive("alpha_Q", self.alpha_Q))
        set_("alpha_R", _positive("alpha_R", self.alpha_R))
        set_("x0", _vec("x0", self.x0, NX))
        set_("x_ref", _vec("x_ref", self.x_ref, NX))
        for lo_name, hi_name, n in (("u_min", "u_max", NU), ("x_min", "x_max", NX)):
            lo, hi = _vec(lo_name, getattr(self, lo_name), n), _vec(hi_name, getattr(self, hi_name), n)
            bad = [i for i in range(n) if not lo[i] < hi[i]]
            if bad:
                raise ValueError(
                    f"Scenario.{lo_name}: entry {bad[0]} ({lo[bad[0]]:g}) must be below "
                    f"{hi_name}[{bad[0]}] ({hi[bad[0]]:g})"
                )
            set_(lo_name, lo)
            set_(hi_name, hi)
        rw = _vec("r_weights", self.r_weights, NU)
        if min(rw) <= 0:
            raise ValueError("Scenario.r_weights: every entry must be > 0 (R must be positive definite)")
        set_("r_weights", rw)
        qb = _vec("q_bias", self.q_bias, 4)
        if min(qb) <= 0:
            raise ValueError("Scenario.q_bias: every entry must be > 0")
        set_("q_bias", qb)
        for name in ("pole_translation", "pole_rotation"):
            a, b = _vec(name, getattr(self, name), 2)
            if not math.hypot(a, b) < 1.0:
                raise ValueError(f"Scenario.{name}: |a ± bi| must be < 1 (a stable pole), got {a:g} ± {b:g}i")
            set_(name, (a, b))
        set_("delay_max", _positive("delay_max", self.delay_max, integer=True, strict=False))
        set_("delay_constant", _positive("delay_constant", self.delay_constant, integer=True,
                                         strict=False))
        du = _vec("du_max", self.du_max, NU)
        if min(du) < 0:
            raise ValueError("Scenario.du_max: every entry must be >= 0")
        set_("du_max", du)
        set_("seed", _positive("seed", self.seed, integer=True, strict=False))
        if self.delay_constant > self.delay_max:
            raise ValueError(f"Scenario.delay_constant: {self.delay_constant} exceeds delay_max = "
                             f"{self.delay_max} (the constant delay must lie within the bound)")
        for name in SIZE_LIMITS:
            _check_size(name, getattr(self, name))
        if not isinstance(self.allow_outside_state_box, (bool, np.bool_)):
            raise ValueError(f"Scenario.allow_outside_state_box: expected true or false, got "
                             f"{_short(self.allow_outside_state_box)}")
        set_("allow_outside_state_box", bool(self.allow_outside_state_box))
        if not self.allow_outside_state_box:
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

    def replace(self, **overrides: Any) -> "Scenario":
        """A copy with some fields replaced (validated again)."""
        unknown = set(overrides) - {f.name for f in fields(self)}
        if unknown:
            raise ValueError(f"Scenario has no field(s) {sorted(unknown)}")
        return dataclasses.replace(self, **overrides)

    def to_dict(self) -> dict[str, Any]:
        return {f.name: _plain(getattr(self, f.name)) for f in fields(self)}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> "Scenario":
        if not isinstance(data, dict):
            raise ValueError(f"Scenario: expected a table of fields, got {type(data).__name__}")
        unknown = set(data) - {f.name for f in fields(cls)}
        if unknown:
            raise ValueError(f"Scenario has no field(s) {sorted(unknown)}")
        return cls(**data)

    def to_toml_string(self, comments: bool = False) -> str:
        """One ``key = value`` line per field; with ``comments``, unstated parameters are marked."""
        lines = []
        for key, value in self.to_dict().items():
            line = f"{key} = {_toml_value(value)}"
            if comments and key in UNSTATED:
                line += f"  # unstated in the paper: {UNSTATED[key]}"
            lines.append(line)
        return "\n".join(lines) + "\n"

    def to_toml(self, path: str | Path) -> None:
        Path(path).write_text(self.to_toml_string())

    @classmethod
    def from_toml(cls, path: str | Path) -> "Scenario":
        return cls.from_dict(read_toml(path, "scenario file"))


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
        return json.dumps(value)  # a JSON string is a valid TOML basic string
    if isinstance(value, list):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise TypeError(f"cannot write {type(value).__name__} to TOML")


def _plain(value: Any) -> Any:
    if isinstance(value, tuple):
        return [_plain(v) for v in value]
    return value


def paper_scenario(**overrides: Any) -> Scenario:
    """The paper's scenario with optional keyword overrides."""
    return Scenario(**overrides)
