"""The paper figures: IEEE sizes, legible fonts, legends off the data, curves that a greyscale
print keeps apart, no figure repeating another, and deterministic PNG + PDF files.

The figures are drawn from the committed per-step trajectories (``paper_figures/
trajectories.parquet``) and small synthetic sets, and rendered at 72 dpi (font sizes are in
points and every check is relative to the figure, so the print resolution changes nothing
checked here): the whole module costs a few CPU seconds.
"""

from pathlib import Path
from types import SimpleNamespace

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
import pytest  # noqa: E402

from workbench.paper import figures as F  # noqa: E402
from workbench.paper.scenario import Scenario  # noqa: E402
from workbench.paper.simulate import SimOptions, SimResult  # noqa: E402
from workbench.sets import Box, Ellipsoid  # noqa: E402

TRAJECTORIES = Path(__file__).resolve().parents[2] / "paper_figures" / "trajectories.parquet"
#: Half-widths of a tube like the Tube-MPC case's (p, v, Θ, ω per axis; m, m/s, rad, rad/s).
E_HALF = np.repeat([63.9, 1.06, 0.135, 0.0087], 3)


def _runs() -> dict[str, SimResult]:
    """The committed cases as SimResults (scenario: the default, which wrote them)."""
    frame = pd.read_parquet(TRAJECTORIES)
    scenario, runs = Scenario(), {}
    for case, f in frame.groupby("case", sort=False):
        f = f.drop(columns="case").reset_index(drop=True)
        p = np.linalg.norm(f[["px", "py", "pz"]].to_numpy(), axis=1)
        outside = np.flatnonzero(p >= 3.0668)
        entry = float(f["time"].iloc[outside[-1] + 1]) if outside.size and outside[-1] + 1 < len(f) else 0.0
        tube = bounds = None
        if case == "tube_random":
            lo, hi = np.array(scenario.u_min), np.array(scenario.u_max)
            tube = SimpleNamespace(E=Box.symmetric(E_HALF))
            bounds = {"u_min": 0.5 * lo, "u_max": 0.5 * hi}
        runs[case] = SimResult(frame=f, metrics={"entry_time": entry}, scenario=scenario,
                               options=SimOptions(), tube=tube, qp_bounds=bounds)
    return runs


def _certificates() -> list:
    """Sets of the sizes the real ones have: two proved ellipsoids, a refuted needle, a refuted
    box far larger than the rest, one undecided set and one without a set."""
    Q = np.diag(np.repeat([4.0e4, 9.0, 0.2, 1e-3], 3))
    Q[0, 3] = Q[3, 0] = -0.8 * np.sqrt(Q[0, 0] * Q[3, 3])
    return [SimpleNamespace(name="lmi-logdet", set=Ellipsoid(Q=Q), verdict="proved"),
            SimpleNamespace(name="mrpi-eps", set=Box.symmetric(np.repeat([60.0, 1.0, 0.13, 0.009], 3)),
                            verdict="proved"),
            SimpleNamespace(name="lyapunov-paper", set=Ellipsoid(Q=np.diag(np.repeat([0.08, 44.0, 1.5e-5, 4e-4], 3))),
                            verdict="refuted"),
            SimpleNamespace(name="tube-radius", set=Box.symmetric(np.full(12, 1.45)), verdict="refuted"),
            SimpleNamespace(name="custom", set=Box.symmetric(np.full(12, 0.5)), verified=False),
            SimpleNamespace(name="box-iteration", set=None, verdict="none")]


@pytest.fixture(scope="module")
def runs():
    return _runs()


@pytest.fixture(scope="module")
def drawn(runs):
    """Every figure of ``FIGURES`` (stem -> figure), drawn once at 72 dpi."""
    E = Box.symmetric(E_HALF)
    figs = {"fig1a_tube_states": F.fig1a(runs["tube_random"], E),
            "fig1b_deviation_norms": F.fig1b(runs["tube_random"], E),
            "fig2_baseline": F.fig2(runs["baseline"]),
            "fig3_nominal_delay2": F.fig3(runs["nominal_delay"], runs["baseline"]),
            "fig_inputs_tube": F.fig_inputs(runs["tube_random"]),
            "fig_certificates_2d": F.fig_certificates(_certificates())}
    assert set(figs) == set(F.FIGURES)
    for fig in figs.values():
        fig.set_dpi(72)
        with F.paper_style():
            fig.canvas.draw()
    yield figs
    for fig in figs.values():
        plt.close(fig)


def _data_axes(fig):
    return [ax for ax in fig.axes if ax.axison and ax.lines]


def _data_lines(ax):
    """Visible lines of ``ax`` with at least two finite points (legend proxies are not in ax)."""
    out = []
    for line in ax.lines:
        xy = np.asarray(line.get_xydata(), float)
        if line.get_visible() and np.isfinite(xy).all(axis=1).sum() >= 2:
            out.append(line)
    return out


def _display_points(line, ax, spacing: float = 1.0) -> np.ndarray:
    """The line as display-space points at most ``spacing`` px apart along each segment (so a
    long straight segment under a legend is caught, not only its end vertices), kept where the
    axes show them (a line is clipped to its axes)."""
    xy = line.get_transform().transform(np.asarray(line.get_xydata(), float))
    pts = []
    for a, b in zip(xy[:-1], xy[1:]):
        if not (np.isfinite(a).all() and np.isfinite(b).all()):
            continue
        n = max(2, int(np.ceil(np.hypot(*(b - a)) / spacing)) + 1)
        pts.append(a + np.linspace(0.0, 1.0, n)[:, None] * (b - a))
    if not pts:
        return np.empty((0, 2))
    P = np.vstack(pts)
    box = ax.get_window_extent()
    inside = (P[:, 0] >= box.x0) & (P[:, 0] <= box.x1) & (P[:, 1] >= box.y0) & (P[:, 1] <= box.y1)
    return P[inside]


def _style(line) -> tuple:
    """What tells a line apart besides its colour: its dash pattern and its marker."""
    dashes = getattr(line, "_unscaled_dash_pattern", (None, None))
    dashes = (line.get_linestyle(), None if dashes[1] is None else tuple(np.round(dashes[1], 3)))
    return dashes, line.get_marker()


@pytest.mark.parametrize("name", F.FIGURES)
def test_figure_has_an_ieee_width_tagged_panels_and_no_title(drawn, name):
    fig = drawn[name]
    assert fig.get_figwidth() in (F.SINGLE, F.DOUBLE)
    assert fig.get_figheight() <= 8.5  # fits an IEEE page's text height with its caption
    assert not fig._suptitle and all(not ax.get_title() for ax in fig.axes)
    axes = _data_axes(fig)
    tags = [t.get_text() for ax in axes for t in ax.texts if t.get_text().startswith("(")]
    assert tags == [f"({c})" for c in "abcdefgh"[:len(axes)]]
    for ax in axes:  # every axis names its quantity and unit (shared time axes: the bottom row)
        for label in [ax.get_ylabel()] + [ax.get_xlabel()] * bool(ax.get_xlabel()):
            assert label.endswith(")") and "(" in label, label
    assert all(ax.get_xlabel() for ax in axes[-2:] if ax.get_subplotspec().is_last_row())


def _undrawn_tick_labels(fig) -> set[int]:
    """ids of the tick labels matplotlib keeps for ticks outside the view limits (not drawn)."""
    out = set()
    for ax in fig.findobj(matplotlib.axes.Axes):
        for axis in (ax.xaxis, ax.yaxis):
            lo, hi = sorted(axis.get_view_interval())
            for tick in axis.get_major_ticks() + axis.get_minor_ticks():
                loc = tick.get_loc()
                if loc is None or not lo - 1e-9 * abs(hi - lo) <= loc <= hi + 1e-9 * abs(hi - lo):
                    out |= {id(tick.label1), id(tick.label2)}
    return out


@pytest.mark.parametrize("name", F.FIGURES)
def test_every_text_is_at_least_7_pt_and_inside_the_figure(drawn, name):
    fig = drawn[name]
    renderer = fig.canvas.get_renderer()
    page = fig.bbox
    undrawn = _undrawn_tick_labels(fig)
    texts = [t for t in fig.findobj(matplotlib.text.Text)
             if t.get_visible() and t.get_text() and id(t) not in undrawn]
    assert len(texts) > 10
    for t in texts:
        assert t.get_fontsize() >= max(7.0, F.MIN_FONT_PT), (t.get_text(), t.get_fontsize())
        box = t.get_window_extent(renderer)
        assert box.x0 >= page.x0 - 0.5 and box.x1 <= page.x1 + 0.5, t.get_text()
        assert box.y0 >= page.y0 - 0.5 and box.y1 <= page.y1 + 0.5, t.get_text()
        assert "$" not in t.get_text()  # mathtext is off: a "$" would be drawn as is


@pytest.mark.parametrize("name", F.FIGURES)
def test_no_legend_covers_a_data_line(drawn, name):
    fig = drawn[name]
    renderer = fig.canvas.get_renderer()
    legends = list(fig.legends) + [ax.get_legend() for ax in fig.axes if ax.get_legend()]
    assert legends
    for ax in _data_axes(fig):
        points = np.vstack([_display_points(line, ax) for line in _data_lines(ax)])
        assert len(points) > 100
        for legend in legends:
            box = legend.get_window_extent(renderer)
            inside = ((points[:, 0] > box.x0) & (points[:, 0] < box.x1)
                      & (points[:, 1] > box.y0) & (points[:, 1] < box.y1))
            assert not inside.any(), f"a legend of {name} covers a line at {points[inside][0]}"


@pytest.mark.parametrize("name", F.FIGURES)
def test_greyscale_print_keeps_the_curves_apart(drawn, name):
    """Within each axes, two lines whose grey levels are within 0.1 differ in dash pattern or
    marker; and the three body axes' colours are themselves 0.1 apart in grey."""
    lum = [F.luminance(s["color"]) for s in F.AXIS_STYLE]
    assert min(abs(a - b) for i, a in enumerate(lum) for b in lum[i + 1:]) >= 0.1
    for ax in _data_axes(drawn[name]):
        lines = _data_lines(ax)
        for i, a in enumerate(lines):
            for b in lines[i + 1:]:
                if abs(F.luminance(a.get_color()) - F.luminance(b.get_color())) < 0.1:
                    assert _style(a) != _style(b), (name, a.get_label(), b.get_label())


def test_no_figure_repeats_another(drawn):
    """No panel draws the same set of curves as a panel of another figure (Fig. 3 shows the
    delayed run beside the baseline and the differences, not the baseline's panels again)."""
    def curves(ax):
        return frozenset(np.round(np.nan_to_num(line.get_ydata()), 9).tobytes()
                         for line in _data_lines(ax))
    seen = {}
    for name, fig in drawn.items():
        for ax in _data_axes(fig):
            c = curves(ax)
            assert c not in seen or seen[c] == name, (name, seen.get(c))
            seen[c] = name


def test_fig1a_draws_the_trajectories_on_their_own_range_and_writes_the_tube(drawn, runs):
    fig = drawn["fig1a_tube_states"]
    X = runs["tube_random"].states()
    for ax, (sl, _, scale, unit) in zip(_data_axes(fig), F._PANELS):
        lo, hi = ax.get_ylim()
        x = X[:, sl] * scale
        assert lo <= np.nanmin(x) and np.nanmax(x) <= hi
        assert hi - lo <= 1.3 * (np.nanmax(x) - np.nanmin(x))  # the tube does not set the range
        note = ax.texts[1].get_text()
        assert f"±{E_HALF[sl][0] * scale:.3g} {unit}" in note and "off scale" in note
        t = [line.get_xdata() for line in _data_lines(ax)]
        assert all(np.nanmax(x) <= ax.get_xlim()[1] for x in t)
        assert ax.get_xlim() == (0.0, float(runs["tube_random"].frame["time"].iloc[-1]))


def test_fig1b_names_every_line_and_floors_the_log_axis_at_the_data(drawn, runs):
    fig = drawn["fig1b_deviation_norms"]
    top, bot = _data_axes(fig)
    levels = {ax: sorted(round(float(np.asarray(line.get_ydata())[0]), 4) for line in ax.lines
                         if len(set(np.asarray(line.get_ydata()))) == 1) for ax in (top, bot)}
    # the certified bound is the 2-norm of E's half-widths on p (m) and on Θ (deg)
    assert round(np.linalg.norm(E_HALF[:3]), 4) in levels[top] and 3.0668 in levels[top]
    assert round(np.degrees(np.linalg.norm(E_HALF[6:9])), 4) in levels[bot]
    assert "(m)" in top.get_ylabel() and "(deg)" in bot.get_ylabel()
    # every line drawn (the entry time included) has a legend entry of its colour and style
    legend = [(h.get_color(), _style(h)) for h in fig.legends[0].legend_handles]
    for ax in (top, bot):
        for line in _data_lines(ax):
            assert (line.get_color(), _style(line)) in legend, line.get_label()
        floor = ax.get_ylim()[0]
        smallest = min(np.nanmin(np.where(y > 0, y, np.nan)) for y in
                       (np.asarray(line.get_ydata(), float) for line in _data_lines(ax)))
        assert floor <= smallest < 10 * floor  # the decade below the smallest value drawn


def test_fig_inputs_draws_in_range_bounds_and_writes_the_others(drawn, runs):
    force, torque = _data_axes(drawn["fig_inputs_tube"])
    # synthetic tube: the tightened bounds are half the true ones (±10 N, ±2.5 N·m)
    U = runs["tube_random"].frame[["u_tx", "u_ty", "u_tz"]].to_numpy()[:-1]
    assert np.nanmax(np.abs(U)) < 0.2  # a 0.1 N·m signal: the ±5 N·m box would flatten it
    lo, hi = torque.get_ylim()
    assert hi - lo < 1.0
    assert "true ±5 N·m" in torque.texts[1].get_text() and "tightened ±2.5 N·m" in torque.texts[1].get_text()
    assert "true ±20 N" in force.texts[1].get_text()
    for ax in (force, torque):  # every step spans the run, as the states of Fig. 1a
        assert ax.get_xlim() == (0.0, 300.0)


def test_certificate_figure_is_linear_with_reader_names_and_a_detail_window(drawn):
    fig = drawn["fig_certificates_2d"]
    axes = _data_axes(fig)
    assert len(axes) == 4 and all(ax.get_xscale() == ax.get_yscale() == "linear" for ax in axes)
    labels = {line.get_label(): _style(line)[0][0] for line in axes[0].lines}
    assert labels == {"LMI ellipsoid, min. volume (proved)": "-",
                      "mRPI outer approximation (proved)": "-",
                      "paper's Lyapunov ellipsoid (refuted)": "--",
                      "box of the tube radius (refuted)": "--", "custom (not proved)": "--"}
    # (p_x, v_x): the overview spans the 200 m ellipsoid; the detail is the small sets' box
    full, detail = axes[0].get_xlim()[1], axes[1].get_xlim()[1]
    assert full == pytest.approx(1.08 * 200.0) and detail == pytest.approx(1.15 * 1.45)
    # (roll, ω_x): the tube-radius box (83°) sets the overview, the detail leaves it out
    assert axes[2].get_xlim()[1] == pytest.approx(1.08 * np.degrees(1.45))
    assert axes[3].get_ylim()[1] < np.degrees(1.45) / 3
    # every outline point lies on its set's boundary (support points) — the ellipse is smooth
    for line in axes[1].lines[:1]:
        P = np.asarray(line.get_xydata())
        Q = np.array([[4.0e4, -0.8 * 600.0], [-0.8 * 600.0, 9.0]])
        r = np.einsum("ij,jk,ik->i", P, np.linalg.inv(Q), P)
        assert np.allclose(r, 1.0)


def test_detail_window_takes_the_bounding_box_of_the_small_sets():
    ext = np.array([[200.0, 6.0], [0.3, 6.6], [6.6, 0.14]])
    # small: the last two (0.3 ≤ 200/8, 0.14 ≤ 6.6/8); window 1.15 × (6.6, 6.6), y capped at 1.08 × 6.6
    assert F.detail_window(ext) == pytest.approx([1.15 * 6.6, 1.08 * 6.6])
    assert F.detail_window(np.array([[1.0, 1.0], [0.9, 0.8]])) is None  # no small set
    assert F.detail_window(np.array([[1.0, 1.0], [0.1, 0.9]])) == pytest.approx([0.115, 1.035])
    assert F.detail_window(np.array([[1.0, 1.0], [0.1, 1.0]])) == pytest.approx([0.115, 1.08])
    with pytest.raises(ValueError, match="extents"):
        F.detail_window(np.array([1.0, 2.0]))


def test_fig3_shows_the_delay_beside_the_baseline_and_the_rad_axis_of_the_paper(drawn, runs):
    fig = drawn["fig3_nominal_delay2"]
    att, rate, dp, dv = _data_axes(fig)
    assert len(_data_lines(att)) == 6  # three axes, delayed and baseline
    sec = att.child_axes[0]
    assert "(rad)" in sec.get_ylabel()
    d, b = runs["nominal_delay"].states(), runs["baseline"].states()
    assert np.allclose(np.sort([np.nanmax(np.abs(line.get_ydata())) for line in _data_lines(dp)]),
                       np.sort(np.nanmax(np.abs(d - b)[:, :3], axis=0)))


def test_luminance_is_the_bt601_grey_level():
    assert F.luminance("white") == pytest.approx(1.0) and F.luminance("black") == 0.0
    assert F.luminance("#0072B2") == pytest.approx((0.587 * 0x72 + 0.114 * 0xB2) / 255)


def test_figures_are_byte_identical_when_redrawn_and_carry_no_timestamp(tmp_path, runs, monkeypatch):
    from PIL import Image

    monkeypatch.setattr(F, "DPI", 100)  # the same code path as 300 dpi, at a ninth of the pixels
    a = F.save(F.fig_inputs(runs["tube_random"]), tmp_path / "a", "f")
    b = F.save(F.fig_inputs(runs["tube_random"]), tmp_path / "b", "f")
    assert [p.read_bytes() for p in a] == [p.read_bytes() for p in b]
    with Image.open(a[0]) as im:
        assert im.size == (round(F.DOUBLE * F.DPI), round(2.6 * F.DPI))
        assert im.info["dpi"] == pytest.approx((F.DPI, F.DPI), abs=0.01)
        assert set(im.info) == {"dpi"}  # no text chunk (software, time)
    pdf = a[1].read_bytes()
    assert b"CreationDate" not in pdf and b"ModDate" not in pdf and b"Producer" not in pdf
    import re  # Unicode text only: one typeface (no mathtext italics, no bold)
    assert {m.split(b"+")[-1] for m in re.findall(rb"/BaseFont /([A-Za-z0-9+-]+)", pdf)} == {b"DejaVuSans"}


def test_write_figure_skips_the_certificate_figure_without_sets(tmp_path):
    assert F.write_figure(F.FIGURES[5], {}, tmp_path, certificates=[]) == []
    assert F.write_figure(F.FIGURES[5], {}, tmp_path, certificates=_certificates()[-1:]) == []
    with pytest.raises(ValueError, match="unknown figure"):
        F.write_figure("fig9", {}, tmp_path)


@pytest.mark.slow
def test_paper_figures_are_written(reproduced):
    """``write_paper_figures`` (the shared run draws its figures in turn, without the pool)
    writes every figure of ``FIGURES`` as PNG and PDF, and nothing else."""
    from workbench.paper.figures import FIGURES

    where, _, _ = reproduced
    written = {p.name for p in where.iterdir() if p.suffix in (".png", ".pdf")}
    assert written == {f"{stem}.{ext}" for stem in FIGURES for ext in ("png", "pdf")}
    for name in written:
        head = (where / name).read_bytes()[:8]
        assert head.startswith(b"\x89PNG") if name.endswith(".png") else head.startswith(b"%PDF")


def _reproduce_into(out_dir, workers: int | None = None):
    """One 6-step ``reproduce`` (ablation and re-linearisation included) into ``out_dir``:
    (exit code, the JSON document it printed). ``workers``: the size of its process pool
    (``WORKBENCH_REPRODUCE_WORKERS``; 0 runs every part in turn in this process)."""
    import io
    import json
    import os

    from workbench.paper.reproduce import reproduce

    saved = os.environ.get("WORKBENCH_REPRODUCE_WORKERS")
    if workers is not None:
        os.environ["WORKBENCH_REPRODUCE_WORKERS"] = str(workers)
    try:
        out = io.StringIO()
        code = reproduce(Scenario(sim_steps=6), out_dir=out_dir, fmt="json", stream=out,
                         progress=False)
    finally:
        if saved is None:
            os.environ.pop("WORKBENCH_REPRODUCE_WORKERS", None)
        else:
            os.environ["WORKBENCH_REPRODUCE_WORKERS"] = saved
    return code, json.loads(out.getvalue())


@pytest.fixture(scope="module")
def reproduced(once, session_dir):
    """(directory, exit code, JSON document) of one reproduce run, shared by the session; it
    runs without a pool, so its figures come from ``write_paper_figures`` in this process."""
    where = session_dir / "reproduce_6_steps"
    code, doc = once("reproduce_6_steps", lambda: _reproduce_into(where, workers=0))
    return where, code, doc


@pytest.mark.slow  # the shared run computes the real certificates: ~11 s once per session
def test_reproduce_writes_figures_and_machine_readable_tables(reproduced):
    where, code, doc = reproduced
    assert any(k.startswith("Table III") for k in doc)
    table3 = next(v for k, v in doc.items() if k.startswith("Table III"))
    assert table3[0]["paper nominal"] == 0.0306
    for stem in ("fig1a_tube_states", "fig1b_deviation_norms", "fig2_baseline", "fig3_nominal_delay2",
                 "fig_inputs_tube", "fig_certificates_2d"):
        assert (where / f"{stem}.png").read_bytes()[:8].startswith(b"\x89PNG")
        assert (where / f"{stem}.pdf").read_bytes()[:8].startswith(b"%PDF")
    failed = next(r["value"] for r in doc["Run"] if r["item"] == "failed parts")
    assert code == (0 if failed == "none" else 1)


@pytest.mark.slow  # a second reproduce run beside the shared one
def test_reproduce_reruns_are_byte_identical_and_timings_stay_out(reproduced, tmp_path):
    """A rerun in another directory (and, under xdist, often another process), with the
    figures drawn by a process pool this time, writes the same bytes as the shared in-turn run."""
    import json

    import pandas as pd

    from workbench.paper.reproduce import ARTIFACTS, TIMING_COLUMNS, VOLATILE

    where, _, _ = reproduced

    def files(d):
        """Every non-volatile file's bytes (no file names the directory it was written to)."""
        return {p.name: p.read_bytes() for p in d.iterdir() if p.name not in VOLATILE}

    _reproduce_into(tmp_path, workers=2)
    assert files(tmp_path) == files(where)
    for name in ARTIFACTS + VOLATILE:
        assert (tmp_path / name).exists(), name
    metrics = pd.read_csv(tmp_path / "all_metrics_per_case.csv")
    assert not set(TIMING_COLUMNS) & set(metrics.columns)
    assert "solve_time" not in pd.read_parquet(tmp_path / "trajectories.parquet").columns
    manifest = json.loads((tmp_path / "manifest.json").read_text())
    assert {"numpy", "scipy", "cvxpy", "clarabel", "fonttools"} <= set(manifest["packages"])
    assert manifest["blas_threads"] == 1
    assert "git_commit" not in manifest  # volatile: it lives in provenance.json
    assert "git_commit" in json.loads((tmp_path / "provenance.json").read_text())
    assert "fig1a_tube_states.pdf" in manifest["files"]


def test_reproduce_runs_blas_on_one_thread_whatever_the_caller_set(monkeypatch, tmp_path):
    """The last digits of a threaded BLAS product depend on the split (unpinned, two OpenBLAS
    threads moved the Tube-MPC run's states by ~1e-14 and a PNG's pixels), so ``reproduce`` pins
    every BLAS library to ``BLAS_THREADS`` while it runs, and gives the caller's setting back."""
    from threadpoolctl import threadpool_info, threadpool_limits

    from workbench.paper import reproduce as rp

    seen = []
    monkeypatch.setattr(rp, "_reproduce", lambda *a, **k: seen.append(
        [i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"]) or 0)
    with threadpool_limits(limits=2, user_api="blas"):
        outside = [i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"]
        assert rp.reproduce(Scenario(), tmp_path, progress=False) == 0
        assert [i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"] == outside
    assert rp.BLAS_THREADS == 1 and seen == [[1] * len(outside)] and outside


def _embedded_fonts(pdf: bytes) -> list:
    """Every TrueType font program (FontFile2 stream) embedded in a matplotlib PDF."""
    import io
    import re
    import zlib

    from fontTools.ttLib import TTFont

    fonts = []
    for ref in re.findall(rb"/FontFile2 (\d+) 0 R", pdf):
        obj = pdf.index(b"\n%s 0 obj" % ref)
        start = pdf.index(b"stream\n", obj) + len(b"stream\n")
        fonts.append(TTFont(io.BytesIO(zlib.decompressobj().decompress(pdf[start:]))))
    return fonts


@pytest.mark.slow
def test_pdf_fonts_keep_every_glyph_and_metric_without_layout_tables(tmp_path):
    """``save`` embeds each font without the tables a PDF cannot use, and with the very glyph
    outlines, advance widths and character map that matplotlib's own subsetting embeds; the
    glyphs it leaves out are those only the layout tables reach (e.g. the pieces of a tall
    parenthesis that the MATH table lists), none a character maps to."""
    import matplotlib.pyplot as plt

    from workbench.paper.figures import LAYOUT_TABLES, METADATA, paper_style, save

    def figure():
        fig, ax = plt.subplots(figsize=(3.5, 2.0), layout="constrained")
        ax.plot([0, 1], [0, 1], label=r"$\omega_x$, $\Theta$")
        ax.set_xlabel("attitude $\\Theta$ (deg), ‖p − p_ref‖₂")
        ax.legend()
        return fig

    # Both figures are built outside paper_style, so their texts keep mathtext (the paper's
    # figures turn it off) and the PDFs embed math fonts as well as the text font.
    lean = _embedded_fonts(save(figure(), tmp_path, "lean")[1].read_bytes())
    fig = figure()
    with paper_style():
        fig.savefig(tmp_path / "full.pdf", metadata=METADATA["pdf"])
    plt.close(fig)
    full = _embedded_fonts((tmp_path / "full.pdf").read_bytes())
    assert len(lean) == len(full) >= 2  # text and math fonts
    assert any("GPOS" in f for f in full)  # matplotlib's default keeps the layout tables
    for a, b in zip(lean, full):
        assert not any(tag in a for tag in LAYOUT_TABLES)
        assert a.getBestCmap() == b.getBestCmap()
        assert set(a.getGlyphOrder()) <= set(b.getGlyphOrder())
        assert not set(b.getGlyphOrder()) - set(a.getGlyphOrder()) & set(b.getBestCmap().values())
        glyf_a, glyf_b = a["glyf"], b["glyf"]
        for name in a.getGlyphOrder():
            assert a["hmtx"][name] == b["hmtx"][name], name
            assert glyf_a[name].compile(glyf_a) == glyf_b[name].compile(glyf_b), name


def test_the_checks_catch_a_legend_on_the_data_and_curves_told_apart_by_colour_only():
    """The helpers above fail the figures they are meant to fail."""
    with F.paper_style():
        fig, ax = plt.subplots(figsize=(F.SINGLE, 2.0))
        t = np.linspace(0.0, 1.0, 50)
        ax.plot(t, t, color="#0072B2", label="a")
        ax.plot(t, 1 - t, color="#D55E00", label="b")  # grey levels 0.34 and 0.47: apart
        ax.plot(t, 0.5 + 0 * t, color="#009E73", label="c")  # 0.42: within 0.1 of both
        legend = ax.legend(loc="center")
        fig.set_dpi(72)
        fig.canvas.draw()
    box = legend.get_window_extent(fig.canvas.get_renderer())
    covered = [((P[:, 0] > box.x0) & (P[:, 0] < box.x1) & (P[:, 1] > box.y0) & (P[:, 1] < box.y1)).any()
               for P in (_display_points(line, ax) for line in _data_lines(ax))]
    assert all(covered)  # the centred legend sits on all three lines, the flat one included
    a, b, c = _data_lines(ax)
    assert _style(a) == _style(c) and abs(F.luminance(a.get_color()) - F.luminance(c.get_color())) < 0.1
    plt.close(fig)


def test_every_figure_has_a_caption_naming_its_files_and_panels():
    assert list(F.CAPTIONS) == list(F.FIGURES)
    for stem, caption in F.CAPTIONS.items():
        assert f"`{stem}.{{png,pdf}}`" in caption
        assert "(single column)" in caption or "(double column)" in caption
        assert "$" not in caption and "verified RPI" not in caption
