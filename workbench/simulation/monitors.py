"""Per-step monitors of a closed loop: each reads one finished step and gives 1.0, 0.0 or nan.

A monitor with ``premise = True`` is a premise of the tube certificate: the engine's
``closed_loop`` calls a step *certified* only when every premise monitor gave 1.0 on it. The
built-in premises (``premise_monitors``) are

* ``qp_solved``: the nominal QP solved (status in ``OK_STATUSES``, no fallback), so the nominal
  moved by x_nom⁺ = A x_nom + B u_nom and u_k = u_nom − K e_k unclipped;
* ``E_proved``: the design's E carries the verdict ``proved`` (A_cl E ⊕ W ⊆ E);
* ``w_in_W``: the realised w_k = x_{k+1} − A x_k − B u_k (the design's A, B) lies in W by W's own
  test ``W.contains(w_k, tol)``: W inflated about its centre by 1 + tol;

and the conclusion ``contained`` (x_k − x_nom,k ∈ E, on steps whose QP solved) is monitored but
is not a premise. A user's own check (a residual bound's region, a rate limit) is one more
``Monitor`` passed to ``closed_loop(..., monitors=[...])``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from ..control.qp import OK_STATUSES
from ..sets import ConvexSet

#: Relative membership tolerance for w_k ∈ W: W inflated about its centre by 1 + W_TOL. It covers
#: the round-off of recomputing w_k, ≈ 1e-15·(|x_{k+1}| + |A x_k| + |B u_k|).
W_TOL = 1e-9


@dataclass(frozen=True)
class StepRecord:
    """What step k did: x_k, the applied u_k, x_{k+1}, the controller's nominal and its status."""

    k: int
    x: np.ndarray
    u: np.ndarray
    x_next: np.ndarray
    x_nom: np.ndarray
    u_nom: np.ndarray
    status: str
    fallback: str

    @property
    def solved(self) -> bool:
        """The nominal QP solved and its plan was applied (no fallback)."""
        return self.fallback == "none" and self.status in OK_STATUSES


class Monitor(Protocol):
    """One frame column ``name``, evaluated on every step: 1.0 (held), 0.0 (failed), nan (not
    evaluated). ``premise``: the certificate rests on it (certified needs 1.0)."""

    name: str
    premise: bool

    def observe(self, step: StepRecord) -> float: ...


def realised_disturbance(A: np.ndarray, B: np.ndarray, x: np.ndarray, u: np.ndarray,
                         x_next: np.ndarray) -> np.ndarray:
    """w_k = x_{k+1} − A x_k − B u_k: the disturbance of x⁺ = Ax + Bu + w that the step realised
    (for a nonlinear plant it holds the linearisation residual too)."""
    return x_next - A @ x - B @ u


def w_in_W(W: ConvexSet, w: np.ndarray, tol: float = W_TOL) -> np.ndarray:
    """The premise w_k ∈ W as 1.0/0.0 per row of ``w`` (W's own test, W inflated by 1 + tol)."""
    return np.asarray(W.contains(np.atleast_2d(w), tol=tol), dtype=float).reshape(-1)


def hull_ratios(W: ConvexSet, w: np.ndarray) -> np.ndarray:
    """|w_i − c_i| / h_i per component of the rows of ``w`` (..., n), with c, h the centre and
    half-widths of W's interval hull: w's size in units of w̄ (> 1 in some component iff w ∉ W
    for a box W); a component with h_i = 0 counts 0 where w_i = c_i and inf elsewhere."""
    lo, hi = W.interval_hull()
    c, h = 0.5 * (lo + hi), 0.5 * (hi - lo)
    d = np.abs(np.asarray(w, float) - c)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(h > 0, d / np.where(h > 0, h, 1.0), np.where(d > 0, np.inf, 0.0))


def hull_ratio(W: ConvexSet, w: np.ndarray) -> np.ndarray:
    """max_i of ``hull_ratios``: the largest component of each row of w in units of w̄."""
    return hull_ratios(W, w).max(axis=-1)


@dataclass(frozen=True)
class QPSolved:
    name: str = "qp_solved"
    premise: bool = True

    def observe(self, step: StepRecord) -> float:
        return float(step.solved)


@dataclass(frozen=True)
class EProved:
    """The design's E is proved RPI (0.0 without a design: nothing was proved)."""

    design: Any = None
    name: str = "E_proved"
    premise: bool = True

    def observe(self, step: StepRecord) -> float:
        return float(self.design is not None and self.design.verdict == "proved")


@dataclass(frozen=True)
class WInW:
    """w_k ∈ W for the design's (A, B, W); nan without a design."""

    design: Any = None
    tol: float = W_TOL
    name: str = "w_in_W"
    premise: bool = True

    def observe(self, step: StepRecord) -> float:
        if self.design is None:
            return float("nan")
        A, B = np.asarray(self.design.A, float), np.asarray(self.design.B, float)
        w = realised_disturbance(A, B, step.x, step.u, step.x_next)
        return float(w_in_W(self.design.W, w, self.tol)[0])


@dataclass(frozen=True)
class Contained:
    """x_k − x_nom,k ∈ E on solved steps (nan elsewhere: a fallback sets x_nom = x, which would
    count as contained by construction); the certificate's conclusion, not a premise."""

    design: Any = None
    name: str = "contained"
    premise: bool = False

    def observe(self, step: StepRecord) -> float:
        if self.design is None or not step.solved:
            return float("nan")
        return float(bool(self.design.E.contains(step.x - step.x_nom)))


def premise_monitors(design: Any, tol: float) -> tuple[Monitor, ...]:
    """The built-in monitors of a tube design, premises first (module docstring)."""
    return (QPSolved(), EProved(design), WInW(design, tol), Contained(design))


__all__ = ["W_TOL", "Contained", "hull_ratio", "hull_ratios", "EProved", "Monitor", "QPSolved", "StepRecord", "WInW", "premise_monitors",
           "realised_disturbance", "w_in_W"]
