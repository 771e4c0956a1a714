"""The certificate cache trusts nothing on disk: no pickle is ever loaded, a tampered entry is
refused (rebuilt to its true verdict), and a clean entry still hits without a construction."""

import json
import os
import pickle

import numpy as np
import pytest

import workbench.certificates.cache as cache
from workbench.certificates import certify
from workbench.sets import Box

A = np.array([[0.5, 0.1], [0.0, 0.4]])
W = Box.symmetric(np.array([0.1, 0.2]))


@pytest.fixture
def constructions(monkeypatch):
    count = {"n": 0}
    real = cache.certify

    def counting(*a, **k):
        count["n"] += 1
        return real(*a, **k)

    monkeypatch.setattr(cache, "certify", counting)
    return count


class _Payload:
    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


def test_a_planted_pickle_is_never_executed(cache_dir, tmp_path, constructions):
    marker = tmp_path / "PWNED"
    cache_dir.mkdir(parents=True)
    key = cache.cache_key("lmi-trace", A, W, "w", {})
    blob = pickle.dumps(_Payload(marker))
    for name in (f"lmi-trace-{key}.pkl", f"lmi-trace-{key}.json", "anything.pkl"):
        (cache_dir / name).write_bytes(blob)
    cert = cache.cached_certify("lmi-trace", A, W, disturbance="w")
    assert not marker.exists()
    assert cert.verdict == "proved" and cert.params["cache"] == "miss" and constructions["n"] == 1
    assert cache.cached_certify("lmi-trace", A, W, disturbance="w").params["cache"] == "hit"
    assert constructions["n"] == 1 and not marker.exists()
    assert (cache_dir / "anything.pkl").exists()  # old pickles are left alone, never opened


@pytest.mark.parametrize("name", ["lmi-trace", "lmi-logdet", "mrpi-eps"])
def test_a_shrunk_set_with_a_forged_status_is_refused_and_rebuilt(cache_dir, constructions, name):
    first = cache.cached_certify(name, A, W, disturbance="w")
    assert first.verdict == "proved" and constructions["n"] == 1
    (path,) = cache_dir.glob(f"{name}-*.json")
    doc = json.loads(path.read_text())
    s = doc["set"]
    factor = 0.3 if name == "mrpi-eps" else 0.5
    for k in ("generators", "shape", "radius"):
        if k in s:
            s[k] = (np.asarray(s[k]) * (factor**2 if k == "shape" else factor)).tolist()
    doc["verdict"] = "proved"
    path.write_text(json.dumps(doc))
    again = cache.cached_certify(name, A, W, disturbance="w")
    assert again.params["cache"] == "refused" and constructions["n"] == 2
    assert again.verdict == "proved" and cache.set_to_json(again.set) == cache.set_to_json(first.set)
    assert cache.cached_certify(name, A, W, disturbance="w").params["cache"] == "hit"
    assert constructions["n"] == 2


def test_a_shrunk_set_relabelled_as_refuted_is_served_with_its_true_verdict(cache_dir):
    """Even when the stored verdict is made to match, the re-check decides: never proved."""
    cache.cached_certify("lmi-trace", A, W, disturbance="w")
    (path,) = cache_dir.glob("*.json")
    doc = json.loads(path.read_text())
    doc["set"]["shape"] = (np.asarray(doc["set"]["shape"]) * 0.25).tolist()
    truth = cache.recheck("lmi-trace", cache.set_from_json(doc["set"], 2), A, W, {})
    assert truth.verdict == "refuted"
    doc["verdict"] = "refuted"
    path.write_text(json.dumps(doc))
    hit = cache.cached_certify("lmi-trace", A, W, disturbance="w")
    assert hit.verdict == "refuted" and not hit.verified


def test_an_entry_for_other_inputs_is_refused(cache_dir, constructions):
    cache.cached_certify("lmi-trace", A, W, disturbance="w")
    (path,) = cache_dir.glob("*.json")
    doc = json.loads(path.read_text())
    doc["W"]["radius"] = [0.01, 0.02]  # the proof would be for W/10
    path.write_text(json.dumps(doc))
    again = cache.cached_certify("lmi-trace", A, W, disturbance="w")
    assert again.params["cache"] == "refused" and constructions["n"] == 2 and again.verdict == "proved"


def test_hit_equals_a_fresh_certificate(cache_dir):
    for name in ("lmi-logdet", "mrpi-eps", "lyapunov-covariance", "box-iteration"):
        miss = cache.cached_certify(name, A, W, disturbance="w")
        hit = cache.cached_certify(name, A, W, disturbance="w")
        fresh = certify(name, A, W, disturbance="w")
        assert (miss.params["cache"], hit.params["cache"]) == ("miss", "hit"), name
        assert hit.verdict == fresh.verdict and hit.proof.verdict == fresh.proof.verdict
        assert hit.verification == fresh.verification
        assert {k: v for k, v in hit.params.items() if not k.endswith("_s") and k not in ("cache",)}.keys() >= \
            {k for k in fresh.params if not k.endswith("_s")}
