"""Studies: exit-rate statistics against closed forms, and the mathematics the study tables show."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

from workbench.sets import Box, Ellipsoid, Zonotope
from workbench.studies import get_study, run_study
from workbench.studies.containment import MODES, exit_statistics


# ----------------------------------------------------------------- containment: closed forms

@pytest.mark.parametrize("mode", MODES)
def test_minimal_rpi_box_of_a_diagonal_system_is_never_left(mode):
    # e⁺ = diag(a) e + w, |w_i| ≤ w̄_i: the minimal RPI set is the box w̄_i/(1 − |a_i|)
    a, wbar = np.array([0.5, -0.8, 0.9]), np.array([1.0, 0.2, 0.05])
    A, W = np.diag(a), Box.symmetric(wbar)
    mrpi = Box.symmetric(wbar / (1 - np.abs(a)))
    s = exit_statistics(A, W, mrpi, runs=40, steps=120, seed=1, mode=mode)
    assert s.exit_steps == 0 and s.runs_with_exit == 0 and s.worst_gauge <= 1 + 1e-9


@pytest.mark.parametrize("mode", ["radial", "normal"])
def test_a_shrunk_box_is_left_and_the_worst_gauge_is_the_shrink_factor(mode):
    # radial pushes give w_k = w̄·sign(e_k): e_k → w̄/(1 − a) monotonically, so the gauge of the
    # box shrunk by 3/4 tends to 4/3 exactly and the first exit happens at a computable step
    a, wbar = 0.5, 1.0
    A, W = a * np.eye(2), Box.symmetric(np.full(2, wbar))
    E = Box.symmetric(np.full(2, 0.75 * wbar / (1 - a)))
    s = exit_statistics(A, W, E, runs=10, steps=60, seed=0, mode=mode)
    assert s.runs_with_exit == 10
    assert s.worst_gauge == pytest.approx(4 / 3, rel=1e-9)
    # e_k = 2(1 − 0.5^k) > 1.5  ⇔  k ≥ 3: steps 3…60 are outside in every run
    assert s.exit_steps == 10 * (60 - 2)


def test_a_verified_lyapunov_level_set_is_never_left_while_the_papers_form_is():
    # non-normal A_cl: the ellipsoid E_r = {eᵀPe ≤ r²}, P from Aᵀ P A − P = −I, is RPI when
    # ‖A‖_P r + max_{w∈W} ‖w‖_P ≤ r (triangle inequality in the P-norm): an independent certificate
    A = np.array([[0.9, 0.5], [0.0, 0.8]])
    W = Box.symmetric(np.array([0.1, 0.1]))
    P = scipy.linalg.solve_discrete_lyapunov(A.T, np.eye(2))
    Lp = np.linalg.cholesky(P)
    normA = np.linalg.norm(Lp.T @ A @ np.linalg.inv(Lp.T), 2)
    assert normA < 1
    w_max = max(np.sqrt(v @ P @ v) for v in W.vertices())
    r = w_max / (1 - normA)
    E = Ellipsoid(Q=np.linalg.inv(P) * r ** 2)
    for mode in MODES:
        assert exit_statistics(A, W, E, runs=30, steps=150, seed=2, mode=mode).exit_steps == 0
    # the paper's form P = A_clᵀ P A_cl + diag(w̄²) read as an ellipsoid (semi-axes √λ(P)) is
    # not RPI here: extreme disturbances leave it
    Pp = scipy.linalg.solve_discrete_lyapunov(A.T, np.diag(W.extents() ** 2))
    s = exit_statistics(A, W, Ellipsoid(Q=Pp), runs=30, steps=150, seed=2, mode="normal")
    assert s.exit_steps > 0 and s.worst_gauge > 1


def test_zonotope_disturbances_are_its_extreme_points():
    # W = G·[−1, 1]² in R³ (flat): with A = 0 every e_k is a support point of W, so E = W is
    # never left and the gauge is exactly 1 at every step (vertices lie on the boundary)
    G = np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]])
    W = Zonotope(G=G)
    s = exit_statistics(np.zeros((3, 3)), W, W, runs=5, steps=4, seed=0, mode="random")
    assert s.exit_steps == 0 and s.worst_gauge == pytest.approx(1.0, abs=1e-7)


def test_exit_statistics_rejects_bad_arguments():
    W = Box.symmetric(np.ones(2))
    with pytest.raises(ValueError, match="mode"):
        exit_statistics(np.eye(2) * 0.5, W, W, runs=1, steps=1, seed=0, mode="worst")
    with pytest.raises(ValueError, match="runs and steps"):
        exit_statistics(np.eye(2) * 0.5, W, W, runs=0, steps=1, seed=0)


# ----------------------------------------------------------------- study registry

def test_unknown_study_names_the_choices():
    with pytest.raises(ValueError, match="delay-bound"):
        get_study("delay")
    with pytest.raises(ValueError, match="does not exist"):
        run_study("missing.toml")


# ----------------------------------------------------------------- tightening and sizes

def test_support_function_tightening_matches_the_ellipsoid_closed_form():
    from workbench.paper.scenario import Scenario
    from workbench.studies.certs import position_radius, tightening
    from workbench.paper.design import design

    s = Scenario()
    K = np.asarray(design(s).K)
    rng = np.random.default_rng(3)
    M = rng.standard_normal((12, 12)) * 0.01
    Q = M @ M.T + 1e-6 * np.eye(12)
    t = tightening(s, Ellipsoid(Q=Q))
    # h_E(±e_i) = √Q_ii and h_E(±Kᵀe_j) = √(k_jᵀ Q k_j) for a centred ellipsoid
    assert np.allclose(t.x_margin, np.sqrt(np.diag(Q)), rtol=1e-12)
    assert np.allclose(t.u_margin, np.sqrt(np.einsum("ji,ik,jk->j", K, Q, K)), rtol=1e-12)
    assert t.feasible and t.reason == ""
    assert position_radius(Ellipsoid(Q=np.diag([4.0, 9.0, 1.0] + [1e-4] * 9))) == pytest.approx(3.0)
    # a tube wider than the actuator box is reported, not raised
    big = tightening(s, Ellipsoid(Q=1e6 * np.eye(12)))
    assert not big.feasible and "empty" in big.reason and np.all(big.u_consumed > 1)


def test_position_radius_of_a_box_is_its_corner_norm_bound():
    from workbench.studies.certs import position_radius

    r = position_radius(Box.symmetric(np.array([1.0, 2.0, 2.0] + [5.0] * 9)))
    # the support over sampled directions is a lower bound of the exact value 3, attained on an axis-free corner
    assert 2.0 <= r <= 3.0 + 1e-12 and r > 2.9


# ----------------------------------------------------------------- studies on tiny grids

def _tiny(spec, **kw):
    from workbench.sweep import SweepSpec

    d = spec.to_dict()
    d.update(kw)
    return SweepSpec.from_dict(d)


@pytest.mark.slow
def test_untightened_tube_equals_nominal_mpc_and_zero_delay_schedules_agree(tmp_path):
    # PAPER_NOTES 6: with the LQR K as ancillary gain and no active constraint both laws are
    # u = −Kx, so every metric of the two controllers coincides, with or without delay
    from workbench.studies import delay_bound
    from workbench.sweep import run_sweep

    spec = _tiny(delay_bound.spec(True), name="db-tiny", scenario={"sim_steps": 12},
                 options={"tighten": False},
                 option_grid={"controller": ["nominal", "tube"], "predictor": ["none"]},
                 points=[{"scenario": {"delay_max": d, "delay_schedule": s, "delay_constant": d}}
                         for d in (0, 2) for s in ("constant", "random")])
    t = run_sweep(spec, tmp_path, progress=False).table
    assert (t["status"] == "ok").all()
    metrics = ["rms_roll", "rms_pitch", "rms_yaw", "max_roll", "rms_effort", "peak_effort"]
    nom = t[t["option.controller"] == "nominal"].reset_index(drop=True)
    tube = t[t["option.controller"] == "tube"].reset_index(drop=True)
    np.testing.assert_allclose(nom[metrics], tube[metrics], rtol=1e-6, atol=1e-9)
    zero = t[t["scenario.delay_max"] == 0]
    first = zero[zero["scenario.delay_schedule"] == "constant"][metrics].to_numpy()
    np.testing.assert_allclose(first, zero[zero["scenario.delay_schedule"] == "random"][metrics],
                               rtol=1e-12)
    summary = delay_bound.summarise(t)
    assert set(summary["delay_max"]) == {0, 2} and (summary["runs"] == 1).all()


@pytest.mark.slow
def test_the_tube_is_tightened_by_the_verified_certificate_leaving_most_input_authority():
    from workbench.paper.scenario import Scenario
    from workbench.studies import delay_bound
    from workbench.studies.certs import TUBE_CANDIDATES, certificate, tightening, tube_tightening

    s = Scenario(disturbance_model="delay-induced", delay_max=2, delay_schedule="random", sim_steps=12)
    name, t = tube_tightening(s)
    fits = {}
    for c in TUBE_CANDIDATES:
        cert = certificate(s, c)
        if cert.verified and cert.set is not None and tightening(s, cert.set).feasible:
            fits[c] = float(np.max(tightening(s, cert.set).u_consumed))
    assert fits and name == min(fits, key=fits.get) and np.all(t.u_consumed < 1)
    tube = delay_bound.job(s, {"controller": "tube", "predictor": "none"})
    nom = delay_bound.job(s, {"controller": "nominal", "predictor": "none"})
    assert tube["tube_certificate"] == name and nom["tube_certificate"] == "-"
    assert tube["input_violations"] == 0 and tube["failed_solves"] == 0
    # the tightened input box (|F| ≤ 20(1 − consumed)) is still wider than the ~10 N this
    # manoeuvre needs, so no constraint is active and the two laws coincide (PAPER_NOTES 6)
    assert tube["rms_effort"] == pytest.approx(nom["rms_effort"], rel=1e-9)


@pytest.mark.slow
def test_monte_carlo_verified_sets_are_never_left_and_heuristic_ones_are(tmp_path):
    from workbench.studies import monte_carlo
    from workbench.sweep import run_sweep

    spec = _tiny(monte_carlo.spec(True), name="mc-tiny", seeds=[0, 1, 2],
                 scenario={"sim_steps": 25}, points=[monte_carlo.SETTINGS[1]])
    t = run_sweep(spec, tmp_path, progress=False).table
    assert (t["status"] == "ok").all(), t["error"].tolist()
    c = monte_carlo.containment_table(t)
    verified = c[c["verified"]]
    assert len(verified) >= 1
    assert (verified["model_exit_steps"] == 0).all() and (verified["model_worst_gauge"] <= 1).all()
    paper = c[c["certificate"] == "lyapunov-paper"].iloc[0]
    assert not paper["verified"] and paper["model_exit_steps"] > 0
    assert monte_carlo.check(t, monte_carlo.summarise(t)) == []
    # the tube is tightened by a verified certificate in this setting, and says so
    from workbench.studies.certs import TUBE_CANDIDATES

    assert set(t["tube_certificate"]) <= set(TUBE_CANDIDATES)


def test_monte_carlo_check_flags_a_verified_set_that_was_left():
    import pandas as pd

    from workbench.studies import monte_carlo

    row = {"status": "ok", "label": "x", "scenario.sim_steps": 10, "tube_certificate": "none"}
    for name in monte_carlo.CERTIFICATES:
        row.update({f"verified[{name}]": name == "lmi-trace", f"model_exits[{name}]": 0,
                    f"model_gauge[{name}]": 0.5, f"loop_exits[{name}]": 0,
                    f"loop_gauge[{name}]": 0.5})
    row["model_exits[lmi-trace]"], row["model_gauge[lmi-trace]"] = 3, 1.2
    failures = monte_carlo.check(pd.DataFrame([row]), None)
    assert len(failures) == 1 and "lmi-trace" in failures[0]


def test_a_sweep_toml_runs_through_run_study(tmp_path, capsys):
    spec = tmp_path / "s.toml"
    spec.write_text('name = "t"\njob = "sweep_jobs:scalar_loop"\nseeds = [0, 1]\n'
                    '[options]\na = 0.5\n')
    assert run_study(str(spec), out_dir=tmp_path, fmt="csv", progress=False,
                     allow_import=True) == 0
    out = capsys.readouterr().out
    lines = [ln for ln in out.splitlines() if ln]
    assert len(lines) == 3 and "peak" in lines[0]  # header + one row per seed


def test_a_base_scenario_applies_to_a_study_except_what_the_study_sets(capsys):
    from workbench.paper.scenario import Scenario
    from workbench.studies import delay_bound
    from workbench.studies.base import scenario_overrides, study_spec

    assert scenario_overrides(Scenario()) == {} and scenario_overrides(None) == {}
    base = Scenario(mass=600.0, delay_max=5)
    spec = study_spec(delay_bound.STUDY, True, base)
    assert spec.name.startswith("delay-bound-quick-") and spec.name != delay_bound.spec(True).name
    cfgs = spec.configurations()
    assert all(c.resolved().mass == 600.0 for c in cfgs)
    assert {c.resolved().delay_max for c in cfgs} == {0, 3}  # the study's own axis wins
    with pytest.raises(ValueError, match="seed"):
        study_spec(delay_bound.STUDY, True, Scenario(seed=4))


def test_every_registered_study_job_runs_without_allow_import():
    from workbench.studies import MODULES, get_study
    from workbench.sweep import registered_jobs

    for name in MODULES:
        assert get_study(name).spec(True).job in registered_jobs(), name


def test_concurrent_readers_of_a_missing_study_run_it_once(monkeypatch, tmp_path):
    """Two notebooks asking at once for a study that is not stored: the first runs it, the
    second waits on the lock beside the results and reads what the first stored."""
    import dataclasses
    import threading
    import time

    import pandas as pd

    from workbench.studies import base

    done, runs = [], []

    def fake_execute(study, **kw):
        runs.append(threading.get_ident())
        time.sleep(0.3)  # long enough for the other reader to arrive meanwhile
        done.append(True)
        table = pd.DataFrame({"key": ["a"]})
        return type("R", (), {"table": table, "summary": table, "directory": kw["out_dir"]})()

    monkeypatch.setattr(base, "execute", fake_execute)
    monkeypatch.setattr(base, "stored", lambda study, out_dir: (pd.DataFrame({"key": ["a"]}), "quick")
                        if done else None)
    study = dataclasses.replace(get_study("delay-bound"), summarise=lambda table: table)
    sources = []
    readers = [threading.Thread(target=lambda: sources.append(base.load_or_run(study, tmp_path)[2]))
               for _ in range(2)]
    for t in readers:
        t.start()
    for t in readers:
        t.join(timeout=30)
    assert len(runs) == 1
    assert sorted(s.split(" ")[0] for s in sources) == ["quick", "stored"]


# ----------------------------------------------------------------- stored full results

def test_histogram_bins_follow_freedman_diaconis_with_sqrt_n_fallbacks():
    from workbench.studies.common import histogram_bins

    # uniform grid 0..99: IQR = 49.5, h = 2·49.5·100^(−1/3) = 21.33…, range 99 → ⌈4.64⌉ = 5 bins
    x = np.arange(100.0)
    edges = histogram_bins(x)
    assert len(edges) - 1 == 5 and edges[0] == 0 and edges[-1] == 99
    # most values equal (IQR 0): ⌈√n⌉ bins; a constant sample: one unit bin around it
    assert len(histogram_bins([0.06] * 99 + [0.07])) - 1 == 10
    assert list(histogram_bins([2.0, 2.0])) == [1.5, 2.5]
    # NaN and text are ignored, not binned
    assert len(histogram_bins([np.nan, 1.0, 2.0, 3.0, 4.0])) >= 2


def test_row_labels_are_words_with_units():
    """Every full study's point labels read as words: no 'key=value' code fragments, no
    slash-joined numbers; delays carry their units."""
    import re

    from workbench.studies import MODULES, get_study

    code = re.compile(r"\w=\w|\d/\d|^mc |Δv (inside|exceeding)$")
    for name in MODULES:
        for c in get_study(name).spec(False).configurations():
            assert not code.search(c.label), f"{name}: {c.label!r}"
    labels = {c.label for c in get_study("delay-bound").spec(False).configurations()}
    assert "constant delay d = 3 steps (6 s)" in labels
    assert "random delay d_k ∈ {0…3} steps (≤ 6 s)" in labels


def _fake_study(tmp_path):
    """A two-point study on the scalar test job (tests/sweep_jobs.py), run for real."""
    from workbench.studies.base import Study
    from workbench.sweep import SweepSpec, run_sweep

    spec = SweepSpec(name="fake", job="sweep_jobs:scalar_loop", seeds=(0, 1),
                     points=({"label": "gain one half", "options": {"a": 0.5}},
                             {"label": "gain nine tenths", "options": {"a": 0.9}}))

    def summarise(t):
        return t.groupby("label", sort=False)["peak"].mean().reset_index()

    study = Study(name="fake", title="fake", spec=lambda quick: spec, summarise=summarise)
    return study, run_sweep(spec, tmp_path / "work", progress=False, allow_import=True).table


def test_export_is_tidy_rounded_relabelled_and_byte_identical_on_rerun(tmp_path):
    from workbench.precision import round_significant
    from workbench.studies.results import export, read_results, tidy

    study, table = _fake_study(tmp_path)
    t = table.copy()
    t["label"] = "an old label"  # labels are not part of the key: the current spec's win
    t["lmi_time_s[d=1]"] = 0.123  # a wall-clock column never reaches a stored table
    t["peak"] = t["peak"] + 1e-13  # round-off below the 6th digit disappears
    out = tidy(study, t)
    assert list(out["label"]) == [c.label for c in study.spec(False).configurations()]
    assert not {"git_commit", "code_hash", "code_version", "lmi_time_s[d=1]"} & set(out.columns)
    assert np.array_equal(out["peak"].to_numpy(), round_significant(table["peak"].to_numpy()))
    with pytest.raises(ValueError, match="full spec"):
        tidy(study, t.iloc[:1])
    first = [p.read_bytes() for p in export(study, t, tmp_path / "a")]
    again = [p.read_bytes() for p in export(study, t, tmp_path / "b")]
    assert first == again
    with pytest.raises(FileNotFoundError, match="compute_study_results.py --only delay-bound"):
        read_results("delay-bound", tmp_path / "a")


def _stored(name):
    from workbench.studies.results import read_results

    return read_results(name)


def test_every_study_has_its_full_results_stored_small():
    from workbench.studies import MODULES, get_study
    from workbench.studies.results import RESULTS_DIR

    files = sorted(RESULTS_DIR.glob("*.parquet"))
    assert sum(p.stat().st_size for p in files) < 2_000_000
    for name in MODULES:
        res = _stored(name)
        keys = [c.key for c in get_study(name).spec(False).configurations()]
        assert list(res.table["key"]) == keys, f"{name}: not the full study, or not in grid order"
        assert (res.table["status"] == "ok").all(), name
        assert not {"git_commit", "code_hash", "code_version"} & set(res.table.columns)


@pytest.mark.parametrize("name", ["conservatism", "delay-bound", "disturbance-model", "monte-carlo",
                                  "certified-delay", "tube-codesign"])
def test_stored_summaries_are_what_the_study_gives_for_the_stored_table(name):
    """The committed summary and further tables follow from the committed per-run table by the
    current code (no stale summary beside a newer table)."""
    from workbench.studies import get_study
    from workbench.studies.results import rounded

    study, res = get_study(name), _stored(name)
    pd = pytest.importorskip("pandas")
    pd.testing.assert_frame_equal(rounded(study.summarise(res.table)), res.summary, check_dtype=False)
    for tname, fn in study.tables.items():
        pd.testing.assert_frame_equal(rounded(fn(res.table)), res.tables[tname],
                                      check_dtype=False)


def test_stored_monte_carlo_has_1000_runs_and_no_verified_set_is_left():
    from workbench.studies import get_study

    res = _stored("monte-carlo")
    assert len(res.table) >= 1000
    cont = res.tables["containment"]
    verified = cont[cont["verified"].astype(bool)]
    assert len(verified) >= 1 and (verified["model_exit_steps"] == 0).all()
    assert (verified["model_worst_gauge"] <= 1 + 1e-7).all()
    assert get_study("monte-carlo").check(res.table, res.summary) == []


def test_stored_results_missing_outside_a_checkout_say_where_they_live(tmp_path, monkeypatch):
    """An installed package has no studies/results/ (nor the script that writes them): the error
    says the tables live in the repository and how to compute the study instead."""
    from workbench.studies import results

    monkeypatch.setattr(results, "RESULTS_DIR", tmp_path / "studies" / "results")
    with pytest.raises(FileNotFoundError, match=r"installed package does not include.*workbench study monte-carlo"):
        results.read_results("monte-carlo")
    with pytest.raises(FileNotFoundError, match=r"compute_study_results\.py --only monte-carlo"):
        results.read_results("monte-carlo", directory=tmp_path)
