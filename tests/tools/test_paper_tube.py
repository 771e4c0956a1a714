"""The paper's tube choice (``paper.tube_policy``): the least-input ranking keeps the first of
tied shares under 1e-12 perturbations, and the main job, the studies and the benchmark share one
TubeDesign (moved from test_ties and test_tube_core)."""

from types import SimpleNamespace

import numpy as np
import pytest

from workbench.paper.design import tighten
from workbench.paper.tube_policy import _least_input, input_share
from workbench.sets import Ellipsoid

#: Relative size of the perturbations: what another CPU's kernels change.
PERTURBATION = 1e-12
SEEDS = range(8)


def _perturbed(a, rng: np.random.Generator) -> np.ndarray:
    """a · (1 + 1e-12 ξ), ξ ~ N(0, 1) per entry."""
    a = np.asarray(a, float)
    return a * (1.0 + PERTURBATION * rng.standard_normal(a.shape))


def _perturbed_scenario(scenario, rng):
    return SimpleNamespace(**{k: tuple(_perturbed(getattr(scenario, k), rng))
                              for k in ("x_min", "x_max", "u_min", "u_max")})


def _fits(shares, names):
    return [(float(s), n, "paper-box", None) for s, n in zip(shares, names)]


def test_least_input_ranking_keeps_the_first_listed_of_tied_shares():
    """Shares equal to 3e-13 (two tubes that use the same input) go to the one listed first on
    every perturbation; a share smaller by 1e-6 relative wins on every perturbation."""
    names = ["mrpi-eps", "lmi-logdet", "lmi-trace"]
    tied = np.array([0.866351542213, 0.866351542213 * (1 + 3e-13), 0.95])
    apart = np.array([0.866351542213, 0.866351542213 * (1 - 1e-6), 0.95])
    for seed in SEEDS:
        rng = np.random.default_rng(seed)
        assert _least_input(_fits(_perturbed(tied, rng), names))[1] == "mrpi-eps"
        assert _least_input(_fits(_perturbed(apart, rng), names))[1] == "lmi-logdet"


def test_least_input_choice_between_tightenings_of_perturbed_tubes(scenario, paper_design):
    """The shares come from the tightening of the same ellipsoid, once as given and once perturbed
    by 1e-12 (K, shape, bounds): they agree to round-off (≤ 1e-10 relative), so the choice is the
    first candidate on every perturbation, whichever share round-off made smaller."""
    K = np.asarray(paper_design.K, float)
    Q = np.diag(np.linspace(1e-4, 1e-3, 12))

    def share(sc, K_, Q_) -> float:
        t = tighten(sc, SimpleNamespace(K=K_), Ellipsoid(Q=0.5 * (Q_ + Q_.T)))
        return input_share(t.u_consumed_lo, t.u_consumed_hi, np.asarray(sc.u_min), np.asarray(sc.u_max))

    first = share(scenario, K, Q)
    for seed in SEEDS:
        rng = np.random.default_rng(seed)
        second = share(_perturbed_scenario(scenario, rng), _perturbed(K, rng), _perturbed(Q, rng))
        assert second == pytest.approx(first, rel=1e-10)
        assert _least_input(_fits([first, second], ["as given", "perturbed"]))[1] == "as given"
        assert _least_input(_fits([second, first], ["perturbed", "as given"]))[1] == "perturbed"


@pytest.mark.slow
def test_reproduce_studies_and_bench_share_one_tube_design(scenario):
    """The main job, the studies and the benchmark obtain the same TubeDesign for the same policy."""
    from workbench.paper.reproduce import select_tube_certificate
    from workbench.studies.certs import tube_tightening
    from workbench.paper.tube_policy import TUBE_POLICY, choose_tube

    choice = choose_tube(scenario, TUBE_POLICY)
    assert choice.design is not None and choice.design.verdict == "proved"
    assert choose_tube(scenario.replace(seed=7), TUBE_POLICY) is choice  # the seed is not part of it
    chosen, E, table = select_tube_certificate(scenario)
    assert chosen["tube"] is choice.design and E is choice.design.E
    assert choice.sim_options() == {"tube": choice.design}  # the design itself, never its name
    assert (chosen["certificate"], chosen["certificate_disturbance"]) == (choice.certificate, choice.disturbance)
    name, t = tube_tightening(scenario)
    assert name == choice.certificate
    assert np.allclose(t.x_margin, np.maximum(choice.design.tightened.x_consumed_lo,
                                              choice.design.tightened.x_consumed_hi))
    import workbench.bench as bench

    if hasattr(bench, "tube_choice"):
        assert bench.tube_choice(scenario) is choice
