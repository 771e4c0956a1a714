"""Scenario: paper defaults, validation messages that name the field, TOML round trip."""

import dataclasses
import math

import numpy as np
import pytest

from workbench.paper.scenario import PAPER_X0, Scenario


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


def test_the_six_parts_are_frozen_typed_and_carry_every_field():
    from workbench.paper.scenario import FLAT, PARTS

    s = Scenario()
    assert [f.name for f in dataclasses.fields(s)] == list(PARTS)
    for flat, (part, field) in FLAT.items():
        assert isinstance(getattr(s, part), PARTS[part])
        assert getattr(s, flat) == getattr(getattr(s, part), field)
    assert sum(len(dataclasses.fields(cls)) for cls in PARTS.values()) == len(FLAT)
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.plant.mass = 1.0


def test_a_scenario_file_of_the_flat_layout_still_loads(tmp_path):
    """Files written before the nested layout: one ``key = value`` per flat name (``FLAT``)."""
    old = tmp_path / "old.toml"
    old.write_text("mass = 600.0\nN = 30\ndelay_max = 4\ndelay_schedule = \"constant\"\n"
                   "disturbance_model = \"delay-induced\"\nseed = 3\n")
    s = Scenario.from_toml(old)
    assert (s.plant.mass, s.mpc.N, s.delay.max, s.delay.schedule, s.disturbance.model, s.simulation.seed) == \
        (600.0, 30, 4, "constant", "delay-induced", 3)
    new = tmp_path / "new.toml"
    s.to_toml(new)
    assert "[plant]" in new.read_text() and Scenario.from_toml(new) == s
    with pytest.raises(ValueError, match=r"plant.no_such"):
        Scenario.from_dict({"plant": {"no_such": 1}})


def test_part_names_flat_names_and_whole_parts_are_one_replace():
    from workbench.paper.scenario import DelayConfig

    s = Scenario()
    a = s.replace(delay_max=4)
    assert a == s.replace(**{"delay.max": 4}) == s.replace(delay=DelayConfig(max=4))
    assert a.delay == DelayConfig(max=4) and a.plant is s.plant  # untouched parts are shared
    with pytest.raises(ValueError, match="delay_constant"):
        DelayConfig(max=1, constant=2)


def test_caches_key_on_the_part_that_determines_them():
    from workbench.paper.design import design, design_key
    from workbench.paper.nominal import model_key, nominal_model

    s = Scenario()
    other = s.replace(seed=7, delay_max=4, x_max=tuple(2 * v for v in s.x_max), sim_steps=3)
    assert model_key(other) == model_key(s) and design_key(other) == design_key(s)
    assert nominal_model(other) is nominal_model(s) and design(other) is design(s)
    assert model_key(s.replace(mass=600.0)) != model_key(s)
    assert design_key(s.replace(alpha_Q=2.0)) != design_key(s) and model_key(s.replace(alpha_Q=2.0)) == model_key(s)
