"""The core's model helpers against mathematics: linearize (central differences with an error
estimate), c2d (exact zero-order hold) and as_discrete (arrays or a discrete StateSpace)."""

import numpy as np
import pytest
import scipy.integrate
import scipy.linalg

from workbench.synthesis import Linearization, as_discrete, c2d, linearize


# --------------------------------------------------------------------------- linearize

@pytest.mark.parametrize("n, m, seed", [(4, 1, 0), (6, 2, 1), (1, 1, 2), (3, 5, 3), (12, 6, 4)])
@pytest.mark.parametrize("batched", [False, True])
def test_jacobians_of_an_affine_map_are_exact_to_round_off(n, m, seed, batched):
    rng = np.random.default_rng(seed)
    A, B, c = rng.normal(size=(n, n)), rng.normal(size=(n, m)), rng.normal(size=n)
    x0, u0 = 10.0 * rng.normal(size=n), rng.normal(size=m)
    if batched:
        f = lambda X, U: X @ A.T + U @ B.T + c  # noqa: E731
    else:
        f = lambda x, u: A @ x + B @ u + c  # noqa: E731
    lin = linearize(f, x0, u0, batched=batched)
    assert isinstance(lin, Linearization)
    assert lin.A.shape == (n, n) and lin.B.shape == (n, m)
    # no truncation for an affine map: what is left is the round-off of the quotient, ~ ε|f|/h
    scale = np.finfo(float).eps * (np.abs(f(x0[None], u0[None]) if batched else f(x0, u0)).max() + 1) / 1e-6
    assert np.abs(lin.A - A).max() < 50 * scale
    assert np.abs(lin.B - B).max() < 50 * scale
    assert np.allclose(lin.f0, A @ x0 + B @ u0 + c, rtol=1e-14, atol=1e-12)
    # the error estimate bounds the actual error
    assert np.all(np.abs(lin.A - A) <= lin.error_A) and np.all(np.abs(lin.B - B) <= lin.error_B)
    # the stated step rule
    z = np.concatenate([x0, u0])
    assert np.array_equal(lin.h, 1e-6 * np.maximum(1.0, np.abs(z)))


def _nonlinear(x, u):
    """f(x, u) = [sin x0 + u0 x1, x0² + cos(x1 u1), x1 exp(x2) − u0 u1, tanh(x0 x3)]."""
    return np.array([np.sin(x[0]) + u[0] * x[1], x[0] ** 2 + np.cos(x[1] * u[1]),
                     x[1] * np.exp(x[2]) - u[0] * u[1], np.tanh(x[0] * x[3])])


def _nonlinear_jacobian(x, u):
    s = 1.0 - np.tanh(x[0] * x[3]) ** 2
    A = np.array([[np.cos(x[0]), u[0], 0.0, 0.0],
                  [2 * x[0], -u[1] * np.sin(x[1] * u[1]), 0.0, 0.0],
                  [0.0, np.exp(x[2]), x[1] * np.exp(x[2]), 0.0],
                  [x[3] * s, 0.0, 0.0, x[0] * s]])
    B = np.array([[x[1], 0.0],
                  [0.0, -x[1] * np.sin(x[1] * u[1])],
                  [-u[1], -u[0]],
                  [0.0, 0.0]])
    return A, B


@pytest.mark.parametrize("rel_step", [1e-3, 1e-4, 1e-5, 1e-6, 1e-7])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_nonlinear_map_against_its_analytic_jacobian_within_the_error_estimate(rel_step, seed):
    rng = np.random.default_rng(seed)
    x0, u0 = rng.uniform(-2, 2, size=4), rng.uniform(-2, 2, size=2)
    A_true, B_true = _nonlinear_jacobian(x0, u0)
    lin = linearize(_nonlinear, x0, u0, rel_step=rel_step)
    err_A, err_B = np.abs(lin.A - A_true), np.abs(lin.B - B_true)
    # the estimate bounds the actual error, elementwise
    assert np.all(err_A <= lin.error_A) and np.all(err_B <= lin.error_B)
    # ... and is informative: truncation ~ |f'''| h² (|f'''| < 100 here, h ≤ 2·rel_step·2)
    # plus round-off ~ ε|f|/h
    worst = max(lin.error_A.max(), lin.error_B.max())
    assert worst < 100 * (4 * rel_step) ** 2 + 1e3 * np.finfo(float).eps / rel_step
    assert np.array_equal(lin.f0, _nonlinear(x0, u0))


def _pendulum_rk4(x, u, Ts=0.05, g_l=9.81, c=0.3):
    """One RK4 step of θ̈ = −(g/l) sin θ − c θ̇ + u for x = (θ, θ̇) (also batched)."""
    def rhs(x):
        return np.stack([x[..., 1], -g_l * np.sin(x[..., 0]) - c * x[..., 1] + u[..., 0]], axis=-1)
    k1 = rhs(x)
    k2 = rhs(x + Ts / 2 * k1)
    k3 = rhs(x + Ts / 2 * k2)
    k4 = rhs(x + Ts * k3)
    return x + Ts / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def _pendulum_rk4_jacobian(x, u, Ts=0.05, g_l=9.81, c=0.3):
    """The exact Jacobian of the RK4 step by the chain rule through its stages."""
    def rhs(x):
        return np.array([x[1], -g_l * np.sin(x[0]) - c * x[1] + u[0]])

    def d_rhs(x):  # ∂rhs/∂(x, u)
        return np.array([[0.0, 1.0, 0.0], [-g_l * np.cos(x[0]), -c, 1.0]])

    dz = np.hstack([np.eye(2), np.zeros((2, 1))])  # ∂x/∂(x, u)
    du = np.array([[0.0, 0.0, 1.0]])  # ∂u/∂(x, u)

    def stage(y, dy):  # ∂rhs(y, u)/∂(x, u) for a stage point y with ∂y/∂(x, u) = dy
        return d_rhs(y) @ np.vstack([dy, du])

    k1 = rhs(x); J1 = stage(x, dz)
    y2 = x + Ts / 2 * k1; k2 = rhs(y2); J2 = stage(y2, dz + Ts / 2 * J1)
    y3 = x + Ts / 2 * k2; k3 = rhs(y3); J3 = stage(y3, dz + Ts / 2 * J2)
    y4 = x + Ts * k3; J4 = stage(y4, dz + Ts * J3)
    J = dz + Ts / 6 * (J1 + 2 * J2 + 2 * J3 + J4)
    return J[:, :2], J[:, 2:]


@pytest.mark.parametrize("batched", [False, True])
def test_pendulum_rk4_step_against_its_chain_rule_jacobian(batched):
    x0, u0 = np.array([2.5, -0.8]), np.array([1.2])
    A_true, B_true = _pendulum_rk4_jacobian(x0, u0)
    lin = linearize(_pendulum_rk4, x0, u0, rel_step=1e-5, batched=batched)
    assert np.all(np.abs(lin.A - A_true) <= lin.error_A)
    assert np.all(np.abs(lin.B - B_true) <= lin.error_B)
    assert np.abs(lin.A - A_true).max() < 1e-9 and np.abs(lin.B - B_true).max() < 1e-9
    assert np.allclose(lin.f0, _pendulum_rk4(x0, u0))
    # the affine model predicts small steps to second order
    dx, du = np.array([1e-3, -2e-3]), np.array([1e-3])
    e1 = np.abs(_pendulum_rk4(x0 + dx, u0 + du) - lin.predict(x0 + dx, u0 + du)).max()
    e2 = np.abs(_pendulum_rk4(x0 + dx / 2, u0 + du / 2) - lin.predict(x0 + dx / 2, u0 + du / 2)).max()
    assert e2 < e1 / 3.0


def test_batched_and_pointwise_agree_and_batched_is_one_call_per_stencil():
    calls = []

    def f(X, U):
        calls.append(X.shape[0])
        return _pendulum_rk4(X, U)

    x0, u0 = np.array([0.3, 0.1]), np.array([0.0])
    a = linearize(f, x0, u0, batched=True)
    b = linearize(_pendulum_rk4, x0, u0)
    # the Jacobian's 2(n+m)+1 points in one call, the error estimate's 2(n+m) in another
    assert calls == [2 * 3 + 1, 2 * 3]
    assert np.allclose(a.A, b.A, rtol=0, atol=1e-12) and np.allclose(a.B, b.B, rtol=0, atol=1e-12)


def test_without_the_error_estimate_the_jacobians_are_the_same_bits_from_half_the_points():
    calls = []

    def f(X, U):
        calls.append(X.shape[0])
        return _pendulum_rk4(X, U)

    x0, u0 = np.array([0.3, 0.1]), np.array([0.0])
    full = linearize(f, x0, u0, batched=True)
    calls.clear()
    fast = linearize(f, x0, u0, batched=True, estimate_error=False)
    assert calls == [2 * 3 + 1]
    assert np.array_equal(fast.A, full.A) and np.array_equal(fast.B, full.B)
    assert np.array_equal(fast.f0, full.f0)
    assert np.isnan(fast.error_A).all() and np.isnan(fast.error_B).all()


def test_truncation_error_is_second_order_in_the_step():
    f = lambda x, u: np.array([np.exp(x[0]) * u[0], np.sin(x[1]) + x[0]])  # noqa: E731
    x0, u0 = np.array([0.2, 1.1]), np.array([1.5])
    exact = np.exp(0.2) * 1.5
    errs = [abs(linearize(f, x0, u0, rel_step=h).A[0, 0] - exact) for h in (1e-2, 5e-3)]
    assert 3.5 < errs[0] / errs[1] < 4.5  # halving h quarters the error


def test_linearization_is_read_only():
    lin = linearize(lambda x, u: x + u, np.zeros(2), np.zeros(2))
    with pytest.raises(ValueError):
        lin.A[0, 0] = 1.0
    assert lin.error == (lin.error_A, lin.error_B)


@pytest.mark.parametrize("call, exc, match", [
    (lambda: linearize("not a function", [0.0], [0.0]), TypeError, "f must be callable"),
    (lambda: linearize(lambda x, u: x, [0.0], [0.0], rel_step=0.0), ValueError, "rel_step must be"),
    (lambda: linearize(lambda x, u: x, [0.0], [0.0], rel_step=-1e-6), ValueError, "rel_step must be"),
    (lambda: linearize(lambda x, u: x, [0.0], [0.0], rel_step=float("nan")), ValueError, "rel_step"),
    (lambda: linearize(lambda x, u: x, [[0.0, 1.0]], [0.0]), ValueError, "x0 must be 1-D"),
    (lambda: linearize(lambda x, u: x, [np.inf], [0.0]), ValueError, "x0 must be finite"),
    (lambda: linearize(lambda x, u: x, [0.0], ["a"]), TypeError, "u0 must be"),
    (lambda: linearize(lambda x, u: np.zeros(3), np.zeros(2), [0.0]), ValueError,
     r"must return x_next of shape \(2,\) like x0, got shape \(3,\) at x0\[0\] \+ h"),
    (lambda: linearize(lambda x, u: None, np.zeros(2), [0.0]), ValueError, r"got shape \(\)"),
    (lambda: linearize(lambda x, u: "abc", np.zeros(2), [0.0]), TypeError, "returned str"),
    (lambda: linearize(lambda X, U: X, np.zeros(2), [0.0]), None, None),  # fine pointwise too
    (lambda: linearize(lambda x, u: x[None, :], np.zeros(2), [0.0]), ValueError, "pass batched=True"),
    (lambda: linearize(lambda X, U: X[0], np.zeros(2), [0.0], batched=True), ValueError,
     r"with batched=True f must return shape \(7, 2\) for 7 points, got \(2,\)"),
    (lambda: linearize(lambda x, u: np.array([np.log(x[0]), u[0]]), np.array([1e-7, 1.0]), [0.0]),
     ValueError, r"non-finite value at x0\[0\] − h"),
    (lambda: linearize(lambda x, u: np.array([x[0], 1 / (u[0] - 1e-6)]), np.zeros(2), [0.0]),
     ValueError, r"non-finite value at u0\[0\] \+ h"),
    (lambda: linearize(lambda X, U: np.where(U > 1.5e-6, np.nan, X[:, :1]) * np.ones((1, 2)),
                       np.zeros(2), [0.0], batched=True), ValueError, r"non-finite value at u0\[0\] \+ 2h"),
])
def test_linearize_bad_inputs_name_the_argument(call, exc, match):
    if exc is None:
        call()
        return
    with pytest.raises(exc, match=match):
        call()


# --------------------------------------------------------------------------- c2d

@pytest.mark.parametrize("Ts", [0.01, 0.1, 1.0, 2.0])
def test_c2d_of_the_double_integrator(Ts):
    A, B = c2d([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]], Ts)
    assert np.allclose(A, [[1.0, Ts], [0.0, 1.0]], rtol=0, atol=1e-14)
    assert np.allclose(B, [[Ts ** 2 / 2], [Ts]], rtol=0, atol=1e-14)


def _random_stable(n, m, seed):
    rng = np.random.default_rng(seed)
    M = rng.normal(size=(n, n))
    A_c = M - (np.abs(np.linalg.eigvals(M).real).max() + 0.5) * np.eye(n)  # shift: Re λ ≤ −0.5
    return A_c, rng.normal(size=(n, m))


@pytest.mark.parametrize("n, m, seed", [(4, 1, 0), (6, 2, 1), (3, 3, 2)])
def test_c2d_against_the_truncated_series(n, m, seed):
    A_c, B_c = _random_stable(n, m, seed)
    Ts = 0.05
    A, B = c2d(A_c, B_c, Ts)
    # A = Σ (A_c Ts)^k / k!,  B = Σ A_c^k Ts^{k+1} / (k+1)! B_c; 30 terms is far past convergence
    S_A, S_B, term = np.zeros((n, n)), np.zeros((n, n)), np.eye(n)
    for k in range(30):
        S_A += term
        S_B += term * Ts / (k + 1)
        term = term @ A_c * Ts / (k + 1)
    assert np.allclose(A, S_A, rtol=0, atol=1e-13)
    assert np.allclose(B, S_B @ B_c, rtol=0, atol=1e-13)
    assert np.allclose(A, scipy.linalg.expm(A_c * Ts), rtol=0, atol=1e-13)


@pytest.mark.parametrize("n, m, seed", [(4, 1, 3), (6, 2, 4)])
def test_c2d_against_integrating_the_ode_with_the_input_held(n, m, seed):
    A_c, B_c = _random_stable(n, m, seed)
    rng = np.random.default_rng(seed + 10)
    x0, u = rng.normal(size=n), rng.normal(size=m)
    Ts = 0.3
    A, B = c2d(A_c, B_c, Ts)
    sol = scipy.integrate.solve_ivp(lambda t, x: A_c @ x + B_c @ u, (0.0, Ts), x0,
                                    method="DOP853", rtol=1e-12, atol=1e-14)
    assert np.allclose(A @ x0 + B @ u, sol.y[:, -1], rtol=1e-10, atol=1e-12)


def test_c2d_accepts_a_one_dimensional_input_column():
    A, B = c2d(np.zeros((2, 2)) + [[0, 1], [0, 0]], [0.0, 1.0], 0.5)
    assert B.shape == (2, 1) and np.allclose(B[:, 0], [0.125, 0.5])


@pytest.mark.parametrize("args, exc, match", [
    (([[0.0, 1.0]], [[0.0]], 0.1), ValueError, r"A_c must be a square \(n, n\) matrix, got shape \(1, 2\)"),
    ((np.eye(2), np.ones((3, 1)), 0.1), ValueError, r"B_c must have shape \(2, m\)"),
    ((np.eye(2), np.ones((2, 0)), 0.1), ValueError, "m ≥ 1"),
    ((np.eye(2), np.ones((2, 1)), 0.0), ValueError, "Ts must be a finite sample time > 0"),
    ((np.eye(2), np.ones((2, 1)), -0.1), ValueError, "Ts must be"),
    ((np.eye(2), np.ones((2, 1)), float("inf")), ValueError, "Ts must be"),
    ((np.eye(2), np.ones((2, 1)), "0.1"), ValueError, "Ts must be"),
    (([[np.nan, 0], [0, 0]], np.ones((2, 1)), 0.1), ValueError, "A_c must be finite"),
])
def test_c2d_bad_inputs(args, exc, match):
    with pytest.raises(exc, match=match):
        c2d(*args)


# --------------------------------------------------------------------------- as_discrete

class _StateSpace:
    """What python-control's StateSpace offers here: A, B, C, D and dt (0 = continuous)."""

    def __init__(self, A, B, dt):
        self.A, self.B, self.dt = np.asarray(A), np.asarray(B), dt
        self.C, self.D = np.eye(self.A.shape[0]), np.zeros((self.A.shape[0], self.B.shape[1]))


def test_as_discrete_from_arrays_and_from_a_discrete_statespace():
    A, B = c2d([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]], 0.1)
    A1, B1, Ts1 = as_discrete(A, B)
    assert np.array_equal(A1, A) and np.array_equal(B1, B) and Ts1 is None
    A2, B2, Ts2 = as_discrete(_StateSpace(A, B, 0.1))
    assert np.array_equal(A2, A) and np.array_equal(B2, B) and Ts2 == 0.1
    A3, B3, Ts3 = as_discrete(_StateSpace(A, B, True))  # discrete, sample time unspecified
    assert np.array_equal(A3, A) and Ts3 is None
    A4, B4, _ = as_discrete(np.matrix(A), [0.005, 0.1])  # old python-control used np.matrix
    assert type(A4) is np.ndarray and B4.shape == (2, 1)


@pytest.mark.parametrize("dt", [0, 0.0, None, False])
def test_as_discrete_refuses_a_continuous_system(dt):
    with pytest.raises(ValueError, match="use c2d or control.sample_system first"):
        as_discrete(_StateSpace([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]], dt))


@pytest.mark.parametrize("args, exc, match", [
    ((_StateSpace(np.eye(2), np.ones((2, 1)), -0.1),), ValueError, "dt must be a positive sample time"),
    ((_StateSpace(np.eye(2), np.ones((2, 1)), "0.1"),), ValueError, "dt must be"),
    ((_StateSpace(np.eye(2), np.ones((2, 1)), 0.1), np.ones((2, 1))), TypeError, "not both"),
    ((np.eye(2),), TypeError, "B is required unless"),
    ((np.eye(2), np.ones((3, 1))), ValueError, r"B must have shape \(2, m\)"),
    ((np.ones((2, 3)), np.ones((2, 1))), ValueError, "A must be a square"),
    ((_StateSpace(np.eye(2), np.ones((3, 1)), 0.1),), ValueError, r"sys.B must have shape \(2, m\)"),
])
def test_as_discrete_bad_inputs(args, exc, match):
    with pytest.raises(exc, match=match):
        as_discrete(*args)
