"""load_certificate trusts nothing in the file (issue 25 item 2): tampered sets, W, A_cl and
statuses are re-checked to their true verdict or refused with a ValueError naming the file and
the key."""

from __future__ import annotations

import json

import numpy as np
import pytest

from workbench.certificates import certify
from workbench.certificates.export import export_certificate, load_certificate
from workbench.sets import Box

A = np.array([[1.0, 1.0], [0.0, 1.0]]) + np.array([[1.0], [1.0]]) @ (-np.array([[1.17, 1.03]]))
W = Box.symmetric([1.0, 1.0])


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("certs")
    out = {}
    for name in ("lmi-logdet", "mrpi-eps", "box-iteration", "lyapunov-paper"):
        cert = certify(name, A, W, disturbance="unit-box", verify=False)
        out[name] = (cert, json.loads(export_certificate(cert, d).read_text()))
    return out


def _write(tmp_path, doc, name="c.json"):
    p = tmp_path / name
    p.write_text(json.dumps(doc) if not isinstance(doc, str) else doc)
    return p


def test_untampered_files_load_with_their_verdict_re_derived(files, tmp_path):
    for name, (cert, doc) in files.items():
        back = load_certificate(_write(tmp_path, doc))
        assert back.status == cert.verdict, (name, back.exact.reason if back.exact else None)
        assert back.stored_status == doc["status"] and back.exact is not None


@pytest.mark.parametrize("name", ["lmi-logdet", "mrpi-eps"])
def test_a_set_shrunk_by_half_is_not_proved(files, tmp_path, name):
    cert, doc = files[name]
    doc = json.loads(json.dumps(doc))
    S = doc["set"]
    if S["type"] == "ellipsoid":
        S["shape"] = (0.25 * np.asarray(S["shape"])).tolist()
    elif S["type"] == "zonotope":
        S["generators"] = (0.5 * np.asarray(S["generators"])).tolist()
    else:
        S["radius"] = (0.5 * np.asarray(S["radius"])).tolist()
    back = load_certificate(_write(tmp_path, doc))
    assert doc["status"] == "proved" and back.stored_status == "proved"
    assert back.status == "refuted" and not back.proved


def test_a_refuted_set_relabelled_proved_is_refuted(files, tmp_path):
    cert, doc = files["lyapunov-paper"]
    assert cert.verdict == "refuted"
    doc = {**doc, "status": "proved", "proof": {**doc["proof"], "verdict": "proved"}}
    back = load_certificate(_write(tmp_path, doc))
    assert back.status == "refuted" and back.stored_status == "proved"


@pytest.mark.parametrize("name", ["lmi-logdet", "mrpi-eps"])
def test_a_w_scaled_by_ten_is_not_proved(files, tmp_path, name):
    cert, doc = files[name]
    doc = {**doc, "W": {**doc["W"], "radius": (10 * np.asarray(doc["W"]["radius"])).tolist()}}
    back = load_certificate(_write(tmp_path, doc))
    assert back.status in ("refuted", "undecided") and not back.proved


@pytest.mark.parametrize("mutate,match", [
    (lambda d: d.update(A_cl=np.eye(3).tolist()), "rows, expected 3|dim"),
    (lambda d: d.update(A_cl=[[float("inf"), 0.0], [0.0, 0.5]]), "inf or NaN"),
    (lambda d: d.update(status="PROVED!!"), "key 'status'"),
    (lambda d: d.update(dim=5), "key 'dim'"),
    (lambda d: d.update(A_cl=[[0.5, 0.1]]), "square"),
    (lambda d: d.update(A_cl="eye"), "key 'A_cl'"),
    (lambda d: d.update(A_cl=[[0.5, "x"], [0.0, 0.5]]), "not a numeric array"),
    (lambda d: d.update(set={"type": "box", "center": [0.0, 0.0], "radius": [1.0, -1.0]}), "negative"),
    (lambda d: d.update(W={"type": "zonotope", "center": [0.0], "generators": [[1.0]]}), "key 'W'"),
    (lambda d: d.update(set={"type": "blob"}), "unknown type"),
    (lambda d: d.pop("certificate"), "no key 'certificate'"),
    (lambda d: d.update(params=[1, 2]), "key 'params'"),
])
def test_malformed_files_are_refused_naming_file_and_key(files, tmp_path, mutate, match):
    doc = json.loads(json.dumps(files["box-iteration"][1]))
    mutate(doc)
    p = _write(tmp_path, doc)
    with pytest.raises(ValueError, match=match) as exc:
        load_certificate(p)
    assert str(p) in str(exc.value)


def test_a_3x3_a_cl_against_a_12_d_set_is_refused(tmp_path):
    doc = {"certificate": "box-iteration", "disturbance": "x", "status": "proved", "dim": 12,
           "A_cl": (0.5 * np.eye(3)).tolist(),
           "W": {"type": "box", "center": [0.0] * 12, "radius": [1.0] * 12},
           "set": {"type": "box", "center": [0.0] * 12, "radius": [2.0] * 12}}
    with pytest.raises(ValueError, match="key 'dim'|rows, expected 3"):
        load_certificate(_write(tmp_path, doc))
    doc.pop("dim")
    with pytest.raises(ValueError, match="key 'set'.*12 rows, expected 3"):
        load_certificate(_write(tmp_path, doc))


def test_deeply_nested_json_and_nested_sets_are_refused(tmp_path):
    p = _write(tmp_path, "[" * 100000 + "]" * 100000)
    with pytest.raises(ValueError, match="nested too deeply|expected a JSON object"):
        load_certificate(p)
    box = {"type": "box", "center": [0.0, 0.0], "radius": [1.0, 1.0]}
    S = box
    for _ in range(10):
        S = {"type": "minkowski_sum", "terms": [S]}
    doc = {"certificate": "x", "disturbance": "x", "status": "proved", "A_cl": (0.5 * np.eye(2)).tolist(),
           "W": box, "set": S}
    with pytest.raises(ValueError, match="nested deeper"):
        load_certificate(_write(tmp_path, doc))


def test_an_oversized_a_cl_is_refused_before_it_is_built(tmp_path, monkeypatch):
    import workbench.certificates.export as export

    n = 1001
    doc = {"certificate": "x", "disturbance": "x", "status": "proved", "A_cl": [[0.0] * n] * n,
           "W": None, "set": None}
    with pytest.raises(ValueError, match="at most 1000x1000"):
        load_certificate(_write(tmp_path, doc))
    monkeypatch.setattr(export, "MAX_FILE_BYTES", 1000)
    with pytest.raises(ValueError, match="MB limit"):
        load_certificate(_write(tmp_path, doc))


def test_a_switched_record_with_an_unstable_mode_is_not_proved(tmp_path):
    from workbench.sets import Ellipsoid

    modes = [0.5 * np.eye(2), np.array([[1.2, 0.0], [0.0, 0.5]])]
    doc = {"certificate": "switched-cqlf", "disturbance": "x", "status": "proved", "A_cl_modes": modes,
           "W": {"type": "zonotope", "center": [0.0, 0.0], "generators": (0.1 * np.eye(2)).tolist()},
           "set": {"type": "ellipsoid", "center": [0.0, 0.0], "shape": np.eye(2).tolist()}}
    doc["A_cl_modes"] = [M.tolist() for M in modes]
    back = load_certificate(_write(tmp_path, doc))
    assert back.status == "refuted" and back.exact.details["modes"] == ["proved", "refuted"]
    doc["A_cl_modes"] = [modes[0].tolist(), (0.6 * np.eye(2)).tolist()]
    assert load_certificate(_write(tmp_path, doc)).status == "proved"
    assert Ellipsoid  # the set type the switched export writes
