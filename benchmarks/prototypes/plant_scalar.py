"""Measured proposal for ``workbench.plant``: a scalar fast path for one state.

``Plant.step`` on a single 12-vector spends most of its time in NumPy call overhead
(``np.cross`` alone is ~40 % of it: it moves axes and normalises them on every call). This is
the same RK4 map, eqs. (1)-(4) with R(Θ) = Rz(ψ)Ry(θ)Rx(φ), written on Python floats; the
benchmark (``workbench bench``, section ``loop``) times it beside ``Plant.step`` and checks
that both give the same x(t + Ts) to round-off. It is not used by the workbench itself.
"""

from __future__ import annotations

import math

import numpy as np


def scalar_step(plant, x: np.ndarray, u: np.ndarray, Ts: float, substeps: int | None = None) -> np.ndarray:
    """x(t + Ts) under ZOH input u for one state, by ``substeps`` RK4 steps (as Plant.step)."""
    n = plant.substeps if substeps is None else int(substeps)
    h = Ts / n
    m = plant.mass
    J = plant.J.tolist()
    Ji = np.linalg.inv(plant.J).tolist()
    rx, ry, rz = (float(r) for r in plant.r_off)
    Fx, Fy, Fz, tx, ty, tz = (float(v) for v in u)
    # input torque including the thruster-offset coupling r_off × F (constant over the sample)
    Tx, Ty, Tz = tx + ry * Fz - rz * Fy, ty + rz * Fx - rx * Fz, tz + rx * Fy - ry * Fx

    def f(s):
        _, _, _, vx, vy, vz, ph, th, ps, wx, wy, wz = s
        cf, sf, ct, st, cp, sp = (math.cos(ph), math.sin(ph), math.cos(th), math.sin(th),
                                  math.cos(ps), math.sin(ps))
        ax = (cp * ct * Fx + (cp * st * sf - sp * cf) * Fy + (cp * st * cf + sp * sf) * Fz) / m
        ay = (sp * ct * Fx + (sp * st * sf + cp * cf) * Fy + (sp * st * cf - cp * sf) * Fz) / m
        az = (-st * Fx + ct * sf * Fy + ct * cf * Fz) / m
        tt = st / ct
        dph = wx + sf * tt * wy + cf * tt * wz
        dth = cf * wy - sf * wz
        dps = (sf * wy + cf * wz) / ct
        hx = J[0][0] * wx + J[0][1] * wy + J[0][2] * wz
        hy = J[1][0] * wx + J[1][1] * wy + J[1][2] * wz
        hz = J[2][0] * wx + J[2][1] * wy + J[2][2] * wz
        mx, my, mz = Tx - (wy * hz - wz * hy), Ty - (wz * hx - wx * hz), Tz - (wx * hy - wy * hx)
        return (vx, vy, vz, ax, ay, az, dph, dth, dps,
                Ji[0][0] * mx + Ji[0][1] * my + Ji[0][2] * mz,
                Ji[1][0] * mx + Ji[1][1] * my + Ji[1][2] * mz,
                Ji[2][0] * mx + Ji[2][1] * my + Ji[2][2] * mz)

    s = [float(v) for v in x]
    for _ in range(n):
        k1 = f(s)
        k2 = f([a + 0.5 * h * b for a, b in zip(s, k1)])
        k3 = f([a + 0.5 * h * b for a, b in zip(s, k2)])
        k4 = f([a + h * b for a, b in zip(s, k3)])
        s = [a + (h / 6.0) * (b1 + 2.0 * b2 + 2.0 * b3 + b4)
             for a, b1, b2, b3, b4 in zip(s, k1, k2, k3, k4)]
    return np.array(s)
