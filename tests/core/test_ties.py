"""The tie rule (``workbench.ties``): choices among values equal up to round-off do not move when
the inputs move by 1e-12 relative (the size of machine-to-machine differences, far below
``TIE_RTOL`` = 1e-9), and genuinely different values are still ranked by value."""

from types import SimpleNamespace

import numpy as np
import pytest

from workbench.certificates import check_rpi
from workbench.certificates.switched import exact_mode_checks, zonotope_vertices
from workbench.control.tightening import TighteningError, tighten_boxes
from workbench.sets import Box, Ellipsoid, Zonotope
from workbench.ties import TIE_RTOL, argmax_tied, argmin_tied, exceeds, order_tied, tied_group

from perturbations import PERTURBATION, SEEDS, perturbed, perturbed_bounds
from systems import lqr_gain, mpc_data, triple_integrator_axes


def _perturbed_dense(M, rng: np.random.Generator) -> np.ndarray:
    """M + 1e-12 · max|M| · Ξ, Ξ ~ N(0, 1) per entry: zeros move too (entrywise-relative
    perturbations keep a diagonal matrix diagonal, and its sign symmetries exact)."""
    M = np.asarray(M, float)
    return M + PERTURBATION * np.abs(M).max() * rng.standard_normal(M.shape)


# ----------------------------------------------------------------------------- the helpers

def test_argmin_and_argmax_take_the_first_index_among_values_tied_to_round_off():
    v = np.array([2.0, 1.0 + 1e-13, 1.0, 3.0, 3.0 - 2e-13])
    for seed in SEEDS:
        p = perturbed(v, np.random.default_rng(seed))
        assert argmin_tied(p) == 1 and argmax_tied(p) == 3
        assert list(tied_group(p)) == [1, 2] and list(tied_group(p, largest=True)) == [3, 4]
    # a difference of 1e-6 relative is a real one: the plain argmin's answer
    w = np.array([2.0, 1.0 + 1e-6, 1.0])
    assert argmin_tied(w) == int(np.argmin(w)) == 2


def test_scale_ties_values_that_are_zero_up_to_round_off_and_nan_is_never_chosen():
    assert argmin_tied([3e-17, -1e-17, 5.0]) == 1            # purely relative: -1e-17 < 3e-17
    assert argmin_tied([3e-17, -1e-17, 5.0], scale=1.0) == 0  # both are 0 on a scale of 1
    assert argmin_tied([np.nan, 2.0, 2.0]) == 1 and argmax_tied([np.nan, 2.0, 1.0]) == 1
    assert argmin_tied([np.nan, np.nan]) == 0
    rows = np.array([[1.0, 2.0, 2.0 + 1e-13], [5.0, 5.0, 1.0]])
    assert argmax_tied(rows, axis=1).tolist() == [1, 0]


def test_order_tied_keeps_index_order_within_ties_under_perturbation():
    v = np.array([3.0, 1.0 + 1e-13, 1.0, 2.0, 1.0 - 1e-14, 3.0 + 1e-13])
    for seed in SEEDS:
        p = perturbed(v, np.random.default_rng(seed))
        assert order_tied(p).tolist() == [1, 2, 4, 3, 0, 5]
        assert order_tied(p, descending=True).tolist() == [0, 5, 3, 1, 2, 4]


def test_exceeds_needs_more_than_the_tie_tolerance():
    assert not exceeds(1.0 + 1e-12, 1.0) and exceeds(1.0 + 10 * TIE_RTOL, 1.0)
    assert exceeds(np.array([1.0, 2.0]), np.array([1.0 - 1e-13, 1.0])).tolist() == [False, True]
    # a running best starts at −inf: any finite value exceeds it, −inf does not; inf ties only inf
    assert exceeds(np.array([1e300, -np.inf]), np.full(2, -np.inf)).tolist() == [True, False]
    assert argmax_tied([1e308, np.inf, np.inf]) == 1


# ----------------------------------------------------------------------------- the tightening
# Three identical double-integrator axes (tests/systems.py): whatever is measured per axis ties
# exactly between the axes, as the three forces of a symmetric vehicle do.

#: |p| ≤ 200, |v| ≤ 2 per axis; |u| ≤ 20.
X_BOX, U_BOX = np.tile([200.0, 2.0], 3), np.full(3, 20.0)
BOUNDS = SimpleNamespace(x_min=tuple(-X_BOX), x_max=tuple(X_BOX), u_min=tuple(-U_BOX), u_max=tuple(U_BOX))


@pytest.fixture(scope="module")
def axes_K():
    A, B = triple_integrator_axes()
    return lqr_gain(mpc_data(A, B, 10, X_BOX, U_BOX))


def _tighten(b, K, E):
    return tighten_boxes(b.x_min, b.x_max, b.u_min, b.u_max, K, E)


def _message(b, K, E) -> str:
    with pytest.raises(TighteningError) as info:
        _tighten(b, K, E)
    return str(info.value)


def test_the_tightening_error_is_the_same_under_perturbed_gain_set_and_bounds(axes_K):
    """u0, u1, u2 tie (identical axes); a position box of radius 200 also fits exactly. Perturbing
    K, the box's radius and every bound by 1e-12 relative changes neither the names nor the text."""
    K = axes_K
    r = np.tile([200.0, 0.0], 3)
    base = _message(BOUNDS, K, Box.symmetric(r))
    assert "input constraints u0, u1, u2 are empty" in base
    for seed in SEEDS:
        rng = np.random.default_rng(seed)
        assert _message(perturbed_bounds(BOUNDS, rng), perturbed(K, rng), Box.symmetric(perturbed(r, rng))) == base


def test_a_zonotope_tube_names_the_tied_worst_then_the_others_under_perturbation():
    """Generators (shape) and centre perturbed: the positions x0, x2, x4 (300 of ±200, tied)
    first, then the velocity x1 (2.5 of ±2, a different margin) as 'also empty', every time."""
    G = np.diag([300.0, 2.5, 300.0, 0.1, 300.0, 0.1])
    G = np.hstack([G, 0.01 * np.ones((6, 1))])  # a coupling generator, the same for every state
    K = np.zeros((3, 6))
    base = _message(BOUNDS, K, Zonotope(G=G, c=np.zeros(6)))
    assert base.startswith("tightening: state constraints x0, x2, x4 are empty")
    assert "(also empty: x1)" in base
    for seed in SEEDS:
        rng = np.random.default_rng(seed)
        E = Zonotope(G=perturbed(G, rng), c=1e-12 * rng.standard_normal(6))
        assert _message(perturbed_bounds(BOUNDS, rng), perturbed(K, rng), E) == base


def test_an_exact_fit_fits_on_every_perturbation():
    """A tube exactly as wide as the position box leaves one point (width 0 up to round-off, here
    ≤ 1e-12 · 400), not an empty set, whichever way the perturbation crosses the bounds."""
    K = np.zeros((3, 6))
    r = np.tile([200.0, 0.0], 3)
    pos = slice(0, 6, 2)
    for seed in SEEDS:
        rng = np.random.default_rng(seed)
        t = _tighten(perturbed_bounds(BOUNDS, rng), K, Box.symmetric(perturbed(r, rng)))
        assert np.all(t.x_min[pos] <= t.x_max[pos])
        assert np.allclose(t.x_max[pos], 0.0, atol=4 * PERTURBATION * 200.0)
        assert np.allclose(t.x_margin[pos], 0.0, atol=TIE_RTOL)


def test_ellipsoid_tightening_margins_move_by_round_off_only(axes_K):
    """E = {e : eᵀQ⁻¹e ≤ 1} with a perturbed (symmetric) shape: it fits on every perturbation and
    the margins move by ≤ 1e-10 (absolute, as fractions of each range)."""
    K = axes_K
    Q = np.diag(np.linspace(1e-4, 1e-3, 6))
    base = _tighten(BOUNDS, K, Ellipsoid(Q=Q))
    for seed in SEEDS:
        rng = np.random.default_rng(seed)
        Qp = perturbed(Q, rng)
        t = _tighten(perturbed_bounds(BOUNDS, rng), perturbed(K, rng), Ellipsoid(Q=0.5 * (Qp + Qp.T)))
        assert np.allclose(t.u_margin, base.u_margin, rtol=0, atol=1e-10)
        assert np.allclose(t.x_margin, base.x_margin, rtol=0, atol=1e-10)


# ----------------------------------------------------------------------------- exact checks

def test_the_refuting_witness_and_the_worst_vertex_are_the_same_under_perturbation():
    """E the unit disc, A = 0.9 I, W = [−0.2, 0.2]²: the four vertices of W are equally bad
    (γ = 0.9 + 0.2√2 > 1 in exact arithmetic, tied to round-off), so the witness's w and the
    switched check's worst vertex are the first vertex on every perturbation of A, E and W."""
    A, Q, r = 0.9 * np.eye(2), np.eye(2), np.array([0.2, 0.2])
    G = np.diag(r)
    base = check_rpi(Ellipsoid(Q=Q), A, Box.symmetric(r))
    assert base.verdict == "refuted"
    assert base.growth_lower == pytest.approx(0.9 + 0.2 * np.sqrt(2), rel=1e-9)
    w0 = np.asarray(base.witness["w"])
    vertex0 = exact_mode_checks(Ellipsoid(Q=Q), [A], Zonotope(G=G)).parts[-1].details["worst_vertex"]
    assert vertex0 == 0
    for seed in SEEDS:
        rng = np.random.default_rng(seed)
        Qp = _perturbed_dense(Q, rng)
        p = check_rpi(Ellipsoid(Q=0.5 * (Qp + Qp.T)), _perturbed_dense(A, rng), Box.symmetric(perturbed(r, rng)))
        assert p.verdict == "refuted"
        assert np.allclose(p.witness["w"], w0, rtol=0, atol=1e-11)  # the same vertex (to 1e-12 · 0.2)
        Wp = Zonotope(G=_perturbed_dense(G, rng))
        m = exact_mode_checks(Ellipsoid(Q=0.5 * (Qp + Qp.T)), [_perturbed_dense(A, rng)], Wp).parts[-1]
        assert m.details["worst_vertex"] == vertex0
        assert np.allclose(zonotope_vertices(Wp)[m.details["worst_vertex"]], zonotope_vertices(Zonotope(G=G))[vertex0],
                           atol=1e-11)
