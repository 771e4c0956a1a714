"""The gauge of a Minkowski sum of ellipsoids by its dual (sets.base._ellipsoid_sum_gauge)
against the conic membership program it replaces, and the bounds it settles on."""

import numpy as np
import pytest

from workbench.sets import Ellipsoid, MinkowskiSum
from workbench.sets.base import ConvexSet, _ellipsoid_sum_gauge


def _random_sum(rng, n=4, s=6, flat=False):
    sets = []
    for i in range(s):
        L = rng.standard_normal((n, n if not (flat and i % 2) else 1))
        sets.append(Ellipsoid(Q=L @ L.T + (0.0 if flat and i % 2 else 1e-3) * np.eye(n),
                              c=rng.standard_normal(n)))
    return MinkowskiSum(sets, offset=rng.standard_normal(n))


@pytest.mark.parametrize("flat", [False, True])
def test_dual_gauge_matches_the_conic_program(flat):
    rng = np.random.default_rng(3)
    F = _random_sum(rng, flat=flat)
    X = F.center + rng.standard_normal((12, F.dim)) * rng.uniform(0.1, 20.0, (12, 1))
    X = np.vstack([X, F.center, F.support_point(rng.standard_normal((3, F.dim)))])
    fast = F.gauge(X)
    conic = ConvexSet._gauge(F, X)  # the generic program (Clarabel, tolerance ~1e-8)
    np.testing.assert_allclose(fast, conic, rtol=1e-6, atol=1e-8)
    assert fast[12] == 0.0  # the centre
    np.testing.assert_allclose(fast[13:], 1.0, rtol=1e-9)  # support points lie on the boundary


def test_every_settled_value_is_bracketed_and_lower_bounds_are_sound():
    rng = np.random.default_rng(7)
    F = _random_sum(rng, n=3, s=5)
    Q = np.stack([E.Q for E in F.sets])
    D = rng.standard_normal((20, 3))
    g, ok = _ellipsoid_sum_gauge(Q, D)
    assert ok.all()
    # lower bound: ηᵀd / h(η) ≤ γ(d) for every η, so no direction may beat the value
    for d, gd in zip(D, g):
        eta = rng.standard_normal((500, 3))
        ratio = eta @ d / (F.support(eta) - eta @ F.center)
        assert ratio.max() <= gd * (1 + 1e-12)
    # membership agrees: the scaled point γ(d)·(boundary) is the boundary
    np.testing.assert_allclose(F.gauge(F.center + D / g[:, None]), 1.0, rtol=1e-9)


def test_stacked_support_is_the_sum_of_the_summands_supports():
    rng = np.random.default_rng(5)
    F = _random_sum(rng, n=4, s=MinkowskiSum.STACK_ELLIPSOIDS + 2)
    D = rng.standard_normal((50, 4))
    direct = D @ F.offset + sum(E.support(D) for E in F.sets)
    np.testing.assert_allclose(F.support(D), direct, rtol=1e-13, atol=1e-13)


def test_many_points_are_taken_in_blocks_with_the_same_values(monkeypatch):
    import workbench.sets.base as base

    rng = np.random.default_rng(11)
    F = _random_sum(rng, n=3, s=4)
    X = F.center + rng.standard_normal((50, 3))
    whole = F.gauge(X)
    monkeypatch.setattr(base, "SUM_GAUGE_BLOCK", 3 * 4 * 7)  # blocks of 7 rows
    # the rows are solved independently; only when the iteration stops is shared
    np.testing.assert_allclose(F.gauge(X), whole, rtol=1e-12)
