"""The one way the spacecraft's Tube-MPC gets its tube: a policy, and ``choose_tube``.

``reproduce``, every study and ``bench`` call ``choose_tube(scenario, TUBE_POLICY)``, so the main
job, the studies and the benchmark run the same controller. The policy lists (certificate,
disturbance model) candidates in order; a candidate qualifies when its set is *proved* RPI for
e⁺ = (A − BK)e + w, w ∈ W (``workbench.certificates``) and the tightening X ⊖ E, U ⊖ KE leaves
every constraint non-empty. Models are tried in the order they first appear, a later one only
when no candidate of an earlier one qualifies; within a model ``select='first'`` takes the first
that qualifies, ``'least-input'`` the one that consumes the smallest share max_j of the input
ranges (shares equal within ``workbench.ties.TIE_RTOL`` go to the candidate listed first).

Before solving any LMI for a model, the minimal RPI set's inner truncation F_s = ⊕_{i<s} A_clⁱW
is tightened: every RPI set contains it, so if it already empties a constraint no candidate for
that model can fit and the model is skipped with that reason.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np
import pandas as pd

from ..certificates import CERTIFICATE_NAMES, truncated_sum
from ..certificates.cache import cached_certify
from ..control.mpc import ancillary_gain
from ..control.tightening import TighteningError
from ..control.tube import TubeDesign, design_tube
from ..sets import Box
from ..ties import argmin_tied
from .design import design, tighten
from .disturbances import disturbance_set
from .scenario import Scenario

#: (certificate, disturbance model) in order; None is the scenario's own model. The mRPI outer
#: approximation first (the least conservative proved set, so the least tightening), then the LMI
#: ellipsoids; the delay-induced model as the fallback W.
DEFAULT_CANDIDATES: tuple[tuple[str, str | None], ...] = (
    ("mrpi-eps", None), ("lmi-logdet", None), ("lmi-trace", None),
    ("mrpi-eps", "delay-induced"), ("lmi-logdet", "delay-induced"), ("lmi-trace", "delay-induced"))


@dataclass(frozen=True)
class TubePolicy:
    """Which tubes may be used, in which order, and how one is picked (module docstring)."""

    candidates: tuple[tuple[str, str | None], ...] = DEFAULT_CANDIDATES
    select: str = "first"
    prefilter_terms: int = 100
    """Terms of the minimal-RPI inner truncation used to skip models that cannot fit (0: off)."""

    def __post_init__(self) -> None:
        if self.select not in ("first", "least-input"):
            raise ValueError(f"TubePolicy.select: {self.select!r} is not 'first' or 'least-input'")
        if not self.candidates:
            raise ValueError("TubePolicy.candidates: needs at least one (certificate, model) pair")


#: The policy of ``reproduce``, the studies and ``bench``.
TUBE_POLICY = TubePolicy()


@dataclass(frozen=True)
class TubeChoice:
    """The chosen tube (or None), its (certificate, model), and every candidate's outcome."""

    design: TubeDesign | None
    certificate: str | None
    disturbance: str | None
    candidates: pd.DataFrame

    def sim_options(self) -> dict[str, Any]:
        """SimOptions fields that make ``workbench.paper.simulate`` run on this tube, the design
        itself (empty: untightened)."""
        if self.design is None:
            return {}
        return {"tube": self.design}

    @property
    def reason(self) -> str:
        """Why nothing was chosen (the rejected candidates), or ''."""
        if self.design is not None:
            return ""
        return "; ".join(f"{r.certificate} ({r.disturbance}): {r.outcome}" for r in self.candidates.itertuples())


@lru_cache(maxsize=64)
def tube_certificate(scenario: Scenario, name: str, disturbance: str | None = None,
                     q_scale: float = 1.0, r_scale: float = 1.0) -> Any:
    """The named, independently verified certificate (``workbench.certificates.certify``) for
    e⁺ = (A − BK)e + w, w ∈ W, with K the ancillary gain LQR(A, B, q·Q, r·R) (the design's K for
    (1, 1)) and W the disturbance model ``disturbance`` (default: the scenario's).

    Cached per process (the seed does not enter: it is dropped from the key) and on disk by
    content (``workbench.certificates.cache``), so a new process reuses it.
    """
    if scenario.seed != 0:
        return tube_certificate(scenario.replace(seed=0), name, disturbance, q_scale, r_scale)
    if name not in CERTIFICATE_NAMES:
        raise ValueError(f"certificate: {name!r} is not one of {list(CERTIFICATE_NAMES)}")
    d = design(scenario)
    A_cl = np.asarray(d.A) - np.asarray(d.B) @ ancillary_gain(d, q_scale, r_scale)
    model = disturbance_set(disturbance or scenario.disturbance_model, scenario, d)
    return cached_certify(name, A_cl, model.set, disturbance=model.name)


def _spacecraft_design(scenario: Scenario, cert: Any, K: np.ndarray | None = None,
                       require_proved: bool = True) -> TubeDesign:
    d = design(scenario)
    X = Box(lo=np.array(scenario.x_min), hi=np.array(scenario.x_max))
    U = Box(lo=np.array(scenario.u_min), hi=np.array(scenario.u_max))
    W = cert.W if cert.W is not None else disturbance_set(cert.disturbance, scenario, d).set
    return design_tube(d.A, d.B, W, X, U, Q=d.Q, R=d.R, K=d.K if K is None else K, certificate=cert,
                       disturbance=cert.disturbance, require_proved=require_proved)


@lru_cache(maxsize=64)
def _tube_for(scenario: Scenario, name: str, disturbance: str | None, q_scale: float,
              r_scale: float, require_proved: bool) -> TubeDesign:
    cert = tube_certificate(scenario, name, disturbance, q_scale, r_scale)
    if cert.set is None:
        raise ValueError(f"tube_for: certificate {name!r} produced no set ({cert.status})")
    K = ancillary_gain(design(scenario), q_scale, r_scale)
    return _spacecraft_design(scenario, cert, K, require_proved)


def tube_for(scenario: Scenario, name: str, disturbance: str | None = None, *, q_scale: float = 1.0,
             r_scale: float = 1.0, require_proved: bool = True) -> TubeDesign:
    """The spacecraft's tube on the named certificate for the disturbance model ``disturbance``
    (None: the scenario's) and the ancillary gain LQR(A, B, q·Q, r·R), as a ``TubeDesign``
    (``workbench.control.design_tube``: E, K, W, the verdict, X ⊖ E and U ⊖ (−K)E).

    ``require_proved=False`` accepts a set that is not proved RPI (a heuristic certificate, as
    the conservatism study compares): the run's ``E_proved`` premise then fails on every step.
    Cached per process; the seed does not enter.
    """
    base = scenario if scenario.seed == 0 else scenario.replace(seed=0)
    return _tube_for(base, name, disturbance, float(q_scale), float(r_scale), bool(require_proved))


def _minimal_rpi_does_not_fit(scenario: Scenario, model: str, terms: int) -> str:
    """Reason why *no* RPI set for W fits the boxes (its inner truncation F_s does not), or ''."""

    d = design(scenario)
    F = truncated_sum(d.A_cl, disturbance_set(model, scenario, d).set, terms)
    try:
        tighten(scenario, d, F)
    except ValueError as exc:
        return f"even the minimal RPI set (its {terms}-term inner truncation) does not fit: {exc}"
    return ""


def input_share(consumed_lo: np.ndarray, consumed_hi: np.ndarray, u_lo: np.ndarray, u_hi: np.ndarray) -> float:
    """max_j max(consumed_lo_j, consumed_hi_j) / half-range_j: the input share a tube uses."""
    half = 0.5 * (np.asarray(u_hi, float) - np.asarray(u_lo, float))
    return float(np.max(np.maximum(consumed_lo, consumed_hi) / half))


def _least_input(fits: list[tuple[float, str, str, TubeDesign]]) -> tuple[float, str, str, TubeDesign]:
    """The fit with the least input share; shares tied within ``TIE_RTOL`` go to the one listed
    first in the policy (round-off never picks between equally good tubes)."""
    return fits[argmin_tied([f[0] for f in fits])]


@lru_cache(maxsize=64)
def _choose(scenario: Scenario, policy: TubePolicy) -> TubeChoice:
    rows: list[dict[str, Any]] = []
    models = list(dict.fromkeys(m or scenario.disturbance_model for _, m in policy.candidates))
    chosen: tuple[float, str, str, TubeDesign] | None = None
    for model in models:  # a later model is a fallback: used only when no earlier one fits
        names = [n for n, m in policy.candidates if (m or scenario.disturbance_model) == model]
        if chosen is not None:
            rows += [{"certificate": n, "disturbance": model, "verdict": None, "outcome": "not needed"}
                     for n in names]
            continue
        blocked = (_minimal_rpi_does_not_fit(scenario, model, policy.prefilter_terms)
                   if policy.prefilter_terms else "")
        fits: list[tuple[float, str, str, TubeDesign]] = []
        for name in names:
            row: dict[str, Any] = {"certificate": name, "disturbance": model, "verdict": None}
            if blocked:
                rows.append({**row, "outcome": f"rejected: {blocked}"})
                continue
            if fits and policy.select == "first":
                rows.append({**row, "outcome": "not needed"})
                continue
            try:
                cert = tube_certificate(scenario, name, model)
            except ValueError as exc:
                rows.append({**row, "outcome": f"rejected: {exc}"})
                continue
            row["verdict"] = cert.verdict
            if cert.set is None or not cert.verified:
                rows.append({**row, "outcome": f"rejected: {'no set' if cert.set is None else cert.verdict}"})
                continue
            try:
                tube = _spacecraft_design(scenario, cert)
            except (TighteningError, ValueError) as exc:
                rows.append({**row, "outcome": f"rejected: {exc}"})
                continue
            used = input_share(tube.tightened.u_consumed_lo, tube.tightened.u_consumed_hi, tube.U.lo, tube.U.hi)
            row["input_share_used"] = used
            fits.append((used, name, model, tube))
            rows.append({**row, "outcome": "fits"})
        if fits:
            chosen = fits[0] if policy.select == "first" else _least_input(fits)
    if chosen is None:
        return TubeChoice(None, None, None, pd.DataFrame(rows))
    _, name, model, tube = chosen
    for r in rows:
        if r["certificate"] == name and r["disturbance"] == model:
            r["outcome"] = "used for the Tube-MPC"
    return TubeChoice(tube, name, model, pd.DataFrame(rows))


def choose_tube(scenario: Scenario, policy: TubePolicy = TUBE_POLICY) -> TubeChoice:
    """The tube ``policy`` picks for the scenario (cached; the seed does not enter the design)."""
    return _choose(scenario if scenario.seed == 0 else scenario.replace(seed=0), policy)


__all__ = ["DEFAULT_CANDIDATES", "TUBE_POLICY", "TubeChoice", "TubePolicy", "choose_tube", "tube_certificate",
           "tube_for"]
