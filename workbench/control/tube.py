"""Tube-MPC for any linear system from plain arrays: one ``TubeDesign`` and its controller.

For x⁺ = A x + B u + w, w ∈ W, with constraint sets X and U (each a ``Box`` or an
``HPolytope``; W any ``ConvexSet``), the rigid tube of Mayne, Seron & Raković (2005) is built
in three steps:

1. an ancillary gain K (LQR of (A, B, Q, R) unless given), A_cl = A − BK (ρ(A_cl) < 1 checked);
2. an RPI set E with A_cl E ⊕ W ⊆ E (``workbench.certificates.certify``: exact verdict,
   LMI repair; only a ``proved`` E is accepted unless ``require_proved=False``);
3. the nominal constraints X ⊖ E and U ⊖ (−K)E by support functions, row by row
   (``workbench.control.tightening``).

The online law is u = u_nom − K(x − x_nom) with (x_nom, u_nom) from the nominal QP on the
tightened sets (``tube_mpc``); ``workbench.simulation.closed_loop`` runs it on any plant with a
``step(x, u, Ts)`` method and records, per step, whether x − x_nom ∈ E and whether the step is
*certified*: only when every premise of the certificate held on it, i.e. the nominal QP solved,
E is proved, and the realised w_k = x_{k+1} − A x_k − B u_k lies in W (up to the relative
``W_TOL``; ``workbench.simulation.closed_loop.PREMISES``). A design is saved and loaded as one
JSON document (``TubeDesign.save`` / ``TubeDesign.load``), and loading re-proves E. Nothing here
knows a particular system: A, B, W, X and U are arguments.
"""

from __future__ import annotations

import json
import math
import numbers
import warnings
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import scipy.linalg

from .. import jsonio
from ..certificates import Certificate, build, certify, check_rpi, prove
from ..certificates.exact import polytope_vertices
from ..certificates.mrpi import mrpi_proof
from ..certificates.export import (LoadedCertificate, certificate_to_json, load_certificate,
                                   set_from_json, set_to_json)
from ..sets import Box, ConvexSet, HPolytope
from ..sets.base import frozen
from ..synthesis.linearize import as_discrete, looks_like_statespace
from ..synthesis.lqr import dlqr, spectral_radius
from ..ties import argmax_tied
from .mpc import SOLVERS, NominalMPC, TubeController, _sqrt_psd, lqr_level_set
from .qp import MPCProblemData
from .tightening import (TightenedConstraints, TightenedSets, halfspaces, named_halfspaces, tighten_boxes,
                         tighten_sets)

#: Format tag of the "tube" part of a saved design (the rest is the certificate JSON format).
TUBE_FORMAT = "workbench.tube/1"
#: Certificates labelled heuristic by their construction (``workbench.certificates``); a
#: ``LoadedCertificate`` does not carry the flag, so it is restored from the name.
_HEURISTIC = frozenset({"lyapunov-paper", "lyapunov-covariance", "tube-radius"})


class InfeasibleStartWarning(UserWarning):
    """The first nominal QP of a Tube-MPC run has no solution (the loop falls back)."""


class InfeasibleStartError(ValueError):
    """The first nominal QP of a Tube-MPC run has no solution and ``on_infeasible='raise'``."""


@dataclass(frozen=True, eq=False)
class TubeDesign:
    """The tube a Tube-MPC runs on: K, W, the certificate with its verdict, E, X ⊖ E, U ⊖ (−K)E.

    ``tightened`` is a ``TightenedConstraints`` (boxes X and U: x_min … u_max) or a
    ``TightenedSets`` (any polytope: rows H, h); both offer the tightened sets as ``.X`` and
    ``.U``. ``P`` is the terminal weight of (Q, R) for this K: the DARE solution when K is
    the LQR gain of (A, B, Q, R), else the Lyapunov solution of A_clᵀPA_cl − P + Q + KᵀRK = 0.
    ``state_names``, ``input_names`` (default x0…, u0…) and ``Ts`` (s, or None) name the
    signals of a run. Arrays are read-only so one design can be shared by every caller.
    """

    A: np.ndarray
    B: np.ndarray
    K: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    P: np.ndarray
    W: ConvexSet
    X: ConvexSet
    U: ConvexSet
    certificate: Certificate
    tightened: "TightenedConstraints | TightenedSets"
    terminal: Any = None
    policy: dict = field(default_factory=dict)
    state_names: tuple[str, ...] = ()
    input_names: tuple[str, ...] = ()
    Ts: float | None = None

    def __post_init__(self) -> None:
        n, m = np.shape(self.B)
        object.__setattr__(self, "state_names", _names(self.state_names, n, "x", "state_names"))
        object.__setattr__(self, "input_names", _names(self.input_names, m, "u", "input_names"))

    @property
    def E(self) -> ConvexSet:
        return self.certificate.set

    @property
    def verdict(self) -> str:
        return self.certificate.verdict

    @property
    def A_cl(self) -> np.ndarray:
        return self.A - self.B @ self.K

    @property
    def boxes(self) -> bool:
        """X and U are boxes (the tightened bounds are boxes; the fast QP path applies)."""
        return isinstance(self.tightened, TightenedConstraints)

    @property
    def margins(self) -> dict:
        """Explicit margins added to the tightening by ``with_margins`` ({} for none)."""
        return dict(self.policy.get("margins", {}))

    def with_margins(self, *, x=None, u=None) -> "TubeDesign":
        """The same tube with the nominal bounds tightened further by explicit margins (boxes):
        x ∈ [x_min + m_x, x_max − m_x], u ∈ [u_min + m_u, u_max − m_u] on top of X ⊖ E, U ⊖ (−K)E.

        The certificate and its premises are unchanged (a smaller nominal box keeps x = z + e
        inside X); the margins are named in ``policy['margins']``. Margins are ≥ 0, one per
        state (x) or input (u); an empty bound raises a ValueError naming it.
        """
        if not self.boxes:
            raise TypeError("TubeDesign.with_margins: explicit margins need box X and U (the "
                            "tightened sets here are polytopes); tighten the polytope rows instead")
        t = self.tightened
        kw = {}
        added = self.margins
        for name, m, lo, hi, names in (("x", x, t.x_min, t.x_max, self.state_names),
                                       ("u", u, t.u_min, t.u_max, self.input_names)):
            if m is None:
                continue
            m = np.asarray(m, float).reshape(-1)
            if m.shape != np.shape(lo) or not np.all(np.isfinite(m)) or m.min() < 0:
                raise ValueError(f"TubeDesign.with_margins: {name} needs {np.size(lo)} finite "
                                 f"margins >= 0, got {m.tolist()}")
            new_lo, new_hi = np.asarray(lo) + m, np.asarray(hi) - m
            empty = np.flatnonzero(new_lo > new_hi)
            if empty.size:
                i = int(empty[0])
                raise ValueError(f"TubeDesign.with_margins: margin {m[i]:g} on {names[i]} empties "
                                 f"its tightened bound [{lo[i]:g}, {hi[i]:g}]")
            kw[f"{name}_min"], kw[f"{name}_max"] = frozen(new_lo), frozen(new_hi)
            added[name] = tuple(float(v) for v in np.asarray(added.get(name, np.zeros_like(m))) + m)
        return replace(self, tightened=replace(t, **kw), policy={**self.policy, "margins": added})

    # ------------------------------------------------------------------ save / load
    def to_json(self) -> dict:
        """The certificate's JSON document (``workbench.certificates.export``) with the tube
        beside it under "tube": A, B, K, Q, R, X, U, the names, Ts and the policy."""
        try:
            doc = certificate_to_json(self.certificate)
        except ValueError as exc:
            raise ValueError(f"TubeDesign.save: the certificate cannot be written ({exc}); the "
                             "certificate JSON format has no form for this E or W yet") from None
        doc["tube"] = {"format": TUBE_FORMAT, "A": np.asarray(self.A).tolist(),
                       "B": np.asarray(self.B).tolist(), "K": np.asarray(self.K).tolist(),
                       "Q": np.asarray(self.Q).tolist(), "R": np.asarray(self.R).tolist(),
                       "W": _set_doc(self.W), "X": _set_doc(self.X), "U": _set_doc(self.U),
                       "state_names": list(self.state_names), "input_names": list(self.input_names),
                       "Ts": self.Ts, "policy": {str(k): str(v) for k, v in self.policy.items()}}
        return doc

    def save(self, path: "str | Path") -> Path:
        """Write the design as one JSON document (``to_json``); returns the path. The stored
        verdict is informative only: ``load`` re-runs the exact check."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        # atomic: never a half-written design under the final name
        return jsonio.write(path, self.to_json(), indent=1)

    @classmethod
    def load(cls, path: "str | Path", *, require_proved: bool = True) -> "TubeDesign":
        """Read a design written by ``save``. E is re-checked exactly against the stored W and
        A − BK (``check_rpi``); the stored verdict is never trusted, and an E that is not
        proved is refused unless ``require_proved=False`` (then the design carries the verdict)."""
        path = Path(path)
        loaded = load_certificate(path)
        doc = json.loads(path.read_text())
        tube = doc.get("tube") if isinstance(doc, dict) else None
        if not isinstance(tube, dict):
            raise ValueError(f"TubeDesign.load: {path} is a certificate file without a tube (no key "
                             "'tube'); pass load_certificate(path) as certificate= to design_tube")
        try:
            if tube.get("format") != TUBE_FORMAT:
                raise ValueError(f"TubeDesign.load: {path} has tube format {tube.get('format')!r}, "
                                 f"expected {TUBE_FORMAT!r}")
            design = design_tube(np.asarray(tube["A"], float), np.asarray(tube["B"], float),
                                 _set_undoc(tube["W"]) if tube.get("W") else loaded.W,
                                 _set_undoc(tube["X"]), _set_undoc(tube["U"]),
                                 Q=tube["Q"], R=tube["R"], K=tube["K"], certificate=loaded,
                                 require_proved=require_proved, disturbance=loaded.disturbance,
                                 state_names=tube.get("state_names"), input_names=tube.get("input_names"),
                                 Ts=tube.get("Ts"))
        except KeyError as exc:
            raise ValueError(f"TubeDesign.load: {path} has no key {exc} under 'tube'") from None
        except ValueError as exc:  # e.g. an E that is no longer proved: say which file
            raise type(exc)(f"TubeDesign.load: {path}: {exc}") from None
        policy = {**dict(tube.get("policy") or {}), "loaded_from": str(path)}
        return replace(design, policy=policy)

    @classmethod
    def from_certificate(cls, certificate: "LoadedCertificate | Certificate", A, B, X: ConvexSet,
                         U: ConvexSet, **kw: Any) -> "TubeDesign":
        """``design_tube(A, B, certificate.W, X, U, certificate=certificate, **kw)``: a tube on a
        certificate built or loaded elsewhere, re-checked against its own W and A − BK."""
        return design_tube(A, B, certificate.W, X, U, certificate=certificate, **kw)


# ---------------------------------------------------------------------- input checks
def _names(names, k: int, prefix: str, what: str) -> tuple[str, ...]:
    if names is None or len(names) == 0:
        return tuple(f"{prefix}{i}" for i in range(k))
    if isinstance(names, str):
        raise TypeError(f"{what}: expected a sequence of {k} names, got the string {names!r}")
    names = tuple(str(s) for s in names)
    if len(names) != k:
        raise ValueError(f"{what}: expected {k} names, got {len(names)}: {names}")
    if len(set(names)) != k:
        raise ValueError(f"{what}: names must be distinct, got {names}")
    return names


def _as_set(S: Any, name: str, who: str) -> ConvexSet:
    """S itself when it is a ConvexSet; a TypeError naming the argument and the fix otherwise."""
    if isinstance(S, ConvexSet):
        return S
    if S is None:
        raise TypeError(f"{who}: {name} is required (a workbench.sets set, e.g. Box.symmetric(r))")
    if isinstance(S, (np.ndarray, list, tuple, numbers.Number)):
        raise TypeError(f"{who}: {name} is a {type(S).__name__}, not a set; wrap it in one of "
                        f"workbench.sets, e.g. {name} = Box.symmetric(w) for |{name.lower()}_i| <= w_i, "
                        f"Box(lo=..., hi=...) or HPolytope(A=H, b=h)")
    raise TypeError(f"{who}: {name} must be a workbench.sets.ConvexSet (Box, HPolytope, Zonotope, "
                    f"Ellipsoid, ...), got {type(S).__name__}")


def _weight(M: Any, k: int, name: str, who: str, *, definite: bool) -> np.ndarray:
    """M as a symmetric k×k matrix, positive definite (``definite``) or semidefinite."""
    M = np.atleast_2d(np.asarray(M, float))
    if M.shape != (k, k):
        raise ValueError(f"{who}: {name} must be {k}x{k}, got shape {M.shape}")
    if not np.all(np.isfinite(M)):
        raise ValueError(f"{who}: {name} must be finite")
    scale = max(1.0, float(np.abs(M).max()))
    if not np.allclose(M, M.T, rtol=0, atol=1e-10 * scale):
        raise ValueError(f"{who}: {name} must be symmetric (largest |{name} - {name}ᵀ| = "
                         f"{np.abs(M - M.T).max():.3g})")
    lam = float(np.linalg.eigvalsh(0.5 * (M + M.T)).min())
    if definite and not lam > 1e-12 * scale:
        raise ValueError(f"{who}: {name} must be positive definite (smallest eigenvalue {lam:.3g})")
    if not definite and lam < -1e-10 * scale:
        raise ValueError(f"{who}: {name} must be positive semidefinite (smallest eigenvalue {lam:.3g})")
    return 0.5 * (M + M.T)


def _terminal_weight(A, B, K, Q, R, lqr: tuple[np.ndarray, np.ndarray] | None = None) -> tuple[np.ndarray, str]:
    """(P, how): the DARE P when K is the LQR gain of (Q, R), else the Lyapunov P of A − BK
    with stage cost Q + KᵀRK (both give A_clᵀPA_cl − P = −(Q + KᵀRK), the cost decrease).
    ``lqr``: ``dlqr(A, B, Q, R)`` when the caller has already solved it."""
    K_lqr, P = dlqr(A, B, Q, R) if lqr is None else lqr
    if np.allclose(K, K_lqr, rtol=1e-8, atol=1e-10 * max(1.0, float(np.abs(K_lqr).max()))):
        return P, "dare"
    A_cl = A - B @ K
    P = scipy.linalg.solve_discrete_lyapunov(A_cl.T, Q + K.T @ R @ K)
    return 0.5 * (P + P.T), "lyapunov"


def _covers(outer: ConvexSet, inner: ConvexSet) -> bool:
    """inner ⊆ outer: the exact test where the sets have one (``contains_set``), else the
    vertices of a polytopic inner set; equal sets always pass (an RPI proof for W' ⊇ W holds for W)."""
    if outer is inner:
        return True
    if outer.dim != inner.dim:
        return False
    try:
        return bool(outer.contains_set(inner))
    except NotImplementedError:
        V = polytope_vertices(inner)
        return V is not None and bool(np.all(outer.contains(V)))


def _set_doc(S: ConvexSet) -> dict:
    # X and U may be HPolytopes, which the certificate format does not cover: their own form here
    if isinstance(S, HPolytope):
        return {"type": "hpolytope", "A": np.asarray(S.A).tolist(), "b": np.asarray(S.b).tolist()}
    return set_to_json(S)


def _set_undoc(d: dict) -> ConvexSet:
    if isinstance(d, dict) and d.get("type") == "hpolytope":
        return HPolytope(A=np.asarray(d["A"], float), b=np.asarray(d["b"], float))
    return set_from_json(d)


# ---------------------------------------------------------------------- certificates
def _certify(name: str, A_cl: np.ndarray, W: ConvexSet, disturbance: str, options: dict) -> Certificate:
    """``certify(name, A_cl, W)``. For a W the constructions cannot take (an HPolytope: they
    need generators), E is built for the interval hull B_W ⊇ W (the box of W's vertices) and
    A_cl E ⊕ W ⊆ A_cl E ⊕ B_W ⊆ E carries the proof over: 'mrpi-eps' is proved for B_W by its
    own theorem (the certificate's W is B_W), every other E is proved for W itself by the exact
    check over W's vertices (``check_rpi``; an LMI ellipsoid is repaired as usual)."""
    try:
        return certify(name, A_cl, W, disturbance=disturbance, verify=False, **options)
    except ValueError as exc:
        V = polytope_vertices(W)
        if "disturbance set must be" not in str(exc) or V is None:
            raise
    lo, hi = W.interval_hull()
    hull = Box(lo=np.minimum(lo, V.min(axis=0)), hi=np.maximum(hi, V.max(axis=0)))  # ⊇ conv V
    if name == "mrpi-eps":
        cert = certify(name, A_cl, hull, disturbance=disturbance, verify=False, **options)
        note = "proved for the interval hull of W (a box containing W's vertices)"
    else:
        cert = build(name, A_cl, hull, disturbance=disturbance, **options)
        cert = replace(cert, params={**cert.params, "rho": spectral_radius(A_cl)})
        cert = prove(cert, A_cl, W)
        note = "built on the interval hull of W, proved for W itself by its vertices"
    return replace(cert, params={**cert.params, "built_on": note})


def _exact_verdict(name: str, E: ConvexSet, A_cl: np.ndarray, W: ConvexSet, params: dict):
    """The exact check of a stored E (``check_rpi``); where it is undecided for an 'mrpi-eps'
    set (whose RPI margin is round-off-sized), the mRPI theorem for that stored set decides."""
    proof = check_rpi(E, A_cl, W)
    if proof.verdict != "undecided" or name != "mrpi-eps" or "s" not in params or "alpha" not in params:
        return proof
    try:
        return mrpi_proof(A_cl, W, dict(params), F=E)
    except (TypeError, ValueError, KeyError):  # a stored report the theorem cannot read
        return proof


def _from_loaded(loaded: LoadedCertificate, A_cl: np.ndarray, W: ConvexSet | None) -> Certificate:
    """A Certificate for a loaded one: its A_cl must be A − BK, W (when given) its own W, and
    the verdict is the exact check of its set against its W (the stored status is ignored)."""
    if loaded.set is None:
        raise ValueError(f"design_tube: the loaded certificate {loaded.certificate!r} has no set")
    if loaded.W is None:
        raise ValueError(f"design_tube: the loaded certificate {loaded.certificate!r} has no W")
    L = np.asarray(loaded.A_cl, float)
    if L.shape != A_cl.shape:
        raise ValueError(f"design_tube: the loaded certificate's A_cl is {L.shape[0]}x{L.shape[-1]} but "
                         f"A - BK is {A_cl.shape[0]}x{A_cl.shape[1]}")
    diff = float(np.abs(L - A_cl).max())
    if diff > 1e-9 * max(1.0, float(np.abs(A_cl).max())):
        raise ValueError(f"design_tube: the loaded certificate was not built for this A - BK "
                         f"(largest entry difference {diff:.3g}); pass the K it was built with")
    if W is not None and not _covers(loaded.W, W):
        raise ValueError("design_tube: W is not contained in the loaded certificate's own W (E is "
                         "proved for that W only); pass W=None or a W inside it")
    proof = _exact_verdict(loaded.certificate, loaded.set, A_cl, loaded.W, dict(loaded.params))
    params = {**loaded.params, "stored_status": loaded.status,
              "exact_check": "re-run on load (check_rpi); the stored status is not used"}
    return Certificate(name=loaded.certificate, set=loaded.set, heuristic=loaded.certificate in _HEURISTIC,
                       params=params, status="loaded", disturbance=loaded.disturbance, proof=proof,
                       A_cl=A_cl, W=loaded.W)


def _from_given(cert: Certificate, A_cl: np.ndarray, W: ConvexSet) -> Certificate:
    """A given Certificate re-proved for this design: its A_cl must be A − BK and its W (when it
    has one) must contain W; then its set's verdict is re-derived by the exact check against
    A − BK and that W (``_exact_verdict``: an RPI proof for W' ⊇ W holds for W), so a proof
    carried by the object (made for another W, or forged) is never used."""
    if cert.set is None:
        raise ValueError(f"design_tube: certificate {cert.name!r} has no set ({cert.status})")
    if cert.A_cl is None:
        raise ValueError(f"design_tube: the given certificate {cert.name!r} does not record its A_cl "
                         "(build it with certify(name, A - BK, W))")
    C = np.asarray(cert.A_cl, float)
    if C.shape != A_cl.shape or not np.allclose(C, A_cl, rtol=0, atol=1e-12):
        diff = float(np.abs(C - A_cl).max()) if C.shape == A_cl.shape else math.inf
        raise ValueError(f"design_tube: the given certificate was not built for A - BK (its A_cl is "
                         f"{C.shape[0]}x{C.shape[-1]}, largest entry difference {diff:.3g}); pass the K it "
                         "was built with")
    if cert.W is not None and not _covers(cert.W, W):
        raise ValueError("design_tube: W is not contained in the given certificate's own W (its set is "
                         "proved for that W only); certify it for this W")
    W_proof = cert.W if cert.W is not None else W
    proof = _exact_verdict(cert.name, cert.set, A_cl, W_proof, dict(cert.params))
    params = {**cert.params, "given_verdict": cert.verdict,
              "exact_check": "re-run by design_tube for A - BK and W (the given proof is not used)"}
    return replace(cert, proof=proof, A_cl=A_cl, W=W_proof, params=params)


# ---------------------------------------------------------------------- design
def design_tube(A, B=None, W: ConvexSet | None = None, X: ConvexSet | None = None,
                U: ConvexSet | None = None, *, Q=None, R=None, K=None,
                certificate: "str | Certificate | LoadedCertificate" = "lmi-logdet",
                require_proved: bool = True, certificate_options: dict | None = None,
                disturbance: str = "", state_names=None, input_names=None,
                Ts: float | None = None) -> TubeDesign:
    """The tube for x⁺ = Ax + Bu + w, w ∈ W, x ∈ X, u ∈ U (module docstring).

    ``design_tube(A, B, W, X, U)`` or ``design_tube(sys, W, X, U)`` with a discrete
    python-control ``StateSpace`` (``workbench.synthesis.as_discrete``; its dt becomes Ts).
    W is any ``workbench.sets`` set; X and U are a ``Box`` or an ``HPolytope`` (Hx ≤ h). Q, R
    (symmetric, Q ⪰ 0, R ≻ 0) default to identities; K defaults to their LQR gain.
    ``certificate`` is a ``workbench.certificates.CERTIFICATE_NAMES`` entry ('mrpi-eps' is the
    least conservative; for a W given by half-spaces, E is built on W's interval hull and proved
    for W by its vertices), a ``Certificate`` from ``certify`` for A − BK and W, or a
    ``LoadedCertificate`` (``load_certificate``; its A_cl must be A − BK, and E is re-proved
    against its own W). Every mistake raises TypeError/ValueError naming the argument before
    any solve; an empty tightening raises ``TighteningError`` naming the row.
    """
    who = "design_tube"
    if looks_like_statespace(A):
        if U is not None:
            raise TypeError(f"{who}: with a StateSpace pass design_tube(sys, W, X, U) (no B)")
        B, W, X, U = None, B, W, X  # the StateSpace takes the place of (A, B)
        A, B, Ts_sys = as_discrete(A)
    else:
        if B is None:
            raise TypeError(f"{who}: B is required with an array A (or pass a discrete StateSpace)")
        A, B, Ts_sys = as_discrete(A, B)
    if Ts is not None:
        if isinstance(Ts, bool) or not isinstance(Ts, numbers.Real) or not (math.isfinite(Ts) and Ts > 0):
            raise ValueError(f"{who}: Ts must be a sample time > 0 (s) or None, got {Ts!r}")
        if Ts_sys is not None and not math.isclose(float(Ts), Ts_sys, rel_tol=1e-12):
            raise ValueError(f"{who}: Ts = {Ts!r} differs from the StateSpace's dt = {Ts_sys!r}")
    Ts = float(Ts) if Ts is not None else Ts_sys
    n, m = B.shape
    loaded = certificate if isinstance(certificate, LoadedCertificate) else None
    if loaded is not None and W is None:
        W = loaded.W
    W, X, U = _as_set(W, "W", who), _as_set(X, "X", who), _as_set(U, "U", who)
    for name, S, d, what in (("W", W, n, "the state dimension n"), ("X", X, n, "the state dimension n"),
                             ("U", U, m, "the input dimension m")):
        if S.dim != d:
            raise ValueError(f"{who}: {name} has dimension {S.dim}, expected {d} ({what}: A is "
                             f"{n}x{n}, B is {n}x{m})")
    halfspaces(X, "design_tube: X")  # X and U need rows Hx ≤ h (TypeError otherwise)
    halfspaces(U, "design_tube: U")
    state_names = _names(state_names, n, "x", f"{who}: state_names")
    input_names = _names(input_names, m, "u", f"{who}: input_names")
    Q = np.eye(n) if Q is None else _weight(Q, n, "Q", who, definite=False)
    R = np.eye(m) if R is None else _weight(R, m, "R", who, definite=True)
    lqr = dlqr(A, B, Q, R)
    K_given = K is not None
    K = lqr[0] if K is None else np.atleast_2d(np.asarray(K, float))
    if K.shape != (m, n):
        raise ValueError(f"{who}: K must be {m}x{n} (m x n), got {K.shape}")
    rho = spectral_radius(A - B @ K)
    if not rho < 1.0:
        raise ValueError(f"{who}: K does not stabilise A - BK: its spectral radius rho(A - BK) = "
                         f"{rho:.4f} >= 1; give a stabilising K or omit it (LQR of Q, R)")
    P, _how = _terminal_weight(A, B, K, Q, R, lqr)
    A_cl = A - B @ K
    if loaded is not None:
        cert = _from_loaded(loaded, A_cl, W)
        certificate = cert.name
    elif isinstance(certificate, Certificate):
        given_verdict = certificate.verdict
        cert = _from_given(certificate, A_cl, W)
        certificate = cert.name
        if given_verdict != cert.verdict:
            warnings.warn(f"design_tube: the given certificate {certificate!r} said {given_verdict!r}; the exact "
                          f"check for this design's A - BK and W gives {cert.verdict!r} (used)", stacklevel=2)
    elif isinstance(certificate, str):
        cert = _certify(certificate, A_cl, W, disturbance, dict(certificate_options or {}))
    else:
        raise TypeError(f"{who}: certificate must be a name, a Certificate or a LoadedCertificate, "
                        f"got {type(certificate).__name__}")
    if cert.set is None:
        raise ValueError(f"{who}: certificate {certificate!r} has no set ({cert.status})")
    if require_proved and not cert.verified:
        reason = cert.proof.reason if cert.proof is not None else cert.status
        raise ValueError(f"{who}: certificate {certificate!r} is {cert.verdict}, not proved "
                         f"({reason}); pass require_proved=False to use it anyway")
    if isinstance(X, Box) and isinstance(U, Box):
        tight = tighten_boxes(X.lo, X.hi, U.lo, U.hi, K, cert.set)
    else:
        tight = tighten_sets(X, U, K, cert.set, state_names=state_names, input_names=input_names)
    return TubeDesign(A=frozen(A), B=frozen(B), K=frozen(K), Q=frozen(Q), R=frozen(R),
                      P=frozen(P), W=W, X=X, U=U, certificate=cert, tightened=tight,
                      policy={"certificate": certificate, "disturbance": disturbance,
                              "gain": "given" if K_given else "LQR(Q, R)"},
                      state_names=state_names, input_names=input_names, Ts=Ts)


# ---------------------------------------------------------------------- the controller
def _rows(design: TubeDesign) -> tuple[np.ndarray, np.ndarray, tuple, np.ndarray, np.ndarray, tuple]:
    """(H_x, h_x, names, H_u, h_u, names): the tightened sets as rows (boxes as ±e_i rows)."""
    t = design.tightened
    if isinstance(t, TightenedSets):
        return (np.array(t.H_x), np.array(t.h_x), t.x_rows, np.array(t.H_u), np.array(t.h_u), t.u_rows)
    return (*named_halfspaces(t.X, design.state_names, "X"), *named_halfspaces(t.U, design.input_names, "U"))


class TubeMPCController(TubeController):
    """``TubeController`` that diagnoses an infeasible first QP of a run: it names the state
    and the binding constraint, and warns once per run (or raises, ``on_infeasible='raise'``)
    instead of falling back silently."""

    def __init__(self, *args: Any, diagnosis: dict, on_infeasible: str = "warn", **kw: Any) -> None:
        self.diagnosis, self.on_infeasible = diagnosis, on_infeasible
        self.start_problem: str | None = None
        super().__init__(*args, **kw)

    def reset(self, x0: np.ndarray | None = None) -> None:
        super().reset(x0)
        self.start_problem = None

    def command(self, x: np.ndarray):
        first = self.k == 0
        step = super().command(x)
        if first and step.fallback != "none":
            self.start_problem = msg = _diagnose_start(self.diagnosis, np.asarray(x, float), step.status)
            if self.on_infeasible == "raise":
                raise InfeasibleStartError(msg)
            warnings.warn(msg, InfeasibleStartWarning, stacklevel=2)
        return step


def _diagnose_start(d: dict, x0: np.ndarray, status: str) -> str:
    """Why the first QP from x0 failed: x0 outside the tightened X (the row), the terminal set
    out of reach in N steps, or the constraint row that needs the largest slack in a
    slack-relaxed QP (min Σ slack subject to the same dynamics and rows)."""
    Hx, hx, xn, Hu, hu, un, N = d["Hx"], d["hx"], d["x_rows"], d["Hu"], d["hu"], d["u_rows"], d["N"]
    head = (f"tube_mpc: the first nominal QP from x0 = {np.array2string(x0, precision=4)} has no solution "
            f"({status}); the loop falls back to an uncertified step")
    viol = Hx @ x0 - hx
    tol = 1e-9 * (1.0 + np.abs(hx))
    if np.any(viol > tol):
        i = int(argmax_tied(np.where(viol > tol, viol / (1.0 + np.abs(hx)), -np.inf)))
        return (f"{head}: x0 is outside the tightened state set X ⊖ E at {xn[i]} "
                f"({Hx[i] @ x0:.4g} > {hx[i]:.4g}); start inside X ⊖ E")
    import cvxpy as cp  # local: only this diagnosis of an infeasible start needs cvxpy here

    A, B = d["A"], d["B"]
    nx, nu = B.shape
    Xv, Uv = cp.Variable((nx, N + 1)), cp.Variable((nu, N))
    sx, su = cp.Variable((len(hx), N), nonneg=True), cp.Variable((len(hu), N), nonneg=True)
    cons = [Xv[:, 0] == x0, Xv[:, 1:] == A @ Xv[:, :N] + B @ Uv,
            Hx @ Xv[:, 1:] <= hx[:, None] + sx, Hu @ Uv <= hu[:, None] + su]
    T = d["terminal"]
    if T is not None:
        free = cp.Problem(cp.Minimize(cp.sum(sx) + cp.sum(su)), cons)
        free.solve(solver=cp.CLARABEL)
        if free.status == "optimal" and float(free.value) <= 1e-7 * (1.0 + float(np.abs(hx).max())):
            return (f"{head}: the binding constraint is the terminal set (the LQR level set, gamma = "
                    f"{T['gamma']:.4g}), out of reach in N = {N} steps; increase N or pass terminal=None")
        st = cp.Variable(nonneg=True)
        cons.append(cp.sum_squares(T["L"] @ (Xv[:, N] - d["x_ref"])) <= T["gamma"] + st)
        slack = [sx, su, st]
    else:
        slack = [sx, su]
    prob = cp.Problem(cp.Minimize(sum(cp.sum(s) for s in slack)), cons)
    prob.solve(solver=cp.CLARABEL)
    if prob.status != "optimal":
        return f"{head}: the slack-relaxed QP ended {prob.status} as well (check A, B and x0)"
    totals = np.r_[np.asarray(sx.value).sum(axis=1), np.asarray(su.value).sum(axis=1),
                   [float(slack[2].value)] if len(slack) == 3 else []]
    names = list(xn) + list(un) + (["the terminal set"] if len(slack) == 3 else [])
    i = int(argmax_tied(totals))
    return (f"{head}: the binding constraint is {names[i]} (it needs a total violation of "
            f"{totals[i]:.4g} over the horizon in the least-violating plan); start closer to the "
            "reference, lengthen N or enlarge the constraint")


_UNSET = object()


def tube_mpc(design: TubeDesign, N: int | None = None, Q=None, R=None, P=None, *,
             terminal: "str | None" = "lqr", x_ref=None, solver: str = "CLARABEL",
             on_infeasible: str = "warn", terminal_set: Any = _UNSET) -> TubeMPCController:
    """The rigid Tube-MPC on ``design``: the nominal QP (cvxpy Parameters, built once)

        min Σ_{i<N} ‖z_i − x_ref‖²_Q + ‖v_i‖²_R + ‖z_N − x_ref‖²_P
        s.t. z⁺ = Az + Bv,  z_i ∈ X ⊖ E,  v_i ∈ U ⊖ (−K)E,  z_N ∈ X_f,

    and u = v_0 − K(x − z_0). Q, R default to the design's; P to the DARE solution of (A, B, Q, R)
    when the design's K is their LQR gain, otherwise to the Lyapunov solution of
    A_clᵀPA_cl − P + Q + KᵀRK = 0 (a given P must satisfy A_clᵀPA_cl − P ⪯ −(Q + KᵀRK)).

    ``terminal='lqr'`` (default): X_f = {z : (z − x_ref)ᵀP(z − x_ref) ≤ γ}, γ the largest level
    inside X ⊖ E with −K(z − x_ref) ∈ U ⊖ (−K)E, in closed form per row (H_i, h_i) of either set:
    γ = min_i (h_i − H_i x_ref)² / (H_i P⁻¹ H_iᵀ). Recursive feasibility (Mayne et al. 2005)
    assumes X_f invariant under z⁺ = (A − BK)z (with x_ref an equilibrium, A x_ref = x_ref, at
    v = 0) within the tightened sets: it holds here because A_clᵀPA_cl ⪯ P, and a level set of
    P inside the constraints is then invariant. ``terminal=None``: no terminal constraint, no
    guarantee beyond the QP being solved at each step.

    Non-box X or U are imposed as the tightened sets' own cvxpy constraints (Hx ≤ h), so the
    cvxpy path ('CLARABEL' unless ``solver`` names another cvxpy solver) is used for them and
    for a terminal set, even when ``solver='fast'`` (the fast path is box-only and has no
    terminal set). An infeasible first QP of a run warns once with the state and the binding
    constraint (``InfeasibleStartWarning``), or raises ``InfeasibleStartError`` with
    ``on_infeasible='raise'``. ``terminal_set=`` (bool) is a deprecated alias of ``terminal``.
    """
    who = "tube_mpc"
    if not isinstance(design, TubeDesign):
        raise TypeError(f"{who}: design must be a TubeDesign (from design_tube), got {type(design).__name__}")
    if N is None:
        raise TypeError(f"{who}: the horizon N is required (a positive integer)")
    if isinstance(N, bool) or not isinstance(N, numbers.Integral):
        raise TypeError(f"{who}: N must be a positive integer (the horizon in steps), got {N!r}")
    if N < 1:
        raise ValueError(f"{who}: N must be a positive integer (the horizon in steps), got {N!r}")
    if terminal_set is not _UNSET:
        warnings.warn("tube_mpc: terminal_set= is deprecated; use terminal='lqr' or terminal=None",
                      DeprecationWarning, stacklevel=2)
        terminal = "lqr" if terminal_set else None
    if terminal not in ("lqr", None):
        raise ValueError(f"{who}: terminal must be 'lqr' or None, got {terminal!r}")
    if on_infeasible not in ("warn", "raise"):
        raise ValueError(f"{who}: on_infeasible must be 'warn' or 'raise', got {on_infeasible!r}")
    if solver not in SOLVERS:
        raise ValueError(f"{who}: solver {solver!r} is not one of {list(SOLVERS)}")
    A, B, K = np.array(design.A), np.array(design.B), np.array(design.K)
    n, m = B.shape
    own_weights = Q is None and R is None
    Q = np.array(design.Q) if Q is None else _weight(Q, n, "Q", who, definite=False)
    R = np.array(design.R) if R is None else _weight(R, m, "R", who, definite=True)
    A_cl = A - B @ K
    if P is None:  # with the design's own (Q, R), its P is this terminal weight already
        P = np.array(design.P) if own_weights else _terminal_weight(A, B, K, Q, R)[0]
    else:
        P = _weight(P, n, "P", who, definite=True)
        if terminal == "lqr":
            D = A_cl.T @ P @ A_cl - P + Q + K.T @ R @ K
            lam = float(np.linalg.eigvalsh(0.5 * (D + D.T)).max())
            if lam > 1e-9 * max(1.0, float(np.abs(P).max())):
                raise ValueError(f"{who}: P does not satisfy A_clᵀ P A_cl - P ⪯ -(Q + KᵀRK) (largest "
                                 f"eigenvalue {lam:.3g} > 0), which the terminal set's invariance and "
                                 "the cost decrease need; omit P (the DARE/Lyapunov P) or pass terminal=None")
    x_ref = np.zeros(n) if x_ref is None else np.asarray(x_ref, float).reshape(-1)
    if x_ref.shape != (n,) or not np.all(np.isfinite(x_ref)):
        raise ValueError(f"{who}: x_ref must be {n} finite numbers, got shape {x_ref.shape}")
    Hx, hx, xn, Hu, hu, un = _rows(design)
    Xf, info, term = None, {}, None
    if terminal == "lqr":
        if not np.allclose(A @ x_ref, x_ref, rtol=0, atol=1e-9 * (1.0 + float(np.abs(x_ref).max()))):
            raise ValueError(f"{who}: terminal='lqr' needs x_ref to be an equilibrium at zero input "
                             "(A x_ref = x_ref); choose such an x_ref or pass terminal=None")
        # rows in z: H_x z ≤ h_x and G(−K)(z − x_ref) ≤ g
        H = np.vstack([Hx, -Hu @ K])
        h = np.concatenate([hx, hu - Hu @ K @ x_ref])
        Xf, info = lqr_level_set(P, H, h, x_ref, tuple(xn) + tuple(f"{r} (via -K)" for r in un))
        term = {"gamma": info["gamma"], "L": _sqrt_psd(P)}
    t = design.tightened
    use = solver
    if solver == "fast" and (not design.boxes or Xf is not None):
        use = "CLARABEL"  # the fast path is box-only, without a terminal set (see the docstring)
    data = MPCProblemData(A=A, B=B, Q=Q, R=R, P=np.array(P), N=int(N), x_min=np.array(t.x_min),
                          x_max=np.array(t.x_max), u_min=np.array(t.u_min), u_max=np.array(t.u_max),
                          x_ref=x_ref)
    sets = {} if design.boxes else {"state_set": t.X, "input_set": t.U}
    qp = NominalMPC(data, solver=use, terminal_set=Xf, **sets)
    if isinstance(design.U, Box):
        u_lo, u_hi = np.array(design.U.lo), np.array(design.U.hi)
    else:  # a fallback step (uncertified) is clipped to U's interval hull
        u_lo, u_hi = design.U.interval_hull()
    diagnosis = {"A": A, "B": B, "Hx": Hx, "hx": hx, "x_rows": xn, "Hu": Hu, "hu": hu, "u_rows": un,
                 "N": int(N), "x_ref": x_ref, "terminal": term}
    ctrl = TubeMPCController(qp, K, u_lo, u_hi, x_ref, None, 0, diagnosis=diagnosis,
                             on_infeasible=on_infeasible)
    ctrl.terminal_set, ctrl.terminal_info, ctrl.P, ctrl.solver = Xf, info, np.array(P), use
    return ctrl


__all__ = ["design_tube", "InfeasibleStartError", "InfeasibleStartWarning", "tube_mpc", "TubeDesign",
           "TubeMPCController"]
