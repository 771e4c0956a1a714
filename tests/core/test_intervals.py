"""Outward-rounded intervals and their forward-mode AD (``workbench.intervals``).

Each operation must contain the exact real range over its operand boxes: for +, −, ×, ÷, 1/x,
x² that range is attained at the vertices (or at 0 for x²) and is computed in exact rational
arithmetic (``Fraction``); for sin and cos it is taken from ``mpmath.iv`` at 120 bits and from
dense sampling in 50 digits. The rounding rule is checked bit for bit (one ``nextafter`` step
outward of the round-to-nearest result, also when that result is exact or a tie). The dual's
gradient must contain the exact gradient (closed form in 50 digits) and central differences.
"""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import pytest
from mpmath import iv, mp

from workbench.intervals import TRIG_ULPS, Interval, IntervalDual, round_down, round_up

iv.prec = 120
mp.dps = 50


def _random_intervals(rng, n: int, scale_exp=(-3, 3)) -> tuple[np.ndarray, np.ndarray]:
    """n intervals with log-uniform magnitudes, mixed signs, some straddling 0, some points."""
    c = rng.choice([-1.0, 1.0], n) * 10.0 ** rng.uniform(*scale_exp, n)
    w = np.abs(c) * 10.0 ** rng.uniform(-12, 0.5, n)
    w[rng.random(n) < 0.1] = 0.0  # point intervals
    lo, hi = c - w, c + w
    return lo, hi


def _contains(x: Interval, k: int, lo_exact: Fraction, hi_exact: Fraction) -> bool:
    return Fraction(float(x.lo[k])) <= lo_exact and hi_exact <= Fraction(float(x.hi[k]))


@pytest.mark.parametrize("op", ["add", "sub", "mul", "div"])
def test_arithmetic_encloses_the_exact_range_over_the_vertices(op):
    rng = np.random.default_rng({"add": 0, "sub": 1, "mul": 2, "div": 3}[op])
    n = 400
    a_lo, a_hi = _random_intervals(rng, n)
    b_lo, b_hi = _random_intervals(rng, n)
    if op == "div":  # a divisor must not contain 0
        keep = (b_lo > 0) | (b_hi < 0)
        a_lo, a_hi, b_lo, b_hi = a_lo[keep], a_hi[keep], b_lo[keep], b_hi[keep]
    A, B = Interval(a_lo, a_hi), Interval(b_lo, b_hi)
    f = {"add": lambda x, y: x + y, "sub": lambda x, y: x - y,
         "mul": lambda x, y: x * y, "div": lambda x, y: x / y}[op]
    R = f(A, B)
    for k in range(len(a_lo)):
        vals = [f(Fraction(x), Fraction(y)) for x in (a_lo[k], a_hi[k]) for y in (b_lo[k], b_hi[k])]
        assert _contains(R, k, min(vals), max(vals)), (op, k)
        # tight: a few ulps outside the exact range (÷ is × by the widened 1/y: two roundings)
        ulp = Fraction(float(np.spacing(R.mag()[k])))
        assert min(vals) - Fraction(float(R.lo[k])) <= 4 * ulp and Fraction(float(R.hi[k])) - max(vals) <= 4 * ulp
        # a float operand is an exact point: same containment with b = its lower endpoint
        Rf = f(Interval(a_lo[k], a_hi[k]), float(b_lo[k]))
        vals = [f(Fraction(x), Fraction(b_lo[k])) for x in (a_lo[k], a_hi[k])]
        assert Fraction(float(Rf.lo)) <= min(vals) and max(vals) <= Fraction(float(Rf.hi))


def test_reciprocal_and_square_enclose_and_refuse_zero():
    rng = np.random.default_rng(4)
    lo, hi = _random_intervals(rng, 300)
    X = Interval(lo, hi)
    S = X.square()
    for k in range(lo.size):
        ends = [Fraction(lo[k]) ** 2, Fraction(hi[k]) ** 2]
        smin = Fraction(0) if lo[k] <= 0 <= hi[k] else min(ends)
        assert _contains(S, k, smin, max(ends))
    # x² of [−2, 1] is [0, 4⁺], not the [−2, 4] of x·x: the 0 is exact
    sq = Interval(-2.0, 1.0).square()
    assert float(sq.lo) == 0.0 and float(sq.hi) == round_up(4.0)
    assert float((Interval(-2.0, 1.0) * Interval(-2.0, 1.0)).lo) == round_down(-2.0)
    pos = (lo > 0) | (hi < 0)
    R = Interval(lo[pos], hi[pos]).reciprocal()
    for k, (a, b) in enumerate(zip(lo[pos], hi[pos])):
        assert _contains(R, k, 1 / Fraction(b), 1 / Fraction(a))
    with pytest.raises(ValueError, match="contains 0"):
        Interval(-1.0, 1.0).reciprocal()
    with pytest.raises(ValueError, match="contains 0"):
        Interval(1.0) / Interval(0.0, 2.0)
    with pytest.raises(ZeroDivisionError):
        Interval(1.0) / 0.0


def test_rounding_is_one_nextafter_step_outward_also_for_exact_results_and_ties():
    # exact result 3: still widened to its neighbours (one step, not more)
    r = Interval(1.0) + Interval(2.0)
    assert float(r.lo) == math.nextafter(3.0, -math.inf) and float(r.hi) == math.nextafter(3.0, math.inf)
    # across a binade boundary: 2 = 1 + 1, the step below is half the step above
    r = Interval(1.0) + 1.0
    assert float(r.lo) == 2.0 - 2.0 ** -52 and float(r.hi) == 2.0 + 2.0 ** -51
    # a tie: 1 + 2⁻⁵³ lies halfway between 1 and 1 + 2⁻⁵²; round-to-nearest-even gives 1, below the
    # real sum; the enclosure's hi is the next float, above it
    t = 2.0 ** -53
    assert 1.0 + t == 1.0
    r = Interval(1.0) + t
    exact = Fraction(1) + Fraction(t)
    assert Fraction(float(r.lo)) < exact < Fraction(float(r.hi))
    assert float(r.lo) == math.nextafter(1.0, -math.inf) and float(r.hi) == 1.0 + 2.0 ** -52
    # the other tie: (1 + 2⁻⁵²) + 2⁻⁵³ rounds to even upwards (1 + 2⁻⁵¹), above the real sum
    a = 1.0 + 2.0 ** -52
    assert a + t == 1.0 + 2.0 ** -51
    r = Interval(a) - (-t)
    exact = Fraction(a) + Fraction(t)
    assert Fraction(float(r.lo)) < exact < Fraction(float(r.hi)) and float(r.lo) == a
    # a product: the real 0.1·3 (of the float 0.1) lies strictly inside, one step each side
    r = Interval(0.1) * 3.0
    exact = Fraction(0.1) * 3
    assert Fraction(float(r.lo)) < exact < Fraction(float(r.hi))
    assert float(r.hi) == math.nextafter(0.1 * 3.0, math.inf) and float(r.lo) == math.nextafter(0.1 * 3.0, -math.inf)
    # the reciprocal: the exact 1/4 is widened as well
    r = Interval(4.0).reciprocal()
    assert float(r.lo) == math.nextafter(0.25, 0.0) and float(r.hi) == math.nextafter(0.25, 1.0)
    # negation is exact (no widening) and |·| is exact
    n = -Interval(1.0, 2.0)
    assert (float(n.lo), float(n.hi)) == (-2.0, -1.0) and float(Interval(-3.0, 2.0).mag()) == 3.0
    # a point interval from a float is not widened: the float is the real number
    p = Interval(0.1)
    assert float(p.lo) == float(p.hi) == 0.1


def _iv_bounds(f, a: float, b: float) -> tuple[object, object]:
    r = f(iv.mpf([a, b]))
    return r.a, r.b


@pytest.mark.parametrize("name", ["sin", "cos"])
def test_sin_cos_enclose_mpmath_iv_and_dense_samples(name):
    rng = np.random.default_rng(5 if name == "sin" else 6)
    n = 600
    c = rng.uniform(-20.0, 20.0, n)
    w = 10.0 ** rng.uniform(-14, 1.2, n)
    lo, hi = c - w, c + w
    # intervals just around an extremum (+1 or −1) and just next to one
    peak = 0.5 * math.pi if name == "sin" else 0.0
    k = rng.integers(-3, 4, 60)
    e = peak + k * math.pi
    d = 10.0 ** rng.uniform(-15, -3, 60)
    lo = np.r_[lo, e - d, e + 2e-9, e - 1.0]
    hi = np.r_[hi, e + d, e + 0.5, e - 2e-9]
    X = Interval(lo, hi)
    R = getattr(X, name)()
    mf = getattr(iv, name)
    for j in range(lo.size):
        a, b = _iv_bounds(mf, float(lo[j]), float(hi[j]))
        assert float(R.lo[j]) <= a and b <= float(R.hi[j]), (name, lo[j], hi[j])
        # tight: within the TRIG_ULPS widening (and the extremum margin) of the true range
        assert float(R.hi[j]) - b <= (TRIG_ULPS + 2) * 2.0 ** -52 and a - float(R.lo[j]) <= (TRIG_ULPS + 2) * 2.0 ** -52
    assert np.all(R.lo >= -1.0) and np.all(R.hi <= 1.0)
    # dense sampling in 50 digits, on a subset
    fs = getattr(mp, name)
    for j in rng.choice(lo.size, 80, replace=False):
        for x in np.linspace(lo[j], hi[j], 64):
            v = fs(mp.mpf(float(x)))
            assert R.lo[j] <= v <= R.hi[j]
    # at least 2π wide: the whole of [−1, 1]
    full = getattr(Interval(0.3, 0.3 + 2 * math.pi), name)()
    assert (float(full.lo), float(full.hi)) == (-1.0, 1.0)
    # an interval that contains the peak, however narrow: exactly 1 at the top
    top = getattr(Interval(peak - 1e-15, peak + 1e-15), name)()
    assert float(top.hi) == 1.0


def _f_and_grad(z0, z1, lib):
    """f(z) = sin(z0)·z1² / (2 + cos(z0·z1)) + z0 − z1 and its gradient (closed form)."""
    s, c = lib.sin(z0), lib.cos(z0)
    q = 2 + lib.cos(z0 * z1)
    sq = lib.sin(z0 * z1)
    f = s * z1 * z1 / q + z0 - z1
    df0 = c * z1 * z1 / q + s * z1 * z1 * sq * z1 / q ** 2 + 1
    df1 = 2 * s * z1 / q + s * z1 * z1 * sq * z0 / q ** 2 - 1
    return f, (df0, df1)


def _dual_f(z0: IntervalDual, z1: IntervalDual) -> IntervalDual:
    return z0.sin() * z1.square() / (2.0 + (z0 * z1).cos()) + z0 - z1


def test_dual_gradient_encloses_the_exact_gradient_and_finite_differences():
    rng = np.random.default_rng(7)
    nb = 40
    c0, c1 = rng.uniform(-2, 2, nb), rng.uniform(-2, 2, nb)
    r = 10.0 ** rng.uniform(-6, -1, nb)
    L0, H0, L1, H1 = c0 - r, c0 + r, c1 - r, c1 + r
    eye = np.eye(2)
    z0 = IntervalDual(Interval(L0, H0), Interval(np.tile(eye[0], (nb, 1))))
    z1 = IntervalDual(Interval(L1, H1), Interval(np.tile(eye[1], (nb, 1))))
    out = _dual_f(z0, z1)
    assert out.g.lo.shape == (nb, 2)
    h = 1e-6
    for k in range(nb):
        for t0, t1 in [(0.0, 0.0), (1.0, 1.0), (0.5, 0.25), *rng.uniform(0, 1, (5, 2))]:
            p0, p1 = L0[k] + t0 * (H0[k] - L0[k]), L1[k] + t1 * (H1[k] - L1[k])
            f, grad = _f_and_grad(mp.mpf(p0), mp.mpf(p1), mp)
            assert out.v.lo[k] <= f <= out.v.hi[k]
            for i in range(2):
                assert out.g.lo[k, i] <= grad[i] <= out.g.hi[k, i], (k, i)
            # central differences (error O(h²) ≈ 1e-12 plus rounding 1e-10): inside g, up to that
            fd = [(_f_and_grad(p0 + h, p1, np)[0] - _f_and_grad(p0 - h, p1, np)[0]) / (2 * h),
                  (_f_and_grad(p0, p1 + h, np)[0] - _f_and_grad(p0, p1 - h, np)[0]) / (2 * h)]
            for i in range(2):
                assert out.g.lo[k, i] - 1e-8 <= fd[i] <= out.g.hi[k, i] + 1e-8
    # the enclosure shrinks with the box: g's width is O(r) (Lipschitz gradient), not a blow-up
    width = (out.g.hi - out.g.lo).max(axis=1)
    assert np.all(width <= 50.0 * r + 1e-12)


def test_dual_constants_and_float_operands_carry_no_gradient():
    x = IntervalDual(Interval(np.array([1.0, 2.0]), np.array([1.5, 2.5])), Interval(np.ones((2, 1))))
    const = IntervalDual(Interval(np.array([3.0, 3.0])), None)
    assert (const * 2.0).g is None and (const + const).g is None and const.sin().g is None
    y = x * const + 1.0 - const / 2.0
    # d/dx (3x + 1 − 1.5) = 3, enclosed in a few ulps
    assert np.all(y.g.lo <= 3.0) and np.all(y.g.hi >= 3.0) and np.all(y.g.hi - y.g.lo < 1e-14)
    # an Interval operand is a constant set: d(x·[2, 3]) ⊆ [2, 3]
    z = x * Interval(np.array([2.0, 2.0]), np.array([3.0, 3.0]))
    assert np.all(z.g.lo <= 2.0) and np.all(z.g.hi >= 3.0) and np.all(z.g.hi - z.g.lo < 1 + 1e-14)
    # d(1/x) = −1/x² over x ∈ [1, 1.5]: ⊇ [−1, −1/2.25]
    rcp = x.reciprocal()
    assert rcp.g.lo[0, 0] <= -1.0 and rcp.g.hi[0, 0] >= -1 / 2.25
