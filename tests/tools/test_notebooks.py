"""Every notebook executes top to bottom (nbclient), and its stored outputs are not stale.

The notebooks are committed *with* their outputs (plots show on a code host without running
anything; ``python scripts/run_notebooks.py`` refreshes them). Each one is executed here exactly
as that script does it: a kernel that imports this checkout's ``workbench`` and reads the
committed outputs (``paper_figures/`` of ``workbench reproduce``, ``studies/results/`` of the full
studies); no notebook recomputes them. The same execution then serves the staleness check: the
key numbers the stored notebook printed (the cell tagged ``key-numbers``) must match the fresh
ones. The Table III the notebook shows is compared with the committed CSV cell for cell.

The stored outputs follow the precision policy (``scripts/run_notebooks.py``): floats
shown with 6 significant digits, PNGs without the matplotlib version, no timings, so that
re-executing a notebook on the machine that wrote it gives a byte-identical file.
"""

from __future__ import annotations

import base64
import importlib.util
import json
import math
import re
from html.parser import HTMLParser
from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")

ROOT = Path(__file__).resolve().parents[2]
NOTEBOOKS = ROOT / "notebooks"
_spec = importlib.util.spec_from_file_location("run_notebooks", ROOT / "scripts" / "run_notebooks.py")
run_notebooks = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(run_notebooks)
EXPECTED = run_notebooks.ORDER


def _images(nb) -> int:
    return sum("image/png" in o.get("data", {}) for c in nb.cells if c.cell_type == "code"
               for o in c.get("outputs", []))


@pytest.fixture(scope="session")
def results_dir(session_dir):
    """A scratch ``WORKBENCH_RESULTS`` for the kernels (the notebooks read committed tables;
    anything a cell wrote would land here, not in the repository's ``results/``)."""
    path = session_dir / "notebook_results"
    path.mkdir(exist_ok=True)
    return path


def test_the_notebooks_exist():
    assert sorted(p.stem for p in NOTEBOOKS.glob("*.ipynb")) == sorted(EXPECTED)


@pytest.mark.parametrize("name", EXPECTED)
def test_notebook_is_stored_with_its_outputs(name):
    nb = nbformat.read(NOTEBOOKS / f"{name}.ipynb", as_version=4)
    assert _images(nb) >= 1, "store the notebook with its outputs: python scripts/run_notebooks.py"
    assert run_notebooks.key_numbers(nb), "the key-numbers cell has no stored output"
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])
              if o.get("output_type") == "error"]
    assert not errors


class _HTMLTable(HTMLParser):
    """The cells of the first <table> of an HTML text: header row and body rows, as text
    (character references resolved), the index column included."""

    def __init__(self):
        super().__init__(convert_charrefs=True)
        self.rows: list[list[str]] = []
        self._cell: list[str] | None = None
        self._depth = 0

    def handle_starttag(self, tag, attrs):
        if tag == "table":
            self._depth += 1
        elif tag == "tr" and self._depth == 1:
            self.rows.append([])
        elif tag in ("td", "th") and self._depth == 1:
            self._cell = []

    def handle_endtag(self, tag):
        if tag == "table":
            self._depth -= 1
        elif tag in ("td", "th") and self._cell is not None:
            self.rows[-1].append("".join(self._cell).strip())
            self._cell = None

    def handle_data(self, data):
        if self._cell is not None:
            self._cell.append(data)


def _displayed_table(name: str, tag: str) -> list[list[str]]:
    """The table the stored notebook displays in its cell tagged ``tag`` (exactly one cell)."""
    nb = nbformat.read(NOTEBOOKS / f"{name}.ipynb", as_version=4)
    cells = [c for c in nb.cells if tag in c.get("metadata", {}).get("tags", [])]
    assert len(cells) == 1, f"{name}: one cell tagged {tag!r}"
    html = ["".join(o["data"]["text/html"]) for o in cells[0].get("outputs", [])
            if "text/html" in o.get("data", {})]
    assert len(html) == 1, f"{name}: the {tag!r} cell displays one table"
    parser = _HTMLTable()
    parser.feed(html[0])
    return parser.rows


def test_the_table_iii_notebook_displays_the_committed_table_iii():
    """One Table III: what table3_attitude_tracking shows is, cell for cell, the CSV
    ``workbench reproduce`` committed (certified tube active), not a recomputation. Numbers
    are shown with the table writer's 6 significant digits, so the texts are equal; an empty
    CSV cell is pandas' NaN."""
    import csv

    committed = ROOT / "paper_figures" / "table_iii__attitude_tracking_and_control_effort.csv"
    with committed.open(encoding="utf-8", newline="") as fh:
        header, *body = list(csv.reader(fh))
    rows = _displayed_table("table3_attitude_tracking", "table-iii")
    shown_header, shown_body = rows[0], rows[1:]
    assert shown_header == [""] + header  # the first column is the frame's index
    assert len(shown_body) == len(body)
    for i, (shown, want) in enumerate(zip(shown_body, body)):
        assert shown[0] == str(i)
        for col, got, exp in zip(header, shown[1:], want):
            assert got == (exp if exp != "" else "NaN"), f"row {i} ({want[0]}), column {col!r}"
    # the table is the one with the certified tube active: tube and nominal differ under the
    # same delays, as reproduce reports it
    roll = dict(zip(header, body[0]))
    assert roll["metric"] == "rms roll (rad)"
    assert float(roll["wb tube random"]) != float(roll["wb nominal same d_k"])


#: Calls that recompute what a committed output already holds: ``workbench reproduce``
#: (cases, Table I/II/III, ablation) or a study (``load_or_run``, ``execute``, ``run_study``).
_RECOMPUTE = re.compile(r"\b(load_or_run|run_study|execute|run_cases|paper_cases|table1|table3|"
                        r"diagnostics_table|ablation|ablation_variants|run_sweep)\(")


@pytest.mark.parametrize("name", EXPECTED)
def test_notebook_opens_with_what_it_shows_and_the_command_for_its_data(name):
    """The first cell is markdown saying what the notebook shows and giving, in a bash block,
    the command that writes the data it reads; no cell recomputes a study or the main job."""
    nb = nbformat.read(NOTEBOOKS / f"{name}.ipynb", as_version=4)
    first = nb.cells[0]
    assert first.cell_type == "markdown" and "**What it shows.**" in first.source
    block = re.search(r"```bash\n(.*?)```", first.source, re.S)
    assert block, f"{name}: the first cell gives the command in a ```bash block"
    assert "workbench reproduce" in block.group(1) or "scripts/compute_study_results.py" in block.group(1)
    code = "\n".join(c.source for c in nb.cells if c.cell_type == "code")
    assert not _RECOMPUTE.findall(code), f"{name}: recomputes {_RECOMPUTE.findall(code)}"


def _close(a, b) -> bool:
    if isinstance(a, float) or isinstance(b, float):
        return math.isclose(float(a), float(b), rel_tol=1e-4, abs_tol=1e-12)
    return a == b


#: The order the notebooks execute in here: the longest first (nonlinear_guarantee runs its own
#: 1020-run nonlinear Monte Carlo; the others only read committed tables), so that none starts
#: last on one worker while the other idles.
BY_COST = ("nonlinear_guarantee", "table3_attitude_tracking", "certified_delay", "ablations",
           "table1_rpi_extents", "table2_conditioning", "certificate_conservatism")


def test_every_notebook_is_executed():
    assert sorted(BY_COST) == sorted(EXPECTED)


@pytest.mark.slow
@pytest.mark.parametrize("name", BY_COST)
def test_notebook_executes_and_its_stored_numbers_are_current(name, results_dir):
    path = NOTEBOOKS / f"{name}.ipynb"
    stored = run_notebooks.key_numbers(nbformat.read(path, as_version=4))
    nb = run_notebooks.execute(path, results_dir)
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])
              if o.get("output_type") == "error"]
    assert not errors
    assert _images(nb) >= 1, "every notebook plots something"
    fresh = run_notebooks.key_numbers(nb)
    assert fresh, "the key-numbers cell printed nothing"
    stale = {k: (stored.get(k) if stored else None, v) for k, v in fresh.items()
             if not stored or k not in stored or not _close(stored[k], v)}
    assert not stale, (f"{name}: stored outputs are stale (stored, fresh): {stale}; "
                       "rerun python scripts/run_notebooks.py and commit the notebooks")


#: The cheapest notebook (about 4 s an execution): the one the byte-identity test runs twice.
CHEAPEST = "table1_rpi_extents"
_NUMBER_CELL = re.compile(r"<td>\s*(-?(?:\d+\.\d*|\d*\.\d+|\d+)(?:e[-+]?\d+)?)\s*</td>")


def _significant_digits(token: str) -> int:
    mantissa = token.lstrip("-").split("e")[0].replace(".", "").lstrip("0")
    return len(mantissa)


@pytest.mark.parametrize("name", EXPECTED)
def test_stored_outputs_follow_the_precision_policy(name):
    """What the start-up and ``normalize`` of run_notebooks.py guarantee, read from the stored
    file: every float in a table has at most 6 significant digits (and the key numbers are
    printed with 6), no figure carries the matplotlib version (a PNG 'Software' text chunk), no
    Python patch version, no timing."""
    from workbench.precision import SIGNIFICANT_DIGITS

    assert run_notebooks.SIGNIFICANT_DIGITS == SIGNIFICANT_DIGITS
    raw = json.loads((NOTEBOOKS / f"{name}.ipynb").read_text(encoding="utf-8"))
    keys = [c for c in raw["cells"] if run_notebooks.KEY_TAG in c.get("metadata", {}).get("tags", [])]
    assert len(keys) == 1 and f".{SIGNIFICANT_DIGITS}g" in "".join(keys[0]["source"]), \
        "the key-numbers cell prints its floats with the policy's significant digits"
    assert "version" not in raw["metadata"].get("language_info", {})
    for i, cell in enumerate(raw["cells"]):
        assert "execution" not in cell.get("metadata", {}), f"cell {i}: execution timing stored"
        for o in cell.get("outputs", []):
            data = o.get("data", {})
            html = "".join(data.get("text/html", ""))
            long = [t for t in _NUMBER_CELL.findall(html)
                    if ("." in t or "e" in t) and _significant_digits(t) > run_notebooks.SIGNIFICANT_DIGITS]
            assert not long, f"cell {i}: more than 6 significant digits in a table: {long[:5]}"
            if "image/png" in data:
                png = base64.b64decode("".join(data["image/png"]))
                assert b"Software" not in png and b"Matplotlib version" not in png, f"cell {i}"


def _differing_cells(a: bytes, b: bytes) -> list[int]:
    ca, cb = json.loads(a)["cells"], json.loads(b)["cells"]
    return [i for i, (x, y) in enumerate(zip(ca, cb)) if x != y] + (
        ["cell count"] if len(ca) != len(cb) else [])


@pytest.mark.slow
def test_reexecuting_a_notebook_twice_gives_byte_identical_files(tmp_path):
    """The cheapest notebook executed twice in a row, each time exactly as
    ``python scripts/run_notebooks.py NAME`` does it (fresh kernel, start-up, a fresh scratch
    results directory, normalize, nbformat.write): the two files are byte-identical, and their
    key numbers equal the stored notebook's within the staleness tolerance (1e-4 relative)."""
    source = NOTEBOOKS / f"{CHEAPEST}.ipynb"
    files = []
    for run in ("first", "second"):
        out = tmp_path / run
        out.mkdir()
        (written,) = run_notebooks.run([source], out_dir=out)
        files.append(written.read_bytes())
    first, second = files
    assert first == second, (f"{CHEAPEST}: two executions in a row differ in cells "
                             f"{_differing_cells(first, second)}")
    fresh = run_notebooks.key_numbers(nbformat.reads(first.decode("utf-8"), as_version=4))
    stored = run_notebooks.key_numbers(nbformat.read(source, as_version=4))
    assert fresh and stored
    assert fresh.keys() == stored.keys()
    stale = {k: (stored[k], v) for k, v in fresh.items() if not _close(stored[k], v)}
    assert not stale, f"{CHEAPEST}: stored key numbers are stale (stored, fresh): {stale}"
