"""Execute the notebooks of ``notebooks/`` and store them *with* their outputs.

Usage: ``python scripts/run_notebooks.py [NAME ...]`` (needs the ``notebooks`` or ``test``
extra). Each notebook runs in a fresh kernel that imports this checkout's ``workbench``, exactly
as ``tests/tools/test_notebooks.py`` runs them in CI, so the stored outputs are what CI reproduces; that
test fails when the stored key numbers (the cell tagged ``key-numbers``) no longer match.

The notebooks compute no study and no result of the main job: they read the committed outputs,
``paper_figures/`` (``workbench reproduce``) and ``studies/results/`` (the full studies,
``python scripts/compute_study_results.py``), so that a notebook and the command show one table.
Run this after either of those commands changed a committed file, and commit the notebooks. The
kernel still gets an empty scratch directory as ``WORKBENCH_RESULTS``, so that nothing a cell
might write lands in the repository's ``results/``.

Stored outputs follow the precision policy of every committed output: re-executing
the notebooks on the machine and library versions that wrote them gives byte-identical files.

* ``STARTUP`` runs in each kernel before the notebook's first cell (not stored, not counted):
  every float a table, a bare value or a numpy array shows is written by
  ``workbench.precision.format_float``, the table writer's rule: 6 significant digits ('%g'
  style; 0 for ±0), which round-off (~1e-12 relative) cannot reach;
  figures are PNGs at a fixed dpi without the 'Software' (matplotlib version) chunk; the
  environment's own warning that tqdm finds no ipywidgets is silenced. The key-numbers cells
  print their JSON with the same 6 significant digits. A quantity that is zero up to
  round-off must be computed as 0 by the package (``workbench.precision.difference``): a
  display rule cannot tell 6.8e-14 from a small true value.
* ``normalize`` then removes what changes from run to run or machine to machine without being
  a result: the scratch directory's path, object addresses (``at 0x7f...``), the Python patch
  version in ``language_info``, per-cell execution metadata and widget state; and it joins
  consecutive pieces of one stream (the kernel may deliver one ``print`` in two messages).

Volatile numbers (wall-clock times) must not be displayed at all: the notebooks leave them out.
"""

from __future__ import annotations

import json
import os
import re
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
NOTEBOOKS = ROOT / "notebooks"
KEY_TAG = "key-numbers"
#: The notebooks, in the paper's order.
ORDER = ("table1_rpi_extents", "table2_conditioning", "table3_attitude_tracking",
         "certificate_conservatism", "ablations", "certified_delay", "nonlinear_guarantee")
#: Significant digits of every float a notebook displays: the precision policy's, whose
#: ``format_float`` (the table writer's rule) the kernel start-up uses.
SIGNIFICANT_DIGITS = 6  # == workbench.precision.SIGNIFICANT_DIGITS (tests/tools/test_notebooks.py)
#: Resolution of every stored figure (matplotlib's default figure.dpi, fixed here so that a
#: user's matplotlibrc cannot change the stored bytes).
FIGURE_DPI = 100

#: Run in each kernel before the notebook's first cell, without storing history (the cells'
#: execution counts still start at 1). One display rule for all the notebooks.
STARTUP = f"""
def _workbench_notebook_startup():
    import math
    import warnings
    warnings.filterwarnings("ignore", message="IProgress not found")  # tqdm.auto, no ipywidgets

    import numpy as np
    import pandas as pd
    import matplotlib
    from IPython import get_ipython
    from workbench.precision import SIGNIFICANT_DIGITS, format_float

    def fmt(value):  # the table writer's rule; pandas shows NaN itself
        return "nan" if math.isnan(float(value)) else format_float(value)

    pd.set_option("display.float_format", fmt)
    pd.set_option("display.precision", SIGNIFICANT_DIGITS)
    np.set_printoptions(formatter={{"float_kind": fmt}})
    ip = get_ipython()
    ip.display_formatter.formatters["text/plain"].for_type(
        float, lambda obj, p, cycle: p.text(fmt(obj)))
    matplotlib.rcParams.update({{"figure.dpi": {FIGURE_DPI}, "savefig.dpi": {FIGURE_DPI}}})
    ip.run_line_magic("config", "InlineBackend.print_figure_kwargs = "
                      "{{'bbox_inches': 'tight', 'dpi': {FIGURE_DPI}, 'metadata': {{'Software': None}}}}")


_workbench_notebook_startup()
del _workbench_notebook_startup
"""


def kernel_env(results_dir: Path) -> dict[str, str]:
    """Environment of the kernel: this checkout first on sys.path, inline figures, scratch results."""
    path = os.pathsep.join(p for p in (str(ROOT), os.environ.get("PYTHONPATH", "")) if p)
    return {"PYTHONPATH": path, "WORKBENCH_RESULTS": str(results_dir),
            # CI exports MPLBACKEND=Agg; the kernel needs the inline backend to emit the figures
            "MPLBACKEND": "module://matplotlib_inline.backend_inline",
            "OPENBLAS_NUM_THREADS": os.environ.get("OPENBLAS_NUM_THREADS", "1")}


async def _startup(client, notebook) -> None:
    """nbclient's ``on_notebook_start`` hook: ``STARTUP`` in the fresh kernel, or an error."""
    msg_id = client.kc.execute(STARTUP, silent=True, store_history=False, allow_stdin=False)
    reply = await client.async_wait_for_reply(msg_id)
    content = (reply or {}).get("content", {})
    if content.get("status") != "ok":
        raise RuntimeError("the notebook start-up failed in the kernel: "
                           f"{content.get('ename')}: {content.get('evalue')}")


def execute(path: Path, results_dir: Path, timeout: int = 600):
    """The notebook at ``path`` executed top to bottom after ``STARTUP`` (an nbformat node; the
    file is untouched)."""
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
        client.on_notebook_start = lambda notebook: _startup(client, notebook)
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


_ADDRESS = re.compile(r" at 0x[0-9a-fA-F]+>")


def scrub(nb, text: str | None, replacement: str = "$WORKBENCH_RESULTS") -> None:
    """Replace a machine-specific path (the scratch directory) and object addresses in every
    stored text output."""
    def clean(s: str) -> str:
        if text:
            s = s.replace(text, replacement)
        return _ADDRESS.sub(" at 0x...>", s)

    for cell in nb.cells:
        for o in cell.get("outputs", []):
            if "text" in o:
                o["text"] = clean(o["text"])
            for mime, v in o.get("data", {}).items():
                if mime.startswith("text/") and isinstance(v, str):
                    o["data"][mime] = clean(v)


def normalize(nb, scratch: str | None = None):
    """``nb`` without what changes between runs or machines and is not a result (in place)."""
    nb.metadata.pop("widgets", None)
    nb.metadata.get("language_info", {}).pop("version", None)  # the Python patch version
    for cell in nb.cells:
        for k in ("execution", "collapsed", "scrolled"):
            cell.get("metadata", {}).pop(k, None)
        # the kernel flushes a stream when it likes: one print can arrive as two outputs
        merged = []
        for o in cell.get("outputs", []):
            prev = merged[-1] if merged else None
            if (o.get("output_type") == "stream" and prev is not None
                    and prev.get("output_type") == "stream" and prev.get("name") == o.get("name")):
                prev["text"] += o["text"]
            else:
                merged.append(o)
        if "outputs" in cell:
            cell["outputs"] = merged
    scrub(nb, scratch)
    return nb


def run(paths, out_dir: Path | None = None, results_dir: Path | None = None) -> list[Path]:
    """Execute ``paths`` in order with one scratch results directory, normalize them and write
    them in place, or into ``out_dir``."""
    import nbformat

    written = []
    with tempfile.TemporaryDirectory(prefix="notebook_results_") as tmp:
        scratch = Path(results_dir) if results_dir is not None else Path(tmp)
        for path in paths:
            path = Path(path)
            nb = normalize(execute(path, scratch), str(scratch))
            target = path if out_dir is None else Path(out_dir) / path.name
            nbformat.write(nb, target)
            written.append(target)
            print(f"{path.name}: {json.dumps(key_numbers(nb), sort_keys=True)}", flush=True)
    return written


def main(names: list[str]) -> int:
    run([NOTEBOOKS / f"{n}.ipynb" for n in (names or ORDER)])
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
