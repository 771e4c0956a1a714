"""Scenario: paper defaults, validation messages that name the field, TOML round trip."""

import math

import numpy as np
import pytest

from workbench.scenario import PAPER_X0, Scenario


def test_defaults_are_the_papers_stated_values(scenario):
    assert scenario.Ts == 2.0 and scenario.N == 45
    assert scenario.alpha_Q == 20.0 and scenario.alpha_R == 1.0
    assert scenario.u_max == (20.0, 20.0, 20.0, 5.0, 5.0, 5.0)
    assert scenario.u_min == tuple(-u for u in scenario.u_max)
    assert scenario.x0 == PAPER_X0
    assert scenario.delay_max == 3
    assert scenario.decision_variables == 822  # 45*6 + 46*12
    assert np.linalg.cond(scenario.R_weight) == pytest.approx(10.0)


@pytest.mark.parametrize(
    "overrides, field",
    [
        ({"mass": 0.0}, "mass"),
        ({"mass": -3.0}, "mass"),
        ({"mass": math.nan}, "mass"),
        ({"inertia": ((1, 0.1, 0), (0, 1, 0), (0, 0, 1))}, "inertia"),  # not symmetric
        ({"inertia": ((1, 0, 0), (0, -1, 0), (0, 0, 1))}, "inertia"),  # not positive definite
        ({"inertia": ((1, 0), (0, 1))}, "inertia"),
        ({"Ts": 0.0}, "Ts"),
        ({"Ts": -2.0}, "Ts"),
        ({"N": 0}, "N"),
        ({"N": 2.5}, "N"),
        ({"u_min": (30.0, -20, -20, -5, -5, -5)}, "u_min"),
        ({"x_min": (0.0,) * 12, "x_max": (0.0,) * 12}, "x_min"),
        ({"x0": (0.0,) * 11}, "x0"),
        ({"x0": (math.nan,) + (0.0,) * 11}, "x0"),
        ({"r_off": (0.0, 0.0)}, "r_off"),
        ({"euler": "XYZ"}, "euler"),
        ({"delay_max": -1}, "delay_max"),
        ({"pole_rotation": (1.1, 0.0)}, "pole_rotation"),
        ({"r_weights": (1, 1, 1, 1, 1, 0)}, "r_weights"),
        ({"substeps": 0}, "substeps"),
    ],
)
def test_bad_input_raises_value_error_naming_the_field(overrides, field):
    with pytest.raises(ValueError, match=rf"Scenario\.{field}\b"):
        Scenario(**overrides)


def test_replace_validates_and_rejects_unknown_fields(scenario):
    assert scenario.replace(N=30).N == 30
    with pytest.raises(ValueError, match="no field"):
        scenario.replace(horizon=30)
    with pytest.raises(ValueError, match=r"Scenario\.Ts"):
        scenario.replace(Ts=-1.0)


def test_toml_round_trip_is_exact(tmp_path, scenario):
    s = scenario.replace(mass=612.5, inertia=((120, 1, 0), (1, 90, 0), (0, 0, 80)), N=12)
    path = tmp_path / "s.toml"
    s.to_toml(path)
    assert Scenario.from_toml(path) == s


def test_scenario_is_hashable_and_immutable(scenario):
    assert hash(scenario) == hash(Scenario())
    with pytest.raises(AttributeError):
        scenario.N = 3  # type: ignore[misc]
