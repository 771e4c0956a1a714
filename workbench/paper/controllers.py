"""The paper's controllers for one scenario: the QP data, nominal MPC and Tube-MPC, re-linearisation.

``problem_data(scenario)`` is the QP of ``workbench.control.qp`` with the scenario's model,
weights and boxes; ``build_controller`` wraps ``workbench.control.mpc`` (cvxpy + Clarabel or the
fast path) as the nominal or the tube controller the closed loop calls.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any, Callable

import numpy as np

from ..control.mpc import (
    NominalController,
    NominalMPC,
    TubeController,
    lqr_terminal_set,
    rate_vector,
)
from ..control.qp import MPCProblemData
from ..synthesis.lqr import spectral_radius
from .design import design as _design
from ..spacecraft.linearize import linearize
from ..spacecraft.plant import Plant
from .scenario import Scenario


def problem_data(scenario: Scenario, design: Any = None) -> MPCProblemData:
    """The paper's QP for a scenario: nominal (A, B), calibrated Q, R, DARE P, scenario bounds."""
    if design is None:
        design = _design(scenario)
    return MPCProblemData(A=np.array(design.A), B=np.array(design.B), Q=np.array(design.Q),
                          R=np.array(design.R), P=np.array(design.P), N=scenario.N,
                          x_min=np.array(scenario.x_min), x_max=np.array(scenario.x_max),
                          u_min=np.array(scenario.u_min), u_max=np.array(scenario.u_max),
                          x_ref=np.array(scenario.x_ref))


def relinearizer(scenario: Scenario) -> Callable[[np.ndarray, np.ndarray], tuple]:
    """(x̄, ū) ↦ (A, B, c): the sampled plant linearised at (x̄, ū) as x⁺ ≈ A x + B u + c.

    c = Φ(x̄, ū) − A x̄ − B ū makes the affine model exact at the linearisation point.
    """

    plant = Plant.from_scenario(scenario)

    def relin(x_bar: np.ndarray, u_bar: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        m = linearize(plant, x_bar, u_bar, scenario.Ts, scenario.fd_step)
        return (np.array(m.A), np.array(m.B),
                np.array(m.x_next_op - m.A @ m.x_op - m.B @ m.u_op))

    return relin


def build_controller(scenario: Scenario, *, kind: str = "nominal", variant: str = "rigid",
                     solver: str = "CLARABEL", solver_options: dict | None = None,
                     K: np.ndarray | None = None, bounds: dict[str, np.ndarray] | None = None,
                     tube_set: Any = None, relinearize_every: int = 0,
                     relinearize_input: str = "zero", terminal_set: bool = False,
                     rate_limit: np.ndarray | None = None) -> NominalController | TubeController:
    """A nominal or Tube-MPC controller for the scenario's nominal design.

    ``bounds``: tightened x_min/x_max/u_min/u_max for the QP (Tube-MPC); the fallback law is
    always clipped to the scenario's true input bounds. ``K``: ancillary gain (default LQR K).
    ``tube_set``: E for the MSR variant. ``terminal_set``: add the LQR level set of P.
    ``relinearize_every``/``relinearize_input``: re-linearise the prediction model about
    (x_k, 0) or (x_k, u_{k−1}) every k steps; K, P and the tightening stay on (A_nom, B_nom).
    ``rate_limit``: per-channel r, |v_0 − v_{k−1}| ≤ r and |v_{i+1} − v_i| ≤ r on the nominal
    inputs (module docstring; e.g. ``scenario.du_max``); None (default) adds no rate rows.
    """

    if kind not in ("nominal", "tube"):
        raise ValueError(f"build_controller: kind {kind!r} is not 'nominal' or 'tube'")
    d = _design(scenario)
    data = problem_data(scenario, d)
    if bounds:
        unknown = set(bounds) - {"x_min", "x_max", "u_min", "u_max"}
        if unknown:
            raise ValueError(f"build_controller: unknown bound names {sorted(unknown)}")
        data = replace(data, **{k: np.asarray(v, float) for k, v in bounds.items()})
        for lo, hi in (("x_min", "x_max"), ("u_min", "u_max")):
            bad = np.asarray(getattr(data, lo)) > np.asarray(getattr(data, hi))
            if np.any(bad):
                i = int(np.argmax(bad))
                raise ValueError(f"build_controller: tightened {lo}[{i}] exceeds {hi}[{i}]; the "
                                 "tube is larger than the constraint set (choose a smaller "
                                 "certificate or disturbance model)")
    if rate_limit is not None:
        data = replace(data, rate_limit=rate_vector(rate_limit, data.nu))
    K = np.array(d.K) if K is None else np.asarray(K, float)
    if K.shape != np.shape(d.K):
        raise ValueError(f"build_controller: K must have shape {np.shape(d.K)}, got {K.shape}")

    rho = spectral_radius(np.asarray(d.A) - np.asarray(d.B) @ K)
    if kind == "tube" and not rho < 1.0:  # the error dynamics e⁺ = (A − BK)e + w would diverge
        raise ValueError(f"build_controller: the ancillary gain does not stabilise the nominal "
                         f"model (rho(A - BK) = {rho:.4f} >= 1); use an LQR gain (ancillary_gain)")
    if kind == "tube" and variant == "msr" and tube_set is None:
        raise ValueError("build_controller: the 'msr' tube needs tube_set (the RPI set E)")
    Xf = lqr_terminal_set(data, np.array(d.K)) if terminal_set else None
    qp = NominalMPC(data, solver=solver, solver_options=solver_options, terminal_set=Xf,
                    parametric_model=relinearize_every > 0,
                    initial_set=tube_set if (kind == "tube" and variant == "msr") else None)
    relin = relinearizer(scenario) if relinearize_every > 0 else None
    args = (qp, K, np.array(scenario.u_min), np.array(scenario.u_max), np.array(scenario.x_ref),
            relin, relinearize_every, relinearize_input)
    if kind == "nominal":
        return NominalController(*args)
    return TubeController(*args, variant=variant)


__all__ = ["build_controller", "problem_data", "relinearizer"]
