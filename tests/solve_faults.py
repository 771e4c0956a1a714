"""Solver faults injected into the tube controller by the tests (not a test module)."""

from __future__ import annotations


def fail_every_seventh_solve(monkeypatch) -> None:
    """Make the tube's QP report a failure on steps k ≡ 3 (mod 7): the fallback law runs there."""
    import dataclasses

    from workbench.control import mpc

    orig = mpc._PlanFollower._solve

    def failing(self, x_from):
        if self.k % 7 == 3:
            res = dataclasses.replace(self.qp.solve(x_from), status="solver_error")
            self.plan_age += 1
            return res, ("shifted-plan" if self.plan is not None and self.plan_age < self.plan.u_pred.shape[0]
                         else "ancillary-clipped")
        return orig(self, x_from)

    monkeypatch.setattr(mpc._PlanFollower, "_solve", failing)
