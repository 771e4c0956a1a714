"""Benchmark suite (``workbench bench``): solve times, horizon scaling, certificates, loops,
commands in fresh processes; every time on two clocks, every row against a baseline.

One module per section, this module the runner:

* ``solve`` (``solve.py``) — the QPs a closed loop of the paper's scenario visits (nominal and
  Tube-MPC, with the tightened bounds the tube uses) are recorded once, then replayed in order
  on every solver path, so every path solves the identical sequence of QPs with its own warm
  start. Each path's first input is compared with a tight-tolerance cvxpy + Clarabel solve of
  the same QP: rel_err = ‖u − u_ref‖∞ / max(‖u_ref‖∞, 1e-6·‖u_max‖∞), agreement ≤ 1e-5.
  ``--quick`` replays the same 150 steps once (the full run: 3 times, per-step minimum).
* ``scaling`` (``solve.py``) — the same replay for N ∈ {15, 30, 45, 90, 180} with the N = 45
  weights; the exponent p of median ∝ N^p is a least-squares fit in log–log.
* ``certificates`` (``certs.py``) — each certificate of ``workbench.certificates``.
* ``loop``, ``montecarlo`` (``loop.py``) — the full closed loop and its parts; closed-loop runs
  per second on 1 and 2 local workers (1000 runs end to end) and on a Dask LocalCluster.
* ``commands``, ``reproduce``, ``hooks``, ``tests`` (``fresh.py``) — fresh processes: the import
  cost of each command, ``diagnose``, ``certificates`` and ``reproduce`` with an empty cache, the
  benchmarks kept beside their code, the test tiers (``--full``).
* ``targets`` (``targets.py``) — the limits of ``workbench/bench/targets.toml`` (data shipped with the package) against the values.

Clocks (``machine.py``): ``median_ms`` is wall time (``perf_counter``), ``cpu_ms`` the same
figure in CPU time (user + system: ``process_time`` in process, ``RUSAGE_CHILDREN`` over a
fresh process and its descendants), ``x_baseline`` = ``cpu_ms`` / the CPU time of a fixed
reference workload measured at the start and the end of the same run. The ``machine`` rows
and the header of bench.md state the CPU model, the BLAS kernel and the load average.

Results: ``<out>/bench.csv`` (rewritten after every section) and ``<out>/bench.md`` with the
targets, met or missed by how much and why; ``--format json`` prints the rows on standard
output. ``<out>`` defaults to ``results/bench``; the committed ``benchmarks/results`` is
written only with ``update_committed`` (``--update-committed``).
"""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path
from typing import Callable

import numpy as np
import pandas as pd
from tqdm import tqdm

from ..control.solvers import (DirectClarabel, DirectDAQP, DirectOSQP, DirectPIQP, DirectProxQP,
                               WorkbenchPath)
from ..outputs import OutputError, atomic_write_text
from ..paper.scenario import Scenario
from ..report import FORMATS, render
from .certs import bench_certificates
from .common import BenchConfig, clocks
from .fresh import HOOK_STUDIES, HOOKS, bench_commands, bench_hooks, bench_reproduce, bench_tests
from .loop import bench_loop, bench_montecarlo
from .machine import IN_CHECKOUT, ROOT, baseline, load_average, machine_info
from .solve import QPSequence, bench_scaling, bench_solve, closed_loop_sequences, replay, tube_choice
from .targets import TARGETS_FILE, load_targets, targets


def to_markdown(df: pd.DataFrame) -> str:
    """A GitHub-flavoured markdown table (no tabulate dependency)."""
    def cell(v):
        if isinstance(v, (float, np.floating)):
            return "" if math.isnan(v) else f"{v:.4g}"
        return str(v).replace("|", "\\|")
    cols = [c for c in df.columns if df[c].notna().any()]
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    lines += ["| " + " | ".join(cell(r[c]) for c in cols) + " |" for _, r in df.iterrows()]
    return "\n".join(lines)


SECTION_TITLES = {"targets": "Performance targets", "machine": "Machine and baseline",
                  "solve": "Per-step solve time over a closed loop",
                  "scaling": "Horizon scaling", "certificates": "Certificates",
                  "loop": "Closed loop and its parts", "montecarlo": "Monte Carlo throughput",
                  "commands": "Commands in a fresh process",
                  "reproduce": "workbench reproduce in a fresh process",
                  "hooks": "Benchmarks kept beside their code", "tests": "Test suite"}

#: The committed results (``benchmarks/results``): written only with ``update_committed``.
COMMITTED = ROOT / "benchmarks" / "results"
#: Where ``workbench bench`` writes by default (not committed; ``/results/`` is git-ignored).
DEFAULT_OUT = Path("results") / "bench"
def resolve_out(out_dir: Path | str | None, update_committed: bool) -> Path:
    """The output directory: ``out_dir``, else DEFAULT_OUT; the committed results only on request.

    Raises ValueError if ``out_dir`` is the committed directory without ``update_committed``
    (a benchmark run never silently replaces the committed tables).
    """
    if update_committed:
        if not IN_CHECKOUT:
            raise ValueError(f"--update-committed: the committed benchmark is benchmarks/results/ of a "
                             f"checkout, and this workbench runs from an installed package ({ROOT}); "
                             "run it from a clone, or pass --out DIR")
        if out_dir is not None and Path(out_dir).resolve() != COMMITTED:
            raise ValueError(f"--update-committed writes {COMMITTED}; do not combine it with --out {out_dir}")
        return COMMITTED
    out = Path(out_dir) if out_dir is not None else DEFAULT_OUT
    if out.resolve() == COMMITTED:
        raise ValueError(f"--out {out}: that is the committed benchmark directory; pass "
                         "--update-committed to refresh it on purpose")
    return out


def _write_atomic(path: Path, text: str, kept: str = "") -> None:
    """``text`` to ``path`` atomically (``outputs.atomic_write``: a unique temporary name, removed
    on failure). A failed write (disk full) is an ``OutputError`` naming the path, the reason and
    ``kept`` (what the run has kept)."""
    try:
        atomic_write_text(path, text)
    except OSError as exc:
        raise OutputError(f"cannot write {path} ({exc.strerror or exc}); {kept or 'nothing kept'}; "
                          f"no temporary file left", exc.errno) from None


def _load(values) -> str:
    return ", ".join(f"{v:.2f}" for v in values)


def machine_rows(info: dict[str, str], load_start, load_end, base_start: dict, base_end: dict | None,
                 elapsed_s: float) -> pd.DataFrame:
    """Section ``machine``: where and under what load the run happened, and the baseline."""
    rows = [{"section": "machine", "case": k, "path": "-", "note": v} for k, v in info.items()]
    for label, load in (("load average at start", load_start), ("load average at end", load_end)):
        rows.append({"section": "machine", "case": label, "path": "1, 5, 15 min",
                     "value": float(load[0]), "note": _load(load)})
    for label, b in (("baseline at start", base_start), ("baseline at end", base_end)):
        if b:
            rows.append({"section": "machine", "case": label, "path": "reference workload",
                         "cpu_ms": b["total_ms"], "value": b["total_ms"],
                         "note": f"numpy calls on small arrays {b['small_ops_ms']:.1f} ms + dense "
                                 f"300 x 300 products {b['blas_ms']:.1f} ms (CPU, median of 5)"})
    rows.append({"section": "machine", "case": "total", "path": "wall", "value": elapsed_s,
                 "note": f"{elapsed_s:.0f} s"})
    return pd.DataFrame(rows)


def _header(quick: bool, full: bool, scenario, elapsed: float, info: dict, load_start, load_end,
            base_ms: float) -> list[str]:
    flags = (" --quick" if quick else "") + (" --full" if full else "")
    return [f"# workbench bench{flags}", "",
            f"CPU {info['cpu model']} ({info['cores']} cores); BLAS {info['blas']}; "
            f"OPENBLAS_NUM_THREADS={info['OPENBLAS_NUM_THREADS']}; Python {info['python']}, numpy "
            f"{info['numpy']}.",
            f"Load average (1, 5, 15 min) at the start {_load(load_start)}, at the end "
            f"{_load(load_end)} (a shared machine: wall times and maxima are the most sensitive "
            f"to other processes); total {elapsed:.0f} s; scenario N = {scenario.N}, "
            f"{scenario.sim_steps} steps.",
            f"Baseline (reference workload, CPU): {base_ms:.1f} ms; `x_baseline` = `cpu_ms` / "
            "baseline. Compare machines by `x_baseline` and by the ratios of one run, never by "
            "absolute times (benchmarks/README.md).", ""]


def run_benchmarks(quick: bool, out_dir: Path | str | None, fmt: str, *, full: bool = False,
                   update_committed: bool = False, progress: bool = True,
                   sections: tuple[str, ...] | None = None, scenario: Scenario | None = None) -> int:
    """Run every section, write ``bench.csv`` and ``bench.md`` to the output directory, print ``fmt``.

    ``out_dir`` None means ``results/bench``; the committed ``benchmarks/results`` only with
    ``update_committed``. ``bench.csv`` is rewritten after every section (a failure later keeps
    what was measured; ``bench.md``, the targets and the machine rows follow at the end).
    Progress on stderr. ``sections`` restricts the run (names of SECTION_TITLES, for partial
    reruns); ``scenario`` (default: the paper's) is the one every section measures, as
    ``--scenario``/``--set`` give it. Each section is looked up in this module when it runs,
    so a caller can replace one (``bench.bench_loop = ...``).
    """
    if fmt not in FORMATS:
        raise ValueError(f"run_benchmarks: fmt must be one of {list(FORMATS)}, got {fmt!r}")
    out_dir = resolve_out(out_dir, update_committed)
    load_targets()  # a bad targets file fails before anything runs
    cfg = BenchConfig(quick=bool(quick), full=bool(full))
    scenario = Scenario() if scenario is None else scenario
    t_start = time.perf_counter()
    load_start, info, base_start = load_average(), machine_info(), baseline()
    print(f"# bench: CPU {info['cpu model']} ({info['cores']} cores), BLAS {info['blas']}, load "
          f"average {_load(load_start)}, baseline {base_start['total_ms']:.1f} ms CPU",
          file=sys.stderr)
    out_dir.mkdir(parents=True, exist_ok=True)
    seqs: list[QPSequence] = []
    module = sys.modules[__name__]

    def section(name: str) -> Callable[..., pd.DataFrame]:
        return getattr(module, name)

    def solve():
        df, got = section("bench_solve")(scenario, cfg)
        seqs.extend(got)
        return df

    plan: list[tuple[str, Callable[[], pd.DataFrame]]] = [
        ("solve", solve),
        ("scaling", lambda: section("bench_scaling")(seqs[1], cfg) if len(seqs) > 1 else pd.DataFrame()),
        ("certificates", lambda: section("bench_certificates")(scenario, cfg)),
        ("loop", lambda: section("bench_loop")(scenario, cfg)),
        ("montecarlo", lambda: section("bench_montecarlo")(scenario, cfg)),
        ("commands", lambda: section("bench_commands")(scenario, cfg)),
        ("reproduce", lambda: section("bench_reproduce")(scenario, cfg)),
        ("hooks", lambda: section("bench_hooks")(scenario, cfg)),
        ("tests", lambda: section("bench_tests")(scenario, cfg)),
    ]
    if sections:
        unknown = set(sections) - {name for name, _ in plan}
        if unknown:
            raise ValueError(f"run_benchmarks: unknown sections {sorted(unknown)}")
        plan = [(n, f) for n, f in plan if n in sections or (n == "solve" and "scaling" in sections)]
    parts: list[pd.DataFrame] = []
    failed: list[str] = []  # "section: Type: first line" of each section that raised
    saved: list[str] = []  # sections bench.csv holds on disk
    bar = tqdm(total=len(plan), desc="bench", file=sys.stderr, disable=not progress,
               bar_format="{l_bar}{bar}| {n_fmt}/{total_fmt} [{elapsed}] {postfix}")

    def kept() -> str:
        return (f"kept: {out_dir / 'bench.csv'} with the sections {', '.join(saved)}" if saved
                else f"nothing of this run kept in {out_dir}")

    for name, fn in plan:
        bar.set_postfix_str(name)
        try:
            part = fn()
        except Exception as exc:  # noqa: BLE001 - a failing section is a row; the rest still runs
            first = (str(exc).strip().splitlines() or [""])[0]
            failed.append(f"{name}: {type(exc).__name__}: {first}"[:200])
            part = pd.DataFrame([{"section": name, "case": "-", "path": "-",
                                  "note": f"error: {type(exc).__name__}: {exc}"[:200]}])
        parts.append(part)
        bar.update(1)
        _write_atomic(out_dir / "bench.csv", pd.concat(parts, ignore_index=True).to_csv(index=False),
                      kept())
        saved.append(name)
    bar.close()
    base_end, load_end = baseline(), load_average()
    base_ms = 0.5 * (base_start["total_ms"] + base_end["total_ms"])
    elapsed = time.perf_counter() - t_start
    df = pd.concat(parts, ignore_index=True)
    if "cpu_ms" in df:  # the run's own yardstick: comparable across machines and loads
        df["x_baseline"] = df["cpu_ms"] / base_ms
    df = pd.concat([targets(df), machine_rows(info, load_start, load_end, base_start, base_end, elapsed),
                    df], ignore_index=True)
    _write_atomic(out_dir / "bench.csv", df.to_csv(index=False), kept() + " (without the targets)")
    md = _header(quick, full, scenario, elapsed, info, load_start, load_end, base_ms)
    for sec, title in SECTION_TITLES.items():
        part = df[df.section == sec].drop(columns="section")
        if len(part):
            md += [f"## {title}", "", to_markdown(part.reset_index(drop=True)), ""]
    _write_atomic(out_dir / "bench.md", "\n".join(md),
                  f"kept: {out_dir / 'bench.csv'} with every section and the targets")
    if fmt == "table":
        for sec, title in SECTION_TITLES.items():
            part = df[df.section == sec].drop(columns="section")
            part = part[[c for c in part.columns if part[c].notna().any()]]
            if len(part):
                print(f"== {title}\n{render(part, 'table')}\n")
    else:
        print(render(df, fmt))
    print(f"# bench: load average at the end {_load(load_end)}, baseline "
          f"{base_end['total_ms']:.1f} ms CPU (at the start {base_start['total_ms']:.1f} ms)",
          file=sys.stderr)
    for line in failed:  # each failing section named; the others' results are kept above
        print(f"# bench: section {line}", file=sys.stderr)
    if failed:
        print(f"# bench: {len(failed)} of {len(plan)} sections failed "
              f"({', '.join(f.split(':')[0] for f in failed)}); the other sections' results are "
              f"in {out_dir}", file=sys.stderr)
        return 1
    return 0


__all__ = ["COMMITTED", "DEFAULT_OUT", "HOOKS", "HOOK_STUDIES", "SECTION_TITLES", "TARGETS_FILE",
           "BenchConfig", "DirectClarabel", "DirectDAQP", "DirectOSQP", "DirectPIQP", "DirectProxQP",
           "QPSequence", "WorkbenchPath", "baseline", "bench_certificates", "bench_commands",
           "bench_hooks", "bench_loop", "bench_montecarlo", "bench_reproduce", "bench_scaling",
           "bench_solve", "bench_tests", "clocks", "closed_loop_sequences", "load_targets",
           "machine_info", "machine_rows", "replay", "resolve_out", "run_benchmarks", "targets",
           "to_markdown", "tube_choice"]
