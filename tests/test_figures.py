"""Figures render headlessly and are written as PNG and PDF."""

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from workbench.cases import run_cases  # noqa: E402
from workbench.figures import fig1b, position_bound, write_paper_figures  # noqa: E402
from workbench.scenario import Scenario  # noqa: E402
from workbench.sets import Box  # noqa: E402


def test_paper_figures_are_written(tmp_path):
    results = run_cases(Scenario(sim_steps=8))
    paths = write_paper_figures(results, tmp_path)
    names = {p.name for p in paths}
    for stem in ("fig1a_tube_states", "fig1b_deviation_norms", "fig2_baseline", "fig3_nominal_delay2"):
        assert f"{stem}.png" in names and f"{stem}.pdf" in names
    for p in paths:
        head = p.read_bytes()[:8]
        assert head.startswith(b"\x89PNG") if p.suffix == ".png" else head.startswith(b"%PDF")
    # Fig. 1b draws the certified bound from the set's half-widths on p: ‖(3, 4, 0)‖ = 5
    E = Box.symmetric(np.array([3.0, 4.0, 0.0] + [1.0] * 9))
    assert position_bound(E) == 5.0
    fig = fig1b(results["tube_random"], E)
    levels = sorted(round(line.get_ydata()[0], 6) for line in fig.axes[0].lines
                    if len(set(line.get_ydata())) == 1)
    assert 5.0 in levels and 3.0668 in levels and round(np.sqrt(3.0), 6) in levels


@pytest.mark.slow  # computes the real certificates (mRPI, verification): ~13 s on 2 cores
def test_reproduce_writes_figures_and_machine_readable_tables(tmp_path, capsys):
    import json

    from workbench.reproduce import reproduce

    code = reproduce(Scenario(sim_steps=6), out_dir=tmp_path, fmt="json", progress=False)
    doc = json.loads(capsys.readouterr().out)
    assert any(k.startswith("Table III") for k in doc)
    table3 = next(v for k, v in doc.items() if k.startswith("Table III"))
    assert table3[0]["paper nominal"] == 0.0306
    for stem in ("fig1a_tube_states", "fig1b_deviation_norms", "fig2_baseline", "fig3_nominal_delay2"):
        assert (tmp_path / f"{stem}.png").stat().st_size > 0
        assert (tmp_path / f"{stem}.pdf").stat().st_size > 0
    failed = next(r["value"] for r in doc["Run"] if r["item"] == "failed parts")
    assert code == (0 if failed == "none" else 1)
