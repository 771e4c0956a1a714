"""The spacecraft layer: the 6-DOF rigid-body chaser on arrays, below the paper's scenario.

``state`` (names and slices of x = [p, v, Θ, ω] and u = [F, τ]), ``dynamics`` (the right-hand
side of eqs. (1)–(4), written once for floats, arrays and intervals, and RK4), ``plant`` (the
sampled map Φ(x, u) with ``step`` on batches), ``linearize`` (Φ's Jacobians by the core's central
differences), ``residual`` (the proved interval bound on Φ minus its linear model) and
``partition`` (the per-axis state/input blocks of the co-designed product tube). Nothing here
reads a scenario: the paper layer (``workbench.paper``) builds these from its parameters.
"""
