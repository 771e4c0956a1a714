"""Set primitives: support of images and sums, membership vs support, containment, volumes."""

import math

import cvxpy as cp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from workbench.sets import Box, Ellipsoid, HPolytope, MinkowskiSum, Zonotope

finite = st.floats(-3.0, 3.0, allow_nan=False, allow_infinity=False)
positive = st.floats(0.05, 3.0)


def vec(n):
    return arrays(float, n, elements=finite)


def mat(n, m):
    return arrays(float, (n, m), elements=finite)


@st.composite
def sets(draw, n=3):
    kind = draw(st.sampled_from(["box", "ellipsoid", "zonotope"]))
    c = draw(vec(n))
    if kind == "box":
        return Box.symmetric(draw(arrays(float, n, elements=positive)), c)
    if kind == "ellipsoid":
        L = draw(mat(n, n))
        return Ellipsoid(c=c, Q=L @ L.T + 0.1 * np.eye(n))
    G = draw(mat(n, draw(st.integers(1, 5))))
    # full-dimensional: fewer than n generators (or nearly parallel ones) make the set a
    # lower-dimensional sliver, and points built on it with round-off lie off it by 1e-16, where
    # the gauge is infinite (not a bug: membership of a set without interior is ill-posed, and
    # tests/core/test_sets_zonotope_membership.py checks the flat case where it is exact); the
    # 0.05·I generators keep σ_min(G) ≥ 0.05
    return Zonotope(c=c, G=np.hstack([G, 0.05 * np.eye(n)]))


def _samples(S, k, rng):
    """Points of S: convex combinations of support points (inside by convexity)."""
    P = S.support_point(rng.standard_normal((4 * k, S.dim)))
    w = rng.dirichlet(np.ones(4), size=k)
    return np.einsum("kj,kjn->kn", w, P.reshape(k, 4, S.dim))


@settings(max_examples=40, deadline=None)
@given(S=sets(), M=mat(2, 3), D=mat(6, 2))
def test_support_of_linear_image_is_support_at_transposed_direction(S, M, D):
    img = S.linear_map(M)
    assert np.allclose(img.support(D), S.support(D @ M), atol=1e-9)
    # and the image's support points are images of points of S, attaining the support
    P = img.support_point(D)
    assert np.allclose(np.einsum("kn,kn->k", D, P), img.support(D), atol=1e-8)


@settings(max_examples=40, deadline=None)
@given(S=sets(), T=sets(), D=mat(8, 3))
def test_support_of_minkowski_sum_adds(S, T, D):
    total = S.minkowski_sum(T)
    assert np.allclose(total.support(D), S.support(D) + T.support(D), atol=1e-9)


@settings(max_examples=30, deadline=None)
@given(S=sets(), seed=st.integers(0, 10**6))
def test_membership_is_consistent_with_support(S, seed):
    rng = np.random.default_rng(seed)
    X = _samples(S, 20, rng)
    assert np.all(S.contains(X, tol=1e-7))
    D = rng.standard_normal((50, S.dim))
    assert np.all(X @ D.T <= S.support(D)[None, :] + 1e-7)
    # a support point lies on the boundary: gauge 1, and pushing it out by 1 % leaves the set
    eta = rng.standard_normal(S.dim)
    p = S.support_point(eta)
    if S.support(eta) - eta @ S.center > 1e-6:
        assert S.gauge(p) == pytest.approx(1.0, abs=1e-6)
        assert not S.contains(S.center + 1.01 * (p - S.center))


def test_gauge_of_zonotope_by_lp_matches_box_closed_form():
    rng = np.random.default_rng(1)
    B = Box.symmetric([1.0, 2.0, 0.5], [0.3, -0.2, 1.0])
    Z = Zonotope.from_box(B)
    X = rng.uniform(-3, 3, (25, 3))
    assert np.allclose(Z.gauge(X), B.gauge(X), atol=1e-8)


def test_minkowski_sum_membership_by_conic_program():
    E = Ellipsoid(Q=np.diag([1.0, 4.0]))
    B = Box.symmetric([1.0, 1.0])
    S = MinkowskiSum([E, B])
    # on the x-axis the sum reaches 1 + 1 = 2; along y, 2 + 1 = 3
    assert S.gauge(np.array([2.0, 0.0])) == pytest.approx(1.0, abs=1e-6)
    assert S.gauge(np.array([0.0, 1.5])) == pytest.approx(0.5, abs=1e-6)
    x = cp.Variable(2)
    prob = cp.Problem(cp.Maximize(x[0] + x[1]), S.constraints(x))
    prob.solve(solver=cp.CLARABEL)
    assert prob.value == pytest.approx(S.support(np.array([1.0, 1.0])), rel=1e-6)


@settings(max_examples=30, deadline=None)
@given(L1=mat(3, 3), L2=mat(3, 3), t=st.floats(0.1, 2.0))
def test_ellipsoid_containment_agrees_with_the_loewner_order(L1, L2, t):
    Q1 = L1 @ L1.T + 0.2 * np.eye(3)
    Q2 = t * (L2 @ L2.T + 0.2 * np.eye(3))
    E1, E2 = Ellipsoid(Q=Q1), Ellipsoid(Q=Q2)
    # same centre: E2 ⊆ E1 ⇔ Q2 ⪯ Q1 (an independent eigenvalue test)
    gap = np.linalg.eigvalsh(Q1 - Q2).min()
    if abs(gap) > 1e-6:
        assert E1.contains_ellipsoid(E2) == (gap >= 0)


def test_ellipsoid_containment_with_offset_matches_sampling():
    E1 = Ellipsoid(Q=np.diag([4.0, 1.0]))
    rng = np.random.default_rng(3)
    for c in ([0.5, 0.0], [1.1, 0.0], [0.0, 0.6], [0.9, 0.3]):
        E2 = Ellipsoid(c=c, Q=np.diag([1.0, 0.16]))
        boundary = E2.support_point(rng.standard_normal((4000, 2)))
        assert E1.contains_ellipsoid(E2) == bool(np.all(E1.contains(boundary, tol=1e-9)))


def test_log_volumes_closed_forms():
    assert Box.symmetric([1.0, 2.0]).log_volume() == pytest.approx(math.log(8.0))
    assert Ellipsoid(Q=np.diag([4.0, 9.0])).log_volume() == pytest.approx(math.log(math.pi * 6.0))
    Z = Zonotope(G=[[1.0, 1.0], [0.0, 1.0]])  # parallelogram of area 4·|det| = 4
    assert Z.log_volume() == pytest.approx(math.log(4.0))
    H = HPolytope.from_box([-1.0, -2.0], [1.0, 2.0])
    assert H.log_volume() == pytest.approx(math.log(8.0))
    assert Zonotope(G=np.ones((3, 2))).log_volume() == -math.inf  # flat: no interior


def test_hpolytope_support_by_lp_matches_box():
    rng = np.random.default_rng(0)
    B = Box.symmetric([1.0, 0.5, 2.0], [0.1, 0.2, 0.3])
    H = HPolytope.from_box(B.lo, B.hi)
    D = rng.standard_normal((10, 3))
    assert np.allclose(H.support(D), B.support(D), atol=1e-9)
    X = rng.uniform(-2.5, 2.5, (50, 3))
    assert np.array_equal(H.contains(X), B.contains(X))
    assert len(HPolytope.from_box([-1, -1], [1, 1]).vertices()) == 4


def test_no_vertex_enumeration_in_twelve_dimensions():
    B = Box.symmetric(np.ones(12))
    with pytest.raises(ValueError, match="vertices"):
        B.vertices()
    Z = B.linear_map(np.random.default_rng(0).standard_normal((12, 12)))
    assert isinstance(Z, Zonotope) and Z.n_generators == 12
    assert Z.support(np.ones(12)) > 0


def test_bad_input_raises_value_errors():
    with pytest.raises(ValueError, match="empty"):
        Box(lo=[1.0], hi=[0.0])
    with pytest.raises(ValueError, match="semidefinite"):
        Ellipsoid(Q=[[1.0, 0.0], [0.0, -1.0]])
    with pytest.raises(ValueError, match="directions"):
        Box.symmetric([1.0, 1.0]).support(np.ones(3))


@settings(max_examples=15, deadline=None)
@given(S=sets(), eta=vec(3))
def test_cvxpy_constraints_reproduce_the_support_function(S, eta):
    """max ηᵀx over the cvxpy constraints equals the closed-form support (an independent solver path)."""
    x = cp.Variable(3)
    prob = cp.Problem(cp.Maximize(eta @ x), S.constraints(x))
    prob.solve(solver=cp.CLARABEL)
    assert prob.status == "optimal"
    assert prob.value == pytest.approx(S.support(eta), rel=1e-6, abs=1e-6)


def test_scaled_and_translated_sets_keep_their_type_and_support():
    rng = np.random.default_rng(7)
    D = rng.standard_normal((20, 2))
    for S in (Box.symmetric([1.0, 2.0], [0.5, 0.0]), Ellipsoid(c=[1.0, 1.0], Q=np.diag([1.0, 3.0])),
              Zonotope(c=[0.0, 1.0], G=[[1.0, 0.3], [0.2, 1.0]])):
        T = S.scaled(2.0).translate([1.0, -1.0])
        assert type(T) is type(S)
        expected = 2.0 * (S.support(D) - D @ S.center) + D @ (S.center + np.array([1.0, -1.0]))
        assert np.allclose(T.support(D), expected)


def test_projection_and_outline_for_plots():
    E = Ellipsoid(Q=np.diag([1.0, 4.0, 9.0]))
    P = E.project((0, 2))
    assert isinstance(P, Ellipsoid) and np.allclose(P.Q, np.diag([1.0, 9.0]))
    pts = P.outline(64)
    assert pts.shape == (64, 2) and np.allclose(P.gauge(pts), 1.0)
    Z = Zonotope(G=np.random.default_rng(0).standard_normal((12, 30))).project((0, 1))
    ang = np.linspace(0, 2 * np.pi, 16, endpoint=False)
    outer = HPolytope.outer_from_support(Z, np.c_[np.cos(ang), np.sin(ang)])
    assert np.all(outer.contains(Z.outline(32), tol=1e-9))
    with pytest.raises(ValueError, match="2-D"):
        E.outline()


# ---------------------------------------------------------------- containment, ⊖, sampling, plot
def test_exact_containment_between_sets():
    from workbench.sets import Box, Ellipsoid, HPolytope, Zonotope

    B = Box.symmetric([1.0, 2.0])
    E_in = Ellipsoid(Q=np.diag([1.0, 4.0]))           # touches the box's facets
    assert B.contains_set(E_in) and not B.contains_set(E_in.scaled(1.01))
    Z = Zonotope(G=[[0.5, 0.5], [1.0, -1.0]])
    assert B.contains_set(Z) and not Box.symmetric([0.9, 2.0]).contains_set(Z)
    E = Ellipsoid(Q=np.diag([2.0, 8.0]))              # circumscribes the box exactly (corner gauge 1)
    assert E.contains_set(B) and not E.scaled(0.999).contains_set(B)
    assert E.contains_set(E_in) and not E_in.contains_set(E)
    H = HPolytope.from_box(-np.ones(2), np.ones(2))
    assert H.contains_set(Ellipsoid(Q=np.eye(2))) and not H.contains_set(Ellipsoid(Q=1.1 * np.eye(2)))
    with pytest.raises(NotImplementedError, match="no exact test"):
        Z.contains_set(B)


def test_pontryagin_difference_of_a_box_by_support_functions():
    from workbench.sets import Box, Ellipsoid

    B = Box.symmetric([3.0, 2.0], center=[1.0, 0.0])
    D = B.pontryagin_difference(Ellipsoid(Q=np.diag([1.0, 0.25])))
    assert np.allclose(D.lo, [-1.0, -1.5]) and np.allclose(D.hi, [3.0, 1.5])
    # x ⊕ E ⊆ B for every corner x of B ⊖ E
    E = Ellipsoid(Q=np.diag([1.0, 0.25]))
    assert all(B.contains_set(E.translate(v)) for v in D.vertices())
    with pytest.raises(ValueError, match="empty in coordinate 1"):
        B.pontryagin_difference(Box.symmetric([1.0, 2.5]))


def test_samples_lie_in_the_set_and_are_uniform_where_promised():
    from workbench.sets import Box, Ellipsoid, Zonotope

    rng = np.random.default_rng(0)
    for S in (Box.symmetric([1.0, 2.0]), Ellipsoid(Q=np.diag([1.0, 4.0]), c=[1.0, 0.0]),
              Zonotope(G=[[1.0, 0.3, 0.0], [0.0, 1.0, 0.5]])):
        X = S.sample(2000, rng)
        assert X.shape == (2000, 2) and np.all(S.contains(X, tol=1e-9))
    # uniform in the unit disc: P(‖x‖ ≤ 1/2) = 1/4
    X = Ellipsoid(Q=np.eye(2)).sample(20000, 1)
    assert np.mean(np.linalg.norm(X, axis=1) <= 0.5) == pytest.approx(0.25, abs=0.015)


def test_plot_draws_the_projection():
    import matplotlib

    matplotlib.use("Agg")
    from workbench.sets import Box

    ax = Box.symmetric([1.0, 2.0, 3.0]).plot(coords=(0, 2))
    xy = ax.patches[0].get_xy()
    assert np.allclose(xy[:, 0].max(), 1.0) and np.allclose(xy[:, 1].max(), 3.0)
