"""Outward-rounded interval arithmetic on NumPy arrays, and forward-mode AD over it.

``Interval(lo, hi)`` is an array of closed intervals [lo, hi] (elementwise, NumPy broadcasting).
Every operation returns an interval that contains the exact real result for every choice of
reals in the operands (inclusion isotonicity; Moore, Kearfott & Cloud, *Introduction to Interval
Analysis*, SIAM 2009, ch. 4–5).

Rounding rule, exactly: the endpoints of +, −, ×, ÷, x², 1/x are computed in IEEE-754 double
precision with the default round-to-nearest and then each moved one step outward with
``np.nextafter`` (lo towards −∞, hi towards +∞), whether or not the operation was exact. A
correctly rounded result is within ½ ulp of the real one, so one step outward encloses it, also
across a binade boundary, for subnormals and on overflow to ±inf. Negation, |·| and the
comparisons are exact and not widened; a float operand (a Python float or array) is taken as the
exact real number it represents. sin and cos come from ``np.sin``/``np.cos`` at the endpoints,
widened by ``TRIG_ULPS`` steps each way (an assumption on the platform's libm: glibc documents
≤ 1 ulp), then clipped to [−1, 1]. NaN is not handled.

``IntervalDual(v, g)`` carries an interval value v (n,) and an interval gradient g (n, nd) of
the same quantity with respect to nd inputs. Seeded with the input box and the identity, every
result's g encloses the exact gradient ∇f(z) at every z of the box, because each rule (sum,
product d(ab) = a·db + b·da, chain rule for 1/x, sin, cos) is evaluated in interval arithmetic
over interval values that enclose a(z), b(z), ∇a(z), ∇b(z).
"""

from __future__ import annotations

import math

import numpy as np

#: ulps of widening on every sin/cos endpoint value (libm error ≤ 1 ulp; 4 is a safety factor).
TRIG_ULPS = 4
#: An extremum of sin/cos within this many radians of an interval counts as inside it; covers the
#: rounding of the float test (lo − peak)/2π for |arguments| up to about 1e6.
TRIG_EXTREMUM_MARGIN = 1e-9
_INF = np.inf


def round_down(x):
    """The next float below x (x − 1 ulp, elementwise): the outward rounding of a lower endpoint."""
    return np.nextafter(x, -_INF)


def round_up(x):
    """The next float above x (x + 1 ulp, elementwise): the outward rounding of an upper endpoint."""
    return np.nextafter(x, _INF)


_down, _up = round_down, round_up


class Interval:
    """An array of intervals [lo, hi] with outward rounding (elementwise, NumPy broadcasting).

    ``Interval(x)`` is the point interval [x, x] (a float is exact, so it is not widened).
    """

    __slots__ = ("lo", "hi")
    __array_priority__ = 1000  # a NumPy scalar or array on the left defers to the interval

    def __init__(self, lo, hi=None):
        self.lo = np.asarray(lo, float)
        self.hi = self.lo if hi is None else np.asarray(hi, float)

    def __repr__(self) -> str:
        return f"Interval({self.lo!r}, {self.hi!r})"

    # arithmetic --------------------------------------------------------------------------
    def __add__(self, o):
        """[a + c, b + d] ⊇ {x + y}, each endpoint rounded one ulp outward."""
        if isinstance(o, Interval):
            return Interval(_down(self.lo + o.lo), _up(self.hi + o.hi))
        return Interval(_down(self.lo + o), _up(self.hi + o))

    __radd__ = __add__

    def __neg__(self):
        """[−b, −a], exact."""
        return Interval(-self.hi, -self.lo)

    def __sub__(self, o):
        """[a − d, b − c] ⊇ {x − y}, each endpoint rounded one ulp outward."""
        if isinstance(o, Interval):
            return Interval(_down(self.lo - o.hi), _up(self.hi - o.lo))
        return Interval(_down(self.lo - o), _up(self.hi - o))

    def __rsub__(self, o):
        return (-self) + o

    def __mul__(self, o):
        """[min, max] of the four endpoint products ⊇ {x·y}, rounded one ulp outward."""
        if isinstance(o, Interval):
            a, b, c, d = self.lo * o.lo, self.lo * o.hi, self.hi * o.lo, self.hi * o.hi
            lo = np.minimum(np.minimum(a, b), np.minimum(c, d))
            hi = np.maximum(np.maximum(a, b), np.maximum(c, d))
            return Interval(_down(lo), _up(hi))
        o = np.asarray(o, float)
        a, b = self.lo * o, self.hi * o
        return Interval(_down(np.minimum(a, b)), _up(np.maximum(a, b)))

    __rmul__ = __mul__

    def __truediv__(self, o):
        """⊇ {x / y}: by an interval as self × (1/o) (two roundings), by a nonzero float directly."""
        if isinstance(o, Interval):
            return self * o.reciprocal()
        o = float(o)
        if o == 0:
            raise ZeroDivisionError("interval division by zero")
        a, b = self.lo / o, self.hi / o
        return Interval(_down(np.minimum(a, b)), _up(np.maximum(a, b)))

    def square(self):
        """⊇ {x²}: [0, max(a², b²)] when 0 ∈ [a, b] (the 0 is exact), else [min, max] of a², b²."""
        a, b = self.lo * self.lo, self.hi * self.hi
        lo = np.where((self.lo <= 0) & (self.hi >= 0), 0.0, _down(np.minimum(a, b)))
        return Interval(lo, _up(np.maximum(a, b)))

    def reciprocal(self):
        """[1/b, 1/a] ⊇ {1/x}, rounded outward; ``ValueError`` if some interval contains 0."""
        if np.any((self.lo <= 0) & (self.hi >= 0)):
            raise ValueError("interval reciprocal: the interval contains 0")
        return Interval(_down(1.0 / self.hi), _up(1.0 / self.lo))

    def mag(self):
        """The magnitude max(|a|, |b|) = max |x| over the interval (a float array, exact)."""
        return np.maximum(np.abs(self.lo), np.abs(self.hi))

    # elementary functions ----------------------------------------------------------------
    def _trig(self, f, peak: float):
        """f = sin or cos on intervals; ``peak`` is where f = +1 (π/2 for sin, 0 for cos).

        Between two extrema f is monotone, so [min, max] of the (widened) endpoint values encloses
        f; where an extremum ±1 lies in the interval (or within ``TRIG_EXTREMUM_MARGIN`` of it, or
        the width is ≥ 2π) that bound is replaced by ±1.
        """
        lo, hi = self.lo, self.hi
        flo, fhi = f(lo), f(hi)
        vlo, vhi = np.minimum(flo, fhi), np.maximum(flo, fhi)
        for _ in range(TRIG_ULPS):
            vlo, vhi = _down(vlo), _up(vhi)
        two_pi = 2.0 * math.pi
        eps = TRIG_EXTREMUM_MARGIN
        # +1 at peak + 2kπ, −1 at peak + π + 2kπ: is some k inside [lo − eps, hi + eps]?
        has_max = np.floor((hi + eps - peak) / two_pi) >= np.ceil((lo - eps - peak) / two_pi)
        has_min = np.floor((hi + eps - peak - math.pi) / two_pi) >= np.ceil((lo - eps - peak - math.pi) / two_pi)
        wide = (hi - lo) >= two_pi
        vhi = np.where(has_max | wide, 1.0, np.minimum(vhi, 1.0))
        vlo = np.where(has_min | wide, -1.0, np.maximum(vlo, -1.0))
        return Interval(vlo, vhi)

    def sin(self):
        """⊇ {sin x} (see the module doc for the libm assumption)."""
        return self._trig(np.sin, 0.5 * math.pi)

    def cos(self):
        """⊇ {cos x} (see the module doc for the libm assumption)."""
        return self._trig(np.cos, 0.0)


class IntervalDual:
    """Interval value with an interval gradient: forward-mode AD in interval arithmetic.

    ``v``: Interval of shape (n,); ``g``: Interval of shape (n, nd) (∂/∂z over the nd inputs), or
    None for a constant (zero gradient). Products use d(ab) = a·db + b·da with the interval
    values, so g encloses the exact Jacobian over the box the inputs' values span. A float
    operand is a constant; an ``Interval`` operand is a constant set (its gradient is 0).
    """

    __slots__ = ("v", "g")
    __array_priority__ = 1000  # a NumPy scalar or array on the left defers to the dual

    def __init__(self, v: Interval, g: Interval | None):
        self.v, self.g = v, g

    def __repr__(self) -> str:
        return f"IntervalDual({self.v!r}, {self.g!r})"

    @staticmethod
    def _gadd(a, b):
        if a is None:
            return b
        if b is None:
            return a
        return a + b

    def __add__(self, o):
        """d(a + b) = da + db."""
        if isinstance(o, IntervalDual):
            return IntervalDual(self.v + o.v, self._gadd(self.g, o.g))
        return IntervalDual(self.v + o, self.g)

    __radd__ = __add__

    def __neg__(self):
        return IntervalDual(-self.v, None if self.g is None else -self.g)

    def __sub__(self, o):
        """d(a − b) = da − db."""
        if isinstance(o, IntervalDual):
            return IntervalDual(self.v - o.v, self._gadd(self.g, None if o.g is None else -o.g))
        return IntervalDual(self.v - o, self.g)

    def __rsub__(self, o):
        return (-self) + o

    @staticmethod
    def _col(v: Interval) -> Interval:
        return Interval(v.lo[..., None], v.hi[..., None])

    def __mul__(self, o):
        """d(ab) = b·da + a·db, with the interval values of a and b."""
        if isinstance(o, IntervalDual):
            ga = None if self.g is None else self.g * self._col(o.v)
            gb = None if o.g is None else o.g * self._col(self.v)
            return IntervalDual(self.v * o.v, self._gadd(ga, gb))
        if isinstance(o, Interval):
            return IntervalDual(self.v * o, None if self.g is None else self.g * self._col(o))
        return IntervalDual(self.v * o, None if self.g is None else self.g * o)

    __rmul__ = __mul__

    def __truediv__(self, o):
        """a / b = a · (1/b) for a dual b; a float b divides value and gradient."""
        if isinstance(o, IntervalDual):
            return self * o.reciprocal()
        return IntervalDual(self.v / o, None if self.g is None else self.g / o)

    def square(self):
        """d(a²) = 2a·da."""
        return IntervalDual(self.v.square(), None if self.g is None else self.g * self._col(self.v * 2.0))

    def reciprocal(self):
        """d(1/a) = −da / a², with 1/a² as the square of the enclosure of 1/a."""
        r = self.v.reciprocal()
        if self.g is None:
            return IntervalDual(r, None)
        return IntervalDual(r, -(self.g * self._col(r * r)))

    def sin(self):
        """d sin a = cos a · da."""
        return IntervalDual(self.v.sin(), None if self.g is None else self.g * self._col(self.v.cos()))

    def cos(self):
        """d cos a = −sin a · da."""
        return IntervalDual(self.v.cos(), None if self.g is None else -(self.g * self._col(self.v.sin())))


__all__ = ["Interval", "IntervalDual", "TRIG_EXTREMUM_MARGIN", "TRIG_ULPS", "round_down", "round_up"]
