"""Certificates as the studies use them: computed once per worker process and scenario.

A certificate depends on the scenario's design and disturbance model, not on a run's seed, so it
is computed for ``scenario.replace(seed=0)`` and cached: 500 Monte Carlo runs of one scenario
share one LMI solve per worker. Its effect on the QP is the support-function tightening of the
box constraints (exact for boxes):

    X ⊖ E:   x_max,i − h_E(e_i),   x_min,i + h_E(−e_i)
    U ⊖ KE:  u_max,j − h_E(Kᵀe_j), u_min,j + h_E(−Kᵀe_j)

applied as the symmetric margins m = max of the two sides (``SimOptions.x_tighten/u_tighten``),
which equals both for the centrally symmetric sets of every named disturbance model.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np

from ..scenario import Scenario
from ..state import GROUP_DISPLAY_SCALE, GROUPS, INPUT_NAMES, NU, NX

#: Certificate names the studies compare, heuristic ones included.
CERTIFICATES = ("box-iteration", "lyapunov-paper", "lyapunov-covariance", "lmi-trace", "lmi-logdet")


def _seedless(scenario: Scenario) -> Scenario:
    return scenario if scenario.seed == 0 else scenario.replace(seed=0)


@lru_cache(maxsize=32)
def _disturbance(scenario: Scenario):
    from ..disturbances import disturbance_set
    from ..synthesis import design

    return disturbance_set(None, scenario, design(scenario))


def disturbance(scenario: Scenario):
    """The scenario's disturbance model (``DisturbanceModel``: ``.set`` is W)."""
    return _disturbance(_seedless(scenario))


@lru_cache(maxsize=128)
def _certificate(scenario: Scenario, name: str):
    from ..certificates.box_iteration import box_iteration
    from ..certificates.lmi import lmi_certificate
    from ..certificates.lyapunov import lyapunov_ellipsoid
    from ..certificates.verify import verify_rpi
    from ..synthesis import design

    A_cl, W = design(scenario).A_cl, _disturbance(scenario).set
    model = scenario.disturbance_model
    builders = {
        "box-iteration": lambda: box_iteration(A_cl, W, disturbance=model),
        "lyapunov-paper": lambda: lyapunov_ellipsoid(A_cl, W, "paper", disturbance=model),
        "lyapunov-covariance": lambda: lyapunov_ellipsoid(A_cl, W, "covariance", disturbance=model),
        "lmi-trace": lambda: lmi_certificate(A_cl, W, "trace", disturbance=model),
        "lmi-logdet": lambda: lmi_certificate(A_cl, W, "logdet", disturbance=model),
    }
    if name not in builders:
        raise ValueError(f"certificate {name!r} is not one of {list(builders)}")
    cert = builders[name]()
    if cert.set is not None and cert.verification is None:
        cert = cert.with_verification(verify_rpi(cert.set, A_cl, W))
    return cert


def certificate(scenario: Scenario, name: str):
    """The named certificate for the scenario's A_cl and disturbance model, verified."""
    return _certificate(_seedless(scenario), name)


@dataclass(frozen=True)
class Tightening:
    """Symmetric margins of X ⊖ E and U ⊖ KE, and whether the tightened boxes are non-empty."""

    x_margin: np.ndarray
    u_margin: np.ndarray
    u_half: np.ndarray
    """Half-ranges (u_max − u_min)/2 of the inputs."""
    feasible: bool
    reason: str

    @property
    def u_consumed(self) -> np.ndarray:
        """Fraction of each input's half-range the tube uses up (≥ 1: nothing left)."""
        return self.u_margin / self.u_half


def tightening(scenario: Scenario, E) -> Tightening:
    """Support-function margins of the scenario's boxes for the tube E (see module docstring)."""
    from ..synthesis import design

    K = np.asarray(design(scenario).K)
    eye = np.eye(NX)
    hx = np.asarray(E.support(np.vstack([eye, -eye])), float)
    x_m = np.maximum(hx[:NX], hx[NX:])
    hu = np.asarray(E.support(np.vstack([K, -K])), float)
    u_m = np.maximum(hu[:NU], hu[NU:])
    x_half = 0.5 * (np.array(scenario.x_max) - np.array(scenario.x_min))
    u_half = 0.5 * (np.array(scenario.u_max) - np.array(scenario.u_min))
    bad = [f"{INPUT_NAMES[j]} (needs {u_m[j]:.3g}, has {u_half[j]:.3g})"
           for j in range(NU) if not u_m[j] < u_half[j]]
    bad += [f"x[{i}] (needs {x_m[i]:.3g}, has {x_half[i]:.3g})"
            for i in range(NX) if not x_m[i] < x_half[i]]
    reason = "" if not bad else "tube larger than the constraint box in " + ", ".join(bad)
    return Tightening(x_margin=x_m, u_margin=u_m, u_half=u_half, feasible=not bad, reason=reason)


def position_radius(E) -> float:
    """max_{e∈E} ‖e_p‖₂ (m), the quantity the paper's tube radius 3.0668 bounds (Fig. 1b).

    Exact for an ellipsoid (√λ_max of the position block of its shape matrix, plus the centre);
    otherwise the max of the support function over the position axes and 256 fixed random
    directions of the position subspace, a lower bound.
    """
    Q = getattr(E, "Q", None)
    c = np.asarray(E.center, float)[:3]
    if Q is not None and np.ndim(Q) == 2:
        return float(np.sqrt(max(np.linalg.eigvalsh(np.asarray(Q)[:3, :3])[-1], 0.0))
                     + np.linalg.norm(c))
    rng = np.random.default_rng(0)
    D3 = np.vstack([np.eye(3), -np.eye(3), rng.standard_normal((256, 3))])
    D3 /= np.linalg.norm(D3, axis=1, keepdims=True)
    D = np.zeros((len(D3), NX))
    D[:, :3] = D3
    return float(np.max(np.asarray(E.support(D), float)))


def certificate_columns(cert, scenario: Scenario) -> dict[str, Any]:
    """A certificate's size and validity as flat row columns (no wall-clock times)."""
    row: dict[str, Any] = {"cert_exists": cert.set is not None, "cert_heuristic": bool(cert.heuristic),
                           "cert_verified": bool(cert.verified), "cert_status": str(cert.status)}
    v = cert.verification
    row["support_violation_fraction"] = float(v.support_violation_fraction) if v else float("nan")
    row["simulation_violation_fraction"] = float(v.simulation_violation_fraction) if v else float("nan")
    row["worst_excursion"] = float(v.worst_excursion) if v else float("nan")
    ext = np.asarray(cert.set.extents(), float) if cert.set is not None else np.full(NX, np.nan)
    for group, sl in GROUPS.items():
        row[f"extent_{group}"] = float(np.max(ext[sl]) * GROUP_DISPLAY_SCALE[group])
    row["radius_position"] = position_radius(cert.set) if cert.set is not None else float("nan")
    try:
        row["log_volume"] = float(cert.set.log_volume()) if cert.set is not None else float("nan")
    except (ValueError, NotImplementedError):
        row["log_volume"] = float("nan")
    return row


__all__ = ["CERTIFICATES", "Tightening", "certificate", "certificate_columns", "disturbance",
           "position_radius", "tightening"]
