"""``workbench reproduce``: the paper end to end, each number beside the paper's.

Runs, in order: the Sec. III-B/VII diagnostics (Table II), the certificates (Table I), the three
benchmark cases of Sec. VIII-C (Table III and the effort table), the tube-vs-nominal ablation
(PAPER_NOTES 6), fixed vs re-linearised prediction, and writes Figures 1a, 1b, 2, 3 as PNG and
PDF into ``out_dir`` together with every table as CSV. A part whose module is missing, or which
fails, prints a clear row saying so; the others still run, and the exit code is then 1.

How the cases run: every closed loop that the fast path supports (``SimOptions(solver='fast')``,
``workbench.fastmpc``: the fixed-model rigid QP) uses it, and a sample of each run's steps is
solved again by cvxpy + Clarabel (``workbench.crosscheck``; the largest deviation is in the
"Run" table, and one above ``crosscheck.TOLERANCE`` fails the run). The re-linearised
prediction rows need cvxpy (their model changes each step); they and the cross-check run in a
pool of ``WORKERS`` processes beside the rest (``WORKBENCH_REPRODUCE_WORKERS=0``: in turn). Certificates come from the on-disk cache
(``workbench.certificates.cache``) when it holds them.
"""

from __future__ import annotations

import json
import multiprocessing
import os
import sys
import time
import traceback
from pathlib import Path
from typing import Any, Callable

import pandas as pd

from .report import render
from .scenario import Scenario

#: Certificates tried for the Tube-MPC case, in order, for the scenario's disturbance model and
#: then for the delay-induced one: the outer ε-approximation of the minimal RPI set first (the
#: least conservative proved tube, so the least tightening), then the LMI ellipsoids.
TUBE_CERTIFICATES = ("mrpi-eps", "lmi-logdet", "lmi-trace")
FALLBACK_DISTURBANCE = "delay-induced"
#: Closed loops on the fast path (each cross-checked against cvxpy on CROSSCHECK_STEPS steps).
SOLVER = "fast"
CROSSCHECK_STEPS = 4
#: Worker processes for the parts that can run beside the main sequence (0: none).
WORKERS = 2


def _pool(workers: int):
    """A process pool (fork: the workers inherit the imported modules), or None."""
    if workers <= 0:
        return None
    from concurrent.futures import ProcessPoolExecutor

    try:
        ctx = multiprocessing.get_context("fork")
    except ValueError:  # no fork on this platform
        ctx = None
    return ProcessPoolExecutor(max_workers=workers, mp_context=ctx)


def _relinearization_rows(scenario: Scenario, variant: tuple) -> pd.DataFrame:
    from .cases import relinearization_table

    return relinearization_table(scenario, variants=(variant,))


def _relinearization_variants() -> tuple:
    """``cases.RELINEARIZATION_VARIANTS`` with the fixed-model row on the fast path."""
    from .cases import RELINEARIZATION_VARIANTS

    return tuple((label, kw if kw.get("relinearize_every") else {**kw, "solver": SOLVER})
                 for label, kw in RELINEARIZATION_VARIANTS)


def _on_fast_path(options):
    """The options with the fast solver wherever it supports them (fixed model, rigid tube)."""
    if options.relinearize_every or options.tube_variant != "rigid" or options.terminal_set:
        return options
    return options.replace(solver=SOLVER)


def _unavailable(what: str, exc: BaseException) -> pd.DataFrame:
    kind = "not available yet" if isinstance(exc, ImportError) else "failed"
    return pd.DataFrame([{"part": what, "status": kind,
                          "detail": f"{type(exc).__name__}: {str(exc).splitlines()[0][:160]}"}])


def select_tube_certificate(scenario: Scenario) -> tuple[dict[str, Any] | None, Any, pd.DataFrame]:
    """First proved certificate whose tightening X ⊖ E, U ⊖ KE is non-empty.

    Returns (SimOptions fields for it or None, its set E or None, a table of every candidate
    with the reason it was taken or rejected).
    """
    from .simulate import SimOptions, tube_certificate, tube_setup

    models = list(dict.fromkeys([scenario.disturbance_model, FALLBACK_DISTURBANCE]))
    rows, chosen, E = [], None, None
    for model in models:
        too_big = _minimal_rpi_does_not_fit(scenario, model)
        if too_big:
            rows.append({"disturbance model": model, "certificate": "every RPI set",
                         "verdict": None, "outcome": f"rejected: {too_big}"})
            continue
        for name in TUBE_CERTIFICATES:
            row = {"disturbance model": model, "certificate": name}
            if chosen is not None:
                rows.append({**row, "verdict": None, "outcome": "not needed"})
                continue
            try:
                cert = tube_certificate(scenario, name, model)
                row["verdict"] = cert.verdict
                if cert.set is None or not cert.verified:
                    row["outcome"] = f"rejected: {'no set' if cert.set is None else 'not proved'}"
                else:
                    opts = {"certificate": name, "certificate_disturbance": model}
                    tube_setup(scenario, SimOptions(controller="tube", **opts))
                    chosen, E = opts, cert.set
                    row["outcome"] = "used for the Tube-MPC case"
            except ValueError as exc:
                row["outcome"] = f"rejected: {exc}"
            rows.append(row)
        if chosen is not None:
            break
    return chosen, E, pd.DataFrame(rows)


def _minimal_rpi_does_not_fit(scenario: Scenario, model: str, terms: int = 100) -> str:
    """Reason why *no* RPI set for W can be tightened into the boxes, or '' if that may work.

    Every closed RPI set contains F_s = W ⊕ A_cl W ⊕ … ⊕ A_cl^{s−1} W for every s (e_0 = 0
    reaches each point of F_s), so the tightening by F_s is a lower bound for all of them:
    if it empties a constraint, no certificate can fit and the LMIs need not be solved.
    """
    from .certificates import truncated_sum
    from .disturbances import disturbance_set
    from .simulate import tightened_bounds
    from .synthesis import design

    d = design(scenario)
    F = truncated_sum(d.A_cl, disturbance_set(model, scenario, d).set, terms)
    try:
        tightened_bounds(scenario, F, d.K)
    except ValueError as exc:
        return (f"even the minimal RPI set (its {terms}-term inner truncation) does not fit: "
                f"{exc}")
    return ""


def reproduce(scenario: Scenario, out_dir: Path | str = Path("paper_figures"), fmt: str = "table",
              *, ablate: bool = True, stream=None, progress: bool = True) -> int:
    """Run everything (module docstring); print tables in ``fmt``; return the exit code."""
    from tqdm import tqdm

    stream = stream or sys.stdout
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    tables: dict[str, pd.DataFrame] = {}
    failures: list[str] = []
    t_start = time.perf_counter()
    n_parts = 8 if ablate else 6
    bar = tqdm(total=n_parts, desc="reproduce", file=sys.stderr, disable=not progress,
               bar_format="{l_bar}{bar}| {n_fmt}/{total_fmt} [{elapsed}] {postfix}")

    def part(name: str, fn: Callable[[], Any]) -> Any:
        bar.set_postfix_str(name)
        try:
            return fn()
        except Exception as exc:  # noqa: BLE001 - one failing part must not hide the others
            failures.append(name)
            tables[f"{name} (unavailable)"] = _unavailable(name, exc)
            if not isinstance(exc, ImportError):
                traceback.print_exc(file=sys.stderr)
            return None
        finally:
            bar.update(1)

    def diagnostics():
        from .diagnostics import diagnostics_table

        tables["Table II and Sec. III-B/VII diagnostics"] = diagnostics_table(scenario)

    def table1():
        from .certificates.report import table1 as t1

        tables["Table I: disturbance bounds and RPI extents"] = t1(scenario)

    workers = int(os.environ.get("WORKBENCH_REPRODUCE_WORKERS", WORKERS))
    if workers > 0:  # import before the pool forks, so that its workers inherit the modules
        import importlib

        for mod in ("cvxpy", f"{__package__}.cases", f"{__package__}.crosscheck", f"{__package__}.fastmpc"):
            try:
                importlib.import_module(mod)
            except ImportError:
                pass
    pool = _pool(workers)
    relin_futures = []
    if pool is not None and ablate:  # independent of everything else: start first, collect last
        relin_futures = [pool.submit(_relinearization_rows, scenario, v)
                         for v in _relinearization_variants()]

    part("diagnostics", diagnostics)
    part("certificates", table1)
    chosen, E, candidates = part("tube certificate", lambda: select_tube_certificate(scenario)) \
        or (None, None, pd.DataFrame())
    if len(candidates):
        tables["Tube-MPC certificate: candidates"] = candidates

    from .cases import (ablation, paper_cases, relinearization_table, run_cases, summary_table,
                        table3, text_claims)
    from .simulate import SimOptions

    from dataclasses import replace as _replace

    tube_opts = SimOptions(controller="tube", **(chosen or {}))
    cases = tuple(_replace(c, options=_on_fast_path(c.options)) for c in paper_cases(scenario, tube_opts))
    results = part("benchmark cases", lambda: run_cases(scenario, cases))
    checked: list = list(results.values()) if results else []
    if results:
        failed = {k: r.metrics["failed_solves"] for k, r in results.items() if r.metrics["failed_solves"]}
        if failed:  # those steps ran the fallback law: uncertified, and the run is not a reproduction
            failures.append("closed loop with failed solves (" +
                            ", ".join(f"{k}: {v} steps" for k, v in failed.items()) + ")")
    if results:
        tables["Table III: attitude tracking and control effort"] = table3(results)
        tables["Sec. VIII claims beside the data"] = text_claims(results)
        tables["All metrics per case"] = summary_table(results, {c.key: c.label for c in cases})
    if ablate:
        def _ablation():
            try:
                import workbench.fastmpc  # noqa: F401  (exact pre-factored path, tested vs Clarabel)
                solver = "fast"
            except ImportError:
                solver = None
            runs: dict = {}
            tables["Ablation: what makes Tube-MPC differ from nominal MPC (same delays)"] = \
                ablation(scenario, solver=solver, certified=chosen, runs_out=runs)
            checked.extend(runs.values())

        part("ablation", _ablation)

        def _relinearization():
            if relin_futures:
                df = pd.concat([f.result() for f in relin_futures], ignore_index=True)
            else:
                df = relinearization_table(scenario, variants=_relinearization_variants())
            tables["Fixed vs re-linearised prediction (Tube-MPC, random delay)"] = df
    crosscheck_result: dict = {}
    from .crosscheck import crosscheck

    check_future = pool.submit(crosscheck, scenario, checked, CROSSCHECK_STEPS) if pool else None

    def _crosscheck():
        from .crosscheck import TOLERANCE

        crosscheck_result.update(check_future.result() if check_future else
                                 crosscheck(scenario, checked, CROSSCHECK_STEPS))
        if crosscheck_result["max_rel_dev"] > TOLERANCE or crosscheck_result["failed_reference"]:
            raise RuntimeError("the fast path disagrees with cvxpy + Clarabel: "
                               f"max relative deviation {crosscheck_result['max_rel_dev']:.2e} "
                               f"> {TOLERANCE:g} ({crosscheck_result['worst']})")

    written: list[Path] = []
    if results:
        from .figures import write_paper_figures

        written = part("figures", lambda: write_paper_figures(results, out_dir, E)) or []
    else:
        part("figures", lambda: (_ for _ in ()).throw(RuntimeError("no case results")))
    part("fast path vs cvxpy", _crosscheck)
    if ablate:
        part("re-linearisation", _relinearization)
    if pool is not None:
        pool.shutdown(wait=True, cancel_futures=True)
    bar.close()
    elapsed = time.perf_counter() - t_start
    tube_line = (f"Tube-MPC tightened by {chosen['certificate']!r} for W = "
                 f"{chosen['certificate_disturbance']!r} (proved RPI)" if chosen else
                 "Tube-MPC untightened: no proved certificate with a non-empty tightening")
    tables["Run"] = pd.DataFrame([
        {"item": "tube set", "value": tube_line},
        {"item": "figures", "value": ", ".join(p.name for p in written) or "none"},
        {"item": "out_dir", "value": str(out_dir)},
        {"item": "closed loops", "value": f"solver {SOLVER!r} wherever it applies (fixed-model "
                                          "rigid QP, the fixed-model re-linearisation row "
                                          "included); cvxpy + Clarabel for the re-linearised rows"},
        {"item": "fast path vs cvxpy", "value": _crosscheck_line(crosscheck_result)},
        {"item": "elapsed (s)", "value": f"{elapsed:.1f}"},
        {"item": "failed parts", "value": ", ".join(failures) or "none"},
    ])
    for title, df in tables.items():
        slug = "".join(ch if ch.isalnum() else "_" for ch in title.lower()).strip("_")[:60]
        df.to_csv(out_dir / f"{slug}.csv", index=False)
    _print(tables, fmt, stream)
    return 1 if failures else 0


def _crosscheck_line(result: dict) -> str:
    from .crosscheck import summary

    return summary(result) if result else "not run"


def _print(tables: dict[str, pd.DataFrame], fmt: str, stream) -> None:
    if fmt == "json":
        doc = {title: json.loads(render(df, "json")) for title, df in tables.items()}
        print(json.dumps(doc, indent=2), file=stream)
        return
    for title, df in tables.items():
        print(f"\n# {title}", file=stream)
        print(render(df, fmt), file=stream)


__all__ = ["FALLBACK_DISTURBANCE", "TUBE_CERTIFICATES", "reproduce", "select_tube_certificate"]
