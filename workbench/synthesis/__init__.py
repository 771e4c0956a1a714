"""Synthesis on arrays: linearisation, c2d and (A, B) intake, the affine model, controllability,
finite Gramian, weights, DARE/LQR.

The names are imported on first use (PEP 562 ``__getattr__``), so importing the package
costs only the submodules of the names used; ``from workbench.synthesis import X`` works as
before and ``__all__`` lists every name (documentation tools, ``import *``).
``linearize`` is imported here: the function and its submodule share the name, and
importing the submodule ``synthesis.linearize`` would otherwise leave the package attribute
bound to the module instead of the function.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from ..lazy import exports

from .linearize import linearize

#: Public name -> the submodule that defines it.
_WHERE = {
    "Linearization": "linearize", "as_discrete": "linearize", "c2d": "linearize",
    "Calibration": "lqr", "calibrate_q_bias": "lqr", "controllability_gramian": "lqr",
    "dlqr": "lqr", "gramian_scaling": "lqr", "is_schur": "lqr", "is_stabilizable": "lqr",
    "spectral_radius": "lqr", "state_weight": "lqr",
    "LinearModel": "model", "controllability_matrix": "model", "controllability_rank": "model",
}

__all__ = ["as_discrete", "c2d", "calibrate_q_bias", "Calibration",
           "controllability_gramian", "controllability_matrix", "controllability_rank",
           "dlqr", "gramian_scaling", "is_schur", "is_stabilizable", "Linearization",
           "linearize", "LinearModel", "spectral_radius", "state_weight"]

if TYPE_CHECKING:  # static analysers see each name where it is defined
    from .linearize import Linearization, as_discrete, c2d
    from .lqr import (Calibration, calibrate_q_bias, controllability_gramian, dlqr, gramian_scaling,
                      is_schur, is_stabilizable, spectral_radius, state_weight)
    from .model import LinearModel, controllability_matrix, controllability_rank

__getattr__, __dir__ = exports(__name__, _WHERE)
