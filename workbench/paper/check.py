"""``workbench reproduce --check``: a finished run compared with the committed one, within tolerances.

"Reproduces" means: byte-identical on the machine and library versions that wrote the committed
files, and within the tolerances declared in ``tolerances.toml`` (committed beside the outputs)
anywhere else. :func:`check_outputs` compares two output directories of ``workbench reproduce``
file by file, on the files the committed ``manifest.json`` lists:

- ``*.csv`` tables (:func:`compare_csv`): rows by position, the key (first column) equal, every
  other cell by the numeric rule or, for text, by the text rule below.
- ``trajectories.parquet`` (:func:`compare_parquet`): float columns within the tolerance of the
  column's scale; int, bool and string columns exactly.
- ``*.png`` figures (:func:`compare_png`): ``matplotlib.testing.compare.compare_images`` with an
  RMS tolerance. ``*.pdf``: the same where this machine can convert PDF (Ghostscript), otherwise
  compared through their PNG twin (said so in the notes).
- ``scenario.toml`` and any other file: the exact text.
- every committed file must have the bytes of the SHA-256 the committed manifest lists for it: a
  file changed after its run wrote it (or a mix of two runs) is a difference, even when it is
  within tolerance of the file now.
- ``manifest.json``: the Python and library versions are reported side by side, with every
  package of ``requirements-lock.txt`` whose pinned version differs (a different version is
  not a failure); a file listed in one manifest and not the other is a difference.
- never compared, even where a manifest lists them (``NOT_OUTPUTS``): README.md, timings.csv,
  provenance.json, tolerances.toml and requirements-lock.txt.

The rules, in one line each:

- numeric cell: ``|now - committed| <= atol + rtol * |committed|``; NaN equals NaN.
- text cell: the text between the numbers it embeds is equal, and each embedded number is within
  the cell's numeric tolerance, widened by one unit of the last digit the committed number is
  printed with when it has a decimal point or an exponent (a number printed as ``6.4e-12`` was
  rounded, and round-off can flip its last digit); integers get no widening.
- parquet float column: ``|now - committed| <= atol + rtol * max|committed column|`` (the writer
  quantises each column to its largest magnitude), the worst cell named by case, step and column.
- figure: RMS of the pixel difference (0-255 scale) ``<= image_rms``.

Tolerances (:class:`Tolerances`, ``tolerances.toml``)::

    [default]                    # required: rtol, atol, image_rms
    rtol = 2e-5
    atol = 1e-9
    image_rms = 0.1

    [files."<file>"]             # optional rtol / atol / image_rms / ignore, with a reason
    [files."<file>".columns."<column>"]   # rtol / atol / ignore, reason required
    [files."<file>".rows."<row key>"]     # rtol / atol / ignore, reason required

The most specific entry wins, field by field: row, then column, then file, then default.
``ignore = true`` leaves the cells (or the file) out of the comparison, with its reason.
"""

from __future__ import annotations

import hashlib
import json
import math
import re
import shutil
import tempfile
import tomllib
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any, Mapping

import numpy as np
import pandas as pd
from packaging.utils import canonicalize_name

from .. import jsonio

#: Name of the tolerance file, committed beside the outputs.
TOLERANCES_FILE = "tolerances.toml"
#: Columns of ``CheckResult.differences``.
DIFFERENCE_COLUMNS = ("file", "row", "column", "committed", "now", "tolerance")
#: Columns of ``CheckResult.versions``.
VERSION_COLUMNS = ("package", "committed", "now", "same")
#: Files beside the outputs that are not outputs: never compared, even where a manifest lists
#: them (the lock file's versions go to the versions table instead).
NOT_OUTPUTS = ("README.md", "timings.csv", "provenance.json", TOLERANCES_FILE,
               "requirements-lock.txt")
#: The pip constraints file with the versions that wrote the files.
LOCK_FILE = "requirements-lock.txt"
#: A number embedded in text: optional sign, digits with an optional fraction (or a bare
#: fraction), optional exponent. A point needs a digit after it ("delay2.png" holds the
#: integer 2, not a rounded "2.").
NUMBER = re.compile(r"[-+]?(?:\d+(?:\.\d+)?|\.\d+)(?:[eE][-+]?\d+)?")
#: A cell that is a number and nothing else (beside NUMBER: nan and inf as pandas writes them).
_SPECIAL = {"nan": math.nan, "inf": math.inf, "-inf": -math.inf, "+inf": math.inf}

_TOLERANCE_KEYS = ("rtol", "atol")
_FILE_KEYS = ("rtol", "atol", "image_rms", "ignore", "reason", "columns", "rows")
_OVERRIDE_KEYS = ("rtol", "atol", "ignore", "reason")


class ToleranceError(ValueError):
    """A tolerances.toml that cannot be used; the message names the file and the key."""


@dataclass(frozen=True)
class Override:
    """One per-file, per-column or per-row entry: the fields it sets (None: inherited)."""

    reason: str
    rtol: float | None = None
    atol: float | None = None
    image_rms: float | None = None
    ignore: bool = False


@dataclass(frozen=True)
class FileTolerances:
    """A file's own entry and its per-column and per-row overrides (keys: column name, row key)."""

    own: Override | None = None
    columns: Mapping[str, Override] = field(default_factory=lambda: MappingProxyType({}))
    rows: Mapping[str, Override] = field(default_factory=lambda: MappingProxyType({}))


@dataclass(frozen=True)
class Cell:
    """The tolerance that applies to one cell, and why (the reason of the entry that set it)."""

    rtol: float
    atol: float
    ignore: bool = False
    reason: str = ""

    def allowed(self, committed: float, scale: float | None = None) -> float:
        """``atol + rtol * |scale|`` (scale: the committed value unless given)."""
        return self.atol + self.rtol * abs(committed if scale is None else scale)


@dataclass(frozen=True)
class Tolerances:
    """The tolerances of a comparison: a default and per-file/column/row overrides."""

    rtol: float
    atol: float
    image_rms: float
    files: Mapping[str, FileTolerances] = field(default_factory=lambda: MappingProxyType({}))
    source: str = "built-in defaults"

    @classmethod
    def load(cls, path: Path | str) -> Tolerances:
        """Read ``path`` (module docstring for the layout); ToleranceError names the bad key."""
        path = Path(path)
        try:
            doc = tomllib.loads(path.read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise ToleranceError(f"{path}: no such tolerance file") from None
        except (OSError, UnicodeDecodeError) as exc:
            raise ToleranceError(f"{path}: cannot be read ({exc})") from None
        except tomllib.TOMLDecodeError as exc:
            raise ToleranceError(f"{path}: not valid TOML ({exc})") from None
        return cls.from_dict(doc, source=str(path))

    @classmethod
    def from_dict(cls, doc: Mapping[str, Any], source: str = "a dict") -> Tolerances:
        """The tolerances of a parsed tolerances.toml (``load`` without the file)."""
        def fail(key: str, msg: str) -> ToleranceError:
            return ToleranceError(f"{source}: {key}: {msg}")

        _unknown(doc, ("default", "files"), "", fail)
        default = doc.get("default")
        if not isinstance(default, Mapping):
            raise fail("default", "required table [default] with rtol, atol and image_rms")
        _unknown(default, ("rtol", "atol", "image_rms"), "default.", fail)
        values = {}
        for key in ("rtol", "atol", "image_rms"):
            if key not in default:
                raise fail(f"default.{key}", "required")
            values[key] = _nonnegative(default[key], f"default.{key}", fail)
        files_doc = doc.get("files", {})
        if not isinstance(files_doc, Mapping):
            raise fail("files", "expected a table of files")
        files = {}
        for name, entry in files_doc.items():
            where = f"files.{_quote(name)}"
            if not isinstance(entry, Mapping):
                raise fail(where, "expected a table")
            _unknown(entry, _FILE_KEYS, where + ".", fail)
            own_keys = {k: v for k, v in entry.items() if k not in ("columns", "rows")}
            own = _override(own_keys, where, fail, image=True) if own_keys else None
            parts = {}
            for kind in ("columns", "rows"):
                table = entry.get(kind, {})
                if not isinstance(table, Mapping):
                    raise fail(f"{where}.{kind}", "expected a table")
                parts[kind] = MappingProxyType({
                    str(k): _override(v, f"{where}.{kind}.{_quote(k)}", fail)
                    for k, v in table.items()})
            files[str(name)] = FileTolerances(own, parts["columns"], parts["rows"])
        return cls(**values, files=MappingProxyType(files), source=source)

    def for_file(self, name: str) -> FileTolerances:
        """The entry of ``name`` (an empty one when the file has none)."""
        return self.files.get(name, FileTolerances())

    def cell(self, file: str, column: str | None = None, row: str | None = None) -> Cell:
        """The tolerance of one cell: row, then column, then file, then default, field by field."""
        entry = self.for_file(file)
        chain = [entry.rows.get(row) if row is not None else None,
                 entry.columns.get(column) if column is not None else None, entry.own]
        chain = [o for o in chain if o is not None]
        rtol = next((o.rtol for o in chain if o.rtol is not None), self.rtol)
        atol = next((o.atol for o in chain if o.atol is not None), self.atol)
        ignored = next((o for o in chain if o.ignore), None)
        setter = next((o for o in chain if o.rtol is not None or o.atol is not None), None)
        reason = (ignored or setter).reason if (ignored or setter) else ""
        return Cell(rtol, atol, ignore=ignored is not None, reason=reason)

    def image_rms_of(self, file: str) -> float:
        """The RMS tolerance of one figure (its file entry, else the default)."""
        own = self.for_file(file).own
        return own.image_rms if own is not None and own.image_rms is not None else self.image_rms

    def ignores_file(self, file: str) -> bool:
        own = self.for_file(file).own
        return bool(own is not None and own.ignore)


def _quote(key: Any) -> str:
    text = str(key)
    return text if re.fullmatch(r"[A-Za-z0-9_-]+", text) else jsonio.dumps(text, ensure_ascii=False)


def _unknown(table: Mapping[str, Any], allowed: tuple[str, ...], prefix: str, fail) -> None:
    for key in table:
        if key not in allowed:
            raise fail(f"{prefix}{_quote(key)}", f"unknown key (expected one of {', '.join(allowed)})")


def _nonnegative(value: Any, key: str, fail) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
            or value < 0:
        raise fail(key, f"expected a finite number >= 0, got {value!r}")
    return float(value)


def _override(entry: Any, where: str, fail, *, image: bool = False) -> Override:
    if not isinstance(entry, Mapping):
        raise fail(where, "expected a table with a reason and rtol, atol or ignore")
    allowed = _OVERRIDE_KEYS + (("image_rms",) if image else ())
    _unknown(entry, allowed, where + ".", fail)
    reason = entry.get("reason")
    if not isinstance(reason, str) or not reason.strip():
        raise fail(f"{where}.reason", "required: a non-empty string saying why this entry differs "
                                       "from the default")
    ignore = entry.get("ignore", False)
    if not isinstance(ignore, bool):
        raise fail(f"{where}.ignore", f"expected true or false, got {ignore!r}")
    nums = {k: _nonnegative(entry[k], f"{where}.{k}", fail)
            for k in (*_TOLERANCE_KEYS, "image_rms") if k in entry}
    if not nums and not ignore:
        raise fail(where, f"sets nothing: give {', '.join(allowed[:-1])}")
    return Override(reason=reason.strip(), ignore=ignore, **nums)


@dataclass(frozen=True)
class CheckResult:
    """What a comparison found.

    differences: one row per thing beyond tolerance (``DIFFERENCE_COLUMNS``), missing and new
    files included; versions: the manifests' Python and library versions side by side
    (``VERSION_COLUMNS``); cells / figures / files: how many table cells, figures and other
    files were compared; notes: what was compared another way or left out, and why.
    """

    differences: pd.DataFrame
    versions: pd.DataFrame
    cells: int
    figures: int
    files: int
    notes: tuple[str, ...] = ()
    tolerances: str = ""

    @property
    def compared(self) -> int:
        """Cells, figures and other files compared."""
        return self.cells + self.figures + self.files

    @property
    def ok(self) -> bool:
        """Nothing beyond tolerance."""
        return self.differences.empty

    def verdict(self) -> str:
        """One line: reproduces, or how many differences."""
        counts = f"{self.cells} cells, {self.figures} figures compared"
        if self.ok:
            return f"reproduces within the tolerances of {self.tolerances}: {counts}"
        n = len(self.differences)
        return (f"{n} difference{'s' if n != 1 else ''} beyond tolerance "
                f"(tolerances of {self.tolerances}; {counts})")


class _Found:
    """Differences and counts gathered while comparing."""

    def __init__(self) -> None:
        self.rows: list[dict[str, str]] = []
        self.cells = 0
        self.figures = 0
        self.files = 0
        self.notes: list[str] = []

    def add(self, file: str, row: Any = "", column: Any = "", committed: Any = "", now: Any = "",
            tolerance: Any = "") -> None:
        self.rows.append(dict(zip(DIFFERENCE_COLUMNS, map(str, (file, row, column, committed, now,
                                                               tolerance)))))


def _fmt(x: float) -> str:
    return "nan" if isinstance(x, float) and math.isnan(x) else f"{x:.12g}"


def _number(text: str) -> float | None:
    """The value of a cell that is one number and nothing else (None: text)."""
    s = text.strip()
    if s.lower() in _SPECIAL:
        return _SPECIAL[s.lower()]
    return float(s) if NUMBER.fullmatch(s) else None


def _last_digit(token: str) -> float:
    """One unit of the last digit ``token`` is printed with, when it was rounded (a decimal point
    or an exponent); 0 for an integer."""
    mantissa, _, exponent = token.lower().lstrip("+-").partition("e")
    if "." not in mantissa and not exponent:
        return 0.0
    decimals = len(mantissa.partition(".")[2])
    return 10.0 ** (int(exponent or 0) - decimals)


def _within(c: float, n: float, allowed: float) -> bool:
    if math.isnan(c) or math.isnan(n):
        return math.isnan(c) and math.isnan(n)
    if math.isinf(c) or math.isinf(n):
        return c == n
    return abs(n - c) <= allowed


def compare_text(committed: str, now: str, tol: Cell) -> str | None:
    """Text cell rule: equal text between the embedded numbers, each number within ``tol``
    widened by one unit of its last printed digit; None when equal, else the tolerance stated."""
    if committed == now:
        return None
    c_parts, n_parts = NUMBER.split(committed), NUMBER.split(now)
    c_nums, n_nums = NUMBER.findall(committed), NUMBER.findall(now)
    if c_parts != n_parts or len(c_nums) != len(n_nums):
        return "equal text"
    for c, n in zip(c_nums, n_nums):
        cv, nv = float(c), float(n)
        allowed = tol.allowed(cv) + _last_digit(c)
        if not _within(cv, nv, allowed):
            return f"embedded {c} -> {n}: |Δ| <= {allowed:.3g}"
    return None


def _row_labels(keys: list[str]) -> list[str]:
    """Row keys, a repeated key numbered (``key (#2)``) so that every row is named."""
    total = Counter(keys)
    seen: Counter[str] = Counter()
    out = []
    for k in keys:
        seen[k] += 1
        out.append(k if total[k] == 1 else f"{k} (#{seen[k]})")
    return out


def _read_csv(path: Path) -> pd.DataFrame:
    return pd.read_csv(path, dtype=str, keep_default_na=False, na_filter=False)


def compare_csv(committed: Path, now: Path, tolerances: Tolerances, found: _Found) -> None:
    """Same columns; rows by position with equal keys (first column, text rule); each other cell
    by the numeric rule when both are numbers, else by the text rule."""
    name = committed.name
    try:
        c, n = _read_csv(committed), _read_csv(now)
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
        found.add(name, "", "", "a table", f"unreadable: {type(exc).__name__}: {exc}"[:200], "a table")
        return
    if list(c.columns) != list(n.columns):
        missing = [x for x in c.columns if x not in n.columns]
        extra = [x for x in n.columns if x not in c.columns]
        what = "; ".join(filter(None, [missing and f"missing {missing}", extra and f"new {extra}"]))
        found.add(name, "(header)", "", ", ".join(c.columns), ", ".join(n.columns),
                  f"same columns in the same order ({what or 'order differs'})")
    if len(c) != len(n):
        found.add(name, "(rows)", "", f"{len(c)} rows", f"{len(n)} rows", "same number of rows")
    if not len(c.columns):
        return
    key = c.columns[0]
    keys = list(c[key])
    labels = _row_labels(keys)
    columns = [col for col in c.columns if col in n.columns]
    entry = tolerances.for_file(name)
    for i in range(min(len(c), len(n))):
        row_key = keys[i]
        for col in columns:
            tol = tolerances.cell(name, col, row_key)
            if tol.ignore:
                continue
            cv, nv = c.at[i, col], n.at[i, col]
            found.cells += 1
            if cv == nv:
                continue
            a, b = _number(cv), _number(nv)
            if a is not None and b is not None and col != key:
                allowed = tol.allowed(a)
                if not _within(a, b, allowed):
                    found.add(name, labels[i], col, cv, nv, f"|Δ| <= {allowed:.3g}")
            else:
                why = compare_text(cv, nv, tol)
                if why is not None:
                    found.add(name, labels[i] if col != key else f"row {i + 1}", col, cv, nv, why)
    _stale(name, "rows", entry.rows, set(keys), found)
    _stale(name, "columns", entry.columns, set(c.columns), found)


def _stale(name: str, kind: str, overrides: Mapping[str, Override], present: set[str],
           found: _Found) -> None:
    for k in overrides:
        if k not in present:
            found.notes.append(f"tolerance entry files.{_quote(name)}.{kind}.{_quote(k)} matches "
                               f"nothing in the committed {name}")


def compare_parquet(committed: Path, now: Path, tolerances: Tolerances, found: _Found) -> None:
    """Same columns and rows; float columns within ``atol + rtol * max|committed column|``,
    int / bool / string columns exactly; per column the worst cell (case, step) is named."""
    name = committed.name
    try:
        c, n = pd.read_parquet(committed), pd.read_parquet(now)
    except Exception as exc:  # noqa: BLE001 - any unreadable file is one difference, not a crash
        found.add(name, "", "", "a parquet table", f"unreadable: {type(exc).__name__}: {exc}"[:200],
                  "readable")
        return
    if list(c.columns) != list(n.columns):
        found.add(name, "(header)", "", ", ".join(c.columns), ", ".join(n.columns),
                  "same columns in the same order")
    if len(c) != len(n):
        found.add(name, "(rows)", "", f"{len(c)} rows", f"{len(n)} rows", "same number of rows")
        return
    where = _parquet_rows(c)
    for col in [x for x in c.columns if x in n.columns]:
        tol = tolerances.cell(name, col)
        if tol.ignore:
            continue
        a, b = c[col], n[col]
        found.cells += len(a)
        if a.dtype.kind == "f" and b.dtype.kind in "fiu":
            x, y = a.to_numpy(float), b.to_numpy(float)
            finite = np.abs(x[np.isfinite(x)])
            scale = float(finite.max()) if finite.size else 0.0
            allowed = tol.allowed(0.0, scale)
            with np.errstate(invalid="ignore"):
                bad = ~((np.abs(y - x) <= allowed) | (np.isnan(x) & np.isnan(y)) | (x == y))
            if bad.any():
                d = np.where(bad, np.nan_to_num(np.abs(y - x), nan=np.inf), -1.0)
                i = int(np.argmax(d))
                found.add(name, f"{where[i]} (worst of {int(bad.sum())} cells)", col, _fmt(x[i]),
                          _fmt(y[i]), f"|Δ| <= {allowed:.3g} (scale {scale:.6g})")
        elif a.dtype != b.dtype:
            found.add(name, "(column type)", col, str(a.dtype), str(b.dtype), "the same type")
        else:
            same = (a.astype(object).to_numpy() == b.astype(object).to_numpy()) | \
                   (pd.isna(a).to_numpy() & pd.isna(b).to_numpy())
            if not same.all():
                i = int(np.flatnonzero(~same)[0])
                found.add(name, f"{where[i]} (first of {int((~same).sum())} cells)", col,
                          a.iloc[i], b.iloc[i], f"exact ({a.dtype})")


def _parquet_rows(df: pd.DataFrame) -> list[str]:
    """Each row's name: case and step where the frame has them, else its position."""
    if "case" in df.columns and "step" in df.columns:
        return [f"case {c}, step {s}" for c, s in zip(df["case"], df["step"])]
    return [f"row {i}" for i in range(len(df))]


def _comparable_formats() -> list[str]:
    """The image formats ``compare_images`` can read on this machine (PDF needs Ghostscript)."""
    from matplotlib.testing.compare import comparable_formats  # local: probes converters (compare_png)

    return comparable_formats()


def compare_png(committed: Path, now: Path, tolerances: Tolerances, found: _Found) -> float | None:
    """``compare_images(committed, now)`` on copies in a temporary directory (it writes a diff
    image beside the actual file); a difference when the RMS exceeds ``image_rms``. Returns the
    RMS (None when the images cannot be compared)."""
    name = committed.name
    limit = tolerances.image_rms_of(name)
    found.figures += 1
    if committed.read_bytes() == now.read_bytes():
        return 0.0  # the same bytes: the same image
    # local: matplotlib.testing.compare runs Ghostscript and Inkscape to probe for them when it
    # is imported (it fails where a sandbox forbids starting them); only a figure pays for it
    from matplotlib.testing.compare import compare_images  # local: see above
    from matplotlib.testing.exceptions import ImageComparisonFailure  # local: with it

    with tempfile.TemporaryDirectory(prefix="workbench-check-") as tmp:
        expected = Path(tmp) / f"committed{committed.suffix}"
        actual = Path(tmp) / f"now{now.suffix}"
        shutil.copyfile(committed, expected)
        shutil.copyfile(now, actual)
        try:
            res = compare_images(str(expected), str(actual), tol=0, in_decorator=True)
        except (ImageComparisonFailure, OSError, ValueError, SyntaxError) as exc:
            found.add(name, "", "", "an image", f"not comparable: {str(exc).splitlines()[0][:160]}",
                      f"rms <= {limit:g}")
            return None
    rms = 0.0 if res is None else float(res["rms"])
    if rms > limit:
        found.add(name, "", "(image)", "", f"rms {rms:.4g}", f"rms <= {limit:g}")
    return rms


def compare_exact(committed: Path, now: Path, found: _Found) -> None:
    """The exact text (bytes for a file that is not UTF-8); the first differing line is named."""
    name = committed.name
    found.files += 1
    a, b = committed.read_bytes(), now.read_bytes()
    if a == b:
        return
    try:
        la, lb = a.decode("utf-8").splitlines(), b.decode("utf-8").splitlines()
    except UnicodeDecodeError:
        found.add(name, "", "", f"{len(a)} bytes", f"{len(b)} bytes", "exact bytes")
        return
    i = next((k for k, (x, y) in enumerate(zip(la, lb)) if x != y), min(len(la), len(lb)))
    found.add(name, f"line {i + 1}", "", la[i] if i < len(la) else "(end of file)",
              lb[i] if i < len(lb) else "(end of file)", "exact text")


def _manifest(path: Path) -> dict[str, Any] | None:
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        return None
    return doc if isinstance(doc, dict) else None


def _lock(path: Path) -> dict[str, str]:
    """``name==version`` lines of a pip constraints file (names normalised as pip does,
    ``packaging.utils.canonicalize_name``: lower-case, ``-`` for runs of ``-_.``)."""
    out = {}
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except (OSError, UnicodeDecodeError):
        return out
    for line in lines:
        name, sep, version = line.split("#", 1)[0].strip().partition("==")
        if sep and name:
            out[canonicalize_name(name)] = version.strip()
    return out


def compare_versions(committed: Mapping[str, Any], now: Mapping[str, Any] | None,
                     committed_lock: Mapping[str, str] | None = None,
                     now_lock: Mapping[str, str] | None = None) -> pd.DataFrame:
    """workbench, Python and every library of either manifest, side by side, then the packages
    of the lock files that differ (reported only, never a failure)."""
    now = now or {}
    rows = [("workbench", committed.get("workbench"), now.get("workbench")),
            ("python", committed.get("python"), now.get("python"))]
    cp, np_ = committed.get("packages") or {}, now.get("packages") or {}
    rows += [(k, cp.get(k), np_.get(k)) for k in sorted(set(cp) | set(np_))]
    cl, nl = committed_lock or {}, now_lock or {}
    listed = {canonicalize_name(k) for k in set(cp) | set(np_)}
    rows += [(k, cl.get(k), nl.get(k)) for k in sorted(set(cl) | set(nl))
             if k not in listed and cl.get(k) != nl.get(k)]
    return pd.DataFrame([{"package": k, "committed": "-" if a is None else str(a),
                          "now": "-" if b is None else str(b), "same": a == b}
                         for k, a, b in rows], columns=list(VERSION_COLUMNS))


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def check_outputs(now: Path | str, committed: Path | str,
                  tolerances: Tolerances | None = None) -> CheckResult:
    """Compare the run in ``now`` with the committed one (module docstring for every rule).

    ``tolerances``: by default ``committed/tolerances.toml`` (a ToleranceError if it is missing
    or malformed). The files compared are those the committed ``manifest.json`` lists; one
    listed there and missing now, or listed now and not there, is a difference.
    """
    now, committed = Path(now), Path(committed)
    if tolerances is None:
        tolerances = Tolerances.load(committed / TOLERANCES_FILE)
    c_manifest = _manifest(committed / "manifest.json")
    if c_manifest is None:
        raise ValueError(f"{committed}: no readable manifest.json (not an output directory of "
                         "workbench reproduce)")
    n_manifest = _manifest(now / "manifest.json")
    found = _Found()
    c_files = sorted(f for f in (c_manifest.get("files") or {}) if f not in NOT_OUTPUTS)
    if n_manifest is None:
        found.add("manifest.json", "", "", "present", "missing or unreadable (the run did not finish)",
                  "present")
        n_files = [f for f in c_files if (now / f).is_file()]
    else:
        n_files = sorted(f for f in (n_manifest.get("files") or {}) if f not in NOT_OUTPUTS)
        found.files += 1
    for f in sorted(set(n_files) - set(c_files)):
        found.add(f, "", "", "not in the committed manifest", "new file", "the same files")
    identical = 0
    pdfs: list[str] = []
    rms: dict[str, float] = {}
    for f in c_files:
        if tolerances.ignores_file(f):
            found.notes.append(f"{f} not compared: {tolerances.for_file(f).own.reason}")
            continue
        cp, np_ = committed / f, now / f
        if f not in n_files or not np_.is_file():
            found.add(f, "", "", "present", "missing" if f not in n_files else
                      "listed in the manifest, absent", "the same files")
            continue
        if not cp.is_file():
            found.add(f, "", "", "listed in the committed manifest, absent", "present",
                      "the same files")
            continue
        c_hash, n_hash = _sha256(cp), _sha256(np_)
        identical += c_hash == n_hash
        listed = (c_manifest.get("files") or {}).get(f)
        if listed != c_hash:  # changed after the committed run wrote it
            found.add(f, "(bytes)", "", f"sha256 {str(listed)[:16]}... (committed manifest)",
                      f"the committed file's sha256 is {c_hash[:16]}...",
                      "the bytes the committed manifest lists")
        suffix = cp.suffix.lower()
        if suffix == ".csv":
            compare_csv(cp, np_, tolerances, found)
        elif suffix == ".parquet":
            compare_parquet(cp, np_, tolerances, found)
        elif suffix == ".png":
            r = compare_png(cp, np_, tolerances, found)
            if r is not None:
                rms[f] = r
        elif suffix == ".pdf":
            if "pdf" in _comparable_formats():
                r = compare_png(cp, np_, tolerances, found)
                if r is not None:
                    rms[f] = r
            else:
                pdfs.append(f)
        else:
            compare_exact(cp, np_, found)
    for f in pdfs:
        twin = f[:-4] + ".png"
        if twin not in c_files:
            found.add(f, "", "", "a figure", "cannot be compared: no PNG twin and this machine "
                      "cannot convert PDF", "rms")
    if pdfs:
        found.notes.append(f"{len(pdfs)} PDFs compared through their PNG twin (this machine cannot "
                           "convert PDF for compare_images: Ghostscript is not installed)")
    if rms and max(rms.values()) == 0:
        found.notes.append(f"every figure compared ({len(rms)}) is pixel-identical")
    elif rms:
        worst = max(rms, key=rms.get)
        found.notes.append(f"largest figure RMS {rms[worst]:.3g} ({worst}); tolerance "
                           f"{tolerances.image_rms:g} unless the file's entry says otherwise")
    found.notes.append(f"{identical} of {len(c_files)} files byte-identical")
    versions = compare_versions(c_manifest, n_manifest, _lock(committed / LOCK_FILE),
                                _lock(now / LOCK_FILE))
    if not versions["same"].all():
        found.notes.append("versions differ: " + ", ".join(
            f"{r.package} {r.committed} -> {r.now}" for r in versions.itertuples() if not r.same)
            + " (reported, not a failure)")
    return CheckResult(differences=pd.DataFrame(found.rows, columns=list(DIFFERENCE_COLUMNS)),
                       versions=versions, cells=found.cells, figures=found.figures,
                       files=found.files, notes=tuple(found.notes), tolerances=tolerances.source)


__all__ = ["CheckResult", "DIFFERENCE_COLUMNS", "NOT_OUTPUTS", "TOLERANCES_FILE", "ToleranceError",
           "Tolerances", "VERSION_COLUMNS", "check_outputs", "compare_text"]
