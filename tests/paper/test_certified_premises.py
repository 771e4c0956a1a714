"""A step of the spacecraft's Tube-MPC is certified only when every premise of its certificate was
monitored and held on that step (issue 23, item 1): a solved QP, a proved set, the tube law, the
realised w_k = x_{k+1} − A x_k − B c_k inside the certificate's own W, and e_k ∈ E.

The fast tests use the cheap ``lmi-trace`` ellipsoid for the 'ellipsoidal' W (proved, and its
tightening fits); the slow ones the tube ``reproduce`` uses (``mrpi-eps`` for the paper-box W).
"""

import re

import numpy as np
import pandas as pd
import pytest

from workbench.paper.cases import ablation, ablation_variants
from workbench.paper.design import design
from workbench.paper.scenario import Scenario
from workbench.paper.simulate import (
    TUBE_PREMISES,
    W_TOL,
    SimOptions,
    certification_summary,
    simulate,
)
from workbench.spacecraft.state import GROUPS, INPUT_NAMES, STATE_NAMES
from workbench.paper.tube_policy import tube_for
from workbench.simulation.closed_loop import W_TOL as ENGINE_W_TOL

SHORT = Scenario(sim_steps=20)
def CHEAP() -> dict:
    """A Tube-MPC on the LMI-trace tube for the ellipsoidal W (the tube object, ``tube_for``)."""
    return dict(controller="tube", solver="fast", tube=tube_for(SHORT, "lmi-trace", "ellipsoidal"))


def PAPER() -> dict:
    """A Tube-MPC on the mRPI tube for the paper's box W."""
    return dict(controller="tube", solver="fast", tube=tube_for(SHORT, "mrpi-eps", "paper-box"))


def _wk(f: pd.DataFrame) -> np.ndarray:
    return f[["wk_" + n for n in STATE_NAMES]].to_numpy(dtype=float)


def _e(f: pd.DataFrame) -> np.ndarray:
    return f[list(STATE_NAMES)].to_numpy(dtype=float) - f[["nom_" + n for n in STATE_NAMES]].to_numpy(dtype=float)


def test_the_tolerance_is_the_generic_engines():
    assert W_TOL == ENGINE_W_TOL == 1e-9


def test_every_premise_has_a_column_and_certified_is_their_conjunction():
    r = simulate(SHORT, SimOptions(delay_schedule="random", **CHEAP()))
    f = r.frame.iloc[:-1]
    for col in TUBE_PREMISES + ("certified", "tube_law_gap", "w_hull_ratio"):
        assert col in f and f[col].notna().all(), col
    assert {"wk_" + n for n in STATE_NAMES} <= set(f.columns)
    held = (f[list(TUBE_PREMISES)] == 1.0).all(axis=1).astype(float)
    np.testing.assert_array_equal(f["certified"].to_numpy(), held.to_numpy())
    # the last row carries x_T only
    assert np.isnan(r.frame["certified"].iloc[-1]) and np.isnan(r.frame["w_in_W"].iloc[-1])


def test_a_step_whose_realised_w_leaves_W_is_uncertified_and_the_count_says_why():
    """Under the random actuator delay the delay's effect B(u_k − c_k) is part of w_k: at steps 0
    and 1 (nothing has arrived, the plant applies 0) it leaves W. The state stays in E (the set
    has slack), but those steps are not certified."""
    r = simulate(SHORT, SimOptions(delay_schedule="random", **CHEAP()))
    f = r.frame.iloc[:-1]
    W = r.tube.W
    inside = np.asarray(W.contains(_wk(f), tol=W_TOL), dtype=float)
    np.testing.assert_array_equal(f["w_in_W"].to_numpy(), inside)  # W's own test, stated tolerance
    bad = np.flatnonzero(inside == 0.0)
    assert bad.tolist() == [0, 1]
    assert (f.loc[bad, "certified"] == 0).all() and (f.loc[bad, "contained"] == 1).all()
    for p in ("qp_solved", "E_proved", "tube_law_ok"):
        assert (f[p] == 1).all(), p
    m = r.metrics
    assert m["certified_steps"] == 18 and m["uncertified_steps"] == 2 and m["w_violations"] == 2
    assert m["qp_violations"] == m["set_violations"] == m["tube_law_violations"] == m["e_violations"] == 0
    assert m["max_w_hull_ratio"] > 1.0
    text = certification_summary(r)
    assert text.startswith("18 of 20 steps certified; 2 steps uncertified; w_k outside W on steps 0, 1 (")
    assert re.search(r"\(attitude 1\.\d+ w̄, rate 1\.\d+ w̄\)$", text), text


def test_a_run_in_which_every_premise_holds_is_fully_certified():
    r = simulate(SHORT, SimOptions(delay_schedule="none", **CHEAP()))
    f = r.frame.iloc[:-1]
    for p in TUBE_PREMISES:
        assert (f[p] == 1).all(), p
    assert r.metrics["certified_steps"] == 20 and r.metrics["uncertified_steps"] == 0
    assert r.metrics["max_w_hull_ratio"] < 1.0
    assert certification_summary(r) == "20 of 20 steps certified"


def test_the_realised_w_is_the_error_models_disturbance():
    """w_k = x_{k+1} − A x_k − B c_k equals e_{k+1} − A_cl e_k (e = x − x_nom) to 1e-12 on the
    fast path (the nominal successor is A z + B v to round-off there)."""
    r = simulate(SHORT, SimOptions(delay_schedule="random", **CHEAP()))
    f = r.frame
    d = design(SHORT)
    A, B, K = (np.asarray(M) for M in (d.A, d.B, d.K))
    X, C = f[list(STATE_NAMES)].to_numpy(), f[["cmd_" + n for n in INPUT_NAMES]].to_numpy()
    wk = _wk(f)[:-1]
    np.testing.assert_allclose(wk, X[1:] - X[:-1] @ A.T - C[:-1] @ B.T, rtol=0, atol=1e-12)
    e = _e(f)[:-1]  # e_0 … e_{T-1}
    assert np.max(np.abs(wk[:-1] - (e[1:] - e[:-1] @ (A - B @ K).T))) <= 1e-12
    # and it includes the delay: with nothing applied at step 0, w_0 = x_1 − A x_0 − B c_0 carries −B c_0
    assert f["u_Fx"].iloc[0] == 0.0 and np.abs(C[0]).max() > 0


def test_the_tube_law_premise_fails_when_the_law_is_applied_to_an_estimate():
    """A predictor feeds x̂_k ≠ x_k to the tube law: e_{k+1} = A_cl e_k + w_k no longer holds with
    w_k from the command, so no such step is certified, whatever w_k does."""
    r = simulate(SHORT, SimOptions(delay_schedule="random", predictor="linear", predictor_delay=2, **CHEAP()))
    f = r.frame.iloc[:-1]
    broken = f["tube_law_ok"] == 0
    assert broken.sum() > 0 and (f.loc[broken, "certified"] == 0).all()
    assert (f.loc[broken, "tube_law_gap"] > 0).all()
    assert r.metrics["tube_law_violations"] == broken.sum()
    assert "command not the tube law" in certification_summary(r)


def test_loops_without_a_tube_set_have_no_certified_steps_and_no_tube_premises():
    nom = simulate(SHORT.replace(sim_steps=3))
    f = nom.frame.iloc[:-1]
    assert f["certified"].isna().all() and f["w_in_W"].isna().all() and f["tube_law_ok"].isna().all()
    assert (f["qp_solved"] == 1).all() and f[["wk_" + n for n in STATE_NAMES]].notna().all().all()
    assert nom.metrics["certified_steps"] == nom.metrics["uncertified_steps"] == nom.metrics["w_violations"] == 0
    assert certification_summary(nom) == ""


def test_one_step_ablation_gives_a_nan_effort_ratio_with_a_note_not_a_traceback():
    """issue 25, item 13: with sim_steps = 1 under a delay the nominal loop applies u = 0, so its
    rms effort is 0; the ratio is NaN and the row says why."""
    s = Scenario(sim_steps=1)
    t = ablation(s, variants=ablation_variants(s)[:2])
    assert len(t) > 0
    zero = t["effort ratio tube/nom"].isna()
    assert zero.any()
    assert t.loc[zero, "note"].str.contains("effort ratio undefined").all()


@pytest.mark.slow
def test_the_paper_tube_is_not_certified_where_w_leaves_the_paper_box():
    """The run ``reproduce`` makes (mrpi-eps for the paper-box W, random d_k ∈ [0, 3]): w_k leaves W
    on steps 0 and 1 (rate 1.34 w̄, attitude 1.19 w̄), so 148 of 150 steps are certified."""
    r = simulate(Scenario(), SimOptions(delay_schedule="random", **PAPER()))
    f = r.frame.iloc[:-1]
    assert f.index[f["w_in_W"] == 0].tolist() == [0, 1]
    assert r.metrics["certified_steps"] == 148 and r.metrics["w_violations"] == 2
    W = r.tube.W
    q = np.abs(_wk(f)[:2]) / W.radius
    assert np.max(q[:, GROUPS["rate"]]) == pytest.approx(1.344, abs=1e-3)
    assert np.max(q[:, GROUPS["attitude"]]) == pytest.approx(1.193, abs=1e-3)
    assert certification_summary(r) == ("148 of 150 steps certified; 2 steps uncertified; w_k outside W "
                                        "on steps 0, 1 (attitude 1.19 w̄, rate 1.34 w̄)")
    full = simulate(SHORT, SimOptions(delay_schedule="none", **PAPER()))
    assert full.metrics["certified_steps"] == 20


@pytest.mark.slow
def test_reproduce_with_one_step_runs_without_a_traceback(tmp_path):
    import io

    from workbench.paper.reproduce import reproduce

    out = io.StringIO()
    reproduce(Scenario(sim_steps=1), out_dir=tmp_path, fmt="json", stream=out, progress=False)
    text = out.getvalue()
    assert "ZeroDivisionError" not in text and "Traceback" not in text
    assert "effort ratio undefined" in text
