"""The tie rule (``workbench.ties``): choices among values equal up to round-off do not move when
the inputs move by 1e-12 relative (the size of machine-to-machine differences, far below
``TIE_RTOL`` = 1e-9), and genuinely different values are still ranked by value."""

from types import SimpleNamespace

import numpy as np
import pytest

from workbench.certificates import check_rpi
from workbench.certificates.switched import exact_mode_checks, zonotope_vertices
from workbench.control.tightening import TighteningError
from workbench.paper.design import tighten
from workbench.paper.tube_policy import _least_input, input_share
from workbench.sets import Box, Ellipsoid, Zonotope
from workbench.ties import TIE_RTOL, argmax_tied, argmin_tied, exceeds, order_tied, tied_group

#: Relative size of the perturbations: what another CPU's kernels change.
PERTURBATION = 1e-12
SEEDS = range(8)


def _perturbed(a, rng: np.random.Generator) -> np.ndarray:
    """a · (1 + 1e-12 ξ), ξ ~ N(0, 1) per entry."""
    a = np.asarray(a, float)
    return a * (1.0 + PERTURBATION * rng.standard_normal(a.shape))


def _perturbed_dense(M, rng: np.random.Generator) -> np.ndarray:
    """M + 1e-12 · max|M| · Ξ, Ξ ~ N(0, 1) per entry: zeros move too (entrywise-relative
    perturbations keep a diagonal matrix diagonal, and its sign symmetries exact)."""
    M = np.asarray(M, float)
    return M + PERTURBATION * np.abs(M).max() * rng.standard_normal(M.shape)


# ----------------------------------------------------------------------------- the helpers

def test_argmin_and_argmax_take_the_first_index_among_values_tied_to_round_off():
    v = np.array([2.0, 1.0 + 1e-13, 1.0, 3.0, 3.0 - 2e-13])
    for seed in SEEDS:
        p = _perturbed(v, np.random.default_rng(seed))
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
        p = _perturbed(v, np.random.default_rng(seed))
        assert order_tied(p).tolist() == [1, 2, 4, 3, 0, 5]
        assert order_tied(p, descending=True).tolist() == [0, 5, 3, 1, 2, 4]


def test_exceeds_needs_more_than_the_tie_tolerance():
    assert not exceeds(1.0 + 1e-12, 1.0) and exceeds(1.0 + 10 * TIE_RTOL, 1.0)
    assert exceeds(np.array([1.0, 2.0]), np.array([1.0 - 1e-13, 1.0])).tolist() == [False, True]
    # a running best starts at −inf: any finite value exceeds it, −inf does not; inf ties only inf
    assert exceeds(np.array([1e300, -np.inf]), np.full(2, -np.inf)).tolist() == [True, False]
    assert argmax_tied([1e308, np.inf, np.inf]) == 1


# ----------------------------------------------------------------------------- the tightening

def _message(scenario, K, E) -> str:
    with pytest.raises(TighteningError) as info:
        tighten(scenario, SimpleNamespace(K=K), E)
    return str(info.value)


def _perturbed_scenario(scenario, rng):
    return SimpleNamespace(**{k: tuple(_perturbed(getattr(scenario, k), rng))
                              for k in ("x_min", "x_max", "u_min", "u_max")})


def test_the_tightening_error_is_the_same_under_perturbed_gain_set_and_bounds(scenario, paper_design):
    """Fx, Fy, Fz tie (to ~1e-13); a position box of radius 200 also fits exactly. Perturbing K,
    the box's radius and every bound by 1e-12 relative changes neither the names nor the text."""
    K = np.asarray(paper_design.K, float)
    r = np.r_[np.full(3, 200.0), np.zeros(9)]
    base = _message(scenario, K, Box.symmetric(r))
    assert "input constraints Fx, Fy, Fz are empty" in base
    for seed in SEEDS:
        rng = np.random.default_rng(seed)
        assert _message(_perturbed_scenario(scenario, rng), _perturbed(K, rng), Box.symmetric(_perturbed(r, rng))) == base


def test_a_zonotope_tube_names_the_tied_worst_then_the_others_under_perturbation(scenario, paper_design):
    """Generators (shape) and centre perturbed: px, py, pz (300 of ±200, tied) first, then vx (a
    different margin) as 'also empty', on every perturbation."""
    G = np.diag(np.r_[np.full(3, 300.0), 2.5, 0.1, 0.1, np.zeros(6)])
    G = np.hstack([G, 0.01 * np.ones((12, 1))])  # a coupling generator, the same for px, py, pz
    K = np.zeros((6, 12))
    base = _message(scenario, K, Zonotope(G=G, c=np.zeros(12)))
    assert base.startswith("tightening: state constraints px, py, pz are empty")
    assert "(also empty: vx)" in base
    for seed in SEEDS:
        rng = np.random.default_rng(seed)
        E = Zonotope(G=_perturbed(G, rng), c=1e-12 * rng.standard_normal(12))
        assert _message(_perturbed_scenario(scenario, rng), _perturbed(K, rng), E) == base


def test_an_exact_fit_fits_on_every_perturbation(scenario):
    """A tube exactly as wide as the position box leaves one point (width 0 up to round-off, here
    ≤ 1e-12 · 400 m), not an empty set, whichever way the perturbation crosses the bounds."""
    K = np.zeros((6, 12))
    r = np.r_[np.full(3, 200.0), np.zeros(9)]
    for seed in SEEDS:
        rng = np.random.default_rng(seed)
        t = tighten(_perturbed_scenario(scenario, rng), SimpleNamespace(K=K), Box.symmetric(_perturbed(r, rng)))
        assert np.all(t.x_min[:3] <= t.x_max[:3])
        assert np.allclose(t.x_max[:3], 0.0, atol=4 * PERTURBATION * 200.0)
        assert np.allclose(t.x_margin[:3], 0.0, atol=TIE_RTOL)


def test_ellipsoid_tightening_margins_move_by_round_off_only(scenario, paper_design):
    """E = {e : eᵀQ⁻¹e ≤ 1} with a perturbed (symmetric) shape: it fits on every perturbation and
    the margins move by ≤ 1e-10 (absolute, as fractions of each range)."""
    K = np.asarray(paper_design.K, float)
    Q = np.diag(np.linspace(1e-4, 1e-3, 12))
    base = tighten(scenario, paper_design, Ellipsoid(Q=Q))
    for seed in SEEDS:
        rng = np.random.default_rng(seed)
        Qp = _perturbed(Q, rng)
        t = tighten(_perturbed_scenario(scenario, rng), SimpleNamespace(K=_perturbed(K, rng)),
                    Ellipsoid(Q=0.5 * (Qp + Qp.T)))
        assert np.allclose(t.u_margin, base.u_margin, rtol=0, atol=1e-10)
        assert np.allclose(t.x_margin, base.x_margin, rtol=0, atol=1e-10)


# ----------------------------------------------------------------------------- the tube choice

def _fits(shares, names):
    return [(float(s), n, "paper-box", None) for s, n in zip(shares, names)]


def test_least_input_ranking_keeps_the_first_listed_of_tied_shares():
    """Shares equal to 3e-13 (two tubes that use the same input) go to the one listed first on
    every perturbation; a share smaller by 1e-6 relative wins on every perturbation."""
    names = ["mrpi-eps", "lmi-logdet", "lmi-trace"]
    tied = np.array([0.866351542213, 0.866351542213 * (1 + 3e-13), 0.95])
    apart = np.array([0.866351542213, 0.866351542213 * (1 - 1e-6), 0.95])
    for seed in SEEDS:
        rng = np.random.default_rng(seed)
        assert _least_input(_fits(_perturbed(tied, rng), names))[1] == "mrpi-eps"
        assert _least_input(_fits(_perturbed(apart, rng), names))[1] == "lmi-logdet"


def test_least_input_choice_between_tightenings_of_perturbed_tubes(scenario, paper_design):
    """The shares come from the tightening of the same ellipsoid, once as given and once perturbed
    by 1e-12 (K, shape, bounds): they agree to round-off (≤ 1e-10 relative), so the choice is the
    first candidate on every perturbation, whichever share round-off made smaller."""
    K = np.asarray(paper_design.K, float)
    Q = np.diag(np.linspace(1e-4, 1e-3, 12))

    def share(sc, K_, Q_) -> float:
        t = tighten(sc, SimpleNamespace(K=K_), Ellipsoid(Q=0.5 * (Q_ + Q_.T)))
        return input_share(t.u_consumed_lo, t.u_consumed_hi, np.asarray(sc.u_min), np.asarray(sc.u_max))

    first = share(scenario, K, Q)
    for seed in SEEDS:
        rng = np.random.default_rng(seed)
        second = share(_perturbed_scenario(scenario, rng), _perturbed(K, rng), _perturbed(Q, rng))
        assert second == pytest.approx(first, rel=1e-10)
        assert _least_input(_fits([first, second], ["as given", "perturbed"]))[1] == "as given"
        assert _least_input(_fits([second, first], ["perturbed", "as given"]))[1] == "perturbed"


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
        p = check_rpi(Ellipsoid(Q=0.5 * (Qp + Qp.T)), _perturbed_dense(A, rng), Box.symmetric(_perturbed(r, rng)))
        assert p.verdict == "refuted"
        assert np.allclose(p.witness["w"], w0, rtol=0, atol=1e-11)  # the same vertex (to 1e-12 · 0.2)
        Wp = Zonotope(G=_perturbed_dense(G, rng))
        m = exact_mode_checks(Ellipsoid(Q=0.5 * (Qp + Qp.T)), [_perturbed_dense(A, rng)], Wp).parts[-1]
        assert m.details["worst_vertex"] == vertex0
        assert np.allclose(zonotope_vertices(Wp)[m.details["worst_vertex"]], zonotope_vertices(Zonotope(G=G))[vertex0],
                           atol=1e-11)
