"""Shared fixtures: the paper scenario and its design are computed once per session."""

import os
import pickle
import shutil
import tempfile
from pathlib import Path

try:
    import fcntl
except ImportError:  # not POSIX: each process computes its own copy
    fcntl = None
try:
    from xdist.scheduler import WorkStealingScheduling
except ImportError:  # no pytest-xdist: one process, nothing to schedule
    WorkStealingScheduling = None

os.environ.setdefault("MPLBACKEND", "Agg")
#: One scratch directory per test session, shared by every process of the session: pytest-xdist's
#: workers and the subprocesses and notebook kernels the tests start inherit it from the first
#: process (xdist's controller loads this file before it starts the workers). It holds the
#: on-disk certificate cache (``workbench.certificates.cache``, keyed by content and by the
#: source of the certificate code): it starts empty, so each session still computes what it
#: checks, but once, not once per process. Removed when the session that made it ends. The
#: cache's own tests point WORKBENCH_CACHE at their own temporary directory.
SESSION_DIR_ENV = "WORKBENCH_TEST_SESSION_DIR"
_OWN_SESSION_DIR = SESSION_DIR_ENV not in os.environ
if _OWN_SESSION_DIR:
    os.environ[SESSION_DIR_ENV] = tempfile.mkdtemp(prefix="workbench-tests-")
SESSION_DIR = Path(os.environ[SESSION_DIR_ENV])
os.environ["WORKBENCH_CACHE"] = str(SESSION_DIR / "cache")

import pytest

from workbench.paper.scenario import Scenario
from workbench.paper.design import design


#: The slow tier (marker ``slow``): tests that run the 12-state pipeline (certificates, closed
#: loops, studies, notebooks, reproduce), chosen from ``pytest --durations=0`` (>= 1 s on the
#: shared 2-core machine). The fast tier is ``-m "not slow"``; ``.ci/run`` runs both, each test
#: once. A test can also carry ``@pytest.mark.slow`` itself.
SLOW: dict[str, tuple[str, ...]] = {
    "test_cases.py": ("test_ablation_names_what_makes_them_differ", "test_cases_are_the_papers_three_plus_the_same_realisation", "test_relinearisation_about_zero_input_stays_close_to_the_fixed_model"),
    "test_certificates_closed_forms.py": ("test_every_verified_certificate_passes_an_independent_interior_sampling_check", "test_mrpi_lifts_a_flat_disturbance_and_says_so", "test_rakovic_2005_example_eq15"),
    "test_certificates_report.py": ("test_table1_closest_reading_is_the_paper_form_with_principal_axes",),
    "test_certificates_spacecraft.py": ("test_box_iteration_does_not_converge_and_reports_both_tests", "test_delay_induced_mrpi_is_verified", "test_paper_tube_radius_is_not_a_bound", "test_rigorous_sets_are_rpi_and_pass_an_independent_sampling_check"),
    "test_diagnostics.py": ("test_bad_scenario_file_gives_one_line_error_naming_the_field",),
    "test_exact_certificates.py": ("test_every_proved_certificate_passes_an_independent_exact_check", "test_failed_solves_are_uncertified_never_contained", "test_reproduce_exits_non_zero_and_says_why_when_solves_fail"),
    "test_fastmpc.py": ("test_benchmark_direct_solver_paths_solve_the_identical_qp", "test_paper_qp_agrees_with_cvxpy_clarabel_along_the_lqr_run", "test_random_bounded_qps_agree_with_cvxpy_clarabel", "test_riccati_map_equals_condensed_normal_equations"),
    "test_figures.py": ("test_paper_figures_are_written", "test_fig1b_draws_both_bounds_in_their_units", "test_pdf_fonts_keep_every_glyph_and_metric_without_layout_tables", "test_reproduce_writes_figures_and_machine_readable_tables", "test_figures_are_byte_identical_when_redrawn", "test_figures_are_paper_sized_with_legible_fonts_and_no_titles"),
    "test_mpc.py": ("test_msr_tube_with_a_sets_ellipsoid_in_closed_loop", "test_parameter_updates_never_recompile", "test_relinearised_model_is_a_parameter_update", "test_solvers_agree_on_a_constrained_instance", "test_terminal_set_constraint_binds_when_it_must", "test_tube_equals_nominal_without_active_constraints_and_lqr_gain"),
    "test_notebooks.py": ("test_notebook_executes",),
    "test_sets_zonotope_membership.py": ("test_bounds_bracket_the_gauge_and_contains_agrees_with_the_lp", "test_the_first_highs_instance_prints_nothing"),
    "test_simulate.py": ("test_actuator_predictor_is_exact_for_a_matching_constant_delay", "test_bit_for_bit_deterministic_for_scenario_and_seed", "test_certificate_tube_records_containment", "test_forced_infeasibility_is_survived_recorded_and_reported", "test_frame_layout", "test_lockstep_runs_equal_single_runs", "test_measurement_delay_with_exact_predictor_recovers_the_delay_free_loop", "test_tight_input_bound_is_never_exceeded_in_closed_loop"),
    "test_studies.py": ("test_monte_carlo_verified_sets_are_never_left_and_heuristic_ones_are", "test_the_tube_is_tightened_by_the_verified_certificate_leaving_most_input_authority", "test_untightened_tube_equals_nominal_mpc_and_zero_delay_schedules_agree"),
    "test_sweep.py": ("test_dask_local_cluster_gives_the_same_table_as_the_local_executor", "test_killed_sweep_restarts_and_completes_with_one_row_per_configuration"),
    "test_synthesis.py": ("test_design_cache_ignores_fields_that_cannot_change_it",),
    "test_tightening.py": ("test_paper_box_lmi_tube_does_not_fit_the_actuators",),
    "test_docs.py": ("test_api_reference_builds",),
    "test_readme.py": ("test_readme_quick_start_is_short_scenario_free_and_runs",),
    "test_guarantee.py": ("test_fixed_point_converges_on_the_reduced_scenario", "test_non_converged_point_is_never_certified", "test_monte_carlo_of_a_certified_set"),
    "test_bad_inputs.py": ("test_disk_full_in_reproduce_prints_everything_and_keeps_what_was_written", "test_ctrl_c_is_one_line_exit_130_and_rerun_resumes", "test_reproduce_records_the_state_box_override", "test_a_fast_path_that_disagrees_with_cvxpy_fails_the_run_and_says_where", "test_two_runs_writing_the_same_out_at_once_both_succeed", "test_workers_exit_when_the_parent_is_killed"),
    "test_switched_certificates.py": ("test_zero_exits_under_adversarial_delays_with_violations_counted",
                                      "test_spacecraft_d1_certificate_export_record"),
    "test_tube_core.py": ("test_reproduce_studies_and_bench_share_one_tube_design",),
    "test_residual.py": ("test_planar_rigid_body_bound_against_sampling_and_the_hand_bound", "test_enclosure_contains_the_float_map_and_a_non_isotropic_plant", "test_spacecraft_bound_is_sound_and_reports_its_looseness"),
    "test_rate_limit.py": ("test_rate_limit_holds_on_every_nominal_increment_cvxpy_and_fast_agrees", "test_closed_loop_monitors_every_premise_of_the_switched_certificate"),
}


#: Module fixtures that compute the 12-state pipeline (every certificate, the paper's cases):
#: a test that uses one is in the slow tier too.
SLOW_FIXTURES = {"test_exact_certificates.py": "all_certs", "test_certificates_spacecraft.py": "certs",
                 "test_cases.py": "results", "test_certificates_report.py": "t1"}


def pytest_unconfigure(config):
    if _OWN_SESSION_DIR:
        shutil.rmtree(SESSION_DIR, ignore_errors=True)


def computed_once(name: str, compute):
    """``compute()``, evaluated once per session however many xdist workers ask for it.

    For the module fixtures that compute the 12-state pipeline: load scheduling splits a module's
    tests over both workers, and each would compute the fixture. The first process to ask
    computes it and pickles it into ``SESSION_DIR`` under an exclusive lock; a process that asks
    meanwhile waits for it (it would have spent as long computing the same value) and then, like
    any later one, loads the pickle. ``name`` must identify the value within the session.
    """
    path = SESSION_DIR / f"{name}.pkl"
    if fcntl is None:
        return compute()
    with open(SESSION_DIR / f"{name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if path.exists():
            return pickle.loads(path.read_bytes())
        value = compute()
        tmp = path.with_suffix(".tmp")
        tmp.write_bytes(pickle.dumps(value))
        os.replace(tmp, path)
        return value


@pytest.fixture(scope="session")
def once():
    """``computed_once`` for module fixtures: ``once(name, compute)``."""
    return computed_once


@pytest.fixture(scope="session")
def session_dir() -> Path:
    """The session's shared scratch directory (see ``SESSION_DIR``)."""
    return SESSION_DIR


#: The longest tests of the slow tier (``--durations``, 10-30 s each on 2 cores), in the order
#: they start: first, so that the many short tests fill in around them on the other worker
#: (longest-processing-time-first; with a long test last, one worker idles while it runs).
LONG_FIRST = (
    "test_release.py::test_wheel_builds_passes_twine_and_runs_outside_the_checkout",
    "test_figures.py::test_reproduce_reruns_are_byte_identical_and_timings_stay_out",
    "test_notebooks.py::test_notebook_executes_and_its_stored_numbers_are_current",
    "test_exact_certificates.py::test_reproduce_exits_non_zero_and_says_why_when_solves_fail",
)


#: Tests that read a value another (long) test computes first (``computed_once``): they run
#: last, so that no worker waits on the lock while the other computes it.
LAST = (
    "test_figures.py::test_reproduce_writes_figures_and_machine_readable_tables",
    "test_figures.py::test_paper_figures_are_written",
)


def _long_rank(item) -> int:
    path, _, name = item.nodeid.partition("::")
    key = f"{path.rsplit('/', 1)[-1]}::{name.split('[')[0]}"
    if key in LAST:
        return len(LONG_FIRST) + 1
    return LONG_FIRST.index(key) if key in LONG_FIRST else len(LONG_FIRST)


def pytest_collection_modifyitems(config, items):
    for item in items:
        path, _, name = item.nodeid.partition("::")
        module = path.rsplit("/", 1)[-1]
        if (name.split("[")[0] in SLOW.get(module, ())
                or SLOW_FIXTURES.get(module) in getattr(item, "fixturenames", ())):
            item.add_marker(pytest.mark.slow)
    items.sort(key=_long_rank)  # stable: the rest keep their order


if WorkStealingScheduling is not None:
    def pytest_xdist_make_scheduler(config, log):
        """Work stealing instead of xdist's default load scheduling (``-n 2`` alone): a worker
        that runs out takes half of the other's queue, so the long tests placed first
        (``LONG_FIRST``) spread over both workers. An explicit ``--dist`` mode is kept."""
        if config.getoption("dist") != "load":
            return None
        return WorkStealingScheduling(config, log)


@pytest.fixture(scope="session")
def scenario() -> Scenario:
    return Scenario()


@pytest.fixture(scope="session")
def paper_design(scenario):
    return design(scenario)
