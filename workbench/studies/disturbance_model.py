"""Study 'disturbance-model': each named disturbance model W, its certificates and their effect.

Grid: disturbance_model ∈ {paper-box, delay-induced, linearization-residual, ellipsoidal}
(``workbench.paper.disturbances``) × certificate (the conservatism study's list, plus the untightened
tube baseline) × seeds, under the scenario's random delay. The job is the conservatism study's
(``conservatism.job``): certificate sizes and verification, support-function tightening and
whether it leaves anything of the actuator box, and the closed loop when it does.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from ..paper.disturbances import DISTURBANCE_MODELS
from ..paper.paper_values import TUBE_RADIUS
from ..sweep import SweepSpec
from .base import Study
from .certs import CERTIFICATES
from .common import new_figure, save
from .conservatism import summarise as _summarise

QUICK_CERTIFICATES = ("lyapunov-paper", "lmi-trace")


def spec(quick: bool) -> SweepSpec:
    certs = QUICK_CERTIFICATES if quick else CERTIFICATES + ("none",)
    return SweepSpec(
        name="disturbance-model-quick" if quick else "disturbance-model",
        job="workbench.studies.conservatism:job",
        seeds=(0,) if quick else (0, 1, 2),
        scenario={"sim_steps": 60} if quick else {},
        grid={"disturbance_model": list(DISTURBANCE_MODELS)},
        option_grid={"certificate": list(certs)},
    )


def summarise(table: pd.DataFrame) -> pd.DataFrame:
    return _summarise(table, by=("scenario.disturbance_model", "option.certificate"))


def figures(table: pd.DataFrame, summary: pd.DataFrame, where: Path) -> list[Path]:
    s = summary[summary["certificate"].isin(CERTIFICATES)]
    fig, ax = new_figure(ncols=2, nrows=1, size=(5.6, 3.8))
    models = list(dict.fromkeys(s["disturbance_model"]))
    certs = list(dict.fromkeys(s["certificate"]))
    x = np.arange(len(models))
    width = 0.8 / max(len(certs), 1)
    for i, c in enumerate(certs):
        part = s[s["certificate"] == c].set_index("disturbance_model").reindex(models)
        off = (i - (len(certs) - 1) / 2) * width
        ax[0, 0].bar(x + off, pd.to_numeric(part["radius_position"], errors="coerce"), width=width,
                     label=c)
        ax[0, 1].bar(x + off, pd.to_numeric(part["u_consumed_force"], errors="coerce"), width=width,
                     label=c)
    ax[0, 0].axhline(TUBE_RADIUS, color="k", ls=":", lw=1, label=f"paper radius {TUBE_RADIUS:g}")
    ax[0, 1].axhline(1.0, color="k", ls="--", lw=1, label="all of the force range")
    for a, title in ((ax[0, 0], "max ‖e_p‖₂ over E (m)"),
                     (ax[0, 1], "force half-range consumed by K·E")):
        a.set_yscale("log")
        a.set_xticks(x, models, fontsize=7)
        a.set_title(title)
        a.grid(alpha=0.3, axis="y")
        a.legend(fontsize=6)
    return save(fig, where, "disturbance_model")


STUDY = Study(name="disturbance-model",
              title="Disturbance models: certificate sizes, tightening, feasibility, closed loop",
              spec=spec, summarise=summarise, figures=figures)
