"""The spacecraft's switched-delay certificate and the ``certified-delay`` study: the d̄ = 1 export
record checked by an independent exact growth bound, zero exits of the lifted Monte Carlo under
adversarial delays, the study's registration (moved from test_switched_certificates, whose
tests run on a double integrator)."""

from __future__ import annotations

import numpy as np
import pytest

from workbench.certificates.switched import zonotope_vertices
from workbench.sets import Zonotope

from exact_checks import ellipsoid_growth_bounds  # tests/exact_checks.py


@pytest.mark.slow
def test_spacecraft_d1_certificate_export_record():
    from workbench.paper.delay_certificates import switched_certificates_json
    from workbench.paper.scenario import Scenario

    (rec,) = switched_certificates_json(Scenario(), d_values=(1,))
    assert rec["status"] == "proved" and rec["lifted_dimension"] == 18
    assert len(rec["A_cl_modes"]) == 2 and np.shape(rec["A_cl_modes"][0]) == (18, 18)
    assert rec["set"]["type"] == "ellipsoid" and rec["W"]["type"] == "zonotope"
    Q = np.array(rec["set"]["shape"])
    V = zonotope_vertices(Zonotope(G=np.array(rec["W"]["generators"]), c=np.array(rec["W"]["center"])))
    for A in rec["A_cl_modes"]:
        assert ellipsoid_growth_bounds(Q, np.array(A), V)[0] <= 1 + 1e-7
    assert rec["jsr"]["lower_constrained"] < 1 <= rec["jsr"]["lower_constrained"] + 1  # finite, below 1
    assert rec["jsr"]["lower_arbitrary"] <= rec["jsr"]["upper"] < 1


@pytest.mark.slow
def test_zero_exits_under_adversarial_delays_with_violations_counted():
    from workbench.paper.scenario import Scenario
    from workbench.studies.certified_delay import lifted_monte_carlo

    s = Scenario()
    inside = lifted_monte_carlo(s, 1, runs=40, steps=40, schedule="adversarial", increments="inside", seed=0)
    assert inside["proved"] and inside["exits_certified"] == 0 and inside["certified_steps"] == 40 * 40
    assert inside["dv_violations"] == 0 and inside["delay_violations"] == 0
    # d̄ = 2: a command can be overtaken (out-of-order arrival, dropped)
    rand = lifted_monte_carlo(s, 2, runs=40, steps=40, schedule="random", increments="inside", seed=1)
    assert rand["exits_certified"] == 0 and rand["out_of_order"] > 0
    over = lifted_monte_carlo(s, 1, runs=40, steps=40, schedule="adversarial", increments="exceeding", seed=0)
    assert over["dv_violations"] > 0 and over["certified_steps"] < 40 * 40 and over["exits_certified"] == 0


def test_certified_delay_study_is_registered_with_at_least_1000_runs_per_setting():
    from workbench.studies import get_study

    st = get_study("certified-delay")
    for quick in (True, False):
        cfgs = st.spec(quick).configurations()
        runs = {}
        for c in cfgs:
            if c.options.get("kind") == "mc":
                key = (c.options["schedule"], c.options["increments"])
                runs[key] = runs.get(key, 0) + c.options["runs"]
        assert len(runs) == 4 and min(runs.values()) >= 1000


def test_delay_aware_monte_carlo_points_have_at_least_1000_runs_and_a_bad_law_is_refused():
    from workbench.paper.scenario import Scenario
    from workbench.studies import get_study
    from workbench.studies.certified_delay import D_MC_AWARE, lifted_monte_carlo

    st = get_study("certified-delay")
    for quick in (True, False):
        assert not any(c.options.get("law") == "delay-aware" for c in st.spec(quick).configurations())
        runs = {}
        for c in st.spec(quick, delay_aware=True).configurations():
            if c.options.get("law") == "delay-aware":
                assert c.options["d_max"] == D_MC_AWARE and c.options["increments"] == "inside"
                runs[c.options["schedule"]] = runs.get(c.options["schedule"], 0) + c.options["runs"]
        assert sorted(runs) == ["adversarial", "random"] and min(runs.values()) >= 1000
    with pytest.raises(ValueError, match="law"):
        lifted_monte_carlo(Scenario(), 1, runs=2, steps=2, schedule="random", increments="inside", seed=0,
                           law="predictor")


@pytest.mark.slow
def test_delay_aware_row_beside_the_rigid_rows_on_a_short_range():
    from workbench.paper.delay_certificates import DELAY_AWARE_APPROACH, delay_margin_table
    from workbench.paper.scenario import Scenario

    assert DELAY_AWARE_APPROACH not in [r["approach"] for r in delay_margin_table(Scenario(), (0, 1))]
    rows = delay_margin_table(Scenario(), (0, 1, 2), delay_aware=True)
    assert [r["approach"] for r in rows][-1] == DELAY_AWARE_APPROACH and len(rows) == 5
    aware = rows[-1]
    assert aware["certified_delay_margin"] == 2 and aware["shown"].startswith(">= 2")
    assert aware["note"] == "proved for every d̄ tested"
