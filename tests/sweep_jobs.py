"""Small, exactly analysable jobs for the sweep-runner tests (importable by worker processes).

``scalar_loop`` simulates e⁺ = a e + w, |w| ≤ w̄, e₀ = 0, whose reachable set is contained in
the minimal RPI interval [−w̄/(1−|a|), w̄/(1−|a|)] for |a| < 1.
"""

from __future__ import annotations

import os

import numpy as np


def scalar_loop(scenario, options):
    a, wbar = float(options["a"]), float(options.get("wbar", 1.0))
    rng = np.random.default_rng(scenario.seed)
    w = rng.uniform(-wbar, wbar, scenario.sim_steps)
    e, peak = 0.0, 0.0
    for wk in w:
        e = a * e + wk
        peak = max(peak, abs(e))
    log = os.environ.get("SWEEP_TEST_LOG")
    if log:
        with open(log, "a") as fh:
            fh.write(f"{scenario.seed} {scenario.sim_steps} {a}\n")
    if os.environ.get("SWEEP_TEST_CRASH_SEED") == str(scenario.seed):
        os._exit(9)  # as abrupt as `kill -9`: no cleanup, no flushing of anything pending
    if options.get("fail"):
        raise ValueError(f"requested failure for a = {a}")
    return {"peak": peak, "bound": wbar / (1.0 - abs(a)), "final": e, "steps": scenario.sim_steps,
            "contracting": bool(abs(a) < 1)}


def not_a_dict(scenario, options):
    return [1, 2, 3]


def array_metric(scenario, options):
    return {"x": np.zeros(3)}


def sleepy(scenario, options):
    """Slow on purpose (kill, Ctrl-C and concurrency tests): sleeps ``options['sleep']`` s."""
    import time

    time.sleep(float(options.get("sleep", 0.3)))
    return {"value": scenario.seed}
