"""The paper's certificates on the spacecraft (``paper.certificates``, ``paper.disturbances``):
every proved set of every disturbance model passes an independent exact check, the paper's
heuristics are refuted with their committed one-step growths, and failed solves in the
paper's closed loop and in ``reproduce`` are uncertified (moved from test_exact_certificates
and test_lmi_closed_form, whose tests run on generic systems). The independent checks are
copies of test_exact_certificates' (written there independently of ``certificates.exact``)."""

import numpy as np
import pytest
import scipy.optimize

from workbench.certificates import CERTIFICATE_NAMES, certify, check_rpi
from workbench.certificates.lmi import _inflation
from workbench.certificates.exact import polytope_vertices
from workbench.paper.certificates import compute_certificate
from workbench.paper.disturbances import DISTURBANCE_MODELS, disturbance_set
from workbench.sets import Box, Ellipsoid


# --------------------------------------------------------------------------- independent checks
def dual_gauge2(M: np.ndarray, b: np.ndarray) -> float:
    """max_{‖z‖≤1} ‖Mz + b‖² by the Lagrangian dual, minimised numerically (an upper bound)."""
    H, g = M.T @ M, M.T @ b
    hmax = float(np.linalg.norm(H, 2))
    n = len(b)

    def phi(t):
        lam = hmax * (1 + np.exp(t)) + 1e-300
        try:  # λI − H must be positive definite for the dual bound to hold
            C = np.linalg.cholesky(lam * np.eye(n) - H)
        except np.linalg.LinAlgError:
            return np.inf
        y = np.linalg.solve(C, g)
        return lam + b @ b + y @ y

    res = scipy.optimize.minimize_scalar(phi, bounds=(-25.0, 5.0), method="bounded",
                                         options={"xatol": 1e-12})
    return float(min(res.fun, phi(-25.0)))


def dual_gauge2_grid(M: np.ndarray, B: np.ndarray, points: int = 80) -> np.ndarray:
    """The same dual bound for every column b of B at once, minimised over a grid of λ only
    (each value is an upper bound on its own, the grid minimum too): one Cholesky factor of
    λI − H per grid point serves every column."""
    H = M.T @ M
    hmax = float(np.linalg.norm(H, 2))
    n = H.shape[0]
    G = M.T @ B
    best = np.full(B.shape[1], np.inf)
    for t in np.linspace(-25.0, 5.0, points):
        lam = hmax * (1 + np.exp(t)) + 1e-300
        try:
            C = np.linalg.cholesky(lam * np.eye(n) - H)
        except np.linalg.LinAlgError:
            continue
        Y = np.linalg.solve(C, G)
        best = np.minimum(best, lam + np.einsum("ij,ij->j", B, B) + np.einsum("ij,ij->j", Y, Y))
    return best


def independent_ellipsoid_growth(E: Ellipsoid, A: np.ndarray, V: np.ndarray) -> float:
    """An upper bound of max_{w ∈ V} max_{η∈E} gauge_E(Aη + w): the grid bound for every
    vertex, refined by the scalar minimiser (``dual_gauge2``) where the grid leaves it above 1,
    largest first, until one stays above 1 (every value is an upper bound, so the maximum is
    one too: ≤ 1 proves invariance, and > 1 follows whenever the set is not invariant)."""
    L = np.linalg.cholesky(E.Q)
    M = np.linalg.solve(L, A @ L)
    B = np.linalg.solve(L, (V + A @ E.center - E.center).T)
    bound = dual_gauge2_grid(M, B)
    for j in np.argsort(-bound):
        if bound[j] <= 1.0:
            break
        bound[j] = min(bound[j], dual_gauge2(M, B[:, j]))
        if bound[j] > 1.0:
            break
    return float(np.sqrt(bound.max()))


def brute_alpha(A: np.ndarray, s: int, r: np.ndarray, absorb: np.ndarray | None = None) -> float:
    """max over the vertices v of the box W = {|w| ≤ r} of ‖Aˢv ./ absorb‖∞ (absorb = r: α°(s))."""
    V = polytope_vertices(Box.symmetric(r))
    return float(np.max(np.abs(V @ np.linalg.matrix_power(A, s).T) / (r if absorb is None else absorb)))


def _fail_every_seventh_solve(monkeypatch):
    """Make the tube's QP report a failure on steps k ≡ 3 (mod 7): the fallback law runs there."""
    import dataclasses

    from workbench.control import mpc

    orig = mpc._PlanFollower._solve

    def failing(self, x_from):
        if self.k % 7 == 3:
            res = dataclasses.replace(self.qp.solve(x_from), status="solver_error")
            self.plan_age += 1
            return res, ("shifted-plan" if self.plan is not None and self.plan_age < self.plan.u_pred.shape[0]
                         else "ancillary-clipped")
        return orig(self, x_from)

    monkeypatch.setattr(mpc._PlanFollower, "_solve", failing)


# --------------------------------------------------------------------------- the spacecraft, every model
def test_refuted_witness_is_a_real_counterexample_on_the_spacecraft(scenario, paper_design):
    W = disturbance_set("paper-box", scenario, paper_design).set
    cert = compute_certificate("lyapunov-paper", scenario, W, paper_design, verify=False)
    assert cert.verdict == "refuted"
    e, w = cert.proof.witness["e"], cert.proof.witness["w"]
    E = cert.set
    assert E.gauge(e[None, :])[0] <= 1 + 1e-9 and W.contains(w[None, :], tol=1e-9)[0]
    assert E.gauge((paper_design.A_cl @ e + w)[None, :])[0] == pytest.approx(cert.growth, rel=1e-6)
    assert cert.growth == pytest.approx(91.15, rel=1e-3)  # the one-step growth, not a 15-step figure


@pytest.fixture(scope="module")
def all_certs(scenario, paper_design, once):
    def compute():
        out = {}
        for dm in DISTURBANCE_MODELS:
            W = disturbance_set(dm, scenario, paper_design).set
            for name in CERTIFICATE_NAMES:
                out[dm, name] = (W, compute_certificate(name, scenario, dm, paper_design, verify=False))
        return out

    return once("all_certs", compute)


@pytest.mark.slow
def test_every_proved_certificate_passes_an_independent_exact_check(all_certs, paper_design):
    A = paper_design.A_cl
    checked = 0
    for (dm, name), (W, cert) in all_certs.items():
        if cert.verdict != "proved":
            continue
        V = polytope_vertices(W)
        if isinstance(cert.set, Ellipsoid) and V is not None:
            assert independent_ellipsoid_growth(cert.set, A, V) <= 1.0, (dm, name)
            # the bound can fail: 2 % smaller, the set is no longer invariant, and it says so
            small = Ellipsoid(Q=0.98 ** 2 * cert.set.Q, c=cert.set.center)
            assert independent_ellipsoid_growth(small, A, V) > 1.0, (dm, name)
            checked += 1
        elif name == "mrpi-eps" and isinstance(W, Box):
            s, alpha, lift = cert.params["s"], cert.params["alpha"], cert.params["lift"]
            if lift is None:
                assert brute_alpha(A, s, W.radius) < alpha < 1, (dm, name)
            else:  # W ⊕ δB with the absorbing box δB inside it
                lift = np.asarray(lift)
                assert brute_alpha(A, s, W.radius + lift, lift) < alpha < 1, (dm, name)
            checked += 1
    assert checked >= 6


@pytest.mark.slow
def test_each_lmi_certificate_is_proved_with_margin_or_not_verified(all_certs):
    for (dm, name), (W, cert) in all_certs.items():
        if name.startswith("lmi-"):
            assert cert.verdict in ("proved", "undecided"), (dm, name)
            if cert.verified:
                assert cert.proof.growth <= 1 - 1e-9
    # the delay-induced log-det ellipsoid is proved as constructed: the closed form's exact optimum
    # with its S-procedure margin needs no repair (the SDP's, growth 1 + 3.9e-6 as solved, did)
    W, cert = all_certs["delay-induced", "lmi-logdet"]
    assert cert.verified and cert.params["method"] == "lyapunov" and "repair_inflation" not in cert.params
    assert cert.proof.growth <= 1 - 1e-9
    # the SDP's repair path still works: its ellipsoid is repaired by a small inflation
    sdp = certify("lmi-logdet", cert.A_cl, W, verify=False, method="sdp")
    assert sdp.verified and sdp.params["repair_growth_before"] > 1.0 + 1e-6
    assert 1.0 < sdp.params["repair_inflation"] < 1.001


@pytest.mark.slow
def test_the_paper_heuristics_are_refuted_with_their_one_step_growth(all_certs):
    growth = {name: all_certs["paper-box", name][1].growth
              for name in ("lyapunov-paper", "lyapunov-covariance", "tube-radius")}
    assert {n: all_certs["paper-box", n][1].verdict for n in growth} == dict.fromkeys(growth, "refuted")
    assert growth["lyapunov-paper"] == pytest.approx(91.15, rel=1e-3)
    assert growth["lyapunov-covariance"] == pytest.approx(2.16, rel=1e-2)
    assert growth["tube-radius"] == pytest.approx(2.96, rel=1e-2)


@pytest.mark.slow
def test_unproved_sets_are_never_verified(all_certs):
    for (dm, name), (W, cert) in all_certs.items():
        assert cert.verified == (cert.verdict == "proved")
        if cert.heuristic:
            assert not cert.verified


@pytest.mark.slow
def test_failed_solves_are_uncertified_never_contained(monkeypatch, scenario):
    from workbench.paper.simulate import simulate
    from workbench.paper.tube_policy import tube_for

    _fail_every_seventh_solve(monkeypatch)
    sc = scenario.replace(sim_steps=40)
    res = simulate(sc, controller="tube", tube=tube_for(sc, "lmi-logdet", "delay-induced"))
    f = res.frame.iloc[:-1]
    failed = f["fallback"] != "none"
    assert failed.sum() == len(range(3, len(f), 7))
    assert (f.loc[failed, "certified"] == 0).all() and f.loc[failed, "contained"].isna().all()
    assert (f.loc[failed, "qp_solved"] == 0).all() and (f.loc[~failed, "qp_solved"] == 1).all()
    # a solved step is certified only when every other premise held too (w_k in this rank-6 W
    # fails on the nonlinear plant: the old rule 'solved QP and proved set' called them certified)
    rest = f.loc[~failed, ["E_proved", "tube_law_ok", "w_in_W", "contained"]]
    assert (f.loc[~failed, "certified"] == (rest == 1).all(axis=1).astype(float)).all()
    m = res.metrics
    assert m["uncertified_steps"] == (f["certified"] != 1).sum() and m["certified_steps"] == (f["certified"] == 1).sum()
    assert m["qp_violations"] == failed.sum() and m["w_violations"] == (f["w_in_W"] != 1).sum()
    assert m["contained_fraction"] == pytest.approx(f.loc[~failed, "contained"].mean())


@pytest.mark.slow
def test_reproduce_exits_non_zero_and_says_why_when_solves_fail(monkeypatch, tmp_path, scenario):
    import io

    from workbench.paper.reproduce import reproduce

    _fail_every_seventh_solve(monkeypatch)
    out = io.StringIO()
    # 8 steps: step 3 of every closed loop fails (k % 7 == 3), the rest are solved
    code = reproduce(scenario.replace(sim_steps=8), out_dir=tmp_path, fmt="json", ablate=False,
                     stream=out, progress=False)
    text = out.getvalue()  # one JSON document holding every table
    assert code != 0
    assert "closed loop with failed solves" in text
    assert "steps uncertified" in text  # the containment claim counts certified steps only


# --------------------------------------------------------------------------- the closed-form LMI, 12 states
def _logdet(X: np.ndarray) -> float:
    return float(np.linalg.slogdet(X)[1])


@pytest.mark.slow
@pytest.mark.parametrize("model", DISTURBANCE_MODELS)
def test_twelve_state_closed_form_is_proved_and_no_larger_than_the_sdp(scenario, paper_design, model):
    A = paper_design.A_cl
    n = A.shape[0]
    W = disturbance_set(model, scenario, paper_design).set
    for objective in ("logdet", "trace"):
        cf = certify(f"lmi-{objective}", A, W, disturbance=model, verify=False, method="lyapunov")
        sdp = certify(f"lmi-{objective}", A, W, disturbance=model, verify=False, method="sdp")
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
            assert _logdet(cf.set.Q) - n * np.log(grow) <= _logdet(sdp.set.Q) + 1e-5, model
        else:  # the objective is the trace in the programs' scaled coordinates
            assert cf.params["objective_value"] / grow <= sdp.params["objective_value"] * (1 + 1e-5), model
