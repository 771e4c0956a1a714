"""Control on arrays: the MPC QP, its solvers (cvxpy reference, exact fast path, compared
solvers behind one ``QPSolver`` protocol), constraint tightening and the ``TubeDesign``."""

from .mpc import NominalMPC
from .qp import MPCProblemData, MPCResult
from .solvers import QPSolver
from .tightening import TightenedConstraints, tighten_boxes
from .tube import TubeDesign, design_tube, tube_mpc

__all__ = ["MPCProblemData", "MPCResult", "NominalMPC", "QPSolver", "TightenedConstraints",
           "TubeDesign", "design_tube", "tighten_boxes", "tube_mpc"]
