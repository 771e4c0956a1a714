"""Section ``certificates``: every certificate of ``workbench.certificates`` built, proved and
verified without the cache; build, verification, exact check and repair timed apart."""

from __future__ import annotations

import math
import time

import numpy as np
import pandas as pd

from ..certificates import CERTIFICATE_NAMES, certify
from ..paper.design import design
from ..paper.disturbances import disturbance_set
from .common import BenchConfig, _quiet


def bench_certificates(scenario, cfg: BenchConfig | None = None) -> pd.DataFrame:
    """Wall-clock time of every certificate of ``workbench.certificates`` (no cache).

    ``certify`` builds the set and verifies it independently; ``median_ms`` is the build (the
    certificate's own ``compute_time``, e.g. the LMI SDPs with their multiplier search) and
    ``verify_ms`` the independent verification that follows. ``lmi-logdet`` is measured twice:
    as certified by default (the SDP) and by its closed form (``method='lyapunov'``, the same
    program solved without an SDP; path "W = <model>, closed form"). ``cpu_ms`` is the CPU
    time of the whole ``certify`` call (build, exact check, repair and verification).
    """
    A_cl = np.array(design(scenario).A_cl)
    models = [scenario.disturbance_model]
    if not (cfg and cfg.quick):
        models.append("delay-induced")
    rows = []
    runs = [(name, {}) for name in CERTIFICATE_NAMES] + [("lmi-logdet", {"method": "lyapunov"})]
    for model in models:
        W = disturbance_set(model, scenario).set
        for name, options in runs:
            params: dict = {}
            build = float("nan")
            c = time.process_time()
            t = time.perf_counter()
            try:
                with _quiet():
                    cert = certify(name, A_cl, W, disturbance=model, **options)
                total = time.perf_counter() - t
                cpu = time.process_time() - c
                build = float(cert.compute_time) or total
                params = dict(cert.params or {})
                note = f"status {cert.status}"
                note += f"; verdict: {cert.verdict}"
                if params.get("method") == "lyapunov":
                    note += (f"; closed form, no SDP: {params.get('lambda_evaluations')} multipliers "
                             f"evaluated, λ = {params.get('lambda', float('nan')):.4f}")
                elif "solves" in params:
                    note += (f"; {params['solves']} SDP solves ({params.get('line_search', '')}), "
                             f"λ = {params.get('lambda', float('nan')):.4f}")
            except Exception as exc:  # noqa: BLE001 - a failing certificate is a row
                total = time.perf_counter() - t
                cpu = time.process_time() - c
                note = f"error: {type(exc).__name__}: {exc}"[:160]
            path = f"W = {model}" + (", closed form" if options else "")
            rows.append({"section": "certificates", "case": name, "path": path, "n": 1,
                         "median_ms": (build if math.isfinite(build) else total) * 1e3,
                         "verify_ms": (total - build) * 1e3 if math.isfinite(build) else float("nan"),
                         "cpu_ms": cpu * 1e3,
                         "exact_ms": float(params.get("exact_check_s", float("nan"))) * 1e3,
                         "repair_ms": float(params.get("repair_s", float("nan"))) * 1e3,
                         "note": note, "solves": float(params.get("solves", float("nan"))),
                         "sdp_solver_ms": float(params.get("sdp_solver_s", float("nan"))) * 1e3,
                         "sdp_iterations": float(params.get("sdp_iterations", float("nan")))})
    return pd.DataFrame(rows)



__all__ = ["bench_certificates"]
