"""Sections ``solve`` and ``scaling``: the QPs a closed loop of the scenario visits, recorded
once and replayed in order on every solver path (each with its own warm start), per-step wall
and CPU time; the same replay against the horizon N."""

from __future__ import annotations

import gc
import time
from dataclasses import dataclass, replace
from typing import Any, Callable

import numpy as np
import pandas as pd

from ..control.qp import MPCProblemData
from ..control.solvers import DIRECT_PATHS, WorkbenchPath
from ..paper.controllers import problem_data
from ..paper.simulate import SimOptions, simulate, tube_bounds
from ..spacecraft.state import STATE_NAMES
from ..paper.tube_policy import TUBE_POLICY, choose_tube
from .common import BenchConfig, _quiet, _stats_ms

AGREE_TOL = 1e-5
#: The fast path as an online controller: DAQP set up at construction, not in a timed step.
FAST_ONLINE = {"prepare_fallback": True}
#: Tight Clarabel tolerances for the agreement reference: at the defaults (gap 1e-8) the first
#: input is off by up to ~1e-2 relative when bounds are active (a flat objective direction).
TIGHT_CLARABEL = dict(tol_gap_abs=1e-14, tol_gap_rel=1e-14, tol_feas=1e-14, tol_ktratio=1e-12,
                      max_iter=400)


@dataclass(frozen=True)
class QPSequence:
    """The QPs one closed loop solved: the data, the bounds used, and each step's x_init."""

    case: str
    data: MPCProblemData
    bounds: dict[str, np.ndarray]
    x_inits: np.ndarray
    note: str
    active: np.ndarray | None = None
    """Steps whose QP had an active bound (from the fast path's status in the recording run)."""


#: The ablation's active input box of ``workbench.paper.cases`` (QP box |F| ≤ 5 N, |τ| ≤ 0.12 N·m).
ACTIVE_BOX_MARGINS = (15.0, 15.0, 15.0, 4.88, 4.88, 4.88)


def tube_choice(scenario):
    """The tube of the certified Tube-MPC case: the one reproduce and the studies use
    (``workbench.paper.tube_policy.choose_tube`` with the shared policy)."""

    return choose_tube(scenario, TUBE_POLICY)


def _tube_options(scenario) -> tuple[Any, str]:
    """SimOptions of the certified Tube-MPC run, and where its tightening came from."""

    choice = tube_choice(scenario)
    if choice.design is not None:
        opts = SimOptions(controller="tube", solver="fast", **choice.sim_options())
        with _quiet():
            return opts, tube_bounds(scenario, opts)[2]
    return (SimOptions(controller="tube", solver="fast", u_tighten=ACTIVE_BOX_MARGINS),
            f"no proved certificate gives a non-empty tightening ({choice.reason}); the active "
            "input box instead")


def _tube_cases(scenario) -> list[tuple[str, Any, str]]:
    """(case, options, note): the certified tube, and the tube on the active input box."""

    opts, note = _tube_options(scenario)
    box = SimOptions(controller="tube", solver="fast", u_tighten=ACTIVE_BOX_MARGINS)
    return [("tube", opts, f"rigid tube; {note}"),
            ("tube-active-box", box, "rigid tube; QP input box |F| <= 5 N, |tau| <= 0.12 N m "
                                     "(workbench.paper.cases ablation)")]


def closed_loop_sequences(scenario, steps: int | None) -> list[QPSequence]:
    """Run nominal and Tube-MPC closed loops (fast path) and record the QPs they solved."""

    out = []
    data = problem_data(scenario)
    base = {k: np.asarray(getattr(data, k)) for k in ("x_min", "x_max", "u_min", "u_max")}
    with _quiet():
        nominal = simulate(scenario, SimOptions(controller="nominal", solver="fast", steps=steps))
    X = nominal.frame[list(STATE_NAMES)].to_numpy()[:-1]
    out.append(QPSequence("nominal", data, base, X, "x_init = measured state (actuator delay)",
                          (nominal.frame.status == "optimal").to_numpy()[:-1]))
    for case, opts, note in _tube_cases(scenario):
        opts = opts.replace(steps=steps)
        with _quiet():
            tube = simulate(scenario, opts)
            bounds = tube_bounds(scenario, opts)[1]
        Xn = tube.frame[["nom_" + n for n in STATE_NAMES]].to_numpy()[:-1]
        active = (tube.frame.status == "optimal").to_numpy()[:-1]
        out.append(QPSequence(case, replace(data, **bounds), dict(bounds), Xn,
                              f"{note}; x_init = nominal state; {int(active.sum())} steps with an "
                              "active bound", active))
    return out


def _reference_inputs(seq: QPSequence) -> np.ndarray:
    path = WorkbenchPath(seq.data, "CLARABEL", TIGHT_CLARABEL, name="reference")
    U = []
    for x in seq.x_inits:
        u, ok = path.solve(x)
        U.append(u if ok else np.full(seq.data.nu, np.nan))
    return np.array(U)


def _rel_err(U: np.ndarray, U_ref: np.ndarray, u_max: np.ndarray) -> np.ndarray:
    floor = 1e-6 * float(np.abs(u_max).max())
    return np.abs(U - U_ref).max(axis=1) / np.maximum(np.abs(U_ref).max(axis=1), floor)


def replay(seq: QPSequence, make: Callable[[MPCProblemData], Any], U_ref: np.ndarray | None,
           repeats: int = 1, budget_s: float | None = None) -> dict[str, Any]:
    """Build a path, warm it up once, then time every QP of the sequence in order.

    With ``repeats`` > 1 the whole replay is repeated on a fresh path and each step keeps its
    fastest time (the per-step minimum, as ``timeit`` advises): the statistics then describe
    the algorithm rather than the other processes of a shared machine; ``max_raw_ms`` is the
    largest single time seen. The garbage collector is paused while timing (as ``timeit``
    does): a full collection in a process holding many cvxpy objects takes milliseconds and
    lands on whichever solve happens to trigger it.

    Each step is timed on both clocks: wall (``perf_counter``, inside) and CPU
    (``process_time``, outside the wall reads); ``cpu_ms`` is the median step's CPU time, the
    same statistic as ``median_ms`` (each step's minimum over the repeats). ``budget_s``: no
    further replay once the replays so far took that long (``repeats`` records how many ran).
    """
    T = np.full((max(1, int(repeats)), len(seq.x_inits)), np.nan)
    C = np.full_like(T, np.nan)
    start = time.perf_counter()
    for r in range(T.shape[0]):
        if r and budget_s is not None and time.perf_counter() - start > budget_s:
            T, C = T[:r], C[:r]
            break
        t0 = time.perf_counter()
        path = make(seq.data)
        path.solve(seq.x_inits[0])  # compile / set up / first factorisation
        if r == 0:
            setup, name = time.perf_counter() - t0, path.name
        U, fails = [], 0
        gc.collect()
        gc.disable()
        try:
            for k, x in enumerate(seq.x_inits):
                c = time.process_time()
                t = time.perf_counter()
                u, ok = path.solve(x)
                T[r, k] = time.perf_counter() - t
                C[r, k] = time.process_time() - c
                U.append(u)
                fails += not ok
        finally:
            gc.enable()
        del path
    best = T.min(axis=0)
    row = {"path": name, **_stats_ms(best), "cpu_ms": float(np.median(C.min(axis=0))) * 1e3,
           "max_raw_ms": float(T.max()) * 1e3, "repeats": T.shape[0],
           "setup_ms": setup * 1e3, "failed": fails}
    if seq.active is not None and seq.active.any():
        row["active_steps"] = int(seq.active.sum())
        row["median_active_ms"] = float(np.median(best[seq.active])) * 1e3
    if U_ref is not None:
        err = _rel_err(np.array(U), U_ref, np.asarray(seq.data.u_max))
        row["max_rel_err_u0"] = float(np.nanmax(err))
        row["agrees_1e-5"] = bool(np.nanmax(err) <= AGREE_TOL)
    return row


def _path_factories(include_scs: bool) -> list[tuple[str, Callable]]:
    fac: list[tuple[str, Callable]] = [
        ("fast", lambda d: WorkbenchPath(d, "fast", FAST_ONLINE)),
        ("cvxpy+CLARABEL", lambda d: WorkbenchPath(d, "CLARABEL")),
        ("cvxpy+OSQP", lambda d: WorkbenchPath(d, "OSQP")),
    ]
    if include_scs:
        fac.append(("cvxpy+SCS", lambda d: WorkbenchPath(d, "SCS")))
    for cls in DIRECT_PATHS:
        fac.append((cls.name, cls))
    return fac


def bench_solve(scenario, cfg: BenchConfig) -> tuple[pd.DataFrame, list[QPSequence]]:
    rows = []
    seqs = closed_loop_sequences(scenario, cfg.steps)
    for seq in seqs:
        U_ref = _reference_inputs(seq)
        for name, make in _path_factories(include_scs=not cfg.quick):
            try:
                row = replay(seq, make, U_ref, cfg.repeats, cfg.replay_budget_s)
            except ImportError as exc:
                row = {"path": name, "note": f"skipped: {exc}"}
            except Exception as exc:  # noqa: BLE001 - a failing path is a row, not a crash
                row = {"path": name, "note": f"error: {type(exc).__name__}: {exc}"[:160]}
            rows.append({"section": "solve", "case": seq.case, "N": seq.data.N, **row,
                         "note": row.get("note", seq.note)})
    return pd.DataFrame(rows), seqs


def bench_scaling(seq: QPSequence, cfg: BenchConfig) -> pd.DataFrame:
    """Median solve time against N on the first ``scaling_steps`` QPs of a sequence."""
    names = ("fast", "cvxpy+CLARABEL", "osqp-direct", "daqp-direct")
    fac = dict(_path_factories(include_scs=False))
    sub = replace(seq, x_inits=seq.x_inits[: cfg.scaling_steps], active=None)  # N changes it
    rows = []
    for N in cfg.horizons:
        s_N = replace(sub, data=replace(sub.data, N=N))
        U_ref = _reference_inputs(s_N)
        for name in names:
            try:
                row = replay(s_N, fac[name], U_ref, cfg.repeats, cfg.replay_budget_s)
            except Exception as exc:  # noqa: BLE001
                row = {"path": name, "note": f"error: {type(exc).__name__}: {exc}"[:160]}
            rows.append({"section": "scaling", "case": seq.case, "N": N, **row})
    df = pd.DataFrame(rows)
    for name in names:
        m = (df.path == name) & df.median_ms.notna()
        if m.sum() >= 2:
            p = np.polyfit(np.log(df.loc[m, "N"]), np.log(df.loc[m, "median_ms"]), 1)[0]
            df.loc[m, "exponent"] = float(p)
    return df



__all__ = ["ACTIVE_BOX_MARGINS", "AGREE_TOL", "FAST_ONLINE", "QPSequence", "TIGHT_CLARABEL",
           "bench_scaling", "bench_solve", "closed_loop_sequences", "replay", "tube_choice"]
