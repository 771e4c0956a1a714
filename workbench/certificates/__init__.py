"""RPI certificates for the error dynamics e⁺ = A_cl e + w, w ∈ W, each with an exact verdict.

``compute_certificate(name, scenario, disturbance=None, design=None)`` builds one of
CERTIFICATE_NAMES for a named disturbance model (``workbench.paper.disturbances``) or a given set;
``certify(name, A_cl, W)`` does the same for plain arrays. Every set is then proved, refuted or
left undecided by an exact check (``exact``; the mRPI theorem for ``mrpi-eps``), an LMI
ellipsoid that falls short by round-off is repaired by the smallest inflation that passes, and a
sampled falsification pass runs on top (``verify``). Only ``proved`` sets count as verified.

One proof type: every check in the package returns an ``exact.Proof`` with one of ``VERDICTS``
(proved, refuted, undecided); a proof of several inclusions at once (the modes of a switched
system, the blocks of a product tube) is their ``conjunction``, the parts kept in ``Proof.parts``.
One repair: ``smallest_inflation``.
"""

from __future__ import annotations

import time
from dataclasses import replace
from typing import Any

import numpy as np

from ..sets import ConvexSet, Ellipsoid, Zonotope
from ..synthesis.lqr import spectral_radius
from .base import Certificate, Verification
from .box_iteration import box_iteration
from .exact import (
    PROOF_MARGIN,
    VERDICTS,
    Proof,
    check_rpi,
    conjunction,
    smallest_inflation,
)
from .lmi import lmi_certificate, rpi_ellipsoid_lmi
from .lyapunov import lyapunov_ellipsoid, lyapunov_matrix
from .mrpi import mrpi_certificate, mrpi_outer, mrpi_proof, truncated_sum
from .tube_radius import tube_radius
from .verify import verify_rpi

CERTIFICATE_NAMES: tuple[str, ...] = ("box-iteration", "lyapunov-paper", "lyapunov-covariance",
                                      "lmi-trace", "lmi-logdet", "mrpi-eps", "tube-radius")

#: Verification sample sizes when the gauge needs one LP / conic program per point.
EXPENSIVE_VERIFY = {"points": 32, "steps": 2, "trajectories": 4}


def _expensive(S: ConvexSet) -> bool:
    return not isinstance(S, (Ellipsoid,)) and type(S).__name__ not in ("Box", "HPolytope") \
        or (isinstance(S, Zonotope) and S.n_generators > 64)


def build(name: str, A_cl, W: ConvexSet, *, disturbance: str = "", **options: Any) -> Certificate:
    """The named construction for an explicit A_cl and W (no verification)."""
    shape = np.shape(A_cl)
    if len(shape) != 2 or shape[0] != shape[1]:
        raise ValueError(f"A_cl must be a square matrix, got shape {shape}")
    if W.dim != shape[0]:
        raise ValueError(f"the disturbance set has dimension {W.dim} but A_cl is {shape[0]}x{shape[0]}")
    if name == "box-iteration":
        return box_iteration(A_cl, W, disturbance=disturbance, **options)
    if name in ("lyapunov-paper", "lyapunov-covariance"):
        return lyapunov_ellipsoid(A_cl, W, name.split("-", 1)[1], disturbance=disturbance)
    if name in ("lmi-trace", "lmi-logdet"):
        return lmi_certificate(A_cl, W, name.split("-", 1)[1], disturbance=disturbance, **options)
    if name == "mrpi-eps":
        return mrpi_certificate(A_cl, W, disturbance=disturbance, **options)
    if name == "tube-radius":
        return tube_radius(A_cl, W, disturbance=disturbance, **options)
    raise ValueError(f"certificate {name!r} is not one of {list(CERTIFICATE_NAMES)}")


def prove(cert: Certificate, A_cl, W: ConvexSet, *, margin: float = PROOF_MARGIN,
          repair: bool | None = None) -> Certificate:
    """The certificate with its exact verdict; an unproved LMI ellipsoid is repaired if it can be.

    Repair (LMI sets only, by default): the smallest inflation t ≥ 1 of E about its centre with
    a proved exact check (``exact.smallest_inflation``); ``params['repair_inflation']`` records t.
    """
    if cert.set is None:
        return replace(cert, A_cl=np.asarray(A_cl, float), W=W)
    A = np.asarray(A_cl, float)
    t0 = time.perf_counter()
    if cert.name == "mrpi-eps":
        proof = mrpi_proof(A, W, cert.params)
    else:
        proof = check_rpi(cert.set, A, W, margin=margin)
    params = dict(cert.params)
    params["exact_check_s"] = time.perf_counter() - t0
    E = cert.set
    if repair is None:
        repair = cert.name.startswith("lmi-")
    if repair and not proof.proved and isinstance(E, Ellipsoid):
        fixed = smallest_inflation(E, A, W, margin=margin)
        params["repair_growth_before"] = float(proof.growth)
        if fixed is None:
            params["repair_inflation"] = None
            proof = replace(proof, reason=proof.reason + "; no inflation up to 1e3 is proved (repair failed)")
        else:
            t, proof = fixed
            if t > 1.0:  # the verdict is re-derived for the set actually stored
                for _ in range(4):
                    E = cert.set.scaled(t)
                    proof = check_rpi(E, A, W, margin=margin)
                    if proof.proved:
                        break
                    t *= 1.0 + 1e-6
            params["repair_inflation"] = t
        params["repair_s"] = time.perf_counter() - t0 - params["exact_check_s"]
    return replace(cert, set=E, params=params, proof=proof, A_cl=A, W=W)


def certify(name: str, A_cl, W: ConvexSet, *, disturbance: str = "", verify: bool = True,
            verify_options: dict | None = None, **options: Any) -> Certificate:
    """Build the named certificate, prove (or refute) it exactly, then run the sampled falsification."""
    cert = build(name, A_cl, W, disturbance=disturbance, **options)
    if "rho" not in cert.params:
        cert = replace(cert, params={**cert.params, "rho": spectral_radius(np.asarray(A_cl, float))})
    cert = prove(cert, A_cl, W)
    if verify and cert.set is not None:
        opts = dict(EXPENSIVE_VERIFY) if _expensive(cert.set) else {}
        opts.update(verify_options or {})
        opts.setdefault("lmi_min_eigenvalue", cert.params.get("lmi_min_eigenvalue"))
        cert = cert.with_verification(verify_rpi(cert.set, A_cl, W, **opts))
    return cert


__all__ = ["box_iteration", "build", "Certificate", "CERTIFICATE_NAMES", "certify", "check_rpi",
           "conjunction", "lmi_certificate", "lyapunov_ellipsoid", "lyapunov_matrix", "mrpi_certificate",
           "mrpi_outer", "mrpi_proof", "Proof", "PROOF_MARGIN", "prove", "rpi_ellipsoid_lmi",
           "smallest_inflation", "truncated_sum", "tube_radius", "VERDICTS", "Verification", "verify_rpi"]
