"""On-disk cache of certificates, keyed by content, stored as JSON and re-checked on read.

``cached_certify(name, A_cl, W, ...)`` returns what ``certify(name, A_cl, W, ...)`` returns, and
stores it under a SHA-256 of everything the result depends on: the bytes of A_cl (float64, C
order), W (its JSON form, ``export.set_to_json``), the certificate name, the disturbance label,
the options, and a hash of the source of ``workbench.certificates`` and ``workbench.sets`` (a
code change invalidates every entry).

Nothing read from disk is trusted. An entry is a JSON document (never a pickle: a planted
``*.pkl`` is not opened, and no entry can run code when read) holding the set, A_cl, W, the
construction's parameters and its sampled falsification record. On a read

* the entry must name the same key, certificate and disturbance, and carry the caller's A_cl
  (bit for bit) and W (the same JSON form), else it is refused;
* the set is rebuilt from its JSON form and its verdict re-derived against the caller's A_cl
  and W by the exact check the construction used (``exact.check_rpi``; the mRPI theorem for the
  stored set, ``mrpi.mrpi_proof(..., F=set)``, for 'mrpi-eps'); the stored proof is not read;
* the re-derived verdict must equal the stored one, else the entry is refused (a set shrunk or
  relabelled on disk), removed and rebuilt.

The construction and its sampled falsification record are cached; the exact check is re-run
on every hit (see ``cached_certify``): for the 28 certificates × disturbance models of
``workbench certificates``, 0.8 s of CPU on hits against 5.3 s to build, prove and sample them
(the mRPI sets' sampled pass, one gauge LP per point over 4000–11000 generators, is most of
it). A sampled falsification record read back can only lower a verdict
(``Certificate.verdict``), never raise it.

Where: ``$WORKBENCH_CACHE`` (a directory) if set, else ``~/.cache/workbench`` (``$XDG_CACHE_HOME``
respected); ``WORKBENCH_CACHE=off`` (or ``0``/``none``) disables the cache. Entries are written
atomically (a temporary file in the same directory, then ``os.replace``), so a concurrent reader
sees either nothing or a whole file; a file that cannot be read back (truncated, corrupt,
refused) is ignored, removed and rebuilt.
"""

from __future__ import annotations

import dataclasses
import hashlib
import os
import pickle
import tempfile
import time
from dataclasses import replace
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from .. import jsonio
from . import certify
from .base import Certificate, Verification
from .exact import Proof, check_rpi
from .export import set_from_json, set_to_json
from .mrpi import mrpi_proof

ENV = "WORKBENCH_CACHE"
_OFF = {"off", "0", "none", "false", "no", ""}
#: Bumped when the entry format changes (1: pickles, never read now; 2: JSON, re-checked).
FORMAT = 2
#: An entry larger than this is not parsed (the paper's largest, mrpi-eps in 12-D, is ~2 MB).
MAX_ENTRY_BYTES = 256 * 2**20
SUFFIX = ".json"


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


def _set_form(W: Any) -> str | None:
    """W's canonical JSON form, or None for a set type the certificate format does not cover."""
    try:
        return jsonio.dumps(set_to_json(W), sort_keys=True, tag=True)
    except (ValueError, TypeError, AttributeError):
        return None


def cache_key(name: str, A_cl: Any, W: Any, disturbance: str = "", options: dict | None = None) -> str:
    """Content hash of one certificate's inputs (module docstring)."""
    h = hashlib.sha256()
    A = np.ascontiguousarray(np.asarray(A_cl, dtype=np.float64))
    h.update(f"workbench-certificate/{FORMAT}/{code_hash()}/{name}/{disturbance}/{A.shape}".encode())
    h.update(A.tobytes())
    form = _set_form(W)
    # a W without a JSON form is hashed by its pickle (hashed only: such entries are not stored)
    h.update(form.encode() if form is not None else pickle.dumps(W, protocol=4))
    h.update(repr(sorted((options or {}).items())).encode())
    return h.hexdigest()


# ------------------------------------------------------------------ params as tagged JSON
def _enc(v: Any) -> Any:
    """JSON form of a parameter value that ``_dec`` turns back into the same value (arrays and
    tuples tagged; non-finite floats in ``jsonio``'s tagged form, which ``store`` writes and
    ``load`` reads back); TypeError for anything else."""
    if v is None or isinstance(v, (bool, str)):
        return v
    if isinstance(v, (int, float)):
        return v
    if isinstance(v, np.ndarray):
        if v.dtype.kind not in "biuf":
            raise TypeError(f"cache: no JSON form for an array of dtype {v.dtype}")
        return {"__ndarray__": v.tolist(), "dtype": v.dtype.str, "shape": list(v.shape)}
    if isinstance(v, (np.bool_, np.integer, np.floating)):
        return {"__scalar__": v.item(), "dtype": v.dtype.str}
    if isinstance(v, tuple):
        return {"__tuple__": [_enc(x) for x in v]}
    if isinstance(v, list):
        return [_enc(x) for x in v]
    if isinstance(v, dict):
        if not all(isinstance(k, str) for k in v):
            raise TypeError("cache: parameter dicts need string keys")
        if any(k.startswith("__") for k in v):
            raise TypeError("cache: parameter keys starting with '__' are reserved")
        return {k: _enc(x) for k, x in v.items()}
    raise TypeError(f"cache: no JSON form for a parameter of type {type(v).__name__}")


def _dec(v: Any) -> Any:
    if isinstance(v, list):
        return [_dec(x) for x in v]
    if isinstance(v, dict):
        if "__ndarray__" in v:
            dt = np.dtype(str(v["dtype"]))
            if dt.kind not in "biuf":
                raise ValueError(f"cache: array dtype {dt} refused")
            return np.asarray(v["__ndarray__"], dtype=dt).reshape([int(x) for x in v["shape"]])
        if "__scalar__" in v:
            dt = np.dtype(str(v["dtype"]))
            if dt.kind not in "biuf":
                raise ValueError(f"cache: scalar dtype {dt} refused")
            return dt.type(v["__scalar__"])
        if "__tuple__" in v:
            return tuple(_dec(x) for x in v["__tuple__"])
        return {str(k): _dec(x) for k, x in v.items()}
    return v


# ------------------------------------------------------------------ entries
def entry_json(cert: Certificate, key: str) -> dict:
    """The cache entry of a certificate built by ``certify`` (its A_cl and W recorded)."""
    if cert.A_cl is None or cert.W is None:
        raise TypeError("cache: the certificate does not carry A_cl and W")
    ver = None if cert.verification is None else _enc(dataclasses.asdict(cert.verification))
    return {"format": FORMAT, "key": key, "certificate": cert.name, "disturbance": cert.disturbance,
            "heuristic": bool(cert.heuristic), "status": str(cert.status),
            "compute_time": float(cert.compute_time), "verdict": cert.verdict,
            "A_cl": np.asarray(cert.A_cl, float).tolist(), "W": set_to_json(cert.W),
            "set": set_to_json(cert.set), "params": _enc(dict(cert.params)), "verification": ver}


def recheck(name: str, E: Any, A: np.ndarray, W: Any, params: dict) -> Proof:
    """The exact verdict of a stored set for (A, W), as ``certificates.prove`` derives it (no
    repair): the mRPI theorem for the stored set for 'mrpi-eps', ``check_rpi`` otherwise."""
    if name == "mrpi-eps":
        return mrpi_proof(A, W, dict(params), F=E)
    return check_rpi(E, A, W)


def _refuse(why: str) -> None:
    raise ValueError(why)


def entry_certificate(doc: Any, key: str, name: str, A: np.ndarray, W: Any, disturbance: str) -> Certificate:
    """The certificate of an entry for the caller's (name, A, W, disturbance), its verdict
    re-derived (module docstring); ValueError when the entry is refused."""
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        _refuse("not an entry of this format")
    if doc.get("key") != key or doc.get("certificate") != name or doc.get("disturbance") != disturbance:
        _refuse("the entry names other inputs")
    stored_A = np.asarray(doc.get("A_cl"), dtype=float)
    if stored_A.shape != A.shape or not np.array_equal(stored_A, A):
        _refuse("the entry's A_cl is not the caller's")
    if jsonio.dumps(doc.get("W"), sort_keys=True, tag=True) != _set_form(W):
        _refuse("the entry's W is not the caller's")
    stored_verdict = doc.get("verdict")
    params = _dec(doc.get("params") or {})
    if not isinstance(params, dict):
        _refuse("params is not an object")
    status, heuristic = doc.get("status"), doc.get("heuristic")
    if not isinstance(status, str) or not isinstance(heuristic, bool):
        _refuse("status/heuristic malformed")
    compute_time = float(doc.get("compute_time") or 0.0)
    ver_doc = doc.get("verification")
    verification = None
    if ver_doc is not None:
        fields = {f.name for f in dataclasses.fields(Verification)}
        ver = _dec(ver_doc)
        if not isinstance(ver, dict) or not set(ver) <= fields:
            _refuse("verification malformed")
        verification = Verification(**ver)
    set_doc = doc.get("set")
    if set_doc is None:
        if stored_verdict != "none":
            _refuse("no set, but a verdict")
        return Certificate(name, None, heuristic, params=params, status=status, compute_time=compute_time,
                           verification=verification, disturbance=disturbance, A_cl=A, W=W)
    E = set_from_json(set_doc, A.shape[0], where="cache entry set")
    t0 = time.perf_counter()
    proof = recheck(name, E, A, W, params)
    cert = Certificate(name, E, heuristic, params={**params, "cache_recheck_s": time.perf_counter() - t0},
                       status=status, compute_time=compute_time, verification=verification,
                       disturbance=disturbance, proof=proof, A_cl=A, W=W)
    if cert.verdict != stored_verdict:
        _refuse(f"the stored verdict {str(stored_verdict)[:20]!r} is not the re-derived {cert.verdict!r}")
    return cert


def load(path: Path) -> Any | None:
    """The JSON document at ``path``, or None if it is missing or unreadable (then removed).
    Only JSON is parsed; nothing in the file is executed."""
    try:
        if path.stat().st_size > MAX_ENTRY_BYTES:
            raise ValueError("entry too large")
        with open(path, "rb") as fh:
            return jsonio.loads(fh.read().decode("utf-8"))
    except FileNotFoundError:
        return None
    except (OSError, ValueError, UnicodeDecodeError, RecursionError):  # a corrupt entry is rebuilt
        _remove(path)
        return None


def _remove(path: Path) -> None:
    try:
        path.unlink()
    except OSError:
        pass


def store(path: Path, obj: Any) -> bool:
    """Write the JSON document ``obj`` atomically to ``path``; False (and nothing written) if that fails."""
    try:
        text = jsonio.dumps(obj, tag=True)
    except (TypeError, ValueError):
        return False
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)
        try:
            with os.fdopen(fd, "w", encoding="utf-8") as fh:
                fh.write(text)
                fh.flush()
                os.fsync(fh.fileno())
            os.replace(tmp, path)
        finally:
            if os.path.exists(tmp):
                os.unlink(tmp)
        return True
    except OSError:
        return False


def cached_certify(name: str, A_cl: Any, W: Any, *, disturbance: str = "", **options: Any) -> Any:
    """``certificates.certify(name, A_cl, W, disturbance=…, **options)``, cached on disk by content.

    ``params['cache']`` of the result says 'hit', 'miss' (or 'refused' when an entry was found
    and failed its re-check, then rebuilt) or 'off'. A hit costs the JSON parse and the exact
    check (``params['cache_recheck_s']``); the construction and the sampled pass are not re-run.
    """
    where = cache_dir()
    if where is None:
        return _tagged(certify(name, A_cl, W, disturbance=disturbance, **options), "off")
    A = np.ascontiguousarray(np.asarray(A_cl, dtype=np.float64))
    key = cache_key(name, A, W, disturbance, options)
    path = where / f"{name}-{key}{SUFFIX}"
    doc = load(path)
    how = "miss"
    if doc is not None:
        try:
            return _tagged(entry_certificate(doc, key, name, A, W, disturbance), "hit")
        except (ValueError, TypeError, KeyError, np.linalg.LinAlgError):  # refused: rebuilt below
            _remove(path)
            how = "refused"
    cert = certify(name, A_cl, W, disturbance=disturbance, **options)
    try:
        store(path, entry_json(cert, key))
    except (TypeError, ValueError):  # no JSON form (a W or parameter type): not cached
        pass
    return _tagged(cert, how)


def _tagged(cert: Certificate, how: str) -> Certificate:
    return replace(cert, params={**cert.params, "cache": how})


__all__ = ["ENV", "cache_dir", "cache_key", "cached_certify", "code_hash", "entry_certificate",
           "entry_json", "load", "recheck", "store"]
