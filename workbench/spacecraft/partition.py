"""The spacecraft's block partitions of the error state and the input, for product tubes.

State x ∈ R¹² = [px, py, pz, vx, vy, vz, roll, pitch, yaw, wx, wy, wz] and input
u ∈ R⁶ = [Fx, Fy, Fz, tx, ty, tz] (``workbench.spacecraft.state``). A partition is
((states of block 1, inputs of block 1), …) as ``certificates.codesign.codesign_product`` takes it.

``AXIS_BLOCKS``, one block per axis and subsystem at the rest linearisation:

=====  =====================  ======
block  states                 input
=====  =====================  ======
0      px (0), vx (3)         Fx (0)
1      py (1), vy (4)         Fy (1)
2      pz (2), vz (5)         Fz (2)
3      roll (6), wx (9)       tx (3)
4      pitch (7), wy (10)     ty (4)
5      yaw (8), wz (11)       tz (5)
=====  =====================  ======

A is block-diagonal in it; B couples the blocks only through the thruster offset (a force
Fᵢ produces a torque), which the per-block proof bounds exactly
(``codesign.block_disturbance``). ``JOINT_BLOCKS``: all 12 states and 6 inputs in one block
(one 12-D ellipsoid).
"""

from __future__ import annotations

from ..certificates.codesign import Blocks, joint_blocks
from .state import ATT, FORCE, NU, NX, POS, RATE, TORQUE, VEL


def _axis_blocks() -> Blocks:
    pos, vel, att, rate = (range(NX)[s] for s in (POS, VEL, ATT, RATE))
    force, torque = range(NU)[FORCE], range(NU)[TORQUE]
    translation = [((p, v), (f,)) for p, v, f in zip(pos, vel, force)]
    rotation = [((a, w), (t,)) for a, w, t in zip(att, rate, torque)]
    return tuple(translation + rotation)


#: One block per translation axis (p_i, v_i; F_i), then per rotation axis (Θ_i, ω_i; τ_i);
#: translation first, so the rotation blocks' design sees the force gains' exact consumption.
AXIS_BLOCKS: Blocks = _axis_blocks()
#: The single block of every state and input.
JOINT_BLOCKS: Blocks = joint_blocks(NX, NU)

__all__ = ["AXIS_BLOCKS", "JOINT_BLOCKS"]
