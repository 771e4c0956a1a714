"""The one sampling rule of ``ConvexSet.sample(n, rng, mode)``: closed-form moments per mode.

'uniform' draws the set's parameter uniformly (ξ ~ U[−1, 1]^g for a box or zonotope, z uniform
in the unit ball for an ellipsoid); 'extreme' draws its extreme points (ξ ∈ {±1}^g, the sphere).
"""

import numpy as np
import pytest

from workbench.sets import Box, Ellipsoid, MinkowskiSum, Zonotope
from workbench.sets.base import LinearImage
from workbench.simulation import LinearPlant

N = 40000


def test_box_uniform_has_the_uniform_moments_and_extreme_gives_vertices():
    B = Box(lo=np.array([-1.0, 0.0, 2.0]), hi=np.array([1.0, 4.0, 3.0]))
    X = B.sample(N, 0)
    xi = (X - B.center) / B.radius  # U[−1, 1]: mean 0, E ξ² = 1/3, E|ξ| = 1/2
    np.testing.assert_allclose(xi.mean(axis=0), 0.0, atol=0.02)
    np.testing.assert_allclose((xi ** 2).mean(axis=0), 1 / 3, atol=0.01)
    V = B.sample(200, 1, "extreme")
    np.testing.assert_array_equal(np.abs((V - B.center) / B.radius), 1.0)


def test_square_zonotope_uniform_is_uniform_in_its_generator_coordinates():
    G = np.array([[2.0, 1.0], [0.0, 1.0]])
    Z = Zonotope(G=G, c=np.array([1.0, -1.0]))
    xi = np.linalg.solve(G, (Z.sample(N, 2) - Z.center).T).T
    np.testing.assert_allclose(np.abs(xi).mean(axis=0), 0.5, atol=0.01)
    assert np.all(np.abs(xi) <= 1 + 1e-12)
    corners = np.linalg.solve(G, (Z.sample(100, 3, "extreme") - Z.center).T).T
    np.testing.assert_allclose(np.abs(corners), 1.0, atol=1e-12)


def test_three_generator_zonotope_uniform_is_the_sum_of_three_uniforms():
    """x = ξ₁ + ξ₂ + ξ₃, ξ ~ U[−1, 1]³ (a 3-generator zonotope in R¹, not uniform on [−3, 3]):
    density (3 − s²)/8 on |s| ≤ 1 and (3 − |s|)²/16 on 1 ≤ |s| ≤ 3, so E|x| = 13/16 and
    E x² = 3 · 1/3 = 1."""
    x = Zonotope(G=np.ones((1, 3))).sample(200000, 4)[:, 0]
    assert abs(np.abs(x).mean() - 13 / 16) < 0.005
    assert abs(np.mean(x ** 2) - 1.0) < 0.01


def test_ellipsoid_uniform_has_the_ball_moment_and_extreme_lies_on_the_boundary():
    E = Ellipsoid(Q=np.diag([4.0, 1.0, 9.0]))
    z = np.linalg.solve(E.L, (E.sample(N, 5) - E.center).T).T
    d = 3  # uniform in the unit ball of R^d: E‖z‖² = d / (d + 2)
    assert abs(np.mean(np.sum(z ** 2, axis=1)) - d / (d + 2)) < 0.01
    np.testing.assert_allclose(E.gauge(E.sample(50, 6, "extreme")), 1.0, atol=1e-9)


@pytest.mark.parametrize("mode", ["uniform", "extreme"])
def test_images_and_sums_sample_their_parts_and_stay_inside(mode):
    B = Box.symmetric(np.array([1.0, 2.0]))
    Z = Zonotope(G=np.array([[1.0, 0.5, 0.2], [0.0, 1.0, -0.3]]))
    M = np.array([[1.0, 2.0], [0.5, -1.0]])
    S = MinkowskiSum([B, Z])
    L = LinearImage(B, M)
    r1, r2 = np.random.default_rng(7), np.random.default_rng(7)
    np.testing.assert_array_equal(S.sample(1, r1, mode)[0], B.sample(1, r2, mode)[0] + Z.sample(1, r2, mode)[0])
    r1, r2 = np.random.default_rng(8), np.random.default_rng(8)
    np.testing.assert_array_equal(L.sample(1, r1, mode)[0], M @ B.sample(1, r2, mode)[0])
    for T in (S, L):
        # a sum's membership is a conic program (accurate to ~1e-8): 'extreme' points sit on the
        # boundary, so the support inequality p·d ≤ h(d) is checked too, exactly, in 64 directions
        P = T.sample(300, 9, mode)
        assert np.all(T.contains(P, tol=1e-6))
        D = np.stack([np.cos(np.linspace(0, 2 * np.pi, 64)), np.sin(np.linspace(0, 2 * np.pi, 64))], 1)
        assert np.all(P @ D.T <= T.support(D)[None, :] + 1e-12)


def test_one_point_at_a_time_equals_a_batch_for_boxes_and_zonotopes():
    for S in (Box.symmetric(np.array([1.0, 2.0, 3.0])), Zonotope(G=np.arange(12.0).reshape(3, 4))):
        r = np.random.default_rng(10)
        one = np.array([S.sample(1, r)[0] for _ in range(5)])
        np.testing.assert_allclose(one, S.sample(5, 10), rtol=0, atol=1e-12)


def test_linear_plant_draws_by_the_same_rule():
    W = Box.symmetric(np.array([0.1, 0.2]))
    plant = LinearPlant(np.eye(2), np.zeros((2, 1)), W, seed=11, mode="extreme")
    x1 = plant.step(np.zeros(2), np.zeros(1))
    np.testing.assert_array_equal(x1, W.sample(1, 11, "extreme")[0])


def test_a_bad_mode_or_count_names_the_parameter():
    B = Box.symmetric(np.ones(2))
    with pytest.raises(ValueError, match="mode 'gaussian'"):
        B.sample(3, 0, "gaussian")
    with pytest.raises(ValueError, match="n must be a whole number"):
        B.sample(-1, 0)
