"""The batched Tube-MPC path against the per-run path it replaces.

* ``FastMPC.solve_many``: every row equals ``solve`` on its own copy of the QP fed the same
  sequence of initial states (the warm start of each run is its own), on a generic random system
  with active input and state bounds; a batch of one is ``solve``.
* ``simulation.batched.TubeBatch`` on a double integrator: each run equals a per-run loop written
  here (``TubeController`` + ``ActuatorChannel`` stepped through the engine), and its premises
  obey their closed forms (on a linear plant the realised w_k is B(u_k − c_k) + w_k; without
  delays and with w_k ∈ W every step is certified: E is RPI, the induction of the theorem).
* ``studies.monte_carlo_batched``: the monte-carlo study's rows for ≥ 8 seeds equal
  ``monte_carlo.job``'s to 1e-9 on every metric the two share, with active bounds on the way.
"""

from __future__ import annotations


import numpy as np
import pytest

from workbench.control.fastmpc import FastMPC
from workbench.control.mpc import NominalMPC, TubeController
from workbench.control.qp import MPCProblemData
from workbench.control.tube import design_tube
from workbench.delay.channel import ActuatorChannel
from workbench.sets import Box
from workbench.simulation.batched import run_tube_batch
from workbench.simulation.engine import run_lockstep
from workbench.synthesis.lqr import dlqr


def _random_qp(seed: int = 3) -> MPCProblemData:
    rng = np.random.default_rng(seed)
    n, m, N = 4, 2, 12
    A = np.eye(n) + 0.1 * rng.standard_normal((n, n))
    B = rng.standard_normal((n, m))
    Q, R = np.eye(n), 0.1 * np.eye(m)
    _, P = dlqr(A, B, Q, R)
    return MPCProblemData(A=A, B=B, Q=Q, R=R, P=P, N=N, x_min=-np.full(n, 4.0),
                          x_max=np.full(n, 4.0), u_min=-np.full(m, 0.4), u_max=np.full(m, 0.4),
                          x_ref=np.zeros(n))


def test_solve_many_is_solve_row_by_row_with_each_runs_warm_start():
    data = _random_qp()
    qp = FastMPC(data)
    rng = np.random.default_rng(0)
    R, steps = 24, 6
    X0 = rng.uniform(-3.5, 3.5, (R, data.nx))
    X0[: R // 3] *= 0.02  # near the reference: these stay unconstrained
    kick = np.where(np.arange(R) < R // 3, 0.0, 0.3)[:, None]
    singles = [FastMPC(data) for _ in range(R)]  # one QP per run, as the per-run loop builds
    warm, Xk, paths = None, X0.copy(), set()
    for _ in range(steps):
        batch = qp.solve_many(Xk, warm)
        for r in range(R):
            ref = singles[r].solve(Xk[r])
            got = batch.row(r)
            assert got.status == ref.status
            if not ref.ok:
                continue
            # DAQP's rows share one workspace, whose warm start changes its iterates: they agree
            # to DAQP's accuracy; every other path is the same arithmetic up to round-off
            tol = 1e-9 if ref.info["path"].startswith("qp") else 1e-12
            assert got.info["path"] == ref.info["path"] or tol == 1e-9
            scale = 1.0 + np.abs(ref.x_pred).max()
            assert np.abs(got.x_pred - ref.x_pred).max() <= tol * scale
            assert np.abs(got.u_pred - ref.u_pred).max() <= tol * (1.0 + np.abs(ref.u_pred).max())
            assert abs(got.objective - ref.objective) <= tol * (1.0 + abs(ref.objective))
        paths |= set(batch.path.tolist())
        # the next initial states: each run moves on along its own plan, plus a kick
        Xk = np.where(batch.ok[:, None], batch.x_pred[:, 1], Xk) + kick * rng.uniform(-1.0, 1.0, Xk.shape)
        warm = batch
    assert "unconstrained" in paths and any(p.startswith("active-set") for p in paths), paths
    assert any(p.startswith("qp") for p in paths), paths  # state bounds bind too: DAQP rows
    # the input box binds on the batch: some first inputs sit on it
    assert np.isclose(np.abs(batch.u[batch.ok]), 0.4).any()


def test_a_batch_of_one_is_solve():
    data = _random_qp(5)
    qp = FastMPC(data)
    x = np.array([3.0, -2.5, 1.0, 3.2])
    ref = FastMPC(data).solve(x)
    got = qp.solve_many(x[None, :]).row(0)
    assert got.status == ref.status
    assert np.abs(got.u_pred - ref.u_pred).max() <= 1e-12 * (1.0 + np.abs(ref.u_pred).max())
    assert np.abs(got.x_pred - ref.x_pred).max() <= 1e-12 * (1.0 + np.abs(ref.x_pred).max())


# ------------------------------------------------------------------ the batched run, generic
A2 = np.array([[1.0, 1.0], [0.0, 1.0]])
B2 = np.array([[0.5], [1.0]])
W2 = Box.symmetric([0.05, 0.1])
X2, U2 = Box.symmetric([10.0, 2.0]), Box.symmetric([1.0])


class _Linear:
    """x⁺ = A x + B u on a stack of runs."""

    batched = True

    def step(self, x, u, Ts):
        return np.asarray(x) @ A2.T + np.asarray(u) @ B2.T


@pytest.fixture(scope="module")
def tube():
    return design_tube(A2, B2, W2, X2, U2, certificate="mrpi-eps")


def _qp(tube) -> FastMPC:
    t = tube.tightened
    return FastMPC(MPCProblemData(A=A2, B=B2, Q=np.eye(2), R=np.eye(1), P=np.asarray(tube.P),
                                  N=10, x_min=np.array(t.x_min), x_max=np.array(t.x_max),
                                  u_min=np.array(t.u_min), u_max=np.array(t.u_max),
                                  x_ref=np.zeros(2)))


class _OneRun:
    """The per-run reference: TubeController on its own QP, its own actuator channel."""

    def __init__(self, tube, qp, x0, delays, w):
        self.ctrl = TubeController(NominalMPC(qp.data, backend=FastMPC(qp.data)), tube.K,
                                   -np.ones(1), np.ones(1), np.zeros(2), None, 0)
        self.ch = ActuatorChannel(delays, nu=1)
        self.x, self.w, self.steps, self.done = np.array(x0, float), w, len(delays), False
        self.X, self.C, self.U, self.XN = [self.x], [], [], []

    def command(self, k):
        s = self.ctrl.command(self.x)
        u, _ = self.ch.push(s.u)
        self.C.append(s.u)
        self.U.append(u)
        self.XN.append(s.x_nom)
        return u

    def advance(self, k, x_next):
        self.x = x_next + self.w[k]
        self.X.append(self.x)


def _streams(R, T, dbar, seed=0):
    rng = np.random.default_rng(seed)
    x0 = np.column_stack([rng.uniform(-8.5, -6.0, R), rng.uniform(-0.5, 0.5, R)])
    delays = rng.integers(0, dbar + 1, (R, T))
    w = W2.sample(R * T, rng).reshape(R, T, 2)
    return x0, delays, w


def test_tube_batch_equals_the_per_run_loop(tube):
    R, T = 10, 25
    x0, delays, w = _streams(R, T, dbar=2)
    qp = _qp(tube)
    res = run_tube_batch(_Linear(), tube, qp, x0, delays, w, Ts=1.0)
    assert set(res.paths) - {"unconstrained"}, res.paths  # bounds bind
    for r in range(R):
        one = _OneRun(tube, qp, x0[r], delays[r], w[r])
        run_lockstep(_Linear(), [one], 1.0)
        assert np.abs(res.x[r] - np.array(one.X)).max() <= 1e-9
        assert np.abs(res.c[r] - np.array(one.C)).max() <= 1e-9
        assert np.abs(res.u[r] - np.array(one.U)).max() <= 1e-9
        assert np.abs(res.x_nom[r] - np.array(one.XN)).max() <= 1e-9
    # on the linear plant the realised disturbance is B(u_k − c_k) + w_k, exactly the model's
    assert np.abs(res.w_real - ((res.u - res.c) @ B2.T + w)).max() <= 1e-12
    inside = np.asarray(W2.contains(res.w_real.reshape(-1, 2), tol=1e-9), float).reshape(R, T)
    assert np.array_equal(res.w_in_W, inside)


def test_without_delays_every_step_of_a_proved_tube_is_certified(tube):
    """e⁺ = A_cl e + w with w ∈ W and E RPI: e_0 = 0 ∈ E, so e_k ∈ E on every step."""
    R, T = 8, 30
    x0, _, w = _streams(R, T, dbar=0, seed=1)
    res = run_tube_batch(_Linear(), tube, _qp(tube), x0, np.zeros((R, T), int), w, Ts=1.0)
    assert np.abs(res.w_real - w).max() <= 1e-12
    assert (res.certified == 1.0).all() and (res.contained == 1.0).all()
    # a subsample of runs for containment: the others are not evaluated, never counted
    part = run_tube_batch(_Linear(), tube, _qp(tube), x0, np.zeros((R, T), int), w, Ts=1.0,
                          contain=np.arange(R) < 3)
    assert (part.certified[:3] == 1.0).all() and np.isnan(part.certified[3:]).all()


# ------------------------------------------------------------------ the study, batched
@pytest.fixture(scope="module")
def study_runs():
    from workbench.paper.scenario import Scenario
    from workbench.studies import monte_carlo as mc
    from workbench.studies.monte_carlo_batched import batched_rows

    s = Scenario(disturbance_model="paper-box", seed=0)
    seeds = list(range(8))
    stats: dict = {}
    rows = batched_rows(s, seeds, additive=True, chunk=5, stats=stats)
    ref = [mc.job(s.replace(seed=q), {"additive": True, "expensive_seeds": 0}) for q in seeds]
    one = batched_rows(s, [5], additive=True)
    return rows, ref, stats, one


def _shared(rows, ref):
    """Metrics ``monte_carlo.job`` and the batched rows share (all but the timing and the
    per-certificate containment columns)."""
    return [c for c in rows.columns if c in ref[0] and c not in ("tube_certificate", "tube_note")]


def test_the_batched_study_rows_are_the_per_run_jobs(study_runs):
    rows, ref, stats, _ = study_runs
    names = _shared(rows, ref)
    assert {"rms_roll", "max_yaw", "rms_effort", "peak_effort", "certified_steps",
            "contained_fraction", "w_violations", "du_exceed"} <= set(names)
    for c in names:
        a = rows[c].to_numpy(float)
        b = np.array([r[c] for r in ref], float)
        assert np.array_equal(np.isnan(a), np.isnan(b)), c
        ok = ~np.isnan(a)
        assert np.all(np.abs(a[ok] - b[ok]) <= 1e-9 * (1.0 + np.abs(b[ok]))), c
    assert list(rows["tube_certificate"]) == [r["tube_certificate"] for r in ref]
    # the tightened bounds bind: active-set solves, and the runs are certified on some steps only
    assert sum(v for k, v in stats.items() if k.startswith("active-set")) > 0, stats
    assert (rows["certified_steps"] > 0).all() and (rows["uncertified_steps"] > 0).any()


def test_a_batch_of_one_is_the_per_run_job(study_runs):
    rows, ref, _, one = study_runs
    for c in _shared(one, ref):
        a, b = float(one[c].iloc[0]), float(ref[5][c])
        assert (np.isnan(a) and np.isnan(b)) or abs(a - b) <= 1e-9 * (1.0 + abs(b)), c


def test_the_fast_membership_of_the_mrpi_zonotope_decides_as_its_own_contains():
    """The certificates of ``_membership`` (least-norm ξ, projections' witness, support
    inequality) decide exactly as ``Zonotope.contains`` on points inside, near and beyond E's
    boundary (radial scalings of E's own extreme points)."""
    from workbench.paper.scenario import Scenario
    from workbench.studies.certs import tube_choice
    from workbench.studies.monte_carlo_batched import _membership

    E = tube_choice(Scenario(disturbance_model="paper-box", seed=0)).design.E
    test = _membership(E)
    assert test is not None
    rng = np.random.default_rng(7)
    D = rng.standard_normal((60, 12))
    edge = np.asarray(E.support_point(D), float) - E.center  # on E's boundary
    scale = np.repeat([0.5, 0.9, 0.99, 1.01, 1.1], 12)
    P = E.center + edge * scale[:, None]
    got = test(P)
    assert np.array_equal(got, np.asarray(E.contains(P), bool))
    assert got[scale < 1].all() and not got[scale > 1].any()  # the support points' own verdicts


def test_the_delay_induced_setting_batched_is_the_per_run_job():
    """The study's other setting: no additive w, the tube for the delay-induced W (a zonotope)."""
    from workbench.paper.scenario import Scenario
    from workbench.studies import monte_carlo as mc
    from workbench.studies.monte_carlo_batched import batched_rows

    s = Scenario(disturbance_model="delay-induced", seed=0)
    seeds = [0, 1]
    rows = batched_rows(s, seeds, additive=False)
    ref = [mc.job(s.replace(seed=q), {"additive": False, "expensive_seeds": 0}) for q in seeds]
    for c in _shared(rows, ref):
        a, b = rows[c].to_numpy(float), np.array([r[c] for r in ref], float)
        assert np.array_equal(np.isnan(a), np.isnan(b)), c
        ok = ~np.isnan(a)
        assert np.all(np.abs(a[ok] - b[ok]) <= 1e-9 * (1.0 + np.abs(b[ok]))), c
