"""``workbench reproduce`` with its heavy parts replaced by one small table: the orchestration,
the output logic and the failure handling stay real (shared by test_bad_inputs and test_faults)."""

from __future__ import annotations

import types

import pandas as pd


def light_reproduce(monkeypatch, *, artifacts: bool = False):
    """(the reproduce module, the stand-in table). Every computing part returns a one-row table
    and the one closed loop is a stand-in (a cvxpy run: the fast-path cross-check skips it).
    ``artifacts=False`` stubs ``write_artifacts`` (it needs real runs); ``artifacts=True`` keeps it
    and stubs only what it draws on (the figures and the trajectory frame)."""
    import workbench.paper.reproduce as reproduce
    from workbench.paper.simulate import SimOptions

    df = pd.DataFrame({"metric": ["m"], "value": [1.0]})
    monkeypatch.setattr(reproduce, "diagnostics_table", lambda s: df)
    monkeypatch.setattr(reproduce, "t1", lambda s: df)
    monkeypatch.setattr(reproduce, "select_tube_certificate", lambda s: (None, None, df))
    monkeypatch.setattr(reproduce, "paper_cases", lambda s, t: [])
    fake_run = types.SimpleNamespace(metrics={"failed_solves": 0}, options=SimOptions())
    monkeypatch.setenv("WORKBENCH_REPRODUCE_WORKERS", "0")  # no process pool for the fakes
    monkeypatch.setattr(reproduce, "run_cases", lambda s, c: {"case": fake_run})
    for fn in ("table3", "text_claims", "ablation", "relinearization_table"):
        monkeypatch.setattr(reproduce, fn, lambda *a, **k: df)
    monkeypatch.setattr(reproduce, "summary_table",
                        lambda *a, **k: pd.DataFrame({"case": ["case"], "value": [1.0]}))
    if artifacts:
        monkeypatch.setattr(reproduce, "write_paper_figures", lambda *a, **k: [])
        monkeypatch.setattr(reproduce, "trajectories_frame", lambda results: df)
    else:
        monkeypatch.setattr(reproduce, "write_artifacts", lambda *a, **k: [])
    return reproduce, df
