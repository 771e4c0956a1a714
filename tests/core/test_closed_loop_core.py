"""The generic closed loop (workbench.simulation.closed_loop) on a double integrator: controller
reset, the per-step certificate premises, named signals and time, metrics, plot, clear errors."""

from __future__ import annotations

import dataclasses
import warnings

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
import pytest  # noqa: E402

from workbench.control import design_tube, tube_mpc  # noqa: E402
from workbench.control.mpc import NominalController, NominalMPC  # noqa: E402
from workbench.control.qp import MPCProblemData  # noqa: E402
from workbench.sets import Box, Ellipsoid  # noqa: E402
from workbench.simulation import (PREMISES, W_TOL, ClosedLoopError, FunctionPlant,  # noqa: E402
                                  LinearPlant, closed_loop)

A = np.array([[1.0, 1.0], [0.0, 1.0]])
B = np.array([[0.5], [1.0]])
W = Box.symmetric([0.05, 0.1])
X, U = Box.symmetric([10.0, 2.0]), Box.symmetric([1.0])
X0 = [-8.0, 0.0]


@pytest.fixture(scope="module")
def tube():
    return design_tube(A, B, W, X, U, certificate="mrpi-eps")


class Named:
    """The design with state_names/input_names/Ts attributes, whether or not TubeDesign has them."""

    def __init__(self, design, **attrs):
        self._d, self.__dict__ = design, {**attrs, "_d": design}

    def __getattr__(self, name):
        return getattr(self._d, name)


class Recording:
    """A LinearPlant that keeps each step's sampled w, and can push w out of W on chosen steps."""

    def __init__(self, seed=1, mode="uniform", kick=None, scale=3.0):
        self.inner, self.kick, self.scale = LinearPlant(A, B, W, seed=seed, mode=mode), kick or set(), scale
        self.w, self.k = [], 0

    def step(self, x, u, Ts):
        x_next = self.inner.step(x, u, Ts)
        w = self.inner.last_w
        if self.k in self.kick:  # the same draw scaled beyond W's radius
            extra = (self.scale - 1.0) * W.radius * np.sign(w + 1e-300)
            x_next, w = x_next + extra, w + extra
        self.w.append(w)
        self.k += 1
        return x_next


# ---------------------------------------------------------------------- 1. reset by the loop
def _same_run(a, b, atol):
    """Identical flags, statuses and names; numbers equal to ``atol`` (0: bit for bit)."""
    assert list(a.columns) == list(b.columns)
    num = a.select_dtypes("number").columns
    pd.testing.assert_frame_equal(a.drop(columns=num), b.drop(columns=num), check_exact=True)
    assert np.array_equal(np.isnan(a[num].to_numpy(float)), np.isnan(b[num].to_numpy(float)))
    assert np.nanmax(np.abs(a[num].to_numpy(float) - b[num].to_numpy(float))) <= atol


def test_a_reused_tube_controller_gives_identical_runs(tube):
    ctrl = tube_mpc(tube, N=10)
    a = closed_loop(LinearPlant(A, B, W, seed=4), ctrl, X0, 25, design=tube)
    assert ctrl.x_nom is not None and ctrl.k == 25  # the controller carries the first run's state
    b = closed_loop(LinearPlant(A, B, W, seed=4), ctrl, X0, 25, design=tube)
    # the flags bit for bit; the numbers to round-off: cvxpy's cached Clarabel solver (kept by the
    # QP across reset) solves step 0 of a rerun by its update path, ~1e-15 from a first solve
    _same_run(a.frame, b.frame, atol=1e-12)
    fresh = closed_loop(LinearPlant(A, B, W, seed=4), tube_mpc(tube, N=10), X0, 25, design=tube)
    pd.testing.assert_frame_equal(a.frame, fresh.frame, check_exact=True)
    assert a.certified_fraction == 1.0 and a.contained_fraction == 1.0
    # from another x0 the second run starts its tube at that x0 (e_0 = 0), not at the old nominal
    c = closed_loop(LinearPlant(A, B, W, seed=4), ctrl, [3.0, -1.0], 5, design=tube)
    assert np.allclose(c.nominal_states[0], [3.0, -1.0], rtol=0, atol=1e-9) and c.frame["contained"].iloc[0] == 1.0


def test_a_reused_tube_controller_reruns_bit_for_bit(tube):
    ctrl = tube_mpc(tube, N=10)
    a = closed_loop(LinearPlant(A, B, W, seed=4), ctrl, X0, 25, design=tube)
    b = closed_loop(LinearPlant(A, B, W, seed=4), ctrl, X0, 25, design=tube)
    pd.testing.assert_frame_equal(a.frame, b.frame, check_exact=True)


def test_a_reused_nominal_controller_with_reset_without_x0_gives_identical_runs():
    data = MPCProblemData(A=A, B=B, Q=np.eye(2), R=np.eye(1), P=np.eye(2), N=8, x_min=X.lo, x_max=X.hi,
                          u_min=U.lo, u_max=U.hi, x_ref=np.zeros(2))
    ctrl = NominalController(NominalMPC(data), np.zeros((1, 2)), U.lo, U.hi, np.zeros(2), None, 0)
    a = closed_loop(LinearPlant(A, B, W, seed=2), ctrl, X0, 12)
    b = closed_loop(LinearPlant(A, B, W, seed=2), ctrl, X0, 12)
    _same_run(a.frame, b.frame, atol=1e-12)
    assert a.certified_fraction == 0.0 and a.metrics.premises_unmonitored == 12  # no design, no certificate


class _Static:
    def __init__(self, stateless=None):
        if stateless is not None:
            self.stateless = stateless

    def command(self, x):
        u = np.array([-0.3 * x[0] - 0.8 * x[1]]).clip(-1, 1)
        return type("Step", (), {"u": u, "u_nom": u, "x_nom": np.asarray(x), "status": "optimal",
                                 "fallback": "none"})()


def test_a_controller_without_reset_is_refused_unless_it_says_it_is_stateless(tube):
    with pytest.raises(TypeError, match=r"has no reset\(\).*reset\(self, x0=None\).*stateless = True"):
        closed_loop(LinearPlant(A, B, W), _Static(), X0, 3)
    run = closed_loop(LinearPlant(A, B, W), _Static(stateless=True), X0, 3)
    assert len(run.frame) == 4


# ---------------------------------------------------------------------- 2. the premises
@pytest.mark.parametrize("mode", ["uniform", "extreme"])
def test_w_sampled_from_W_is_recomputed_exactly_and_lies_in_W_on_every_step(tube, mode):
    plant = Recording(seed=7, mode=mode)
    run = closed_loop(plant, tube_mpc(tube, N=10), X0, 30, design=tube)
    f = run.frame.iloc[:-1]
    # w_k = x_{k+1} − A x_k − B u_k, from the frame, is the sampled disturbance
    Xs, Us = run.states, run.inputs
    w_frame = Xs[1:] - Xs[:-1] @ A.T - Us @ B.T
    assert np.max(np.abs(w_frame - np.array(plant.w))) <= 1e-12
    assert np.max(np.abs(run.disturbances - np.array(plant.w))) <= 1e-12
    assert (f["w_in_W"] == 1.0).all() and (f["qp_solved"] == 1.0).all() and (f["E_proved"] == 1.0).all()
    assert (f["certified"] == 1.0).all() and run.metrics.premise_failures == dict.fromkeys(PREMISES, 0)
    if mode == "extreme":  # support points lie on W's boundary: the tolerance is what admits them
        assert np.max(np.abs(np.array(plant.w)) / W.radius) == pytest.approx(1.0, abs=1e-12)


def test_a_w_outside_W_uncertifies_exactly_that_step_and_the_summary_says_why(tube):
    run = closed_loop(Recording(seed=3, kick={6}), tube_mpc(tube, N=10), X0, 20, design=tube)
    f = run.frame.iloc[:-1]
    assert f.loc[f["w_in_W"] == 0.0, "step"].tolist() == [6]
    assert f.loc[f["certified"] == 0.0, "step"].tolist() == [6]
    assert (f["qp_solved"] == 1.0).all() and (f["E_proved"] == 1.0).all()  # the other premises held
    m = run.metrics
    assert m.premise_failures == {"qp_solved": 0, "E_proved": 0, "w_in_W": 1} and m.first_failure == {"w_in_W": 6}
    assert m.certified_steps == 19 and m.certified_fraction == pytest.approx(19 / 20)
    assert "premise w_in_W failed on 1 step (first at step 6)" in run.summary()


def test_the_membership_tolerance_is_W_inflated_by_a_relative_1e_minus_9():
    assert W_TOL == 1e-9

    def run_with(scale):
        Wt = Box.symmetric([0.05, 0.1])
        t = design_tube(A, B, Wt, X, U, certificate="mrpi-eps")
        corner = Wt.radius * scale
        plant = FunctionPlant(lambda x, u: A @ x + B @ u + corner)
        return closed_loop(plant, tube_mpc(t, N=8), [0.0, 0.0], 3, design=t, allow_outside=True)

    assert (run_with(1.0 + 1e-11).frame["w_in_W"].iloc[:-1] == 1.0).all()
    assert (run_with(1.0 + 1e-7).frame["w_in_W"].iloc[:-1] == 0.0).all()


def test_for_a_nonlinear_plant_w_is_the_linearisation_residual(tube):
    def f(x, u):  # a hardening spring on the double integrator: residual 0.002·x0³ in the rate
        return A @ x + B @ u + np.array([0.0, -0.002 * x[0] ** 3])

    run = closed_loop(FunctionPlant(f), tube_mpc(tube, N=10), X0, 15, design=tube)
    Xs = run.states
    assert np.allclose(run.disturbances, np.c_[np.zeros(15), -0.002 * Xs[:-1, 0] ** 3], rtol=0, atol=1e-12)
    out = np.abs(0.002 * Xs[:-1, 0] ** 3) > W.radius[1] * (1 + 1e-9)
    assert out.any() and not out.all()
    f_ = run.frame.iloc[:-1]
    assert np.array_equal(f_["w_in_W"].to_numpy() == 0.0, out)
    assert np.array_equal(f_["certified"].to_numpy() == 0.0, out)  # the QP solved on every step
    assert run.metrics.premise_failures["w_in_W"] == int(out.sum())


def test_an_unproved_E_fails_the_E_proved_premise_on_every_step():
    t = design_tube(A, B, W, X, U, certificate="lyapunov-covariance", require_proved=False)
    run = closed_loop(LinearPlant(A, B, W, seed=0), tube_mpc(t, N=10), [-5.0, 0.0], 6, design=t)
    assert run.metrics.premise_failures["E_proved"] == 6 and run.certified_fraction == 0.0
    assert "premise E_proved failed on 6 steps (first at step 0)" in run.summary()


class _Flaky:
    """The tube controller with one step reported as a fallback (the plan shifted)."""

    def __init__(self, inner, at):
        self.inner, self.at, self.k = inner, at, 0

    def reset(self, x0=None):
        self.inner.reset(x0)
        self.k = 0

    def command(self, x):
        st = self.inner.command(x)
        self.k += 1
        return dataclasses.replace(st, fallback="shifted-plan") if self.k - 1 == self.at else st


def test_a_fallback_step_is_uncertified_and_reported_in_the_summary(tube):
    run = closed_loop(LinearPlant(A, B, W, seed=1), _Flaky(tube_mpc(tube, N=10), at=2), X0, 10, design=tube)
    f = run.frame.iloc[:-1]
    assert f.loc[f["qp_solved"] == 0.0, "step"].tolist() == [2] and np.isnan(f["contained"].iloc[2])
    m = run.metrics
    assert m.fallback_steps == 1 and m.fallbacks == {"shifted-plan": 1} and m.certified_steps == 9
    assert "fallback on 1 step (shifted-plan 1)" in run.summary()
    assert "premise qp_solved failed on 1 step (first at step 2)" in run.summary()


# ---------------------------------------------------------------------- 3. names, time, saving
def test_names_and_Ts_come_from_the_design_or_the_arguments(tube):
    named = Named(tube, state_names=("p", "v"), input_names=("F",), Ts=0.1)
    run = closed_loop(LinearPlant(A, B, W, seed=1), tube_mpc(tube, N=10), X0, 12, design=named)
    f = run.frame
    for c in ("time", "p", "v", "p_nom", "v_nom", "F", "F_nom", "status", "fallback", *PREMISES,
              "contained", "certified"):
        assert c in f.columns
    assert np.array_equal(f["time"].to_numpy(), np.arange(13) * 0.1)  # time = k·Ts exactly
    assert run.Ts == 0.1 and run.state_names == ("p", "v") and run.input_names == ("F",)
    assert np.array_equal(run.nominal_inputs[:, 0], f["F_nom"].to_numpy()[:-1])
    arg = closed_loop(LinearPlant(A, B, W, seed=1), tube_mpc(tube, N=10), X0, 12, design=tube,
                      state_names=["p", "v"], input_names=["F"], Ts=0.1)
    pd.testing.assert_frame_equal(run.frame, arg.frame, check_exact=True)
    plain = closed_loop(LinearPlant(A, B, W, seed=1), tube_mpc(tube, N=10), X0, 12, design=tube)
    assert plain.Ts is None and np.array_equal(plain.frame["time"], np.arange(13.0))
    assert {"x0", "x1", "x0_nom", "x1_nom", "u0", "u0_nom"} <= set(plain.frame.columns)
    with pytest.raises(ValueError, match="disagrees with design.Ts"):
        closed_loop(LinearPlant(A, B, W), tube_mpc(tube, N=10), X0, 3, design=named, Ts=0.2)
    with pytest.raises(ValueError, match="state_names must be 2"):
        closed_loop(LinearPlant(A, B, W), tube_mpc(tube, N=10), X0, 3, design=tube, state_names=["p"])
    with pytest.raises(ValueError, match="repeated frame columns"):
        closed_loop(LinearPlant(A, B, W), tube_mpc(tube, N=10), X0, 3, design=tube, state_names=["time", "v"])


def test_to_parquet_round_trips_the_frame_and_the_metadata(tube, tmp_path):
    run = closed_loop(Recording(seed=3, kick={2}), tube_mpc(tube, N=10), X0, 8, design=tube, Ts=0.5)
    path = tmp_path / "run.parquet"
    run.to_parquet(path)
    back = pd.read_parquet(path)
    pd.testing.assert_frame_equal(back, run.frame, check_exact=True, check_like=False)
    assert back.attrs["Ts"] == 0.5 and back.attrs["state_names"] == ["x0", "x1"]
    assert '"w_in_W": 1' in back.attrs["metrics"]


# ---------------------------------------------------------------------- 3. the plot
def _lines(ax, prefix):
    return [a for a in ax.get_lines() if (a.get_gid() or "").startswith(prefix)]


def test_the_plot_has_a_panel_per_state_and_inputs_with_bounds_nominal_and_tube(tube):
    named = Named(tube, state_names=("p", "v"), input_names=("F",), Ts=0.1)
    run = closed_loop(LinearPlant(A, B, W, seed=1), tube_mpc(tube, N=10), X0, 20, design=named)
    fig = run.plot()
    axes = fig.axes
    assert len(axes) == 3 and [a.get_ylabel() for a in axes] == ["p", "v", "F"]
    assert axes[-1].get_xlabel() == "time (s)"
    assert axes[-1].get_xlim()[1] >= 20 * 0.1 - 1e-12 and axes[-1].get_xlim()[1] < 3.0  # seconds
    lo, hi = tube.E.interval_hull()
    for i, (ax, name) in enumerate(zip(axes[:2], ("p", "v"))):
        bounds = sorted(float(l.get_ydata()[0]) for l in _lines(ax, "constraint:bound"))
        assert bounds == [X.lo[i], X.hi[i]]
        nom = _lines(ax, f"nominal:{name}")[0]
        assert np.array_equal(nom.get_ydata(), run.nominal_states[:, i])
        assert np.allclose(nom.get_xdata(), run.time[:-1])
        band = [c for c in ax.collections if c.get_gid() == f"tube:{name}"][0]
        y = band.get_paths()[0].vertices[:, 1]
        assert np.isclose(y.max(), (run.nominal_states[:, i] + hi[i]).max())
        assert np.isclose(y.min(), (run.nominal_states[:, i] + lo[i]).min())
    ub = sorted(float(l.get_ydata()[0]) for l in _lines(axes[2], "constraint:bound"))
    assert ub == [U.lo[0], U.hi[0]] and _lines(axes[2], "input:F") and _lines(axes[2], "nominal:F")
    plt.close(fig)
    fig = run.plot(groups=[["p", "v"]])
    assert len(fig.axes) == 2 and fig.axes[0].get_ylabel() == "p, v"
    assert len(_lines(fig.axes[0], "constraint:bound")) == 4
    plt.close(fig)
    plain = closed_loop(LinearPlant(A, B, W, seed=1), tube_mpc(tube, N=10), X0, 5, design=tube)
    fig = plain.plot()
    assert fig.axes[-1].get_xlabel() == "step k" and fig.axes[0].get_ylabel() == "x0"
    assert fig.figure is fig  # the README's run.plot().figure.savefig(...)
    plt.close(fig)


def test_a_non_box_X_draws_its_support_in_the_axis_direction():
    X_e = Ellipsoid(Q=np.array([[100.0, 5.0], [5.0, 4.0]]))  # tilted: its hull is not its axes
    t = design_tube(A, B, W, X, U, certificate="mrpi-eps")
    run = closed_loop(LinearPlant(A, B, W, seed=1), tube_mpc(t, N=10), X0, 5, design=Named(t, X=X_e))
    fig = run.plot()
    sup = sorted(float(l.get_ydata()[0]) for l in _lines(fig.axes[0], "constraint:support"))
    lo, hi = X_e.interval_hull()
    assert np.allclose(sup, [lo[0], hi[0]])
    plt.close(fig)


# ---------------------------------------------------------------------- 4. the table of mistakes
def _f(x, u):
    return A @ x + B @ u


MISTAKES = [
    ("a function as the plant", lambda t: closed_loop(_f, tube_mpc(t, N=5), X0, 3, design=t),
     TypeError, r"plant '_f' is a function.*FunctionPlant\(_f\)"),
    ("an object without step", lambda t: closed_loop(object(), tube_mpc(t, N=5), X0, 3, design=t),
     TypeError, r"plant must have a method step\(x, u, Ts\)"),
    ("x0 of the wrong length", lambda t: closed_loop(LinearPlant(A, B, W), tube_mpc(t, N=5), [1.0, 2.0, 3.0], 3,
                                                     design=t),
     ValueError, r"x0 has shape \(3,\) \(length 3\), expected a vector of length n = 2"),
    ("x0 outside X", lambda t: closed_loop(LinearPlant(A, B, W), tube_mpc(t, N=5), [12.0, 0.0], 3, design=t),
     ValueError, r"x0\[0\] = 12 outside \[-10, 10\].*allow_outside=True"),
    ("x0 not finite", lambda t: closed_loop(LinearPlant(A, B, W), tube_mpc(t, N=5), [np.nan, 0.0], 3, design=t),
     ValueError, r"x0 must be finite"),
    ("steps = 0", lambda t: closed_loop(LinearPlant(A, B, W), tube_mpc(t, N=5), X0, 0, design=t),
     ValueError, r"steps must be a positive integer, got 0"),
    ("steps = 2.5", lambda t: closed_loop(LinearPlant(A, B, W), tube_mpc(t, N=5), X0, 2.5, design=t),
     TypeError, r"steps must be a positive integer, got 2.5"),
    ("steps = True", lambda t: closed_loop(LinearPlant(A, B, W), tube_mpc(t, N=5), X0, True, design=t),
     TypeError, r"steps must be a positive integer, got True"),
    ("W as an ndarray", lambda t: LinearPlant(A, B, np.array([0.05, 0.1])),
     TypeError, r"W must be a workbench.sets ConvexSet, got ndarray; wrap bounds as Box.symmetric"),
    ("W of the wrong dimension", lambda t: LinearPlant(A, B, Box.symmetric([1.0])),
     ValueError, r"W has dimension 1, expected 2"),
    ("B missing", lambda t: LinearPlant(A), TypeError, r"B is missing"),
    ("a controller without command", lambda t: closed_loop(LinearPlant(A, B, W), object(), X0, 3),
     TypeError, r"controller must have a method command"),
    ("a design that is not a TubeDesign", lambda t: closed_loop(LinearPlant(A, B, W), tube_mpc(t, N=5), X0, 3,
                                                                design={"A": A}),
     TypeError, r"design must be a TubeDesign"),
]


@pytest.mark.parametrize("what,call,exc,message", MISTAKES, ids=[m[0] for m in MISTAKES])
def test_each_mistake_raises_before_any_step_naming_the_argument_and_the_fix(tube, what, call, exc, message):
    with pytest.raises(exc, match=message):
        call(tube)


def test_allow_outside_runs_from_outside_X(tube):
    with warnings.catch_warnings():  # the controller may warn that its first QP is infeasible
        warnings.simplefilter("ignore")
        run = closed_loop(LinearPlant(A, B, W), tube_mpc(tube, N=5), [10.5, 0.0], 3, design=tube,
                          allow_outside=True)
    assert run.frame["x0"].iloc[0] == 10.5 and run.frame["qp_solved"].iloc[0] == 0.0
    assert run.metrics.fallback_steps >= 1 and "fallback on" in run.summary()


class _Broken:
    def __init__(self, at, value):
        self.inner, self.at, self.value, self.k = LinearPlant(A, B, W, seed=5), at, value, 0

    def step(self, x, u, Ts):
        self.k += 1
        return self.value if self.k - 1 == self.at else self.inner.step(x, u, Ts)


@pytest.mark.parametrize("value,shown", [(np.zeros(3), r"shape \(3,\)"), (np.array([np.inf, 0.0]), r"shape \(2,\): \[inf"),
                                         (np.zeros((2, 1)), r"shape \(2, 1\)")])
def test_a_plant_returning_a_bad_state_names_the_plant_and_step_and_keeps_the_finished_steps(tube, value, shown):
    with pytest.raises(ClosedLoopError, match=rf"plant _Broken.step returned at step 4 {shown}") as info:
        closed_loop(_Broken(4, value), tube_mpc(tube, N=10), X0, 10, design=tube)
    assert isinstance(info.value, ValueError) and info.value.step == 4
    partial = info.value.run
    clean = closed_loop(LinearPlant(A, B, W, seed=5), tube_mpc(tube, N=10), X0, 4, design=tube)
    pd.testing.assert_frame_equal(partial.frame, clean.frame, check_exact=True)
    assert partial.metrics.steps == 4 and partial.frame["status"].iloc[-1] == "end"


class _Bare:
    stateless = True

    def command(self, x):
        return np.zeros(1)


def test_a_controller_returning_a_bare_array_names_the_controlstep_fields():
    with pytest.raises(ClosedLoopError, match=r"_Bare.command returned a ndarray without \['u', .*ControlStep"):
        closed_loop(LinearPlant(A, B, W), _Bare(), X0, 3)


def test_function_plant_wraps_a_discrete_map(tube):
    run = closed_loop(FunctionPlant(_f), tube_mpc(tube, N=10), X0, 10, design=tube)
    assert np.allclose(run.disturbances, 0.0, atol=1e-12) and run.certified_fraction == 1.0
    with pytest.raises(TypeError, match="f must be callable"):
        FunctionPlant(3)


class _SS:
    """Duck-typed python-control StateSpace (the optional dependency is not installed here)."""

    def __init__(self, A, B, dt):
        self.A, self.B, self.C, self.D, self.dt = A, B, np.eye(2), np.zeros((2, 1)), dt


def test_linear_plant_takes_a_discrete_statespace_and_its_dt_becomes_the_time_base(tube):
    plant = LinearPlant(_SS(A, B, 0.1), W=W, seed=4)
    assert np.array_equal(plant.A, A) and np.array_equal(plant.B, B) and plant.Ts == 0.1
    run = closed_loop(plant, tube_mpc(tube, N=10), X0, 6, design=tube)
    ref = closed_loop(LinearPlant(A, B, W, seed=4), tube_mpc(tube, N=10), X0, 6, design=tube, Ts=0.1)
    pd.testing.assert_frame_equal(run.frame, ref.frame, check_exact=True)
    assert np.array_equal(run.frame["time"], np.arange(7) * 0.1)
    with pytest.raises(ValueError, match=r"LinearPlant: .*continuous.*c2d"):
        LinearPlant(_SS(A, B, 0))
    with pytest.raises(ValueError, match=r"Ts = 0.2 disagrees with plant.Ts = 0.1"):
        closed_loop(plant, tube_mpc(tube, N=10), X0, 3, design=tube, Ts=0.2)


def test_names_and_Ts_given_to_design_tube_reach_the_run():
    import inspect  # local: the keywords exist only once TubeDesign carries names and Ts

    if not {"state_names", "input_names", "Ts"} <= set(inspect.signature(design_tube).parameters):
        pytest.skip("design_tube takes no state_names/input_names/Ts yet")
    t = design_tube(A, B, W, X, U, certificate="mrpi-eps", state_names=("p", "v"), input_names=("F",), Ts=0.5)
    run = closed_loop(LinearPlant(A, B, W, seed=1), tube_mpc(t, N=10), X0, 4, design=t)
    assert run.state_names == ("p", "v") and run.input_names == ("F",) and run.Ts == 0.5
    assert np.array_equal(run.frame["time"], np.arange(5) * 0.5) and "F_nom" in run.frame


def test_a_users_premise_monitor_gates_certified_and_is_counted():
    """A monitor with premise=True is one more premise: a step it fails is uncertified, and the
    metrics count its failures like the built-in ones'."""
    from dataclasses import dataclass

    from systems import A, B, U, W, X
    from workbench.control import design_tube, tube_mpc
    from workbench.simulation import LinearPlant, closed_loop

    @dataclass(frozen=True)
    class SmallInput:  # |u_k| ≤ 0.5: a rate or region premise of one's own
        name: str = "small_input"
        premise: bool = True

        def observe(self, step) -> float:
            return float(abs(step.u[0]) <= 0.5)

    tube = design_tube(A, B, W, X, U, certificate="mrpi-eps")
    run = closed_loop(LinearPlant(A, B, W, seed=2), tube_mpc(tube, N=10), [3.0, 0.0], 25,
                      design=tube, monitors=[SmallInput()])
    f = run.frame.iloc[:-1]
    small = (f["u0"].abs() <= 0.5).to_numpy()
    assert not small.all() and small.any()  # the run has steps on both sides
    np.testing.assert_array_equal(f["certified"].to_numpy() == 1.0,
                                  small & (f[["qp_solved", "E_proved", "w_in_W"]] == 1.0).all(axis=1).to_numpy())
    assert run.metrics.premise_failures["small_input"] == int((~small).sum())
    assert run.premises == ("qp_solved", "E_proved", "w_in_W", "small_input")
