"""The closed-loop engine for any plant with ``step(x, u, Ts)`` and any controller with ``command``.

Per step k: u_k = controller(x_k), x_{k+1} = plant.step(x_k, u_k, Ts). With a ``TubeDesign``
the run also records whether e_k = x_k − z_k lies in E and whether the step is *certified*
(E proved, the QP solved, no fallback). ``LinearPlant`` is x⁺ = Ax + Bu + w, w sampled from W.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol, Sequence

import numpy as np
import pandas as pd

from ..control.qp import OK_STATUSES
from ..control.tube import TubeDesign
from ..sets import ConvexSet


class Plant(Protocol):
    """Anything with x_{k+1} = step(x_k, u_k, Ts)."""

    def step(self, x: np.ndarray, u: np.ndarray, Ts: float) -> np.ndarray: ...


class Controller(Protocol):
    """Anything that turns a (measured) state into a ``ControlStep`` (``workbench.control.mpc``)."""

    def command(self, x: np.ndarray) -> Any: ...


class LinearPlant:
    """x⁺ = A x + B u + w, w ∈ W drawn from its own seeded stream (``mode``: 'uniform' or 'extreme')."""

    def __init__(self, A, B, W: ConvexSet | None = None, *, seed: int = 0, mode: str = "uniform"):
        self.A, self.B = np.asarray(A, float), np.asarray(B, float)
        self.W, self.mode = W, mode
        self.rng = np.random.default_rng(seed)

    def disturbance(self) -> np.ndarray:
        """A point of W: uniform ('uniform'), or a support point in a random direction ('extreme')."""
        if self.W is None:
            return np.zeros(self.A.shape[0])
        if self.mode == "extreme":
            return self.W.support_point(self.rng.standard_normal(self.W.dim))
        return self.W.sample(1, self.rng)[0]

    def step(self, x: np.ndarray, u: np.ndarray, Ts: float = 1.0) -> np.ndarray:
        return self.A @ x + self.B @ u + self.disturbance()


@dataclass(frozen=True)
class ClosedLoopRun:
    """Per-step table (x, x_nom, u, status, fallback, contained, certified) and its summary."""

    frame: pd.DataFrame
    design: TubeDesign | None

    @property
    def certified_fraction(self) -> float:
        return float(self.frame["certified"].iloc[:-1].mean())

    @property
    def contained_fraction(self) -> float:
        """Fraction of the steps whose QP solved on which x − x_nom ∈ E."""
        return float(self.frame["contained"].iloc[:-1].dropna().mean())

    def plot(self, coords: Sequence[int] = (0, 1), ax=None):
        """States (solid) and nominal states ± the tube's extent (shaded) against the step."""
        import matplotlib.pyplot as plt  # local: only plotting pays matplotlib's import time

        ax = ax or plt.subplots(figsize=(6, 3))[1]
        ext = self.design.E.extents() if self.design is not None else None
        k = self.frame["step"].to_numpy()
        for i in coords:
            x, xn = self.frame[f"x{i}"].to_numpy(), self.frame[f"x_nom{i}"].to_numpy()
            line = ax.plot(k, x, label=f"x{i}")[0]
            if ext is not None:
                ax.fill_between(k, xn - ext[i], xn + ext[i], color=line.get_color(), alpha=0.2, lw=0)
        ax.set_xlabel("step k")
        ax.set_ylabel("state (shaded: x_nom ± extent of E)")
        ax.legend(frameon=False)
        ax.figure.tight_layout()
        return ax


def closed_loop(plant: Plant, controller: Controller, x0, steps: int, *, Ts: float = 1.0,
                design: TubeDesign | None = None) -> ClosedLoopRun:
    """Run ``steps`` steps of ``controller`` on ``plant`` from x0; see ``ClosedLoopRun``.

    A step is certified when the design's E is proved and the QP solved (no fallback); the
    containment x − x_nom ∈ E is evaluated on every step whose QP solved.
    """
    if int(steps) < 1:
        raise ValueError(f"closed_loop: steps must be >= 1, got {steps!r}")
    x = np.asarray(x0, float).copy()
    n = x.size
    proved = design is not None and design.verdict == "proved"
    E = design.E if design is not None else None
    rows = []
    for k in range(int(steps)):
        st = controller.command(x)
        solved = st.fallback == "none" and st.status in OK_STATUSES
        row = {"step": k, **{f"x{i}": x[i] for i in range(n)},
               **{f"x_nom{i}": st.x_nom[i] for i in range(n)},
               **{f"u{j}": st.u[j] for j in range(len(st.u))},
               "status": st.status, "fallback": st.fallback,
               "contained": float(E.contains((x - st.x_nom)[None, :])[0]) if (E is not None and solved) else np.nan,
               "certified": float(solved and proved)}
        rows.append(row)
        x = np.asarray(plant.step(x, st.u, Ts), float)
    rows.append({"step": int(steps), **{f"x{i}": x[i] for i in range(n)}, "status": "end"})
    return ClosedLoopRun(frame=pd.DataFrame(rows), design=design)


__all__ = ["closed_loop", "ClosedLoopRun", "Controller", "LinearPlant", "Plant"]
