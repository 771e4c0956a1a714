"""User-facing text cites the repository's own documentation, never files outside it."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
READING = ROOT / "docs" / "paper_reading.md"


def _user_facing() -> list[Path]:
    files = [ROOT / "README.md", *ROOT.glob("*/README.md"), *ROOT.glob("docs/**/*.md"),
             *ROOT.glob("notebooks/*.ipynb"), *ROOT.glob("workbench/**/*.py"),
             *ROOT.glob("studies/*.py"), *ROOT.glob("benchmarks/**/*.md")]
    return [f for f in files if f.is_file()]


def test_nothing_user_facing_points_outside_the_repository():
    bad = re.compile(r"\.\./shared|PAPER_NOTES|\bissue \d+", re.IGNORECASE)
    hits = [f"{f.relative_to(ROOT)}:{n}: {line.strip()[:80]}"
            for f in _user_facing()
            for n, line in enumerate(f.read_text(encoding="utf-8").splitlines(), 1)
            if bad.search(line)]
    assert not hits, "\n".join(hits)


def test_every_cited_item_of_the_paper_reading_exists():
    items = {int(m) for m in re.findall(r"^(\d+)\. ", READING.read_text(encoding="utf-8"), re.M)}
    assert items == set(range(1, max(items) + 1))
    cited = re.compile(r"paper_reading\.md, items? (\d+)(?:[-–](\d+))?")
    for f in _user_facing():
        for a, b in cited.findall(f.read_text(encoding="utf-8")):
            for n in range(int(a), int(b or a) + 1):
                assert n in items, f"{f.relative_to(ROOT)} cites item {n}, which does not exist"


def test_packaging_files_exist():
    for name in ("LICENSE", "CITATION.cff", "CHANGELOG.md", "workbench/py.typed"):
        assert (ROOT / name).is_file(), name
    assert "MIT License" in (ROOT / "LICENSE").read_text()


def test_distribution_name_and_version():
    import tomllib

    import workbench

    meta = tomllib.loads((ROOT / "pyproject.toml").read_text())
    assert meta["project"]["name"] == "tube-mpc-workbench"  # "workbench" is taken on PyPI
    assert meta["tool"]["setuptools"]["dynamic"]["version"]["attr"] == "workbench.__version__"
    assert "py.typed" in meta["tool"]["setuptools"]["package-data"]["workbench"]
    cff = (ROOT / "CITATION.cff").read_text()
    assert f"version: {workbench.__version__}" in cff


def test_every_metric_has_a_documented_unit():
    from workbench.paper.metrics import METRIC_UNITS
    from workbench.paper.scenario import Scenario
    from workbench.paper.simulate import SimOptions, simulate

    r = simulate(Scenario(sim_steps=3), SimOptions())
    assert set(r.metrics) == set(METRIC_UNITS)
    units_doc = (ROOT / "docs" / "units.md").read_text(encoding="utf-8")
    for name in METRIC_UNITS:
        assert f"`{name}`" in units_doc, name
