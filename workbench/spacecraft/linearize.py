"""Finite-difference linearisation of the spacecraft's sampled nonlinear map (Sec. III-B).

With Φ(x, u) the RK4 map over one sample Ts, the linear model at (x̄, ū) is

    x_{k+1} ≈ A (x_k − x̄) + B (u_k − ū) + Φ(x̄, ū),   A = ∂Φ/∂x,  B = ∂Φ/∂u at (x̄, ū),

with central differences of step h_i = δ·max(1, |z_i|) (truncation error O(h²)), computed by
the core's ``workbench.synthesis.linearize`` on the batched plant. The paper's nominal model
(which operating point, cached per scenario) is ``workbench.paper.nominal``.
"""

from __future__ import annotations

import numpy as np

from ..synthesis.linearize import linearize as core_linearize
from ..synthesis.model import LinearModel
from .plant import Plant
from .state import ATT, NU, NX, POS, RATE, VEL


def linearize(plant: Plant, x_op: np.ndarray, u_op: np.ndarray, Ts: float,
              rel_step: float = 1e-6, substeps: int | None = None) -> LinearModel:
    """The spacecraft's Φ linearised at (x_op, u_op) by the core's ``synthesis.linearize``
    (central differences, h_i = rel_step·max(1, |z_i|)), with the plant called batched."""
    x_op = np.asarray(x_op, dtype=float).reshape(NX)
    u_op = np.asarray(u_op, dtype=float).reshape(NU)
    # no error estimate: the re-linearised loops call this on every step, and the estimate
    # doubles the plant evaluations (the tests estimate it once, through the core call)
    lin = core_linearize(lambda X, U: plant.step(X, U, Ts, substeps), x_op, u_op,
                         rel_step=rel_step, batched=True, estimate_error=False)
    return LinearModel(A=lin.A, B=lin.B, x_op=x_op, u_op=u_op, x_next_op=lin.f0, Ts=Ts)


BLOCKS = {"p": POS, "v": VEL, "Θ": ATT, "ω": RATE}


def block(M: np.ndarray, row: str, col: str | None = None) -> np.ndarray:
    """Sub-block of A (row and col groups among p, v, Θ, ω) or of B (col None)."""
    return M[BLOCKS[row], BLOCKS[col]] if col is not None else M[BLOCKS[row], :]


def largest_coupling(M: np.ndarray, row: str, col: str) -> float:
    """max |entry| of a cross-coupling block (e.g. A_pΘ, A_vω)."""
    return float(np.abs(block(M, row, col)).max())
