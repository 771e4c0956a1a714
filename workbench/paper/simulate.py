"""Closed loop of an MPC controller on the nonlinear 6-DOF plant through a delay channel.

One step k (k = 0 … T−1, T = ``scenario.sim_steps``, t_k = k·Ts):

    y_k   = x_k, or x_{m_k} under measurement delay            (``workbench.delay.channel``)
    x̂_k   = y_k, or the predictor's propagation of y_k through the known inputs
    c_k   = controller(x̂_k)                                     (nominal or Tube-MPC)
    u_k   = c_k, or the command in force under actuator delay
    x_k+1 = Φ(x_k, u_k) + w_k                                  (RK4 on eqs. (1)–(4))

w_k is an optional additive disturbance, i.i.d. points of a set W (an explicit box, or a named
disturbance model of ``workbench.paper.disturbances``), from its own seeded stream. Delays act only here;
the prediction model is never edited. Every random draw comes from ``scenario.seed``, so a run
is bit-for-bit repeatable (except the wall-clock ``solve_time`` column).

A solver failure never stops the run: the status is recorded in the table and the controller's
documented fallback (shifted previous plan, else the ancillary law clipped to the input bounds)
is applied. The returned ``SimResult.frame`` has one row per sample k = 0 … T (inputs NaN on
the last row, which only carries x_T).

**Premises of the tube's own certificate, one column each** (``TUBE_PREMISES``). The tube's set E
is proved RPI for e⁺ = A_cl e + w, w ∈ W (A_cl = A − BK with the design's nominal (A, B) and the
ancillary K in use; W the certificate's own set, e.g. the paper-box W for ``mrpi-eps``). Its step
k is the implication e_k ∈ E ∧ w_k ∈ W ⇒ e_{k+1} ∈ E, valid when the nominal moves by
z_{k+1} = A z_k + B v_k and the command is the tube law. Columns, for k < T:

* ``qp_solved``: the nominal QP solved (status in ``OK_STATUSES``, fallback 'none'); every loop.
* ``E_proved``: the tube's set carries the verdict 'proved' (NaN without a set).
* ``tube_law_ok``: the command is the tube law at the *true* state, c_k = v_k − K(x_k − z_k)
  (``tube_law_gap`` = ‖c_k − (v_k − K(x_k − z_k))‖_∞ ≤ ``LAW_TOL``·(1 + ‖c_k‖_∞)), with the fixed
  prediction model (no re-linearisation). A predictor or a measurement delay (the law applied to
  an estimate), the clipped fallback law, or a re-linearised QP break it. NaN for nominal MPC.
* ``wk_<state>`` = x_{k+1} − A x_k − B c_k, the realised disturbance of the error model, in state
  units (m, m/s, rad, rad/s); under the tube law it equals e_{k+1} − A_cl e_k (e = x − z, with
  z_{k+1} the QP's own successor, equal to A z_k + B v_k up to the QP's equality residual: ~1e-14
  on the fast path, ~1e-11 with Clarabel). The actuator delay's effect B(u_k − c_k), the plant's
  nonlinearity and any additive w_k are all inside it: the paper-box W's certificate treats the
  delay as part of w, so this w_k is what must lie in W. Every loop has it (a nominal MPC loop's
  c_k is its own input).
* ``w_in_W``: w_k ∈ W by W's own test ``W.contains(w_k, tol=W_TOL)`` (``W_TOL`` = 1e-9 of
  ``workbench.simulation.closed_loop``, the same rule as the generic engine: W inflated about its
  centre by 1 + W_TOL). ``w_hull_ratio`` = max_i |w_k,i − c_i| / h_i over W's interval hull (centre
  c, half-widths h): w_k's size in units of w̄, exact for a box W (> 1 there iff w_k ∉ W). NaN
  without a set.
* ``contained``: e_k = x_k − z_k ∈ E (``E.contains``), the induction hypothesis of the step, on
  steps whose QP solved (NaN on the others: the fallback sets z = x, so a zero deviation would
  count as contained by construction).
* ``certified`` = 1 iff all five held on the step (NaN for a loop without a tube set). The rate
  limit is not a premise of these additive-W certificates (w_k ∈ W is tested directly), so the
  default loop keeps it off; it is the switched certificate's premise, below.

**Premises of the switched delay certificate, monitored on every step** (cheap: a few vector
comparisons and one 12 × 12 product per step; ``workbench.certificates.switched`` proves η_k ∈ E
for every delay sequence under them). Columns, for k < T:

* ``vnom_<input>``: the nominal input v_k (``ControlStep.u_nom``; = the command for nominal MPC).
* ``dv_ok``: |v_k − v_{k−1}| ≤ Δv_max component-wise (v = the nominal input ``u_nom``;
  v_{−1} = 0 is the real previous command: the channel applies the zero input until the first
  command arrives, as the lifted model's buffer c_j = v_j = 0, j < 0, says; Δv_max = ``scenario.du_max``, relative slack 1e-9). Enforced by the QP with
  ``SimOptions.rate_limit``; a fallback step can still break it.
* ``delay_ok``: d_k ≤ d̄ = ``scenario.delay_max`` (the certified bound).
* ``law_ok``: the command is the tube law c_k = v_k − K(x_k − z_k) of the lifted model, unclipped,
  with z propagated by the nominal model: a rigid tube on the actuator channel, no predictor, a
  fixed prediction model, a solved QP (fallback 'none'), and c_k inside U (no saturation).
* ``model_residual`` = ‖x_{k+1} − (A x_k + B u_k + c)‖_∞ for the nominal linear model
  (``linearize.nominal_model``), plant nonlinearity and w_k included; ``residual_ok`` iff it is
  ≤ 1e-9·(1 + ‖x_{k+1}‖_∞). The certificate covers the linear plant only (its W holds Δv alone),
  so on the nonlinear plant this premise fails wherever the linearisation is inexact — a bound of
  the residual in the certificate's W is what would certify those steps, and is not built here.
* ``assumption_ok`` = all four; ``delay_certified`` = 1 iff ``assumption_ok`` held on every step
  0 … k (invariance is inductive: one broken step voids the guarantee for the rest of the run),
  NaN for a loop that is not a rigid tube. It is a statement about the *premises*; the conclusion
  η_k ∈ E needs the certificate for d̄ to be proved, ``switched_certificate(scenario, d̄).proved``
  (seconds to compute, so not done per run).

``certified`` is the tube's own certificate (above); ``delay_certified`` the switched one.
"""

from __future__ import annotations

import math
import dataclasses
from dataclasses import dataclass, field, fields
from typing import Any, Sequence

import numpy as np
import pandas as pd

from ..control.mpc import ancillary_gain
from ..control.qp import OK_STATUSES
from ..delay.channel import ActuatorChannel, MeasurementChannel, delay_schedule
from ..sets import Box
from ..simulation.closed_loop import W_TOL
from ..simulation.monitors import hull_ratios, realised_disturbance, w_in_W
from ..simulation.engine import run_lockstep
from .controllers import build_controller
from .design import design
from .disturbances import disturbance_set
from .nominal import nominal_model
from .metrics import compute_metrics
from ..spacecraft.plant import Plant
from .scenario import Scenario
from ..spacecraft.state import GROUPS, INPUT_NAMES, NU, NX, STATE_NAMES

PREDICTORS = ("none", "linear", "nonlinear")
#: Relative tolerance of the tube-law check |c_k − (v_k − K(x_k − z_k))|_∞ ≤ LAW_TOL·(1 + |c_k|_∞).
LAW_TOL = 1e-9
#: Premise columns of the tube's own certificate (E RPI for e⁺ = A_cl e + w, w ∈ W):
#: ``certified`` = 1 iff every one of them is 1 on the step.
TUBE_PREMISES = ("qp_solved", "E_proved", "tube_law_ok", "w_in_W", "contained")


@dataclass(frozen=True)
class SimOptions:
    """Plain, picklable options of one closed loop (``None`` means: take it from the scenario)."""

    controller: str = "nominal"
    """'nominal' (eqs. (5)–(7)) or 'tube' (Sec. IV-B)."""
    tube_variant: str = "rigid"
    """'rigid' or 'msr' (Mayne–Seron–Raković 2005; needs a certificate set)."""
    solver: str = "CLARABEL"
    delay_schedule: str | None = None
    delay_channel: str | None = None
    predictor: str = "none"
    """'none'; 'linear' or 'nonlinear': propagate through the nominal linear model or the plant."""
    predictor_delay: int | None = None
    """Assumed actuator delay d̂ of the predictor; None: d for 'constant', else ⌈d̄/2⌉."""
    tube: Any = None
    """The tube, a ``workbench.control.TubeDesign`` (``tube_policy.choose_tube`` or ``tube_for``),
    taken as it is: its E tightens the QP (its ``tightened`` bounds) and is the set of the
    containment test, its K is the ancillary gain, its W and verdict are the certificate's
    premises. None: an untightened Tube-MPC with the ancillary gain of the scales below."""
    x_tighten: tuple[float, ...] | None = None
    """Explicit state-bound margins (12): the QP uses [x_min + m, x_max − m] (on top of the
    tube's tightening: ``TubeDesign.with_margins``)."""
    u_tighten: tuple[float, ...] | None = None
    """Explicit input-bound margins (6): the QP uses [u_min + m, u_max − m] (as ``x_tighten``)."""
    ancillary_q_scale: float = 1.0
    ancillary_r_scale: float = 1.0
    """Ancillary gain of a run without a tube: LQR of (A, B, q·Q, r·R); (1, 1) is the design's K.
    With a tube its own K is the gain (build the tube for another K: ``tube_for``)."""
    relinearize_every: int = 0
    """Re-linearise the prediction model about the current state every k steps (0: never)."""
    relinearize_input: str = "zero"
    """Operating input of the re-linearisation: 'zero' (ū = 0) or 'last' (ū = u_{k−1})."""
    terminal_set: bool = False
    disturbance: str | None = None
    """Named disturbance model (``workbench.paper.disturbances``) whose set W is sampled, or None."""
    disturbance_box: tuple[float, ...] | None = None
    """Explicit half-widths (12) of a uniform additive disturbance on x_{k+1}."""
    disturbance_scale: float = 1.0
    disturbance_mode: str = "uniform"
    """``ConvexSet.sample``'s mode: 'uniform' (W's parameter uniform) or 'extreme' (its extreme points)."""
    steps: int | None = None
    rate_limit: bool = False
    """Add the rate rows |v_0 − v_{k−1}| ≤ du_max, |v_{i+1} − v_i| ≤ du_max on the nominal inputs
    to the QP (``mpc.build_controller(rate_limit=scenario.du_max)``); default off."""

    def __post_init__(self) -> None:
        if self.controller not in ("nominal", "tube"):
            raise ValueError(f"SimOptions.controller: {self.controller!r} is not 'nominal' or 'tube'")
        if self.tube_variant not in ("rigid", "msr"):
            raise ValueError(f"SimOptions.tube_variant: {self.tube_variant!r} is not 'rigid' or 'msr'")
        if self.predictor not in PREDICTORS:
            raise ValueError(f"SimOptions.predictor: {self.predictor!r} is not one of {list(PREDICTORS)}")
        for name, n in (("x_tighten", NX), ("u_tighten", NU), ("disturbance_box", NX)):
            v = getattr(self, name)
            if v is not None:
                arr = np.asarray(v, float).reshape(-1)
                if arr.size != n or not np.all(np.isfinite(arr)) or arr.min() < 0:
                    raise ValueError(f"SimOptions.{name}: expected {n} finite entries >= 0")
                object.__setattr__(self, name, tuple(float(a) for a in arr))
        if self.relinearize_input not in ("zero", "last"):
            raise ValueError(f"SimOptions.relinearize_input: {self.relinearize_input!r} is not "
                             "'zero' or 'last'")
        if int(self.relinearize_every) < 0:
            raise ValueError("SimOptions.relinearize_every must be >= 0 (0: fixed model)")
        if self.disturbance_mode not in ("uniform", "extreme"):
            raise ValueError(f"SimOptions.disturbance_mode: {self.disturbance_mode!r} is not "
                             "'uniform' or 'extreme'")
        if not self.disturbance_scale >= 0:
            raise ValueError("SimOptions.disturbance_scale must be >= 0")
        if self.steps is not None and int(self.steps) < 1:
            raise ValueError("SimOptions.steps must be >= 1")
        if self.tube is not None:
            if not all(hasattr(self.tube, a) for a in ("E", "W", "K", "verdict", "tightened")):
                raise TypeError(f"SimOptions.tube must be a workbench.control.TubeDesign (from "
                                f"tube_policy.choose_tube or tube_for), got {type(self.tube).__name__}")
            if self.controller != "tube":
                raise ValueError("SimOptions.tube is given but controller is 'nominal'; set "
                                 "controller='tube' or drop the tube")
            if (self.ancillary_q_scale, self.ancillary_r_scale) != (1.0, 1.0):
                raise ValueError("SimOptions: the ancillary gain scales apply to a run without a "
                                 "tube; a tube brings its own K (build it with tube_for(..., "
                                 "q_scale=..., r_scale=...))")

    def replace(self, **kw: Any) -> "SimOptions":
        unknown = set(kw) - {f.name for f in fields(self)}
        if unknown:
            raise ValueError(f"SimOptions has no field(s) {sorted(unknown)}")
        return dataclasses.replace(self, **kw)  # not asdict: it would copy the tube's arrays


@dataclass(frozen=True)
class SimResult:
    """A closed loop: the per-step table, its metrics, and what produced it."""

    frame: pd.DataFrame
    metrics: dict[str, float]
    scenario: Scenario
    options: SimOptions
    tube: Any = None
    """The ``TubeDesign`` the run used (``options.tube`` with its explicit margins), or None."""
    qp_bounds: dict[str, np.ndarray] | None = None
    """The nominal QP's bounds x_min … u_max of a Tube-MPC run (None for nominal MPC)."""
    tube_source: str = ""
    """Where the QP bounds came from, e.g. "certificate 'mrpi-eps' for W = 'paper-box' (proved)"."""
    notes: tuple[str, ...] = field(default_factory=tuple)

    def states(self, prefix: str = "") -> np.ndarray:
        """(T+1, 12) array of the true (prefix '') or nominal (prefix 'nom_') states."""
        return self.frame[[prefix + n for n in STATE_NAMES]].to_numpy()


def tube_bounds(scenario: Scenario, options: SimOptions) -> tuple[Any, dict[str, np.ndarray], str] | None:
    """(tube, QP bounds, source) of a Tube-MPC run, None for nominal MPC: the tube's own tightened
    bounds X ⊖ E, U ⊖ (−K)E (``options.tube``, with its explicit margins by
    ``TubeDesign.with_margins``), or the scenario's boxes with the explicit margins only."""
    if options.controller != "tube":
        return None
    tube = options.tube
    if tube is not None:
        if options.x_tighten is not None or options.u_tighten is not None:
            tube = tube.with_margins(x=options.x_tighten, u=options.u_tighten)
        t = tube.tightened
        bounds = {"x_min": np.array(t.x_min), "x_max": np.array(t.x_max),
                  "u_min": np.array(t.u_min), "u_max": np.array(t.u_max)}
        source = (f"certificate {tube.policy.get('certificate')!r} for W = "
                  f"{tube.policy.get('disturbance') or scenario.disturbance_model!r} ({tube.verdict})")
    else:
        bounds = {"x_min": np.array(scenario.x_min), "x_max": np.array(scenario.x_max),
                  "u_min": np.array(scenario.u_min), "u_max": np.array(scenario.u_max)}
        source = "none (untightened)"
        for v, lo, hi in ((options.x_tighten, "x_min", "x_max"), (options.u_tighten, "u_min", "u_max")):
            if v is not None:
                bounds[lo], bounds[hi] = bounds[lo] + np.array(v), bounds[hi] - np.array(v)
    if options.x_tighten is not None:
        source += " + explicit x margins"
    if options.u_tighten is not None:
        source += " + explicit u margins"
    return tube, bounds, source


def _disturbance_sampler(scenario: Scenario, options: SimOptions):
    """rng ↦ w_k for the run's additive disturbance, or None for none."""
    s = options.disturbance_scale
    if options.disturbance_box is not None:
        W = Box.symmetric(np.array(options.disturbance_box))
    elif options.disturbance is not None:
        W = disturbance_set(options.disturbance, scenario).set
    else:
        return None
    return lambda rng: s * W.sample(1, rng, options.disturbance_mode)[0]


def _assumed_delay(scenario: Scenario, options: SimOptions, schedule: str) -> int:
    if options.predictor_delay is not None:
        return int(options.predictor_delay)
    if schedule == "constant":
        return scenario.delay_constant
    return 0 if schedule == "none" else math.ceil(scenario.delay_max / 2)


class _ClosedLoop:
    """One run as an ``engine.Run``: its state between plant steps, so that many runs share one
    batched plant call (``engine.run_lockstep``)."""

    def __init__(self, scenario: Scenario, options: SimOptions, plant: Plant) -> None:
        self.scenario, self.options, self.plant = scenario, options, plant
        self.T = self.steps = T = int(options.steps or scenario.sim_steps)
        schedule = options.delay_schedule or scenario.delay_schedule
        self.channel = options.delay_channel or scenario.delay_channel
        if self.channel not in ("actuator", "measurement"):
            raise ValueError(f"SimOptions.delay_channel: {self.channel!r} is not 'actuator' or "
                             "'measurement'")
        self.delays = delay_schedule(schedule, T, d_max=scenario.delay_max,
                                     d_const=scenario.delay_constant, seed=scenario.seed)
        d = design(scenario)
        qp = tube_bounds(scenario, options)
        self.is_tube = qp is not None
        self.tube, self.qp_bounds, self.tube_source = qp if qp is not None else (None, None, "")
        tube = self.tube
        K = tube.K if tube is not None else ancillary_gain(d, options.ancillary_q_scale,
                                                           options.ancillary_r_scale)
        self.ctrl = build_controller(scenario, kind=options.controller, variant=options.tube_variant,
                                     solver=options.solver, K=K, bounds=self.qp_bounds,
                                     tube_set=tube.E if tube is not None else None,
                                     relinearize_every=options.relinearize_every,
                                     relinearize_input=options.relinearize_input,
                                     terminal_set=options.terminal_set,
                                     rate_limit=np.array(scenario.du_max) if options.rate_limit else None)
        self.model = nominal_model(scenario)
        # premises of the tube's own certificate (module docstring): the error model uses the
        # design's (A, B) and the ancillary gain K in use
        self.A_nom, self.B_nom, self.K = np.asarray(d.A, float), np.asarray(d.B, float), np.asarray(K, float)
        self.fixed_model = int(options.relinearize_every) == 0
        self.has_set = tube is not None
        self.qp_solved, self.E_proved, self.tube_law_ok = (np.full(T + 1, np.nan) for _ in range(3))
        self.law_gap = np.full(T + 1, np.nan)
        self.Wreal = np.full((T + 1, NX), np.nan)
        # premises of the switched delay certificate (module docstring)
        self.lifted_applies = (options.controller == "tube" and options.tube_variant == "rigid"
                               and self.channel == "actuator" and options.predictor == "none"
                               and int(options.relinearize_every) == 0)
        self.du_max = np.array(scenario.du_max, float)
        # v_{-1}: the command in force before step 0. The actuator channel applies the zero input
        # until the first command arrives, and the lifted model's buffer holds c_j = v_j = 0 for
        # j < 0 (``workbench.delay.lifted``), so Δv_0 = v_0 is checked against the real previous
        # command, not skipped (as "no jump at the start" would)
        self.v_prev = np.zeros(NU)
        self.dv_ok, self.delay_ok, self.law_ok, self.residual_ok = (np.full(T + 1, np.nan) for _ in range(4))
        self.residual = np.full(T + 1, np.nan)
        self.V = np.full((T + 1, NU), np.nan)
        self.w_draw = _disturbance_sampler(scenario, options)
        self.w_rng = np.random.default_rng([scenario.seed, 1])  # independent of the delay stream
        zeros = np.zeros(T, int)
        self.act = ActuatorChannel(self.delays if self.channel == "actuator" else zeros)
        self.meas = MeasurementChannel(self.delays if self.channel == "measurement" else zeros)
        self.d_hat = _assumed_delay(scenario, options, schedule)
        self.x = np.array(scenario.x0)
        self.X = np.full((T + 1, NX), np.nan)
        self.Xn, self.C, self.U, self.W = (np.full((T + 1, n), np.nan) for n in (NX, NU, NU, NX))
        self.A_idx, self.M_idx = np.full(T + 1, -1, dtype=int), np.full(T + 1, -1, dtype=int)
        self.status, self.fallback = [""] * (T + 1), [""] * (T + 1)
        self.solve_t, self.obj = np.full(T + 1, np.nan), np.full(T + 1, np.nan)
        self.contained = np.full(T + 1, np.nan)
        self.certified = np.full(T + 1, np.nan)
        self.applied: list[np.ndarray] = []
        self.done = False

    def _propagate(self, x: np.ndarray, inputs: np.ndarray) -> np.ndarray:
        m, Ts = self.model, self.scenario.Ts
        for u in inputs:
            if self.options.predictor == "nonlinear":
                x = self.plant.step(x, u, Ts)
            else:
                x = m.A @ (x - m.x_op) + m.B @ (u - m.u_op) + m.x_next_op
        return x

    def command(self, k: int) -> np.ndarray:
        """Measure, predict, solve, pass the delay channel; returns the input applied at step k."""
        x = self.x
        self.X[k] = x
        y, m = self.meas.push(x)
        x_hat = y
        if self.options.predictor != "none":
            pending = (self.applied[m:k] if self.channel == "measurement"
                       else self.act.pending_inputs(self.d_hat))
            x_hat = self._propagate(y, pending)
        step = self.ctrl.command(x_hat)
        u, a = self.act.push(step.u)
        self.applied.append(u)
        solved = step.fallback == "none" and step.status in OK_STATUSES
        self.qp_solved[k] = float(solved)
        v = np.asarray(step.u_nom, float)
        if self.is_tube:
            # the tube law at the true state: c_k = v_k − K(x_k − z_k) with the fixed prediction
            # model; then w_k = x_{k+1} − A x_k − B c_k is exactly e_{k+1} − A_cl e_k
            c = np.asarray(step.u, float)
            gap = float(np.max(np.abs(c - (v - self.K @ (x - np.asarray(step.x_nom, float))))))
            self.law_gap[k] = gap
            self.tube_law_ok[k] = float(self.fixed_model and gap <= LAW_TOL * (1.0 + float(np.max(np.abs(c)))))
        if self.has_set:
            self.E_proved[k] = float(self.tube.verdict == "proved")
            # the fallback sets x_nom = x, so its zero deviation would count as contained by
            # construction: containment is evaluated on solved steps only
            if solved:
                self.contained[k] = float(bool(self.tube.E.contains(x - step.x_nom)))
        self.dv_ok[k] = float(np.all(np.abs(v - self.v_prev) <= self.du_max * (1 + 1e-9)))
        self.v_prev = v
        self.V[k] = v
        self.delay_ok[k] = float(self.delays[k] <= self.scenario.delay_max)
        sc = self.scenario
        in_U = np.all(step.u >= np.asarray(sc.u_min) - 1e-9) and np.all(step.u <= np.asarray(sc.u_max) + 1e-9)
        self.law_ok[k] = float(self.lifted_applies and step.fallback == "none"
                               and step.status in OK_STATUSES and bool(in_U))
        self.Xn[k], self.C[k], self.U[k] = step.x_nom, step.u, u
        self.W[k] = np.zeros(NX) if self.w_draw is None else self.w_draw(self.w_rng)
        self.A_idx[k], self.M_idx[k] = a, m
        self.status[k], self.fallback[k] = step.status, step.fallback
        self.solve_t[k], self.obj[k] = step.solve_time, step.objective
        return u

    def advance(self, k: int, x_next: np.ndarray) -> None:
        """x_{k+1} = Φ(x_k, u_k) + w_k (``x_next`` is Φ(x_k, u_k) from the shared plant call)."""
        x_k = self.X[k]
        self.x = x_next + self.W[k]
        m = self.model
        r = self.x - (m.A @ (x_k - m.x_op) + m.B @ (self.U[k] - m.u_op) + m.x_next_op)
        # the realised disturbance of the error model, from the command c_k (the delay's effect
        # B(u_k − c_k), the plant's nonlinearity and any additive w are all in it)
        self.Wreal[k] = realised_disturbance(self.A_nom, self.B_nom, x_k, self.C[k], self.x)
        self.residual[k] = float(np.max(np.abs(r)))
        self.residual_ok[k] = float(self.residual[k] <= 1e-9 * (1.0 + float(np.max(np.abs(self.x)))))
        if not np.all(np.isfinite(self.x)):
            self.status[k] += " | plant state not finite"
            self.done = True

    def _w_premise(self, last: int) -> tuple[np.ndarray, np.ndarray]:
        """w_k ∈ W by W's own test (relative tolerance ``W_TOL``) and max_i |w_k,i − c_i| / h_i
        over W's interval hull (c, h): the size of w_k in units of w̄ (exact for a box W)."""
        T = self.T
        inside, ratio = np.full(T + 1, np.nan), np.full(T + 1, np.nan)
        W = self.tube.W if self.has_set else None
        if W is None or last == 0:
            return inside, ratio
        Wk = self.Wreal[:last]
        inside[:last] = w_in_W(W, Wk)
        ratio[:last] = hull_ratios(W, Wk).max(axis=1)
        return inside, ratio

    def result(self) -> SimResult:
        T = self.T
        last = next((k for k in range(T) if self.status[k] == ""), T)  # steps actually run
        self.X[last] = self.x
        self.status[last], self.fallback[last] = "end", ""
        cols: dict[str, Any] = {"step": np.arange(T + 1), "time": np.arange(T + 1) * self.scenario.Ts}
        cols.update({n: self.X[:, i] for i, n in enumerate(STATE_NAMES)})
        cols.update({"nom_" + n: self.Xn[:, i] for i, n in enumerate(STATE_NAMES)})
        cols.update({"cmd_" + n: self.C[:, i] for i, n in enumerate(INPUT_NAMES)})
        cols.update({"u_" + n: self.U[:, i] for i, n in enumerate(INPUT_NAMES)})
        cols.update({"w_" + n: self.W[:, i] for i, n in enumerate(STATE_NAMES)})
        d = np.r_[self.delays, -1]
        inside, w_ratio = self._w_premise(last)
        if self.has_set:  # every premise of the tube's certificate, monitored on this step
            prem = np.vstack([self.qp_solved, self.E_proved, self.tube_law_ok, inside, self.contained])
            self.certified = np.where(np.isfinite(self.qp_solved),
                                      np.all(prem == 1.0, axis=0).astype(float), np.nan)
        cols.update({"delay": d, "applied_index": self.A_idx, "measured_index": self.M_idx,
                     "status": self.status, "fallback": self.fallback, "solve_time": self.solve_t,
                     "objective": self.obj, "contained": self.contained,
                     "certified": self.certified})
        cols.update({"wk_" + n: self.Wreal[:, i] for i, n in enumerate(STATE_NAMES)})
        cols.update({"qp_solved": self.qp_solved, "E_proved": self.E_proved,
                     "tube_law_ok": self.tube_law_ok, "tube_law_gap": self.law_gap,
                     "w_in_W": inside, "w_hull_ratio": w_ratio})
        ok = self.dv_ok * self.delay_ok * self.law_ok * self.residual_ok  # NaN where not run
        running = np.cumprod(np.where(np.isfinite(ok), ok, 1.0)) * np.where(np.isfinite(ok), 1.0, np.nan)
        cols.update({"vnom_" + n: self.V[:, i] for i, n in enumerate(INPUT_NAMES)})
        cols.update({"dv_ok": self.dv_ok, "delay_ok": self.delay_ok, "law_ok": self.law_ok,
                     "model_residual": self.residual, "residual_ok": self.residual_ok,
                     "assumption_ok": ok,
                     "delay_certified": running if self.lifted_applies else np.full(T + 1, np.nan)})
        frame = pd.DataFrame(cols).iloc[:last + 1].reset_index(drop=True)
        notes = [f"tube: {self.tube_source}"] if self.is_tube else []
        return SimResult(frame=frame, metrics=compute_metrics(frame, self.scenario),
                         scenario=self.scenario, options=self.options, tube=self.tube,
                         qp_bounds=self.qp_bounds, tube_source=self.tube_source,
                         notes=tuple(notes))


#: How each premise of ``TUBE_PREMISES`` reads when it fails on a step.
PREMISE_FAILURE_TEXT = {"qp_solved": "QP not solved", "E_proved": "set not proved RPI",
                        "tube_law_ok": "command not the tube law", "w_in_W": "w_k outside W",
                        "contained": "e_k outside E"}


def _steps_text(steps: np.ndarray, limit: int = 8) -> str:
    shown = ", ".join(str(int(k)) for k in steps[:limit])
    return f"step{'s' * (len(steps) != 1)} {shown}" + (f" and {len(steps) - limit} more" if len(steps) > limit else "")


def certification_summary(result: SimResult) -> str:
    """'148 of 150 steps certified; 2 steps uncertified; w_k outside W on steps 0, 1 (attitude 1.19 w̄,
    rate 1.34 w̄)':
    the certified count and, per premise of ``TUBE_PREMISES`` that failed, the steps it failed on
    (for w_k ∈ W also the largest |w_k,i − c_i| / h_i per state group over those steps, c and h
    W's interval-hull centre and half-widths). '' for a loop without a tube set."""
    f = result.frame.iloc[:-1]
    if "certified" not in f or not np.isfinite(f["certified"].to_numpy(dtype=float)).any():
        return ""
    cert = f["certified"].to_numpy(dtype=float)
    parts = [f"{int(np.sum(cert == 1.0))} of {len(f)} steps certified"]
    unc = int(np.sum(cert != 1.0))
    if unc:
        parts[0] += f"; {unc} step{'s' * (unc != 1)} uncertified"
    steps = f["step"].to_numpy()
    for p in TUBE_PREMISES:
        bad = f[p].to_numpy(dtype=float) != 1.0
        if p == "contained":
            bad &= f["qp_solved"].to_numpy(dtype=float) == 1.0  # NaN there: already 'QP not solved'
        if not bad.any():
            continue
        text = f"{PREMISE_FAILURE_TEXT[p]} on {_steps_text(steps[bad])}"
        W = result.tube.W if result.tube is not None else None
        if p == "w_in_W" and W is not None:
            q = hull_ratios(W, f[["wk_" + n for n in STATE_NAMES]].to_numpy(dtype=float)[bad])
            over = [f"{g} {np.max(q[:, sl]):.3g} w̄" for g, sl in GROUPS.items() if np.max(q[:, sl]) > 1.0]
            if over:
                text += f" ({', '.join(over)})"
        parts.append(text)
    return "; ".join(parts)


def simulate_many(scenario: Scenario, options: Sequence[SimOptions]) -> list[SimResult]:
    """Several closed loops of one scenario in lockstep, sharing one batched plant step per sample.

    The RK4 step is vectorised over runs (``Plant.step`` on an (n, 12) batch), which costs about
    as much as one run's step; every controller, delay channel and random stream stays per run,
    so each result equals ``simulate(scenario, o)`` up to floating-point rounding of the batch.
    """
    plant = Plant.from_scenario(scenario)
    loops = [_ClosedLoop(scenario, o, plant) for o in options]
    run_lockstep(plant, loops, scenario.Ts)
    return [lp.result() for lp in loops]


def simulate(scenario: Scenario, options: SimOptions | None = None, **overrides: Any) -> SimResult:
    """Run one closed loop from ``scenario.x0`` towards ``scenario.x_ref`` (see module docstring).

    ``overrides`` are SimOptions fields, e.g. ``simulate(s, controller='tube')``.
    """
    options = options or SimOptions()
    if overrides:
        options = options.replace(**overrides)
    plant = Plant.from_scenario(scenario)
    loop = _ClosedLoop(scenario, options, plant)
    run_lockstep(plant, [loop], scenario.Ts)
    return loop.result()


__all__ = [
    "LAW_TOL", "PREDICTORS", "PREMISE_FAILURE_TEXT", "SimOptions", "certification_summary", "TUBE_PREMISES", "W_TOL", "SimResult", "tube_bounds",
    "simulate", "simulate_many",
]
