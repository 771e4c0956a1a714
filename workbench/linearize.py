"""Finite-difference linearisation of the sampled nonlinear map (Sec. III-B).

With Φ(x, u) the RK4 map over one sample Ts, the nominal model is

    x_{k+1} ≈ A (x_k − x̄) + B (u_k − ū) + Φ(x̄, ū),   A = ∂Φ/∂x,  B = ∂Φ/∂u at (x̄, ū),

with central differences of step h_i = δ·max(1, |z_i|) (truncation error O(h²)).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from .plant import Plant
from .scenario import Scenario
from .state import ATT, NU, NX, POS, RATE, VEL


@dataclass(frozen=True)
class LinearModel:
    """Discrete affine model x⁺ = A(x − x_op) + B(u − u_op) + x_next_op at sample time Ts (s)."""

    A: np.ndarray
    B: np.ndarray
    x_op: np.ndarray
    u_op: np.ndarray
    x_next_op: np.ndarray
    Ts: float

    def __post_init__(self) -> None:
        for name in ("A", "B", "x_op", "u_op", "x_next_op"):
            arr = np.array(getattr(self, name), dtype=float)
            arr.flags.writeable = False  # shared through the cache: keep it immutable
            object.__setattr__(self, name, arr)

    @property
    def drift(self) -> np.ndarray:
        """Affine residual c = Φ(x̄, ū) − x̄; zero at an equilibrium."""
        return self.x_next_op - self.x_op


def linearize(plant: Plant, x_op: np.ndarray, u_op: np.ndarray, Ts: float,
              rel_step: float = 1e-6, substeps: int | None = None) -> LinearModel:
    """Central-difference Jacobians of the integrated map at (x_op, u_op), in one batched call."""
    x_op = np.asarray(x_op, dtype=float).reshape(NX)
    u_op = np.asarray(u_op, dtype=float).reshape(NU)
    if not rel_step > 0:
        raise ValueError(f"linearize: rel_step must be > 0, got {rel_step!r}")
    z = np.concatenate([x_op, u_op])
    n = z.size
    h = rel_step * np.maximum(1.0, np.abs(z))
    Z = np.concatenate([z + np.diag(h), z - np.diag(h), z[None, :]], axis=0)
    out = plant.step(Z[:, :NX], Z[:, NX:], Ts, substeps)
    J = (out[:n] - out[n:2 * n]).T / (2.0 * h)
    return LinearModel(A=J[:, :NX], B=J[:, NX:], x_op=x_op, u_op=u_op, x_next_op=out[-1], Ts=Ts)


def operating_point(scenario: Scenario) -> tuple[np.ndarray, np.ndarray]:
    """(x̄, ū) selected by ``scenario.linearization``: the target at rest or the paper's x0."""
    x_op = np.zeros(NX) if scenario.linearization == "target" else np.array(scenario.x0)
    return x_op, np.zeros(NU)


#: Scenario fields that determine the nominal model (x0 too when linearising there).
MODEL_FIELDS = ("mass", "inertia", "r_off", "euler", "Ts", "substeps", "fd_step", "linearization")


def restrict(scenario: Scenario, names: tuple[str, ...]) -> Scenario:
    """The default scenario with only ``names`` taken from ``scenario``: a cache key that
    ignores fields which cannot change the result (seed, delays, bounds, ...)."""
    keep = {n: getattr(scenario, n) for n in names}
    if "linearization" in keep and scenario.linearization == "x0":
        keep["x0"] = scenario.x0
        keep["allow_outside_state_box"] = True  # the default box is not the scenario's
    return _DEFAULT.replace(**keep)


_DEFAULT = Scenario()


def nominal_model(scenario: Scenario) -> LinearModel:
    """The fixed nominal pair (A_nom, B_nom) of the scenario (cached on ``MODEL_FIELDS``)."""
    return _nominal_model(restrict(scenario, MODEL_FIELDS))


@lru_cache(maxsize=64)
def _nominal_model(scenario: Scenario) -> LinearModel:
    x_op, u_op = operating_point(scenario)
    return linearize(Plant.from_scenario(scenario), x_op, u_op, scenario.Ts, scenario.fd_step)


BLOCKS = {"p": POS, "v": VEL, "Θ": ATT, "ω": RATE}


def block(M: np.ndarray, row: str, col: str | None = None) -> np.ndarray:
    """Sub-block of A (row and col groups among p, v, Θ, ω) or of B (col None)."""
    return M[BLOCKS[row], BLOCKS[col]] if col is not None else M[BLOCKS[row], :]


def controllability_matrix(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """C = [B, AB, …, A^{n−1}B]."""
    blocks, M = [], B
    for _ in range(A.shape[0]):
        blocks.append(M)
        M = A @ M
    return np.hstack(blocks)


def controllability_rank(A: np.ndarray, B: np.ndarray) -> int:
    """Rank of C, computed on the column-normalised matrix so that scales do not hide modes."""
    C = controllability_matrix(A, B)
    C = C / np.maximum(np.linalg.norm(C, axis=0), np.finfo(float).tiny)
    return int(np.linalg.matrix_rank(C, tol=1e-9 * np.sqrt(C.shape[1])))


def largest_coupling(M: np.ndarray, row: str, col: str) -> float:
    """max |entry| of a cross-coupling block (e.g. A_pΘ, A_vω)."""
    return float(np.abs(block(M, row, col)).max())
