"""State and input layout shared by every module.

State x ∈ R¹² = [p (m), v (m/s), Θ = (φ, θ, ψ) (rad), ω (rad/s)], LVLH position and
velocity, ZYX Euler angles, body rates. Input u ∈ R⁶ = [F_body (N), τ_cmd (N·m)].
"""

from __future__ import annotations

from types import MappingProxyType

NX = 12
NU = 6

STATE_NAMES: tuple[str, ...] = (
    "px", "py", "pz", "vx", "vy", "vz", "roll", "pitch", "yaw", "wx", "wy", "wz",
)
INPUT_NAMES: tuple[str, ...] = ("Fx", "Fy", "Fz", "tx", "ty", "tz")

POS = slice(0, 3)
VEL = slice(3, 6)
ATT = slice(6, 9)
RATE = slice(9, 12)
FORCE = slice(0, 3)
TORQUE = slice(3, 6)

#: State groups in the order the paper's tables use (Table I rows).
GROUPS = MappingProxyType({"position": POS, "velocity": VEL, "attitude": ATT, "rate": RATE})
#: Display units per group; angles are stored in rad and displayed in deg.
GROUP_UNITS = MappingProxyType(
    {"position": "m", "velocity": "m/s", "attitude": "deg", "rate": "deg/s"}
)
#: Factor from internal (SI, rad) to display units per group.
GROUP_DISPLAY_SCALE = MappingProxyType(
    {"position": 1.0, "velocity": 1.0, "attitude": 57.29577951308232, "rate": 57.29577951308232}
)
