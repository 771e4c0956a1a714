"""The studies' full results as small tidy tables committed with the repository.

``python scripts/compute_study_results.py`` runs every study at full size (``execute``, the
restartable sweep runner) and ``export``s each to ``studies/results/``:

    <study>.parquet            one row per configuration (run), in grid order: label, seed, status,
                               the job's metrics, the full configuration (``scenario.*``, ``option.*``)
    <study>.summary.parquet    ``study.summarise`` of that table
    <study>.<table>.parquet    each further table of the study (``Study.tables``)

Notebooks read them with ``read_results`` and never recompute a full study. What the files hold is
fixed by the code and the seeds, so a rerun on one machine gives byte-identical files:

* no timestamps, paths or wall-clock values (timing columns are dropped, ``TIMING``), and none of
  the bookkeeping that changes with every commit or release (``git_commit``, ``code_hash``,
  ``code_version``);
* row labels from the current spec (a label is not part of a configuration's key);
* every float cell rounded to ``precision.SIGNIFICANT_DIGITS`` significant digits
  (``precision.round_significant``, the table writer's rule: a results table is a table, each
  cell its own quantity, unlike a per-step trajectory column);
* the parquet writer of ``trajectories.parquet`` (pyarrow, zstd, no index).

The summaries are computed from the rounded table, so ``summarise(read_results(...).table)``
gives the stored summary again (``tests/tools/test_studies.py`` checks it).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from .. import jsonio
from ..outputs import atomic_write
from ..precision import round_significant
from .base import Study

#: Where the committed tables live in a checkout.
RESULTS_DIR = Path(__file__).resolve().parents[2] / "studies" / "results"
#: The command that writes them (named by ``read_results`` when a table is missing).
COMMAND = "python scripts/compute_study_results.py"
#: Bookkeeping columns of a sweep row that change with every commit, edit or release, not with
#: the result (the stored tables are results and configurations; provenance is the git history).
VOLATILE = ("git_commit", "code_hash", "code_version")
#: A column whose name says it holds a wall-clock time (a stored table must not). Simulated
#: times (``entry_time``: when the loop entered the tube, in s of the manoeuvre) are results.
TIMING = re.compile(r"solve_time|compute_time|lmi_time|time_s\b|(^|_)seconds|(^|_)wall")


def _uniform(col: pd.Series) -> pd.Series:
    """One parquet type per column: an object column of bools (and missing values) becomes a
    nullable boolean, of numbers a float, of strings a string; anything else its JSON text."""
    if col.dtype != object:
        return col
    vals = [v for v in col if v is not None and not (isinstance(v, float) and math.isnan(v))]
    if not vals:
        return col.astype(float)
    if all(isinstance(v, (bool, np.bool_)) for v in vals):
        return col.astype("boolean")
    if all(isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, (bool, np.bool_))
           for v in vals):
        return pd.to_numeric(col).astype(float)
    if all(isinstance(v, str) for v in vals):
        return col.where(col.notna(), None).astype(object)
    return pd.Series([None if v is None or (isinstance(v, float) and math.isnan(v))
                      else (v if isinstance(v, str) else jsonio.dumps(v, sort_keys=True, default=str))
                      for v in col], index=col.index, dtype=object)


def rounded(df: pd.DataFrame) -> pd.DataFrame:
    """A copy of ``df`` with uniform column types and every float cell rounded to 6 significant
    digits (NaN and ±inf kept, −0 → 0)."""
    out = df.reset_index(drop=True).copy()
    for c in out.columns:
        out[c] = _uniform(out[c])
        if pd.api.types.is_float_dtype(out[c]):
            out[c] = round_significant(out[c].to_numpy(dtype=float))
    return out


def tidy(study: Study, table: pd.DataFrame) -> pd.DataFrame:
    """The sweep table of the full study as it is stored: labels from the current spec, without
    the volatile bookkeeping and without any wall-clock column (``TIMING``; rows of an older
    job may carry one), rounded. A row set other than the full spec's is an error."""
    configs = study.spec(False).configurations()
    labels = {c.key: c.label for c in configs}
    keys = list(table["key"])
    if sorted(keys) != sorted(labels):
        raise ValueError(f"study {study.name!r}: the table holds {len(keys)} rows, the full spec "
                         f"{len(labels)} configurations, and they differ; rerun {COMMAND} "
                         f"--only {study.name}")
    order = {c.key: i for i, c in enumerate(configs)}
    t = table.drop(columns=[c for c in table.columns if c in VOLATILE or TIMING.search(c)])
    t = t.iloc[np.argsort([order[k] for k in keys], kind="stable")].reset_index(drop=True)
    t["label"] = [labels[k] for k in t["key"]]
    return rounded(t)


def _write_parquet(df: pd.DataFrame, path: Path) -> Path:
    atomic_write(path, lambda tmp: df.to_parquet(tmp, index=False, engine="pyarrow",
                                                  compression="zstd"))
    return path


def file_stem(name: str) -> str:
    """'monte_carlo' for a table named 'monte carlo' (a file name from a table name)."""
    return "".join(ch if ch.isalnum() else "_" for ch in name.lower()).strip("_")


def export(study: Study, table: pd.DataFrame, out_dir: str | Path = RESULTS_DIR) -> list[Path]:
    """Write the study's tidy table, its summary and its further tables into ``out_dir``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t = tidy(study, table)
    frames = {"": t, ".summary": rounded(study.summarise(t))}
    frames.update({f".{file_stem(n)}": rounded(fn(t)) for n, fn in study.tables.items()})
    return [_write_parquet(df, out / f"{study.name}{suffix}.parquet") for suffix, df in frames.items()]


#: The committed outputs of ``workbench reproduce`` (the main job) in a checkout.
PAPER_FIGURES = RESULTS_DIR.parents[1] / "paper_figures"


def reproduced(name: str, directory: str | Path | None = None) -> Path:
    """The path of a file ``workbench reproduce`` wrote into ``paper_figures/`` (a notebook that
    shows a result of the main job reads it from there instead of recomputing it), or a
    ``FileNotFoundError`` naming the command that writes it."""
    path = (Path(directory) if directory is not None else PAPER_FIGURES) / name
    if not path.is_file():
        raise FileNotFoundError(f"{path} is missing; write it with: workbench reproduce "
                                f"(it writes paper_figures/)")
    return path


@dataclass(frozen=True)
class StoredResults:
    """A study's committed results: the per-run table, its summary, the further tables."""

    name: str
    table: pd.DataFrame
    summary: pd.DataFrame
    tables: dict[str, pd.DataFrame] = field(default_factory=dict)
    directory: Path = RESULTS_DIR

    @property
    def source(self) -> str:
        return f"full study, stored in studies/results/{self.name}.parquet ({len(self.table)} rows)"


def read_results(name: str, directory: str | Path | None = None) -> StoredResults:
    """The stored full results of study ``name`` (``FileNotFoundError`` naming the command that
    writes them when a file is missing)."""
    from . import get_study  # the registry imports this module's siblings

    study = get_study(name)
    where = Path(directory) if directory is not None else RESULTS_DIR
    files = {"": where / f"{name}.parquet", "summary": where / f"{name}.summary.parquet"}
    files.update({n: where / f"{name}.{file_stem(n)}.parquet" for n in study.tables})
    missing = [str(p) for p in files.values() if not p.is_file()]
    if missing:
        if directory is None and not (RESULTS_DIR.parent / "README.md").is_file():
            # an installed wheel: the tables and the script that writes them live in the repository
            raise FileNotFoundError(
                f"the stored results of study {name!r} are committed in the repository's studies/results/, "
                f"which an installed package does not include: read them from a checkout "
                f"(read_results({name!r}, directory='<checkout>/studies/results')), or compute the study "
                f"with: workbench study {name}")
        raise FileNotFoundError(f"the stored results of study {name!r} are missing ({', '.join(missing)}); "
                                f"write them with: {COMMAND} --only {name}")
    frames = {k: pd.read_parquet(p) for k, p in files.items()}
    return StoredResults(name=name, table=frames.pop(""), summary=frames.pop("summary"),
                         tables=frames, directory=where)


__all__ = ["COMMAND", "PAPER_FIGURES", "RESULTS_DIR", "StoredResults", "TIMING", "VOLATILE", "export",
           "file_stem", "read_results", "reproduced", "rounded", "tidy"]
