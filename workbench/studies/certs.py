"""Certificates as the studies use them: computed once per worker process and scenario.

A certificate (``workbench.paper.certificates.compute_certificate``, verified) depends on the
scenario's design and disturbance model, not on a run's seed, so it is computed for
``scenario.replace(seed=0)`` and cached: 500 Monte Carlo runs of one scenario share one LMI
solve per worker. Its effect on the QP is the support-function tightening of the box constraints
(``workbench.control.tightening``; exact for boxes):

    X ⊖ E:   x_max,i − h_E(e_i),   x_min,i + h_E(−e_i)
    U ⊖ KE:  u_max,j − h_E(Kᵀe_j), u_min,j + h_E(−Kᵀe_j)

reported as the symmetric margins m = max of the two sides (``Tightening``), which equals both
for the centrally symmetric sets of every named disturbance model. A study's closed loop takes
the certificate itself (``SimOptions.certificate``), so its frame has the per-step premises and
the real ``certified`` and ``contained`` columns.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np

from ..certificates import CERTIFICATE_NAMES
from ..certificates.cache import cached_certify
from ..control.tightening import TighteningError
from ..paper.design import design, input_consumption, tighten
from ..paper.disturbances import disturbance_set
from ..paper.scenario import Scenario
from ..spacecraft.state import GROUP_DISPLAY_SCALE, GROUPS, NX
from ..paper.tube_policy import TUBE_POLICY, TubePolicy, choose_tube

#: Certificate names the studies compare, heuristic ones included (``CERTIFICATE_NAMES``).
CERTIFICATES = ("box-iteration", "lyapunov-paper", "lyapunov-covariance", "lmi-trace", "lmi-logdet",
                "mrpi-eps", "tube-radius")
#: Certificates whose membership test is one LP per point (implicit zonotopes with thousands of
#: generators): studies evaluate their containment on a documented subsample only.
EXPENSIVE_MEMBERSHIP = ("mrpi-eps",)
#: Certificates a Tube-MPC may be tightened with (proved ones only; ``tube_tightening``).
TUBE_CANDIDATES = ("mrpi-eps", "lmi-logdet", "lmi-trace")


def _seedless(scenario: Scenario) -> Scenario:
    return scenario if scenario.seed == 0 else scenario.replace(seed=0)


@lru_cache(maxsize=32)
def _disturbance(scenario: Scenario):
    return disturbance_set(None, scenario, design(scenario))


def disturbance(scenario: Scenario):
    """The scenario's disturbance model (``DisturbanceModel``: ``.set`` is W)."""
    return _disturbance(_seedless(scenario))


@lru_cache(maxsize=128)
def _certificate(scenario: Scenario, name: str):
    if name not in CERTIFICATE_NAMES:
        raise ValueError(f"certificate {name!r} is not one of {list(CERTIFICATE_NAMES)}")
    model = _disturbance(scenario)  # compute_certificate(name, scenario, model), cached on disk
    return cached_certify(name, design(scenario).A_cl, model.set, disturbance=model.name)


def certificate(scenario: Scenario, name: str):
    """The named certificate for the scenario's A_cl and disturbance model, verified."""
    if name not in CERTIFICATES:
        raise ValueError(f"certificate {name!r} is not one of {list(CERTIFICATES)}")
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
    """``workbench.paper.design.tighten`` as symmetric margins; an empty tightened set is reported
    (``feasible=False`` with the constraint named), not raised."""

    d = design(scenario)  # cached on the fields that determine it (the seed is not one)
    u_half = 0.5 * (np.array(scenario.u_max) - np.array(scenario.u_min))
    try:
        t = tighten(scenario, d, E)
    except TighteningError as exc:
        cons = np.asarray(input_consumption(d, E, scenario), float)
        return Tightening(x_margin=np.full(NX, np.nan), u_margin=cons * u_half, u_half=u_half,
                          feasible=False, reason=str(exc))
    return Tightening(x_margin=np.maximum(t.x_consumed_lo, t.x_consumed_hi),
                      u_margin=np.maximum(t.u_consumed_lo, t.u_consumed_hi), u_half=u_half,
                      feasible=True, reason="")


def tube_choice(scenario: Scenario, candidates: tuple[str, ...] | None = None):
    """The ``TubeChoice`` of ``workbench.paper.tube_policy.choose_tube`` (the policy of reproduce
    and bench); ``candidates`` restricts it to those certificates for the scenario's own
    disturbance model."""

    policy = TUBE_POLICY if candidates is None else TubePolicy(
        candidates=tuple((name, None) for name in candidates))
    return choose_tube(scenario, policy)


def tube_tightening(scenario: Scenario, candidates: tuple[str, ...] | None = None
                    ) -> tuple[str, "Tightening | str"]:
    """(name, Tightening) of the tube ``tube_choice`` picks; ('none', reasons) when none qualifies:
    the caller runs untightened. A study's run takes the tube itself (``tube_choice(...).
    sim_options()``: the certificate, so the loop monitors w_k ∈ W and e_k ∈ E on each step);
    the Tightening reports what the tube consumes."""

    choice = tube_choice(scenario, candidates)
    if choice.design is None:
        return "none", choice.reason
    return choice.certificate, tightening(scenario, choice.design.E)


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
                           "cert_verified": bool(cert.verified), "cert_verdict": str(cert.verdict),
                           "growth": float(cert.growth), "cert_status": str(cert.status)}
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


__all__ = ["CERTIFICATES", "EXPENSIVE_MEMBERSHIP", "TUBE_CANDIDATES", "Tightening", "tube_choice", "tube_tightening", "certificate", "certificate_columns", "disturbance",
           "position_radius", "tightening"]
