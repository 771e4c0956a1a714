"""The actuator-delay channel written exactly as a switched linear system on a lifted state.

Channel (``workbench.delay.channel``): command c_k is issued at step k; the plant applies c_{a_k} with
a_k = max(a_{k−1}, k − d_k), a_{−1} = −1, and c_j = 0 for j < 0 (the zero input in force
before the first arrival). Let d̄ ≥ d_k be the delay bound and

    σ_k = k − a_k ∈ {0, …, d̄}        (age of the applied command, samples of Ts)

(σ_k ≤ d̄ because a_k ≥ k − d_k ≥ k − d̄; before the first arrival a_k = −1 and σ_k = k + 1 ≤ d̄,
which selects a zero buffer slot). Because the applied index never goes back (a_k ≥ a_{k−1}),

    σ_k ≤ σ_{k−1} + 1,      σ_{−1} = 0                       (the admissible switching rule).

Conversely every sequence obeying it is produced by the channel with d_k = σ_k.

**Open-loop lift** (plant state and buffered commands, exogenous input c_k):

    ξ_k = [x_k; c_{k−1}; …; c_{k−d̄}] ∈ R^{n + m d̄},
    ξ_{k+1} = Â_{σ_k} ξ_k + B̂_{σ_k} c_k,

with x_{k+1} = A x_k + B c_{k−σ_k} (σ_k = 0: the fresh command; σ_k = j ≥ 1: buffer slot j)
and the buffer shifted by one (c_k enters slot 1, slot d̄ is dropped). This is exact for the
linear plant x⁺ = Ax + Bu: ``lifted_open_loop`` and ``simulate_lifted`` reproduce the channel
simulation to rounding (``tests/core/test_delay_lifted.py``, out-of-order arrivals included).
The closed-loop run through the real channel, with η_k read off its buffer, is a time loop and so
lives in the simulation layer: ``workbench.simulation.linear.tube_run_through_channel``.

**Error lift under the tube law.** Rigid Tube-MPC issues c_k = v_k − K(x_k − z_k) with the
nominal state z_{k+1} = A z_k + B v_k propagated without delay (``workbench.control.mpc.TubeController``).
With e_k = x_k − z_k and the buffer deviations b_{k,j} = c_{k−j} − v_k (j = 1…d̄, command units
N and N·m; v_j = 0 for j < 0, matching c_j = 0):

    η_k = [e_k; b_{k,1}; …; b_{k,d̄}],
    η_{k+1} = A_{σ_k} η_k + F Δv_{k+1},       Δv_{k+1} = v_{k+1} − v_k,

    σ = 0:   e⁺ = (A − BK) e,            σ = j ≥ 1:   e⁺ = A e + B b_j,
    b_1⁺ = −K e − Δv,   b_j⁺ = b_{j−1} − Δv (j ≥ 2),   F = [0; −I; …; −I].

So the delay is lifted out of the disturbance entirely: the only exogenous signal left is the
**nominal input increment** Δv (with v_{−1} = 0, so Δv_0 = v_0 and η_{−1} = 0); an additive
plant disturbance w enters as [I; 0]w when present. Certificates for this model rest on
|Δv_k| ≤ Δv_max (per channel), which the nominal MPC must keep (enforced or monitored, see
``workbench.studies.certified_delay``), on d_k ≤ d̄, and on the command entering the linear
plant unclipped. Reference: the lifting of delayed/networked control systems as switched
systems, e.g. Hetel, Daafouz & Iung, IEEE TAC 51(10), 2006; Donkers et al., IEEE TAC 56(9), 2011.
"""

from __future__ import annotations

from typing import Mapping, Sequence

import numpy as np

from .channel import applied_indices


def applied_ages(delays: np.ndarray) -> np.ndarray:
    """σ_k = k − a_k of the channel for the delays d_k (a_k from ``workbench.delay.channel.applied_indices``)."""
    d = np.asarray(delays, dtype=int)
    return np.arange(d.size) - applied_indices(d)


def admissible(sigma: np.ndarray, d_max: int) -> bool:
    """True when 0 ≤ σ_k ≤ d̄ and σ_k ≤ σ_{k−1} + 1 for all k (σ_{−1} = 0)."""
    s = np.asarray(sigma, dtype=int)
    if s.size == 0:
        return True
    prev = np.r_[0, s[:-1]]
    return bool(np.all(s >= 0) and np.all(s <= int(d_max)) and np.all(s <= prev + 1))


def admissible_successors(sigma_prev: int, d_max: int) -> range:
    """Ages the channel can apply after σ_{k−1}: {0, …, min(σ_{k−1} + 1, d̄)}."""
    return range(0, min(int(sigma_prev) + 1, int(d_max)) + 1)


def _shift(n: int, m: int, d: int) -> np.ndarray:
    """Rows of the buffer block: slot j+1 ← slot j (j = 1…d̄−1), in the lifted coordinates."""
    N = n + m * d
    S = np.zeros((N, N))
    for j in range(1, d):
        S[n + m * j:n + m * (j + 1), n + m * (j - 1):n + m * j] = np.eye(m)
    return S


def lifted_open_loop(A: np.ndarray, B: np.ndarray, d_max: int) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Modes (Â_σ, B̂_σ), σ = 0…d̄, of ξ⁺ = Â_σ ξ + B̂_σ c for ξ = [x; c_{k−1}; …; c_{k−d̄}]."""
    A, B = np.asarray(A, float), np.asarray(B, float)
    n, m, d = A.shape[0], B.shape[1], int(d_max)
    if d < 0:
        raise ValueError(f"lifted_open_loop: d_max must be >= 0, got {d_max!r}")
    N = n + m * d
    As, Bs = [], []
    for sig in range(d + 1):
        Ah, Bh = _shift(n, m, d), np.zeros((N, m))
        Ah[:n, :n] = A
        if sig == 0:
            Bh[:n] = B
        else:
            Ah[:n, n + m * (sig - 1):n + m * sig] = B
        if d:
            Bh[n:n + m] = np.eye(m)
        As.append(Ah)
        Bs.append(Bh)
    return As, Bs


def lifted_error_modes(A: np.ndarray, B: np.ndarray, K: np.ndarray, d_max: int) -> tuple[list[np.ndarray], np.ndarray]:
    """(A_σ for σ = 0…d̄, F) of η⁺ = A_σ η + F Δv, η = [e; b_1; …; b_d̄] (module docstring)."""
    A, B, K = np.asarray(A, float), np.asarray(B, float), np.asarray(K, float)
    n, m, d = A.shape[0], B.shape[1], int(d_max)
    if d < 0:
        raise ValueError(f"lifted_error_modes: d_max must be >= 0, got {d_max!r}")
    N = n + m * d
    modes = []
    for sig in range(d + 1):
        M = _shift(n, m, d)
        if sig == 0:
            M[:n, :n] = A - B @ K
        else:
            M[:n, :n] = A
            M[:n, n + m * (sig - 1):n + m * sig] = B
        if d:
            M[n:n + m, :n] = -K
        modes.append(M)
    F = np.zeros((N, m))
    for j in range(d):
        F[n + m * j:n + m * (j + 1)] = -np.eye(m)
    return modes, F


def simulate_lifted(A: np.ndarray, B: np.ndarray, x0: np.ndarray, commands: np.ndarray,
                    sigma: np.ndarray, d_max: int) -> np.ndarray:
    """Plant states x_0 … x_T of the open-loop lift driven by c_k and the ages σ_k (zero buffer)."""
    As, Bs = lifted_open_loop(A, B, d_max)
    n = np.shape(A)[0]
    xi = np.zeros(As[0].shape[0])
    xi[:n] = x0
    out = [xi[:n].copy()]
    for c, s in zip(np.asarray(commands, float), np.asarray(sigma, int)):
        xi = As[s] @ xi + Bs[s] @ c
        out.append(xi[:n].copy())
    return np.array(out)


def error_state(e: np.ndarray, issued: Sequence[np.ndarray] | Mapping[int, np.ndarray] | np.ndarray, k: int,
                v_k: np.ndarray, d_max: int) -> np.ndarray:
    """η_k = [e_k; c_{k−1} − v_k; …; c_{k−d̄} − v_k] from the issued commands (c_j = 0, j < 0).

    ``issued[j]`` = c_j is read for max(k − d̄, 0) ≤ j < k only: a list or array of every command,
    or a mapping of those d̄ (what a channel's buffer holds).
    """
    m = np.size(v_k)
    parts = [np.asarray(e, float)]
    for j in range(1, int(d_max) + 1):
        c = np.asarray(issued[k - j], float) if k - j >= 0 else np.zeros(m)
        parts.append(c - np.asarray(v_k, float))
    return np.concatenate(parts)


__all__ = ["admissible", "admissible_successors", "applied_ages", "error_state", "lifted_error_modes",
           "lifted_open_loop", "simulate_lifted"]
