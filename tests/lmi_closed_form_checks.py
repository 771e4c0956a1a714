"""The closed-form (Lyapunov) LMI ellipsoid against the SDP of the same program, shared by the
generic and the 12-state tests (not a test module)."""

from __future__ import annotations

import numpy as np
import pytest

from workbench.certificates import certify, check_rpi
from workbench.certificates.lmi import _inflation


def logdet(X: np.ndarray) -> float:
    """log det X (X ≻ 0), by slogdet."""
    return float(np.linalg.slogdet(X)[1])


def assert_closed_form_is_proved_and_no_larger_than_the_sdp(A: np.ndarray, W, model: str,
                                                            **options) -> None:
    """For both objectives (log det, trace): the closed form is proved as constructed (no repair,
    growth ≤ 1 − 1e-9, ``check_rpi`` agrees), the SDP at the same λ* is verified, and the closed
    form before its stated margin 1 + δ = ``_inflation(λ*)`` is no larger than the SDP's optimum
    (up to the SDP's tolerance). ``options`` go to both ``certify`` calls."""
    n = A.shape[0]
    for objective in ("logdet", "trace"):
        cf = certify(f"lmi-{objective}", A, W, disturbance=model, verify=False, method="lyapunov",
                     **options)
        sdp = certify(f"lmi-{objective}", A, W, disturbance=model, verify=False, method="sdp",
                      **options)
        assert cf.params["method"] == "lyapunov" and sdp.params["method"] == "sdp"
        assert cf.params["lambda"] == sdp.params["lambda"]  # the SDP solves at the closed form's λ*
        # proved as constructed: no repair, with the stated S-procedure margin
        assert cf.verified and "repair_inflation" not in cf.params, (model, objective)
        assert cf.proof.growth <= 1 - 1e-9
        assert check_rpi(cf.set, A, W).proved
        assert sdp.verified
        # the optimum before its margin is the SDP's optimum, up to the SDP's tolerance; the margin
        # costs exactly the factor 1 + δ of ``_inflation`` (n·log(1 + δ) in log det)
        grow = cf.params["inflation"]
        assert grow == pytest.approx(_inflation(cf.params["lambda"]), rel=1e-15) and grow < 1 + 1e-6
        if objective == "logdet":
            assert logdet(cf.set.Q) - n * np.log(grow) <= logdet(sdp.set.Q) + 1e-5, model
        else:  # the objective is the trace in the programs' scaled coordinates
            assert cf.params["objective_value"] / grow <= sdp.params["objective_value"] * (1 + 1e-5), model
