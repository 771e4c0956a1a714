"""The correlated residual bound (issue 23 item 2): a hand-derived case, soundness, and ≤ the box form.

Hand case (scalar, checkable by hand): Φ(x, u) = a x + b u + c x (x + h u), linearised at 0
(A = a, B = b, Φ(0, 0) = 0), so r(x, u) = c x (x + h u). In the tube loop x = e, u = −k e with
|e| ≤ ρ (z = v = δ = 0) and h k = 1, so x + h u = (1 − h k) e = 0: r ≡ 0 on the occupied set.

* box form over x ∈ [−ρ, ρ], u ∈ [−kρ, kρ] (one box, centre 0): ∂r/∂x = c(2x + h u) ∈ ±3cρ,
  ∂r/∂u = c h x ∈ ±c h ρ, so r̄_box = 3cρ·ρ + c h ρ·kρ = (3 + h k) c ρ² = 4cρ² (true sup 2cρ²);
* correlated form: the e-tangent is ∂r/∂x − ∂r/∂u k = c[(x + h u) + x(1 − h k)] with the
  tangent 1 − h k = 0 exactly, so it is c·[x + h u] ∈ ±c(1 + h k)ρ and r̄ = (1 + h k) c ρ² = 2cρ²:
  the K e coupling cancels in the slope and is not bounded twice.
"""

from __future__ import annotations

import numpy as np
import pytest

from workbench.certificates.codesign import codesign_product, repair_product
from workbench.paper.design import design
from workbench.paper.disturbances import disturbance_set
from workbench.paper.guarantee import REGION_GRID, NominalRegion, occupied_set, region_boxes, scaled_disturbance
from workbench.paper.nominal import nominal_model
from workbench.paper.scenario import Scenario
from workbench.spacecraft.partition import AXIS_BLOCKS
from workbench.spacecraft.plant import Plant
from workbench.spacecraft.residual import (
    mean_value_bound_correlated,
    proved_residual_bound,
    proved_residual_bound_correlated,
    sampled_residual_correlated,
)


def _scalar_map(a: float, b: float, c: float, h: float):
    def enclosure(z):
        x, u = z
        return [x * a + u * b + (x * (x + u * h)) * c]
    return enclosure


@pytest.mark.parametrize("rho", [0.5, 0.1, 1e-3])
def test_hand_derived_scalar_case_shows_the_cancellation(rho):
    a, b, c, h, k = 0.9, 0.3, 1.7, 0.5, 2.0          # h k = 1 exactly
    enc = _scalar_map(a, b, c, h)
    A, B, K = np.array([[a]]), np.array([[b]]), np.array([[k]])
    zero = np.zeros(1)
    ell = [((0,), np.array([[rho ** 2]]))]
    corr, hull, nb = mean_value_bound_correlated(enc, A, B, zero, zero, zero, K, zero, zero, ell,
                                                 zero, zero, zero, zero, np.ones(3, int))
    assert nb == 1
    assert np.allclose(hull, ([-rho], [rho], [-k * rho], [k * rho]), rtol=1e-14)
    # correlated: (1 + hk) c ρ² = 2cρ², up to outward rounding only
    assert 2 * c * rho ** 2 <= corr[0] <= 2 * c * rho ** 2 * (1 + 1e-12)
    # the box form through the same code: u an independent box parameter (K = 0), e ∈ [−ρ, ρ]
    box, _, _ = mean_value_bound_correlated(enc, A, B, zero, zero, zero, np.zeros((1, 1)), zero, zero, ell,
                                            np.array([-k * rho]), np.array([k * rho]), zero, zero,
                                            np.ones(3, int))
    assert 4 * c * rho ** 2 <= box[0] <= 4 * c * rho ** 2 * (1 + 1e-12)
    # the true residual on the occupied set is 0, on the box its sup is 2cρ² (at x = ρ, u = kρ)
    e = np.linspace(-rho, rho, 101)
    assert np.all(np.abs(c * e * (e + h * (-k * e))) == 0.0)
    assert np.isclose(abs(c * rho * (rho + h * k * rho)), 2 * c * rho ** 2)


def test_hand_case_with_a_nominal_offset_and_delta():
    """z, v, δ boxes as well: r = c(z + e)(z + e + h(v − k e + δ)) = c(z + e)(z + h v + h δ) (hk = 1).
    Centre p̂ = 0, ρ_z, ρ_v, ρ_δ; slopes: z-tangent c(2x + h u) over the hull, u-tangent c h x,
    e-tangent c(x + h u); so r̄ = c[(2X + hU)ρ_z + hX(ρ_v + ρ_δ) + (X + hU)ρ], X = ρ_z + ρ,
    U = ρ_v + ρ_δ + kρ (the hulls of x and u)."""
    a, b, c, h, k = 1.0, 0.25, 0.8, 0.5, 2.0
    rz, rv, rd, rho = 0.05, 0.3, 0.1, 0.2
    enc = _scalar_map(a, b, c, h)
    one = np.ones(1)
    bound, _, _ = mean_value_bound_correlated(enc, np.array([[a]]), np.array([[b]]), 0 * one, 0 * one, 0 * one,
                                              np.array([[k]]), -rz * one, rz * one, [((0,), np.array([[rho ** 2]]))],
                                              -rv * one, rv * one, -rd * one, rd * one, np.ones(3, int))
    X, U = rz + rho, rv + rd + k * rho
    hand = c * ((2 * X + h * U) * rz + h * X * (rv + rd) + (X + h * U) * rho)
    assert hand <= bound[0] <= hand * (1 + 1e-12)
    # sound against a dense grid of the occupied set
    g = np.linspace(-1, 1, 21)
    Z, E, V, D = np.meshgrid(rz * g, rho * g, rv * g, rd * g, indexing="ij")
    x, u = Z + E, V - k * E + D
    r = c * x * (x + h * u)
    assert np.abs(r).max() <= bound[0]


@pytest.fixture(scope="module")
def paper_tubes():
    """The per-axis co-designed tubes of the paper's scenario at f = 0.3: delay-induced W, and the
    paper box scaled by 0.2 (about the certified fraction on the nonlinear plant)."""
    s = Scenario()
    d = design(s)
    out = {}
    for model, scale in (("delay-induced", 1.0), ("paper-box", 0.2)):
        W = disturbance_set(model, s, d).set
        W = scaled_disturbance(W, scale) if scale != 1.0 else W
        tube, _ = codesign_product(d.A, d.B, W, np.r_[[0.3] * 6], np.array(s.u_max), np.array(s.x_max),
                                   blocks=AXIS_BLOCKS, K_ref=np.array(d.K))
        tube, chk, _ = repair_product(tube, np.asarray(d.A) - np.asarray(d.B) @ tube.K, W)
        assert tube is not None and chk.proved
        out[model] = (tube, scale)
    return s, out


def test_sound_against_sampling_and_optimisation_on_the_spacecraft(paper_tubes):
    s, tubes = paper_tubes
    tube, _ = tubes["delay-induced"]
    plant, lin = Plant.from_scenario(s), nominal_model(s)
    occ = occupied_set(s, "delay-induced", REGION_GRID[-1], tube)
    rb = proved_residual_bound_correlated(plant, lin, **occ)
    assert rb.form == "correlated" and rb.boxes == 64
    smp = sampled_residual_correlated(plant, lin, samples=6000, optimise=2, seed=5, **occ)
    assert np.all(smp <= rb.bound), (smp, rb.bound)
    ratio = rb.bound[:9] / smp[:9]
    assert np.all(ratio < 4.0), ratio          # not loose by more than the mean-value form's factor
    assert np.all(rb.bound[9:] < 1e-8)         # isotropic J: the rate dynamics are linear


def test_sound_with_a_gyroscopic_plant():
    """Non-isotropic J with a thruster offset (the rate residual is nonzero): a joint 12-D
    ellipsoid with off-diagonal Q, a dense K, δ ≠ 0 on every channel."""
    plant = Plant(mass=400.0, J=np.array([[90.0, 1.0, 0.5], [1.0, 110.0, -2.0], [0.5, -2.0, 130.0]]),
                  r_off=np.array([0.01, -0.02, 0.03]), substeps=4)
    from workbench.spacecraft.linearize import linearize
    lin = linearize(plant, np.zeros(12), np.zeros(6), 2.0)
    rng = np.random.default_rng(2)
    M = rng.standard_normal((12, 12))
    scale = np.r_[[0.5] * 3, [0.05] * 3, [0.02] * 3, [0.004] * 3]
    Q = (M @ M.T / 12 + 0.2 * np.eye(12)) * np.outer(scale, scale)
    K = rng.standard_normal((6, 12)) * np.r_[[2.0] * 6, [20.0] * 6][None, :] * 0.1
    zh = np.r_[[5.0] * 3, [0.2] * 3, [0.03] * 3, [0.003] * 3]
    vh, dh = np.r_[[3.0] * 3, [0.2] * 3], np.r_[[0.5] * 3, [0.05] * 3]
    args = dict(K=K, z_lo=-zh, z_hi=zh, ellipsoids=[(tuple(range(12)), Q)], v_lo=-vh, v_hi=vh, d_lo=-dh, d_hi=dh)
    rb = proved_residual_bound_correlated(plant, lin, splits={"z_attitude": 2}, **args)
    smp = sampled_residual_correlated(plant, lin, samples=4000, optimise=1, seed=1, **args)
    assert np.all(smp <= rb.bound), (smp, rb.bound)
    assert np.all(rb.bound[9:] > 1e-6)          # the gyroscopic rate residual is bounded, not dropped


@pytest.mark.parametrize("region", [REGION_GRID[-1], NominalRegion(0.07, 0.006, 0.1, 0.02)],
                         ids=["smallest-grid-region", "study-region"])
@pytest.mark.parametrize("model", ["delay-induced", "paper-box"])
def test_correlated_is_at_most_the_box_bound_on_the_papers_sets(paper_tubes, region, model):
    s, tubes = paper_tubes
    tube, scale = tubes[model]
    plant, lin = Plant.from_scenario(s), nominal_model(s)
    occ = occupied_set(s, model, region, tube, scale)
    boxes = region_boxes(s, region, tube.extents(), tube.consumption() / np.array(s.u_max))
    corr = proved_residual_bound_correlated(plant, lin, **occ)
    box = proved_residual_bound(plant, lin, *boxes)
    assert np.all(corr.bound <= box.bound), corr.bound / box.bound
    # the attitude residual, where x and τ = v − K e meet, gains most
    assert np.max(corr.bound[6:9] / box.bound[6:9]) < 0.9
    # the occupied set lies in the box region: same state hull, inputs clipped to it
    assert np.all(corr.x_lo >= boxes[0] - 1e-12) and np.all(corr.x_hi <= boxes[1] + 1e-12)
    assert np.all(corr.u_lo >= boxes[2]) and np.all(corr.u_hi <= boxes[3])
