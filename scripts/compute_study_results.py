"""Run every study at full size once and store its results as small tidy tables.

Usage::

    python scripts/compute_study_results.py                    # all six studies
    python scripts/compute_study_results.py --only monte-carlo # one of them
    python scripts/compute_study_results.py --workers 2        # local worker processes
    python scripts/compute_study_results.py --export-only      # re-export finished sweeps only

Each study runs through the sweep runner into ``--work`` (default ``results/``, the directory
``workbench study`` writes; restartable: a killed run resumes), exactly as
``workbench study NAME --out WORK`` would, and is then exported to ``--out`` (default
``studies/results/``) by ``workbench.studies.results.export``: ``<study>.parquet`` (one row per
run), ``<study>.summary.parquet`` and the study's further tables. Those files hold no
timestamps, paths or wall-clock values, so a rerun on the same machine writes them
byte-identically; the CPU and wall time of each study are printed and written to
``<work>/compute_times.json`` (not beside the stored tables). ``studies/README.md`` records the
times of the committed run.

Exit code 1 when a study's own check failed (e.g. a proved set was left) or a row errored.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from workbench.studies import MODULES, execute, get_study  # noqa: E402
from workbench.studies.base import sweep_name  # noqa: E402
from workbench.studies.results import RESULTS_DIR, export  # noqa: E402
from workbench.sweep import load_table  # noqa: E402


def _cpu() -> float:
    """User + system CPU seconds of this process and of its finished children (worker pools)."""
    own, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--only", nargs="+", choices=list(MODULES), metavar="STUDY",
                    help=f"studies to run (default: all of {', '.join(MODULES)})")
    ap.add_argument("--work", default=str(ROOT / "results"),
                    help="sweep directory (parts, tables, figures; default: results/)")
    ap.add_argument("--out", default=str(RESULTS_DIR), help="where the tidy tables go (default: studies/results/)")
    ap.add_argument("--workers", type=int, default=1, help="local worker processes per study")
    ap.add_argument("--export-only", action="store_true",
                    help="do not run anything: export the finished full sweeps found in --work")
    args = ap.parse_args(argv)
    names = args.only or list(MODULES)
    work, out = Path(args.work), Path(args.out)
    times, status = {}, 0
    for name in names:
        study = get_study(name)
        cpu0, wall0 = _cpu(), time.perf_counter()
        if args.export_only:
            table = load_table(work, sweep_name(study, False))
            failures = list(study.check(table, study.summarise(table))) if study.check else []
        else:
            res = execute(study, quick=False, workers=args.workers, out_dir=work,
                          progress=sys.stderr.isatty())
            table, failures = res.table, list(res.failures)
        bad = int((table["status"] != "ok").sum())
        paths = export(study, table, out)
        cpu, wall = _cpu() - cpu0, time.perf_counter() - wall0
        times[name] = {"rows": len(table), "cpu_s": round(cpu, 1), "wall_s": round(wall, 1)}
        for f in failures:
            print(f"# {name}: CHECK FAILED: {f}", file=sys.stderr)
        if bad:
            print(f"# {name}: {bad} of {len(table)} rows ended in an error", file=sys.stderr)
        status = max(status, 1 if failures or bad else 0)
        print(f"{name}: {len(table)} rows, CPU {cpu:.1f} s, wall {wall:.1f} s -> "
              + ", ".join(os.path.relpath(p, Path.cwd()) for p in paths), flush=True)
    work.mkdir(parents=True, exist_ok=True)
    (work / "compute_times.json").write_text(json.dumps(times, indent=2) + "\n", encoding="utf-8")
    return status


if __name__ == "__main__":
    sys.exit(main())
