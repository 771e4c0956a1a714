"""Cross-check of fast-path closed loops against cvxpy + Clarabel on a sample of their steps.

A run with ``SimOptions(solver='fast')`` solves its QPs with ``workbench.control.fastmpc``. For a few of
its steps (those with an active bound first, then evenly spread; only steps whose QP was solved,
``fallback == 'none'``) the QP is rebuilt from the logged data and solved again by cvxpy +
Clarabel at tight tolerances, and the first input the loop actually used is compared with it:

* x_init of the QP is the logged nominal state ``nom_*`` (nominal MPC: the state it was solved
  from, measured or predicted; rigid Tube-MPC: the nominal state x_nom,k, x_pred[0] of its QP);
* the bounds are the run's (tightened, for a tube) QP bounds;
* that QP is solved by a fresh fast path (``FastMPC``; it returns the exact optimum whatever
  its warm start, so it reproduces the loop's solve) and by the reference; for nominal MPC the
  logged command ``cmd_*``, which is the loop's u_0 itself, is compared as well.

The deviation is ‖u − u_ref‖∞ / max(‖u_ref‖∞, 1e-6·‖u_max‖∞), as in ``workbench bench``.
"""

from __future__ import annotations

import warnings
from dataclasses import replace
from typing import Any, Iterable

import numpy as np

from ..control.fastmpc import FastMPC
from ..control.mpc import NominalMPC
from .controllers import problem_data
from .design import design
from .state import INPUT_NAMES, STATE_NAMES

#: Clarabel at tight tolerances: at its defaults the first input of a QP with an active bound
#: is off by up to ~1e-2 relative (a flat objective direction; benchmarks/README.md).
REFERENCE_OPTIONS = dict(tol_gap_abs=1e-14, tol_gap_rel=1e-14, tol_feas=1e-14, tol_ktratio=1e-12,
                         max_iter=400)
#: A deviation above this fails the reproduction (the fast path is tested to ~1e-9).
TOLERANCE = 1e-6


def sample_steps(frame, per_run: int) -> np.ndarray:
    """Up to ``per_run`` solved steps: half with an active bound (status 'optimal'), rest spread."""
    solved = np.flatnonzero((frame["fallback"].to_numpy() == "none")[:-1])
    if len(solved) == 0 or per_run <= 0:
        return np.array([], int)
    active = [k for k in solved if frame["status"].iloc[k] == "optimal"]
    pick = list(np.array(active)[np.linspace(0, len(active) - 1, min(len(active), (per_run + 1) // 2)).astype(int)]) if active else []
    rest = [k for k in solved if k not in pick]
    if rest:
        n = min(len(rest), per_run - len(pick))
        pick += list(np.array(rest)[np.linspace(0, len(rest) - 1, n).astype(int)]) if n > 0 else []
    return np.array(sorted(set(int(k) for k in pick)), int)


def covers(options) -> bool:
    """Whether the cross-check can rebuild a run's QPs from its log: a fixed prediction model
    (a re-linearised one is not logged), the rigid tube (the MSR QP is cvxpy only) and no
    terminal set (cvxpy only)."""
    return not (options.relinearize_every or options.tube_variant != "rigid" or options.terminal_set)


def crosscheck(scenario, results: Iterable[Any], per_run: int = 4) -> dict[str, Any]:
    """Max relative deviation of the fast path from cvxpy + Clarabel over sampled steps.

    ``results`` are ``SimResult`` objects; runs not on the fast path (solved by cvxpy already)
    or not ``covers``-ed (a re-linearised model: the fast path supports it, but the per-step
    model is not logged to rebuild the QP from) are skipped. Returns {'max_rel_dev',
    'steps', 'runs', 'failed_reference', 'worst'} (worst: a description of the worst step).
    """


    d = design(scenario)
    base = problem_data(scenario, d)
    ref: NominalMPC | None = None
    worst, worst_where, steps, runs, failed = 0.0, "", 0, 0, 0
    # a run listed more than once (the same object, e.g. a case the ablation reuses) is solved
    # once and counted each time, exactly as if it were checked again
    done: dict[int, tuple[list[tuple[float, str]], int, int]] = {}
    for r in results:
        o = r.options
        if o.solver != "fast" or not covers(o):
            continue
        if id(r) in done:
            devs, n, n_failed = done[id(r)]
            runs, steps, failed = runs + 1, steps + n, failed + n_failed
            for dev, where in devs:
                if dev >= worst:
                    worst, worst_where = dev, where
            continue
        ks = sample_steps(r.frame, per_run)
        if not len(ks):
            continue
        runs += 1
        devs, n_failed = [], 0
        f = r.frame
        b = r.tube.bounds if r.tube is not None else {
            k: np.asarray(getattr(base, k)) for k in ("x_min", "x_max", "u_min", "u_max")}
        if ref is None:
            ref = NominalMPC(base, solver="CLARABEL", solver_options=REFERENCE_OPTIONS)
        ref.set_bounds(**{k: np.asarray(v, float) for k, v in b.items()})
        fast = FastMPC(replace(base, **{k: np.asarray(v, float) for k, v in b.items()}))
        Xn = f[["nom_" + n for n in STATE_NAMES]].to_numpy()
        C = f[["cmd_" + n for n in INPUT_NAMES]].to_numpy()
        floor = 1e-6 * float(np.abs(np.asarray(b["u_max"])).max())
        for k in ks:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                res = ref.solve(Xn[k])
            steps += 1
            if not res.ok:
                failed += 1
                n_failed += 1
                continue
            mine = [fast.solve(Xn[k]).u] + ([C[k]] if o.controller == "nominal" else [])
            dev = max(float(np.abs(u - res.u).max() / max(np.abs(res.u).max(), floor)) for u in mine)
            where = f"{o.controller} run, step {k} ({f['status'].iloc[k]})"
            devs.append((dev, where))
            if dev >= worst:
                worst = dev
                worst_where = where
        done[id(r)] = (devs, len(ks), n_failed)
    return {"max_rel_dev": worst, "steps": steps, "runs": runs, "failed_reference": failed,
            "worst": worst_where}


def summary(check: dict[str, Any]) -> str:
    """One line for a report."""
    if not check.get("steps"):
        return "no fast-path step to check"
    s = (f"max relative deviation of u_0 {check['max_rel_dev']:.1e} over {check['steps']} sampled "
         f"steps of {check['runs']} fast-path runs (cvxpy + Clarabel at 1e-14; worst: "
         f"{check['worst']})")
    if check.get("failed_reference"):
        s += f"; the reference failed on {check['failed_reference']} steps"
    return s


__all__ = ["REFERENCE_OPTIONS", "TOLERANCE", "covers", "crosscheck", "sample_steps", "summary"]
