"""MkDocs hooks: the pages that are generated from the repository, never typed.

* ``paper-reproduction.md``: the marker ``<!-- generated: paper_figures -->`` becomes every
  committed table of ``paper_figures/`` (read from its CSV, cell text exactly as written) and
  every committed figure (the PNG itself, copied into the site) with its caption from
  ``paper_figures/README.md``. A figure without a caption, or a caption without a figure, stops
  the build: the page must not drift from the files it shows.
* ``examples.md``: the marker ``<!-- generated: examples -->`` becomes, for each script of
  ``docs/examples/``, its docstring, its code, and (unless ``WORKBENCH_DOCS_EXAMPLES=skip``)
  the text it prints and the figure it writes, produced by running it at build time into a
  temporary directory (about 20 s of CPU for all five; nothing is committed).
* ``getting-started.md``: the marker ``<!-- generated: readme-example -->`` becomes the first
  ```python block of ``README.md``, so the page and the README cannot disagree.
"""

from __future__ import annotations

import ast
import csv
import hashlib
import html
import io
import json
import os
import re
import subprocess
import sys
import tempfile
from pathlib import Path

from mkdocs.structure.files import File

ROOT = Path(__file__).resolve().parent.parent
PAPER = ROOT / "paper_figures"
EXAMPLES = ROOT / "docs" / "examples"

#: The committed tables, in the order the page shows them (file stem of paper_figures/*.csv).
TABLES = (
    "table_i__disturbance_bounds_and_rpi_extents",
    "table_ii_and_sec__iii_b_vii_diagnostics",
    "table_iii__attitude_tracking_and_control_effort",
    "sec__viii_claims_beside_the_data",
    "tube_mpc_certificate__candidates",
    "ablation__what_makes_tube_mpc_differ_from_nominal_mpc__same_",
    "fixed_vs_re_linearised_prediction__tube_mpc__random_delay",
    "all_metrics_per_case",
    "run",
)

#: Environment switch: 'skip' builds the gallery from the scripts' text without running them.
EXAMPLES_ENV = "WORKBENCH_DOCS_EXAMPLES"

MARK_PAPER = "<!-- generated: paper_figures -->"
MARK_EXAMPLES = "<!-- generated: examples -->"
MARK_README = "<!-- generated: readme-example -->"

_example_runs: dict[str, tuple[str, bytes | None]] = {}  # script sha256 -> (stdout, png bytes)


# --- tables and captions of paper_figures/ ------------------------------------------------------

#: characters markdown would read as markup inside a cell, backslash-escaped so the text stays as written
_MARKUP = re.compile(r"([\\`*_\[\]|])")


def _cell(text: str) -> str:
    # a cell is one line of a markdown table: markup escaped, line breaks kept as <br>
    escaped = _MARKUP.sub(r"\\\1", html.escape(text, quote=False))
    return escaped.replace("\r", "").replace("\n", "<br>")


def csv_to_markdown(path: Path) -> str:
    """The CSV as a markdown table, every cell's text exactly as the file holds it."""
    rows = list(csv.reader(io.StringIO(path.read_text(encoding="utf-8"))))
    if not rows:
        raise ValueError(f"{path.name}: empty table")
    header, body = rows[0], rows[1:]
    lines = ["| " + " | ".join(_cell(h) for h in header) + " |",
             "|" + "---|" * len(header)]
    for r in body:
        if len(r) != len(header):
            raise ValueError(f"{path.name}: a row has {len(r)} cells, the header {len(header)}")
        lines.append("| " + " | ".join(_cell(c) for c in r) + " |")
    return "\n".join(lines)


def _readme_section(text: str, title: str) -> str:
    m = re.search(rf"^## {re.escape(title)}\n(.*?)(?=^## |\Z)", text, re.M | re.S)
    if m is None:
        raise ValueError(f"paper_figures/README.md has no section '## {title}'")
    return m.group(1)


def figure_captions(readme: str) -> dict[str, str]:
    """{png file name: caption paragraph} from the '## Figures' section of paper_figures/README.md."""
    out = {}
    for para in re.split(r"\n\s*\n", _readme_section(readme, "Figures")):
        para = " ".join(para.split())
        m = re.match(r"\*\*(Fig\. [^*]+)\*\* — `([\w.-]+)\.\{png,pdf\}`", para)
        if m:
            out[m.group(2) + ".png"] = para
    return out


def table_descriptions(readme: str) -> dict[str, str]:
    """{csv file name: what it holds} from the '## Tables (CSV)' section of paper_figures/README.md."""
    out = {}
    for line in _readme_section(readme, "Tables (CSV)").splitlines():
        m = re.match(r"\| `([\w.-]+\.csv)` \| (.*) \|\s*$", line)
        if m:
            out[m.group(1)] = m.group(2)
    return out


def paper_markdown() -> str:
    """The generated body of the reproduction page (module docstring)."""
    readme = (PAPER / "README.md").read_text(encoding="utf-8")
    captions, descriptions = figure_captions(readme), table_descriptions(readme)
    pngs = sorted(p.name for p in PAPER.glob("*.png"))
    if set(pngs) != set(captions):
        raise ValueError(f"paper_figures: figures without a caption {sorted(set(pngs) - set(captions))}, "
                         f"captions without a figure {sorted(set(captions) - set(pngs))}")
    on_disk = {p.stem for p in PAPER.glob("*.csv")} - {"timings"}  # timings.csv is not committed
    if set(TABLES) != on_disk:
        raise ValueError(f"paper_figures: tables not shown {sorted(on_disk - set(TABLES))}, "
                         f"tables missing {sorted(set(TABLES) - on_disk)}")
    manifest = json.loads((PAPER / "manifest.json").read_text(encoding="utf-8"))
    packages = ", ".join(f"{k} {v}" for k, v in sorted(manifest.get("packages", {}).items()))
    out = [f"Written by `{manifest.get('command', 'workbench reproduce')}` with workbench "
           f"{manifest.get('workbench', '?')}, Python {manifest.get('python', '?')} ({packages}); "
           f"BLAS threads: {manifest.get('blas_threads', '?')}.", "", "## Tables", ""]
    for stem in TABLES:
        name = f"{stem}.csv"
        out += [f"### `{name}`", "", descriptions.get(name, ""), "", csv_to_markdown(PAPER / name), ""]
    out += ["## Figures", ""]
    for png in sorted(captions, key=lambda n: captions[n]):
        out += [f"![{png}](paper-reproduction/{png})", "", captions[png], ""]
    return "\n".join(out)


# --- the examples gallery -------------------------------------------------------------------------

def _run_examples(scripts: list[Path]) -> dict[str, tuple[str, bytes | None]]:
    """Run each script as a user would (``python NAME.py OUT_DIR``), all at once; (stdout, png)."""
    todo = [s for s in scripts if hashlib.sha256(s.read_bytes()).hexdigest() not in _example_runs]
    env = {**os.environ, "PYTHONPATH": str(ROOT), "MPLBACKEND": "Agg", "OPENBLAS_NUM_THREADS": "1"}
    with tempfile.TemporaryDirectory() as tmp:
        procs = []
        for s in todo:
            out = Path(tmp) / s.stem
            out.mkdir()
            procs.append((s, out, subprocess.Popen([sys.executable, str(s), str(out)], cwd=out, env=env,
                                                    stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                                    text=True)))
        for s, out, p in procs:
            stdout, stderr = p.communicate()
            if p.returncode != 0:
                raise RuntimeError(f"docs/examples/{s.name} failed (exit {p.returncode}):\n{stderr[-2000:]}")
            png = out / f"{s.stem}.png"
            # the temporary directory is no part of the output a reader should see
            text = stdout.replace(str(out) + os.sep, "").replace(str(out), ".")
            _example_runs[hashlib.sha256(s.read_bytes()).hexdigest()] = (
                text, png.read_bytes() if png.is_file() else None)
    return {s.stem: _example_runs[hashlib.sha256(s.read_bytes()).hexdigest()] for s in scripts}


def _split_script(path: Path) -> tuple[str, str]:
    """(docstring, code after it) of a script."""
    source = path.read_text(encoding="utf-8")
    tree = ast.parse(source)
    doc = ast.get_docstring(tree)
    if doc is None:
        raise ValueError(f"docs/examples/{path.name} has no docstring")
    code = "\n".join(source.splitlines()[tree.body[0].end_lineno:]).strip("\n")
    return doc, code


def _doc_markdown(doc: str) -> str:
    # the docstrings write code as ``x`` (reST); markdown reads `x`
    return re.sub(r"``([^`]+)``", r"`\1`", doc)


def examples_markdown(run: bool) -> tuple[str, dict[str, bytes]]:
    """The generated body of the gallery and the figures to add to the site ({file name: png})."""
    scripts = sorted(EXAMPLES.glob("*.py"))
    results = _run_examples(scripts) if run else {}
    out, figures = [], {}
    for s in scripts:
        doc, code = _split_script(s)
        title, _, rest = doc.partition("\n")
        out += [f"## {s.stem}", "", f"**{_doc_markdown(title.strip())}**", "", _doc_markdown(rest.strip()), "",
                f"Source: [`docs/examples/{s.name}`](examples/{s.name}) "
                f"(`python docs/examples/{s.name} [OUT_DIR]`).", "",
                '??? example "Code"', "", "    ```python"]
        out += [("    " + line) if line else "" for line in code.splitlines()]
        out += ["    ```", ""]
        if s.stem in results:
            text, png = results[s.stem]
            out += ["Output:", "", "```text", text.rstrip("\n"), "```", ""]
            if png is not None:
                figures[f"{s.stem}.png"] = png
                out += [f"![{s.stem}](examples/{s.stem}.png)", ""]
        else:
            out += [f"*Output and figure are not part of this build ({EXAMPLES_ENV}=skip); "
                    "`python scripts/build_docs.py OUT_DIR` runs every script and shows them.*", ""]
    return "\n".join(out), figures


# --- the README's example -------------------------------------------------------------------------

def readme_example() -> str:
    """The first ```python block of README.md, fences included."""
    m = re.search(r"^```python\n.*?^```$", (ROOT / "README.md").read_text(encoding="utf-8"), re.M | re.S)
    if m is None:
        raise ValueError("README.md has no ```python block")
    return m.group(0)


# --- MkDocs events --------------------------------------------------------------------------------

def _run_examples_enabled() -> bool:
    value = os.environ.get(EXAMPLES_ENV, "run")
    if value not in ("run", "skip"):
        raise ValueError(f"{EXAMPLES_ENV} must be 'run' or 'skip', got {value!r}")
    return value == "run"


_gallery: dict[str, object] = {}


def on_files(files, config):
    for png in sorted(PAPER.glob("*.png")):
        files.append(File.generated(config, f"paper-reproduction/{png.name}", abs_src_path=str(png)))
    text, figures = examples_markdown(_run_examples_enabled())
    _gallery["markdown"] = text
    for name, data in figures.items():
        files.append(File.generated(config, f"examples/{name}", content=data))
    return files


def on_page_markdown(markdown, page, config, files):
    src = page.file.src_uri
    if src == "paper-reproduction.md":
        markdown = _replace_once(markdown, MARK_PAPER, paper_markdown(), src)
    elif src == "examples.md":
        markdown = _replace_once(markdown, MARK_EXAMPLES, str(_gallery["markdown"]), src)
    elif src == "getting-started.md":
        markdown = _replace_once(markdown, MARK_README, readme_example(), src)
    return markdown


def _replace_once(markdown: str, marker: str, text: str, src: str) -> str:
    if markdown.count(marker) != 1:
        raise ValueError(f"docs/{src} must hold the marker {marker} exactly once")
    return markdown.replace(marker, text)
