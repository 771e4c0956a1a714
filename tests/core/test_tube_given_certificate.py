"""design_tube re-proves a given Certificate for its own A − BK and W (never the object's proof)."""

from dataclasses import replace

import numpy as np
import pytest

from workbench.certificates import certify
from workbench.control.tube import design_tube
from workbench.synthesis.lqr import dlqr
from workbench.sets import Box

A = np.array([[1.0, 0.1], [0.0, 1.0]])
B = np.array([[0.005], [0.1]])
W = Box.symmetric(np.array([0.02, 0.05]))
X = Box.symmetric(np.array([10.0, 10.0]))
U = Box.symmetric(np.array([20.0]))


@pytest.fixture(scope="module")
def A_cl():
    K, _ = dlqr(A, B, np.eye(2), np.eye(1))
    return A - B @ K


@pytest.mark.parametrize("name", ["lmi-logdet", "mrpi-eps"])
def test_a_set_proved_for_w_over_10_is_not_proved_for_w(A_cl, name):
    small = Box.symmetric(W.radius / 10)
    cert10 = certify(name, A_cl, small, verify=False)
    assert cert10.verdict == "proved"
    # its own W does not contain the design's W: refused, naming the mismatch
    with pytest.raises(ValueError, match="not contained in the given certificate's own W"):
        design_tube(A, B, W, X, U, certificate=cert10)
    # the object relabelled with the design's W (or without any W): re-checked, not proved
    for forged in (replace(cert10, W=W), replace(cert10, W=None)):
        assert forged.verdict == "proved"  # what the object claims
        with pytest.warns(UserWarning, match="said 'proved'"), pytest.raises(ValueError, match="not proved"):
            design_tube(A, B, W, X, U, certificate=forged)
        with pytest.warns(UserWarning, match="said 'proved'"):
            d = design_tube(A, B, W, X, U, certificate=forged, require_proved=False)
        assert d.certificate.verdict != "proved" and not d.certificate.verified


def test_growth_of_the_forged_set_under_w(A_cl):
    cert10 = certify("lmi-logdet", A_cl, Box.symmetric(W.radius / 10), verify=False)
    with pytest.warns(UserWarning):
        d = design_tube(A, B, W, X, U, certificate=replace(cert10, W=W), require_proved=False)
    assert d.certificate.verdict == "refuted" and d.certificate.growth > 1.5  # far outside: the set is sized for W/10


def test_a_certificate_for_w_is_re_proved_and_accepted(A_cl):
    cert = certify("lmi-logdet", A_cl, W, verify=False)
    d = design_tube(A, B, W, X, U, certificate=cert)
    assert d.certificate.verdict == "proved" and "design_tube" in d.certificate.params["exact_check"]
    mr = certify("mrpi-eps", A_cl, W, verify=False)
    assert design_tube(A, B, W, X, U, certificate=mr).certificate.verdict == "proved"
    # a proof for a larger W carries over to W inside it
    big = certify("lmi-logdet", A_cl, Box.symmetric(2 * W.radius), verify=False)
    assert design_tube(A, B, W, X, U, certificate=big).certificate.verdict == "proved"


def test_a_certificate_for_another_a_cl_is_refused(A_cl):
    cert = certify("lmi-logdet", 0.9 * A_cl, W, verify=False)
    with pytest.raises(ValueError, match="not built for A - BK"):
        design_tube(A, B, W, X, U, certificate=cert)
