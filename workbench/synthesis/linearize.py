"""Model helpers on arrays: finite-difference linearisation, exact ZOH discretisation, and
(A, B) from arrays or a discrete python-control ``StateSpace``.

Nothing here knows a plant: ``linearize`` takes any map f(x, u) -> x⁺ and returns

    x⁺ ≈ f(x̄, ū) + A (x − x̄) + B (u − ū),   A = ∂f/∂x,  B = ∂f/∂u at (x̄, ū).
"""

from __future__ import annotations

import numbers
from dataclasses import dataclass
from typing import Callable

import numpy as np
import scipy.linalg

_EPS = np.finfo(float).eps


@dataclass(frozen=True)
class Linearization:
    """Central-difference Jacobians of f at (x0, u0).

    ``A`` (n, n) and ``B`` (n, m) are the step-h central differences, ``f0 = f(x0, u0)``,
    ``h`` the n + m steps (x's first, then u's), ``error_A`` / ``error_B`` elementwise
    estimates of |A − ∂f/∂x| and |B − ∂f/∂u| (see ``linearize``). Arrays are read-only.
    """

    A: np.ndarray
    B: np.ndarray
    x0: np.ndarray
    u0: np.ndarray
    f0: np.ndarray
    h: np.ndarray
    error_A: np.ndarray
    error_B: np.ndarray

    def __post_init__(self) -> None:
        for name in ("A", "B", "x0", "u0", "f0", "h", "error_A", "error_B"):
            arr = np.array(getattr(self, name), dtype=float)
            arr.flags.writeable = False  # may be shared through caches: keep it immutable
            object.__setattr__(self, name, arr)

    @property
    def error(self) -> tuple[np.ndarray, np.ndarray]:
        """(error_A, error_B): the elementwise error estimates of A and B."""
        return self.error_A, self.error_B

    def predict(self, x, u) -> np.ndarray:
        """The affine model f0 + A (x − x0) + B (u − u0)."""
        return self.f0 + self.A @ (np.asarray(x, float) - self.x0) + self.B @ (np.asarray(u, float) - self.u0)


def _vector(value, name: str) -> np.ndarray:
    try:
        arr = np.atleast_1d(np.asarray(value, dtype=float))
    except (TypeError, ValueError) as exc:
        raise TypeError(f"linearize: {name} must be a 1-D array of numbers, got {value!r}") from exc
    if arr.ndim != 1:
        raise ValueError(f"linearize: {name} must be 1-D, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"linearize: {name} must be finite, got {arr}")
    return arr


def _point_name(j: int, n: int, sign: str, mult: str) -> str:
    """'x0[2] + h' / 'u0[0] − 2h' for perturbed coordinate j of z = (x0, u0)."""
    coord = f"x0[{j}]" if j < n else f"u0[{j - n}]"
    return f"{coord} {sign} {mult}h"


def linearize(f: Callable, x0, u0, *, rel_step: float = 1e-6, batched: bool = False,
              estimate_error: bool = True) -> Linearization:
    """Jacobians of any map f(x, u) -> x⁺ (x ∈ ℝⁿ, u ∈ ℝᵐ) at (x0, u0) by central differences.

    Step rule: with z = (x0, u0), coordinate i is perturbed by h_i = rel_step·max(1, |z_i|) and
    D_h = (f(z + h_i e_i) − f(z − h_i e_i)) / (2 h_i); the truncation error is c·h_i² + O(h_i⁴).
    Error estimate (elementwise, output j, coordinate i): R_ji + 2δ_j/h_i + |D_h,ji|·s_i, with
    R = |D_2h − D_h|: 3× Richardson's estimate R/3 of D_h's truncation (3 is a safety factor),
    and it carries D_h's round-off. δ_j estimates the round-off of f_j on the whole row, since
    one R_ji can vanish by chance: δ_j = max(max_k R_jk h_k, ε·max_k |f_j(z ± h_k e_k)|,
    ε·Σ_k |D_h,jk z_k|), and 2δ_j/h_i covers (δf₊ − δf₋)/(2h_i). s_i = |fl(z + h_i) −
    fl(z − h_i) − 2h_i| / (2h_i) ≲ ε|z_i|/h_i is the rounding of the perturbed points.
    An estimate, not a proof: f must be smooth near (x0, u0) and evaluated to near machine
    precision. rel_step ~ ε^(1/3) ≈ 6e-6 balances truncation and round-off.

    ``batched=False``: f(x, u) takes shapes (n,), (m,) and returns (n,); it is called 4(n+m)+1
    times. ``batched=True``: f takes (k, n), (k, m) and returns (k, n); one call evaluates the
    2(n+m)+1 points of A, B and f0 (rows z + h_i e_i, then z − h_i e_i, then z), a second the
    2(n+m) points z ± 2h_i e_i of the error estimate. ``estimate_error=False`` skips those
    points (half the evaluations; for a loop that re-linearises every step): the errors are NaN.
    """
    if not callable(f):
        raise TypeError(f"linearize: f must be callable as f(x, u) -> x_next, got {type(f).__name__}")
    x0, u0 = _vector(x0, "x0"), _vector(u0, "u0")
    if isinstance(rel_step, bool) or not isinstance(rel_step, numbers.Real) \
            or not np.isfinite(rel_step) or not rel_step > 0:
        raise ValueError(f"linearize: rel_step must be a finite number > 0, got {rel_step!r}")
    n, m = x0.size, u0.size
    z = np.concatenate([x0, u0])
    N = n + m
    h = rel_step * np.maximum(1.0, np.abs(z))
    D = np.diag(h)
    # the step-h points in one fixed order (+h block, −h block, centre): callers' committed
    # numbers depend on it
    Z1 = np.concatenate([z + D, z - D, z[None, :]], axis=0)
    names1 = ([_point_name(j, n, "+", "") for j in range(N)] + [_point_name(j, n, "−", "") for j in range(N)]
              + ["(x0, u0) itself"])
    Z2 = np.concatenate([z + 2.0 * D, z - 2.0 * D], axis=0)
    names2 = [_point_name(j, n, "+", "2") for j in range(N)] + [_point_name(j, n, "−", "2") for j in range(N)]
    out1 = _evaluate(f, Z1, n, names1, batched)
    fp, fm, f0 = out1[:N], out1[N:2 * N], out1[-1]
    J = (fp - fm).T / (2.0 * h)
    if not estimate_error:
        nan = np.full_like(J, np.nan)
        return Linearization(A=J[:, :n], B=J[:, n:], x0=x0, u0=u0, f0=f0, h=h,
                             error_A=nan[:, :n], error_B=nan[:, n:])
    out2 = _evaluate(f, Z2, n, names2, batched)
    J2 = (out2[:N] - out2[N:]).T / (4.0 * h)
    R = np.abs(J2 - J)
    # round-off of f_j from its whole row: the largest R·h (R·h samples about half the spread
    # δf₊ − δf₋, hence the 2 below), and at least one ulp of |f_j| and of Σ_k |D_jk z_k|, the size
    # of the first-order terms f_j sums (f_j can be small by cancellation while they are not)
    ulp = _EPS * np.maximum(np.maximum(np.abs(fp), np.abs(fm)).max(axis=0), np.abs(J) @ np.abs(z))
    noise = np.maximum((R * h).max(axis=1), ulp)
    # z ± h_i are rounded, so the quotient's true denominator is (z + h_i) − (z − h_i), not 2h_i:
    # a relative error up to ε|z_i|/h_i, known exactly here and kept in the estimate (dividing
    # by it instead would change committed numbers)
    spread = np.abs(np.diag(Z1[:N] - Z1[N:2 * N]) - 2.0 * h) / (2.0 * h)
    err = R + 2.0 * noise[:, None] / h + np.abs(J) * spread
    return Linearization(A=J[:, :n], B=J[:, n:], x0=x0, u0=u0, f0=f0, h=h,
                         error_A=err[:, :n], error_B=err[:, n:])


def _evaluate(f: Callable, Z: np.ndarray, n: int, names: list[str], batched: bool) -> np.ndarray:
    """f at the rows of Z = [x | u], as a (k, n) array, with the shape and finiteness checked."""
    k = Z.shape[0]
    if batched:
        raw = f(Z[:, :n], Z[:, n:])
        out = _as_float(raw, f"f(x, u) with batched=True on arrays of shape {(k, n)}, {(k, Z.shape[1] - n)}")
        if out.shape != (k, n):
            raise ValueError(f"linearize: with batched=True f must return shape {(k, n)} for {k} points, "
                             f"got {out.shape} (pass batched=False if f takes one point at a time)")
    else:
        rows = []
        for i in range(k):
            raw = f(Z[i, :n].copy(), Z[i, n:].copy())  # copies: f may modify its arguments
            row = _as_float(raw, f"f(x, u) at {names[i]}")
            if row.shape != (n,):
                hint = (" (f looks batched: pass batched=True)" if row.ndim == 2 and row.shape[-1] == n
                        else "")
                raise ValueError(f"linearize: f(x, u) must return x_next of shape ({n},) like x0, "
                                 f"got shape {row.shape} at {names[i]}{hint}")
            rows.append(row)
        out = np.stack(rows)
    bad = ~np.all(np.isfinite(out), axis=1)
    if bad.any():
        i = int(np.argmax(bad))
        raise ValueError(f"linearize: f returned a non-finite value at {names[i]} "
                         f"(x = {Z[i, :n]}, u = {Z[i, n:]}): {out[i]}; f must be finite and smooth "
                         f"near (x0, u0), or take a smaller rel_step")
    return out


def _as_float(raw, what: str) -> np.ndarray:
    try:
        return np.asarray(raw, dtype=float)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"linearize: {what} returned {type(raw).__name__}, not an array of numbers") from exc


def _matrix(value, name: str, who: str) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"{who}: {name} must be an array of numbers, got {type(value).__name__}") from exc
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{who}: {name} must be finite")
    return arr


def _pair(A, B, who: str, names=("A", "B")) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) as float arrays of shapes (n, n), (n, m); a 1-D B of length n is one input column."""
    A, B = _matrix(A, names[0], who), _matrix(B, names[1], who)
    if A.ndim != 2 or A.shape[0] != A.shape[1] or A.shape[0] == 0:
        raise ValueError(f"{who}: {names[0]} must be a square (n, n) matrix, got shape {A.shape}")
    n = A.shape[0]
    if B.ndim == 1 and B.size == n:
        B = B.reshape(n, 1)
    if B.ndim != 2 or B.shape[0] != n or B.shape[1] == 0:
        raise ValueError(f"{who}: {names[1]} must have shape ({n}, m) with m ≥ 1 to match "
                         f"{names[0]} {A.shape}, got shape {B.shape}")
    return A, B


def c2d(A_c, B_c, Ts: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretisation of ẋ = A_c x + B_c u over a sample Ts (s).

    A = e^{A_c Ts}, B = ∫₀^Ts e^{A_c s} ds B_c, read off expm([[A_c, B_c], [0, 0]]·Ts) =
    [[A, B], [0, I]] (Van Loan); no inverse of A_c, so singular A_c (integrators) is fine.
    """
    A_c, B_c = _pair(A_c, B_c, "c2d", ("A_c", "B_c"))
    if isinstance(Ts, bool) or not isinstance(Ts, numbers.Real) or not np.isfinite(Ts) or not Ts > 0:
        raise ValueError(f"c2d: Ts must be a finite sample time > 0 (s), got {Ts!r}")
    n, m = B_c.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:] = A_c, B_c
    E = scipy.linalg.expm(M * float(Ts))
    return E[:n, :n].copy(), E[:n, n:].copy()


def as_discrete(sys_or_A, B=None) -> tuple[np.ndarray, np.ndarray, float | None]:
    """(A, B, Ts) from arrays ``as_discrete(A, B)`` (Ts None) or from a discrete python-control
    ``StateSpace`` ``as_discrete(sys)`` (duck-typed: attributes A, B and dt; Ts = dt, or None
    for dt = True, python-control's "discrete, sample time unspecified"). The C and D of a
    StateSpace are ignored: the tube acts on the state. python-control is not imported.
    """
    if B is not None:
        if looks_like_statespace(sys_or_A):
            raise TypeError("as_discrete: pass either a StateSpace alone or the arrays (A, B), not both")
        A, B = _pair(sys_or_A, B, "as_discrete")
        return A, B, None
    if not looks_like_statespace(sys_or_A):
        raise TypeError("as_discrete: B is required unless the first argument is a discrete "
                        "StateSpace (an object with attributes A, B and dt); got "
                        f"{type(sys_or_A).__name__}")
    sys = sys_or_A
    dt = sys.dt
    continuous = ("as_discrete: the system is continuous-time or has no time base (dt = {!r}); the "
                  "tube needs a discrete model: use c2d or control.sample_system first")
    if isinstance(dt, (bool, np.bool_)):  # python-control: True = discrete, sample time unspecified
        if not dt:
            raise ValueError(continuous.format(dt))
        Ts = None
    elif dt is None or isinstance(dt, numbers.Real) and dt == 0:
        raise ValueError(continuous.format(dt))
    elif isinstance(dt, numbers.Real) and np.isfinite(dt) and dt > 0:
        Ts = float(dt)
    else:
        raise ValueError(f"as_discrete: the StateSpace's dt must be a positive sample time (s) or True, got {dt!r}")
    A, B = _pair(sys.A, sys.B, "as_discrete", ("sys.A", "sys.B"))
    return A, B, Ts


def looks_like_statespace(obj) -> bool:
    """obj is read as a StateSpace by ``as_discrete`` (duck-typed: attributes A, B and dt, and not
    an array); python-control is never imported."""
    return not isinstance(obj, np.ndarray) and all(hasattr(obj, a) for a in ("A", "B", "dt"))


__all__ = ["Linearization", "as_discrete", "c2d", "linearize"]
