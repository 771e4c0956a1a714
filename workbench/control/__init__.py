"""Control on arrays: the MPC QP and its backends behind one ``QPBackend`` protocol (cvxpy
reference, exact fast path, direct solvers), constraint tightening (boxes and polytopes) and the
``TubeDesign`` with its Tube-MPC.

The names are imported on first use (PEP 562 ``__getattr__``), so importing the package
costs only the submodules of the names used; ``from workbench.control import X`` works as
before and ``__all__`` lists every name (documentation tools, ``import *``).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from ..lazy import exports

#: Public name -> the submodule that defines it.
_WHERE = {
    "NominalMPC": "mpc",
    "MPCProblemData": "qp", "MPCResult": "qp", "QPBackend": "qp",
    "TightenedConstraints": "tightening", "TightenedSets": "tightening",
    "tighten_boxes": "tightening", "tighten_sets": "tightening",
    "InfeasibleStartError": "tube", "InfeasibleStartWarning": "tube", "TubeDesign": "tube",
    "TubeMPCController": "tube", "design_tube": "tube", "tube_mpc": "tube",
}

__all__ = ["design_tube", "InfeasibleStartError", "InfeasibleStartWarning",
           "MPCProblemData", "MPCResult", "NominalMPC", "QPBackend", "tighten_boxes",
           "tighten_sets", "TightenedConstraints", "TightenedSets", "tube_mpc",
           "TubeDesign", "TubeMPCController"]

if TYPE_CHECKING:  # static analysers see each name where it is defined
    from .mpc import NominalMPC
    from .qp import MPCProblemData, MPCResult, QPBackend
    from .tightening import TightenedConstraints, TightenedSets, tighten_boxes, tighten_sets
    from .tube import (InfeasibleStartError, InfeasibleStartWarning, TubeDesign, TubeMPCController,
                       design_tube, tube_mpc)

__getattr__, __dir__ = exports(__name__, _WHERE)
