"""One JSON rule for the package (issue 22, item 5): every document written is strict JSON, a
non-finite float is null, and where the distinction matters the caller writes the tagged form
{"__float__": "inf"}, which reads back exactly. Files written before the rule still load."""

from __future__ import annotations

import ast
import json
import math
from dataclasses import dataclass, replace
from fractions import Fraction
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from workbench import jsonio
from workbench.jsonio import FLOAT_TAG, dumps, loads, to_jsonable, untag

ROOT = Path(__file__).resolve().parents[2]
PACKAGE = ROOT / "workbench"
NONFINITE = (math.nan, math.inf, -math.inf)


def strict_loads(text: str):
    """json.loads that refuses the NaN/Infinity literals (RFC 8259 has none)."""
    def refuse(name):
        raise ValueError(f"non-standard JSON literal {name}")
    return json.loads(text, parse_constant=refuse)


def same(a, b) -> bool:
    """Equal trees, floats bit for bit (NaN equals NaN, -0.0 is not 0.0)."""
    if isinstance(a, float) and isinstance(b, float):
        return (math.isnan(a) and math.isnan(b)) or (a == b and math.copysign(1, a) == math.copysign(1, b))
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(same(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b))
    return type(a) is type(b) and a == b


# ------------------------------------------------------------------ the rule

@pytest.mark.parametrize("x", [*NONFINITE, np.float64("nan"), np.float32("inf"), np.float16("-inf")])
def test_a_non_finite_float_is_null_and_tagged_by_name(x):
    assert to_jsonable(x) is None
    name = "nan" if math.isnan(x) else ("inf" if x > 0 else "-inf")
    assert to_jsonable(x, tag=True) == {FLOAT_TAG: name}
    assert dumps(x) == "null"


@pytest.mark.parametrize("x", [0.1, -0.0, 5e-324, 1.7976931348623157e308, 1 / 3, -2.5e-300])
def test_finite_floats_round_trip_bit_for_bit(x):
    assert same(strict_loads(dumps(x)), x)
    assert dumps(x) == json.dumps(x)  # the shortest repr, as json writes it


def test_numpy_types_become_python_scalars():
    assert same(to_jsonable(np.float32(0.5)), 0.5)
    assert same(to_jsonable(np.int64(-7)), -7)
    assert same(to_jsonable(np.uint8(255)), 255)
    assert same(to_jsonable(np.bool_(True)), True)
    assert same(to_jsonable(np.array([[1.0, np.nan], [-np.inf, 2.0]])), [[1.0, None], [None, 2.0]])
    assert same(to_jsonable(np.arange(3)), [0, 1, 2])
    assert same(to_jsonable(np.array([True, False])), [True, False])


def test_nested_structures_tuples_keys_and_dataclasses():
    @dataclass(frozen=True)
    class P:
        growth: float
        modes: tuple

    obj = {"a": (1, math.inf, [np.float64(math.nan), {"b": -math.inf}]), 3: P(math.inf, (np.int32(1),)),
           (1, 2): None, np.int64(4): "x", math.inf: 1.0}
    assert same(to_jsonable(obj), {"a": [1, None, [None, {"b": None}]], 3: {"growth": None, "modes": [1]},
                                   "(1, 2)": None, 4: "x", "inf": 1.0})
    back = strict_loads(dumps(obj))
    assert same(back, {"a": [1, None, [None, {"b": None}]], "3": {"growth": None, "modes": [1]},
                       "(1, 2)": None, "4": "x", "inf": 1.0})


def test_nothing_written_has_a_nan_or_infinity_literal():
    a = np.random.default_rng(0).normal(size=(5, 4))
    a.flat[[0, 5, 10, 19]] = [math.nan, math.inf, -math.inf, math.nan]
    obj = {"a": a, "l": list(NONFINITE) * 3, "t": tuple(NONFINITE), "d": {str(i): x for i, x in enumerate(NONFINITE)},
           "s": [np.float32(x) for x in NONFINITE]}
    for tag in (False, True):
        for kw in ({}, {"indent": 2, "sort_keys": True}, {"separators": (",", ":")}):
            strict_loads(dumps(obj, tag=tag, **kw))  # raises on a NaN/Infinity literal
    with pytest.raises(ValueError):
        strict_loads(json.dumps(math.inf))  # the check does catch what json writes by default


def test_the_tagged_form_round_trips_exactly():
    obj = {"growth": math.inf, "lower": -math.inf, "none": None, "nan": math.nan, "s": "inf",
           "l": [1.0, [math.nan, -0.0, {"x": math.inf}]], "n": 3}
    text = dumps(obj, tag=True)
    strict_loads(text)
    assert same(loads(text), obj)
    assert same(untag(json.loads(text)), obj)
    assert loads(text)["s"] == "inf"  # a string value is never mistaken for a float


def test_a_tag_with_an_unknown_name_is_refused_and_a_larger_object_is_data():
    with pytest.raises(ValueError, match="__float__"):
        loads('{"__float__": "Infinity"}')
    with pytest.raises(ValueError):
        untag([{FLOAT_TAG: "big"}])
    assert loads('{"__float__": "inf", "other": 1}') == {"__float__": "inf", "other": 1}


def test_files_written_before_the_rule_still_load():
    assert same(loads('{"g": Infinity, "l": [NaN, -Infinity, 1.5]}'), {"g": math.inf, "l": [math.nan, -math.inf, 1.5]})


def test_unknown_objects_need_a_default():
    with pytest.raises(TypeError, match="complex"):
        to_jsonable(1 + 2j)
    assert dumps({"z": 1 + 2j}, default=str) == '{"z": "(1+2j)"}'
    assert dumps([Fraction(1, 4), Fraction(1, 3)], default=float) == json.dumps([0.25, 1 / 3])


def test_plain_finite_trees_are_written_as_json_writes_them():
    doc = json.loads((ROOT / "paper_figures" / "manifest.json").read_text(encoding="utf-8"))
    committed = (ROOT / "paper_figures" / "manifest.json").read_bytes()
    assert (dumps(doc, indent=2, sort_keys=True) + "\n").encode() == committed
    obj = {"b": [1, 2.5, "é", None, True], "a": {"x": -0.0}}
    for kw in ({}, {"indent": 1}, {"sort_keys": True, "separators": (",", ":")}, {"ensure_ascii": False}):
        assert dumps(obj, **kw) == json.dumps(obj, **kw)


def test_write_is_atomic_and_ends_with_a_newline(tmp_path):
    p = tmp_path / "doc.json"
    assert jsonio.write(p, {"g": math.inf}, indent=1) == p
    assert p.read_text() == '{\n "g": null\n}\n'
    with pytest.raises(TypeError):
        jsonio.write(p, {"g": object()})
    assert p.read_text() == '{\n "g": null\n}\n'  # the failed write left the old file
    assert sorted(x.name for x in tmp_path.iterdir()) == ["doc.json"]  # and no temporary


# ------------------------------------------------------------------ the callers keep their meaning

def test_a_proof_with_no_bound_is_strict_json_with_null_growth():
    from workbench.certificates.exact import Proof

    p = Proof("undecided", "none", math.inf, math.nan, 0.0, math.nan, "no bound",
              details={"rho": np.float64(1.5), "per_mode": np.array([math.inf, 0.5])})
    doc = strict_loads(json.dumps(p.to_json()))
    assert doc["growth"] is None and doc["growth_lower"] is None and doc["roundoff"] is None
    assert doc["details"] == {"rho": 1.5, "per_mode": [None, 0.5]}


def test_a_certificate_export_with_non_finite_params_is_strict_and_loads(tmp_path):
    from workbench.certificates import certify
    from workbench.certificates.export import export_certificate, load_certificate
    from workbench.sets import Box

    A = np.array([[0.5, 0.1], [0.0, 0.4]])
    cert = certify("lmi-logdet", A, Box.symmetric([1.0, 1.0]), disturbance="unit-box", verify=False)
    cert = replace(cert, params={**cert.params, "bound": math.inf, "per_axis": np.array([math.nan, 1.0])})
    path = export_certificate(cert, tmp_path)
    doc = strict_loads(path.read_text())
    assert doc["params"]["bound"] is None and doc["params"]["per_axis"] == [None, 1.0]
    back = load_certificate(path)
    assert back.status == cert.verdict == "proved"
    assert np.array_equal(back.A_cl, A)


def test_cache_entries_are_strict_and_parameters_come_back_exactly(tmp_path):
    from workbench.certificates import cache

    params = {"growth": math.inf, "lower": -math.inf, "gap": math.nan, "s": 3, "name": "inf",
              "arr": np.array([1.0, -np.inf, np.nan]), "t": (math.inf, 2), "i": np.int64(5)}
    path = tmp_path / "e.json"
    assert cache.store(path, {"params": cache._enc(params)})
    strict_loads(path.read_text())
    back = cache._dec(cache.load(path)["params"])
    assert same({k: v for k, v in back.items() if k not in ("arr", "i")},
                {k: v for k, v in params.items() if k not in ("arr", "i")})
    assert back["arr"].dtype == np.float64 and np.array_equal(back["arr"], params["arr"], equal_nan=True)
    assert back["i"] == 5 and back["i"].dtype == np.int64


def test_sweep_rows_keep_an_inf_metric_and_old_rows_still_load(tmp_path):
    from workbench import sweep

    row = {"key": "k1", "status": "ok", "jsr_upper": math.inf, "gap": math.nan, "n": 2, "note": "inf"}
    sweep._write_part(tmp_path, row)
    strict_loads((tmp_path / "k1.json").read_text())
    assert same(sweep._load_part(tmp_path / "k1.json"), row)
    old = tmp_path / "k0.json"
    old.write_text(json.dumps({**row, "key": "k0"}, allow_nan=True))  # the form written before
    assert same(sweep._load_part(old), {**row, "key": "k0"})


def test_sweep_keys_of_the_stored_studies_are_unchanged():
    """The keys in the committed tables were hashed from json.dumps(allow_nan=True); the tagged
    form writes the same bytes for finite values, so every stored key is still the spec's."""
    from workbench.studies import MODULES, get_study
    from workbench.studies.results import RESULTS_DIR

    for name in MODULES:
        keys = set(pd.read_parquet(RESULTS_DIR / f"{name}.parquet", columns=["key"])["key"])
        assert keys == {c.key for c in get_study(name).spec(False).configurations()}, name


def test_the_committed_results_and_their_json_cells_load():
    from workbench.studies.results import RESULTS_DIR

    files = sorted(RESULTS_DIR.glob("*.parquet"))
    assert files
    cells = 0
    for f in files:
        df = pd.read_parquet(f)
        for c in df.columns:
            for v in df[c]:
                if isinstance(v, str) and v.startswith(("[", "{")):
                    loads(v)
                    cells += 1
    assert cells > 0


def test_report_json_is_strict_with_null_for_nan_and_inf():
    from workbench.report import render

    df = pd.DataFrame({"x": [1.0, math.nan, math.inf, -math.inf], "n": [1, 2, 3, 4], "z": [1j, 2, 3, 4]})
    rows = strict_loads(render(df, "json"))
    assert [r["x"] for r in rows] == [1.0, None, None, None]
    assert [r["n"] for r in rows] == [1, 2, 3, 4] and rows[0]["z"] == "1j"


# ------------------------------------------------------------------ one helper

#: json.dump/json.dumps calls allowed outside jsonio.py (module: reason). None today.
ALLOWED: dict[str, str] = {}


def test_no_module_writes_json_but_through_jsonio():
    bad = []
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(PACKAGE).as_posix()
        if rel == "jsonio.py" or rel in ALLOWED:
            continue
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and \
                    node.func.attr in ("dump", "dumps") and isinstance(node.func.value, ast.Name) and \
                    node.func.value.id == "json":
                bad.append(f"{rel}:{node.lineno}")
            if isinstance(node, ast.keyword) and node.arg == "allow_nan":
                bad.append(f"{rel}:{node.value.lineno} allow_nan=")
    assert not bad, f"JSON written outside workbench.jsonio: {bad}"
