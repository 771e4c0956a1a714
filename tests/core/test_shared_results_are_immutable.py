"""Results that caches share between callers cannot be changed by one of them."""

import pickle

import numpy as np
import pytest

from workbench.certificates import certify
from workbench.control.tightening import tighten_boxes
from workbench.sets import Box, Ellipsoid, HPolytope, Zonotope


def _sets():
    return [Box.symmetric([1.0, 2.0]), Zonotope(c=np.ones(2), G=np.eye(2)),
            Ellipsoid(Q=np.diag([1.0, 4.0])), HPolytope(A=np.vstack([np.eye(2), -np.eye(2)]), b=np.ones(4))]


@pytest.mark.parametrize("S", _sets(), ids=lambda S: type(S).__name__)
def test_set_arrays_are_read_only_copies(S):
    arrays = {k: v for k, v in vars(S).items() if isinstance(v, np.ndarray)}
    assert arrays, type(S).__name__
    for name, a in arrays.items():
        with pytest.raises(ValueError, match="read-only"):
            a[...] = 0.0
    lo = np.array([-1.0, -1.0])
    Box(lo=lo, hi=np.ones(2))
    lo[0] = -5.0  # the caller's array stays the caller's: the set holds a copy
    assert lo.flags.writeable


def test_certificate_params_and_matrix_cannot_change_and_survive_pickling():
    cert = certify("mrpi-eps", np.array([[0.5, 0.1], [0.0, 0.4]]), Box.symmetric([0.1, 0.2]))
    with pytest.raises(TypeError, match="read-only"):
        cert.params["alpha"] = 0.0
    with pytest.raises(TypeError, match="read-only"):
        cert.params.update(alpha=0.0)
    with pytest.raises(ValueError, match="read-only"):
        cert.A_cl[0, 0] = 2.0
    back = pickle.loads(pickle.dumps(cert))  # the disk cache and process pools pickle certificates
    assert back.params == cert.params and type(back.params) is type(cert.params)


def test_tightened_bounds_are_read_only():
    t = tighten_boxes(-np.ones(2), np.ones(2), -np.ones(1), np.ones(1), np.array([[0.5, 0.5]]),
                      Box.symmetric([0.1, 0.1]))
    assert t.x_max.tolist() == [0.9, 0.9] and t.u_max.tolist() == [0.9]  # h_E(±e_i), h_E(∓K^T)
    with pytest.raises(ValueError, match="read-only"):
        t.x_max[0] = 5.0
