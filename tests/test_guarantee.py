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
    tube, _ = codesign_product(d.A, d.B, W, 0.3, np.array(s.u_max), np.array(s.x_max), K_ref=np.array(d.K))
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


def test_fixed_point_converges_on_the_reduced_scenario(certified):
    s, reg, fp = certified
    assert fp.converged and fp.certified_nonlinear
    last = fp.iterations[-1]
    assert np.all(np.array(last["r_out"]) <= np.array(last["r_in"]))
    assert export(fp, s)["status"] == "certified-nonlinear"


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
