"""Build the documentation site (mkdocs.yml) into a directory, every warning an error.

Usage: ``python scripts/build_docs.py OUT_DIR [--skip-examples]`` (needs the ``docs`` or ``test``
extra). It runs ``mkdocs build --strict`` on this checkout: the API pages from the docstrings
(mkdocstrings reads them statically), the paper reproduction page from the committed
``paper_figures/``, and the examples gallery, whose scripts run at build time to show their
output and figures (about 20 s of CPU; ``--skip-examples`` shows their text only).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def build(out: Path, *, examples: bool = True) -> Path:
    """Build the site into ``out`` (strict); returns the path of its index.html."""
    env = {**os.environ, "WORKBENCH_DOCS_EXAMPLES": "run" if examples else "skip",
           "NO_MKDOCS_2_WARNING": "1", "OPENBLAS_NUM_THREADS": os.environ.get("OPENBLAS_NUM_THREADS", "1")}
    done = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--config-file",
                           str(ROOT / "mkdocs.yml"), "--site-dir", str(Path(out).resolve())],
                          cwd=ROOT, env=env, capture_output=True, text=True)
    if done.returncode != 0:
        raise RuntimeError(f"mkdocs build --strict failed (exit {done.returncode}):\n{done.stderr[-4000:]}")
    return Path(out) / "index.html"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("out", type=Path, help="directory to write the site to")
    parser.add_argument("--skip-examples", action="store_true",
                        help="do not run docs/examples/*.py (the gallery shows their code only)")
    args = parser.parse_args(argv)
    try:
        print(build(args.out, examples=not args.skip_examples))
    except RuntimeError as exc:
        print(exc, file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
