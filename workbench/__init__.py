"""Delay-robust Tube-MPC workbench for 6-DOF spacecraft rendezvous and docking.

The package is the pipeline, in three layers; each imports only from the layers below it.

- The core takes arrays (A, B, W, X, U and any plant with ``step(x, u, Ts)``):
  ``workbench.synthesis`` (linearisation, exact discretisation, LQR), ``workbench.sets``
  (boxes, ellipsoids, zonotopes, polytopes), ``workbench.delay`` (delay channels and their
  lifted switched model), ``workbench.certificates`` (invariant sets with exact
  proved / refuted / undecided verdicts), ``workbench.control`` (nominal and Tube-MPC, the
  constraint tightening X ⊖ E, U ⊖ KE, ``design_tube`` and ``tube_mpc``) and
  ``workbench.simulation`` (the monitored closed loop).
- The paper layer, ``workbench.paper``: the spacecraft scenario, plant and tables, with the
  paper's printed values beside the workbench's.
- The tools: ``workbench.sweep``, ``workbench.studies``, ``workbench.bench`` and the
  ``workbench`` command (``workbench.cli``).

The root package holds only ``__version__``, the one place the version is written (the
distribution ``tube-mpc-workbench`` reads it at build time).
"""

__version__ = "0.2.0"
