"""The paper's certificates on the spacecraft (``paper.certificates``, ``paper.disturbances``):
every proved set of every disturbance model passes an independent exact check, the paper's
heuristics are refuted with their committed one-step growths, and failed solves in the
paper's closed loop and in ``reproduce`` are uncertified (moved from test_exact_certificates
and test_lmi_closed_form, whose tests run on generic systems). The independent checks
are tests/exact_checks.py's (written independently of ``certificates.exact``)."""

import pytest

from workbench.certificates import CERTIFICATE_NAMES, certify
from workbench.paper.certificates import compute_certificate
from workbench.paper.disturbances import DISTURBANCE_MODELS, disturbance_set

from exact_checks import check_proved_certificate  # tests/exact_checks.py
from lmi_closed_form_checks import assert_closed_form_is_proved_and_no_larger_than_the_sdp
from solve_faults import fail_every_seventh_solve


# --------------------------------------------------------------------------- the spacecraft, every model
def test_refuted_witness_is_a_real_counterexample_on_the_spacecraft(scenario, paper_design):
    W = disturbance_set("paper-box", scenario, paper_design).set
    cert = compute_certificate("lyapunov-paper", scenario, W, paper_design, verify=False)
    assert cert.verdict == "refuted"
    e, w = cert.proof.witness["e"], cert.proof.witness["w"]
    E = cert.set
    assert E.gauge(e[None, :])[0] <= 1 + 1e-9 and W.contains(w[None, :], tol=1e-9)[0]
    assert E.gauge((paper_design.A_cl @ e + w)[None, :])[0] == pytest.approx(cert.growth, rel=1e-6)
    assert cert.growth == pytest.approx(91.15, rel=1e-3)  # the one-step growth, not a 15-step figure


@pytest.fixture(scope="module")
def all_certs(scenario, paper_design, once):
    def compute():
        out = {}
        for dm in DISTURBANCE_MODELS:
            W = disturbance_set(dm, scenario, paper_design).set
            for name in CERTIFICATE_NAMES:
                out[dm, name] = (W, compute_certificate(name, scenario, dm, paper_design, verify=False))
        return out

    return once("all_certs", compute)


@pytest.mark.slow
def test_every_proved_certificate_passes_an_independent_exact_check(all_certs, paper_design):
    A = paper_design.A_cl
    checked = 0
    for (dm, name), (W, cert) in all_certs.items():
        if cert.verdict != "proved":
            continue
        checked += check_proved_certificate(cert, name, A, W, (dm, name))
    assert checked >= 6


@pytest.mark.slow
def test_each_lmi_certificate_is_proved_with_margin_or_not_verified(all_certs):
    for (dm, name), (W, cert) in all_certs.items():
        if name.startswith("lmi-"):
            assert cert.verdict in ("proved", "undecided"), (dm, name)
            if cert.verified:
                assert cert.proof.growth <= 1 - 1e-9
    # the delay-induced log-det ellipsoid is proved as constructed: the closed form's exact optimum
    # with its S-procedure margin needs no repair (the SDP's, growth 1 + 3.9e-6 as solved, did)
    W, cert = all_certs["delay-induced", "lmi-logdet"]
    assert cert.verified and cert.params["method"] == "lyapunov" and "repair_inflation" not in cert.params
    assert cert.proof.growth <= 1 - 1e-9
    # the SDP's repair path still works: its ellipsoid is repaired by a small inflation
    sdp = certify("lmi-logdet", cert.A_cl, W, verify=False, method="sdp")
    assert sdp.verified and sdp.params["repair_growth_before"] > 1.0 + 1e-6
    assert 1.0 < sdp.params["repair_inflation"] < 1.001


@pytest.mark.slow
def test_the_paper_heuristics_are_refuted_with_their_one_step_growth(all_certs):
    growth = {name: all_certs["paper-box", name][1].growth
              for name in ("lyapunov-paper", "lyapunov-covariance", "tube-radius")}
    assert {n: all_certs["paper-box", n][1].verdict for n in growth} == dict.fromkeys(growth, "refuted")
    assert growth["lyapunov-paper"] == pytest.approx(91.15, rel=1e-3)
    assert growth["lyapunov-covariance"] == pytest.approx(2.16, rel=1e-2)
    assert growth["tube-radius"] == pytest.approx(2.96, rel=1e-2)


@pytest.mark.slow
def test_unproved_sets_are_never_verified(all_certs):
    for (dm, name), (W, cert) in all_certs.items():
        assert cert.verified == (cert.verdict == "proved")
        if cert.heuristic:
            assert not cert.verified


@pytest.mark.slow
def test_failed_solves_are_uncertified_never_contained(monkeypatch, scenario):
    from workbench.paper.simulate import simulate
    from workbench.paper.tube_policy import tube_for

    fail_every_seventh_solve(monkeypatch)
    sc = scenario.replace(sim_steps=40)
    res = simulate(sc, controller="tube", tube=tube_for(sc, "lmi-logdet", "delay-induced"))
    f = res.frame.iloc[:-1]
    failed = f["fallback"] != "none"
    assert failed.sum() == len(range(3, len(f), 7))
    assert (f.loc[failed, "certified"] == 0).all() and f.loc[failed, "contained"].isna().all()
    assert (f.loc[failed, "qp_solved"] == 0).all() and (f.loc[~failed, "qp_solved"] == 1).all()
    # a solved step is certified only when every other premise held too (w_k in this rank-6 W
    # fails on the nonlinear plant: the old rule 'solved QP and proved set' called them certified)
    rest = f.loc[~failed, ["E_proved", "tube_law_ok", "w_in_W", "contained"]]
    assert (f.loc[~failed, "certified"] == (rest == 1).all(axis=1).astype(float)).all()
    m = res.metrics
    assert m["uncertified_steps"] == (f["certified"] != 1).sum() and m["certified_steps"] == (f["certified"] == 1).sum()
    assert m["qp_violations"] == failed.sum() and m["w_violations"] == (f["w_in_W"] != 1).sum()
    assert m["contained_fraction"] == pytest.approx(f.loc[~failed, "contained"].mean())


@pytest.mark.slow
def test_reproduce_exits_non_zero_and_says_why_when_solves_fail(monkeypatch, tmp_path, scenario):
    import io

    from workbench.paper.reproduce import reproduce

    fail_every_seventh_solve(monkeypatch)
    out = io.StringIO()
    # 8 steps: step 3 of every closed loop fails (k % 7 == 3), the rest are solved
    code = reproduce(scenario.replace(sim_steps=8), out_dir=tmp_path, fmt="json", ablate=False,
                     stream=out, progress=False)
    text = out.getvalue()  # one JSON document holding every table
    assert code != 0
    assert "closed loop with failed solves" in text
    assert "steps uncertified" in text  # the containment claim counts certified steps only


# --------------------------------------------------------------------------- the closed-form LMI, 12 states
@pytest.mark.slow
@pytest.mark.parametrize("model", DISTURBANCE_MODELS)
def test_twelve_state_closed_form_is_proved_and_no_larger_than_the_sdp(scenario, paper_design, model):
    A = paper_design.A_cl
    W = disturbance_set(model, scenario, paper_design).set
    assert_closed_form_is_proved_and_no_larger_than_the_sdp(A, W, model)
