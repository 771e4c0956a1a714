"""The LMI multiplier programs in closed form (``method='lyapunov'``) against known answers and the SDP.

Facts checked: for a scalar system the optimum is the interval w/(1 − |a|) at λ = |a|; at a fixed
λ the closed form's objective equals a fresh SDP solve of the same program (never worse beyond
the SDP's tolerance) and its λ search finds a λ no worse than the SDP's; X* solves the Stein
equation and is tight (any smaller multiple violates the LMI); the log-det shares minimise their
convex function; a re-solve of the compiled DPP program equals a fresh compile; on every case
the closed-form ellipsoid is proved by the exact check without repair, and before its stated
margin it is the SDP's optimum (the 12-state spacecraft's: tests/paper/test_paper_certificates.py).
"""

import numpy as np
import pytest
import scipy.optimize

from workbench.certificates import rpi_ellipsoid_lmi
from workbench.certificates.base import centred_generators, error_scale
from workbench.certificates.lmi import _inflation, _logdet_shares, _Program
from workbench.sets import Box, Ellipsoid, Zonotope

from lmi_closed_form_checks import assert_closed_form_is_proved_and_no_larger_than_the_sdp, logdet

RAKOVIC_A = np.array([[1.0, 1.0], [0.0, 1.0]]) + np.array([[1.0], [1.0]]) @ (-np.array([[1.17, 1.03]]))
RAKOVIC_W = Box.symmetric([1.0, 1.0])


def _stable(n: int, rho: float, seed: int) -> np.ndarray:
    A = np.random.default_rng(seed).standard_normal((n, n))
    return rho * A / max(abs(np.linalg.eigvals(A)))


#: The SDP's accuracy: Clarabel's default relative gap and feasibility tolerances.
SDP_EPS = 1e-8
#: Allowed divergence per dimension, in units of SDP_EPS (the largest seen under four OpenBLAS
#: kernels is 0.7, flat-zonotope-4 log-det: a 35-fold margin).
SDP_DIVERGENCE_FACTOR = 25.0


def _divergence(X: np.ndarray, S: np.ndarray) -> float:
    """Σᵢ (μᵢ − 1)²/μᵢ, μ the eigenvalues of X^{-1/2} S X^{-1/2} (symmetrised Stein divergence).

    An elementwise comparison asks too much: at the optimum the log-det objective is flat to first
    order along the constraint's boundary, so an interior-point solution with relative gap ε lies
    O(√ε) from the optimum there (≈1e-4 for ε = 1e-8: elementwise 1.6e-3 on another CPU's kernels)
    and its divergence, second order in that distance, is O(ε). The divergence is invariant to the
    coordinates and 0 only for S = X; a stretch by a factor 1 + δ of one axis gives ≈ δ².
    """
    L = np.linalg.cholesky(0.5 * (X + X.T))
    Li = np.linalg.inv(L)
    mu = np.linalg.eigvalsh(Li @ (0.5 * (S + S.T)) @ Li.T)
    return float(np.sum((mu - 1.0) ** 2 / mu))


# systems with multiplier programs: a full box, a flat zonotope (3 generators in R⁴), an ellipsoid
CASES = {
    "rakovic-box": (RAKOVIC_A, RAKOVIC_W),
    "box-4": (_stable(4, 0.8, 1), Box.symmetric([0.1, 0.5, 1.0, 0.2])),
    "flat-zonotope-4": (_stable(4, 0.9, 2), Zonotope(G=np.random.default_rng(3).standard_normal((4, 3)))),
    "ellipsoid-3": (_stable(3, 0.7, 4), Ellipsoid(Q=np.diag([1.0, 0.25, 4.0]))),
}


@pytest.mark.parametrize("a,wbar", [(0.5, 1.0), (-0.8, 0.3), (0.95, 0.02)])
@pytest.mark.parametrize("objective", ["trace", "logdet"])
def test_scalar_closed_form_is_the_interval_at_lambda_abs_a(a, wbar, objective):
    # X*(λ) = w̄²/((1 − λ)(1 − a²/λ)) is least at λ = |a|, where it is (w̄/(1 − |a|))²
    res = rpi_ellipsoid_lmi(np.array([[a]]), Box.symmetric([wbar]), objective,
                            formulation="multipliers", method="lyapunov")
    assert res.method == "lyapunov" and res.solves == 0 and res.status == "optimal"
    assert res.lam == pytest.approx(abs(a), rel=1e-7)
    assert res.inflation == pytest.approx(_inflation(res.lam), rel=1e-15) and 1.0 < res.inflation < 1 + 1e-5
    assert np.sqrt(res.shape[0, 0] / res.inflation) == pytest.approx(wbar / (1 - abs(a)), rel=1e-9)


@pytest.mark.parametrize("case", sorted(CASES))
@pytest.mark.parametrize("objective", ["trace", "logdet"])
def test_closed_form_equals_a_fresh_sdp_at_the_same_multiplier(case, objective):
    A, W = CASES[case]
    rho2 = max(abs(np.linalg.eigvals(A))) ** 2
    lam = rho2 + 0.4 * (1 - rho2)
    cf = rpi_ellipsoid_lmi(A, W, objective, lam=lam, formulation="multipliers", method="lyapunov")
    sdp = rpi_ellipsoid_lmi(A, W, objective, lam=lam, formulation="multipliers", method="sdp")
    X = cf.shape / cf.inflation  # the exact optimum, before the margin
    if objective == "logdet":
        # log det is invariant to the diagonal scaling: compare in original coordinates
        assert logdet(X) == pytest.approx(logdet(sdp.shape), abs=1e-5)
    else:
        assert cf.objective / cf.inflation == pytest.approx(sdp.objective, rel=1e-5)
        assert cf.objective / cf.inflation <= sdp.objective * (1 + 1e-6)  # exact vs interior point
    # the SDP's ellipsoid is the closed form's, to the SDP's accuracy, in the closed form's metric
    n = X.shape[0]
    tol = SDP_DIVERGENCE_FACTOR * n * SDP_EPS
    assert _divergence(X, sdp.shape) <= tol
    # ... which still tells a genuinely different ellipsoid: X stretched by 0.2 % along one axis
    ev, V = np.linalg.eigh(X)
    stretched = V @ np.diag(ev * np.r_[1.002, np.ones(n - 1)]) @ V.T
    assert _divergence(X, stretched) > tol


@pytest.mark.parametrize("case", sorted(CASES))
def test_closed_form_search_is_no_worse_than_the_sdp_golden_search(case):
    A, W = CASES[case]
    cf = rpi_ellipsoid_lmi(A, W, "logdet", formulation="multipliers", method="lyapunov")
    # the SDP with its own grid + golden-section search on lambda (no closed-form lambda involved)
    sdp = rpi_ellipsoid_lmi(A, W, "logdet", formulation="multipliers", method="sdp", grid=6, refine=12)
    # within the SDP's tolerance (its solutions violate the LMI by ~1e-8, relative) ...
    assert logdet(cf.shape / cf.inflation) <= logdet(sdp.shape) + 1e-5
    assert cf.lam == pytest.approx(sdp.lam, abs=2e-3)
    # ... and exactly: the closed form at the SDP's lambda is no better than at its own
    at_sdp_lam = rpi_ellipsoid_lmi(A, W, "logdet", lam=sdp.lam, formulation="multipliers", method="lyapunov")
    assert cf.objective <= at_sdp_lam.objective + 1e-12


@pytest.mark.parametrize("case", sorted(CASES))
def test_the_stein_solution_is_feasible_and_tight(case):
    """X* − λ⁻¹AX*Aᵀ = Q_μ (the LMI's Schur complement is zero): (1 − ε)X* violates it."""
    A, W = CASES[case]
    res = rpi_ellipsoid_lmi(A, W, "trace", formulation="multipliers", method="lyapunov")
    lam, X = res.lam, res.shape / res.inflation
    c, G, norm = centred_generators(W)
    n, m = G.shape
    # min trace: μᵢ ∝ √(gᵢᵀ Y gᵢ), Y the Stein solution of Y − λ⁻¹AᵀYA = I, in the scaled
    # coordinates the programs use; recover μ from the Schur complement instead: Q_μ = X − λ⁻¹AXAᵀ
    Q = X - A @ X @ A.T / lam
    assert np.linalg.eigvalsh(0.5 * (Q + Q.T)).min() >= -1e-9 * np.abs(Q).max()
    if norm == "inf":
        # Q = G diag(1/μ) Gᵀ with Σμ = 1 − λ: solve for 1/μ by least squares on the entries
        Phi = np.stack([np.outer(G[:, i], G[:, i]).ravel() for i in range(m)], axis=1)
        inv_mu = np.linalg.lstsq(Phi, Q.ravel(), rcond=None)[0]
        assert np.allclose(Phi @ inv_mu, Q.ravel(), atol=1e-9 * np.abs(Q).max())
        assert np.all(inv_mu > 0) and np.sum(1 / inv_mu) == pytest.approx(1 - lam, rel=1e-8)
        D = np.diag(1 / inv_mu)
    else:
        D = (1 - lam) * np.eye(m)

    def lmi_min(Xt):  # the X-form block [[λX, 0, XAᵀ], [0, D, Gᵀ], [AX, G, X]]
        M = np.block([[lam * Xt, np.zeros((n, m)), Xt @ A.T], [np.zeros((m, n)), D, G.T], [A @ Xt, G, Xt]])
        return np.linalg.eigvalsh(0.5 * (M + M.T)).min() / np.abs(M).max()

    assert lmi_min(res.shape) > -1e-12  # the returned (inflated) shape is feasible
    assert lmi_min((1 - 1e-4) * X) < 0  # and X* is on the boundary
    assert res.lmi_min_eigenvalue > -1e-12


def test_logdet_shares_minimise_their_convex_function():
    rng = np.random.default_rng(7)
    n, m = 3, 5
    Xi = np.stack([(lambda B: B @ B.T)(rng.standard_normal((n, 2))) + 1e-3 * np.eye(n) for _ in range(m)])
    s, ok = _logdet_shares(Xi, None)
    assert ok and s.sum() == pytest.approx(1.0) and np.all(s > 0)
    phi = lambda x: np.linalg.slogdet(np.einsum("i,iab->ab", 1 / x, Xi))[1]  # noqa: E731
    ref = scipy.optimize.minimize(phi, np.full(m, 1 / m), method="SLSQP", bounds=[(1e-9, 1)] * m,
                                  constraints=[{"type": "eq", "fun": lambda x: x.sum() - 1}],
                                  options={"ftol": 1e-14, "maxiter": 500})
    assert phi(s) <= ref.fun + 1e-10
    # KKT: aᵢ/sᵢ² is the same for every share (aᵢ = tr(S⁻¹Xᵢ))
    S = np.einsum("i,iab->ab", 1 / s, Xi)
    a = np.array([np.trace(np.linalg.solve(S, X)) for X in Xi])
    assert np.allclose(a / s**2, (a / s**2).mean(), rtol=1e-7)


@pytest.mark.parametrize("objective", ["trace", "logdet"])
def test_dpp_resolve_matches_a_fresh_compile(objective):
    A, W = CASES["box-4"]
    c, G, norm = centred_generators(W)
    sig = error_scale(A, np.abs(G).sum(axis=1))
    As, Gs = np.diag(1 / sig) @ A @ np.diag(sig), np.diag(1 / sig) @ G
    rho2 = max(abs(np.linalg.eigvals(A))) ** 2
    l1, l2 = rho2 + 0.3 * (1 - rho2), rho2 + 0.6 * (1 - rho2)
    prog = _Program(As, Gs, norm, objective, None)
    prog.solve(l1, "CLARABEL")
    st, resolved = prog.solve(l2, "CLARABEL")
    V = np.array(prog.var.value)
    st2, fresh = _Program(As, Gs, norm, objective, None).solve(l2, "CLARABEL")
    assert st == st2 == "optimal"
    assert resolved == pytest.approx(fresh, rel=1e-7, abs=1e-8)
    assert np.allclose(V, np.array(prog.var.value), rtol=1e-5)  # same program, same solution


def test_method_choice_and_its_errors():
    A, W = RAKOVIC_A, RAKOVIC_W  # 2 generators: the vertex formulation by default
    assert rpi_ellipsoid_lmi(A, W, "logdet", method="auto").method == "sdp"
    assert rpi_ellipsoid_lmi(A, W, "logdet", formulation="multipliers", method="auto").method == "lyapunov"
    sdp = rpi_ellipsoid_lmi(A, W, "logdet", formulation="multipliers", method="sdp")
    cf = rpi_ellipsoid_lmi(A, W, "logdet", formulation="multipliers", method="lyapunov")
    # the SDP solves once, at the closed form's optimal multiplier
    assert sdp.method == "sdp" and sdp.solves == 1 and sdp.lam == cf.lam
    with pytest.raises(ValueError, match="multiplier formulation"):
        rpi_ellipsoid_lmi(A, W, "logdet", formulation="vertices", method="lyapunov")
    with pytest.raises(ValueError, match="method='sdp'"):
        rpi_ellipsoid_lmi(A, W, "logdet", formulation="multipliers", method="lyapunov", solver="SCS")
    with pytest.raises(ValueError, match="method"):
        rpi_ellipsoid_lmi(A, W, "logdet", method="newton")
    # an uncontrollable (A, W): the least shape is singular, no finite log det to minimise
    flat = Zonotope(G=np.array([[1.0], [0.0]]))
    with pytest.raises(RuntimeError, match="controllable"):
        rpi_ellipsoid_lmi(np.diag([0.5, 0.6]), flat, "logdet", formulation="multipliers", method="lyapunov")


@pytest.mark.parametrize("case", sorted(CASES))
def test_closed_form_is_proved_as_constructed_and_no_larger_than_the_sdp(case):
    """Every closed-form ellipsoid is proved by the exact check without repair; before its stated
    margin it is the SDP's optimum at the same λ (the 12-state version: test_paper_certificates)."""
    A, W = CASES[case]
    assert_closed_form_is_proved_and_no_larger_than_the_sdp(A, W, case, formulation="multipliers")
