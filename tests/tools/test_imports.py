"""A command imports what it uses: which heavy libraries a fresh interpreter has loaded after
``workbench --version``, ``workbench scenario`` and the README's core example's imports.

Each check runs in a new interpreter (``sys.modules`` of this test process holds everything the
other tests imported) and reads ``sys.modules`` at the end; nothing is timed (the bench times
the imports, in CPU seconds: ``workbench.bench``).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path


ROOT = Path(__file__).resolve().parents[2]
HEAVY = ("cvxpy", "pandas", "matplotlib")

#: The imports of the first ```python block of README.md (the core example).
CORE_IMPORTS = ("from workbench.sets import Box\n"
                "from workbench.control import design_tube, tube_mpc\n"
                "from workbench.simulation import LinearPlant, closed_loop\n")


def _loaded_after(code: str) -> set[str]:
    """The HEAVY top-level packages in ``sys.modules`` after ``code`` ran in a fresh interpreter."""
    probe = code + textwrap.dedent(f"""
        import json as _json, sys as _sys
        print(_json.dumps(sorted(m for m in {HEAVY!r} if m in _sys.modules)))
        """)
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, cwd=ROOT,
                         timeout=120, env={**os.environ, "OPENBLAS_NUM_THREADS": "1"})
    assert out.returncode == 0, out.stderr
    return set(json.loads(out.stdout.strip().splitlines()[-1]))


_VERSION = textwrap.dedent("""
    import contextlib, io
    import workbench.cli as cli
    with contextlib.redirect_stdout(io.StringIO()):
        try:
            cli.main(["--version"])
        except SystemExit:
            pass
    """)

_SCENARIO = textwrap.dedent("""
    import contextlib, io
    import workbench.cli as cli
    with contextlib.redirect_stdout(io.StringIO()) as buf:
        assert cli.main(["scenario"]) == 0
    assert "N = " in buf.getvalue()
    """)


def test_the_cli_module_and_the_scenario_module_import_no_heavy_library():
    assert _loaded_after("import workbench.cli\nimport workbench.paper.scenario\n"
                         "workbench.paper.scenario.Scenario().to_toml_string()\n") == set()


def test_version_and_scenario_import_no_solver_no_pandas_and_no_plotting_library():
    for code in (_VERSION, _SCENARIO):
        assert _loaded_after(code) == set()


def test_the_core_example_imports_neither_pandas_nor_matplotlib():
    assert not _loaded_after(CORE_IMPORTS) & {"pandas", "matplotlib"}


def test_the_core_example_imports_no_cvxpy():
    assert "cvxpy" not in _loaded_after(CORE_IMPORTS)


def test_the_core_example_needs_cvxpy_only_for_its_default_tube_mpc():
    """design_tube (mrpi-eps: exact ball arithmetic, no SDP) and the fast path need no cvxpy;
    the default tube_mpc (Clarabel with the LQR terminal ellipsoid) builds a cvxpy problem."""
    code = CORE_IMPORTS + textwrap.dedent("""
        import sys
        import numpy as np
        had = "cvxpy" in sys.modules
        A = np.array([[1.0, 1.0], [0.0, 1.0]]); B = np.array([[0.5], [1.0]])
        W = Box.symmetric([0.05, 0.1]); X, U = Box.symmetric([10.0, 2.0]), Box.symmetric([1.0])
        tube = design_tube(A, B, W, X, U, certificate="mrpi-eps")
        fast = tube_mpc(tube, N=15, solver="fast", terminal=None)
        assert fast.solver == "fast"
        fast.command(np.array([-8.0, 0.0]))
        assert had or "cvxpy" not in sys.modules, "design_tube or the fast path imported cvxpy"
        tube_mpc(tube, N=15)
        assert "cvxpy" in sys.modules
        """)
    assert "cvxpy" in _loaded_after(code)


def test_lazy_packages_still_export_every_name():
    code = textwrap.dedent("""
        import importlib
        for pkg in ("workbench.control", "workbench.sets", "workbench.synthesis", "workbench.delay",
                    "workbench.simulation"):
            m = importlib.import_module(pkg)
            for name in m.__all__:
                obj = getattr(m, name)
                assert getattr(obj, "__name__", name) == name or not callable(obj), (pkg, name, obj)
            assert set(m.__all__) <= set(dir(m))
            try:
                getattr(m, "no_such_name")
            except AttributeError as exc:
                assert "no_such_name" in str(exc)
            else:
                raise AssertionError(pkg)
        # a submodule sharing a function's name does not shadow the function
        import workbench.synthesis.linearize, workbench.simulation.closed_loop
        from workbench.synthesis import linearize
        from workbench.simulation import closed_loop
        assert callable(linearize) and callable(closed_loop)
        """)
    _loaded_after(code)
