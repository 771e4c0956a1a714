"""Issue 25, items 11, 12, 15, 16 and the dlqr bullet of 17: bad input refused at its cause.

``CLI_CASES`` drives the command line in-process like ``tests/tools/test_bad_inputs.py``: each case
asserts the exit code, no traceback, the needles of its one-line message and a time limit (the
refusal comes before any computing). ``LIB_CASES`` does the same for the library. Then: the
delay default that moves with its bound (12), Ctrl-C at any moment of ``workbench`` (16), and
``dlqr`` under changes of units (17).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from bad_paths import a_file, readonly_itself  # tests/bad_paths.py
from cli_errors import assert_refused  # tests/cli_errors.py

from workbench.cli import main

TESTS = Path(__file__).resolve().parents[1]  # tests/, its shared helpers
ROOT = TESTS.parent


def _J(*diag: float, off: float = 0.0) -> str:
    a, b, c = diag
    return f"inertia=[[{a}, {off}, 0], [{off}, {b}, 0], [0, 0, {c}]]"


TS_RANGE, MASS_RANGE, J_RANGE = "[0.0001, 1000] s", "[0.001, 1e+07] kg", "[1e-06, 1e+10] kg m^2"

# (id, argv builder (tmp_path -> argv), exit code, needles of the one-line message, time limit s)
CLI_CASES = [
    # --- 11: extreme values named at once, not "(A, B) is not stabilisable" deep inside ---
    ("Ts-1e-300", lambda t: ["diagnose", "--set", "Ts=1e-300"], 2,
     ["Scenario.Ts", "1e-300 s", TS_RANGE, "WORKBENCH_NO_RANGE_LIMITS"], 1.0),
    ("Ts-1e300", lambda t: ["diagnose", "--set", "Ts=1e300"], 2, ["Scenario.Ts", TS_RANGE], 1.0),
    ("mass-1e-300", lambda t: ["diagnose", "--set", "mass=1e-300"], 2,
     ["Scenario.mass", MASS_RANGE], 1.0),
    ("mass-1e300", lambda t: ["diagnose", "--set", "mass=1e300"], 2,
     ["Scenario.mass", MASS_RANGE], 1.0),
    ("inertia-1e-12-moment", lambda t: ["diagnose", "--set", _J(100, 100, 1e-12)], 2,
     ["Scenario.inertia", "smallest principal moment 1e-12", J_RANGE], 1.0),
    ("inertia-1e11-entries", lambda t: ["diagnose", "--set", _J(1e11, 1e11, 1e11)], 2,
     ["Scenario.inertia", "largest entry", J_RANGE], 1.0),
    ("inertia-condition-1e9", lambda t: ["diagnose", "--set", _J(1e-4, 1e5, 1e5)], 2,
     ["Scenario.inertia", "condition number 1e+09", "1e+08"], 1.0),
    ("inertia-not-a-rigid-body", lambda t: ["diagnose", "--set", _J(1e9, 100, 100)], 2,
     ["Scenario.inertia", "triangle inequality"], 1.0),
    ("inertia-not-symmetric", lambda t: ["diagnose", "--set",
                                         "inertia=[[100, 1, 0], [0, 100, 0], [0, 0, 100]]"], 2,
     ["Scenario.inertia", "symmetric"], 1.0),
    ("inertia-not-definite", lambda t: ["diagnose", "--set", _J(100, 100, -1)], 2,
     ["Scenario.inertia", "positive definite", "-1"], 1.0),
    ("fd_step-1e300", lambda t: ["diagnose", "--set", "fd_step=1e300"], 2,
     ["Scenario.fd_step", "(0, 0.01]"], 1.0),
    ("fd_step-0.5", lambda t: ["diagnose", "--set", "fd_step=0.5"], 2,
     ["Scenario.fd_step", "(0, 0.01]"], 1.0),
    ("fd_step-zero", lambda t: ["diagnose", "--set", "fd_step=0"], 2, ["Scenario.fd_step", "> 0"], 1.0),
    ("fd_step-negative", lambda t: ["diagnose", "--set", "fd_step=-1e-5"], 2,
     ["Scenario.fd_step", "> 0"], 1.0),
    # --- 12: an explicit constant above the bound is still refused ---
    ("delay-constant-2-max-1", lambda t: ["diagnose", "--set", "delay_max=1", "--set",
                                          "delay_constant=2"], 2,
     ["Scenario.delay_constant", "delay_max = 1"], 1.0),
    # --- 15: certificates --export ---
    ("certificates-export-with-table1", lambda t: ["certificates", "--table1", "--export",
                                                   str(t / "e")], 2, ["--export", "--table1"], 1.0),
    ("certificates-export-read-only", lambda t: ["certificates", "--export", readonly_itself(t)], 2,
     ["--export", "ro2", "read-only"], 1.0),
    ("certificates-export-is-a-file", lambda t: ["certificates", "--export", a_file(t)], 2,
     ["--export", "afile", "not a directory"], 1.0),
]


@pytest.mark.parametrize("case", CLI_CASES, ids=[c[0] for c in CLI_CASES])
def test_cli_bad_input_table(case, tmp_path, capsys, monkeypatch):
    name, argv_of, code, needles, limit = case
    monkeypatch.chdir(tmp_path)
    assert_refused(name, argv_of(tmp_path), code, needles, limit, capsys)


def _lib_cases():
    from workbench.paper.scenario import DelayConfig, PlantConfig, Scenario

    return [
        ("scenario-Ts-1e-300", lambda: Scenario(Ts=1e-300), "Scenario.Ts"),
        ("scenario-mass-1e300", lambda: Scenario(mass=1e300), "Scenario.mass"),
        ("plant-inertia-1e-12", lambda: PlantConfig(inertia=np.diag([100.0, 100.0, 1e-12])),
         "Scenario.inertia"),
        ("scenario-fd_step-1e300", lambda: Scenario(fd_step=1e300), "Scenario.fd_step"),
        ("replace-Ts-1e300", lambda: Scenario().replace(Ts=1e300), "Scenario.Ts"),
        ("delay-explicit-constant-above", lambda: DelayConfig(max=1, constant=2), "delay_constant"),
        ("delay-replace-max-below-explicit-constant",
         lambda: Scenario(delay_max=5, delay_constant=4).replace(delay_max=3), "delay_constant"),
    ]


LIB_CASES = [c[0] for c in _lib_cases()]


@pytest.mark.parametrize("index", range(len(LIB_CASES)), ids=LIB_CASES)
def test_library_bad_input_table(index):
    name, call, needle = _lib_cases()[index]
    with pytest.raises(ValueError) as info:
        call()
    assert needle in str(info.value), (name, str(info.value))
    assert "\n" not in str(info.value)


# --------------------------------------------------------------------------- 11: the ranges

def test_the_ends_of_each_range_are_accepted():
    from workbench.paper.scenario import Scenario

    for kw in ({"Ts": 1e-4}, {"Ts": 1e3}, {"mass": 1e-3}, {"mass": 1e7}, {"fd_step": 1e-2},
               {"inertia": np.diag([1e-6] * 3)}, {"inertia": np.diag([1e10] * 3)},
               {"inertia": np.diag([1e-3, 1e5, 1e5])},  # condition number 1e8 exactly
               {"inertia": np.diag([1.0, 1.0, 2.0])}):  # a flat plate: J_3 = J_1 + J_2
        Scenario(**kw)


def test_the_ranges_can_be_lifted_but_never_positivity_or_definiteness(monkeypatch):
    from workbench.paper.scenario import Scenario

    monkeypatch.setenv("WORKBENCH_NO_RANGE_LIMITS", "1")
    assert Scenario(Ts=1e-5).Ts == 1e-5 and Scenario(mass=1e8).mass == 1e8
    assert Scenario(inertia=np.diag([1e-9, 1.0, 1.0])).inertia[0][0] == 1e-9
    for kw, needle in (({"Ts": 0.0}, "Scenario.Ts"), ({"fd_step": -1.0}, "Scenario.fd_step"),
                       ({"inertia": np.diag([1.0, 1.0, -1.0])}, "positive definite")):
        with pytest.raises(ValueError, match=needle):
            Scenario(**kw)


def test_each_range_is_documented_in_the_fields_docstring():
    import inspect

    from workbench.paper.scenario import PlantConfig

    src = inspect.getsource(PlantConfig)
    for text in ("[1e-4, 1e3] s", "[1e-3, 1e7] kg", "[1e-6, 1e10] kg·m²", "≤ 1e8", "(0, 1e-2]",
                 "triangle"):
        assert text in src, text


@pytest.mark.slow
def test_the_ends_of_the_ranges_run_through_the_design():
    """At the ends of the ranges the pipeline reaches its gain (no deep failure with a wrong cause)."""
    from workbench.paper.design import design
    from workbench.paper.scenario import Scenario
    from workbench.synthesis.lqr import is_schur

    for kw in ({"Ts": 1e-4}, {"Ts": 1e3}, {"mass": 1e-3}, {"mass": 1e7}, {"fd_step": 1e-2},
               {"inertia": np.diag([1e-6, 100.0, 100.0])}, {"inertia": np.diag([1e10] * 3)}):
        d = design(Scenario(**kw))
        assert is_schur(d.A_cl), kw


# --------------------------------------------------------------------------- 12: delay default

def test_delay_max_1_alone_is_accepted_and_the_default_constant_moves_with_it(capsys):
    """Choice: the default delay_constant moves with the bound (min(2, delay_max)) rather than
    being validated only under the constant schedule, because the paper's constant-delay case
    (Fig. 3, reproduce and the ablation) uses delay_constant whatever the schedule: it must lie
    within the bound wherever the scenario goes."""
    from workbench.paper.scenario import DelayConfig, Scenario

    assert main(["scenario", "--set", "delay_max=1"]) == 0
    out = capsys.readouterr().out
    assert "max = 1" in out and "constant = 1" in out
    assert Scenario(delay_max=1).delay_constant == 1 and Scenario(delay_max=0).delay_constant == 0
    assert Scenario().delay_constant == 2 and Scenario(delay_max=7).delay_constant == 2
    # path independent: a replaced bound carries a default constant along, an explicit one stays
    assert Scenario().replace(delay_max=1) == Scenario(delay_max=1)
    assert Scenario(delay_max=1).replace(delay_max=4) == Scenario(delay_max=4)
    assert Scenario(delay_max=5, delay_constant=4).replace(delay_max=6).delay_constant == 4
    assert DelayConfig().replace(max=1).constant == 1
    # the default scenario's flat dict (the sweep keys) is unchanged
    assert Scenario().to_dict()["delay_constant"] == 2
    s = Scenario(delay_max=1, delay_schedule="constant")
    assert Scenario.from_dict(s.to_nested_dict()) == s


# --------------------------------------------------------------------------- 16: Ctrl-C

def test_importing_the_cli_costs_no_numpy_or_pandas():
    """The console script runs ``from workbench.cli import main`` outside any handler: that
    import is now the standard library only, the heavy imports run inside ``main``."""
    code = "import sys, workbench.cli; print(sorted({'numpy', 'pandas'} & set(sys.modules)))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT,
                         env={**os.environ, "PYTHONPATH": str(ROOT)}, check=True).stdout
    assert out.strip() == "[]", out


def test_ctrl_c_before_the_command_runs_is_one_line(monkeypatch, capsys):
    import workbench.cli as cli

    def interrupted():
        raise KeyboardInterrupt

    monkeypatch.setattr(cli, "build_parser", interrupted)
    try:
        code = cli.main(["diagnose"])
    except KeyboardInterrupt:  # not caught by main: it would stop this test session
        pytest.fail("KeyboardInterrupt escaped workbench.cli.main")
    assert code == 130
    assert capsys.readouterr().err == "workbench: interrupted; rerun to start again\n"


def _entry_point() -> list[str]:
    """The console script ``workbench`` run by this interpreter (a pyenv shim would add a shell
    in between), else ``python -m workbench``."""
    script = Path(sys.executable).with_name("workbench")
    if script.is_file() and script.read_bytes().startswith(b"#!") \
            and b"workbench.cli" in script.read_bytes():
        return [sys.executable, str(script)]
    return [sys.executable, "-m", "workbench"]


def _startup_seconds() -> float:
    """How long this interpreter takes to start (its ``site`` import included: a SIGINT in there
    is Python's own "Fatal Python error: init_import_site", before any workbench code runs)."""
    times = []
    for _ in range(3):
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-c", "pass"], check=True)
        times.append(time.perf_counter() - t0)
    return min(times)


@pytest.mark.skipif(sys.platform == "win32", reason="POSIX signals")
def test_sigint_at_any_moment_after_start_is_one_line_and_exit_130(tmp_path):
    start = _startup_seconds()
    env = {**os.environ, "PYTHONPATH": str(ROOT), "OPENBLAS_NUM_THREADS": "1", "MPLBACKEND": "Agg"}
    for after in (0.02, 0.15, 0.4, 0.9):  # the imports, parsing, the command itself
        proc = subprocess.Popen([*_entry_point(), "diagnose"], env=env, cwd=tmp_path,
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        time.sleep(1.5 * start + after)
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=60)
        if proc.returncode == 0:  # finished before the signal came: nothing to check
            continue
        assert proc.returncode == 130, (after, proc.returncode, err)
        assert "Traceback" not in err and "KeyboardInterrupt" not in err, (after, err)
        assert err.count("\n") == 1 and "interrupted" in err, (after, err)


@pytest.mark.skipif(sys.platform == "win32", reason="POSIX signals")
def test_sigint_after_the_command_finished_does_not_kill_the_exit(tmp_path):
    """Interpreter shutdown restores SIGINT's default action: a Ctrl-C landing after the output
    was complete killed ``workbench diagnose`` silently (exit -2, seen on CI). Once the command is
    over, the entry point ignores it; the signal here comes exactly then, so no timing is involved."""
    code = ("import os, signal, sys, time\nsys.argv = ['workbench', 'scenario']\n"
            "from workbench.cli import main\ncode = main()\n"
            "os.kill(os.getpid(), signal.SIGINT)\ntime.sleep(0.05)\nsys.exit(code)")
    out = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True,
                         text=True, env={**os.environ, "PYTHONPATH": str(ROOT)}, timeout=120)
    assert out.returncode == 0, (out.returncode, out.stderr)
    assert out.stderr == "" and "mass" in out.stdout


def test_main_called_with_argv_leaves_the_callers_sigint_handler_alone(capsys):
    handler = signal.getsignal(signal.SIGINT)
    assert main(["scenario"]) == 0
    assert signal.getsignal(signal.SIGINT) is handler


# --------------------------------------------------------------------------- 17: dlqr and units

def _rescaled(A, B, Q, R, D, E):
    """The same problem in other units: x = D x', u = E u'."""
    return (A * (D[None, :] / D[:, None]), B * E[None, :] / D[:, None], Q * np.outer(D, D),
            R * np.outer(E, E))


def _back(Ks, D, E):
    """K' = E⁻¹ K D in the new units, so K = E K' D⁻¹."""
    return Ks * (E[:, None] / D[None, :])


DOUBLE_INTEGRATOR = (np.array([[1.0, 1.0], [0.0, 1.0]]), np.array([[0.5], [1.0]]), np.eye(2), np.eye(1))
UNITS = [(1e-4, 1e4, 1e-4), (1e-4, 1e4, 1.0), (1e4, 1e-4, 1e4), (1e4, 1e-4, 1.0), (1e4, 1.0, 1e-4),
         (1e-4, 1e-4, 1e4), (1.0, 1e4, 1e-4)]


@pytest.mark.parametrize("units", UNITS, ids=[f"D={u[0]:g},{u[1]:g};E={u[2]:g}" for u in UNITS])
def test_dlqr_double_integrator_in_other_units_gives_the_same_gain(units):
    from workbench.synthesis.lqr import dlqr, is_stabilizable

    A, B, Q, R = DOUBLE_INTEGRATOR
    K, P = dlqr(A, B, Q, R)
    D, E = np.array(units[:2]), np.array(units[2:])
    As, Bs, Qs, Rs = _rescaled(A, B, Q, R, D, E)
    assert is_stabilizable(As, Bs)
    Ks, Ps = dlqr(As, Bs, Qs, Rs)
    assert np.linalg.norm(_back(Ks, D, E) - K) <= 1e-8 * np.linalg.norm(K)
    assert np.linalg.norm(Ps * np.outer(D, D) ** -1 - P) <= 1e-8 * np.linalg.norm(P)


def _random_systems(count: int, seed: int):
    """Stabilisable (A, B) with unstable modes (ρ(A) = 1.2), Q = I, R = I, and well-conditioned
    DAREs (cond P ≤ 1e5: the gain is then itself accurate to ~1e-12, so a 1e-8 comparison
    measures the units, not the conditioning)."""
    from workbench.synthesis.lqr import dlqr

    rng = np.random.default_rng(seed)
    out = []
    while len(out) < count:
        n, m = int(rng.integers(2, 7)), int(rng.integers(1, 3))
        A = rng.normal(size=(n, n))
        A *= 1.2 / np.max(np.abs(np.linalg.eigvals(A)))
        B = rng.normal(size=(n, m))
        D, E = 10.0 ** rng.uniform(-4, 4, n), 10.0 ** rng.uniform(-4, 4, m)
        K, P = dlqr(A, B, np.eye(n), np.eye(m))
        if np.linalg.cond(P) <= 1e5:
            out.append((A, B, K, D, E))
    return out


def test_dlqr_random_stabilisable_systems_in_other_units_give_the_same_gain():
    """Before the fix about half of these were refused as "not stabilisable"."""
    from workbench.synthesis.lqr import dlqr, is_stabilizable

    for i, (A, B, K, D, E) in enumerate(_random_systems(100, 1)):
        n, m = B.shape
        As, Bs, Qs, Rs = _rescaled(A, B, np.eye(n), np.eye(m), D, E)
        assert is_stabilizable(As, Bs), i
        Ks, _ = dlqr(As, Bs, Qs, Rs)
        err = np.linalg.norm(_back(Ks, D, E) - K) / np.linalg.norm(K)
        assert err <= 1e-8, (i, err)


UNSTABILISABLE = {
    "diagonal": (np.diag([1.1, 0.5]), np.array([[0.0], [1.0]])),
    "jordan-block-uncontrolled": (np.array([[1.0, 1.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 0.3]]),
                                  np.array([[0.0], [0.0], [1.0]])),
    "unstable-pair-uncontrolled": (np.array([[0.0, -1.2, 0.0], [1.2, 0.0, 0.0], [0.0, 0.0, 0.5]]),
                                   np.array([[0.0], [0.0], [1.0]])),
}


@pytest.mark.parametrize("name", sorted(UNSTABILISABLE))
@pytest.mark.parametrize("scale", [1.0, 1e-4, 1e4])
def test_dlqr_still_refuses_a_truly_unstabilisable_system_in_any_units(name, scale):
    from workbench.synthesis.lqr import dlqr, is_stabilizable

    A, B = UNSTABILISABLE[name]
    n = A.shape[0]
    D = np.array([scale ** (i % 2) for i in range(n)]) * (1.0 if scale == 1.0 else 3.0)
    E = np.array([1.0 / scale])
    As, Bs, Qs, Rs = _rescaled(A, B, np.eye(n), np.eye(1), D, E)
    assert not is_stabilizable(As, Bs)
    with pytest.raises(ValueError, match="not stabilisable"):
        dlqr(As, Bs, Qs, Rs)
    # and hidden by an orthogonal change of coordinates (no zero pattern left to see)
    V = np.linalg.qr(np.random.default_rng(0).normal(size=(n, n)))[0]
    assert not is_stabilizable(V @ A @ V.T, V @ B)


def test_dlqr_keeps_the_unscaled_path_for_the_spacecraft(paper_design):
    """The paper's problem is well scaled: its gain is the unscaled DARE's, bit for bit."""
    import scipy.linalg

    from workbench.synthesis.lqr import BALANCE_SPREAD, balancing

    d = paper_design
    t, s = balancing(d.A, d.B, d.R)
    assert np.max(np.abs(np.log2(np.concatenate([t, s])))) <= BALANCE_SPREAD
    P = scipy.linalg.solve_discrete_are(d.A, d.B, d.Q, d.R)
    P = 0.5 * (P + P.T)
    K = np.linalg.solve(d.B.T @ P @ d.B + d.R, d.B.T @ P @ d.A)
    assert np.array_equal(K, d.K) and np.array_equal(P, d.P)
