"""The package layout is the pipeline: each layer imports only from the layers below it.

core (arrays only)   synthesis, sets → delay → certificates → control → simulation
spacecraft layer     spacecraft (the 6-DOF model, its linearisation, the proved residual)
paper layer          paper (the paper's scenario, design, tables, figures, reproduce)
tools                sweep → studies → bench → cli
leaf utilities       report, outputs, precision, ties, jsonio (import only each other; usable by any layer)

Checked on the source (ast), so an import hidden in a function counts too, and every import in
a function body must say why it is local (a comment on its line: an optional dependency, or
matplotlib kept out of the import of a core module).
"""

from __future__ import annotations

import ast
from functools import lru_cache
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[2] / "workbench"

#: Rank of each top-level part of the package; an import must not go to a higher rank.
RANK = {
    "report": 0, "outputs": 0, "precision": 0, "ties": 0, "lazy": 0, "intervals": 0, "jsonio": 0,
    "synthesis": 1, "sets": 1,
    "delay": 2,
    "certificates": 3,
    "control": 4,
    "simulation": 5,
    "spacecraft": 6,
    "paper": 7,
    "sweep": 8,
    "studies": 9,
    "bench": 10,
    "cli": 11, "__main__": 11,
}
CORE = ("synthesis", "sets", "delay", "certificates", "control", "simulation")


@lru_cache(maxsize=None)
def _tree(path: Path) -> ast.Module:
    return ast.parse(path.read_text(encoding="utf-8"))


@lru_cache(maxsize=None)
def _modules() -> list[tuple[str, Path]]:
    out = []
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        out.append((name, path))
    return out


def _imports(name: str, path: Path) -> list[tuple[int, str, bool]]:
    """(line, absolute workbench name, inside a function) for every workbench import; the name is
    the module followed by the imported name (``workbench.paper.scenario.Scenario``)."""
    tree = _tree(path)
    local = {id(n) for f in ast.walk(tree) if isinstance(f, (ast.FunctionDef, ast.AsyncFunctionDef))
             for n in ast.walk(f) if isinstance(n, (ast.Import, ast.ImportFrom))}
    return [(line, t, id(node) in local) for node in ast.walk(tree)
            if isinstance(node, (ast.Import, ast.ImportFrom)) for line, t in _imports_of(name, path, node)]


def _part(module: str) -> str | None:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else None  # None: the root package (the version only)


def test_every_part_of_the_package_has_a_rank():
    parts = {_part(name) for name, _ in _modules()} - {None}
    assert parts == set(RANK), f"unranked parts: {sorted(parts - set(RANK))}; stale: {sorted(set(RANK) - parts)}"


@pytest.mark.parametrize("name,path", _modules(), ids=[n for n, _ in _modules()])
def test_imports_point_down_the_pipeline(name, path):
    mine = _part(name)
    for line, target, _ in _imports(name, path):
        theirs = _part(target)
        if mine is None and target != "workbench.__version__":
            pytest.fail(f"workbench/__init__.py imports {target}: the root package holds the version only")
        if theirs is None or target == "workbench.__version__":
            continue  # `from workbench import __version__`
        assert RANK[theirs] <= RANK[mine], (
            f"{path.relative_to(PACKAGE.parent)}:{line} imports {target}: {mine} (rank {RANK[mine]}) "
            f"must not depend on {theirs} (rank {RANK[theirs]})")


def test_the_core_never_imports_the_paper_layer():
    for name, path in _modules():
        if _part(name) in CORE:
            bad = [(line, t) for line, t, _ in _imports(name, path) if _part(t) not in CORE + ("report", "outputs", "precision", "ties", "lazy", "intervals", "jsonio")]
            assert not bad, f"{name} imports {bad}"


def test_the_spacecraft_layer_reads_no_scenario():
    """``workbench.spacecraft`` is the model on arrays: it imports the core and the utilities only,
    never the paper layer (its scenario, design or tables)."""
    for name, path in _modules():
        if _part(name) == "spacecraft":
            bad = [(line, t) for line, t, _ in _imports(name, path)
                   if _part(t) not in CORE + ("spacecraft", "report", "outputs", "precision", "ties",
                                              "lazy", "intervals", "jsonio")]
            assert not bad, f"{name} imports {bad}"


def test_the_core_never_names_the_spacecraft():
    """The core's code and docs are about any (A, B, W, X, U): block partitions, dimensions and
    names are arguments. The spacecraft and its paper live in their own layers."""
    words = ("spacecraft", "chaser", "thruster", "rendezvous")
    found = []
    for name, path in _modules():
        if _part(name) in CORE:
            for i, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
                if any(w in line.lower() for w in words):
                    found.append(f"{path.relative_to(PACKAGE.parent)}:{i}: {line.strip()}")
    assert not found, "the core names the spacecraft:\n" + "\n".join(found)


def test_imports_inside_functions_say_why():
    for name, path in _modules():
        lines = path.read_text(encoding="utf-8").splitlines()
        for f in ast.walk(_tree(path)):
            if not isinstance(f, (ast.FunctionDef, ast.AsyncFunctionDef)):
                continue
            for node in ast.walk(f):
                if isinstance(node, (ast.Import, ast.ImportFrom)):
                    text = lines[node.lineno - 1]
                    assert "#" in text, (f"{path.relative_to(PACKAGE.parent)}:{node.lineno}: `{text.strip()}` "
                                         f"is imported inside {f.name}() without a comment saying why; "
                                         f"import it at module level")


def _module_level_graph() -> dict[str, set[str]]:
    """Module → the workbench modules it imports when it is executed (not in functions, not under
    ``if TYPE_CHECKING``), each resolved to a module of the package."""
    names = {n for n, _ in _modules()}
    graph = {}
    for name, path in _modules():
        tree = _tree(path)
        skip = {id(n) for f in ast.walk(tree)
                if isinstance(f, (ast.FunctionDef, ast.AsyncFunctionDef))
                or (isinstance(f, ast.If) and "TYPE_CHECKING" in ast.unparse(f.test))
                for n in ast.walk(f)}
        edges = set()
        for node in ast.walk(tree):
            if id(node) in skip or not isinstance(node, (ast.Import, ast.ImportFrom)):
                continue
            for _, target in _imports_of(name, path, node):
                while target not in names and "." in target:
                    target = target.rsplit(".", 1)[0]  # a name inside a module
                if target != name:
                    edges.add(target)
        graph[name] = edges
    return graph


def _imports_of(name: str, path: Path, node: ast.Import | ast.ImportFrom) -> list[tuple[int, str]]:
    """The workbench names one import statement binds, resolved to absolute names."""
    is_pkg = path.name == "__init__.py"
    here = name.split(".") if is_pkg else name.split(".")[:-1]
    if isinstance(node, ast.ImportFrom):
        if node.level:
            base = here[: len(here) - node.level + 1]
            target = ".".join(base + ([node.module] if node.module else []))
        else:
            target = node.module or ""
        targets = [target + "." + a.name for a in node.names]
    else:
        targets = [a.name for a in node.names]
    return [(node.lineno, t) for t in targets if t.split(".")[0] == "workbench"]


def test_no_import_cycle():
    """With every import at module level, a cycle would fail depending on which module is imported
    first; a package's ``__init__`` importing its own submodules is not a cycle."""
    graph = _module_level_graph()
    for name in graph:  # a submodule importing its package's __init__ is importing its siblings
        graph[name] = {t for t in graph[name] if not name.startswith(t + ".")}
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(n: str) -> None:
        state[n] = 1
        stack.append(n)
        for m in sorted(graph.get(n, ())):
            if state.get(m) == 1:
                pytest.fail("import cycle: " + " -> ".join(stack[stack.index(m):] + [m]))
            if m not in state:
                visit(m)
        stack.pop()
        state[n] = 2

    for n in sorted(graph):
        if n not in state:
            visit(n)


def test_the_slow_tier_is_marked_on_the_tests_themselves():
    """``@pytest.mark.slow`` sits on each slow test; conftest.py adds no marker by name, so a
    reader sees a test's tier where the test is written."""
    conftest = Path(__file__).resolve().parents[1] / "conftest.py"
    calls = [n for n in ast.walk(ast.parse(conftest.read_text(encoding="utf-8")))
             if isinstance(n, ast.Call) and isinstance(n.func, ast.Attribute) and n.func.attr == "add_marker"]
    assert not calls, f"conftest.py adds markers at lines {[c.lineno for c in calls]}"
    marked = sum(text.count("@pytest.mark.slow") for text in
                 (p.read_text(encoding="utf-8") for p in Path(__file__).resolve().parents[1].rglob("test_*.py")))
    assert marked > 0


# --------------------------------------------------------------------------- one time loop

#: The module that owns the time loop (``engine.run_lockstep``).
ENGINE = "workbench.simulation.engine"
#: Calls that make a loop over the time index a closed loop: a plant's step, a controller's
#: command, a delay channel's push.
STEPPING_CALLS = {"step", "command", "push"}
#: The functions that held the seven time loops before the engine: none may loop over time.
FORMER_LOOPS = {
    "workbench.simulation.closed_loop": ["closed_loop"],
    "workbench.paper.simulate": ["simulate", "simulate_many"],
    "workbench.paper.guarantee": ["nominal_policy", "monte_carlo"],
    "workbench.studies.certified_delay": ["lifted_monte_carlo"],
    "workbench.simulation.linear": ["tube_run_through_channel"],
}


def _own_body(node: ast.AST):
    """The nodes of a loop's body, not descending into nested functions or classes."""
    stack = list(getattr(node, "body", [])) + list(getattr(node, "orelse", []))
    while stack:
        n = stack.pop()
        yield n
        if not isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda, ast.ClassDef)):
            stack.extend(ast.iter_child_nodes(n))


def _is_range_loop(node: ast.AST) -> bool:
    """``while`` or ``for k in range(...)``; ``for _ in range(...)`` repeats (a benchmark's
    repetitions) and has no time index."""
    if isinstance(node, ast.While):
        return True
    return (isinstance(node, ast.For) and isinstance(node.iter, ast.Call)
            and isinstance(node.iter.func, ast.Name) and node.iter.func.id == "range"
            and not (isinstance(node.target, ast.Name) and node.target.id == "_"))


def test_the_time_loop_lives_in_the_engine_only():
    """A loop over the time index (``for k in range(...)``/``while``) that steps a plant, asks a
    controller or pushes into a delay channel exists in ``simulation/engine.py`` only: every closed
    loop, Monte Carlo and lifted run steps through ``run_lockstep``."""
    found = []
    for name, path in _modules():
        if name == ENGINE:
            continue
        for node in ast.walk(_tree(path)):
            if not _is_range_loop(node):
                continue
            calls = {c.func.attr for c in _own_body(node)
                     if isinstance(c, ast.Call) and isinstance(c.func, ast.Attribute)}
            if calls & STEPPING_CALLS:
                found.append(f"{path.relative_to(PACKAGE.parent)}:{node.lineno} calls "
                             f"{sorted(calls & STEPPING_CALLS)} in a time loop")
    assert not found, "time loops outside the engine (make them an engine.Run):\n" + "\n".join(found)


@pytest.mark.parametrize("module", sorted(FORMER_LOOPS))
def test_the_former_time_loops_have_no_loop_over_time(module):
    path = PACKAGE.parent / (module.replace(".", "/") + ".py")
    funcs = {f.name: f for f in ast.walk(_tree(path)) if isinstance(f, ast.FunctionDef)}
    for fname in FORMER_LOOPS[module]:
        assert fname in funcs, f"{module}.{fname} is gone: update FORMER_LOOPS"
        loops = [n.lineno for n in ast.walk(funcs[fname]) if isinstance(n, ast.For) and _is_range_loop(n)]
        assert not loops, f"{module}.{fname} still loops over range() at lines {loops}: use the engine"


# --------------------------------------------------------------------------- tests mirror the package

TESTS = Path(__file__).resolve().parents[1]
#: What the tests of each folder may import from the package (the shared helpers in tests/ aside).
TEST_FOLDERS = {
    "core": set(CORE) | {"report", "outputs", "precision", "ties", "lazy", "intervals", "jsonio"},
    "spacecraft": set(CORE) | {"spacecraft", "paper", "report", "outputs", "precision", "ties", "lazy",
                               "intervals", "jsonio"},
    "paper": set(CORE) | {"spacecraft", "paper", "report", "outputs", "precision", "ties", "lazy",
                          "intervals", "jsonio"},
    "tools": None,  # the command line, sweeps, studies, bench, docs, release: anything
}


def _test_imports(path: Path) -> set[str]:
    parts = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        names = ([a.name for a in node.names] if isinstance(node, ast.Import) else
                 [node.module] if isinstance(node, ast.ImportFrom) and node.module and node.level == 0 else [])
        parts |= {n.split(".")[1] for n in names if n.startswith("workbench.") and n.count(".") >= 1}
    return parts


def test_every_test_sits_in_the_folder_of_its_layer():
    """tests/core tests the core on generic systems (double integrator, random stable (A, B),
    Raković's example): no spacecraft, no paper. tests/spacecraft and tests/paper may use the
    paper's scenario; tests/tools holds the command line, sweeps, studies, bench and docs."""
    loose = sorted(p.name for p in TESTS.glob("test_*.py"))
    assert not loose, f"tests outside a layer folder {sorted(TEST_FOLDERS)}: {loose}"
    bad = []
    for folder, allowed in TEST_FOLDERS.items():
        for path in sorted((TESTS / folder).glob("test_*.py")):
            extra = _test_imports(path) - allowed if allowed is not None else set()
            if extra:
                bad.append(f"tests/{folder}/{path.name} imports workbench.{sorted(extra)}")
    assert not bad, "\n".join(bad)
