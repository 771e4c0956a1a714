"""A discrete affine model and its controllability (no plant, no scenario)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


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


__all__ = ["controllability_matrix", "controllability_rank", "LinearModel"]
