"""The ``monte-carlo`` study's closed loops, R at a time through the batched engine.

``batched_rows(scenario, seeds, additive=...)`` runs, for every seed, the loop that
``monte_carlo.job`` runs one by one (``simulate``): Tube-MPC on the tube the shared policy
picks (``certs.tube_choice``), the fast exact QP, random actuator delays d_k ~ U{0 … d̄} from
the seed, x_0 + δ with δ ~ U[−s, s] (``X0_SPREAD``, stream [seed, 20]) and, for the paper-box
setting (``additive=True``), w_k ~ U(W's box) (stream [seed, 1]). The runs go through
``workbench.simulation.batched`` in chunks (one plant call, one ``FastMPC.solve_many`` per step
and chunk) and the metrics are those of ``paper.metrics.compute_metrics`` (plus the job's
``rms_attitude``, ``max_attitude``, ``du_exceed``), computed on the (R, T) arrays at once: each
row equals the per-run job's to round-off (``tests/tools/test_batched_tube.py``: 1e-9).

Not in these rows: the job's per-certificate containment columns (``model_exits[·]``: an
error-model run of its own per certificate; ``loop_exits[·]``: the deviations against all seven
certificates' sets), and the wall-clock solve times.

Containment e_k ∈ E for the mRPI zonotope E = c ⊕ G[−1, 1]^p (thousands of generators) is
decided by exact certificates before ``E.contains`` (``_membership``): inside when the
least-norm coefficients ξ* = Gᵀ(GGᵀ)⁻¹e have ‖ξ*‖_∞ ≤ 1 + tol (the test ``Zonotope.contains``
starts with; on the largest generators, the rest bounded by max_j ‖g_j‖₂ · ‖(GGᵀ)⁻¹e‖₂), or when
alternating projections between the cube and {Gξ = e} find such a ξ; outside when a support
inequality ηᵀe > (1 + tol)‖Gᵀη‖₁ holds for the projections' residual η. Only the points none of
them settles go to ``E.contains`` (its corrections, then its LP): on the study's runs about 1 in
400. The decisions are ``E.contains``'s (``tests/tools/test_batched_tube.py``).
"""

from __future__ import annotations

import math
from typing import Any, Callable, Sequence

import numpy as np
import pandas as pd
import scipy.linalg

from ..delay.channel import delay_schedule
from ..paper import paper_values
from ..paper.controllers import build_controller
from ..paper.nominal import nominal_model
from ..paper.scenario import Scenario
from ..sets import Box
from ..simulation.batched import TubeBatchResult, run_tube_batch
from ..spacecraft.plant import Plant
from ..spacecraft.state import ATT, POS
from .certs import disturbance, tube_choice
from .monte_carlo import initial_state

#: Runs per batch: large enough that a step's numpy calls are shared by many runs (3.6 ms of
#: CPU a 150-step run at 2000, 4.3 at 1000, 5.1 at 500, without containment), small enough that
#: the recorded (R, T, n) arrays stay near half a GB.
CHUNK = 2500
#: Generators of E's least-norm pre-test (the largest by 2-norm; the rest bounded together).
TOP_GENERATORS = 2048
#: Points per block of the pre-test's product with the generators (a block stays in cache).
BLOCK = 256
#: Alternating projections tried per point the least-norm test leaves open, and the clip level
#: of each (below 1, so the iterates move inwards; a witness still needs only ‖ξ‖_∞ ≤ 1 + tol).
WITNESS_STEPS, CAP = 80, 0.75


def initial_states(scenario: Scenario, seeds: Sequence[int]) -> np.ndarray:
    """``monte_carlo.initial_state`` of every seed, (len(seeds), n): the per-run job's x_0 + δ."""
    return np.array([initial_state(scenario, q) for q in seeds])


def _membership(E: Any, tol: float = 1e-9) -> Callable[[np.ndarray], np.ndarray] | None:
    """An exact membership test for rows of points in a zonotope E = c ⊕ G[−1, 1]^p, or None
    when E is no zonotope (module docstring: the least-norm coefficients on the largest
    generators, the others bounded by Cauchy–Schwarz; E.contains for the rest)."""
    Z = E.as_zonotope() if hasattr(E, "as_zonotope") else None
    G = None if Z is None else np.asarray(getattr(Z, "G", np.zeros((0, 0))), float)
    if G is None or G.ndim != 2 or G.shape[1] <= TOP_GENERATORS:
        return None
    try:
        chol = scipy.linalg.cho_factor(G @ G.T)
    except np.linalg.LinAlgError:
        return None
    c = np.asarray(Z.center, float)
    norms = np.linalg.norm(G, axis=0)
    order = np.argsort(-norms, kind="stable")
    top = np.ascontiguousarray(G[:, order[:TOP_GENERATORS]])
    tail = float(norms[order[TOP_GENERATORS]])

    m = G.shape[1]

    def witness(D: np.ndarray, eta: np.ndarray) -> np.ndarray:
        """Rows of D for which a few alternating projections find ξ with Gξ = d, ‖ξ‖_∞ ≤ 1 + tol:
        ξ ← P(clip(ξ, ±``CAP``)), P the projection onto {Gξ = d} (ξ + Gᵀ(GGᵀ)⁻¹(d − Gξ)),
        from the least-norm ξ; accepted, as ``Zonotope``'s own corrections are, when
        ‖Gξ − d‖_∞ is round-off."""
        found = np.zeros(len(D), bool)
        for i in range(0, len(D), BLOCK):
            d, X = D[i:i + BLOCK], eta[i:i + BLOCK] @ G
            scale = 1e-12 * (1.0 + np.abs(d).max(axis=1)) * np.sqrt(m)
            left = np.arange(len(d))
            for _ in range(WITNESS_STEPS):
                Xc = np.clip(X, -CAP, CAP)
                X = Xc + scipy.linalg.cho_solve(chol, (d - Xc @ G.T).T).T @ G
                ok = np.abs(X).max(axis=1) <= 1.0 + tol
                if ok.any():
                    ok[ok] = np.abs(X[ok] @ G.T - d[ok]).max(axis=1) <= scale[ok]
                found[i + left[ok]] = True
                X, d, scale, left = X[~ok], d[~ok], scale[~ok], left[~ok]
                if not len(left):
                    break
        return found

    def separated(D: np.ndarray) -> np.ndarray:
        """Rows of D proved outside E by the support inequality γ(d) ≥ ηᵀd / ‖Gᵀη‖₁ > 1 + tol,
        η the residual d − G·clip(ξ, ±1) of a few alternating projections (and its (GGᵀ)⁻¹
        image): towards the normal of E at the point nearest to d."""
        X = scipy.linalg.cho_solve(chol, D.T).T @ G
        for _ in range(WITNESS_STEPS):
            Xc = np.clip(X, -1.0, 1.0)
            X = Xc + scipy.linalg.cho_solve(chol, (D - Xc @ G.T).T).T @ G
        r = D - np.clip(X, -1.0, 1.0) @ G.T
        lo = np.zeros(len(D))
        for eta in (r, scipy.linalg.cho_solve(chol, r.T).T):
            h = np.abs(eta @ G).sum(axis=1)
            num = np.einsum("ij,ij->i", eta, D)
            lo = np.maximum(lo, np.where(h > 0, num / np.where(h > 0, h, 1.0), 0.0))
        return lo > 1.0 + tol

    def test(P: np.ndarray) -> np.ndarray:
        D = P - c
        eta = scipy.linalg.cho_solve(chol, D.T).T
        bound = tail * np.linalg.norm(eta, axis=1)
        for i in range(0, len(P), BLOCK):
            np.maximum(bound[i:i + BLOCK], np.abs(eta[i:i + BLOCK] @ top).max(axis=1),
                       out=bound[i:i + BLOCK])
        inside = bound <= 1.0 + tol
        rest = np.flatnonzero(~inside)
        if rest.size:
            inside[rest] = witness(D[rest], eta[rest])
            rest = rest[~inside[rest]]
        if rest.size:
            rest = rest[~separated(D[rest])]  # these stay False: outside
        if rest.size:
            inside[rest] = np.asarray(E.contains(P[rest], tol=tol), bool)
        return inside

    return test


def _entry_time(time: np.ndarray, norm: np.ndarray, bound: float) -> np.ndarray:
    """``paper.metrics.entry_time`` per row of ``norm`` (R, T+1)."""
    outside = ~(norm <= bound)
    n = norm.shape[1]
    last = n - 1 - np.argmax(outside[:, ::-1], axis=1)
    out = np.where(last + 1 < n, time[np.minimum(last + 1, n - 1)], np.nan)
    return np.where(outside.any(axis=1), out, time[0])


def batch_metrics(res: TubeBatchResult, scenario: Scenario) -> dict[str, np.ndarray]:
    """``compute_metrics`` of every run at once (same names and definitions), plus the job's
    ``rms_attitude``, ``max_attitude`` and ``du_exceed``; the switched certificate's premises
    (``simulate`` docstring) from the recorded arrays. No timing metrics."""
    X, U, V, C, T = res.x, res.u, res.v, res.c, res.steps
    x_ref = np.array(scenario.x_ref)
    Ex = X - x_ref
    att = Ex[..., ATT]
    out: dict[str, np.ndarray] = {}
    for i, axis in enumerate(("roll", "pitch", "yaw")):
        out[f"rms_{axis}"] = np.sqrt(np.mean(att[..., i] ** 2, axis=1))
        out[f"max_{axis}"] = np.max(np.abs(att[..., i]), axis=1)
    unorm = np.linalg.norm(U, axis=2)
    out["rms_effort"] = np.sqrt(np.mean(unorm ** 2, axis=1))
    out["peak_effort"] = np.max(unorm, axis=1)
    out["peak_force"] = np.max(np.abs(U[..., 0:3]), axis=(1, 2))
    out["peak_torque"] = np.max(np.abs(U[..., 3:6]), axis=(1, 2))
    tail = max(1, math.ceil(T / 10))
    pos_norm = np.linalg.norm(Ex[..., POS], axis=2)
    out["ss_pos_error"] = np.max(pos_norm[:, -tail:], axis=1)
    out["ss_att_error"] = np.max(np.linalg.norm(att, axis=2)[:, -tail:], axis=1)
    out["entry_time"] = _entry_time(np.arange(T + 1) * scenario.Ts, pos_norm, paper_values.TUBE_RADIUS)
    c = res.contained
    counted = np.isfinite(c)
    has_set = np.isfinite(res.qp_solved)  # every step k < T of a loop with a tube set
    certified = res.certified == 1.0
    n_counted = counted.sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        out["contained_fraction"] = np.where(n_counted > 0, np.nansum(c, axis=1) / n_counted, np.nan)
    out["certified_steps"] = certified.sum(axis=1).astype(float)
    out["uncertified_steps"] = (has_set & ~certified).sum(axis=1).astype(float)
    for v, key in ((res.qp_solved, "qp_violations"), (res.E_proved, "set_violations"),
                   (res.tube_law_ok, "tube_law_violations"), (res.w_in_W, "w_violations"),
                   (res.contained, "e_violations")):
        out[key] = (has_set & (v != 1.0)).sum(axis=1)
    out["e_violations"] = out["e_violations"].astype(float)
    skipped = np.isnan(res.certified).all(axis=1)  # containment not evaluated (a subsample)
    for key in ("certified_steps", "uncertified_steps", "e_violations"):
        out[key][skipped] = np.nan
    seen = has_set & np.isfinite(res.w_hull_ratio)
    out["max_w_hull_ratio"] = np.where(seen.any(axis=1),
                                       np.max(np.where(seen, res.w_hull_ratio, -np.inf), axis=1), np.nan)
    # the switched delay certificate's premises (the per-run loop's dv_ok … assumption_ok)
    du_max = np.array(scenario.du_max, float)
    V_prev = np.concatenate([np.zeros_like(V[:, :1]), V[:, :-1]], axis=1)
    dv_ok = np.all(np.abs(V - V_prev) <= du_max * (1 + 1e-9), axis=2).astype(float)
    delay_ok = (res.delays <= scenario.delay_max).astype(float)
    u_lo, u_hi = np.array(scenario.u_min), np.array(scenario.u_max)
    in_U = np.all(C >= u_lo - 1e-9, axis=2) & np.all(C <= u_hi + 1e-9, axis=2)
    solved = res.qp_solved == 1.0  # status in OK_STATUSES, no fallback
    law_ok = (solved & in_U).astype(float)
    m = nominal_model(scenario)
    pred = (X[:, :T] - m.x_op) @ np.asarray(m.A).T + (U - m.u_op) @ np.asarray(m.B).T + m.x_next_op
    residual = np.max(np.abs(X[:, 1:] - pred), axis=2)
    residual_ok = (residual <= 1e-9 * (1.0 + np.max(np.abs(X[:, 1:]), axis=2))).astype(float)
    ok = dv_ok * delay_ok * law_ok * residual_ok
    for v, key in ((dv_ok, "dv_violations"), (delay_ok, "delay_violations"),
                   (law_ok, "law_violations"), (residual_ok, "residual_violations"),
                   (ok, "assumption_violations")):
        out[key] = (np.isfinite(v) & (v != 1.0)).sum(axis=1)
    running = np.cumprod(ok, axis=1)
    out["delay_certified_steps"] = (running == 1.0).sum(axis=1)
    out["delay_uncertified_steps"] = (running != 1.0).sum(axis=1)
    x_lo, x_hi = np.array(scenario.x_min), np.array(scenario.x_max)
    uv = np.maximum(np.maximum(U - u_hi, u_lo - U), 0.0) / (1.0 + np.abs(u_hi))
    xv = np.maximum(np.maximum(X - x_hi, x_lo - X), 0.0) / (1.0 + np.abs(x_hi))
    out["input_violations"] = np.sum(np.any(uv > 1e-9, axis=2), axis=1)
    out["state_violations"] = np.sum(np.any(xv > 1e-9, axis=2), axis=1)
    out["max_input_violation"] = np.max(uv * (1.0 + np.abs(u_hi)), axis=(1, 2))
    out["max_state_violation"] = np.max(xv * (1.0 + np.abs(x_hi)), axis=(1, 2))
    out["failed_solves"] = (~solved).sum(axis=1)  # a failed solve is what makes a fallback
    out["fallback_steps"] = (res.fallback != 0).sum(axis=1)
    out["rms_attitude"] = np.sqrt(sum(out[f"rms_{a}"] ** 2 for a in ("roll", "pitch", "yaw")))
    out["max_attitude"] = np.maximum.reduce([out[f"max_{a}"] for a in ("roll", "pitch", "yaw")])
    dU = np.abs(np.diff(np.concatenate([np.zeros_like(U[:, :1]), U], axis=1), axis=1))
    out["du_exceed"] = np.sum(np.any(dU > du_max + 1e-12, axis=2), axis=1)
    return out


def batched_rows(scenario: Scenario, seeds: Sequence[int], *, additive: bool,
                 chunk: int = CHUNK, steps: int | None = None, containment_seeds: int | None = None,
                 stats: dict | None = None) -> pd.DataFrame:
    """One row per seed: the ``monte_carlo.job`` metrics of ``batch_metrics`` for the run of
    ``scenario.replace(seed=seed)`` (module docstring), the runs batched ``chunk`` at a time.

    ``containment_seeds``: e_k ∈ E is evaluated for seeds below it only (None: every seed),
    as the study's ``EXPENSIVE_SEEDS``; the other rows have NaN ``contained_fraction``,
    ``certified_steps``, ``uncertified_steps`` and ``e_violations`` (``containment_evaluated``
    says which). ``stats``, if given, gets the solve paths' counts (``TubeBatchResult.paths``).
    """
    if scenario.delay_channel != "actuator":
        raise ValueError("batched_rows: the batched loop models the actuator channel only")
    choice = tube_choice(scenario)
    tube = choice.design
    if tube is None:
        raise ValueError(f"batched_rows: no tube qualifies ({choice.reason}); the batched loop "
                         "runs on a tube")
    t = tube.tightened
    bounds = {"x_min": np.array(t.x_min), "x_max": np.array(t.x_max),
              "u_min": np.array(t.u_min), "u_max": np.array(t.u_max)}
    ctrl = build_controller(scenario, kind="tube", variant="rigid", solver="fast", K=tube.K,
                            bounds=bounds, tube_set=tube.E)
    qp = ctrl.qp.backend
    plant = Plant.from_scenario(scenario)
    T = int(steps or scenario.sim_steps)
    W_box = Box.symmetric(np.asarray(disturbance(scenario).set.extents(), float)) if additive else None
    membership = _membership(tube.E)
    seeds = [int(s) for s in seeds]
    frames, paths = [], {}
    for i in range(0, len(seeds), int(chunk)):
        part = seeds[i:i + int(chunk)]
        X0 = initial_states(scenario, part)
        D = np.array([delay_schedule("random", T, d_max=scenario.delay_max,
                                     d_const=scenario.delay_constant, seed=s) for s in part])
        Wd = None if W_box is None else np.array(
            [W_box.sample(T, np.random.default_rng([s, 1]), "uniform") for s in part])
        contain = (np.ones(len(part), bool) if containment_seeds is None
                   else np.array(part) < int(containment_seeds))
        res = run_tube_batch(plant, tube, qp, X0, D, Wd, Ts=scenario.Ts, membership=membership,
                             contain=contain)
        for k, v in res.paths.items():
            paths[k] = paths.get(k, 0) + v
        cols = batch_metrics(res, scenario)
        cols = {"seed": np.array(part), **cols}
        frame = pd.DataFrame(cols)
        frame["tube_certificate"] = choice.certificate
        frame["tube_note"] = choice.reason
        frame["finite"] = res.finite
        frame["containment_evaluated"] = contain
        frames.append(frame)
    if stats is not None:
        stats.update(paths)
    return pd.concat(frames, ignore_index=True) if frames else pd.DataFrame()


__all__ = ["CHUNK", "batch_metrics", "batched_rows", "initial_states"]
