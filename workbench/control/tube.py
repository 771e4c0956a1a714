"""Tube-MPC for any linear system from plain arrays: one ``TubeDesign`` and its controller.

For x⁺ = A x + B u + w, w ∈ W, with boxes X and U, the rigid tube of Mayne, Seron & Raković
(2005) is built in three steps:

1. an ancillary gain K (LQR of (A, B, Q, R) unless given), A_cl = A − BK (ρ(A_cl) < 1 checked);
2. an RPI set E with A_cl E ⊕ W ⊆ E (``workbench.certificates.certify``: exact verdict,
   LMI repair; only a ``proved`` E is accepted unless ``require_proved=False``);
3. the nominal constraints X ⊖ E and U ⊖ (−K)E by support functions.

The online law is u = u_nom − K(x − x_nom) with (x_nom, u_nom) from the nominal QP on the
tightened sets (``tube_mpc``); ``workbench.simulation.closed_loop`` runs it on any plant with a
``step(x, u, Ts)`` method and records, per step, whether x − x_nom ∈ E and whether the step is
*certified* (a proved E and a solved QP). Nothing here knows the spacecraft.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..certificates import Certificate, certify
from ..sets import Box, ConvexSet
from ..sets.base import frozen
from ..synthesis.lqr import dlqr, spectral_radius
from .mpc import NominalMPC, TubeController, lqr_terminal_set
from .qp import MPCProblemData
from .tightening import TightenedConstraints, tighten_boxes


@dataclass(frozen=True)
class TubeDesign:
    """The tube a Tube-MPC runs on: K, W, the certificate with its verdict, E, X ⊖ E, U ⊖ KE.

    ``terminal`` is the LQR level set of P inside the tightened box (or None); arrays are
    read-only so one design can be shared by every caller.
    """

    A: np.ndarray
    B: np.ndarray
    K: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    P: np.ndarray
    W: ConvexSet
    X: Box
    U: Box
    certificate: Certificate
    tightened: TightenedConstraints
    terminal: Any = None
    policy: dict = field(default_factory=dict)

    @property
    def E(self) -> ConvexSet:
        return self.certificate.set

    @property
    def verdict(self) -> str:
        return self.certificate.verdict

    @property
    def A_cl(self) -> np.ndarray:
        return self.A - self.B @ self.K


def design_tube(A, B, W: ConvexSet, X: Box, U: Box, *, Q=None, R=None, K=None,
                certificate: "str | Certificate" = "lmi-logdet", require_proved: bool = True,
                certificate_options: dict | None = None, disturbance: str = "") -> TubeDesign:
    """The tube for x⁺ = Ax + Bu + w (see the module docstring); raises ValueError on bad input.

    Q, R default to identities; K defaults to their LQR gain. ``certificate`` is a
    ``workbench.certificates.CERTIFICATE_NAMES`` entry ('mrpi-eps' is the least conservative), or
    a ``Certificate`` already built by ``certify`` for A − BK and W (it is checked to be one).
    """
    A, B = np.atleast_2d(np.asarray(A, float)), np.atleast_2d(np.asarray(B, float))
    n, m = B.shape
    if A.shape != (n, n):
        raise ValueError(f"design_tube: A must be {n}x{n} to match B ({n}x{m}), got {A.shape}")
    for name, S, d in (("W", W, n), ("X", X, n), ("U", U, m)):
        if S.dim != d:
            raise ValueError(f"design_tube: {name} has dimension {S.dim}, expected {d}")
    if not isinstance(X, Box) or not isinstance(U, Box):
        raise ValueError("design_tube: X and U must be Box sets (workbench.sets.Box)")
    Q = np.eye(n) if Q is None else np.asarray(Q, float)
    R = np.eye(m) if R is None else np.asarray(R, float)
    K_lqr, P = dlqr(A, B, Q, R)
    K = K_lqr if K is None else np.atleast_2d(np.asarray(K, float))
    if K.shape != (m, n):
        raise ValueError(f"design_tube: K must be {m}x{n}, got {K.shape}")
    rho = spectral_radius(A - B @ K)
    if not rho < 1.0:
        raise ValueError(f"design_tube: K does not stabilise A - BK (rho = {rho:.4f} >= 1)")
    if isinstance(certificate, Certificate):
        cert = certificate
        if cert.A_cl is None or not np.allclose(cert.A_cl, A - B @ K, rtol=0, atol=1e-12):
            raise ValueError("design_tube: the given certificate was not built for A - BK")
        certificate = cert.name
    else:
        cert = certify(certificate, A - B @ K, W, disturbance=disturbance, verify=False,
                       **(certificate_options or {}))
    if cert.set is None:
        raise ValueError(f"design_tube: certificate {certificate!r} has no set ({cert.status})")
    if require_proved and not cert.verified:
        reason = cert.proof.reason if cert.proof is not None else cert.status
        raise ValueError(f"design_tube: certificate {certificate!r} is {cert.verdict}, not proved "
                         f"({reason}); pass require_proved=False to use it anyway")
    tight = tighten_boxes(X.lo, X.hi, U.lo, U.hi, K, cert.set)
    return TubeDesign(A=frozen(A), B=frozen(B), K=frozen(K), Q=frozen(Q), R=frozen(R),
                      P=frozen(P), W=W, X=X, U=U, certificate=cert, tightened=tight,
                      policy={"certificate": certificate, "disturbance": disturbance,
                              "gain": "LQR(Q, R)" if K is K_lqr else "given"})


def tube_mpc(design: TubeDesign, *, N: int, x_ref=None, solver: str = "CLARABEL",
             terminal_set: bool = False) -> TubeController:
    """The rigid Tube-MPC on ``design``: the nominal QP (cvxpy Parameters, built once) on X ⊖ E,
    U ⊖ KE, cost Σ‖x − x_ref‖²_Q + ‖u‖²_R + ‖x_N − x_ref‖²_P, and u = u_nom − K(x − x_nom)."""
    n = design.A.shape[0]
    x_ref = np.zeros(n) if x_ref is None else np.asarray(x_ref, float)
    t = design.tightened
    data = MPCProblemData(A=np.array(design.A), B=np.array(design.B), Q=np.array(design.Q),
                          R=np.array(design.R), P=np.array(design.P), N=int(N), x_min=np.array(t.x_min),
                          x_max=np.array(t.x_max), u_min=np.array(t.u_min), u_max=np.array(t.u_max),
                          x_ref=x_ref)
    Xf = lqr_terminal_set(data, np.array(design.K)) if terminal_set else None
    qp = NominalMPC(data, solver=solver, terminal_set=Xf)
    return TubeController(qp, np.array(design.K), np.array(design.U.lo), np.array(design.U.hi), x_ref,
                          None, 0)


__all__ = ["design_tube", "tube_mpc", "TubeDesign"]
