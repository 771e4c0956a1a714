"""Every notebook executes top to bottom (nbclient), reading study results from a scratch directory.

The notebooks find stored study results through ``WORKBENCH_RESULTS``; here it points at one
session-wide temporary directory, so a quick study that one notebook runs is reused by the next
and nothing is written into the repository's ``results/``.
"""

from __future__ import annotations

from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")

NOTEBOOKS = Path(__file__).resolve().parent.parent / "notebooks"
EXPECTED = ("table1_rpi_extents", "table2_conditioning", "table3_attitude_tracking",
            "certificate_conservatism", "ablations", "nonlinear_guarantee")


@pytest.fixture(scope="session")
def results_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("notebook_results")


def test_the_notebooks_exist():
    assert sorted(p.stem for p in NOTEBOOKS.glob("*.ipynb")) == sorted(EXPECTED)


@pytest.mark.slow
@pytest.mark.parametrize("name", EXPECTED)
def test_notebook_executes(name, results_dir, monkeypatch):
    path = NOTEBOOKS / f"{name}.ipynb"
    if not path.exists():
        pytest.fail(f"{path} is missing")
    monkeypatch.setenv("WORKBENCH_RESULTS", str(results_dir))
    # CI exports MPLBACKEND=Agg; the kernel needs the inline backend to emit the figures
    monkeypatch.setenv("MPLBACKEND", "module://matplotlib_inline.backend_inline")
    nb = nbformat.read(path, as_version=4)
    # a hang guard, not a timing assertion
    client = nbclient.NotebookClient(nb, timeout=300, kernel_name="python3",
                                     resources={"metadata": {"path": str(NOTEBOOKS)}})
    client.execute()
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])
              if o.get("output_type") == "error"]
    assert not errors
    shown = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])]
    assert any("image/png" in o.get("data", {}) for o in shown), "every notebook plots something"
