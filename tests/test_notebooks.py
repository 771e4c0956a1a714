"""Every notebook executes top to bottom (nbclient), and its stored outputs are not stale.

The notebooks are committed *with* their outputs (plots show on a code host without running
anything; ``python scripts/run_notebooks.py`` refreshes them). Each one is executed here exactly
as that script does it: a kernel that imports this checkout's ``workbench``, study results read
from one session-wide scratch directory (``WORKBENCH_RESULTS``), so a quick study that one
notebook runs is reused by the next and nothing is written into the repository's ``results/``.
The same execution then serves the staleness check: the key numbers the stored notebook printed
(the cell tagged ``key-numbers``) must match the fresh ones.
"""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")

ROOT = Path(__file__).resolve().parent.parent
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
    """One study-results directory for the whole session, shared by the xdist workers: a quick
    study one notebook ran is found by the next whichever worker runs it (a study's table is
    used only once complete, ``workbench.studies.stored``)."""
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


def _close(a, b) -> bool:
    if isinstance(a, float) or isinstance(b, float):
        return math.isclose(float(a), float(b), rel_tol=1e-4, abs_tol=1e-12)
    return a == b


#: The order the notebooks execute in here: the longest first (``pytest --durations``: 15-27 s
#: each for the first three), so that none starts last on one worker while the other idles, and
#: the two that read the quick Monte Carlo study (table3 and conservatism) far apart, so that the
#: second finds it computed instead of computing it at the same time.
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
