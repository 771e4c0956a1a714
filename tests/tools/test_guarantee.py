"""The residual–tube fixed point, product tubes, flags and the nonlinear Monte Carlo (issue 11).

* A per-axis product tube marked proved passes an independent check: per block, the exact
  dual of ``test_codesign.independent_growth`` on the block disturbance, and a brute-force
  sample of successors A_cl e + w (e on the boundary of ΠE_b, w a vertex of W) inside ΠE_b.
* ``certified_nonlinear`` only when the fixed point converged; a non-converged point is never
  exported as certified, even when its last iterate is proved for W_model ⊕ r_in.
* A small Monte Carlo (50 runs) of a set certified for the nonlinear plant, on a scenario where
  the fixed point converges (Δu_max / 10, nominal region 0.02 rad, 0.002 rad/s, 5 % force):
  0 exits when the delay assumption holds (no delay), every assumption counted; with random
  delays the Δu assumption of the delay-induced model fails and the count says so.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from workbench.certificates.codesign import block_disturbance, codesign_product, exact_check_product
from workbench.spacecraft.partition import AXIS_BLOCKS
from workbench.paper.disturbances import disturbance_set
from workbench.paper.guarantee import NominalRegion, export, fixed_point, monte_carlo
from workbench.paper.scenario import Scenario
from workbench.sets import Ellipsoid
from workbench.paper.design import design

from test_codesign import independent_growth


def test_product_tube_marked_proved_passes_independent_checks():
    s = Scenario()
    d = design(s)
    W = disturbance_set("delay-induced", s, d).set
    tube, _ = codesign_product(d.A, d.B, W, 0.3, np.array(s.u_max), np.array(s.x_max), blocks=AXIS_BLOCKS,
                               K_ref=np.array(d.K))
    A_cl = np.asarray(d.A) - np.asarray(d.B) @ tube.K
    chk = exact_check_product(tube, A_cl, W)
    assert chk.proved
    for b, ((sx, _), Q) in enumerate(zip(tube.blocks, tube.Qs)):
        up, low = independent_growth(Ellipsoid(Q=Q), A_cl[np.ix_(list(sx), list(sx))],
                                     block_disturbance(tube, A_cl, W, b))
        assert low <= up + 1e-9 and up <= 1.0 + 1e-7
    # brute force: boundary points of the product, every vertex of W
    rng = np.random.default_rng(0)
    E = np.zeros((4000, 12))
    for (sx, _), Q in zip(tube.blocks, tube.Qs):
        z = rng.standard_normal((4000, 2))
        z /= np.linalg.norm(z, axis=1, keepdims=True) / rng.uniform(0.9, 1.0, (4000, 1))
        E[:, list(sx)] = z @ np.linalg.cholesky(Q).T
    G = W.G
    m = G.shape[1]
    signs = ((np.arange(2 ** m)[:, None] >> np.arange(m)[None, :]) & 1) * 2.0 - 1.0
    Wv = W.center + signs @ G.T
    pick = rng.integers(0, len(Wv), 4000)
    succ = E @ A_cl.T + Wv[pick]
    assert np.all(tube.gauge(succ) <= 1.0 + 1e-9)


@pytest.mark.slow
def test_non_converged_point_is_never_certified():
    s = dataclasses.replace(Scenario(), sim_steps=10)
    fp = fixed_point(s, "delay-induced", 0.3, NominalRegion(0.07, 0.006, 0.1, 0.02), max_iter=2)
    assert not fp.converged
    assert not fp.certified_nonlinear
    row = fp.row(s, NominalRegion(0.07, 0.006, 0.1, 0.02))
    assert row["certified_nonlinear"] is False
    assert export(fp, s)["status"] != "certified-nonlinear"
    if fp.proved_model:  # proved for W_model ⊕ r_in only: says so
        assert "NOT certified" in export(fp, s)["status"]


@pytest.fixture(scope="module")
def certified(once):
    s0 = Scenario()
    s = dataclasses.replace(s0, du_max=tuple(np.array(s0.du_max) * 0.1), sim_steps=20)
    reg = NominalRegion(0.02, 0.002, 0.05, 0.01)
    return once("guarantee_certified",
                lambda: (s, reg, fixed_point(s, "delay-induced", 0.3, reg, max_iter=6)))


@pytest.mark.slow
def test_fixed_point_converges_on_the_reduced_scenario(certified):
    s, reg, fp = certified
    assert fp.converged and fp.certified_nonlinear
    last = fp.iterations[-1]
    assert np.all(np.array(last["r_out"]) <= np.array(last["r_in"]))
    assert export(fp, s)["status"] == "certified-nonlinear"


@pytest.mark.slow
def test_monte_carlo_of_a_certified_set(certified):
    s, reg, fp = certified
    mc = monte_carlo(s, fp, reg, runs=50, delays="none")
    assert mc["exit_steps"] == 0
    assert mc["input_violations"] == 0 and mc["region_violations"] == 0 and mc["nominal_violations"] == 0
    dl = monte_carlo(s, fp, reg, runs=50, delays="random")
    for key in ("du_violations", "input_violations", "region_violations", "nominal_violations"):
        assert key in dl and dl[key] >= 0
    if dl["exit_steps"] > 0:  # exits under delay only with the Δu assumption failing
        assert dl["du_violations"] > 0


# ------------------------------------------------------------------ largest certified fraction of W

from workbench.certificates.exact import check_rpi  # noqa: E402
from workbench.paper.guarantee import (  # noqa: E402
    BUDGET_RTOL,
    REGION_GRID,
    evaluate_fraction,
    largest_certified_fraction,
    scaled_disturbance,
)


@pytest.fixture(scope="module")
def linear_brackets():
    """Paper scenario, paper box, f = 0.2 and 0.3, coarse (tol 0.05, ≤ 6 evaluations): ~1 s CPU."""
    s = Scenario()
    return s, largest_certified_fraction(s, "paper-box", (0.2, 0.3), on="linear", tol=0.05, max_evals=6)


def _independent_proof(s, b):
    """check_rpi per block of the returned product tube for the returned W, rebuilt from s·w̄, and
    a sampled brute force of successors A_cl e + w (e in ΠE_b, w a vertex of W_s) inside ΠE_b."""
    d = design(s)
    W_box = disturbance_set("paper-box", s, d).set
    W = scaled_disturbance(W_box, b.s_certified)
    assert np.array_equal(W.radius, b.W.radius) and np.array_equal(W.radius, b.s_certified * W_box.radius)
    A_cl = np.asarray(d.A) - np.asarray(d.B) @ b.K
    for k, ((sx, _), Q) in enumerate(zip(b.tube.blocks, b.tube.Qs)):
        p = check_rpi(Ellipsoid(Q=Q), A_cl[np.ix_(list(sx), list(sx))], block_disturbance(b.tube, A_cl, W, k))
        assert p.verdict == "proved", (k, p.reason)
    rng = np.random.default_rng(1)
    E = np.zeros((3000, 12))
    for (sx, _), Q in zip(b.tube.blocks, b.tube.Qs):
        z = rng.standard_normal((3000, 2))
        z /= np.linalg.norm(z, axis=1, keepdims=True) / rng.uniform(0.95, 1.0, (3000, 1))
        E[:, list(sx)] = z @ np.linalg.cholesky(Q).T
    w = W.center + W.radius * rng.choice([-1.0, 1.0], (3000, 12))
    assert np.all(b.tube.gauge(E @ A_cl.T + w) <= 1.0 + 1e-9)
    # the input budget |K_j e| ≤ f·u_max,j holds on the returned tube (exact for a product)
    assert np.all(b.tube.consumption() <= b.f * np.array(s.u_max) * (1 + BUDGET_RTOL))


def test_linear_bracket_is_proved_at_s_certified_and_fails_at_s_failed(linear_brackets):
    s, brackets = linear_brackets
    for b in brackets:
        assert b.s_certified is not None and b.s_failed is not None
        assert 0 < b.s_certified < b.s_failed <= 1 and b.s_failed - b.s_certified <= b.tol
        assert len(b.evaluations) <= 6
        ev = {e.s: e for e in b.evaluations}  # every evaluated s is reported, with its verdict
        assert ev[b.s_certified].certified and not ev[b.s_failed].certified
        assert all(e.certified for e in b.evaluations if e.s <= b.s_certified)
        assert not any(e.certified for e in b.evaluations if e.s >= b.s_failed)
        _independent_proof(s, b)
        again, _ = evaluate_fraction(s, "paper-box", b.f, b.s_failed, on="linear")
        assert not again.certified and again.reason == b.failure.reason
        # the full paper box is not certified at any of these budgets (the audit's finding)
        assert ev[1.0].reason == "infeasible" and ev[1.0].iteration == 0


def test_linear_fraction_shrinks_with_the_input_fraction(linear_brackets):
    """What is proved: at a fixed λ the translation block's LMI feasible at (s, f) stays feasible at
    (s' ≤ s, f' ≥ f). So an 'infeasible' verdict at (s_failed(0.3), 0.3) must recur at f = 0.2, a
    certified s at f = 0.2 must not be infeasible at f = 0.3, and with the same dyadic bisection
    the certified fraction cannot grow as f shrinks."""
    s, (b2, b3) = linear_brackets
    assert b2.f < b3.f
    assert b2.s_certified <= b3.s_certified and b2.s_failed <= b3.s_failed
    if b3.failure.reason == "infeasible":
        low, _ = evaluate_fraction(s, "paper-box", b2.f, b3.s_failed, on="linear")
        assert low.reason == "infeasible"
    high, _ = evaluate_fraction(s, "paper-box", b3.f, b2.s_certified, on="linear")
    assert high.reason != "infeasible"


def test_largest_certified_fraction_rejects_bad_input():
    s = Scenario()
    with pytest.raises(ValueError, match="on must be"):
        largest_certified_fraction(s, on="plant")
    with pytest.raises(ValueError, match="tol"):
        largest_certified_fraction(s, tol=0.0)
    with pytest.raises(ValueError, match="f_grid"):
        largest_certified_fraction(s, f_grid=(0.0,))
    with pytest.raises(ValueError, match="scale s"):
        scaled_disturbance(disturbance_set("paper-box", s).set, -1.0)


@pytest.mark.slow
def test_nonlinear_bracket_reproduces():
    """On the nonlinear plant (smallest nominal region of the grid, f = 0.3, coarse): at s_certified
    the fixed point converges and the tube passes the independent check; at s_failed it fails again."""
    s = Scenario()
    reg = REGION_GRID[-1]
    b, = largest_certified_fraction(s, "paper-box", (0.3,), on="nonlinear", tol=0.1, max_evals=5, region=reg)
    assert b.s_certified is not None and b.s_failed is not None and b.s_certified < b.s_failed
    fp = fixed_point(s, "paper-box", 0.3, reg, w_scale=b.s_certified)
    assert fp.certified_nonlinear
    _independent_proof_nonlinear(s, b, fp)
    again, _ = evaluate_fraction(s, "paper-box", 0.3, b.s_failed, on="nonlinear", region=reg)
    assert not again.certified and again.reason == b.failure.reason


def _independent_proof_nonlinear(s, b, fp):
    d = design(s)
    A_cl = np.asarray(d.A) - np.asarray(d.B) @ b.K
    for k, ((sx, _), Q) in enumerate(zip(b.tube.blocks, b.tube.Qs)):
        p = check_rpi(Ellipsoid(Q=Q), A_cl[np.ix_(list(sx), list(sx))], block_disturbance(b.tube, A_cl, b.W, k))
        assert p.verdict == "proved"
    # the W it is proved for contains s·w̄ ⊕ the proved residual over the region
    W_s = scaled_disturbance(disturbance_set("paper-box", s, d).set, b.s_certified).radius
    assert np.all(b.W.radius >= W_s + fp.residual - 1e-15)


def test_fraction_check_flags_an_inconsistent_bracket():
    import pandas as pd

    from workbench.studies.tube_codesign import check_fraction

    good = {"on": "linear", "f": 0.3, "s_certified": 0.3125, "s_failed": 0.328125, "failure_reason": "infeasible",
            "evaluations": 4, "max_evals": 8, "tol": 0.02,
            "evaluated": "1:infeasible; 0.5:infeasible; 0.3125:certified; 0.328125:infeasible"}
    assert check_fraction(pd.DataFrame([good])) == []
    bad = [{**good, "s_certified": 0.5},                      # not a certified evaluation
           {**good, "failure_reason": "diverged"},            # s_failed failed otherwise
           {**good, "s_failed": 0.5},                         # width 0.1875 > tol with evaluations left
           {**good, "s_certified": 0.328125, "evaluated": "0.328125:certified; 0.328125:infeasible"}]
    msgs = check_fraction(pd.DataFrame(bad))
    assert any("not a certified evaluation" in m for m in msgs)
    assert any("not an evaluation failing" in m for m in msgs)
    assert any("bracket width" in m for m in msgs)
    assert any("not below" in m for m in msgs)


# ------------------------------------------------------------------ the correlated residual (issue 23)

def test_fixed_point_uses_the_smaller_of_the_correlated_and_box_bounds():
    """Default residual_form 'correlated': r_out = min(correlated, box) per component, both kept, and
    the box-only fixed point's iteration 0 is the same tube with r_out = the box bound (bit for bit)."""
    s = Scenario()
    reg = NominalRegion(0.07, 0.006, 0.1, 0.02)
    fp = fixed_point(s, "delay-induced", 0.3, reg, max_iter=1)
    fb = fixed_point(s, "delay-induced", 0.3, reg, max_iter=1, residual_form="box")
    it, ib = fp.iterations[0], fb.iterations[0]
    rc, rx, r = (np.array(it[k]) for k in ("r_out_correlated", "r_out_box", "r_out"))
    assert np.array_equal(r, np.minimum(rc, rx))
    assert [v.hex() for v in rx] == [v.hex() for v in ib["r_out"]]
    assert np.all(rc[6:9] < 0.8 * rx[6:9])  # the attitude, where x and τ = v − K e meet
    assert fp.residual_form == "correlated" and fb.residual_form == "box"
    row = fp.row(s, reg)
    assert row["residual_box_attitude"] == float(np.max(rx[6:9]))
    assert row["residual_correlated_attitude"] == float(np.max(rc[6:9]))
    assert fp.occupied is not None and fp.occupied["box_inputs"] == (0, 1, 2)
