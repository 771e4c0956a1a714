"""Delay-robust Tube-MPC workbench for 6-DOF spacecraft rendezvous and docking.

Pipeline, one concept per module:
    scenario     -> every paper parameter in one frozen, validated object
    plant        -> nonlinear 6-DOF rigid body, RK4 over one sample
    linearize    -> finite-difference (A, B) of the sampled map
    synthesis    -> Gramian weights, DARE/LQR, pole calibration
    diagnostics  -> Sec. III-B / VII / Table II numbers beside the paper's
    sets, disturbances, certificates, tightening -> invariant-set certificates (Sec. VI)
    mpc, delay, simulate, metrics, cases -> control and closed loop (Sec. IV, VIII)
"""

__version__ = "0.1.0"
