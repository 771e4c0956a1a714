"""The performance targets: limits read from ``targets.toml`` beside this module (data, shipped in
the wheel), each compared
with the value the run measured (this module says only where each value comes from).

Every target is a row of section ``targets`` even when nothing was measured for it (then
``value`` is NaN, ``met`` False and ``note`` says why), with ``clock`` stating whether it
reads wall time, CPU time or a ratio of the same run.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

import pandas as pd


#: The targets file, package data beside this module (so an installed package has it too).
TARGETS_FILE = Path(__file__).with_name("targets.toml")
CLOCKS = ("wall", "cpu", "-")


@dataclass(frozen=True)
class Target:
    """One limit: ``value`` ≤ ``limit`` (better = 'lower') or ≥ it ('higher'), in ``unit``."""

    key: str
    name: str
    limit: float
    unit: str
    better: str = "lower"
    clock: str = "wall"

    def __post_init__(self) -> None:
        if self.better not in ("lower", "higher"):
            raise ValueError(f"targets [{self.key}]: better must be 'lower' or 'higher', got {self.better!r}")
        if self.clock not in CLOCKS:
            raise ValueError(f"targets [{self.key}]: clock must be one of {list(CLOCKS)}, got {self.clock!r}")
        if not (isinstance(self.limit, (int, float)) and math.isfinite(self.limit) and self.limit > 0):
            raise ValueError(f"targets [{self.key}]: limit must be a finite number > 0, got {self.limit!r}")


def load_targets(path: Path | str = TARGETS_FILE) -> dict[str, Target]:
    """The targets of ``path`` by key; a missing key, an unknown field or a bad value is a
    ValueError naming the table and the field."""
    path = Path(path)
    try:
        doc = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ValueError(f"targets file {str(path)!r} does not exist (workbench bench reads its "
                         f"limits from {TARGETS_FILE})") from None
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"targets file {str(path)!r}: {exc}") from None
    out = {}
    fields = {"name", "limit", "unit", "better", "clock"}
    for key, t in doc.items():
        if not isinstance(t, dict):
            raise ValueError(f"targets file {str(path)!r}: {key!r} is not a table")
        unknown = set(t) - fields
        missing = {"name", "limit", "unit"} - set(t)
        if unknown or missing:
            raise ValueError(f"targets [{key}]: " + "; ".join(
                ([f"unknown field(s) {sorted(unknown)}"] if unknown else [])
                + ([f"missing field(s) {sorted(missing)}"] if missing else [])))
        out[key] = Target(key=key, **t)
    return out


#: The keys this module reads (a targets file must define each of them).
KEYS = ("step-median", "step-worst", "speedup-cvxpy", "speedup-direct", "speedup-direct-active",
        "growth-exponent", "closed-loop", "lmi-ellipsoid", "exact-check", "reproduce-wall",
        "reproduce-cpu-empty", "certificates-cpu-empty", "diagnose-cpu", "import-version",
        "import-core", "switched-lmi-cpu", "montecarlo-1000", "montecarlo-efficiency",
        "montecarlo-batched-10000", "dask-efficiency", "tests-fast", "tests-full")


def targets(df: pd.DataFrame, path: Path | str | None = None) -> pd.DataFrame:
    """Each performance target with the measured value, met or missed, and by what factor."""
    T = load_targets(TARGETS_FILE if path is None else path)
    absent = [k for k in KEYS if k not in T]
    if absent:
        raise ValueError(f"targets file {str(path or TARGETS_FILE)!r} lacks the target(s) {absent}")
    rows = []

    def add(key, value, detail="", case=None):
        t = T[key]
        name = t.name.replace("{case}", case) if case is not None else t.name
        base = {"section": "targets", "case": name, "target": float(t.limit), "unit": t.unit,
                "clock": t.clock}
        if value is None or (isinstance(value, float) and math.isnan(value)):
            rows.append({**base, "value": float("nan"), "met": False, "factor": float("nan"),
                         "note": detail or "not measured"})
            return
        met = value <= t.limit if t.better == "lower" else value >= t.limit
        factor = value / t.limit if t.better == "lower" else t.limit / value
        rows.append({**base, "value": value, "met": bool(met), "factor": factor,
                     "note": detail or ("met" if met else f"missed by {factor:.2f}x")})

    def verdict(key, v):
        t = T[key]
        met = v <= t.limit if t.better == "lower" else v >= t.limit
        return "met" if met else f"missed by {(v / t.limit if t.better == 'lower' else t.limit / v):.2f}x"

    def get(section, case, path, col):
        if not {"section", "case", "path"} <= set(df.columns) or col not in df:
            return None
        m = (df.section == section) & (df.case == case) & (df.path == path)
        return float(df.loc[m, col].iloc[0]) if m.any() and df.loc[m, col].notna().any() else None

    for case in ("tube", "tube-active-box"):
        fast_med = get("solve", case, "fast", "median_ms")
        add("step-median", fast_med, case=case)
        add("step-worst", get("solve", case, "fast", "max_ms"), case=case)
        ref = get("solve", case, "cvxpy+CLARABEL", "median_ms")
        add("speedup-cvxpy", ref / fast_med if ref and fast_med else None, case=case)
        generic = df[(df.section == "solve") & (df.case == case)
                     & df.path.astype(str).str.endswith("-direct")] if "path" in df else df.iloc[:0]
        if "median_ms" in generic and generic.median_ms.notna().any():
            best = generic.loc[generic.median_ms.idxmin()]
            ratio = float(best.median_ms) / fast_med if fast_med else None
            add("speedup-direct", ratio, case=case,
                detail=(f"{verdict('speedup-direct', ratio)}: " if ratio else "")
                + f"best direct {best.path} {best.median_ms:.3f} ms")
            fast_act = get("solve", case, "fast", "median_active_ms")
            best_act = (float(generic.median_active_ms.min())
                        if "median_active_ms" in generic and generic.median_active_ms.notna().any()
                        else None)
            if fast_act and best_act:
                ratio = best_act / fast_act
                add("speedup-direct-active", ratio, case=case,
                    detail=f"{verdict('speedup-direct-active', ratio)}: fast {fast_act:.3f} ms vs "
                           f"best direct {best_act:.3f} ms (a stricter reading than run medians)")
            else:
                add("speedup-direct-active", None, case=case)
        else:
            add("speedup-direct", None, case=case)
            add("speedup-direct-active", None, case=case)
    sc = df[(df.section == "scaling") & (df.path == "fast")] if "path" in df else df.iloc[:0]
    add("growth-exponent", float(sc.exponent.iloc[0])
        if "exponent" in sc and sc.exponent.notna().any() else None)
    for case in ("nominal", "tube", "tube-active-box"):
        loop = get("loop", case, "fast", "median_ms")
        cont = get("loop", case, "fast", "containment_ms")
        detail = ""
        if loop is not None and loop / 1e3 > T["closed-loop"].limit and cont:
            detail = (f"{verdict('closed-loop', loop / 1e3)}: the per-step containment check of "
                      f"the tube takes {cont / 1e3:.2f} s of it")
        add("closed-loop", None if loop is None else loop / 1e3, detail=detail, case=case)

    def lmi_row(path: str):
        cert = df[(df.section == "certificates") & (df.case == "lmi-logdet") & (df.path == path)] \
            if "path" in df else df.iloc[:0]
        if "median_ms" not in cert or not cert.median_ms.notna().any():
            return None, None, 0.0
        c = cert.iloc[0]
        extra = sum(float(c[k]) for k in ("exact_ms", "repair_ms") if k in c and pd.notna(c[k]))
        return c, (float(c.median_ms) + extra) / 1e3, extra

    c, lmi_t, extra = lmi_row("W = paper-box")
    _, closed_t, _ = lmi_row("W = paper-box, closed form")
    detail = ""
    if c is not None and lmi_t > T["lmi-ellipsoid"].limit:
        n_sdp = int(c.solves) if "solves" in c and pd.notna(c.solves) else 0
        clar = float(c.sdp_solver_ms) if "sdp_solver_ms" in c and pd.notna(c.sdp_solver_ms) else math.nan
        detail = (f"{verdict('lmi-ellipsoid', lmi_t)}: {n_sdp} SDP solve(s) take "
                  f"{float(c.median_ms):.0f} ms, of which the SDP solver {clar:.0f} ms, + "
                  f"{extra:.0f} ms exact check and repair")
        if closed_t is not None:
            detail += f"; the same program in closed form (method='lyapunov') takes {closed_t:.3f} s"
    add("lmi-ellipsoid", lmi_t, detail=detail)
    certs = df[df.section == "certificates"] if "section" in df else df.iloc[:0]
    if "exact_ms" in certs and certs.exact_ms.notna().any():
        worst = certs.loc[certs.exact_ms.idxmax()]
        add("exact-check", float(worst.exact_ms),
            detail=f"{verdict('exact-check', float(worst.exact_ms))}; worst: {worst.case} "
                   f"({worst.path}); the LMI repair (bisection on the inflation) is timed "
                   "separately as repair_ms")
    else:
        add("exact-check", None)
    rep_path = "python -m workbench reproduce"
    for label in ("warm certificate cache", "empty certificate cache"):
        case = f"workbench reproduce, fresh process, {label}"
        v = get("reproduce", case, rep_path, "median_ms")
        code = get("reproduce", case, rep_path, "exit_code")
        detail = f"reproduce exited {code:.0f}" if code not in (None, 0) else ""
        add("reproduce-wall", None if v is None else v / 1e3, detail=detail, case=label)
    cpu = get("reproduce", "workbench reproduce, fresh process, empty certificate cache", rep_path,
              "cpu_ms")
    add("reproduce-cpu-empty", None if cpu is None else cpu / 1e3)
    for key, case, path in (
            ("certificates-cpu-empty", "workbench certificates, empty certificate cache",
             "python -m workbench certificates"),
            ("diagnose-cpu", "workbench diagnose", "python -m workbench diagnose"),
            ("import-version", "workbench --version", "python -m workbench --version"),
            ("import-core", "the README's core example's imports", "python -c import")):
        v = get("commands", case, path, "cpu_ms")
        code = get("commands", case, path, "exit_code")
        add(key, None if v is None else v / 1e3,
            detail=f"exited {code:.0f}" if code not in (None, 0) else "")
    mc = df[(df.section == "montecarlo") & (df.path == "2 worker(s)")] if "path" in df else df.iloc[:0]
    if len(mc) and "end_to_end_s" in mc:
        m = mc.iloc[0]
        measured = bool(m.get("measured_1000", False))
        v = float(m.end_to_end_s) if measured else float(m.projected_1000_s)
        how = "measured, end to end" if measured else f"projected from {int(m.n)} runs (--quick)"
        cpu_note = ""
        if "end_to_end_cpu_s" in m and pd.notna(m.end_to_end_cpu_s):
            cpu_note = f"; CPU over the parent and both workers {float(m.end_to_end_cpu_s):.1f} s"
        add("montecarlo-1000", v, detail=f"{verdict('montecarlo-1000', v)} (wall on 2 workers, "
            f"{how}; {float(m.runs_per_s_per_core):.1f} runs/s/core{cpu_note})")
        eff = float(m.parallel_efficiency) if "parallel_efficiency" in m and pd.notna(m.parallel_efficiency) else None
        add("montecarlo-efficiency", eff, detail="" if eff is None or eff >= T["montecarlo-efficiency"].limit else (
            f"{verdict('montecarlo-efficiency', eff)}: rate(2 workers) / (2 x rate(1)); the 2 cores "
            "are shared with other processes, so a second worker does not get a whole core"))
    else:
        add("montecarlo-1000", None)
        add("montecarlo-efficiency", None)
    bt = df[(df.section == "montecarlo") & (df.path == "batched, 2 workers")] if "path" in df else df.iloc[:0]
    if len(bt) and "end_to_end_s" in bt and bt.end_to_end_s.notna().any():
        b = bt.iloc[0]
        v = float(b.end_to_end_s)
        add("montecarlo-batched-10000", v,
            detail=f"{verdict('montecarlo-batched-10000', v)} ({int(b.n)} runs, wall on 2 workers, end to end; "
                   f"{float(b.runs_per_s_per_core):.1f} runs/s/core, {float(b.speedup_vs_per_run):.1f}x the "
                   f"per-run path's rate in the same run; CPU {float(b.end_to_end_cpu_s):.1f} s)")
    else:
        add("montecarlo-batched-10000", None)
    dk = df[(df.section == "montecarlo") & (df.path == "dask LocalCluster, 2 workers")] \
        if "path" in df else df.iloc[:0]
    if len(dk) and "parallel_efficiency" in dk and dk.parallel_efficiency.notna().any():
        d = dk.iloc[0]
        eff = float(d.parallel_efficiency)
        one = df[(df.section == "montecarlo") & (df.path == "1 worker(s)")].runs_per_s
        add("dask-efficiency", eff, detail=f"{verdict('dask-efficiency', eff)}: {int(d.n)} runs, "
            f"{float(d.runs_per_s_per_core):.1f} runs/s/core vs {float(one.iloc[0]):.1f} runs/s in "
            "one process" + ("" if int(d.n) >= 10000 else "; 10,000 runs with --full"))
    else:
        add("dask-efficiency", None, detail=str(dk.note.iloc[0]) if len(dk) and "note" in dk else "")
    hooks = df[df.section == "hooks"] if "section" in df else df.iloc[:0]
    for _, h in hooks.iterrows():  # the hooks state their own (wall) targets
        v = h.get("value")
        t = float(h.get("target", float("nan")))
        row = {"section": "targets", "case": str(h.case), "target": t, "unit": str(h.get("unit", "s")),
               "clock": "wall"}
        if v is None or pd.isna(v) or not math.isfinite(t):
            rows.append({**row, "value": float("nan"), "met": False, "factor": float("nan"),
                         "note": str(h.get("note") or "not measured")})
        else:
            rows.append({**row, "value": float(v), "met": bool(float(v) <= t), "factor": float(v) / t,
                         "note": str(h.get("note") or ("met" if float(v) <= t else f"missed by {float(v) / t:.2f}x"))})
    lmi_cpu = hooks[hooks.path.astype(str).str.endswith("bench_switched_lmi")] if len(hooks) else hooks
    add("switched-lmi-cpu", float(lmi_cpu.cpu_ms.iloc[0]) / 1e3
        if len(lmi_cpu) and "cpu_ms" in lmi_cpu and lmi_cpu.cpu_ms.notna().any() else None)
    for key, case in (("tests-fast", "fast tier (-m 'not slow')"), ("tests-full", "full suite")):
        v = get("tests", case, "pytest", "median_ms")
        t = df[(df.section == "tests") & (df.case == case)] if "case" in df else df.iloc[:0]
        add(key, None if v is None else v / 1e3,
            detail="" if v is not None else (str(t.note.iloc[0]) if len(t) else "not measured"))
    return pd.DataFrame(rows)


__all__ = ["KEYS", "TARGETS_FILE", "Target", "load_targets", "targets"]
