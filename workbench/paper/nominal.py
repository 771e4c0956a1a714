"""The paper's nominal model: the spacecraft linearised at the scenario's operating point.

(A_nom, B_nom) = ∂Φ/∂(x, u) at (x̄, ū) (``workbench.spacecraft.linearize``), with (x̄, ū) the target
at rest or the paper's x0 (``scenario.linearization``), cached on the part of the scenario that
determines it (``model_key``).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from ..spacecraft.linearize import linearize
from ..spacecraft.plant import Plant
from ..spacecraft.state import NU, NX
from ..synthesis.model import LinearModel
from .scenario import Scenario


def operating_point(scenario: Scenario) -> tuple[np.ndarray, np.ndarray]:
    """(x̄, ū) selected by ``scenario.linearization``: the target at rest or the paper's x0."""
    x_op = np.zeros(NX) if scenario.linearization == "target" else np.array(scenario.x0)
    return x_op, np.zeros(NU)


def model_key(scenario: Scenario) -> Scenario:
    """The part of the scenario that determines the nominal model, as a scenario: its ``plant``
    (and x0 when linearising there) on defaults, so seeds, delays and bounds share one cache entry."""
    if scenario.linearization == "x0":  # the default state box need not hold the scenario's x0
        return Scenario(plant=scenario.plant, x0=scenario.x0, allow_outside_state_box=True)
    return Scenario(plant=scenario.plant)


def nominal_model(scenario: Scenario) -> LinearModel:
    """The fixed nominal pair (A_nom, B_nom) of the scenario (cached on its ``plant`` part)."""
    return _nominal_model(model_key(scenario))


@lru_cache(maxsize=64)
def _nominal_model(scenario: Scenario) -> LinearModel:
    x_op, u_op = operating_point(scenario)
    return linearize(Plant.from_scenario(scenario), x_op, u_op, scenario.Ts, scenario.fd_step)
