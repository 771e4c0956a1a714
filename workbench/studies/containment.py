"""Empirical exit rates of the certified error dynamics e⁺ = A_cl e + w, w ∈ W, from a set E.

A set E is robust positively invariant (RPI) for (A_cl, W) when A_cl E ⊕ W ⊆ E; then every
trajectory with e₀ ∈ E and w_k ∈ W stays in E, so a *verified* certificate must show zero
exits here, for any disturbance sequence. Heuristic sets (the paper's Lyapunov ellipsoid, the
tube radius) carry no such guarantee and may be left.

Disturbances are extreme points of W, drawn in three ways (each a named mode):
``random``      w_k = argmax_{w∈W} η_kᵀw, η_k ~ N(0, I) (a random vertex of a box/zonotope);
``radial``      η_k = A_cl e_k (push along the current deviation; zero → random);
``normal``      η_k = ∇ gauge_E at A_cl e_k when E exposes a shape matrix (ellipsoids: M A_cl e_k,
                 the outward normal — the worst one-step disturbance for E), else radial.
Membership is tested with the set's own ``contains`` (its gauge), never by vertex enumeration.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

MODES = ("random", "radial", "normal")


@dataclass(frozen=True)
class ExitStats:
    """Exit counts over ``runs`` trajectories of ``steps`` steps each, started at e₀ = centre."""

    mode: str
    runs: int
    steps: int
    exit_steps: int
    """Steps (over all runs) at which e_k ∉ E (beyond the tolerance)."""
    runs_with_exit: int
    worst_gauge: float
    """max_k γ_E(e_k): > 1 means the set was left; ≤ 1 means every sample stayed inside."""
    undecided: int = 0
    """Samples whose membership program failed (not counted as exits or as inside)."""

    @property
    def exit_rate(self) -> float:
        return self.exit_steps / float(self.runs * self.steps)


def _outward(E, Y: np.ndarray) -> np.ndarray:
    """Outward normals of E's gauge level sets at the rows of Y: Q⁺(y − c) for an ellipsoid
    {(x − c)ᵀQ⁻¹(x − c) ≤ 1}; the radial direction y − c for any other set."""
    Q = getattr(E, "Q", None)
    if Q is None or np.ndim(Q) != 2:
        return Y - E.center
    return (Y - E.center) @ np.linalg.pinv(np.asarray(Q, float)).T


def gauges(E, X: np.ndarray) -> np.ndarray:
    """γ_E at the rows of X; NaN where E's membership program fails on a point (e.g. an LP
    ending 'unknown' right on the boundary of a large zonotope) instead of losing the batch."""
    X = np.atleast_2d(X)
    try:
        return np.atleast_1d(np.asarray(E.gauge(X), float))
    except RuntimeError:
        out = np.full(len(X), np.nan)
        for i, x in enumerate(X):
            try:
                out[i] = float(E.gauge(x))
            except RuntimeError:
                pass
        return out


def disturbance_directions(mode: str, rng: np.random.Generator, E, A_cl: np.ndarray,
                           e: np.ndarray) -> np.ndarray:
    """Directions η (runs, n) whose support points in W are the next disturbances."""
    runs, n = e.shape
    eta = rng.standard_normal((runs, n))
    if mode == "random":
        return eta
    y = e @ A_cl.T
    d = _outward(E, y) if mode == "normal" else y - E.center
    small = np.linalg.norm(d, axis=1) < 1e-14
    d[small] = eta[small]
    return d


def exit_statistics(A_cl: np.ndarray, W, E, *, runs: int, steps: int, seed: int,
                    mode: str = "random", tol: float = 1e-7) -> ExitStats:
    """Simulate e⁺ = A_cl e + w for ``runs`` sequences of extreme disturbances and count exits.

    All runs advance together (one batched support-point and membership call per step), from
    e₀ = the centre of E (which lies in E). ``tol`` is the relative slack on the gauge.
    """
    if mode not in MODES:
        raise ValueError(f"exit_statistics: mode {mode!r} is not one of {list(MODES)}")
    if runs < 1 or steps < 1:
        raise ValueError("exit_statistics: runs and steps must be >= 1")
    A_cl = np.asarray(A_cl, float)
    rng = np.random.default_rng(seed)
    e = np.tile(np.asarray(E.center, float), (runs, 1))
    exits = np.zeros(runs, dtype=int)
    worst, undecided = 0.0, 0
    for _ in range(steps):
        w = np.atleast_2d(W.support_point(disturbance_directions(mode, rng, E, A_cl, e)))
        e = e @ A_cl.T + w
        g = gauges(E, e)
        exits += g > 1.0 + tol
        undecided += int(np.isnan(g).sum())
        worst = max(worst, float(np.nanmax(g)) if np.isfinite(g).any() else worst)
    return ExitStats(mode=mode, runs=runs, steps=steps, exit_steps=int(exits.sum()),
                     runs_with_exit=int((exits > 0).sum()), worst_gauge=worst, undecided=undecided)


def deviation_exits(E, deviations: np.ndarray, tol: float = 1e-7) -> tuple[int, float]:
    """(number of rows of ``deviations`` outside E, max gauge) for a logged x − x_nom series
    (rows whose membership program fails count as neither)."""
    g = gauges(E, deviations)
    finite = g[np.isfinite(g) | np.isinf(g)]
    return int((g > 1.0 + tol).sum()), float(np.max(finite)) if finite.size else float("nan")


__all__ = ["ExitStats", "MODES", "deviation_exits", "disturbance_directions", "exit_statistics",
           "gauges"]
