"""The documentation site: it builds with every warning an error, its generated pages show the
committed files, and every dotted reference to a workbench name in docstrings and docs exists."""

from __future__ import annotations

import ast
import csv
import html
import importlib
import importlib.util
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
DOCS = ROOT / "docs"
PAPER = ROOT / "paper_figures"

#: ``workbench.x.y`` or `workbench.x.y` (a call's arguments may follow inside the backticks)
DOTTED = re.compile(r"(?<!`)`{1,2}(workbench(?:\.[A-Za-z_]\w*)+)")
#: mkdocstrings' identifiers: a line "::: workbench.x.y"
DIRECTIVE = re.compile(r"^::: *(\S+)", re.M)
#: autorefs' cross-references: [text][workbench.x.y]
AUTOREF = re.compile(r"\]\[(workbench(?:\.[A-Za-z_]\w*)+)\]")
#: documents outside docs/ that the site's readers are sent to
DOC_FILES = ("README.md", "studies/README.md", "benchmarks/README.md", "paper_figures/README.md")


def _text(page: Path) -> str:
    """The visible text of a built HTML page (tags dropped, entities decoded)."""
    return html.unescape(re.sub(r"<[^>]+>", "", page.read_text(encoding="utf-8")))


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    if importlib.util.find_spec("mkdocs") is None or importlib.util.find_spec("mkdocstrings") is None:
        pytest.skip("mkdocs/mkdocstrings are not installed (extra 'docs' or 'test')")
    spec = importlib.util.spec_from_file_location("build_docs", ROOT / "scripts" / "build_docs.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    out = tmp_path_factory.mktemp("site")
    # the examples' own run is tests/tools/test_examples.py's (slow tier); here the gallery shows their text
    assert mod.build(out, examples=False).is_file()
    return out


def test_the_site_builds_strictly_with_every_page(site):
    nav = re.findall(r":\s*([\w/.-]+\.md)\s*$|^\s*-\s*([\w/.-]+\.md)\s*$",
                     (ROOT / "mkdocs.yml").read_text(encoding="utf-8"), re.M)
    pages = {a or b for a, b in nav}
    assert {"index.md", "getting-started.md", "examples.md", "paper-reproduction.md", "paper_reading.md",
            "units.md", "api/index.md", "api/control.md"} <= pages
    for md in pages:
        built = site / ("index.html" if md == "index.md" else md.removesuffix(".md").removesuffix("/index")
                        + "/index.html")
        assert built.is_file(), md
    for md in DOCS.rglob("*.md"):  # every page on disk is in the nav (but the scripts' README)
        rel = md.relative_to(DOCS).as_posix()
        assert rel in pages or rel == "examples/README.md", f"docs/{rel} is not in the nav of mkdocs.yml"
    api = _text(site / "api" / "control" / "index.html")
    # the API page holds the docstring's mathematics, rendered from the source
    assert "design_tube" in api and "X ⊖ E" in api and "u = v_0 − K(x − z_0)" in api
    # an optimum written X* or ξ* in a docstring stays text, never the start of an emphasis
    assert "least-norm ξ* = " in _text(site / "api" / "sets" / "index.html")
    assert "X* is feasible" in _text(site / "api" / "certificates" / "index.html")


def test_the_reproduction_page_shows_the_committed_tables_and_figures(site):
    page = site / "paper-reproduction" / "index.html"
    text = _text(page)
    rows = list(csv.reader((PAPER / "table_iii__attitude_tracking_and_control_effort.csv").open(encoding="utf-8")))
    header, body = rows[0], rows[1:]
    for row in body:  # every cell of Table III, as the CSV writes it
        for cell in row:
            assert cell in text, cell
    col = header.index("wb tube random")
    assert re.search(rf"<td>{re.escape(body[0][col])}</td>", page.read_text(encoding="utf-8"))
    for table in sorted(set(PAPER.glob("*.csv")) - {PAPER / "timings.csv"}):  # timings.csv: not committed
        for row in csv.reader(table.open(encoding="utf-8")):  # every cell of every table, markup kept as text
            for cell in row:
                assert " ".join(cell.split()) in " ".join(text.split()), f"{table.name}: {cell!r}"
    for png in PAPER.glob("*.png"):
        assert (site / "paper-reproduction" / png.name).read_bytes() == png.read_bytes()
        assert f'src="{png.name}"' in page.read_text(encoding="utf-8"), png.name
    assert "Fig. 1a" in text and "Fig. 5" in text  # the captions of paper_figures/README.md


def test_the_getting_started_page_holds_the_readme_example(site):
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    block = re.search(r"^```python\n(.*?)^```$", readme, re.M | re.S).group(1)
    text = _text(site / "getting-started" / "index.html")
    for line in block.splitlines():
        assert line.strip() in text, line
    assert "pip install -e . && workbench reproduce" in text
    assert 'pip install -e ".[test]" && python -m pytest' in text


def test_the_gallery_shows_every_example_script(site):
    text = _text(site / "examples" / "index.html")
    for script in (DOCS / "examples").glob("*.py"):
        doc = ast.get_docstring(ast.parse(script.read_text(encoding="utf-8")))
        assert doc.split("\n")[0].replace("``", "") in text, script.name
        assert (site / "examples" / script.name).is_file()


def test_every_module_has_an_api_page():
    """Each module file of the package is rendered by a ``:::`` of docs/api (package __init__ files
    only re-export their modules' names; ``__main__`` is the command's entry)."""
    pages = "\n".join(md.read_text(encoding="utf-8") for md in (DOCS / "api").glob("*.md"))
    listed = set(DIRECTIVE.findall(pages))
    # a package rendered with show_submodules: true renders every module below it
    whole = set(re.findall(r"^::: *(\S+)\n(?:[ ]{4}.*\n)*?[ ]{6}show_submodules: true$", pages, re.M))
    modules = {".".join(p.relative_to(ROOT).with_suffix("").parts) for p in (ROOT / "workbench").rglob("*.py")
               if p.name not in ("__init__.py", "__main__.py")}
    missing = sorted(m for m in modules - listed if not any(m.startswith(w + ".") for w in whole))
    assert not missing, f"modules without an API page: {missing}"


# --- dotted references ----------------------------------------------------------------------------

def _docstrings(path: Path) -> list[tuple[int, str]]:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    out = []
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
            doc = ast.get_docstring(node, clean=False)
            if doc:
                out.append((node.body[0].lineno, doc))
    return out


def references() -> list[tuple[str, str]]:
    """(where, dotted name) for every reference to a workbench name in docstrings and docs."""
    refs = []
    for py in sorted([*(ROOT / "workbench").rglob("*.py"), *(DOCS / "examples").glob("*.py")]):
        for line, doc in _docstrings(py):
            refs += [(f"{py.relative_to(ROOT)}:{line}", name) for name in DOTTED.findall(doc)]
    for md in sorted([*DOCS.rglob("*.md"), *(ROOT / f for f in DOC_FILES if (ROOT / f).is_file())]):
        text = md.read_text(encoding="utf-8")
        for pattern in (DOTTED, DIRECTIVE, AUTOREF):
            refs += [(str(md.relative_to(ROOT)), name) for name in pattern.findall(text)]
    return refs


def resolve(name: str) -> bool:
    """True when ``name`` is a module, or an attribute (a dataclass field included) of one."""
    parts = name.split(".")
    for cut in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:cut]))
        except ModuleNotFoundError as exc:
            if exc.name is not None and not ".".join(parts[:cut]).startswith(exc.name):
                raise  # a module that exists but fails to import is an error, not a missing name
            continue
        for attr in parts[cut:]:
            fields = getattr(obj, "__dataclass_fields__", {})
            if hasattr(obj, attr):
                obj = getattr(obj, attr)
            elif attr in fields or attr in getattr(obj, "__annotations__", {}):
                obj = None  # a field without a class-level value: it exists, nothing to follow
            else:
                return False
        return True
    return False


def test_the_reference_finder_sees_both_forms():
    assert DOTTED.findall("see ``workbench.sweep.run_sweep(spec)`` and `workbench.sets.Box`") == \
        ["workbench.sweep.run_sweep", "workbench.sets.Box"]
    assert DIRECTIVE.findall("# T\n\n::: workbench.control.tube\n") == ["workbench.control.tube"]
    assert AUTOREF.findall("[`tube_mpc`][workbench.control.tube.tube_mpc]") == ["workbench.control.tube.tube_mpc"]
    assert resolve("workbench.control.tube.design_tube") and resolve("workbench.sets")
    assert resolve("workbench.paper.simulate.SimOptions.rate_limit")
    assert not resolve("workbench.control.tube.no_such_name") and not resolve("workbench.no_such_module")


def test_every_dotted_reference_to_a_workbench_name_exists():
    refs = references()
    assert len(refs) > 100  # the finder found the references (docstrings and docs use them throughout)
    broken = sorted({f"{where}: {name}" for where, name in refs if not resolve(name)})
    assert not broken, "references to names that do not exist:\n" + "\n".join(broken)


# --- the guide's code -----------------------------------------------------------------------------

#: a line of a guide's python block that states its result: "EXPR   # VALUE ..." (VALUE a number or bool)
STATED = re.compile(r"^(?P<expr>[^=#\s][^#]*?)\s+#\s+(?P<value>True|False|-?\d[\d.eE+-]*)\b")


def test_the_guides_code_runs_and_its_stated_results_hold():
    import numpy as np

    checked = 0
    for md in sorted((DOCS / "guide").glob("*.md")):
        for block in re.findall(r"^```python\n(.*?)^```$", md.read_text(encoding="utf-8"), re.M | re.S):
            scope: dict = {}
            pending: list[str] = []  # statements before the next stated result, run as one chunk
            for line in block.splitlines():
                m = STATED.match(line)
                if m and "(" in m["expr"] and "=" not in m["expr"].split("(")[0]:
                    exec("\n".join(pending), scope)  # noqa: S102 (the repository's own docs)
                    pending = []
                    got, want = eval(m["expr"], scope), m["value"]  # noqa: S307
                    if want in ("True", "False"):
                        assert got is (want == "True"), f"{md.name}: {line}"
                    else:
                        assert np.isclose(float(got), float(want), rtol=1e-12, atol=0), f"{md.name}: {line} gives {got}"
                    checked += 1
                else:
                    pending.append(line)
            exec("\n".join(pending), scope)  # noqa: S102
    assert checked >= 9  # sets.md and certificates.md state their results


@pytest.mark.slow
def test_the_full_build_shows_each_example_output_and_figure(tmp_path):
    """The build that runs docs/examples/*.py (about 20 s of CPU): each script's printed text and
    its figure are on the gallery page, the temporary directory it wrote to is not."""
    if importlib.util.find_spec("mkdocs") is None or importlib.util.find_spec("mkdocstrings") is None:
        pytest.skip("mkdocs/mkdocstrings are not installed (extra 'docs' or 'test')")
    spec = importlib.util.spec_from_file_location("build_docs", ROOT / "scripts" / "build_docs.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    mod.build(tmp_path / "site", examples=True)
    page = (tmp_path / "site" / "examples" / "index.html").read_text(encoding="utf-8")
    text = _text(tmp_path / "site" / "examples" / "index.html")
    assert "40 of 40 steps certified" in text and "certified delay margin: d_max = 6 samples" in text
    assert "/tmp" not in text and "wrote double_integrator.png" in text
    for script in (DOCS / "examples").glob("*.py"):
        png = tmp_path / "site" / "examples" / f"{script.stem}.png"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", script.name
        assert f'src="{script.stem}.png"' in page, script.name
