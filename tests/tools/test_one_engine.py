"""One engine: the core's example, a user's own nonlinear system and ``reproduce`` all step through
``workbench.simulation.engine.run_lockstep``, and one ``reproduce`` builds each design and each
tube once per distinct problem."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from systems import A, B, U, W, X
from workbench.control import design_tube, tube_mpc
from workbench.sets import Box
from workbench.simulation import FunctionPlant, LinearPlant, closed_loop
from workbench.simulation import engine
from workbench.synthesis import linearize

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture
def engine_calls(monkeypatch):
    """Every call of the one time loop, with the number of runs it stepped."""
    calls = []
    real = engine.run_lockstep

    def counted(plant, runs, Ts):
        calls.append(len(list(runs)))
        return real(plant, runs, Ts)

    monkeypatch.setattr(engine, "run_lockstep", counted)
    # the module, not the package's function of the same name
    monkeypatch.setattr(sys.modules["workbench.simulation.closed_loop"], "run_lockstep", counted)
    return calls


def test_the_readme_example_runs_on_the_engine(engine_calls):
    tube = design_tube(A, B, W, X, U, certificate="mrpi-eps")
    run = closed_loop(LinearPlant(A, B, W, seed=1), tube_mpc(tube, N=10), [3.0, 0.0], 30, design=tube)
    assert engine_calls == [1]
    assert run.metrics.certified_steps == 30  # a linear plant with w ∈ W: every premise held


def _cart_pole(x, u, Ts=0.05, M=1.0, m=0.1, l=0.5, g=9.81):
    """The nonlinear cart-pole (cart position, velocity, pole angle, rate), one RK4 step."""
    def f(s):
        _, v, th, w = s
        F = u[0]
        den = M + m * np.sin(th) ** 2
        acc = (F + m * np.sin(th) * (l * w ** 2 - g * np.cos(th))) / den
        alpha = (-F * np.cos(th) - m * l * w ** 2 * np.sin(th) * np.cos(th) + (M + m) * g * np.sin(th)) / (l * den)
        return np.array([v, acc, w, alpha])
    k1 = f(x)
    k2 = f(x + 0.5 * Ts * k1)
    k3 = f(x + 0.5 * Ts * k2)
    k4 = f(x + Ts * k3)
    return x + Ts / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def test_a_four_state_system_linearised_by_the_core_runs_on_the_engine(engine_calls):
    lin = linearize(_cart_pole, np.zeros(4), np.zeros(1))
    assert lin.A.shape == (4, 4) and lin.B.shape == (4, 1)
    # the upright pole is unstable: the linearisation has an eigenvalue outside the unit circle
    assert np.max(np.abs(np.linalg.eigvals(lin.A))) > 1
    Wc = Box.symmetric([2e-3, 1e-2, 2e-3, 1e-2])
    tube = design_tube(lin.A, lin.B, Wc, Box.symmetric([2.0, 3.0, 0.4, 3.0]), Box.symmetric([15.0]),
                       Q=np.diag([1.0, 1.0, 10.0, 1.0]), certificate="mrpi-eps")
    assert tube.verdict == "proved"
    run = closed_loop(FunctionPlant(_cart_pole), tube_mpc(tube, N=20), [0.2, 0.0, 0.05, 0.0], 40,
                      design=tube)
    assert engine_calls == [1]
    # the nonlinear plant's w_k = x⁺ − A x − B u is its linearisation residual: where it stays in
    # W the step is certified, and the frame says which steps it left W on
    m = run.metrics
    w = run.disturbances
    np.testing.assert_allclose(w, run.states[1:] - run.states[:-1] @ lin.A.T - run.inputs @ lin.B.T,
                               rtol=0, atol=1e-12)
    inside = np.all(np.abs(w) <= Wc.radius * (1 + 1e-9), axis=1)
    assert m.certified_steps == int(inside.sum()) and m.premise_failures["qp_solved"] == 0
    assert m.certified_steps >= 30  # small angles: the residual stays well inside W here
    assert abs(run.states[-1, 2]) < 0.05  # the pole is balanced


SCRIPT = r"""
import collections, io, json, sys, tempfile
import numpy as np
import workbench.paper.design as design_mod
import workbench.paper.tube_policy as policy
import workbench.simulation.engine as engine
import workbench.paper.simulate as simulate
import workbench.paper.guarantee as guarantee
from workbench.paper.reproduce import reproduce
from workbench.paper.scenario import Scenario

designs, tubes, loops = collections.Counter(), collections.Counter(), []
real_design, real_tube, real_loop = design_mod.design_from, policy._spacecraft_design, engine.run_lockstep

def design_from(model, scenario, *a, **k):
    designs[repr(design_mod.design_key(scenario))] += 1
    return real_design(model, scenario, *a, **k)

def spacecraft_design(scenario, cert, K=None, require_proved=True):
    key = (repr(design_mod.design_key(scenario)), cert.name, cert.disturbance,
           None if K is None else np.asarray(K).tobytes().hex())
    tubes[repr(key)] += 1
    return real_tube(scenario, cert, K, require_proved)

def run_lockstep(plant, runs, Ts):
    runs = list(runs)
    loops.append(len(runs))
    return real_loop(plant, runs, Ts)

design_mod.design_from = design_from
policy._spacecraft_design = spacecraft_design
for mod in (simulate, guarantee):
    mod.run_lockstep = run_lockstep
with tempfile.TemporaryDirectory() as out:
    code = reproduce(Scenario(), out, stream=io.StringIO(), progress=False)
print(json.dumps({"code": code, "designs": designs, "tubes": tubes, "loops": loops}))
"""


@pytest.mark.slow
def test_one_reproduce_builds_each_design_and_tube_once_and_runs_on_the_engine(tmp_path):
    env = {**os.environ, "PYTHONPATH": str(ROOT), "OPENBLAS_NUM_THREADS": "1", "MPLBACKEND": "Agg",
           "WORKBENCH_CACHE": str(tmp_path / "cache")}
    out = subprocess.run([sys.executable, "-c", SCRIPT], cwd=tmp_path, env=env, capture_output=True,
                         text=True, timeout=1200)
    assert out.returncode == 0, out.stderr[-2000:]
    got = json.loads(out.stdout.strip().splitlines()[-1])
    assert got["code"] == 0
    assert got["designs"] and max(got["designs"].values()) == 1, got["designs"]
    assert got["tubes"] and max(got["tubes"].values()) == 1, got["tubes"]
    assert got["loops"] and sum(got["loops"]) >= 4  # the four cases of Table III, at least
