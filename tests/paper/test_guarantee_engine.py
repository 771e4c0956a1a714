"""The guarantee's two time loops on the engine (issue 22): ``nominal_policy`` and ``monte_carlo``.

* ``nominal_policy``: the nominal MPC on its own model, so x_{k+1} = A x_k + B u_k holds exactly
  (the same floating-point expression), and u_k, x_{k+1} satisfy the nominal MPC's bounds.
* ``monte_carlo(record=True)``: every counter of the result is recomputed from the recorded
  trajectories with independent formulas — the gauge max_b √(e_bᵀ Q_b⁻¹ e_b) by a linear solve,
  the delay rule by its closed form a_k = max_{j≤k}(j − d_j) (``applied_indices``) on the
  delays redrawn from the seeded stream, the plant by ``Plant.step`` per run, the adversarial
  delay by re-evaluating every admissible index, the additive w by membership in W.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from workbench.certificates.codesign import codesign_product, repair_product
from workbench.delay.channel import applied_indices
from workbench.paper.design import design
from workbench.paper.disturbances import disturbance_set
from workbench.paper.guarantee import (
    FixedPoint,
    NominalRegion,
    monte_carlo,
    nominal_policy,
    region_boxes,
    scaled_disturbance,
)
from workbench.paper.nominal import nominal_model
from workbench.spacecraft.partition import AXIS_BLOCKS
from workbench.spacecraft.plant import Plant
from workbench.paper.scenario import Scenario
from workbench.spacecraft.state import ATT, RATE

RUNS = 4
REGION = NominalRegion(0.02, 0.002, 0.05, 0.01)


@pytest.fixture(scope="module")
def scenario() -> Scenario:
    s0 = Scenario()
    return dataclasses.replace(s0, du_max=tuple(np.array(s0.du_max) * 0.1), sim_steps=12)


def _tube(s: Scenario, model: str, f: float, w_scale: float) -> FixedPoint:
    """A proved per-axis tube for W_model (scaled): what ``monte_carlo`` reads of a fixed point."""
    d = design(s)
    W = scaled_disturbance(disturbance_set(model, s, d).set, w_scale)
    tube0, _ = codesign_product(d.A, d.B, W, f, np.array(s.u_max), np.array(s.x_max), blocks=AXIS_BLOCKS,
                                K_ref=np.array(d.K))
    tube, chk, _ = repair_product(tube0, np.asarray(d.A) - np.asarray(d.B) @ tube0.K, W)
    assert tube is not None and chk.proved
    return FixedPoint(model=model, f=f, gain="codesign", structure="axis", converged=False, reason="",
                      tube=tube, K=tube.K, W=W, proof=chk)


@pytest.fixture(scope="module")
def tubes(scenario):
    return {"delay-induced": _tube(scenario, "delay-induced", 0.3, 1.0),
            "paper-box": _tube(scenario, "paper-box", 0.5, 0.05)}


@pytest.fixture(scope="module")
def nominal(scenario, tubes):
    return nominal_policy(scenario, tubes["delay-induced"], REGION)


def _gauge(tube, E: np.ndarray) -> np.ndarray:
    """max_b √(e_bᵀ Q_b⁻¹ e_b) by a linear solve (not the tube's own inverse and einsum)."""
    out = np.zeros(E.shape[:-1])
    for (sx, _), Q in zip(tube.blocks, tube.Qs):
        eb = E[..., list(sx)]
        sol = np.linalg.solve(Q, eb.reshape(-1, len(sx)).T).T.reshape(eb.shape)
        out = np.maximum(out, np.sqrt(np.maximum(np.sum(eb * sol, axis=-1), 0.0)))
    return out


def test_nominal_policy_follows_the_nominal_model_exactly(scenario, nominal):
    xs, us, bounds, status, scale = nominal
    T = scenario.sim_steps
    assert xs.shape == (T + 1, 12) and us.shape == (T, 6) and len(status) == T
    lin = nominal_model(scenario)
    A, B = np.asarray(lin.A), np.asarray(lin.B)
    for k in range(T):  # bit for bit: the loop applies this very expression
        assert (A @ xs[k] + B @ us[k]).tobytes() == xs[k + 1].tobytes()
    # x0: the scenario's, attitude and rate scaled by `scale` into the region
    x0 = np.array(scenario.x0, float)
    assert np.array_equal(xs[0][:6], x0[:6]) and np.allclose(xs[0][6:], scale * x0[6:], rtol=1e-15, atol=0)
    assert 0 < scale <= 1 and np.all(np.abs(xs[0][ATT]) <= REGION.attitude)
    assert np.all(np.abs(xs[0][RATE]) <= REGION.rate)
    # the MPC's bounds hold on the model it predicts with (solver tolerance)
    solved = np.array([s == "none" for s in status])
    assert solved.all()
    tol = 1e-6
    assert np.all(np.abs(us) <= bounds["u_max"] * (1 + tol))
    assert np.all(np.abs(xs[1:]) <= bounds["x_max"] * (1 + tol))


CASES = [("delay-induced", "none", "random"), ("delay-induced", "random", "random"),
         ("delay-induced", "adversarial", "random"), ("paper-box", "none", "random"),
         ("paper-box", "none", "adversarial")]


@pytest.mark.parametrize("model,delays,disturbance", CASES)
def test_monte_carlo_counters_recomputed_from_the_trajectories(scenario, tubes, nominal, model, delays,
                                                               disturbance):
    fp = tubes[model]
    x_nom, u_nom = nominal_policy(scenario, fp, REGION)[:2] if model != "delay-induced" else nominal[:2]
    seed = 3
    mc = monte_carlo(scenario, fp, REGION, runs=RUNS, seed=seed, delays=delays, disturbance=disturbance,
                     record=True)
    T, R = len(u_nom), RUNS
    X, U, C, a, g = mc["x"], mc["u_applied"], mc["commands"], mc["applied_index"], mc["gauge"]
    assert X.shape == (T + 1, R, 12) and U.shape == (T, R, 6) and C.shape == (R, T, 6)
    assert a.shape == (T, R) and g.shape == (T, R) and mc["steps"] == T and mc["run_steps"] == R * T
    K, tube = np.asarray(fp.K), fp.tube
    E = X - x_nom[:, None, :]
    assert np.all(E[0] == 0)  # e₀ = 0

    # the tube law c_k = u_nom,k − K e_k
    want_c = u_nom[None, :, :] - np.einsum("ij,krj->rki", K, E[:-1])
    np.testing.assert_allclose(C, want_c, rtol=0, atol=1e-12 * max(1.0, np.abs(C).max()))
    # the channel: u_k = c_{a_k}, zero before the first arrival; a_k by the newest-arrived rule
    held = np.where(a[..., None] >= 0, C[np.arange(R)[None, :], np.maximum(a, 0)], 0.0)
    assert np.array_equal(U, held)
    dbar = scenario.delay_max if model != "paper-box" else 0
    ks = np.arange(T)[:, None]
    if delays == "none" or dbar == 0:
        assert np.array_equal(a, np.broadcast_to(ks, (T, R)))
    else:
        assert np.all(np.diff(a, axis=0) >= 0) and np.all(a <= ks) and np.all(a >= ks - dbar)
    if delays == "random":  # the stream holds nothing but the delays here: redraw, closed form
        rng = np.random.default_rng([seed, 7])
        d = np.array([rng.integers(0, dbar + 1, R) for _ in range(T)])
        for r in range(R):
            assert np.array_equal(a[:, r], applied_indices(d[:, r]))

    # the plant, run by run: x_{k+1} = Φ(x_k, u_k) (+ w_k ∈ W for the paper-box model)
    plant = Plant.from_scenario(scenario)
    phi = np.array([[plant.step(X[k, r], U[k, r], scenario.Ts) for r in range(R)] for k in range(T)])
    W = disturbance_set(model, scenario, design(scenario)).set
    if model == "paper-box":
        w = X[1:] - phi
        excess = np.abs(w - W.center) - W.radius
        assert np.all(excess <= 1e-9 * np.maximum(W.radius, 1e-12) + 1e-12 * np.abs(X[1:]).max())
        if disturbance == "adversarial":
            # argmax_{w∈W} of the outward normal Q_b⁻¹ y_b of the block b of E with the largest
            # gauge at y = Φ − x_nom: w − c = radius·sign(Q_b⁻¹ y_b) on b, 0 elsewhere
            y = phi - x_nom[1:, None, :]
            blocks = [(list(sx), Q) for (sx, _), Q in zip(tube.blocks, tube.Qs)]
            for k in range(T):
                for r in range(R):
                    normals = [np.linalg.solve(Q, y[k, r, sx]) for sx, Q in blocks]
                    b = int(np.argmax([n @ y[k, r, sx] for n, (sx, _) in zip(normals, blocks)]))
                    want = np.zeros(12)
                    want[blocks[b][0]] = np.sign(normals[b])
                    np.testing.assert_allclose(w[k, r] - W.center, want * W.radius, rtol=1e-9, atol=1e-15)
    else:
        assert np.array_equal(X[1:], phi)  # the batched step is the per-state step, bit for bit

    # the gauge of e_{k+1}, and the adversarial index maximises it over the admissible ones
    np.testing.assert_allclose(g, _gauge(tube, E[1:]), rtol=1e-9, atol=1e-15)
    if delays == "adversarial" and dbar > 0:
        prev = np.vstack([np.full((1, R), -1), a[:-1]])
        for k in range(T):
            for r in range(R):
                cands = {max(int(prev[k, r]), k - j) for j in range(dbar + 1)}
                best = max(_gauge(tube, plant.step(X[k, r], C[r, i] if i >= 0 else np.zeros(6), scenario.Ts)
                                  - x_nom[k + 1]) for i in cands)
                assert g[k, r] >= best * (1 - 1e-9)

    # every counter, recomputed
    assert mc["exit_steps"] == int(np.sum(g > 1 + 1e-9))
    assert mc["runs_with_exit"] == int(np.sum(np.any(g > 1 + 1e-9, axis=0)))
    assert mc["worst_gauge"] == float(g.max())
    u_max = np.array(scenario.u_max)
    c_prev = np.concatenate([np.zeros((R, 1, 6)), C[:, :-1]], axis=1)
    du = int(np.sum(np.any(np.abs(C - c_prev) > np.array(scenario.du_max) + 1e-12, axis=2)))
    assert mc["du_violations"] == (du if dbar > 0 else 0)
    assert mc["input_violations"] == int(np.sum(np.any(np.abs(U) > u_max + 1e-9, axis=2)))
    x_lo, x_hi, u_lo, u_hi = region_boxes(scenario, REGION, tube.extents(), tube.consumption() / u_max)
    out = (np.any((X[:-1] < x_lo - 1e-12) | (X[:-1] > x_hi + 1e-12), axis=2)
           | np.any((U < u_lo - 1e-12) | (U > u_hi + 1e-12), axis=2))
    assert mc["region_violations"] == int(out.sum())
    nom = (np.any(np.abs(x_nom[1:, ATT]) > REGION.attitude + 1e-9, axis=1)
           | np.any(np.abs(x_nom[1:, RATE]) > REGION.rate + 1e-9, axis=1)).sum() \
        + np.any(np.abs(u_nom) > REGION.input_fraction() * u_max + 1e-9, axis=1).sum()
    assert mc["nominal_violations"] == int(nom)


def test_recording_does_not_change_the_result(scenario, tubes, nominal):
    fp = tubes["delay-induced"]
    kw = dict(runs=RUNS, seed=1, delays="adversarial", x_nom=nominal[0], u_nom=nominal[1])
    plain, rec = monte_carlo(scenario, fp, REGION, **kw), monte_carlo(scenario, fp, REGION, record=True, **kw)
    assert plain == {k: v for k, v in rec.items() if not isinstance(v, np.ndarray)}
