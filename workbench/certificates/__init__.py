"""RPI certificates for the error dynamics e⁺ = A_cl e + w, w ∈ W, each independently verified.

``compute_certificate(name, scenario, disturbance=None, design=None)`` builds one of
CERTIFICATE_NAMES for a named disturbance model (``workbench.disturbances``) or a given set.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..disturbances import DisturbanceModel, disturbance_set
from ..scenario import Scenario
from ..sets import ConvexSet, Ellipsoid, Zonotope
from ..synthesis import spectral_radius
from .base import Certificate, Verification
from .box_iteration import box_iteration
from .lmi import lmi_certificate, rpi_ellipsoid_lmi
from .lyapunov import lyapunov_ellipsoid, lyapunov_matrix
from .mrpi import mrpi_certificate, mrpi_outer, truncated_sum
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


def certify(name: str, A_cl, W: ConvexSet, *, disturbance: str = "", verify: bool = True,
            verify_options: dict | None = None, **options: Any) -> Certificate:
    """Build the named certificate and, when it has a set, verify it independently."""
    cert = build(name, A_cl, W, disturbance=disturbance, **options)
    cert.params.setdefault("rho", spectral_radius(np.asarray(A_cl, float)))
    if verify and cert.set is not None:
        opts = dict(EXPENSIVE_VERIFY) if _expensive(cert.set) else {}
        opts.update(verify_options or {})
        opts.setdefault("lmi_min_eigenvalue", cert.params.get("lmi_min_eigenvalue"))
        cert = cert.with_verification(verify_rpi(cert.set, A_cl, W, **opts))
    return cert


def compute_certificate(name: str, scenario: Scenario, disturbance: str | DisturbanceModel | ConvexSet | None = None,
                        design=None, *, verify: bool = True, verify_options: dict | None = None,
                        **options: Any) -> Certificate:
    """Certificate ``name`` for the scenario's A_cl and a disturbance model (name, model or set)."""
    if name not in CERTIFICATE_NAMES:
        raise ValueError(f"certificate {name!r} is not one of {list(CERTIFICATE_NAMES)}")
    if design is None:
        from ..synthesis import design as _design

        design = _design(scenario)
    if isinstance(disturbance, ConvexSet):
        W, label = disturbance, "custom"
    else:
        model = disturbance if isinstance(disturbance, DisturbanceModel) else disturbance_set(disturbance, scenario, design)
        W, label = model.set, model.name
    return certify(name, design.A_cl, W, disturbance=label, verify=verify, verify_options=verify_options, **options)


__all__ = ["CERTIFICATE_NAMES", "Certificate", "Verification", "box_iteration", "build", "certify",
           "compute_certificate", "lmi_certificate", "lyapunov_ellipsoid", "lyapunov_matrix",
           "mrpi_certificate", "mrpi_outer", "rpi_ellipsoid_lmi", "truncated_sum", "tube_radius",
           "verify_rpi"]
