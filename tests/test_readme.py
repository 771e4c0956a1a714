"""The README's first Python block runs as it stands, in a fresh directory, and says what it claims."""

import os
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def first_python_block() -> str:
    text = (ROOT / "README.md").read_text()
    m = re.search(r"```python\n(.*?)```", text, re.S)
    assert m, "the README has no ```python block"
    return m.group(1)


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
