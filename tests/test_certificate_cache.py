"""The on-disk certificate cache: keyed by content, atomic, corrupt entries rebuilt."""

import numpy as np

from workbench.certificates import certify
from workbench.certificates import cache
from workbench.sets import Box

A = np.array([[0.5, 0.1], [0.0, 0.4]])
W = Box.symmetric(np.array([0.1, 0.2]))


def test_miss_then_hit_returns_the_same_certificate(cache_dir):
    first = cache.cached_certify("lyapunov-covariance", A, W, disturbance="w")
    second = cache.cached_certify("lyapunov-covariance", A, W, disturbance="w")
    assert first.params["cache"] == "miss" and second.params["cache"] == "hit"
    fresh = certify("lyapunov-covariance", A, W, disturbance="w")
    assert second.verdict == fresh.verdict
    np.testing.assert_array_equal(second.set.Q, fresh.set.Q)
    assert len(list(cache_dir.glob("*.json"))) == 1 and not list(cache_dir.glob("*.tmp"))


def test_key_changes_with_every_input():
    k = cache.cache_key("lmi-trace", A, W, "w", {})
    assert k == cache.cache_key("lmi-trace", A.copy(), Box.symmetric(np.array([0.1, 0.2])), "w", {})
    assert k != cache.cache_key("lmi-logdet", A, W, "w", {})
    assert k != cache.cache_key("lmi-trace", A + 1e-15, W, "w", {})
    assert k != cache.cache_key("lmi-trace", A, Box.symmetric(np.array([0.1, 0.2000001])), "w", {})
    assert k != cache.cache_key("lmi-trace", A, W, "other", {})
    assert k != cache.cache_key("lmi-trace", A, W, "w", {"lam": 0.5})


def test_corrupt_entry_is_ignored_and_rebuilt(cache_dir):
    cache.cached_certify("box-iteration", A, W)
    (path,) = cache_dir.glob("*.json")
    path.write_bytes(b"not json {")
    again = cache.cached_certify("box-iteration", A, W)
    assert again.params["cache"] == "miss" and again.set is not None
    assert cache.cached_certify("box-iteration", A, W).params["cache"] == "hit"


def test_off_disables_the_cache(monkeypatch, tmp_path):
    monkeypatch.setenv(cache.ENV, "off")
    assert cache.cache_dir() is None
    assert cache.cached_certify("box-iteration", A, W).params["cache"] == "off"
