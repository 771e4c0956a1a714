"""Every script in docs/examples runs as a user would run it, writes its figure and prints what
its docstring promises (its tubes proved by the exact check, its loops certified)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = ROOT / "docs" / "examples"

#: script -> lines its output must contain
PROMISES = {
    "double_integrator": ["proved [", "40 of 40 steps certified"],
    "cart_pole": ["E: proved", "120 of 120 steps certified"],
    "planar_quadrotor": ["E: proved", "from (0.5 m, 0.3 m): 80 of 80 steps certified",
                         "premise w_in_W failed on"],
    "rakovic_2005": ["eps = 0.01: s = 6,", "eps = 0.001: s = 8,", "eps = 5e-05: s = 10,"],
    "delay_margin": ["certified delay margin: d_max = 6 samples", "at d_max = 6: 0 exits from E",
                     "d_max = 7: no-certificate-exists"],
}


def test_every_example_is_tested():
    assert sorted(p.stem for p in EXAMPLES.glob("*.py")) == sorted(PROMISES)


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(PROMISES))
def test_example_runs_and_keeps_its_promises(name, tmp_path):
    env = {**os.environ, "PYTHONPATH": str(ROOT), "MPLBACKEND": "Agg", "OPENBLAS_NUM_THREADS": "1"}
    out = subprocess.run([sys.executable, str(EXAMPLES / f"{name}.py"), str(tmp_path)], cwd=tmp_path,
                         env=env, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    for line in PROMISES[name]:
        assert line in out.stdout, f"{name}: {line!r} not in\n{out.stdout}"
    if name != "rakovic_2005":  # every tube an example builds is proved, never another verdict
        assert "undecided" not in out.stdout and "refuted" not in out.stdout
    else:
        assert out.stdout.count("verdict proved") == 3
    png = tmp_path / f"{name}.png"
    assert png.stat().st_size > 5000 and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
