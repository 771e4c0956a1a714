"""``workbench reproduce --check``: the comparison of a finished run with the committed outputs.

Fast: no reproduce run. Each test copies the committed ``paper_figures`` twice into tmp_path
(``committed`` and ``now``), edits ``now`` (or the tolerances), and runs ``--check --from now
--against committed``. The cells edited are found in the files, not hard-coded, so that the
tests hold whatever the committed content is.
"""

from __future__ import annotations

import json
import math
import re
import shutil
from pathlib import Path

import pandas as pd
import pytest
from PIL import Image, ImageDraw

from workbench.cli import main
from workbench.paper.check import (NUMBER, TOLERANCES_FILE, Cell, Tolerances, ToleranceError,
                                   check_outputs, compare_text)

COMMITTED = Path(__file__).resolve().parents[2] / "paper_figures"
TOL = Tolerances.load(COMMITTED / TOLERANCES_FILE)


def _manifest_files(d: Path) -> list[str]:
    return sorted(json.loads((d / "manifest.json").read_text())["files"])


@pytest.fixture()
def dirs(tmp_path: Path) -> tuple[Path, Path]:
    """(committed, now): two copies of the committed outputs with their tolerance file."""
    out = []
    for name in ("committed", "now"):
        d = tmp_path / name
        d.mkdir()
        for f in [*_manifest_files(COMMITTED), "manifest.json", TOLERANCES_FILE]:
            shutil.copyfile(COMMITTED / f, d / f)
        out.append(d)
    return out[0], out[1]


def _check(now: Path, committed: Path, *extra: str, fmt: str = "json") -> int:
    return main(["reproduce", "--check", "--from", str(now), "--against", str(committed),
                 "--format", fmt, *extra])


def _json(capsys) -> dict:
    return json.loads(capsys.readouterr().out)


def _read(path: Path) -> pd.DataFrame:
    return pd.read_csv(path, dtype=str, keep_default_na=False, na_filter=False)


def _write(df: pd.DataFrame, path: Path) -> None:
    df.to_csv(path, index=False, lineterminator="\n")


def _is_number(s: str) -> bool:
    return bool(NUMBER.fullmatch(s.strip()))


def _numeric_cell(d: Path, *, file: str | None = None, row: str | None = None,
                  not_row: str | None = None) -> tuple[str, int, str, float]:
    """(file, row index, column, value) of a nonzero numeric non-key cell under the default
    tolerances (or in ``row`` of ``file``)."""
    files = [file] if file else [f for f in _manifest_files(d) if f.endswith(".csv")]
    for f in files:
        df = _read(d / f)
        key = df.columns[0]
        for i, k in enumerate(df[key]):
            if (row is not None and k != row) or (not_row is not None and k == not_row):
                continue
            for col in df.columns[1:]:
                tol = TOL.cell(f, col, k)
                if row is None and (tol.ignore, tol.rtol, tol.atol) != (False, TOL.rtol, TOL.atol):
                    continue
                s = df.at[i, col]
                if _is_number(s) and math.isfinite(float(s)) and abs(float(s)) > 1e-3:
                    return f, i, col, float(s)
    raise AssertionError(f"no numeric cell found (file {file}, row {row})")


def _edit(d: Path, file: str, i: int, col: str, value: float) -> str:
    df = _read(d / file)
    df.at[i, col] = repr(value)
    _write(df, d / file)
    return df.iloc[i, 0]


def test_the_committed_outputs_reproduce_themselves(dirs, capsys):
    committed, now = dirs
    assert _check(now, committed, fmt="table") == 0
    out = capsys.readouterr().out
    assert "reproduces within the tolerances of" in out and "cells," in out
    assert "library versions" in out


def test_a_csv_number_beyond_its_tolerance_fails_naming_file_row_column(dirs, capsys):
    committed, now = dirs
    f, i, col, v = _numeric_cell(now)
    key = _edit(now, f, i, col, v * (1 + 1e-3))
    assert _check(now, committed, fmt="table") == 1
    out = capsys.readouterr().out
    assert f in out and key in out and col in out
    assert "1 difference beyond tolerance" in out


def test_a_csv_number_within_its_tolerance_passes(dirs, capsys):
    committed, now = dirs
    f, i, col, v = _numeric_cell(now)
    _edit(now, f, i, col, v * (1 + 1e-6))  # the default rtol is 2e-5
    assert _check(now, committed) == 0
    assert _json(capsys)["ok"] is True


def _text_cell_with_a_number(d: Path) -> tuple[str, int, str, str, str]:
    """(file, row index, column, cell, the first decimal number in it) of a text cell."""
    for f in [f for f in _manifest_files(d) if f.endswith(".csv")]:
        df = _read(d / f)
        for i, k in enumerate(df[df.columns[0]]):
            for col in df.columns[1:]:
                s = df.at[i, col]
                if TOL.cell(f, col, k).ignore or _is_number(s):
                    continue
                tokens = [t for t in NUMBER.findall(s) if "." in t]
                if tokens:
                    return f, i, col, s, tokens[0]
    raise AssertionError("no text cell embeds a decimal number")


def test_a_number_inside_a_text_cell_beyond_tolerance_is_caught(dirs, capsys):
    committed, now = dirs
    f, i, col, text, token = _text_cell_with_a_number(now)
    v = float(token)
    new = f"{10 * v + (1 if v >= 0 else -1):g}"  # at least 1 away, whatever v is
    edited = NUMBER.sub(lambda m: new if m.group(0) == token else m.group(0), text, count=0)
    assert NUMBER.split(edited) == NUMBER.split(text)  # the text around the numbers is kept
    df = _read(now / f)
    df.at[i, col] = edited
    _write(df, now / f)
    assert _check(now, committed) == 1
    (diff,) = _json(capsys)["differences"]
    assert (diff["file"], diff["column"], diff["now"]) == (f, col, edited)
    assert token in diff["tolerance"]


def test_text_rule():
    tol = Cell(rtol=2e-5, atol=1e-9)
    assert compare_text("max deviation 6.4e-12 over 76 steps", "max deviation 6.7e-12 over 76 steps", tol) is None
    assert compare_text("gives 23.5 %", "gives 23.6 %", tol) is None  # one unit of the last digit
    assert compare_text("gives 23.5 %", "gives 23.7 %", tol) is not None
    assert compare_text("76 steps", "77 steps", tol) is not None  # an integer is not rounded
    assert compare_text("tube 'mrpi-eps'", "tube 'lmi-trace'", tol) == "equal text"
    assert compare_text("d = -1.8e-11", "d = 6e-14", tol) is None  # zero up to round-off


def _relinearised_override() -> tuple[str, str, float]:
    """(file, row key, rtol) of the committed per-row entry that widens a tolerance."""
    for f, entry in TOL.files.items():
        for key, o in entry.rows.items():
            if o.rtol is not None and o.rtol > TOL.rtol:
                return f, key, o.rtol
    raise AssertionError("tolerances.toml has no per-row entry widening rtol")


def test_a_per_row_override_is_honoured(dirs, capsys):
    committed, now = dirs
    f, key, rtol = _relinearised_override()
    assert "u_k-1" in key and rtol >= 1e-3
    _, i, col, v = _numeric_cell(now, file=f, row=key)
    _edit(now, f, i, col, v * (1 + 1e-3))
    assert _check(now, committed) == 0, capsys.readouterr().out
    capsys.readouterr()
    _, j, col2, w = _numeric_cell(now, file=f, not_row=key)
    other = _edit(now, f, j, col2, w * (1 + 1e-3))
    assert _check(now, committed) == 1
    (diff,) = _json(capsys)["differences"]
    assert (diff["file"], diff["row"], diff["column"]) == (f, other, col2)


def test_a_png_with_a_drawn_rectangle_fails_naming_the_figure(dirs, capsys):
    committed, now = dirs
    png = next(f for f in _manifest_files(now) if f.endswith(".png"))
    with Image.open(now / png) as im:
        im.load()
        edited = im.copy()
    ImageDraw.Draw(edited).rectangle([200, 200, 212, 212], outline="red", width=2)
    edited.save(now / png)
    assert _check(now, committed) == 1
    (diff,) = _json(capsys)["differences"]
    assert diff["file"] == png and diff["now"].startswith("rms ")


def test_a_parquet_cell_beyond_tolerance_is_named(dirs, capsys):
    committed, now = dirs
    path = now / "trajectories.parquet"
    df = pd.read_parquet(path)
    col = next(c for c in df.columns if df[c].dtype.kind == "f" and df[c].abs().max() > 0)
    i = len(df) // 2
    df.loc[i, col] += 1e-2 * df[col].abs().max()
    df.to_parquet(path, index=False)
    assert _check(now, committed) == 1
    (diff,) = _json(capsys)["differences"]
    assert diff["file"] == "trajectories.parquet" and diff["column"] == col
    assert f"case {df.at[i, 'case']}, step {df.at[i, 'step']}" in diff["row"]


def test_a_missing_file_is_named(dirs, capsys):
    committed, now = dirs
    gone = next(f for f in _manifest_files(now) if f.endswith(".png"))
    (now / gone).unlink()
    assert _check(now, committed) == 1
    diffs = _json(capsys)["differences"]
    assert [d["file"] for d in diffs] == [gone] and "absent" in diffs[0]["now"]


def test_a_file_new_in_the_manifest_is_a_difference(dirs, capsys):
    committed, now = dirs
    manifest = json.loads((now / "manifest.json").read_text())
    manifest["files"]["extra.csv"] = "0" * 64
    (now / "manifest.json").write_text(json.dumps(manifest))
    assert _check(now, committed) == 1
    (diff,) = _json(capsys)["differences"]
    assert diff["file"] == "extra.csv" and diff["now"] == "new file"


@pytest.mark.parametrize("text,key", [
    ('[default]\nrtol = "big"\natol = 0\nimage_rms = 0.1\n', "default.rtol"),
    ("[default]\nrtol = 1e-5\natol = 0\n", "default.image_rms"),
    ("[default]\nrtol = 1e-5\natol = 0\nimage_rms = 0.1\n"
     '[files."run.csv".rows.out_dir]\nignore = true\n', 'files."run.csv".rows.out_dir.reason'),
    ("[default]\nrtol = 1e-5\natol = 0\nimage_rms = 0.1\n"
     '[files."run.csv".columns.value]\nrtl = 1\nreason = "x"\n', 'files."run.csv".columns.value.rtl'),
    ("[default]\nrtol = 1e-5\natol = 0\nimage_rms = -1\n", "default.image_rms"),
])
def test_a_malformed_tolerance_file_names_the_key(dirs, capsys, text, key):
    committed, now = dirs
    (committed / TOLERANCES_FILE).write_text(text)
    assert _check(now, committed) == 2
    err = capsys.readouterr().err
    assert key in err and len(err.strip().splitlines()) == 1
    with pytest.raises(ToleranceError, match=re.escape(key)):
        Tolerances.load(committed / TOLERANCES_FILE)


def test_a_different_package_version_is_reported_not_failed(dirs, capsys):
    committed, now = dirs
    manifest = json.loads((now / "manifest.json").read_text())
    manifest["packages"]["numpy"] = "0.0.0+test"
    (now / "manifest.json").write_text(json.dumps(manifest))
    assert _check(now, committed, fmt="table") == 0
    out = capsys.readouterr().out
    assert "0.0.0+test" in out and "numpy" in out and "reproduces within" in out
    result = check_outputs(now, committed)
    row = result.versions.set_index("package").loc["numpy"]
    assert (row["now"], bool(row["same"])) == ("0.0.0+test", False) and result.ok


def test_usage_errors_are_one_line(dirs, tmp_path, capsys):
    committed, now = dirs
    assert main(["reproduce", "--from", str(now)]) == 2
    assert "--from: only with --check" in capsys.readouterr().err
    assert main(["reproduce", "--check", "--from", str(now), "--against", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "has no manifest.json" in err and len(err.strip().splitlines()) == 1


def test_the_lock_file_is_reported_in_the_versions_not_compared(dirs, capsys):
    committed, now = dirs
    (committed / "requirements-lock.txt").write_text("# Python 3.11.7\nosqp==1.0.0\nscs==3.2.0\n")
    (now / "requirements-lock.txt").write_text("# Python 3.11.7\nosqp==1.0.1\nscs==3.2.0\n")
    manifest = json.loads((now / "manifest.json").read_text())
    manifest["files"]["requirements-lock.txt"] = "0" * 64  # listed now, not in the committed one
    (now / "manifest.json").write_text(json.dumps(manifest))
    assert _check(now, committed) == 0
    doc = _json(capsys)
    versions = {v["package"]: v for v in doc["versions"]}
    assert versions["osqp"]["committed"] == "1.0.0" and versions["osqp"]["now"] == "1.0.1"
    assert "scs" not in versions  # a lock-only package is listed only when it differs


@pytest.mark.parametrize("code", [0, 1])
def test_check_reruns_into_a_temporary_directory_and_a_failed_rerun_fails(dirs, monkeypatch,
                                                                         capsys, code):
    import workbench.paper.reproduce as rp  # to replace the full run by a copy

    committed, now = dirs
    seen = []

    def fake(scenario, out_dir, fmt="table", **kw):
        seen.append(Path(out_dir))
        for f in [*_manifest_files(now), "manifest.json"]:
            shutil.copyfile(now / f, Path(out_dir) / f)
        return code

    monkeypatch.setattr(rp, "reproduce", fake)
    assert main(["reproduce", "--check", "--against", str(committed)]) == code
    out = capsys.readouterr().out
    assert seen and not seen[0].exists()  # a fresh directory, removed afterwards
    assert "reproduces within the tolerances" in out
    assert ("the rerun failed" in out) == bool(code)


def test_check_reruns_quietly_and_names_a_failing_part(dirs, monkeypatch, capsys):
    """The rerun's tables are not printed (the files are what is compared) and it draws no
    progress bar; a failing part's own line on stderr stays visible, and the Run table's
    "failed parts" is repeated on one line."""
    import sys

    import workbench.paper.reproduce as rp  # to replace the full run by a copy

    committed, now = dirs
    seen = {}

    def fake(scenario, out_dir, fmt="table", *, stream=None, progress=True, **kw):
        seen["progress"] = progress
        for f in [*_manifest_files(now), "manifest.json"]:
            shutil.copyfile(now / f, Path(out_dir) / f)
        print("A RERUN TABLE", file=stream or sys.stdout)
        print("# reproduce: figures failed: RuntimeError: boom", file=sys.stderr)
        run = _read(Path(out_dir) / "run.csv")
        run.loc[run["item"] == "failed parts", "value"] = "figures"
        _write(run, Path(out_dir) / "run.csv")
        return 1

    monkeypatch.setattr(rp, "reproduce", fake)
    assert main(["reproduce", "--check", "--against", str(committed)]) == 1
    captured = capsys.readouterr()
    assert seen == {"progress": False}
    assert "A RERUN TABLE" not in captured.out + captured.err
    assert "# reproduce: figures failed: RuntimeError: boom" in captured.err
    assert "# reproduce --check: the rerun's failed parts: figures" in captured.err
    assert "the rerun failed" in captured.out
