"""Certificates as JSON files, and back: reuse a proved set without recomputing it.

One file per certificate × disturbance model, with the keys
``certificate``, ``disturbance``, ``status`` (proved | refuted | undecided | none), ``dim``,
``A_cl`` (n×n) or ``A_cl_modes`` (a list of n×n matrices, for a switched model), ``W`` and
``set`` (each {"type": "box", "center", "radius"}, {"type": "zonotope", "center",
"generators" (n×m)}, {"type": "ellipsoid", "center", "shape"} with the ellipsoid
{x : (x − c)ᵀ shape⁻¹ (x − c) ≤ 1}, or {"type": "minkowski_sum", "terms": [...]}), ``proof``
(method, growth, margin, s and α where they apply, the witness when refuted) and ``params``.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..sets import Box, ConvexSet, Ellipsoid, MinkowskiSum, Zonotope
from .base import Certificate

FORMAT_VERSION = 1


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


def set_from_json(d: dict) -> ConvexSet:
    """Inverse of ``set_to_json``; a clear error names a missing key or an unknown type."""
    try:
        kind = d["type"]
        if kind == "box":
            return Box.symmetric(np.asarray(d["radius"], float), np.asarray(d["center"], float))
        if kind == "zonotope":
            return Zonotope(G=np.asarray(d["generators"], float), c=np.asarray(d["center"], float))
        if kind == "ellipsoid":
            return Ellipsoid(Q=np.asarray(d["shape"], float), c=np.asarray(d["center"], float))
        if kind == "minkowski_sum":
            return MinkowskiSum([set_from_json(t) for t in d["terms"]], offset=np.asarray(d.get("offset"), float)
                                if d.get("offset") is not None else None)
    except KeyError as exc:
        raise ValueError(f"certificate set: missing key {exc} in {sorted(d)}") from None
    raise ValueError(f"certificate set: unknown type {d.get('type')!r} (box, zonotope, ellipsoid, minkowski_sum)")


def _plain(v: Any) -> Any:
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, (np.floating, np.integer, np.bool_)):
        return v.item()
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, dict):
        return {str(k): _plain(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_plain(x) for x in v]
    if isinstance(v, (str, int, bool)) or v is None:
        return v
    return str(v)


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
    doc["params"] = _plain({k: v for k, v in cert.params.items() if k not in ("semi_axes_sorted",)})
    return doc


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9._-]+", "_", text).strip("_") or "custom"


def export_certificate(cert: Certificate, out_dir: Path) -> Path:
    """Write ``<certificate>__<disturbance>.json`` into ``out_dir``; returns the path."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / f"{_slug(cert.name)}__{_slug(cert.disturbance or 'custom')}.json"
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(json.dumps(certificate_to_json(cert), indent=1) + "\n")
    tmp.replace(path)
    return path


@dataclass(frozen=True)
class LoadedCertificate:
    """A certificate read back from JSON: its set, W, A_cl (or modes), verdict and proof record."""

    certificate: str
    disturbance: str
    status: str
    set: ConvexSet | None
    W: ConvexSet | None
    A_cl: np.ndarray
    proof: dict | None
    params: dict

    @property
    def proved(self) -> bool:
        return self.status == "proved"


def load_certificate(path: str | Path) -> LoadedCertificate:
    """Read a file written by ``export_certificate`` (errors name the file and the key)."""
    path = Path(path)
    try:
        doc = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"load_certificate: cannot read {path}: {exc}") from None
    try:
        A = np.asarray(doc["A_cl_modes"] if "A_cl_modes" in doc else doc["A_cl"], float)
        A.setflags(write=False)
        return LoadedCertificate(certificate=doc["certificate"], disturbance=doc["disturbance"],
                                 status=doc["status"], set=None if doc["set"] is None else set_from_json(doc["set"]),
                                 W=None if doc["W"] is None else set_from_json(doc["W"]), A_cl=A,
                                 proof=doc.get("proof"), params=doc.get("params", {}))
    except KeyError as exc:
        raise ValueError(f"load_certificate: {path} has no key {exc}") from None


__all__ = ["LoadedCertificate", "certificate_to_json", "export_certificate", "load_certificate",
           "set_from_json", "set_to_json"]
