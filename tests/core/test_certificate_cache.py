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


def test_an_entry_written_by_other_code_is_never_read(cache_dir, monkeypatch):
    """The key hashes the source of ``workbench.certificates`` and ``workbench.sets``: after a code
    change (here: the proof type's) an old entry lies under another name and is not opened, and
    one copied under the new name is refused (it names another key) and rebuilt."""
    cache.cached_certify("lyapunov-covariance", A, W, disturbance="w")
    (old,) = cache_dir.glob("*.json")
    monkeypatch.setattr(cache, "code_hash", lambda: "0" * 64)
    new_key = cache.cache_key("lyapunov-covariance", A, W, "w", {})
    assert new_key not in old.name
    first = cache.cached_certify("lyapunov-covariance", A, W, disturbance="w")
    assert first.params["cache"] == "miss"
    (new,) = [p for p in cache_dir.glob("*.json") if p != old]
    new.write_bytes(old.read_bytes())  # the old entry under the new name: its key is the old one
    again = cache.cached_certify("lyapunov-covariance", A, W, disturbance="w")
    assert again.params["cache"] == "refused" and again.verdict == first.verdict
