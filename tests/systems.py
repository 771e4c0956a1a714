"""Small generic systems the core's tests share (no spacecraft)."""

import numpy as np

from workbench.sets import Box

#: The README's core example: a double integrator (Ts = 1) with additive box disturbance W,
#: state box X and input box U.
A = np.array([[1.0, 1.0], [0.0, 1.0]])
B = np.array([[0.5], [1.0]])
W = Box.symmetric([0.05, 0.1])
X, U = Box.symmetric([10.0, 2.0]), Box.symmetric([1.0])


# ----------------------------------------------------------------------------- more generic systems
# (additions for the core's tests; each is a textbook system, none is the spacecraft)

import scipy.linalg  # noqa: E402

from workbench.control.qp import MPCProblemData  # noqa: E402

#: Raković, Kerrigan, Kouramas & Mayne (2005), example (15) (docs/examples/rakovic_2005.py):
#: A_cl = [[1, 1], [0, 1]] + [1, 1]ᵀ·K with K = −[1.17, 1.03], W = {‖w‖∞ ≤ 1}.
RAKOVIC_A = np.array([[1.0, 1.0], [0.0, 1.0]]) + np.array([[1.0], [1.0]]) @ (-np.array([[1.17, 1.03]]))
RAKOVIC_W = Box.symmetric([1.0, 1.0])


def random_stable(n: int = 4, m: int = 2, seed: int = 0, rho: float = 0.9) -> tuple[np.ndarray, np.ndarray]:
    """A random (A, B) with spectral radius ρ(A) = rho (a Gaussian matrix rescaled), B Gaussian."""
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((n, n))
    A *= rho / max(abs(np.linalg.eigvals(A)))
    return A, rng.standard_normal((n, m))


def cartpole(Ts: float = 0.05, M: float = 1.0, m: float = 0.1, l: float = 0.5,
             g: float = 9.81) -> tuple[np.ndarray, np.ndarray]:
    """The cart-pole linearised about the upright pole, x = (p, ṗ, θ, θ̇), u = force, sampled
    with a zero-order hold: p̈ = (u − m g θ)/M, θ̈ = ((M + m) g θ − u)/(M l). Unstable (θ)."""
    Ac = np.array([[0.0, 1.0, 0.0, 0.0],
                   [0.0, 0.0, -m * g / M, 0.0],
                   [0.0, 0.0, 0.0, 1.0],
                   [0.0, 0.0, (M + m) * g / (M * l), 0.0]])
    Bc = np.array([[0.0], [1.0 / M], [0.0], [-1.0 / (M * l)]])
    F = scipy.linalg.expm(np.block([[Ac, Bc], [np.zeros((1, 5))]]) * Ts)
    return F[:4, :4], F[:4, 4:]


def triple_integrator_axes(Ts: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Three decoupled double integrators, x = (p_1, v_1, p_2, v_2, p_3, v_3), u = (u_1, u_2, u_3):
    the three axes are identical, so anything measured per axis ties exactly between them."""
    a = np.array([[1.0, Ts], [0.0, 1.0]])
    b = np.array([[0.5 * Ts**2], [Ts]])
    return np.kron(np.eye(3), a), np.kron(np.eye(3), b)


def mpc_data(A: np.ndarray, B: np.ndarray, N: int, x_max, u_max, *, Q=None, R=None,
             x_ref=None) -> MPCProblemData:
    """The MPC QP of (A, B) with weights Q, R (identity by default), the DARE P as terminal
    weight and symmetric boxes |x| ≤ x_max, |u| ≤ u_max (broadcast; inf for none)."""
    n, m = B.shape
    Q = np.eye(n) if Q is None else np.asarray(Q, float)
    R = np.eye(m) if R is None else np.asarray(R, float)
    P = scipy.linalg.solve_discrete_are(A, B, Q, R)
    xb, ub = np.broadcast_to(np.asarray(x_max, float), (n,)), np.broadcast_to(np.asarray(u_max, float), (m,))
    return MPCProblemData(A=np.array(A, float), B=np.array(B, float), Q=Q, R=R, P=P, N=N,
                          x_min=-xb.copy(), x_max=xb.copy(), u_min=-ub.copy(), u_max=ub.copy(),
                          x_ref=np.zeros(n) if x_ref is None else np.asarray(x_ref, float))


def lqr_gain(d: MPCProblemData) -> np.ndarray:
    """K = (R + BᵀPB)⁻¹BᵀPA of the QP's DARE P (u = −Kx)."""
    return np.linalg.solve(d.R + d.B.T @ d.P @ d.B, d.B.T @ d.P @ d.A)
