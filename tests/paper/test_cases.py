"""Benchmark cases and the tube-vs-nominal ablation (PAPER_NOTES 6), on a short horizon."""

import numpy as np
import pytest

from workbench.paper.cases import (PAPER_TABLE3, ablation, input_gap, paper_cases, run_cases,
    summary_table, table3)
from workbench.paper.metrics import improvement
from workbench.paper.scenario import Scenario
from workbench.paper.simulate import SimOptions

SHORT = Scenario(sim_steps=30)


@pytest.fixture(scope="module")
def results(once):
    return once("cases_short", lambda: run_cases(SHORT))


@pytest.mark.slow
def test_cases_are_the_papers_three_plus_the_same_realisation(results):
    cases = {c.key: c for c in paper_cases(SHORT)}
    assert cases["baseline"].options.delay_schedule == "none"
    assert cases["nominal_delay"].options.delay_schedule == "constant"
    assert cases["tube_random"].options.controller == "tube"
    assert set(results["nominal_delay"].frame["delay"].iloc[:-1]) == {SHORT.delay_constant}
    d = results["tube_random"].frame["delay"].to_numpy()
    np.testing.assert_array_equal(d, results["nominal_random"].frame["delay"].to_numpy())
    assert d[:-1].min() >= 0 and d[:-1].max() <= SHORT.delay_max


@pytest.mark.slow
def test_tube_equals_nominal_under_the_same_delay_as_stated(results):
    """PAPER_NOTES 6: LQR ancillary gain, DARE terminal cost, no active bound → u = −Kx for both."""
    assert input_gap(results["tube_random"], results["nominal_random"]) < 1e-6
    for key in PAPER_TABLE3:
        assert results["tube_random"].metrics[key] == pytest.approx(
            results["nominal_random"].metrics[key], rel=1e-6)


@pytest.mark.slow
def test_table3_carries_paper_values_and_the_improvement_formula(results):
    t = table3(results).set_index("metric")
    row = t.loc["rms roll (rad)"]
    assert row["paper nominal"] == 0.0306 and row["paper tube"] == 0.0234
    assert row["paper impro % (recomputed)"] == pytest.approx(improvement(0.0306, 0.0234))
    assert row["wb impro % vs d=2"] == pytest.approx(
        improvement(row["wb nominal d=2"], row["wb tube random"]))
    assert abs(row["wb impro % same d_k"]) < 1e-3
    assert "identical inputs" in row["note"] and "23.5" in row["note"]
    assert "initial |pitch_0| = 0.06" in t.loc["max pitch (rad)", "note"]
    assert summary_table(results).shape[0] == 4


@pytest.mark.slow
def test_ablation_names_what_makes_them_differ():
    base = SimOptions(delay_schedule="random", steps=20)
    tube = base.replace(controller="tube")
    w = (0.01,) * 3 + (0.002,) * 3 + (0.001,) * 6
    variants = (
        ("as stated", base, tube),
        ("other gain", base, tube.replace(ancillary_q_scale=10.0)),
        ("disturbance only", base.replace(disturbance_box=w), tube.replace(disturbance_box=w)),
        ("active input box", base, tube.replace(u_tighten=(15.0,) * 3 + (4.88,) * 3)),
    )
    df = ablation(SHORT, variants).set_index("variant")
    gap = df["max |u_tube - u_nom|"]
    assert gap["as stated"] < 1e-6 and gap["disturbance only"] < 1e-6
    assert gap["other gain"] > 1e-2 and gap["active input box"] > 1.0


@pytest.mark.slow
def test_text_claims_are_computed_from_the_runs(results):
    from workbench.paper.cases import text_claims

    t = text_claims(results).set_index("claim (paper)")
    fig3 = t.loc[f"Fig. 3: roll and pitch peaks under a {SHORT.delay_constant}-step delay"]
    assert f"{results['nominal_delay'].metrics['max_roll']:.3g}" in fig3["workbench"]
    assert "pitch's maximum is its initial value 0.06" in fig3["note"]
    assert "no certified set" in t.loc["Fig. 1a: the state remains inside the certified tube",
                                       "workbench"]


@pytest.mark.slow
def test_relinearisation_about_zero_input_stays_close_to_the_fixed_model():
    from workbench.paper.cases import relinearization_table

    variants = (("fixed", {}), ("every 2, u=0", {"relinearize_every": 2}),
                ("every step, u=u_prev", {"relinearize_every": 1, "relinearize_input": "last"}))
    t = relinearization_table(Scenario(sim_steps=12), variants=variants).set_index("prediction model")
    assert t.loc["every 2, u=0", "rms roll"] == pytest.approx(t.loc["fixed", "rms roll"], rel=0.05)
    # about (x, u_prev) the model gains the bilinear attitude-thrust term that the QP exploits
    assert t.loc["every step, u=u_prev", "max roll"] > 2 * t.loc["fixed", "max roll"]
