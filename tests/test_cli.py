"""CLI plumbing shared by every command: scenario files, --set overrides, clean errors."""

import tomllib

import pytest

from workbench.cli import _parse_set, main
from workbench.scenario import Scenario


def test_scenario_command_prints_a_template_that_round_trips(tmp_path, capsys):
    assert main(["scenario", "--set", "N=30", "--set", "r_off=[0.0, 0.0, 0.02]"]) == 0
    text = capsys.readouterr().out
    path = tmp_path / "s.toml"
    path.write_text(text)
    s = Scenario.from_toml(path)
    assert s == Scenario(N=30, r_off=(0.0, 0.0, 0.02))
    assert "unstated in the paper" in text  # undocumented paper parameters are flagged
    assert tomllib.loads(text)["N"] == 30


def test_set_values_are_toml_literals():
    assert _parse_set(["N=30", "linearization=x0", "x0=[1, 2]", "mass=5e2"]) == {
        "N": 30, "linearization": "x0", "x0": [1, 2], "mass": 500.0}
    with pytest.raises(ValueError, match="KEY=VALUE"):
        _parse_set(["N"])


@pytest.mark.parametrize("argv, needle", [
    (["diagnose", "--set", "Ts=-1"], "Scenario.Ts"),
    (["diagnose", "--set", "horizon=3"], "no field"),
    (["diagnose", "--scenario", "/nonexistent.toml"], "--scenario"),
])
def test_bad_input_is_one_clean_line(argv, needle, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert needle in err and err.count("\n") == 1
