"""The cross-check rebuilds a fast-path run's QPs from its log, re-linearised models included."""

import dataclasses

import pytest

from workbench.paper.crosscheck import TOLERANCE, combine, covers, crosscheck, passed
from workbench.paper.simulate import SimOptions, simulate


@pytest.fixture(scope="module")
def scenario():
    from workbench.paper.scenario import Scenario

    return Scenario().replace(sim_steps=24)


@pytest.mark.slow  # a closed loop of the 12-state scenario
def test_a_relinearised_run_is_rebuilt_from_its_log(scenario):
    """Every 3 steps about (x_k, u_{k-1}): the model at step k is rebuilt at step k - k mod 3
    from the logged state and command, and the loop's own logged u_0 matches the reference.
    Labelled as updated every step, the same log gives the wrong models at two of every three
    steps, and the check sees it: it compares what the loop used, not only a fresh solve."""
    o = SimOptions(controller="nominal", delay_schedule="random", solver="fast",
                   relinearize_every=3, relinearize_input="last")
    run = simulate(scenario, o)
    assert covers(o)
    good = crosscheck(scenario, [run], per_run=6)
    assert good["runs"] == 1 and good["steps"] == 6 and good["failed_reference"] == 0
    assert good["max_rel_dev"] < 1e-8 and passed(good)

    mislabelled = dataclasses.replace(run, options=o.replace(relinearize_every=1))
    bad = crosscheck(scenario, [mislabelled], per_run=6)
    assert bad["max_rel_dev"] > 1e3 * TOLERANCE and not passed(bad)


def test_what_the_log_cannot_rebuild_is_not_covered():
    tube = SimOptions(controller="tube", solver="fast")
    assert covers(tube) and covers(tube.replace(relinearize_every=2))
    assert not covers(tube.replace(relinearize_every=2, predictor="linear"))  # x̂ is not logged
    assert covers(tube.replace(predictor="linear"))  # fixed model: x̂ is the logged nom_*
    assert not covers(tube.replace(rate_limit=True))  # u_prev is not rebuilt
    assert not covers(tube.replace(tube_variant="msr"))
    assert not covers(tube.replace(terminal_set=True))


def test_combined_checks_keep_the_worst_step_and_sum_the_counts():
    a = {"max_rel_dev": 1e-12, "worst": "a", "steps": 4, "runs": 1, "failed_reference": 0}
    b = {"max_rel_dev": 2e-6, "worst": "b", "steps": 3, "runs": 2, "failed_reference": 0}
    c = combine(a, {}, b)
    assert c == {"max_rel_dev": 2e-6, "worst": "b", "steps": 7, "runs": 3, "failed_reference": 0}
    assert passed(a) and not passed(c) and combine() == {} and passed({})
    assert not passed({**a, "failed_reference": 1})
