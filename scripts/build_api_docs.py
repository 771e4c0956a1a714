"""Build the API reference of ``workbench`` from its docstrings with pdoc into ``docs/api/``.

Usage: ``python scripts/build_api_docs.py [OUT_DIR]`` (needs the ``docs`` extra:
``pip install -e ".[docs]"``). ``docs/api/`` is not committed (see .gitignore).
"""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def build(out: Path = ROOT / "docs" / "api") -> Path:
    """Render every module of the package into ``out``; returns the path of its index.html."""
    import matplotlib

    matplotlib.use("Agg")
    sys.path.insert(0, str(ROOT))  # document this checkout, whatever copy is installed
    import pdoc

    pdoc.render.configure(docformat="markdown", footer_text="tube-mpc-workbench",
                          search=True, show_source=False)
    pdoc.pdoc("workbench", "!workbench.__main__", output_directory=Path(out))
    return Path(out) / "index.html"


if __name__ == "__main__":
    index = build(Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT / "docs" / "api")
    print(index)
