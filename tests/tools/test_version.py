"""One version, written once: ``workbench.__version__`` is what the built wheel is named by (the
build reads it, pyproject.toml states no version of its own), what CITATION.cff cites and the
newest release of CHANGELOG.md, dated as CITATION.cff dates it. Nothing is built here: the
files are parsed (tests/tools/test_release.py builds the wheel and checks its version, slow tier).

The changelog follows Keep a Changelog 1.1.0: ``## [Unreleased]`` first, then releases
``## [X.Y.Z] - YYYY-MM-DD``, newest first, each with ``### Added / Changed / Deprecated /
Removed / Fixed / Security`` sections, each at most once and in that order."""

import ast
import datetime as dt
import re
import tomllib
from pathlib import Path

import pytest
from packaging.version import Version

import workbench

ROOT = Path(__file__).resolve().parents[2]
#: Keep a Changelog's section kinds, in the order it lists them.
KINDS = ("Added", "Changed", "Deprecated", "Removed", "Fixed", "Security")
RELEASE = re.compile(r"## \[(?P<version>[^\]]+)\] - (?P<date>\d{4}-\d{2}-\d{2})")


def changelog() -> list[tuple[str, list[str]]]:
    """(the ``## `` heading, the ``### `` headings under it) for every release heading."""
    out: list[tuple[str, list[str]]] = []
    for line in (ROOT / "CHANGELOG.md").read_text(encoding="utf-8").splitlines():
        if line.startswith("## "):
            out.append((line.rstrip(), []))
        elif line.startswith("### "):
            assert out, f"CHANGELOG.md: {line!r} comes before any release heading"
            out[-1][1].append(line[4:].strip())
    return out


def releases() -> list[tuple[Version, dt.date]]:
    """The released versions of CHANGELOG.md with their dates, in the file's order."""
    found = []
    for heading, _ in changelog()[1:]:
        m = RELEASE.fullmatch(heading)
        assert m, f"CHANGELOG.md: {heading!r} is not '## [X.Y.Z] - YYYY-MM-DD'"
        found.append((Version(m["version"]), dt.date.fromisoformat(m["date"])))
    return found


def cff_fields() -> dict[str, list[str]]:
    """``version`` and ``date-released`` of CITATION.cff, at the top level and in
    ``preferred-citation`` (the two places a citation tool reads them), as written."""
    text = (ROOT / "CITATION.cff").read_text(encoding="utf-8")
    return {key: re.findall(rf"^(?:  )?{key}: *['\"]?([^'\"\s]+)['\"]? *$", text, re.M)
            for key in ("version", "date-released")}


def test_the_version_is_written_once_in_the_package_and_read_by_the_build():
    tree = ast.parse((ROOT / "workbench" / "__init__.py").read_text(encoding="utf-8"))
    written = [n.value.value for n in tree.body if isinstance(n, ast.Assign)
               and [t.id for t in n.targets if isinstance(t, ast.Name)] == ["__version__"]]
    assert written == [workbench.__version__]
    assert str(Version(workbench.__version__)) == workbench.__version__  # PEP 440, normalised
    others = [p.relative_to(ROOT).as_posix() for p in (ROOT / "workbench").rglob("*.py")
              if p != ROOT / "workbench" / "__init__.py"
              and re.search(r"^\s*__version__\s*=", p.read_text(encoding="utf-8"), re.M)]
    assert others == [], f"__version__ assigned outside workbench/__init__.py: {others}"
    meta = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
    assert "version" not in meta["project"], "pyproject.toml must not state a version of its own"
    assert "version" in meta["project"]["dynamic"]
    assert meta["tool"]["setuptools"]["dynamic"]["version"] == {"attr": "workbench.__version__"}


def test_changelog_starts_with_unreleased_then_the_current_version():
    headings = [h for h, _ in changelog()]
    assert headings[0] == "## [Unreleased]"
    newest, _ = releases()[0]
    assert str(newest) == workbench.__version__


def test_changelog_releases_run_newest_first_with_each_section_once_in_order():
    found = releases()
    versions, dates = [v for v, _ in found], [d for _, d in found]
    assert versions == sorted(versions, reverse=True) and len(set(versions)) == len(versions)
    assert dates == sorted(dates, reverse=True)
    for heading, kinds in changelog():
        unknown = [k for k in kinds if k not in KINDS]
        assert not unknown, f"{heading}: sections {unknown} are not among {KINDS}"
        assert kinds == sorted(set(kinds), key=KINDS.index), f"{heading}: sections {kinds}"
    for heading, kinds in changelog()[1:]:
        assert kinds, f"{heading} lists no change"


def test_citation_cites_this_version_on_the_changelogs_release_date():
    fields = cff_fields()
    assert fields["version"] == [workbench.__version__] * 2  # top level and preferred-citation
    _, released = releases()[0]
    assert fields["date-released"] == [released.isoformat()] * 2
    text = (ROOT / "CITATION.cff").read_text(encoding="utf-8")
    assert ('title: "Delay-Robust Tube Model-Predictive Control for Six-DOF Spacecraft '
            'Rendezvous and Docking"') in text  # the paper it reproduces stays cited


@pytest.mark.parametrize("kind", ["### Added\n### Added", "### Removed\n### Added",
                                  "### Improved"])
def test_the_section_rule_refuses_what_it_should(kind, monkeypatch, tmp_path):
    """The checks above would catch a repeated, misordered or unknown section."""
    (tmp_path / "CHANGELOG.md").write_text(
        f"# Changelog\n\n## [Unreleased]\n\n## [9.9.9] - 2030-01-01\n\n{kind}\n", encoding="utf-8")
    monkeypatch.setitem(globals(), "ROOT", tmp_path)
    with pytest.raises(AssertionError, match="sections"):
        test_changelog_releases_run_newest_first_with_each_section_once_in_order()
