"""Small generic systems the core's tests share (no spacecraft)."""

import numpy as np

from workbench.sets import Box

#: The README's core example: a double integrator (Ts = 1) with additive box disturbance W,
#: state box X and input box U.
A = np.array([[1.0, 1.0], [0.0, 1.0]])
B = np.array([[0.5], [1.0]])
W = Box.symmetric([0.05, 0.1])
X, U = Box.symmetric([10.0, 2.0]), Box.symmetric([1.0])
