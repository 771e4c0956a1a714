"""The release build: ``python -m build`` makes an sdist and a wheel of ``tube-mpc-workbench`` that
``twine check --strict`` accepts, the wheel (built from the sdist, as ``build`` does) holds the
whole package and nothing of the checkout around it, and, installed into a clean virtual
environment, it runs from a directory outside the checkout: ``workbench --version``, the
README's core example and ``workbench diagnose``.

The virtual environment is truly clean (``python -m venv`` without ``--system-site-packages``)
and pip installs the wheel with every dependency from the package index, as a user's
``pip install tube-mpc-workbench`` would. That is what shows the declared dependencies are
enough: a module the package imports but pyproject.toml does not declare fails here, and would
pass unseen with the checkout's environment on the path. Measured on the 2-core machine under
the load of other test processes (load average 6.6): the venv 5.5 s CPU / 11 s wall, the
install 35-38 s CPU / 81-99 s wall (about 880 MB unpacked), under the two minutes that make the
clean install affordable in the slow tier; the whole test 60 s CPU / 2.7 min wall (mostly
unpacking files). It needs the package index (build's isolated environment and the
dependencies), as ``.ci/run``'s own install does.
"""

import os
import re
import subprocess
import sys
import tarfile
import zipfile
from email.parser import Parser
from pathlib import Path

import pytest

import workbench

ROOT = Path(__file__).resolve().parents[2]
DIST = "tube_mpc_workbench"
#: Files of an sdist besides the package: what the build reads (pyproject.toml, README.md as the
#: long description, LICENSE, MANIFEST.in), what a reader of the source wants (CHANGELOG.md,
#: CITATION.cff) and what setuptools writes (PKG-INFO, setup.cfg, the egg-info metadata).
SDIST_FILES = {"pyproject.toml", "README.md", "LICENSE", "MANIFEST.in", "CHANGELOG.md",
               "CITATION.cff", "PKG-INFO", "setup.cfg"}
EGG_INFO = f"{DIST}.egg-info/"


def run(cmd: list[str], *, cwd: Path, env: dict[str, str] | None = None,
        timeout: float = 900) -> subprocess.CompletedProcess:
    out = subprocess.run([str(c) for c in cmd], cwd=cwd, env=env, capture_output=True, text=True,
                         timeout=timeout)
    assert out.returncode == 0, f"{cmd}: exit {out.returncode}\n{out.stdout[-3000:]}\n{out.stderr[-3000:]}"
    return out


def package_sources() -> set[str]:
    """Every module and data file of the package in this checkout, as a wheel names them."""
    files = {p.relative_to(ROOT).as_posix() for p in (ROOT / "workbench").rglob("*.py")
             if "__pycache__" not in p.parts}
    return files | {"workbench/py.typed", "workbench/bench/targets.toml"}


def first_python_block() -> str:
    """The README's core example (its first ``python`` block), as tests/tools/test_readme.py reads it."""
    m = re.search(r"```python\n(.*?)```", (ROOT / "README.md").read_text(encoding="utf-8"), re.S)
    assert m, "the README has no ```python block"
    return m.group(1)


def outside_env(venv: Path, tmp: Path) -> dict[str, str]:
    """The environment of a user's shell with the venv active: nothing points at the checkout."""
    env = {k: v for k, v in os.environ.items()
           if k not in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV", "PYTHONSTARTUP")}
    env.update(VIRTUAL_ENV=str(venv), PATH=f"{venv / 'bin'}{os.pathsep}{env.get('PATH', '')}",
               MPLBACKEND="Agg", OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1",
               WORKBENCH_CACHE=str(tmp / "cache"), PYTHONNOUSERSITE="1")
    return env


@pytest.mark.slow
def test_wheel_builds_passes_twine_and_runs_outside_the_checkout(tmp_path):
    version = workbench.__version__
    dist = tmp_path / "dist"
    run([sys.executable, "-m", "build", "--outdir", dist, ROOT], cwd=tmp_path)
    sdist, wheel = dist / f"{DIST}-{version}.tar.gz", dist / f"{DIST}-{version}-py3-none-any.whl"
    assert sorted(p.name for p in dist.iterdir()) == sorted([sdist.name, wheel.name])
    checked = run([sys.executable, "-m", "twine", "check", "--strict", sdist, wheel], cwd=tmp_path)
    assert checked.stdout.count("PASSED") == 2, checked.stdout

    # The sdist: what a build needs and what a reader wants, nothing else of the checkout (no
    # tests, results, paper_figures, notebooks, caches or compiled files).
    with tarfile.open(sdist) as tar:
        prefix = f"{DIST}-{version}/"
        names = {m.name[len(prefix):] for m in tar.getmembers() if m.isfile()}
    meta_files = {n for n in names if n.startswith(EGG_INFO)}
    assert names - meta_files - package_sources() == SDIST_FILES
    assert package_sources() <= names

    # The wheel: the whole package (with py.typed), the licence, the command, the metadata.
    with zipfile.ZipFile(wheel) as zf:
        names = set(zf.namelist())
        info = f"{DIST}-{version}.dist-info/"
        meta = Parser().parsestr(zf.read(info + "METADATA").decode())
        entry_points = zf.read(info + "entry_points.txt").decode()
    assert {n for n in names if not n.startswith(info)} == package_sources()
    assert info + "licenses/LICENSE" in names
    assert (meta["Name"], meta["Version"]) == ("tube-mpc-workbench", version)
    assert meta["License-Expression"] == "MIT" and meta["Requires-Python"] == ">=3.11"
    assert meta["Description-Content-Type"] == "text/markdown"
    assert re.search(r"^workbench = workbench\.cli:main$", entry_points, re.M)

    # A clean venv, the wheel and its dependencies from the index; then a directory outside
    # the checkout, as a user has.
    venv = tmp_path / "venv"
    run([sys.executable, "-m", "venv", venv], cwd=tmp_path)
    py = venv / "bin" / "python"
    user = tmp_path / "user"
    user.mkdir()
    env = outside_env(venv, tmp_path)
    run([py, "-m", "pip", "install", "--disable-pip-version-check", "--quiet", wheel], cwd=user,
        env=env, timeout=1500)

    where = run([py, "-c", "import workbench; print(workbench.__file__)"], cwd=user, env=env)
    installed = Path(where.stdout.strip()).resolve()
    assert installed.is_relative_to(venv.resolve()), installed
    assert not installed.is_relative_to(ROOT), installed

    out = run([venv / "bin" / "workbench", "--version"], cwd=user, env=env)
    assert out.stdout.strip() == f"workbench {version}"

    (user / "example.py").write_text(first_python_block(), encoding="utf-8")
    out = run([py, "example.py"], cwd=user, env=env, timeout=600)
    lines = out.stdout.strip().splitlines()
    assert lines[0].startswith("proved")  # the tube's certificate: proved, then X ⊖ E, U ⊖ KE
    assert lines[-1].split() == ["1.0", "1.0"]  # every step certified and inside the tube
    png = (user / "tube.png").read_bytes()
    assert png.startswith(b"\x89PNG\r\n\x1a\n") and len(png) > 1000

    out = run([venv / "bin" / "workbench", "diagnose"], cwd=user, env=env, timeout=600)
    table = out.stdout
    assert re.search(r"^\s*quantity\s+paper\s+paper_text\s+workbench\s+workbench_text\s*$", table, re.M)
    # rank 12 and the QP's N n_u + (N+1) n_x = 822 variables, paper and workbench alike, and the
    # closed-loop spectral radius matching the paper's 0.964 (by the pole calibration)
    assert re.search(r"^\s*rank C\s+12\s+12\s+12\s+12\s*$", table, re.M), table
    assert re.search(r"^\s*QP decision variables\s+822\s+822\s+822\s+822\s*$", table, re.M), table
    rho = re.search(r"^\s*rho\(A_cl\)\s+0\.964\s+0\.964\s+(\S+)\s+\S+\s*$", table, re.M)
    assert rho and round(float(rho[1]), 3) == 0.964, table
