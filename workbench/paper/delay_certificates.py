"""The lifted-delay certificates for the paper's scenario, and the delay-margin table.

The core (``workbench.certificates.switched``) certifies a switched system from arrays; here the
modes are the scenario's lifted error model (``workbench.delay.lifted``) for its design (A, B, K)
and d̄, the disturbance the nominal-increment bound Δv_max = ``du_max``.
"""

from __future__ import annotations

import time
from functools import lru_cache
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from ..certificates.delay_aware import DelayAwareLaw, certify_delay_aware
from ..certificates.switched import (
    BENCH_TARGET_S,
    SOLVER,
    SwitchedCertificate,
    switched_box_bound,
    switched_rpi_ellipsoid,
)
from .. import jsonio
from ..delay.lifted import lifted_error_modes
from ..sets import Zonotope
from ..synthesis.lqr import spectral_radius
from .design import design
from .scenario import Scenario


def nominal_increment_bound(scenario) -> np.ndarray:
    """Δv_max per input channel (N, N·m): the scenario's du_max, read as the bound on the nominal
    input increment |v_{k+1} − v_k| (the only exogenous signal of the lifted model)."""
    return np.asarray(scenario.du_max, float)


def lifted_problem(scenario, d_max: int, K: np.ndarray | None = None):
    """(modes, W) of the lifted error model for the scenario's design (A, B) and gain K."""

    d = design(scenario)
    K = np.asarray(d.K if K is None else K, float)
    modes, F = lifted_error_modes(np.asarray(d.A), np.asarray(d.B), K, d_max)
    return modes, Zonotope(G=F @ np.diag(nominal_increment_bound(scenario)))


def switched_certificate(scenario, d_max: int, K: np.ndarray | None = None) -> SwitchedCertificate:
    """The lifted-delay certificate for d̄ = ``d_max`` (cached per scenario, d̄ for the design's K)."""
    if K is None:
        return _cached(scenario.replace(seed=0), int(d_max))
    modes, W = lifted_problem(scenario, d_max, K)
    return switched_rpi_ellipsoid(modes, W, d_max=d_max, name=f"switched-cqlf-d{d_max}")


@lru_cache(maxsize=16)
def _cached(scenario, d_max: int) -> SwitchedCertificate:
    modes, W = lifted_problem(scenario, d_max)
    return switched_rpi_ellipsoid(modes, W, d_max=d_max, name=f"switched-cqlf-d{d_max}")


def delay_induced_certificate(scenario, d_max: int) -> SwitchedCertificate:
    """Single-mode certificate of e⁺ = A_cl e + w, w ∈ W_d = B·box(min(d̄ Δu_max, u_max − u_min))
    (the 'delay-induced' model), built and proved by the same steps as the switched one (cached
    per scenario and d̄, like ``switched_certificate``)."""
    return _cached_delay_induced(scenario.replace(seed=0), int(d_max))


@lru_cache(maxsize=16)
def _cached_delay_induced(scenario, d_max: int) -> SwitchedCertificate:
    d = design(scenario)
    du = np.minimum(d_max * np.asarray(scenario.du_max), np.asarray(scenario.u_max) - np.asarray(scenario.u_min))
    W = Zonotope(G=np.asarray(d.B) @ np.diag(du))
    return switched_rpi_ellipsoid([np.asarray(d.A_cl)], W, d_max=d_max, name=f"delay-induced-cqlf-d{d_max}",
                                  disturbance="delay-induced")


def delay_aware_certificate(scenario, d_max: int) -> tuple[DelayAwareLaw, SwitchedCertificate | None]:
    """The delay-aware law c = v − K_η η co-designed for d̄ = ``d_max`` on the design's (A, B), its
    inputs scaled by Δv_max and its states by the rigid law's lifted loop (``K_ref`` = the design's
    K), and its RPI ellipsoid for W = F·box(Δv_max) proved by the exact per-mode checks
    (``workbench.certificates.delay_aware``; cached per scenario and d̄: the LMI takes minutes)."""
    return _cached_aware(scenario.replace(seed=0), int(d_max))


@lru_cache(maxsize=16)
def _cached_aware(scenario, d_max: int) -> tuple[DelayAwareLaw, SwitchedCertificate | None]:
    d = design(scenario)
    return certify_delay_aware(np.asarray(d.A), np.asarray(d.B), d_max, nominal_increment_bound(scenario),
                               K_ref=np.asarray(d.K))


def constant_delay_spectral(scenario, d: int, K: np.ndarray | None = None) -> float:
    """ρ of the lifted loop under the constant delay d (mode σ = d held): < 1 iff stable for d_k ≡ d."""
    modes, _ = lifted_problem(scenario, d, K)
    return spectral_radius(modes[d])


PAPER_CLAIM = "d_k in [0, 3] (Ts = 2 s)"
DELAY_AWARE_APPROACH = "delay-aware lifted-state feedback (co-designed, every delay sequence)"


def delay_margin_table(scenario, d_range: Sequence[int] = tuple(range(0, 7)), *,
                       delay_aware: bool = False) -> list[dict[str, Any]]:
    """Largest d̄ with a proved certificate, per approach, for the design's gain (rows of dicts).

    ``delay_aware=True`` adds a last row, the delay-aware law co-designed per d̄
    (``delay_aware_certificate``). It is opt-in: on the spacecraft its LMI takes 82 s of CPU at
    d̄ = 3 and 410 s at d̄ = 4 (proved), and d̄ = 5 was not solved in 19 min."""
    rows = []
    d_range = sorted(int(d) for d in d_range)

    def margin(test) -> tuple[int, str]:
        """The largest d̄ of the prefix of d_range that ``test(d) -> (ok, why_not)`` passes
        (a margin is a prefix: it stops at the first failure), and that failure's note."""
        ok = -1
        for d in d_range:
            passed, why = test(d)
            if not passed:
                return ok, why
            ok = d
        return ok, ""

    def lifted(d):
        c = switched_certificate(scenario, d) if d > 0 else None
        return d == 0 or c.proved, "" if d == 0 else f"d̄ = {d}: {c.status} ({c.reason})"

    def spectral(d):
        rho = constant_delay_spectral(scenario, d)
        return rho < 1.0, f"d = {d}: ρ = {rho:.5f} >= 1"

    def delay_induced(d):
        c = delay_induced_certificate(scenario, d) if d > 0 else None
        return d == 0 or c.proved, "" if d == 0 else f"d̄ = {d}: {c.status}"

    def box(d):
        if d == 0:
            return True, ""
        b = switched_box_bound(*lifted_problem(scenario, d))
        return b.proved, f"d̄ = {d}: {b.reason}"

    def aware(d):
        if d == 0:
            return True, ""
        law, c = delay_aware_certificate(scenario, d)
        if c is None:
            return False, f"d̄ = {d}: co-design {law.status} ({law.reason})"
        return c.proved, f"d̄ = {d}: {c.status} ({c.reason})"

    lifted_ok, lifted_note = margin(lifted)
    spec_ok, spec_note = margin(spectral)
    di_ok, di_note = margin(delay_induced)
    box_ok, box_note = margin(box)
    top = d_range[-1]
    fmt = lambda v: (f">= {v} (every d̄ tested)" if v == top else str(v))
    rows.append({"approach": "lifted switched model (CQLF, every delay sequence)", "certified_delay_margin": lifted_ok,
                 "shown": fmt(lifted_ok), "guarantee": "yes, for |Δv| <= Δv_max, d_k <= d̄, no saturation",
                 "paper_claim": PAPER_CLAIM, "note": lifted_note})
    rows.append({"approach": "polytopic box bound under switching", "certified_delay_margin": box_ok,
                 "shown": fmt(box_ok), "guarantee": "yes where it exists (same premises as the CQLF)",
                 "paper_claim": PAPER_CLAIM, "note": box_note})
    rows.append({"approach": "constant-delay spectral test", "certified_delay_margin": spec_ok, "shown": fmt(spec_ok),
                 "guarantee": "stability for constant delays only (no time-varying delay, no set)",
                 "paper_claim": PAPER_CLAIM, "note": spec_note})
    rows.append({"approach": "delay-induced W = B·box(d̄·du_max)", "certified_delay_margin": di_ok, "shown": fmt(di_ok),
                 "guarantee": "no: rests on |u_k - u_(k-1)| <= du_max, which nothing enforces",
                 "paper_claim": PAPER_CLAIM, "note": di_note or "W scales with d̄, so a set exists for every d̄"})
    if not delay_aware:
        return rows
    aware_ok, aware_note = margin(aware)
    rows.append({"approach": DELAY_AWARE_APPROACH, "certified_delay_margin": aware_ok, "shown": fmt(aware_ok),
                 "guarantee": "yes, for |Δv| <= Δv_max, d_k <= d̄, no saturation (law c = v − K_η η, "
                              "K_η co-designed per d̄)",
                 "paper_claim": PAPER_CLAIM, "note": aware_note or "proved for every d̄ tested"})
    return rows


def switched_certificates_json(scenario=None, d_values: Sequence[int] = (1, 2, 3, 4)) -> list[dict[str, Any]]:
    """One export record (``SwitchedCertificate.to_json``) per d̄: the switched-delay certificates."""

    scenario = scenario or Scenario()
    return [switched_certificate(scenario, int(d)).to_json() for d in d_values]


def export_switched(scenario, out_dir, d_values: Sequence[int] | None = None) -> list:
    """Write ``switched-cqlf-d<d̄>__nominal-increment.json`` per d̄ (default 1 … scenario.delay_max + 1)."""

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    d_values = d_values or tuple(range(1, int(scenario.delay_max) + 2))
    paths = []
    for rec in switched_certificates_json(scenario, d_values):
        path = out / f"{rec['certificate']}__{rec['disturbance']}.json"
        paths.append(jsonio.write(path, rec, indent=1, default=str))
    return paths


def bench_switched_lmi(scenario=None, d_max: int = 3) -> dict[str, Any]:
    """Benchmark row: wall time of the switched certificate for d̄ = 3 (LMI, radius, exact proof).

    Measured on the 2-core workbench machine (shared, so wall times vary with load): the primal
    LMI took 9.0 s wall / 8.1 s CPU in one back-to-back comparison, the dual with faer 6.5 s /
    4.8 s; the Clarabel solve (18 interior-point iterations on five 30 × 30 PSD cones) is ~75 %
    of it, the JSR lower bounds ~0.9 s, the radius bisection ~0.7 s. The 5 s target is met on an
    idle core at best, so ``met`` reports honestly whatever this run measured.
    """

    scenario = scenario or Scenario()
    modes, W = lifted_problem(scenario, d_max)
    t0 = time.perf_counter()
    c = switched_rpi_ellipsoid(modes, W, d_max=d_max)
    dt = time.perf_counter() - t0
    return {"case": f"switched CQLF RPI LMI, d̄ = {d_max} (N = {c.lifted_dimension}, {len(modes)} modes, "
                    f"{SOLVER}; {c.status})", "value": dt, "target": BENCH_TARGET_S, "unit": "s",
            "met": bool(dt <= BENCH_TARGET_S)}


__all__ = ["bench_switched_lmi", "constant_delay_spectral", "DELAY_AWARE_APPROACH", "delay_aware_certificate",
           "delay_induced_certificate",
           "delay_margin_table", "export_switched", "lifted_problem", "nominal_increment_bound",
           "PAPER_CLAIM", "switched_certificate", "switched_certificates_json"]
