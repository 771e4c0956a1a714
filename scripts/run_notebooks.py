"""Execute the notebooks of ``notebooks/`` and store them *with* their outputs.

Usage: ``python scripts/run_notebooks.py [NAME ...]`` (needs the ``notebooks`` or ``test``
extra). Each notebook runs in a fresh kernel that imports this checkout's ``workbench`` and reads
study results from one empty scratch directory (``WORKBENCH_RESULTS``), exactly as
``tests/test_notebooks.py`` runs them in CI, so the stored outputs are what CI reproduces; that
test fails when the stored key numbers (the cell tagged ``key-numbers``) no longer match.
Run this after any change that moves a number a notebook shows, and commit the notebooks.
"""

from __future__ import annotations

import json
import os
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
NOTEBOOKS = ROOT / "notebooks"
KEY_TAG = "key-numbers"
#: The order CI executes them in (a quick study one notebook runs is reused by the next).
ORDER = ("table1_rpi_extents", "table2_conditioning", "table3_attitude_tracking",
         "certificate_conservatism", "ablations", "certified_delay", "nonlinear_guarantee")


def kernel_env(results_dir: Path) -> dict[str, str]:
    """Environment of the kernel: this checkout first on sys.path, inline figures, scratch results."""
    path = os.pathsep.join(p for p in (str(ROOT), os.environ.get("PYTHONPATH", "")) if p)
    return {"PYTHONPATH": path, "WORKBENCH_RESULTS": str(results_dir),
            # CI exports MPLBACKEND=Agg; the kernel needs the inline backend to emit the figures
            "MPLBACKEND": "module://matplotlib_inline.backend_inline",
            "OPENBLAS_NUM_THREADS": os.environ.get("OPENBLAS_NUM_THREADS", "1")}


def execute(path: Path, results_dir: Path, timeout: int = 600):
    """The notebook at ``path`` executed top to bottom (an nbformat node; the file is untouched)."""
    import nbclient
    import nbformat

    nb = nbformat.read(path, as_version=4)
    saved = {k: os.environ.get(k) for k in kernel_env(results_dir)}
    os.environ.update(kernel_env(results_dir))  # the kernel inherits this process's environment
    try:
        # timeout: a hang guard, not a timing assertion
        client = nbclient.NotebookClient(nb, timeout=timeout, kernel_name="python3",
                                         record_timing=False,
                                         resources={"metadata": {"path": str(NOTEBOOKS)}})
        client.execute()
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
    return nb


def key_numbers(nb) -> dict | None:
    """The JSON printed by the cell tagged ``key-numbers`` (None when it has no output)."""
    for cell in nb.cells:
        if KEY_TAG in cell.get("metadata", {}).get("tags", []):
            text = "".join(o.get("text", "") for o in cell.get("outputs", [])
                           if o.get("output_type") == "stream" and o.get("name") == "stdout")
            return json.loads(text) if text.strip() else None
    return None


def scrub(nb, text: str, replacement: str) -> None:
    """Replace a machine-specific path (the scratch directory) in every stored text output."""
    for cell in nb.cells:
        for o in cell.get("outputs", []):
            if "text" in o:
                o["text"] = o["text"].replace(text, replacement)
            for mime, v in o.get("data", {}).items():
                if mime.startswith("text/") and isinstance(v, str):
                    o["data"][mime] = v.replace(text, replacement)


def main(names: list[str]) -> int:
    import nbformat

    paths = [NOTEBOOKS / f"{n}.ipynb" for n in (names or ORDER)]
    with tempfile.TemporaryDirectory(prefix="notebook_results_") as tmp:
        for path in paths:
            nb = execute(path, Path(tmp))
            nb.metadata.pop("widgets", None)
            scrub(nb, tmp, "$WORKBENCH_RESULTS")
            nbformat.write(nb, path)
            print(f"{path.relative_to(ROOT)}: {json.dumps(key_numbers(nb), sort_keys=True)}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
