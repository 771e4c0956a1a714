"""Cross-check of fast-path closed loops against cvxpy + Clarabel on a sample of their steps.

A run with ``SimOptions(solver='fast')`` solves its QPs with ``workbench.control.fastmpc``. For a few of
its steps (those with an active bound first, then evenly spread; only steps whose QP was solved,
``fallback == 'none'``) the QP is rebuilt from the logged data and solved again by cvxpy +
Clarabel at tight tolerances, and the first nominal input the loop actually used is compared
with it:

* x_init of the QP is the logged nominal state ``nom_*`` (nominal MPC: the state it was solved
  from, measured or predicted; rigid Tube-MPC: the nominal state x_nom,k, x_pred[0] of its QP);
* the bounds are the run's (tightened, for a tube) QP bounds;
* the prediction model is the fixed (A_nom, B_nom), or, for a re-linearised run, the model
  rebuilt at the step j ≤ k of its last update: the plant linearised at the state the loop
  measured there (``measured_index``) and at ū = 0 or the previous command ``cmd_*`` (j − 1);
* that QP is solved by a fresh fast path (``FastMPC``; it returns the exact optimum whatever
  its warm start) and by the reference, and both the fresh solve and the loop's logged nominal
  input ``vnom_*`` (its u_0) are compared with the reference: the logged one checks the loop's
  own solve, and with it the rebuilt model.

The deviation is ‖u − u_ref‖∞ / max(‖u_ref‖∞, 1e-6·‖u_max‖∞), as in ``workbench bench``.
"""

from __future__ import annotations

import warnings
from dataclasses import replace
from typing import Any, Iterable

import numpy as np

from ..control.fastmpc import FastMPC
from ..control.mpc import NominalMPC
from ..precision import REPORT_FLOOR, below
from .controllers import problem_data, relinearizer
from .design import design
from ..spacecraft.state import INPUT_NAMES, STATE_NAMES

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
    active = solved[frame["status"].to_numpy()[solved] == "optimal"].tolist()
    pick = list(np.array(active)[np.linspace(0, len(active) - 1, min(len(active), (per_run + 1) // 2)).astype(int)]) if active else []
    rest = [k for k in solved if k not in pick]
    if rest:
        n = min(len(rest), per_run - len(pick))
        pick += list(np.array(rest)[np.linspace(0, len(rest) - 1, n).astype(int)]) if n > 0 else []
    return np.array(sorted(set(int(k) for k in pick)), int)


def covers(options) -> bool:
    """Whether the cross-check can rebuild a run's QPs from its log: the rigid tube (the MSR QP
    is cvxpy only), no terminal set (cvxpy only), no rate limit (u_prev is not rebuilt), and a
    fixed prediction model or a re-linearised one without a predictor (its linearisation point
    is then a logged state; a predicted state is not logged)."""
    return not (options.tube_variant != "rigid" or options.terminal_set or options.rate_limit
                or (options.relinearize_every and options.predictor != "none"))


def _model_at(relin, frame, options, k: int, X: np.ndarray, C: np.ndarray):
    """(A, B, c) of the prediction model a re-linearised loop solved step k with."""
    j = k - k % int(options.relinearize_every)  # the step of its last update
    x_bar = X[int(frame["measured_index"].iloc[j])]
    u_bar = C[j - 1] if options.relinearize_input == "last" and j > 0 else np.zeros(C.shape[1])
    return relin(x_bar, u_bar)


def crosscheck(scenario, results: Iterable[Any], per_run: int = 4) -> dict[str, Any]:
    """Max relative deviation of the fast path from cvxpy + Clarabel over sampled steps.

    ``results`` are ``SimResult`` objects; runs not on the fast path (solved by cvxpy already)
    or not ``covers``-ed are skipped. Returns {'max_rel_dev', 'steps', 'runs',
    'failed_reference', 'worst'} (worst: a description of the worst step).
    """
    d = design(scenario)
    base = problem_data(scenario, d)
    refs: dict[bool, NominalMPC] = {}  # by parametric_model: one compiled reference each
    solvers: dict[tuple, FastMPC] = {}  # fresh fast paths, one per distinct set of bounds
    relin = None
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
        b = r.qp_bounds if r.qp_bounds is not None else {
            k: np.asarray(getattr(base, k)) for k in ("x_min", "x_max", "u_min", "u_max")}
        relinearized = bool(o.relinearize_every)
        if relinearized not in refs:
            refs[relinearized] = NominalMPC(base, solver="CLARABEL", parametric_model=relinearized,
                                            solver_options=REFERENCE_OPTIONS)
        ref = refs[relinearized]
        b = {k: np.asarray(v, float) for k, v in b.items()}
        ref.set_bounds(**b)
        key = tuple(b[k].tobytes() for k in sorted(b))  # runs share bounds (e.g. every nominal)
        if key not in solvers:  # DAQP is set up on the first sampled step that needs it
            solvers[key] = FastMPC(replace(base, **b), prepare_fallback=False)
        fast = fixed = solvers[key]
        if relinearized and relin is None:
            relin = relinearizer(scenario)
        X = f[list(STATE_NAMES)].to_numpy()
        Xn = f[["nom_" + n for n in STATE_NAMES]].to_numpy()
        C = f[["cmd_" + n for n in INPUT_NAMES]].to_numpy()
        V = f[["vnom_" + n for n in INPUT_NAMES]].to_numpy()
        floor = 1e-6 * float(np.abs(np.asarray(b["u_max"])).max())
        for k in ks:
            if relinearized:
                A, B, c = _model_at(relin, f, o, int(k), X, C)
                ref.set_model(A, B, c)
                fast = fixed.with_model(A, B, c)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                res = ref.solve(Xn[k])
            steps += 1
            if not res.ok:
                failed += 1
                n_failed += 1
                continue
            mine = (fast.solve(Xn[k]).u, V[k])
            dev = max(float(np.abs(u - res.u).max() / max(np.abs(res.u).max(), floor)) for u in mine)
            where = f"{o.controller} run, step {k} ({f['status'].iloc[k]})"
            devs.append((dev, where))
            if dev >= worst:
                worst = dev
                worst_where = where
        done[id(r)] = (devs, len(ks), n_failed)
    return {"max_rel_dev": worst, "steps": steps, "runs": runs, "failed_reference": failed,
            "worst": worst_where}


def combine(*checks: dict[str, Any]) -> dict[str, Any]:
    """One result of several ``crosscheck`` results (e.g. made in separate processes): the
    largest deviation with its description, the counts summed."""
    checks = tuple(c for c in checks if c)
    if not checks:
        return {}
    top = max(checks, key=lambda c: c["max_rel_dev"])
    return {"max_rel_dev": top["max_rel_dev"], "worst": top["worst"],
            **{k: sum(c[k] for c in checks) for k in ("steps", "runs", "failed_reference")}}


def passed(check: dict[str, Any]) -> bool:
    """No deviation above ``TOLERANCE`` and no step the reference failed to solve."""
    return not check or (check["max_rel_dev"] <= TOLERANCE and not check["failed_reference"])


def summary(check: dict[str, Any]) -> str:
    """One line for a report."""
    if not check.get("steps"):
        return "no fast-path step to check"
    dev = check["max_rel_dev"]
    # below REPORT_FLOOR the value and which step attains it are round-off (they differ between
    # CPUs): the committed line states the bound instead
    worst = f"; worst: {check['worst']}" if dev >= REPORT_FLOOR else ""
    s = (f"max relative deviation of u_0 {below(dev)} over {check['steps']} sampled "
         f"steps of {check['runs']} fast-path runs (cvxpy + Clarabel at 1e-14{worst})")
    if check.get("failed_reference"):
        s += f"; the reference failed on {check['failed_reference']} steps"
    return s


__all__ = ["REFERENCE_OPTIONS", "TOLERANCE", "combine", "covers", "crosscheck", "passed",
           "sample_steps", "summary"]
