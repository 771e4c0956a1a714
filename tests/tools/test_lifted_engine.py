"""The lifted runs on the one time loop: the batched linear plant, the tube-law run through the
channel against its lifted model, and the batched Monte Carlo against independent single runs."""

from __future__ import annotations

import numpy as np
import pytest

import workbench.studies.certified_delay as cd
from workbench.delay.channel import applied_indices
from workbench.delay.lifted import admissible, applied_ages, lifted_error_modes
from workbench.paper.delay_certificates import switched_certificate
from workbench.paper.design import design
from workbench.paper.scenario import Scenario
from workbench.simulation.engine import step_rows
from workbench.simulation.linear import BatchedLinearPlant, tube_run_through_channel


def _system(rng, n=5, m=2):
    A = np.eye(n) + 0.3 * rng.standard_normal((n, n))
    B = rng.standard_normal((n, m))
    K = 0.2 * rng.standard_normal((m, n))
    return A, B, K


def _close(a, b, floor=1.0):
    """Equal to rounding: |a − b| ≤ 1e-12 · max(floor, max |b|) (random (A, B) may be unstable)."""
    return np.abs(np.asarray(a) - b).max() <= 1e-12 * max(floor, np.abs(b).max())


# --- BatchedLinearPlant ---------------------------------------------------------------------------

def test_a_stack_step_is_every_per_state_step():
    rng = np.random.default_rng(0)
    for n, m, R in ((1, 1, 2), (4, 2, 7), (12, 6, 40)):
        A, B, _ = _system(rng, n, m)
        plant = BatchedLinearPlant(A, B)
        X, U = rng.standard_normal((R, n)), rng.standard_normal((R, m))
        rows = np.array([A @ x + B @ u for x, u in zip(X, U)])
        stack = plant.step(X, U, 2.0)
        assert stack.shape == (R, n)
        # gemm and gemv round differently; both are A x + B u to a few ulps of the terms' size
        scale = np.abs(X) @ np.abs(A).T + np.abs(U) @ np.abs(B).T
        assert np.all(np.abs(stack - rows) <= 8 * n * np.finfo(float).eps * scale)
        # the engine hands a batched plant the whole stack in one call
        assert np.array_equal(step_rows(plant, X, U, 2.0), stack)
        # one state, and a stack of one row (how the engine steps a single run): A x + B u exactly
        for x, u, r in zip(X, U, rows):
            assert plant.step(x, u).tobytes() == r.tobytes()
            assert plant.step(x[None], u[None])[0].tobytes() == r.tobytes()


def test_a_diagonal_plant_steps_exactly():
    # A = diag(a), B = [I; 0]: X⁺ = X·a + [U, 0] has one nonzero product per entry, so no rounding
    # beyond the one product and one sum
    rng = np.random.default_rng(1)
    n, m, R = 6, 3, 11
    a = rng.standard_normal(n)
    B = np.vstack([np.eye(m), np.zeros((n - m, m))])
    X, U = rng.standard_normal((R, n)), rng.standard_normal((R, m))
    out = BatchedLinearPlant(np.diag(a), B).step(X, U)
    assert np.array_equal(out, X * a + np.hstack([U, np.zeros((R, n - m))]))


def test_the_plant_refuses_mismatched_shapes():
    with pytest.raises(ValueError, match="square"):
        BatchedLinearPlant(np.zeros((2, 3)), np.zeros((2, 1)))
    with pytest.raises(ValueError, match="B must be"):
        BatchedLinearPlant(np.eye(3), np.zeros((2, 1)))
    assert BatchedLinearPlant.batched and BatchedLinearPlant(np.eye(2), np.ones((2, 1))).m == 1


# --- tube_run_through_channel against the lifted model ----------------------------------------------

@pytest.mark.parametrize("d_max", [0, 2, 4])
def test_the_tube_run_is_the_lifted_model_with_its_disturbance(d_max):
    # η_{k+1} = A_σk η_k + F Δv_{k+1} + [I; 0] w_k (lifted.py's module docstring), σ_k the channel's
    rng = np.random.default_rng(20 + d_max)
    A, B, K = _system(rng)
    n, m = B.shape
    modes, F = lifted_error_modes(A, B, K, d_max)
    T = 40
    delays = rng.integers(0, d_max + 1, T)
    v = np.cumsum(rng.uniform(-1, 1, (T, m)), axis=0)
    w = 0.05 * rng.standard_normal((T, n))
    run = tube_run_through_channel(A, B, K, v, delays, d_max, x0=rng.standard_normal(n), w=w)
    assert np.array_equal(run.sigma, applied_ages(delays)) and admissible(run.sigma, d_max)
    dv = np.vstack([np.diff(v, axis=0), np.zeros((1, m))])  # Δv_{k+1}; Δv_T := 0
    Iw = np.vstack([np.eye(n), np.zeros((m * d_max, n))])
    for k in range(T):
        assert _close(run.eta[k + 1], modes[run.sigma[k]] @ run.eta[k] + F @ dv[k] + Iw @ w[k])
    # the plant got c_{k−σ_k} = v_j − K(x_j − z_j), j = k − σ_k (zero before the first arrival),
    # and moved by x⁺ = Ax + Bu + w; the nominal by z⁺ = Az + Bv
    e = run.x - run.z
    j = np.arange(T) - run.sigma
    c = np.where((j >= 0)[:, None], v[j] - e[j] @ K.T, 0.0)
    assert _close(run.applied, c)
    assert _close(run.x[1:], run.x[:-1] @ A.T + run.applied @ B.T + w)
    assert _close(run.z[1:], run.z[:-1] @ A.T + v @ B.T)


# --- lifted_monte_carlo: one batched Run against single runs through the channel object -----------

@pytest.fixture(scope="module")
def scenario():
    return Scenario()


def _recorded(monkeypatch, **kw):
    """lifted_monte_carlo's result and, per step, the batch's v_k, σ_k, x_{k+1}, z_{k+1}."""
    steps: list[tuple[np.ndarray, ...]] = []
    batches = []
    advance = cd._LiftedRuns.advance

    def record(self, k, x_next):
        advance(self, k, x_next)
        steps.append((self.v.copy(), self.sigma.copy(), self.x.copy(), self.z.copy()))
        if not batches:
            batches.append(self)

    monkeypatch.setattr(cd._LiftedRuns, "advance", record)
    out = cd.lifted_monte_carlo(**kw)
    V, S, X, Z = (np.array(a) for a in zip(*steps))  # (T, R, ·)
    return out, batches[0], V, S, X, Z


@pytest.mark.parametrize("schedule,d_max", [("random", 2), ("adversarial", 1)])
def test_each_batched_run_is_the_single_tube_run_through_the_channel(monkeypatch, scenario, schedule, d_max):
    R, T = 12, 30
    out, batch, V, S, X, Z = _recorded(monkeypatch, scenario=scenario, d_max=d_max, runs=R, steps=T,
                                       schedule=schedule, increments="inside", seed=4)
    d = design(scenario)
    A, B, K = np.asarray(d.A), np.asarray(d.B), np.asarray(d.K)
    assert out["dv_violations"] == out["delay_violations"] == out["saturation_violations"] == 0
    assert out["certified_steps"] == R * T
    if schedule == "random":
        # σ is the channel's own age for the drawn delays; a command overtaken is counted
        D = batch.delays_random
        assert np.array_equal(S, np.array([applied_ages(D[:, r]) for r in range(R)]).T)
        # overtaken: k − d_k < a_{k−1} (a_{−1} = −1)
        prev = [np.r_[-1, applied_indices(D[:, r])[:-1]] for r in range(R)]
        late = sum(int(np.sum(np.arange(T) - D[:, r] < prev[r])) for r in range(R))
        assert out["out_of_order"] == late > 0
    Pinv = np.linalg.inv(switched_certificate(scenario, d_max).set.Q)
    gauges = []
    for r in range(R):
        assert admissible(S[:, r], d_max)
        # d_k = σ_k realises the same applied indices (a_k = k − σ_k ≥ a_{k−1})
        run = tube_run_through_channel(A, B, K, V[:, r], S[:, r], d_max)
        assert np.array_equal(run.sigma, S[:, r])
        assert _close(X[:, r], run.x[1:], 1e-6) and _close(Z[:, r], run.z[1:], 1e-6)
        eta = run.eta[:T]
        gauges.append(np.sqrt(np.einsum("ki,ij,kj->k", eta, Pinv, eta)))
    # the study's gauge of η_k ∈ E is the single runs' ‖η_k‖_P, maximised over certified steps
    g = np.array(gauges)
    assert abs(out["worst_gauge"] - g.max()) <= 1e-9 * g.max()
    assert out["exits_certified"] == int(np.sum(g > 1 + 1e-9)) == 0
