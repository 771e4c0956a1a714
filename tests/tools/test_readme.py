"""The README's first Python block runs as it stands, in a fresh directory, and says what it claims."""

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def first_python_block() -> str:
    text = (ROOT / "README.md").read_text()
    m = re.search(r"```python\n(.*?)```", text, re.S)
    assert m, "the README has no ```python block"
    return m.group(1)


@pytest.mark.slow
def test_readme_quick_start_is_short_scenario_free_and_runs(tmp_path):
    code = first_python_block()
    assert len(code.strip().splitlines()) <= 20
    assert "Scenario" not in code and "spacecraft" not in code.lower().split("#")[0]
    env = {**os.environ, "PYTHONPATH": str(ROOT), "MPLBACKEND": "Agg", "OPENBLAS_NUM_THREADS": "1"}
    out = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env, capture_output=True,
                         text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    lines = out.stdout.strip().splitlines()
    assert lines[0].startswith("proved")
    assert lines[-1].split() == ["1.0", "1.0"]  # every step certified and inside the tube
    assert (tmp_path / "tube.png").stat().st_size > 1000


def test_readme_is_at_most_120_lines():
    lines = (ROOT / "README.md").read_text(encoding="utf-8").splitlines()
    assert len(lines) <= 120, f"README.md has {len(lines)} lines"


def test_every_relative_link_of_the_readme_exists():
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    links = re.findall(r"\]\(([^)\s]+)\)", text)
    assert links, "the README links nothing"
    relative = [u for u in links if not re.match(r"[a-z][a-z0-9+.-]*:", u) and not u.startswith("#")]
    missing = [u for u in relative if not (ROOT / u.split("#")[0]).exists()]  # a file or a folder
    assert not missing, f"README.md links to missing paths: {missing}"


def _readme_commands() -> list[str]:
    """The first cell of each row of the README's commands table: ``workbench NAME``."""
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    section = text[text.index("\n## Commands\n"):]
    section = section[:section.index("\n## ", 1)]
    rows = [line for line in section.splitlines() if line.startswith("| `workbench ")]
    names = [re.match(r"\| `workbench ([a-z][a-z0-9-]*)[^`]*` \|", row) for row in rows]
    assert all(names), rows
    return [m.group(1) for m in names]


def _help_commands() -> list[str]:
    """The commands ``workbench --help`` lists, read from its printed text."""
    env = {**os.environ, "PYTHONPATH": str(ROOT), "COLUMNS": "100"}
    out = subprocess.run([sys.executable, "-m", "workbench", "--help"], cwd=ROOT, env=env,
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    at = lines.index("commands:")
    names = []
    for line in lines[at + 1:]:
        if not line.strip():
            break
        if line.startswith("    ") and not line.startswith("     "):  # a command, then its summary
            names.append(line.split()[0])
    return names


def test_the_commands_table_lists_exactly_the_commands_of_workbench_help():
    readme, cli = _readme_commands(), _help_commands()
    assert len(readme) == len(set(readme)), f"a command twice in the README's table: {readme}"
    assert readme == cli, f"README table {readme} != workbench --help {cli}"
