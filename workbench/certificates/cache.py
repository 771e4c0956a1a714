"""On-disk cache of certificates, keyed by content.

``cached_certify(name, A_cl, W, ...)`` returns what ``certify(name, A_cl, W, ...)`` returns, and
stores it under a SHA-256 of everything the result depends on: the bytes of A_cl (float64, C
order), the pickled disturbance set W, the certificate name, the disturbance label, the options,
and a hash of the source of ``workbench.certificates`` and ``workbench.sets`` (a code change
invalidates every entry). A hit therefore returns the certificate of exactly that input, proved
by the code that would compute it now.

Where: ``$WORKBENCH_CACHE`` (a directory) if set, else ``~/.cache/workbench`` (``$XDG_CACHE_HOME``
respected); ``WORKBENCH_CACHE=off`` (or ``0``/``none``) disables the cache. Entries are written
atomically (a temporary file in the same directory, then ``os.replace``), so a concurrent reader
sees either nothing or a whole file; a file that cannot be read back (truncated, corrupt, from
another Python) is ignored, removed and rebuilt. The cache holds pickles of this process's own
results only: do not point it at a directory other users can write.
"""

from __future__ import annotations

import hashlib
import os
import pickle
import tempfile
from dataclasses import replace
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from . import certify
from .base import Certificate

ENV = "WORKBENCH_CACHE"
_OFF = {"off", "0", "none", "false", "no", ""}
#: Bumped when the entry format changes.
FORMAT = 1


def cache_dir() -> Path | None:
    """The certificate cache directory, or None when the cache is disabled."""
    env = os.environ.get(ENV)
    if env is not None:
        return None if env.strip().lower() in _OFF else Path(env).expanduser() / "certificates"
    base = os.environ.get("XDG_CACHE_HOME") or "~/.cache"
    return Path(base).expanduser() / "workbench" / "certificates"


@lru_cache(maxsize=1)
def code_hash() -> str:
    """SHA-256 of the source of ``workbench.certificates`` and ``workbench.sets``."""
    root = Path(__file__).resolve().parents[1]
    h = hashlib.sha256()
    files = sorted([*root.joinpath("certificates").glob("*.py"), *root.joinpath("sets").glob("*.py")])
    for f in files:
        h.update(f.name.encode())
        h.update(f.read_bytes())
    return h.hexdigest()


def cache_key(name: str, A_cl: Any, W: Any, disturbance: str = "", options: dict | None = None) -> str:
    """Content hash of one certificate's inputs (module docstring)."""
    h = hashlib.sha256()
    A = np.ascontiguousarray(np.asarray(A_cl, dtype=np.float64))
    h.update(f"workbench-certificate/{FORMAT}/{code_hash()}/{name}/{disturbance}/{A.shape}".encode())
    h.update(A.tobytes())
    h.update(pickle.dumps(W, protocol=4))
    h.update(repr(sorted((options or {}).items())).encode())
    return h.hexdigest()


def load(path: Path) -> Any | None:
    """The cached object at ``path``, or None if it is missing or unreadable (then removed)."""
    try:
        with open(path, "rb") as fh:
            return pickle.load(fh)
    except FileNotFoundError:
        return None
    except Exception:  # noqa: BLE001 - a corrupt entry is rebuilt, never trusted
        try:
            path.unlink()
        except OSError:
            pass
        return None


def store(path: Path, obj: Any) -> bool:
    """Write ``obj`` atomically to ``path``; False (and nothing written) if that fails."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)
        try:
            with os.fdopen(fd, "wb") as fh:
                pickle.dump(obj, fh, protocol=pickle.HIGHEST_PROTOCOL)
                fh.flush()
                os.fsync(fh.fileno())
            os.replace(tmp, path)
        finally:
            if os.path.exists(tmp):
                os.unlink(tmp)
        return True
    except (OSError, pickle.PicklingError, TypeError, AttributeError):
        return False


def cached_certify(name: str, A_cl: Any, W: Any, *, disturbance: str = "", **options: Any) -> Any:
    """``certificates.certify(name, A_cl, W, disturbance=…, **options)``, cached on disk by content.

    ``params['cache']`` of the result says 'hit' or 'miss' (or 'off').
    """
    where = cache_dir()
    if where is None:
        return _tagged(certify(name, A_cl, W, disturbance=disturbance, **options), "off")
    path = where / f"{name}-{cache_key(name, A_cl, W, disturbance, options)}.pkl"
    cert = load(path)
    if isinstance(cert, Certificate):
        return _tagged(cert, "hit")
    cert = certify(name, A_cl, W, disturbance=disturbance, **options)
    store(path, cert)
    return _tagged(cert, "miss")


def _tagged(cert: Certificate, how: str) -> Certificate:
    return replace(cert, params={**cert.params, "cache": how})


__all__ = ["ENV", "cache_dir", "cache_key", "cached_certify", "code_hash", "load", "store"]
