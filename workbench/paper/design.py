"""The paper's synthesis for one scenario: weights, calibration, DARE/LQR, and tightened bounds.

``design(scenario)`` linearises the spacecraft (``linearize.nominal_model``), builds the
Gramian-normalised weights Q = α_Q · Q_bias SᵀS Q_bias and R = α_R diag(r), fits Q_bias to the
paper's closed-loop poles when ``q_bias_mode = 'calibrate-poles'`` (the named calibration step of
``workbench.synthesis.lqr``), and solves the DARE for P and K (A_cl = A − BK). ``tighten`` is
``workbench.control.tightening.tighten_boxes`` on the scenario's boxes.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from ..control.tightening import TightenedConstraints, tighten_boxes
from ..sets import ConvexSet
from ..sets.base import frozen
from ..synthesis.lqr import (
    Calibration,
    calibrate_q_bias,
    controllability_gramian,
    dlqr,
    gramian_scaling,
    spectral_radius,
    state_weight,
)
from ..synthesis.model import LinearModel
from .nominal import model_key, nominal_model
from .scenario import Scenario
from ..spacecraft.state import INPUT_NAMES, STATE_NAMES


def _target_poles(scenario: Scenario) -> np.ndarray:
    """The paper's 12 closed-loop poles, translational cluster first (3 pairs each)."""
    (at, bt), (ar, br) = scenario.pole_translation, scenario.pole_rotation
    return np.array([complex(at, bt), complex(at, -bt)] * 3 + [complex(ar, br), complex(ar, -br)] * 3)


@dataclass(frozen=True)
class Design:
    """Everything synthesis produces for one scenario (arrays are read-only)."""

    model: LinearModel
    Wc: np.ndarray
    S: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    P: np.ndarray
    K: np.ndarray
    A_cl: np.ndarray
    q_bias: tuple[float, float, float, float]
    calibration: Calibration | None

    def __post_init__(self) -> None:
        for name in ("Wc", "S", "Q", "R", "P", "K", "A_cl"):
            object.__setattr__(self, name, frozen(getattr(self, name)))

    @property
    def A(self) -> np.ndarray:
        return self.model.A

    @property
    def B(self) -> np.ndarray:
        return self.model.B

    @property
    def rho(self) -> float:
        """ρ(A_cl)."""
        return spectral_radius(self.A_cl)

    @property
    def closed_loop_poles(self) -> np.ndarray:
        lam = np.linalg.eigvals(self.A_cl)
        return lam[np.lexsort((lam.imag, -np.abs(lam)))]


def design_from(model: LinearModel, scenario: Scenario, q_bias: np.ndarray | None = None) -> Design:
    """Synthesis for an explicit model (e.g. a re-linearisation) with the scenario's weights.

    ``q_bias`` (four group weights) overrides the scenario's choice, skipping calibration.
    """
    if q_bias is not None:
        q_bias = np.asarray(q_bias, dtype=float).reshape(-1)
        if q_bias.size != 4 or np.any(q_bias <= 0):
            raise ValueError("design_from: q_bias must be four positive group weights (p, v, Θ, ω)")
    A, B = np.asarray(model.A), np.asarray(model.B)
    Wc = controllability_gramian(A, B, scenario.gramian_steps)
    S = gramian_scaling(Wc, scenario.gramian_eps)
    R = scenario.R_weight
    calibration = None
    if q_bias is None:
        if scenario.q_bias_mode == "calibrate-poles":
            calibration = calibrate_q_bias(A, B, S, R, scenario.alpha_Q, _target_poles(scenario),
                                           np.array(scenario.q_bias))
            q_bias = np.array(calibration.q_bias)
        else:
            q_bias = np.array(scenario.q_bias)
    Q = state_weight(S, q_bias, scenario.alpha_Q)
    K, P = dlqr(A, B, Q, R)
    return Design(model=model, Wc=Wc, S=S, Q=Q, R=R, P=P, K=K, A_cl=A - B @ K,
                  q_bias=tuple(float(q) for q in q_bias), calibration=calibration)


def design_key(scenario: Scenario) -> Scenario:
    """The part of the scenario that determines the design: the model's (``model_key``), the
    ``synthesis`` part and the horizon N (the Gramian's default length)."""
    return model_key(scenario).replace(synthesis=scenario.synthesis, N=scenario.N)


def design(scenario: Scenario) -> Design:
    """Nominal model, weights (calibrated if the scenario says so), DARE P, LQR K, A_cl.

    Cached on ``design_key`` only, so Monte Carlo runs that differ in seed, x0, delay or
    bounds share one calibration.
    """
    return _design(design_key(scenario))


@lru_cache(maxsize=64)
def _design(scenario: Scenario) -> Design:
    return design_from(nominal_model(scenario), scenario)


def tighten(scenario: Scenario, design, E: ConvexSet) -> TightenedConstraints:
    """X ⊖ E and U ⊖ (−K)E for the scenario's boxes, with E the error set (e = x − x_nom)."""
    return tighten_boxes(scenario.x_min, scenario.x_max, scenario.u_min, scenario.u_max, design.K, E,
                         state_names=STATE_NAMES, input_names=INPUT_NAMES)


def input_consumption(design, E: ConvexSet, scenario: Scenario) -> np.ndarray:
    """Fraction of each input's half-range consumed by −KE, max(h(−K_j), h(K_j)) / ((u_max − u_min)/2)."""
    K = np.asarray(design.K, float)
    half = 0.5 * (np.asarray(scenario.u_max) - np.asarray(scenario.u_min))
    return np.maximum(E.support(-K), E.support(K)) / half


__all__ = ["Design", "design", "design_key", "design_from", "input_consumption", "tighten"]
