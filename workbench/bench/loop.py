"""Sections ``loop`` and ``montecarlo``: the full closed loop and its parts, the batched plant
step, closed-loop runs per second on 1 and 2 local workers and on a Dask LocalCluster, and the
monte-carlo study's runs through the batched engine beside the per-run path."""

from __future__ import annotations

import os
import time
from concurrent.futures import ProcessPoolExecutor
from contextlib import contextmanager
from typing import Iterator

import numpy as np
import pandas as pd

from ..control import mpc
from ..spacecraft import plant
from ..spacecraft.plant import Plant
from ..paper.simulate import SimOptions, simulate, simulate_many
from ..sets import base as sets_base
from ..studies.certs import disturbance, tube_choice
from ..studies.common import sim_options
from ..studies.monte_carlo_batched import batched_rows, initial_states
from ..sets.zonotope import Zonotope
from ..sweep import DASK_CPU_BOUND
from .common import BenchConfig, _quiet
from .machine import children_cpu
from .solve import _tube_cases, _tube_options
from .targets import load_targets


@contextmanager
def _instrumented() -> Iterator[dict[str, float]]:
    """Accumulate wall-clock time of Plant.step, the controllers' command() and the per-step
    tube-containment check (``ConvexSet.contains``, logged by the simulator)."""

    acc = {"plant": 0.0, "controller": 0.0, "containment": 0.0}
    originals = [(plant.Plant, "step"), (mpc.NominalController, "command"),
                 (mpc.TubeController, "command"), (sets_base.ConvexSet, "contains"),
                 (Zonotope, "contains")]  # Zonotope overrides contains (LP-free bounds first)
    saved = [(cls, name, cls.__dict__[name]) for cls, name in originals]

    def wrap(fn, key):
        def timed(*a, **kw):
            t = time.perf_counter()
            try:
                return fn(*a, **kw)
            finally:
                acc[key] += time.perf_counter() - t
        return timed

    plant.Plant.step = wrap(saved[0][2], "plant")
    mpc.NominalController.command = wrap(saved[1][2], "controller")
    mpc.TubeController.command = wrap(saved[2][2], "controller")
    sets_base.ConvexSet.contains = wrap(saved[3][2], "containment")
    Zonotope.contains = wrap(saved[4][2], "containment")
    try:
        yield acc
    finally:
        for cls, name, fn in saved:
            setattr(cls, name, fn)


def bench_loop(scenario, cfg: BenchConfig) -> pd.DataFrame:
    cases = [("nominal", SimOptions(controller="nominal"), "nominal MPC")] + _tube_cases(scenario)
    tube_opts = cases[1][1]
    rows = []
    for case, base, note in cases:
        for solver in ("fast", "CLARABEL"):
            opts = base.replace(solver=solver)
            with _quiet():
                simulate(scenario, opts, steps=2)  # imports and caches (the certificate)
            totals, cpus, parts = [], [], []
            for _ in range(cfg.loop_repeats):
                with _instrumented() as acc:
                    c = time.process_time()
                    t = time.perf_counter()
                    with _quiet():
                        simulate(scenario, opts)
                    totals.append(time.perf_counter() - t)
                    cpus.append(time.process_time() - c)
                parts.append(dict(acc))
            i = int(np.argsort(totals)[len(totals) // 2])
            tot, p = totals[i], parts[i]
            rest = tot - p["plant"] - p["controller"] - p["containment"]
            rows.append({"section": "loop", "case": case, "path": solver, "n": scenario.sim_steps,
                         "median_ms": tot * 1e3, "cpu_ms": cpus[i] * 1e3, "plant_ms": p["plant"] * 1e3,
                         "controller_ms": p["controller"] * 1e3,
                         "containment_ms": p["containment"] * 1e3, "rest_ms": rest * 1e3,
                         "note": f"full {scenario.sim_steps}-step simulate(); {note}"})
    runs = 4 if cfg.quick else 8
    with _quiet():
        c = time.process_time()
        t = time.perf_counter()
        simulate_many(scenario, [tube_opts.replace(solver="fast")] * runs)
        wall = time.perf_counter() - t
        cpu = time.process_time() - c
    rows.append({"section": "loop", "case": f"tube, {runs} runs in lockstep", "path": "simulate_many",
                 "n": runs, "median_ms": wall / runs * 1e3, "cpu_ms": cpu / runs * 1e3,
                 "note": "time per run; one batched plant step per sample for all runs "
                         "(one scenario, so one seed)"})
    plant = Plant.from_scenario(scenario)
    x0, u = np.array(scenario.x0), np.ones(6)
    for M in (1, 100, 1000):
        X, U = np.tile(x0, (M, 1)), np.tile(u, (M, 1))
        reps = 20 if M < 1000 else 5
        c = time.process_time()
        t = time.perf_counter()
        for _ in range(reps):
            plant.step(X if M > 1 else x0, U if M > 1 else u, scenario.Ts)
        dt = (time.perf_counter() - t) / reps
        dc = (time.process_time() - c) / reps
        rows.append({"section": "loop", "case": f"plant step, {M} state(s) at once",
                     "path": "Plant.step", "n": reps, "median_ms": dt * 1e3, "cpu_ms": dc * 1e3,
                     "per_run_us": dt / M * 1e6,
                     "note": f"RK4, {scenario.substeps} substeps; per_run_us = time per run-step"})
    return pd.DataFrame(rows)


def _one_run(args: tuple) -> float:
    scenario, opts, seed = args

    with _quiet():
        t = time.perf_counter()
        simulate(scenario.replace(seed=seed), opts)
        return time.perf_counter() - t


def _mc_jobs(scenario, opts, runs: int, first_seed: int) -> list[tuple]:
    return [(scenario, opts, first_seed + seed) for seed in range(runs)]


def _mc_pool(scenario, opts, runs: int, workers: int) -> tuple[float, float, float]:
    """(end-to-end wall, wall of the runs alone, end-to-end CPU of this process and the
    workers) of ``runs`` tube loops on a local process pool.

    End to end: the pool's start (workers import the package and build the design and the
    certificate once each) up to the last result; the runs alone exclude that warm-up. The
    workers' CPU is counted when the pool has joined them (RUSAGE_CHILDREN).
    """
    c0, k0 = time.process_time(), children_cpu()
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=workers) as ex:
        list(ex.map(_one_run, [(scenario, opts, 0)] * workers))  # imports, design, certificate
        t1 = time.perf_counter()
        list(ex.map(_one_run, _mc_jobs(scenario, opts, runs, 1000), chunksize=max(1, runs // (8 * workers))))
        t2 = time.perf_counter()
    return t2 - t0, t2 - t1, (time.process_time() - c0) + (children_cpu() - k0)


def _mc_dask(scenario, opts, runs: int, workers: int) -> tuple[float, float, float]:
    """The same on a Dask ``LocalCluster`` (processes, one thread each); raises ImportError.
    The CPU figure counts this process and the cluster's processes once they have exited.

    The workers are configured for CPU-bound tasks (``sweep.DASK_CPU_BOUND``: no profiler,
    slow ticks): Dask's defaults cost these loops about a third of their speed.
    """
    import dask  # optional dependency (extra 'distributed')
    from dask.distributed import Client, LocalCluster  # optional dependency (extra 'distributed')

    c0, k0 = time.process_time(), children_cpu()
    t0 = time.perf_counter()
    with (dask.config.set(DASK_CPU_BOUND),
          LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                       dashboard_address=None) as cluster,
          Client(cluster) as client):
        client.run(_one_run, (scenario, opts, 0))  # on *every* worker: imports, design, certificate
        t1 = time.perf_counter()
        # batches: one task per run would put ~10k tasks through the scheduler
        jobs = _mc_jobs(scenario, opts, runs, 1000)
        size = max(1, runs // (16 * workers))
        batches = [jobs[i:i + size] for i in range(0, len(jobs), size)]
        client.gather(client.map(_run_batch, batches, pure=False))
        t2 = time.perf_counter()
    return t2 - t0, t2 - t1, (time.process_time() - c0) + (children_cpu() - k0)


def _run_batch(jobs: list[tuple]) -> float:
    return sum(_one_run(j) for j in jobs)


def _study_case(scenario):
    """The ``monte-carlo`` study's paper-box setting: its scenario, and the per-run options that
    ``monte_carlo.job`` passes to ``simulate`` (the shared tube, random delays, w ~ U(W's box))."""
    s = scenario.replace(disturbance_model="paper-box", seed=0)
    choice = tube_choice(s)
    opts = sim_options({"controller": "tube", "delay_schedule": "random", **choice.sim_options(),
                        "disturbance_box": tuple(np.asarray(disturbance(s).set.extents(), float))})
    return s, opts


def _per_run(args: tuple) -> dict:
    """One run of the study's configuration through the per-run path (``simulate``)."""
    s, opts, seed = args
    x0 = initial_states(s.replace(seed=seed), [seed])[0]
    with _quiet():
        return simulate(s.replace(seed=seed, x0=tuple(x0)), opts).metrics


def _batched_part(args: tuple) -> tuple:
    """(rows, solve paths, CPU s) of ``batched_rows`` for some seeds, in a worker."""
    s, seeds, containment_seeds = args
    c = time.process_time()
    stats: dict = {}
    with _quiet():
        rows = batched_rows(s, seeds, additive=True, containment_seeds=containment_seeds, stats=stats)
    return rows, stats, time.process_time() - c


def _batched_limit() -> float:
    t = load_targets().get("montecarlo-batched-10000")
    return float(t.limit) if t is not None else float("nan")


def bench_montecarlo_batched(scenario, cfg: BenchConfig) -> pd.DataFrame:
    """The ``monte-carlo`` study's runs (paper-box setting) through the batched engine
    (``studies.monte_carlo_batched``) beside the per-run path (``simulate``) in the same run.

    Rows: the per-run path on ``cfg.mc_runs`` seeds in this process (its rate, and the batched
    rows of the same seeds compared with it: ``max_rel_diff`` over the metrics they share); the
    batched path on 1,000 runs in one process; 10,000 runs on 2 local worker processes (tasks
    of 2,500 runs), end to end (pool start, imports, design and certificate per worker) and the
    runs alone. Every premise, containment e_k ∈ E included, is evaluated on every run and step
    (e_k ∈ E of the mRPI zonotope is most of a batched run's CPU: ``monte_carlo_batched``). With
    ``--full`` and dask importable, 100,000 runs on a Dask LocalCluster of 2 workers.
    """
    s, opts = _study_case(scenario)
    runs0 = cfg.mc_runs
    many = 500 if cfg.quick else 10_000
    one = 200 if cfg.quick else 1000
    contain = None  # e_k ∈ E on every run and step, as the per-run path does
    task = 100 if cfg.quick else 2500  # 4 tasks, 2 a worker: batches as large as CHUNK
    rows = []
    _per_run((s, opts, 0))  # imports, design, certificate
    c, t = time.process_time(), time.perf_counter()
    ref = [_per_run((s, opts, q)) for q in range(runs0)]
    wall, cpu = time.perf_counter() - t, time.process_time() - c
    rate0 = runs0 / wall
    rows.append({"section": "montecarlo", "case": f"{runs0} study runs (paper-box)", "path": "per-run simulate",
                 "n": runs0, "median_ms": wall / runs0 * 1e3, "cpu_ms": cpu / runs0 * 1e3,
                 "runs_per_s": rate0, "runs_per_s_per_core": rate0,
                 "note": "monte-carlo study's configuration, one simulate() per run, 1 process"})
    _batched_part((s, [0], None))  # the batched path's own warm-up in this process
    c, t = time.process_time(), time.perf_counter()
    got, paths, _ = _batched_part((s, list(range(one)), contain))
    wall, cpu = time.perf_counter() - t, time.process_time() - c
    shared = [k for k in ref[0] if k in got and k not in ("mean_solve_time", "max_solve_time")]
    a = got[shared].to_numpy(float)[:runs0]
    b = np.array([[r[k] for k in shared] for r in ref], float)
    diff = np.abs(a - b) / (1.0 + np.abs(b))
    same_nan = bool(np.array_equal(np.isnan(a), np.isnan(b)))
    worst = float(np.nanmax(diff)) if same_nan else float("inf")
    active = sum(v for k, v in paths.items() if k != "unconstrained")
    rows.append({"section": "montecarlo", "case": f"{one} study runs (paper-box)", "path": "batched, 1 process",
                 "n": one, "median_ms": wall / one * 1e3, "cpu_ms": cpu / one * 1e3,
                 "runs_per_s": one / wall, "runs_per_s_per_core": one / wall,
                 "speedup_vs_per_run": (one / wall) / rate0, "max_rel_diff": worst,
                 "active_fraction": active / max(1, sum(paths.values())),
                 "note": f"{len(shared)} metrics of seeds 0-{runs0 - 1} equal the per-run path's to "
                         f"{worst:.1e} (relative); {active} of {sum(paths.values())} QP solves had an "
                         f"active bound ({', '.join(f'{k} {v}' for k, v in sorted(paths.items()))}); "
                         "containment on every run"})
    seeds = list(range(many))
    tasks = [(s, seeds[i:i + task], contain) for i in range(0, many, task)]
    c0, k0 = time.process_time(), children_cpu()
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=2) as ex:
        list(ex.map(_batched_part, [(s, [0], None)] * 2))  # imports, design, certificate
        t1 = time.perf_counter()
        parts = list(ex.map(_batched_part, tasks))
        t2 = time.perf_counter()
    cpu = (time.process_time() - c0) + (children_cpu() - k0)
    rate = many / (t2 - t1)
    limit = _batched_limit()
    rows.append({"section": "montecarlo", "case": f"{many} study runs (paper-box)", "path": "batched, 2 workers",
                 "n": many, "median_ms": (t2 - t1) / many * 1e3, "cpu_ms": cpu / many * 1e3,
                 "runs_per_s": rate, "runs_per_s_per_core": rate / 2, "end_to_end_s": t2 - t0,
                 "end_to_end_cpu_s": cpu, "speedup_vs_per_run": rate / rate0,
                 "target_s": limit, "met": bool(t2 - t0 <= limit),
                 "note": f"end to end {t2 - t0:.1f} s wall (runs alone {t2 - t1:.1f} s), CPU over the "
                         f"parent and both workers {cpu:.1f} s; tasks of {task} runs; containment on "
                         f"every run; {sum(len(p[0]) for p in parts)} rows"})
    try:
        if not cfg.full:
            raise ImportError("100,000 runs are opt-in (--full)")
        import dask  # optional dependency (extra 'distributed')
        from dask.distributed import Client, LocalCluster  # optional dependency (extra 'distributed')

        big = 100_000
        tasks = [(s, list(range(i, min(big, i + task))), contain) for i in range(0, big, task)]
        c0, k0 = time.process_time(), children_cpu()
        t0 = time.perf_counter()
        with (dask.config.set(DASK_CPU_BOUND),
              LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                           dashboard_address=None) as cluster,
              Client(cluster) as client):
            client.run(_batched_part, (s, [0], None))  # every worker: imports, design, certificate
            t1 = time.perf_counter()
            client.gather(client.map(_batched_part, tasks, pure=False))
            t2 = time.perf_counter()
        cpu = (time.process_time() - c0) + (children_cpu() - k0)
        rate = big / (t2 - t1)
        rows.append({"section": "montecarlo", "case": f"{big} study runs (paper-box)",
                     "path": "batched, dask LocalCluster, 2 workers", "n": big,
                     "median_ms": (t2 - t1) / big * 1e3, "cpu_ms": cpu / big * 1e3, "runs_per_s": rate,
                     "runs_per_s_per_core": rate / 2, "end_to_end_s": t2 - t0, "end_to_end_cpu_s": cpu,
                     "note": f"tasks of {task} runs; containment on every run"})
    except ImportError as exc:
        rows.append({"section": "montecarlo", "case": "100000 study runs (paper-box)",
                     "path": "batched, dask LocalCluster, 2 workers", "note": f"skipped: {exc}"})
    return pd.DataFrame(rows)


def bench_montecarlo(scenario, cfg: BenchConfig) -> pd.DataFrame:
    """Closed-loop runs per second (random delays, fast path): 1 worker, 2 local workers, Dask.

    Each run is a new seed, as in a Monte Carlo study (the design cache ignores the seed, the
    certificate comes from the on-disk cache, and the tube containment is settled by LP-free
    gauge bounds wherever they decide it). The 2-worker pool runs ``cfg.mc_runs_2`` loops
    (1000 unless ``--quick``) end to end; the parallel efficiency is rate(2) / (2 · rate(1)),
    both on the runs alone.
    """
    opts = _tube_options(scenario)[0]
    rows = []
    cores = os.cpu_count()
    note = f"process pool on {cores} cores; fast path; random delay; a new seed per run"
    rates: dict[str, float] = {}
    for workers, runs in ((1, cfg.mc_runs), (2, cfg.mc_runs_2)):
        total, wall, cpu = _mc_pool(scenario, opts, runs, workers)
        rate = runs / wall
        rates[str(workers)] = rate
        rows.append({"section": "montecarlo", "case": f"{runs} tube runs", "path": f"{workers} worker(s)",
                     "n": runs, "median_ms": wall / runs * 1e3, "runs_per_s": rate,
                     "runs_per_s_per_core": rate / workers, "end_to_end_s": total,
                     "end_to_end_cpu_s": cpu, "cpu_ms": cpu / runs * 1e3,
                     "projected_1000_s": 1000 / rate + (total - wall),
                     "measured_1000": runs >= 1000, "note": note})
    rows[-1]["parallel_efficiency"] = rates["2"] / (2 * rates["1"])
    runs = cfg.dask_runs
    try:
        total, wall, cpu = _mc_dask(scenario, opts, runs, 2)
        rate = runs / wall
        rows.append({"section": "montecarlo", "case": f"{runs} tube runs", "path": "dask LocalCluster, 2 workers",
                     "n": runs, "median_ms": wall / runs * 1e3, "runs_per_s": rate,
                     "runs_per_s_per_core": rate / 2, "end_to_end_s": total,
                     "end_to_end_cpu_s": cpu, "cpu_ms": cpu / runs * 1e3,
                     "parallel_efficiency": rate / (2 * rates["1"]),
                     "note": ("10,000 runs (--full)" if runs >= 10000 else
                              f"{runs} runs; the 10,000-run case is opt-in (--full)")
                             + "; batches of runs per task; efficiency against the 1-worker rate"})
    except ImportError as exc:
        rows.append({"section": "montecarlo", "case": f"{runs} tube runs", "path": "dask LocalCluster, 2 workers",
                     "note": f"skipped: {exc} (pip install -e '.[distributed]')"})
    return pd.concat([pd.DataFrame(rows), bench_montecarlo_batched(scenario, cfg)], ignore_index=True)


__all__ = ["bench_loop", "bench_montecarlo", "bench_montecarlo_batched"]
