"""Zonotope membership shortcut: the LP-free bounds bracket the exact gauge, and ``contains``
agrees with the LP everywhere (inside, outside, flat sets, the centre)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from workbench.sets import Zonotope


def _lp_contains(Z, X, tol=1e-9):
    return Z._gauge(np.atleast_2d(X)) <= 1.0 + tol


@pytest.mark.slow
@settings(max_examples=40, deadline=None)
@given(st.integers(0, 10_000), st.integers(2, 5), st.integers(1, 12))
def test_bounds_bracket_the_gauge_and_contains_agrees_with_the_lp(seed, n, m):
    rng = np.random.default_rng(seed)
    Z = Zonotope(G=rng.normal(size=(n, m)), c=rng.normal(size=n))
    X = Z.center + rng.normal(size=(30, n)) * rng.uniform(0.05, 3.0, size=(30, 1)) * np.abs(Z.G).sum(axis=1)
    X = np.vstack([X, Z.support_point(rng.normal(size=(5, n))) * 0.999 + 0.001 * Z.center])
    lo, hi = Z.gauge_bounds(X)
    g = Z._gauge(X)
    finite = np.isfinite(g)
    assert np.all(lo[finite] <= g[finite] * (1 + 1e-7) + 1e-9)
    assert np.all(hi[finite] >= g[finite] * (1 - 1e-7) - 1e-9)
    assert np.array_equal(Z.contains(X), _lp_contains(Z, X))


def test_large_zonotope_decides_small_and_far_points_without_the_lp(monkeypatch):
    rng = np.random.default_rng(0)
    Z = Zonotope(G=rng.normal(size=(12, 3000)))
    near = rng.normal(size=(50, 12)) * 1e-2
    far = rng.normal(size=(50, 12)) * 1e5  # the extents are about 2400
    called = []
    monkeypatch.setattr(Zonotope, "_gauge", lambda self, X: called.append(len(X)) or np.ones(len(X)))
    assert Z.contains(near).all() and not Z.contains(far).any()
    assert called == []  # both settled by the bounds alone


def test_corrections_settle_points_the_least_norm_bound_leaves_open(monkeypatch):
    """Points x = Gξ with ‖ξ‖∞ = 0.9 (so γ(x) ≤ 0.9) on a zonotope with three long and many
    short generators: the least-norm ξ exceeds 1 for most of them, a few corrections find a
    ξ inside the cube for every one, and no LP is needed; the points 10 % beyond the LP's
    boundary are never accepted by the corrections (a sufficient test only)."""
    rng = np.random.default_rng(1)
    G = np.hstack([3.0 * np.eye(4), 0.1 * rng.normal(size=(4, 40))])
    Z = Zonotope(G=G)
    X = (0.9 * rng.choice([-1.0, 1.0], size=(200, G.shape[1]))) @ G.T
    _, hi = Z.gauge_bounds(X)
    assert (hi > 1.0).sum() > 100  # the bound alone leaves these open
    assert np.all(Z._gauge(X) <= 0.9 + 1e-9)
    outside = X / Z._gauge(X)[:, None] * 1.1  # γ = 1.1 exactly
    assert not Z._inside_by_correction(outside, 1.0 + 1e-9).any()
    called = []
    monkeypatch.setattr(Zonotope, "_gauge", lambda self, X: called.append(len(X)) or np.ones(len(X)))
    assert Z.contains(X).all() and called == []


def test_warm_started_gauge_lp_equals_a_cold_linprog_solve():
    """The persistent HiGHS model (one per zonotope, each point re-solved from the previous
    basis) gives the gauge a cold ``scipy.optimize.linprog`` solve gives, point by point, on
    sets from 2 to 1500 generators, inside, outside and at the centre."""
    rng = np.random.default_rng(3)
    for n, m in ((2, 1), (3, 7), (5, 40), (12, 1500)):
        Z = Zonotope(G=rng.normal(size=(n, m)) / np.sqrt(m), c=rng.normal(size=n))
        X = Z.center + rng.normal(size=(15, n)) * rng.uniform(0.01, 3.0, size=(15, 1))
        X[0] = Z.center
        warm, cold = Z._gauge(X), Z._gauge_linprog(X)
        assert warm[0] == 0.0 and np.allclose(warm, cold, rtol=1e-6, atol=0), (n, m)


@pytest.mark.slow
def test_the_first_highs_instance_prints_nothing(tmp_path):
    """HiGHS prints a banner on the C-level stdout with a process's first instance; the gauge
    LP makes that one silently, so ``--format json`` output stays one document."""
    import subprocess
    import sys

    code = ("import numpy as np; from workbench.sets import Zonotope; "
            "print(float(Zonotope(G=np.eye(2) * 2)._gauge(np.array([[1.0, 0.0]]))[0]))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout == "0.5\n"


def test_support_in_blocks_equals_the_one_product_formula():
    """h(η) = ηᵀc + ‖Gᵀη‖₁, formed a block of directions at a time once the product would
    leave the cache: the same values as the whole product, for any number of directions."""
    rng = np.random.default_rng(5)
    Z = Zonotope(G=rng.normal(size=(12, 2000)), c=rng.normal(size=12))
    assert Z.SUPPORT_BLOCK // Z.n_generators == 32  # rows per block
    for k in (1, 32, 33, 500):
        D = rng.normal(size=(k, 12))
        whole = D @ Z.center + np.abs(D @ Z.G).sum(axis=1)
        assert np.allclose(Z.support(D), whole, rtol=1e-14, atol=0)


def test_a_flat_zonotope_contains_its_own_segment_at_every_scale():
    """G = (1, δ, δ)ᵀ with δ down to 1e-12: the gauge of t·g is |t| exactly (the LP's rows are
    scaled to unit size; HiGHS dropped entries below 1e-9 and called these points outside)."""
    t = np.array([0.987145768, 0.0427760249, -1.0, -0.00754778611, 1e-6, 0.5])
    # about the origin: x = t·g is exact (a centre would add round-off that a set without
    # interior cannot absorb: off the segment the gauge is infinite)
    for delta in (1e-4, 1e-8, 1e-12):
        for scale in (1e-6, 1.0, 1e6):
            g = scale * np.array([[1.0], [delta], [delta]])
            Z = Zonotope(G=g)
            X = Z.center + (g @ t[None, :]).T
            gauge = Z._gauge(X)
            assert np.allclose(gauge, np.abs(t), rtol=1e-7, atol=0), (delta, scale, gauge)
            assert np.array_equal(Z._gauge_linprog(X) <= 1 + 1e-9, np.ones(len(t), bool))
            assert Z.contains(X, tol=1e-9).all()
            # and a point off the segment by more than round-off is outside
            off = Z.center + scale * np.array([0.5, 0.5 * delta + 1e-3, 0.5 * delta])
            assert not Z.contains(off[None, :], tol=1e-9)[0]
