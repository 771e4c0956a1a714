"""The conservatism table and the Table I reproduction."""

import numpy as np
import pytest

from workbench.paper.certificates import PAPER_SBAR, certificates_table, lyapunov_readings, table1
from workbench.paper.disturbances import disturbance_set, paper_wbar
from workbench.report import render


@pytest.fixture(scope="module")
def t1(scenario, paper_design, once):
    return once("table1", lambda: table1(scenario, paper_design))


def test_certificates_table_rows_and_columns(scenario, paper_design):
    df = certificates_table(scenario, certificates=("box-iteration", "lyapunov-paper", "tube-radius"),
                            disturbances=("paper-box", "delay-induced"), design=paper_design)
    assert len(df) == 6
    for col in ("position_m", "velocity_m_s", "attitude_deg", "rate_deg_s", "log_volume", "u_Fx_consumed",
                "verdict", "verified", "growth", "sampled_excursion_15_steps", "compute_time_s"):
        assert col in df.columns
    box = df[df.certificate == "box-iteration"]
    assert not box.exists.any() and box.status.str.contains("does not converge").all()
    assert not df.verified.any()
    # the heuristics are refuted with their one-step growth factor, not merely "not verified"
    heur = df[df.certificate != "box-iteration"]
    assert (heur.verdict == "refuted").all() and (heur.growth > 2.0).all()
    assert render(df, "json").startswith("[")


@pytest.mark.slow
def test_table1_closest_reading_is_the_paper_form_with_principal_axes(t1):
    df = t1
    assert {"quantity", "subsystem", "paper", "workbench", "note"} <= set(df.columns)
    closest = df[df.note.str.startswith("closest reading")]
    assert set(closest.quantity) == {"sbar [paper form, axis, angles in deg]"}
    # velocity reproduces within 3 %; the ellipsoid is not RPI, and the true RPI extents are far larger
    vel = closest[closest.subsystem == "velocity"].iloc[0]
    assert vel.workbench_lower <= PAPER_SBAR["velocity"] * 1.03 and vel.workbench_upper >= PAPER_SBAR["velocity"] * 0.97
    true = df[df.quantity == "sbar [true RPI: mrpi-eps]"].set_index("subsystem")
    assert true.loc["position", "workbench_lower"] > 100 * PAPER_SBAR["position"]


def test_covariance_form_swaps_the_groups_of_the_paper_form(paper_design):
    """Same spectrum, different owners: the transposed equation misplaces position and velocity."""
    w = paper_wbar("upper", "deg")
    paper = lyapunov_readings(paper_design.A_cl, w, "paper")["axis"]
    cov = lyapunov_readings(paper_design.A_cl, w, "covariance")["axis"]
    assert paper[0] == pytest.approx(cov[1], rel=1e-3) and paper[1] == pytest.approx(cov[0], rel=1e-3)
    assert paper[2] == pytest.approx(cov[3], rel=1e-2) and paper[3] == pytest.approx(cov[2], rel=1e-2)
    assert np.all(np.isfinite(paper))


@pytest.mark.slow
def test_table1_tube_radius_rows_show_the_inconsistency(t1):
    df = t1.set_index("quantity")
    implied = df.loc["||w||inf implied by the tube radius", "workbench_lower"]
    assert implied > 0.083  # no printed wbar is that large
    heur = df.loc["tube radius ||w||inf/(1-rho)"]
    assert heur.workbench_upper < 3.0668
    assert df.loc["rigorous sup ||e||inf (minimal RPI set)", "workbench_lower"] > 3.0668


@pytest.mark.slow
def test_table1_paper_column_is_numeric_with_the_printed_text_beside_it(t1):
    assert t1["paper"].dtype == float
    ranges = t1[t1.quantity == "wbar"]
    assert ranges["paper"].isna().all() and ranges["paper_text"].str.contains("–").all()
    sbar = t1[t1.quantity.str.startswith("sbar [paper form, axis, angles in deg]")]
    assert np.allclose(sbar["paper"], [0.16, 6.67, 0.09, 0.74])


def test_certificates_table_reads_the_cache_it_fills(scenario, paper_design, monkeypatch, tmp_path):
    """A second table is read from the cache (each set proved again on read): same rows, same
    verdicts and the same falsification record; the entries are the ones tube_policy.tube_certificate uses."""
    from workbench.certificates import cache

    monkeypatch.setenv(cache.ENV, str(tmp_path))
    kw = dict(certificates=("lyapunov-paper", "lmi-trace"), disturbances=("paper-box",), design=paper_design)
    first = certificates_table(scenario, **kw)
    entries = sorted(p.name for p in (tmp_path / "certificates").glob("*.json"))
    assert [e.split("-")[0] for e in entries] == ["lmi", "lyapunov"]
    second = certificates_table(scenario, **kw)
    timing = ["compute_time_s", "total_time_s"]
    assert first.drop(columns=timing).equals(second.drop(columns=timing))
    assert list(second.verdict) == ["refuted", "proved"]
    W = disturbance_set("paper-box", scenario, paper_design).set
    key = cache.cache_key("lmi-trace", paper_design.A_cl, W, "paper-box", {})
    assert any(key in e for e in entries)  # the key of cached_certify(name, A_cl, W) without options
