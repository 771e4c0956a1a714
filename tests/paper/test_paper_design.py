"""The paper's design (``paper.design``): the calibrated pole clusters of the paper, the given
q-bias path and the design cache (moved from test_synthesis; the synthesis maths is tested there
on closed forms)."""

import numpy as np
import pytest

from workbench.paper.design import design
from workbench.synthesis.lqr import is_schur


def test_calibration_reproduces_the_papers_pole_clusters(paper_design):
    cal = paper_design.calibration
    assert cal is not None and cal.success
    poles = paper_design.closed_loop_poles
    for cluster, target in ((poles[:6], 0.9639 + 0.0182j), (poles[6:], 0.8507 + 0.0682j)):
        upper = cluster[cluster.imag > 0]
        assert upper.size == 3  # three complex-conjugate pairs
        assert np.allclose(upper, target, atol=1e-4)
        assert np.allclose(np.sort(cluster[cluster.imag < 0].imag), -np.sort(upper.imag)[::-1])
    assert round(paper_design.rho, 3) == 0.964


def test_given_q_bias_skips_calibration(scenario):
    d = design(scenario.replace(q_bias_mode="given", q_bias=(1.0, 1.0, 1.0, 1.0)))
    assert d.calibration is None
    assert d.q_bias == (1.0, 1.0, 1.0, 1.0)
    assert is_schur(d.A_cl)
    # the uncalibrated poles are not the paper's
    assert abs(d.rho - 0.964) > 1e-3


@pytest.mark.slow
def test_design_cache_ignores_fields_that_cannot_change_it(scenario):
    d = design(scenario)
    assert design(scenario.replace(seed=7, x0=(0.1,) * 12, delay_max=5, sim_steps=3)) is d
    assert design(scenario.replace(mass=600.0)) is not d
    # at the literal-x0 linearisation point x0 does matter
    lin = scenario.replace(linearization="x0")
    tilted = lin.x0[:6] + (0.3,) + lin.x0[7:]  # attitude enters T(Θ)ω; position would not
    assert not np.allclose(design(lin).A, design(lin.replace(x0=tilted)).A)
