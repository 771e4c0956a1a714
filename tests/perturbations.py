"""1e-12 relative perturbations, what another CPU's kernels change, shared by the tie-rule tests
(not a test module): a result must not move under them."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

#: Relative size of the perturbations: what another CPU's kernels change.
PERTURBATION = 1e-12
SEEDS = range(8)


def perturbed(a, rng: np.random.Generator) -> np.ndarray:
    """a · (1 + 1e-12 ξ), ξ ~ N(0, 1) per entry."""
    a = np.asarray(a, float)
    return a * (1.0 + PERTURBATION * rng.standard_normal(a.shape))


def perturbed_bounds(b, rng: np.random.Generator) -> SimpleNamespace:
    """The boxes x_min, x_max, u_min, u_max of b (a scenario or any object holding them), each
    ``perturbed``."""
    return SimpleNamespace(**{k: tuple(perturbed(getattr(b, k), rng))
                              for k in ("x_min", "x_max", "u_min", "u_max")})
