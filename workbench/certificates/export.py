"""Certificates as JSON files, and back: reuse a proved set without recomputing it.

One file per certificate × disturbance model, with the keys
``certificate``, ``disturbance``, ``status`` (proved | refuted | undecided | none), ``dim``,
``A_cl`` (n×n) or ``A_cl_modes`` (a list of n×n matrices, for a switched model), ``W`` and
``set`` (each {"type": "box", "center", "radius"}, {"type": "zonotope", "center",
"generators" (n×m)}, {"type": "ellipsoid", "center", "shape"} with the ellipsoid
{x : (x − c)ᵀ shape⁻¹ (x − c) ≤ 1}, or {"type": "minkowski_sum", "terms": [...]}), ``proof``
(method, growth, margin, s and α where they apply, the witness when refuted) and ``params``.

Format version 2 adds ``proof.multipliers`` to every proved ellipsoid (and, for a switched
model, to each mode's proof under ``proof.check_rpi``): the S-procedure multipliers — ``tau``,
one per vertex of W in the order of ``exact.centred_vertices`` (sign vectors over a box's
positive widths or a zonotope's non-zero generators), or ``tau`` and ``mu`` for an ellipsoidal
(or relaxed) W — with the result of their ball-arithmetic check (``exact.ball_check_vertices``).
With them anyone can re-check the certificate without this package
(``scripts/recheck_certificates.py``: numpy, json and python-flint only). Version-1 files (no
multipliers) are read as before. A proof of several inclusions (every mode of a switched model)
carries the proof of each under ``proof.parts`` (a switched record: under ``proof.modes`` and
``proof.check_rpi``); older files without it load the same way, since no stored proof is read.

Loading trusts nothing in the file: the shapes, the finiteness, the size (``MAX_DIM``,
``MAX_FILE_BYTES``, ``MAX_SET_DEPTH``) and the stored status are validated, and the verdict is
re-derived from the loaded set, W and A_cl by the exact check (``exact.check_rpi``; for
'mrpi-eps' the mRPI theorem for the stored set, ``mrpi.mrpi_proof``; for a switched model
``check_rpi`` per mode, proved only when every mode is). The stored status is kept as
``stored_status`` and never used as the verdict; so are stored multipliers: ``check_rpi``
recomputes them and checks its own in ball arithmetic, whatever the file's version.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from .. import jsonio
from ..jsonio import to_jsonable
from ..sets import Box, ConvexSet, Ellipsoid, MinkowskiSum, Zonotope
from .base import Certificate
from .exact import Proof, check_rpi, conjunction
from .mrpi import S_CAP, mrpi_proof

#: 2: proofs carry their S-procedure multipliers (module docstring); 1 is still read.
FORMAT_VERSION = 2
READABLE_VERSIONS = (1, 2)
#: A certificate file larger than this is refused before it is parsed (a 1000-state A_cl in
#: JSON is about 25 MB).
MAX_FILE_BYTES = 64 * 2**20
#: Largest state dimension (and generator count per set) accepted on load.
MAX_DIM = 1000
MAX_GENERATORS = 200_000
#: Largest nesting of Minkowski-sum terms accepted on load.
MAX_SET_DEPTH = 4
STATUSES = ("proved", "refuted", "undecided", "none")


def set_to_json(S: ConvexSet | None) -> dict | None:
    """The JSON form of a Box, Zonotope, Ellipsoid or a Minkowski sum of them."""
    if S is None:
        return None
    if isinstance(S, Box):
        return {"type": "box", "center": S.center.tolist(), "radius": S.radius.tolist()}
    if isinstance(S, Zonotope):
        return {"type": "zonotope", "center": S.center.tolist(), "generators": S.G.tolist()}
    if isinstance(S, Ellipsoid):
        return {"type": "ellipsoid", "center": S.center.tolist(), "shape": S.Q.tolist()}
    if isinstance(S, MinkowskiSum):
        return {"type": "minkowski_sum", "terms": [set_to_json(T) for T in S.sets],
                "offset": np.asarray(S.offset, float).tolist()}
    raise ValueError(f"export: no JSON form for a set of type {type(S).__name__}")


def _array(v: Any, where: str, ndim: int, dim: int | None = None) -> np.ndarray:
    """A finite float array of ``ndim`` dimensions (first axis ``dim`` when given), else ValueError."""
    try:
        a = np.asarray(v, dtype=float)
    except (TypeError, ValueError, OverflowError) as exc:
        raise ValueError(f"{where}: not a numeric array ({str(exc).splitlines()[0][:80]})") from None
    if a.ndim != ndim:
        raise ValueError(f"{where}: expected a {ndim}-D array, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{where}: contains inf or NaN")
    if dim is not None and a.shape[0] != dim:
        raise ValueError(f"{where}: has {a.shape[0]} rows, expected {dim} (the dimension of A_cl)")
    return a


def set_from_json(d: dict, dim: int | None = None, *, where: str = "set", _depth: int = 0) -> ConvexSet:
    """Inverse of ``set_to_json``; errors name the key, a wrong dimension, or an unknown type.

    ``dim``: the state dimension the set must have (checked for every array)."""
    if _depth > MAX_SET_DEPTH:
        raise ValueError(f"certificate {where}: Minkowski sums nested deeper than {MAX_SET_DEPTH}")
    if not isinstance(d, dict):
        raise ValueError(f"certificate {where}: expected an object with a 'type', got {type(d).__name__}")
    try:
        kind = d["type"]
        if kind == "box":
            r = _array(d["radius"], f"{where}.radius", 1, dim)
            c = _array(d["center"], f"{where}.center", 1, len(r))
            if np.any(r < 0):
                raise ValueError(f"certificate {where}.radius: negative entries")
            return Box.symmetric(r, c)
        if kind == "zonotope":
            G = _array(d["generators"], f"{where}.generators", 2, dim)
            if G.shape[1] > MAX_GENERATORS:
                raise ValueError(f"certificate {where}.generators: {G.shape[1]} generators (at most {MAX_GENERATORS})")
            c = _array(d["center"], f"{where}.center", 1, G.shape[0])
            return Zonotope(G=G, c=c)
        if kind == "ellipsoid":
            Q = _array(d["shape"], f"{where}.shape", 2, dim)
            if Q.shape[0] != Q.shape[1]:
                raise ValueError(f"certificate {where}.shape: not square, shape {Q.shape}")
            c = _array(d["center"], f"{where}.center", 1, Q.shape[0])
            return Ellipsoid(Q=Q, c=c)
        if kind == "minkowski_sum":
            terms = d["terms"]
            if not isinstance(terms, list) or not terms or len(terms) > MAX_GENERATORS:
                raise ValueError(f"certificate {where}.terms: expected a non-empty list of sets")
            parts = [set_from_json(t, dim, where=f"{where}.terms[{i}]", _depth=_depth + 1) for i, t in enumerate(terms)]
            off = d.get("offset")
            return MinkowskiSum(parts, offset=None if off is None else _array(off, f"{where}.offset", 1, parts[0].dim))
    except KeyError as exc:
        raise ValueError(f"certificate {where}: missing key {exc} in {sorted(d)}") from None
    except (TypeError, np.linalg.LinAlgError) as exc:
        raise ValueError(f"certificate {where}: {exc}") from None
    raise ValueError(f"certificate {where}: unknown type {d.get('type')!r} (box, zonotope, ellipsoid, minkowski_sum)")


def certificate_to_json(cert: Certificate) -> dict:
    """The export dict of a certificate built by ``certify`` (which records A_cl and W)."""
    if cert.A_cl is None or cert.W is None:
        raise ValueError(f"export: certificate {cert.name!r} does not carry A_cl and W; build it with certify()")
    doc: dict[str, Any] = {"format_version": FORMAT_VERSION, "certificate": cert.name,
                           "disturbance": cert.disturbance, "status": cert.verdict,
                           "heuristic": bool(cert.heuristic), "dim": int(cert.A_cl.shape[-1])}
    A = np.asarray(cert.A_cl, float)
    if A.ndim == 3:
        doc["A_cl_modes"] = A.tolist()
    else:
        doc["A_cl"] = A.tolist()
    doc["W"] = set_to_json(cert.W)
    doc["set"] = set_to_json(cert.set)
    proof = cert.proof.to_json() if cert.proof is not None else None
    if proof is not None and cert.name == "mrpi-eps":
        proof["s"], proof["alpha"] = cert.params.get("s"), cert.params.get("alpha")
    doc["proof"] = proof
    doc["construction_status"] = str(cert.status)
    doc["params"] = to_jsonable({k: v for k, v in cert.params.items() if k not in ("semi_axes_sorted",)},
                                default=str)
    return doc


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9._-]+", "_", text).strip("_") or "custom"


def export_certificate(cert: Certificate, out_dir: Path) -> Path:
    """Write ``<certificate>__<disturbance>.json`` into ``out_dir``; returns the path."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / f"{_slug(cert.name)}__{_slug(cert.disturbance or 'custom')}.json"
    return jsonio.write(path, certificate_to_json(cert), indent=1)


@dataclass(frozen=True)
class LoadedCertificate:
    """A certificate read back from JSON: its set, W, A_cl (or modes), the verdict re-derived on
    load (``status``; ``exact`` holds that proof) and the file's own records (``stored_status``,
    ``proof``, ``params``), which are reported, never trusted."""

    certificate: str
    disturbance: str
    status: str
    set: ConvexSet | None
    W: ConvexSet | None
    A_cl: np.ndarray
    proof: dict | None
    params: dict
    stored_status: str = ""
    exact: Proof | None = None

    @property
    def proved(self) -> bool:
        return self.status == "proved"


def _recheck(name: str, E: ConvexSet | None, A: np.ndarray, W: ConvexSet | None, doc: dict) -> Proof | None:
    """The verdict of the loaded set from scratch (see the module docstring); None without a set."""
    if E is None:
        return None
    if W is None:
        return Proof("undecided", "none", math.nan, math.nan, 0.0, math.nan, "the file has no W: nothing to check")
    if A.ndim == 3:  # switched: E must be RPI for every mode (arbitrary switching)
        proofs = [check_rpi(E, M, W) for M in A]
        return conjunction(proofs, f"check_rpi per mode ({len(A)} modes)", necessary=True,
                           details={"modes": [p.verdict for p in proofs]})
    proof = check_rpi(E, A, W)
    if name == "mrpi-eps" and proof.verdict == "undecided":
        rec = dict(doc.get("params") or {}) if isinstance(doc.get("params"), dict) else {}
        stored_proof = doc.get("proof") if isinstance(doc.get("proof"), dict) else {}
        for k in ("s", "alpha"):
            if rec.get(k) is None and stored_proof.get(k) is not None:
                rec[k] = stored_proof[k]
        try:
            s, alpha = int(rec["s"]), float(rec["alpha"])
            if not (1 <= s <= 10 * S_CAP and math.isfinite(alpha)):
                raise ValueError(f"s = {s}, alpha = {alpha}")
            lift = rec.get("lift")
            if lift is not None:
                rec["lift"] = _array(lift, "params.lift", 1, A.shape[0]).tolist()
            rec["s"], rec["alpha"] = s, alpha
            return mrpi_proof(A, W, rec, F=E)
        except (KeyError, TypeError, ValueError) as exc:  # no readable report: the facet check stands
            return replace(proof, reason=f"{proof.reason}; the mRPI theorem cannot read the stored s, alpha ({exc})")
    return proof


def load_certificate(path: str | Path) -> LoadedCertificate:
    """Read a file written by ``export_certificate`` (or a switched ``to_json``), validate it and
    re-derive its verdict (the module docstring); every error is a ValueError naming the file."""
    path = Path(path)
    try:
        size = path.stat().st_size
        if size > MAX_FILE_BYTES:
            raise ValueError(f"load_certificate: {path} is {size / 2**20:.0f} MB, above the "
                             f"{MAX_FILE_BYTES // 2**20} MB limit for a certificate file")
        doc = json.loads(path.read_text())
    except RecursionError:
        raise ValueError(f"load_certificate: {path}: JSON nested too deeply") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"load_certificate: cannot read {path}: {exc}") from None
    if not isinstance(doc, dict):
        raise ValueError(f"load_certificate: {path}: expected a JSON object, got {type(doc).__name__}")
    try:
        key = "A_cl_modes" if "A_cl_modes" in doc else "A_cl"
        raw = doc[key]
        name, disturbance, status = doc["certificate"], doc["disturbance"], doc["status"]
        set_doc, W_doc = doc["set"], doc["W"]
    except KeyError as exc:
        raise ValueError(f"load_certificate: {path} has no key {exc}") from None
    try:
        version = doc.get("format_version", 1)
        if version not in READABLE_VERSIONS or isinstance(version, bool):
            raise ValueError(f"key 'format_version' is {version!r}; this package reads {list(READABLE_VERSIONS)}")
        for k, v in (("certificate", name), ("disturbance", disturbance), ("status", status)):
            if not isinstance(v, str):
                raise ValueError(f"key '{k}' must be a string, got {type(v).__name__}")
        if status not in STATUSES:
            raise ValueError(f"key 'status' is {status[:40]!r}, not one of {list(STATUSES)}")
        shape = _shape(raw)
        if len(shape) not in (2, 3) or shape[-1] != shape[-2]:
            raise ValueError(f"key {key!r} must be a square matrix{' per mode' if key == 'A_cl_modes' else ''}, "
                             f"got shape {shape}")
        n = shape[-1]
        if not 1 <= n <= MAX_DIM or (len(shape) == 3 and not 1 <= shape[0] <= 64):
            raise ValueError(f"key {key!r} is {shape}: at most {MAX_DIM}x{MAX_DIM} (and 64 modes) are loaded")
        A = _array(raw, f"key {key!r}", len(shape))
        if key == "A_cl" and A.ndim != 2:
            raise ValueError(f"key 'A_cl' must be 2-D, got shape {A.shape}")
        if "dim" in doc and (not isinstance(doc["dim"], int) or isinstance(doc["dim"], bool) or doc["dim"] != n):
            raise ValueError(f"key 'dim' is {doc['dim']!r} but A_cl is {n}x{n}")
        E = None if set_doc is None else set_from_json(set_doc, n, where="key 'set'")
        W = None if W_doc is None else set_from_json(W_doc, n, where="key 'W'")
        params = doc.get("params", {})
        if not isinstance(params, dict):
            raise ValueError(f"key 'params' must be an object, got {type(params).__name__}")
        stored_proof = doc.get("proof")
        if stored_proof is not None and not isinstance(stored_proof, dict):
            raise ValueError(f"key 'proof' must be an object, got {type(stored_proof).__name__}")
        exact = _recheck(name, E, A, W, doc)
    except ValueError as exc:
        raise ValueError(f"load_certificate: {path}: {exc}") from None
    A.setflags(write=False)
    verdict = "none" if exact is None else exact.verdict
    return LoadedCertificate(certificate=name, disturbance=disturbance, status=verdict, set=E, W=W, A_cl=A,
                             proof=stored_proof, params=params, stored_status=status, exact=exact)


def _shape(v: Any, depth: int = 0) -> tuple[int, ...]:
    """The shape of nested lists, read from the first elements (no array is built yet); ragged or
    deeper-than-3 lists are found by ``_array``."""
    shape = []
    while isinstance(v, list):
        shape.append(len(v))
        if not v or len(shape) > 3:
            break
        v = v[0]
    return tuple(shape)


__all__ = ["LoadedCertificate", "certificate_to_json", "export_certificate", "load_certificate",
           "set_from_json", "set_to_json"]
