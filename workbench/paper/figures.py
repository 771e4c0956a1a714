"""Paper-sized equivalents of the paper's Figures 1a, 1b, 2 and 3, and two figures it lacks.

Every figure is sized for an IEEE page, one column (``SINGLE`` = 3.5 in) or two (``DOUBLE`` =
7.16 in) wide, with every font at least ``MIN_FONT_PT`` = 8 pt at that size (``STYLE``), written
at 300 dpi as PNG and as vector PDF with no timestamp in either file (``save``), so that
rerunning ``workbench reproduce`` on the machine that wrote them leaves the committed files
byte-identical (elsewhere round-off may move pixels: ``reproduce --check`` compares them by RMS).
No title is drawn into an image (the captions live in ``paper_figures/README.md``); each panel
carries a tag (a), (b), … and every legend sits outside the data, below the panels. Angles are
in degrees, rates in deg/s; every axis names its quantity and unit.

Curves never differ by colour alone, so a greyscale print keeps them apart: the body axes x, y,
z (p_x, v_x, roll, ω_x; …) are black, blue and orange, whose luminances (0, 0.34, 0.64) stay
apart in grey, and carry circle, square and triangle markers (``AXIS_STYLE``); a second run or
a bound differs by its line style. Where the paper states how its figure is laid out or in
which unit, the figure here uses the same (translation left, rotation right; Fig. 3's attitude
in rad on a second axis), so that the two can be set side by side.

fig1a         Tube-MPC under random delay: p, Θ (top) and v, ω (bottom), translation left and
              rotation right as in the paper; the nominal x_nom dashed; the y-range is the
              trajectories', and the tube's half-widths on each quantity are written above its
              panel (they exceed the excursions: the band would fill the panel; Fig. 1b
              compares the deviations with E as norms).
fig1b         Deviation norms against the bounds, one panel per unit: the Euclidean norms
              ‖p − p_ref‖₂, ‖p − p_nom‖₂ (m) with the paper's heuristic radius 3.0668 and the
              certified bound max_{e∈E} ‖e_p‖₂ ≤ ‖half-widths of E on p‖₂; the same for Θ (deg);
              the entry time; a log axis whose floor is the decade below the smallest value drawn.
fig2          Delay-free nominal MPC (the baseline), the layout of fig1a.
fig3          What fig2 does not show: nominal MPC under the constant two-step delay beside the
              baseline in the same axes (attitude and rate), and the delay's effect on the
              translation as the differences p − p_base and v − v_base.
fig_inputs    Applied forces (N) and torques (N·m) of the Tube-MPC case, each panel on its own
              range; a bound inside that range is drawn, one outside it is written above the panel.
fig_certificates  Every certificate's set projected onto the (p_x, v_x) and (roll, ω_x) planes
              on linear axes: all sets (left) and a detail window on the small ones (right);
              proved sets solid and shaded, the others dashed.
"""

from __future__ import annotations

import contextlib
import io
from pathlib import Path
from typing import Any, Sequence

import matplotlib

matplotlib.use("Agg", force=False)  # headless unless a backend was chosen explicitly
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from fontTools import subset  # noqa: E402  (matplotlib's own dependency)
from PIL import Image  # noqa: E402  (matplotlib's own dependency)
from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: E402
from matplotlib.colors import to_rgb  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402
from matplotlib.patches import Patch, Rectangle  # noqa: E402
from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter  # noqa: E402

from ..outputs import atomic_write  # noqa: E402
from . import paper_values  # noqa: E402
from .simulate import SimResult  # noqa: E402
from ..spacecraft.state import ATT, INPUT_NAMES, POS, RATE, VEL  # noqa: E402

DEG = 180.0 / np.pi
#: IEEE column widths (in): one column and the full text width of two.
SINGLE, DOUBLE = 3.5, 7.16
DPI = 300
#: Smallest font (pt) anywhere in a figure at its print size.
MIN_FONT_PT = 8.0
STYLE = {
    "font.size": 8, "axes.labelsize": 8, "axes.titlesize": 8, "legend.fontsize": 8,
    "xtick.labelsize": 8, "ytick.labelsize": 8, "figure.titlesize": 8,
    "lines.linewidth": 1.0, "lines.markersize": 3.2, "axes.linewidth": 0.6, "grid.linewidth": 0.4,
    "legend.handlelength": 2.6, "legend.columnspacing": 1.2, "legend.borderaxespad": 0.3,
    "legend.frameon": False, "axes.xmargin": 0.0,
    "figure.autolayout": False, "figure.constrained_layout.use": False,  # see ``save``
    # Unicode text only, no mathtext: one embedded font per PDF instead of five, and no math
    # parser (together about half of a figure's drawing time); a "$" is then drawn as is.
    "text.parse_math": False,
    "pdf.fonttype": 42,  # TrueType: text stays text in the PDF
    "svg.hashsalt": "workbench",  # deterministic SVG ids, should anyone save an SVG
    "path.simplify": False,
}
#: Metadata that would make reruns differ (timestamps, library versions) is left out.
METADATA = {"png": {"Software": None},
            "pdf": {"CreationDate": None, "ModDate": None, "Producer": None, "Creator": None}}

#: Line colour and marker of the body axes x, y, z (p_x, v_x, roll, ω_x; …): luminances 0,
#: 0.34 and 0.64 (``luminance``), so the three stay apart in grey, and a marker each besides.
AXIS_STYLE = ({"color": "#000000", "marker": "o"}, {"color": "#0072B2", "marker": "s"},
              {"color": "#E69F00", "marker": "^"})
#: Markers per curve (spread evenly, staggered between the axes so that none coincide).
MARKERS_PER_CURVE = 9
#: Colour, marker of each certificate set, in the order drawn (Okabe–Ito colours).
SET_STYLE = (("#000000", "o"), ("#0072B2", "s"), ("#D55E00", "^"), ("#009E73", "D"),
             ("#CC79A7", "v"), ("#E69F00", "P"), ("#56B4E9", "X"))
#: What a reader calls each certificate (``workbench.certificates.CERTIFICATE_NAMES``).
SET_NAMES = {"box-iteration": "box fixed-point iteration",
             "lyapunov-paper": "paper's Lyapunov ellipsoid",
             "lyapunov-covariance": "Lyapunov ellipsoid, covariance form",
             "lmi-trace": "LMI ellipsoid, min. trace",
             "lmi-logdet": "LMI ellipsoid, min. volume",
             "mrpi-eps": "mRPI outer approximation",
             "tube-radius": "box of the tube radius"}
_GREY = "#808080"
_NOMINAL = {"color": _GREY, "ls": (0, (4, 2)), "lw": 0.9}
_AXIS_NAMES = ("x axis; roll φ", "y axis; pitch θ", "z axis; yaw ψ")
#: (state slice, y label, factor to display units, unit) of the four state panels, row by row:
#: translation left and rotation right, as the paper's Fig. 1a.
_PANELS = ((POS, "position p (m)", 1.0, "m"), (ATT, "attitude Θ (deg)", DEG, "deg"),
           (VEL, "velocity v (m/s)", 1.0, "m/s"), (RATE, "rate ω (deg/s)", DEG, "deg/s"))
_TAGS = "abcdefgh"


def luminance(color: Any) -> float:
    """Grey level 0.299 R + 0.587 G + 0.114 B (ITU-R BT.601, as PIL's "L" mode) of a colour."""
    r, g, b = to_rgb(color)
    return 0.299 * r + 0.587 * g + 0.114 * b


@contextlib.contextmanager
def paper_style():
    """rcParams of every figure here (fonts ≥ 8 pt, thin lines, deterministic output)."""
    with plt.rc_context(STYLE):
        yield


def _tag(ax, i: int, note: str = "") -> None:
    """Panel tag (a), (b), … above the axes' left corner; ``note`` above its right corner."""
    ax.text(0.0, 1.015, f"({_TAGS[i]})", transform=ax.transAxes, ha="left", va="bottom")
    if note:
        ax.text(1.0, 1.015, note, transform=ax.transAxes, ha="right", va="bottom")


def _markevery(n: int, i: int) -> tuple[int, int]:
    """Marker positions of curve ``i`` (of 3) among ``n`` samples: evenly spaced, staggered."""
    step = max(1, n // MARKERS_PER_CURVE)
    return (step // 3 * i + step // 6, step)


def _three(ax, t: np.ndarray, Y: np.ndarray, *, ls: Any = "-", markers: bool = True,
           step: bool = False, lw: float | None = None) -> None:
    """The three body-axis components of Y (columns) against t in ``AXIS_STYLE``."""
    for i in range(3):
        style = dict(color=AXIS_STYLE[i]["color"], ls=ls)
        if lw is not None:
            style["lw"] = lw
        if markers:
            style.update(marker=AXIS_STYLE[i]["marker"], markevery=_markevery(len(t), i))
        if step:
            style["drawstyle"] = "steps-post"
        ax.plot(t, Y[:, i], **style)


def _axis_handles(markers: bool = True) -> list[Line2D]:
    return [Line2D([], [], color=s["color"], marker=s["marker"] if markers else None, label=name)
            for s, name in zip(AXIS_STYLE, _AXIS_NAMES)]


def _time_axis(ax, t: np.ndarray, label: bool) -> None:
    ax.set_xlim(float(t[0]), float(t[-1]))
    ax.grid(alpha=0.3)
    if label:
        ax.set_xlabel("time t (s)")


def _fmt(v: float) -> str:
    return f"{v:.3g}"


def _half_widths(h: np.ndarray, unit: str) -> str:
    """'±63.9 m' when the three half-widths agree to 3 digits, else '±(a, b, c) m'."""
    parts = [_fmt(v) for v in h]
    return f"±{parts[0]} {unit}" if len(set(parts)) == 1 else f"±({', '.join(parts)}) {unit}"


def _state_figure(r: SimResult, *, nominal: bool = False, band: np.ndarray | None = None) -> plt.Figure:
    """2×2 panels p, Θ / v, ω of one run; the nominal dashed; the tube's half-widths as text."""
    t = r.frame["time"].to_numpy()
    X = r.states()
    fig, axes = plt.subplots(2, 2, figsize=(DOUBLE, 4.3), sharex=True, layout="constrained")
    if nominal:
        Xn = r.states("nom_")
        keep = np.all(np.isfinite(Xn), axis=1)  # x_nom is not defined after the last step
    for k, (ax, (sl, ylabel, scale, unit)) in enumerate(zip(axes.ravel(), _PANELS)):
        _three(ax, t, X[:, sl] * scale)
        if nominal:
            # The three nominal components are one curve family (one artist, NaN-separated):
            # each is told apart by the solid curve it follows.
            xs = np.concatenate([np.append(t[keep], np.nan)] * 3)
            ys = np.concatenate([np.append(Xn[keep, sl][:, i] * scale, np.nan) for i in range(3)])
            ax.plot(xs, ys, **_NOMINAL)
        note = ""
        if band is not None:
            h = np.asarray(band)[sl] * scale
            note = f"tube E: {_half_widths(h, unit)}"
            lo, hi = ax.get_ylim()
            if np.max(h) > 0.5 * (hi - lo):
                note += " (off scale)"
        _tag(ax, k, note)
        ax.set_ylabel(ylabel)
        _time_axis(ax, t, label=k >= 2)
    handles = _axis_handles()
    if nominal:
        handles.append(Line2D([], [], label="nominal xₙₒₘ", **_NOMINAL))
    fig.legend(handles=handles, loc="outside lower center", ncol=len(handles))
    return fig


def fig1a(tube: SimResult, E: Any = None) -> plt.Figure:
    """Tube-MPC, random delay: states and the nominal; the half-widths of the tube (E or the
    run's own tube set) written above each panel."""
    if E is None and tube.tube is not None:
        E = tube.tube.E
    band = np.asarray(E.extents()) if E is not None else None
    with paper_style():
        return _state_figure(tube, nominal=True, band=band)


def position_bound(E: Any) -> float:
    """An upper bound on max_{e ∈ E} ‖e_p‖₂: the 2-norm of E's half-widths on p (m)."""
    return float(np.linalg.norm(np.asarray(E.extents())[POS]))


def attitude_bound(E: Any) -> float:
    """An upper bound on max_{e ∈ E} ‖e_Θ‖₂: the 2-norm of E's half-widths on Θ (rad)."""
    return float(np.linalg.norm(np.asarray(E.extents())[ATT]))


def _log_limits(values: Sequence[Any]) -> tuple[float, float]:
    """The floor is the decade below the smallest positive finite value drawn (zeros cannot be
    drawn on a log axis), the top 1.6 × the largest (room for the highest line)."""
    v = np.concatenate([np.ravel(np.asarray(x, float)) for x in values])
    v = v[np.isfinite(v) & (v > 0)]
    if v.size == 0:
        return 0.1, 10.0
    return float(10.0 ** np.floor(np.log10(v.min()))), float(1.6 * v.max())


_SUPERSCRIPT = str.maketrans("-0123456789", "⁻⁰¹²³⁴⁵⁶⁷⁸⁹")


def _decade(v: float, _pos: Any = None) -> str:
    """A log-axis tick label 10ⁿ in Unicode (no mathtext: ``STYLE`` turns it off)."""
    return "10" + str(int(round(np.log10(v)))).translate(_SUPERSCRIPT) if v > 0 else ""


def fig1b(tube: SimResult, E: Any = None, radius: float = paper_values.TUBE_RADIUS) -> plt.Figure:
    """Euclidean deviation norms and their bounds: position (m) on top, attitude (deg) below.

    The deviation from the nominal is 0 at t = 0 for the rigid tube (it starts on it) and is
    not drawn there (log axis); every line, the entry time included, is named in the legend.
    """
    t = tube.frame["time"].to_numpy()
    X, Xn = tube.states(), tube.states("nom_")
    x_ref = np.array(tube.scenario.x_ref)
    e = X[:-1] - Xn[:-1]
    entry = tube.metrics.get("entry_time", float("nan"))
    with paper_style():
        fig, (top, bot) = plt.subplots(2, 1, figsize=(SINGLE, 4.9), sharex=True,
                                       layout="constrained")
        handles = []
        for k, (ax, sl, scale, sym, unit, colour, bound) in enumerate((
                (top, POS, 1.0, "p", "m", AXIS_STYLE[1]["color"],
                 position_bound(E) if E is not None else None),
                (bot, ATT, DEG, "Θ", "deg", AXIS_STYLE[2]["color"],
                 attitude_bound(E) * DEG if E is not None else None))):
            d_ref = np.linalg.norm((X - x_ref)[:, sl], axis=1) * scale
            d_nom = np.linalg.norm(e[:, sl], axis=1) * scale
            d_nom = np.where(d_nom > 0, d_nom, np.nan)
            handles += ax.plot(t, d_ref, color=colour, label=f"‖{sym} − {sym}ᵣ‖₂, to the reference ({unit})")
            handles += ax.plot(t[:-1], d_nom, color=colour, ls=":", lw=1.3,
                               label=f"‖{sym} − {sym}ₙₒₘ‖₂, to the nominal ({unit})")
            levels = [d_ref, d_nom]
            if k == 0:
                handles.append(ax.axhline(radius, color="#D55E00", ls="--", lw=0.9,
                                          label=f"paper's tube radius {radius:g} m"))
                levels.append([radius])
            if bound is not None:
                handles.append(ax.axhline(bound, color="#000000", ls="-.", lw=0.9,
                                          label=f"certified bound on ‖{sym} − {sym}ₙₒₘ‖₂: "
                                                f"{_fmt(bound)} {unit}"))
                levels.append([bound])
            ax.set_yscale("log")
            ax.set_ylim(*_log_limits(levels))
            ax.yaxis.set_major_locator(LogLocator(base=10.0, numticks=12))
            ax.yaxis.set_major_formatter(FuncFormatter(_decade))
            ax.yaxis.set_minor_formatter(NullFormatter())
            ax.grid(alpha=0.3, which="major")
            _time_axis(ax, t, label=k == 1)
            _tag(ax, k)
        if np.isfinite(entry):
            handles.append(top.axvline(entry, color=_GREY, lw=0.8, ls=(0, (1, 1.5)),
                                       label=f"entry time {entry:g} s (paper: ≈ 200 s)"))
        top.set_ylabel("position deviation (m)")
        bot.set_ylabel("attitude deviation (deg)")
        fig.legend(handles=handles, loc="outside lower center", ncol=1)
        return fig


def fig2(baseline: SimResult) -> plt.Figure:
    """Delay-free nominal MPC (the baseline), the layout of Fig. 1a."""
    with paper_style():
        return _state_figure(baseline)


def fig3(delayed: SimResult, baseline: SimResult | None = None) -> plt.Figure:
    """Nominal MPC under the constant delay beside the baseline: attitude and rate of both runs
    in the same axes (attitude in deg, and in rad on the right as in the paper's Fig. 3), and
    the translation differences p − p_base, v − v_base (what Fig. 2 does not show). Without a
    baseline only the delayed run's attitude and rate are drawn."""
    t = delayed.frame["time"].to_numpy()
    X = delayed.states()
    B = None
    if baseline is not None:
        tb = baseline.frame["time"].to_numpy()
        if tb.shape != t.shape or np.any(tb != t):
            raise ValueError("fig3: baseline must be sampled at the delayed run's times")
        B = baseline.states()
    rows = 2 if B is not None else 1
    with paper_style():
        fig, axes = plt.subplots(rows, 2, figsize=(DOUBLE, 2.2 * rows + 0.55), sharex=True,
                                 layout="constrained", squeeze=False)
        for k, (ax, (sl, ylabel, scale, _)) in enumerate(zip(axes[0], (_PANELS[1], _PANELS[3]))):
            _three(ax, t, X[:, sl] * scale)
            if B is not None:
                _three(ax, t, B[:, sl] * scale, ls=(0, (4, 2)), markers=False, lw=0.9)
            ax.set_ylabel(ylabel)
            _tag(ax, k)
            _time_axis(ax, t, label=rows == 1)
        rad = axes[0, 0].secondary_yaxis("right", functions=(np.deg2rad, np.rad2deg))
        rad.set_ylabel("attitude Θ (rad)")
        if B is not None:
            for k, (ax, (sl, _, scale, unit), name) in enumerate(zip(
                    axes[1], (_PANELS[0], _PANELS[2]), ("position difference Δp", "velocity difference Δv"))):
                _three(ax, t, (X - B)[:, sl] * scale)
                ax.set_ylabel(f"{name} ({unit})")
                _tag(ax, 2 + k, "delayed run − baseline")
                _time_axis(ax, t, label=True)
        handles = _axis_handles()
        handles.append(Line2D([], [], color="k", label="two-step delay"))
        if B is not None:
            handles.append(Line2D([], [], color="k", ls=(0, (4, 2)), lw=0.9,
                                  label="delay-free baseline"))
        fig.legend(handles=handles, loc="outside lower center", ncol=len(handles))
        return fig


def _pm(lo: float, hi: float, unit: str) -> str:
    """'±20 N' for a symmetric interval, else '[lo, hi] unit'."""
    return f"±{_fmt(hi)} {unit}" if np.isclose(-lo, hi) else f"[{_fmt(lo)}, {_fmt(hi)}] {unit}"


def fig_inputs(r: SimResult) -> plt.Figure:
    """Applied inputs against the true bounds (scenario) and the tightened ones (QP box).

    Each panel has the range of its own signals; a bound within 1.3× the largest |u| is drawn
    as a line (true solid grey, tightened dashed), one beyond it is written above the panel.
    The last input is held to the end of the run (a zero-order hold), so the steps span the
    same time axis as the states of Fig. 1a.
    """
    t = r.frame["time"].to_numpy()
    U = r.frame[["u_" + n for n in INPUT_NAMES]].to_numpy()[:-1]
    U = np.vstack([U, U[-1:]])  # the hold of the last step to the end of the run
    lo, hi = np.asarray(r.scenario.u_min), np.asarray(r.scenario.u_max)
    b = r.qp_bounds
    drawn: dict[str, Line2D] = {}
    with paper_style():
        fig, axes = plt.subplots(1, 2, figsize=(DOUBLE, 2.6), layout="constrained")
        for k, (ax, sl, ylabel, unit) in enumerate(((axes[0], slice(0, 3), "force F (N)", "N"),
                                                     (axes[1], slice(3, 6), "torque τ (N·m)", "N·m"))):
            _three(ax, t, U[:, sl], step=True)
            finite = np.abs(U[:, sl])[np.isfinite(U[:, sl])]
            reach = 1.3 * (float(finite.max()) if finite.size else 1.0)
            bounds = [("true", "true bound", float(lo[sl].min()), float(hi[sl].max()),
                       dict(color=_GREY, ls="-", lw=0.9))]
            if b is not None:
                t_lo, t_hi = float(np.max(b["u_min"][sl])), float(np.min(b["u_max"][sl]))
                if t_hi < hi[sl].max() - 1e-12 or t_lo > lo[sl].min() + 1e-12:
                    bounds.append(("tightened", "tightened bound U ⊖ KE", t_lo, t_hi,
                                   dict(color="#D55E00", ls="--", lw=0.9)))
            off = []
            for short, label, b_lo, b_hi, style in bounds:
                if max(abs(b_lo), abs(b_hi)) <= reach:
                    # upper and lower bound: one artist (one curve family, one legend entry)
                    ax.plot([0.0, 1.0, np.nan, 0.0, 1.0], [b_hi, b_hi, np.nan, b_lo, b_lo],
                            transform=ax.get_yaxis_transform(), **style)
                    drawn.setdefault(label, Line2D([], [], label=label, **style))
                else:
                    off.append(f"{short} {_pm(b_lo, b_hi, unit)}")
            _tag(ax, k, "off scale: " + ", ".join(off) if off else "")
            ax.set_ylabel(ylabel)
            _time_axis(ax, t, label=True)
        names = ("x: Fx, τx", "y: Fy, τy", "z: Fz, τz")
        handles = [Line2D([], [], color=s["color"], marker=s["marker"], label=n)
                   for s, n in zip(AXIS_STYLE, names)] + list(drawn.values())
        fig.legend(handles=handles, loc="outside lower center", ncol=len(handles))
        return fig


#: The two planes of ``fig_certificates``: (coordinate pair, axis labels, display scale).
PLANES = (((POS.start, VEL.start), ("x-position error (m)", "x-velocity error (m/s)"), 1.0),
          ((ATT.start, RATE.start), ("roll error (deg)", "roll-rate error (deg/s)"), DEG))
#: A set is "small" in a plane when one of its half-widths is at most this share of the largest
#: set's on that axis; the detail window is the bounding box of the small sets.
DETAIL_SHARE = 1.0 / 8.0
#: A detail window is drawn only when it magnifies by at least 1 / this share on some axis.
DETAIL_GAIN = 1.0 / 3.0
#: Boundary points per outline: evenly spaced directions in the panel's own scaled frame.
OUTLINE_POINTS = 144


def verdict(cert: Any) -> str:
    """A certificate's exact verdict ('proved', 'refuted', 'undecided'), or 'not proved' for an
    object that only says whether it is verified (``verified``)."""
    v = getattr(cert, "verdict", None)
    if v is not None:
        return v
    v = getattr(cert, "verified", False)
    return "proved" if v is True or v == "proved" else "not proved"


def set_label(cert: Any) -> str:
    """The legend entry of a certificate: its reader's name and its verdict."""
    return f"{SET_NAMES.get(cert.name, cert.name)} ({verdict(cert)})"


def detail_window(extents: np.ndarray) -> np.ndarray | None:
    """Half-widths (2,) of the detail window of one plane from every set's half-widths (n, 2),
    or None when no window would magnify by 1/``DETAIL_GAIN`` or more on either axis.

    Overview: 1.08 × the largest half-width per axis. Small sets: those with a half-width of at
    most ``DETAIL_SHARE`` of the largest on some axis; the window is 1.15 × their bounding box,
    never wider than the overview.
    """
    ext = np.asarray(extents, float)
    if ext.ndim != 2 or ext.shape[1] != 2 or not np.all(np.isfinite(ext)) or np.any(ext < 0):
        raise ValueError("detail_window: extents must be finite half-widths of shape (n, 2), "
                         f"got shape {ext.shape}")
    full = 1.08 * ext.max(axis=0)
    small = np.any(ext <= DETAIL_SHARE * ext.max(axis=0), axis=1)
    if not small.any() or small.all():
        return None
    win = np.minimum(1.15 * ext[small].max(axis=0), full)
    return win if np.any(win <= DETAIL_GAIN * full) else None


def _outline(S2: Any, scale: float, lim: np.ndarray) -> np.ndarray:
    """Closed boundary of the 2-D set S2 in display units (× scale), from support points in
    directions evenly spaced in the frame where the panel is square (display / lim): an
    ellipse as long as the panel is wide then keeps its points spread along its flanks."""
    ang = np.linspace(0.0, 2.0 * np.pi, OUTLINE_POINTS, endpoint=False)
    d = np.c_[np.cos(ang) * scale / lim[0], np.sin(ang) * scale / lim[1]]
    P = np.asarray(S2.support_point(d)) * scale
    return np.vstack([P, P[:1]])


def fig_certificates(certificates: Sequence[Any], disturbance: str = "",
                     k: int = OUTLINE_POINTS) -> plt.Figure:
    """Each certificate's set E projected onto two planes of the error e = x − x_nom.

    Proved sets are solid and shaded, the others (refuted or undecided: the paper's heuristic
    sets) dashed; each set has its own colour and marker. Axes are linear: one row per plane,
    all sets on the left and, where the sizes span more than a factor 1/``DETAIL_GAIN``, a
    detail window on the small ones on the right (``detail_window``; its frame is drawn dotted
    in the overview). ``k`` is kept for callers; the outlines have ``OUTLINE_POINTS`` points.
    """
    certs = [c for c in certificates if getattr(c, "set", None) is not None]
    if not certs:
        raise ValueError("fig_certificates: no certificate has a set to draw")
    planes = []
    for coords, _, scale in PLANES:
        S2 = [c.set.project(list(coords)) for c in certs]
        ext = np.array([np.asarray(c.set.extents())[list(coords)] * scale for c in certs])
        planes.append((S2, 1.08 * ext.max(axis=0), detail_window(ext)))
    ncols = 2 if any(w is not None for _, _, w in planes) else 1
    styles = []
    for j, c in enumerate(certs):
        colour, marker = SET_STYLE[j % len(SET_STYLE)]
        proved = verdict(c) == "proved"
        styles.append(dict(color=colour, marker=marker, ls="-" if proved else (0, (4, 2)),
                           lw=1.1 if proved else 1.0, label=set_label(c)))
    with paper_style():
        fig, axes = plt.subplots(2, ncols, figsize=(DOUBLE if ncols == 2 else SINGLE, 5.0),
                                 layout="constrained", squeeze=False)
        tag = 0
        for row, ((_, (xl, yl), scale), (S2, full, win)) in enumerate(zip(PLANES, planes)):
            for col in range(ncols):
                ax = axes[row, col]
                lim = full if col == 0 else win
                if lim is None:
                    ax.set_axis_off()
                    continue
                for j, (S, style) in enumerate(zip(S2, styles)):
                    P = _outline(S, scale, lim)
                    ax.plot(P[:, 0], P[:, 1], markevery=(3 * j % 24, 24), **style)
                    if style["ls"] == "-":
                        ax.fill(P[:, 0], P[:, 1], color=style["color"], alpha=0.07, lw=0)
                ax.set_xlim(-lim[0], lim[0])
                ax.set_ylim(-lim[1], lim[1])
                if col == 0 and win is not None:
                    ax.add_patch(Rectangle((-win[0], -win[1]), 2 * win[0], 2 * win[1], fill=False,
                                           ec=_GREY, lw=0.7, ls=":"))
                gain = full / lim
                note = "all sets" if col == 0 else "detail: " + ", ".join(
                    f"×{g:.0f} in {a}" for g, a in zip(gain, ("x", "y")) if g >= 1.5)
                _tag(ax, tag, note)
                tag += 1
                ax.set_xlabel(xl)
                ax.set_ylabel(yl)
                ax.grid(alpha=0.3)
        handles = [Line2D([], [], **s) for s in styles]
        handles.append(Patch(fc=_GREY, alpha=0.25, label="shaded: proved RPI set"))
        fig.legend(handles=handles, loc="outside lower center", ncol=2 if ncols == 2 else 1)
        return fig


#: OpenType tables a font embedded in a PDF never uses: the PDF places every glyph itself, so
#: no viewer shapes text with them (matplotlib shapes with the installed font file, untouched).
LAYOUT_TABLES = ("GDEF", "GPOS", "GSUB", "kern", "MATH")


@contextlib.contextmanager
def _lean_font_subsets():
    """While active, a font fontTools loads for subsetting drops ``LAYOUT_TABLES`` unread.

    matplotlib subsets each embedded TrueType font with ``fontTools.subset``, which decompiles
    and prunes DejaVu Sans's kerning tables (GPOS alone is ~80 ms) for every subset, four per
    figure here: about 0.1 s a subset, 40 % of a PDF's time, for tables the PDF cannot use. The
    glyph outlines, metrics, cmap and names are kept, so the PDF shows the same text; only its
    embedded fonts are smaller. Should matplotlib stop calling ``subset.load_font``, this
    does nothing and the PDFs are merely slower to write.
    """
    load = subset.load_font

    def load_lean(*args: Any, **kwargs: Any):
        font = load(*args, **kwargs)
        for tag in LAYOUT_TABLES:
            if tag in font:
                del font[tag]
        return font

    subset.load_font = load_lean
    try:
        yield
    finally:
        subset.load_font = load


def _png_bytes(fig: plt.Figure) -> bytes:
    """The figure rendered by Agg at ``DPI`` as an RGB PNG (zlib level 1, pHYs = DPI, no text
    chunks). Figures here are opaque (white face), so the alpha channel matplotlib's own PNG
    writer keeps carries nothing; without it PIL encodes a quarter fewer bytes, which is most of
    a PNG's time. The drawing runs the layout engine, as ``savefig`` would."""
    dpi = fig.dpi
    fig.dpi = DPI
    try:
        canvas = FigureCanvasAgg(fig)
        canvas.draw()
        rgb = np.ascontiguousarray(np.asarray(canvas.buffer_rgba())[..., :3])
    finally:
        fig.dpi = dpi
    out = io.BytesIO()
    # zlib level 1: half the encoding time of level 6 for files about 12 % larger
    Image.fromarray(rgb, "RGB").save(out, format="png", compress_level=1, dpi=(DPI, DPI))
    return out.getvalue()


def save(fig: plt.Figure, out_dir: Path, name: str) -> list[Path]:
    """Write ``name``.png (300 dpi, ``_png_bytes``) and ``name``.pdf (vector) into out_dir
    without timestamps or version strings (reruns give identical bytes); closes the figure. The
    PDF's fonts are embedded without their layout tables (``_lean_font_subsets``). Each file is
    written atomically (``outputs.atomic_write``: a temporary file renamed into place), so a run
    killed while drawing leaves the previous figure or none, never a truncated one."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = [out_dir / f"{name}.png", out_dir / f"{name}.pdf"]
    with paper_style(), _lean_font_subsets():
        png = _png_bytes(fig)
        atomic_write(paths[0], lambda tmp: tmp.write_bytes(png))
        # The PNG's drawing placed every axis (constrained layout); with no layout engine at
        # all the PDF keeps those positions and savefig skips the extra draw it makes for an
        # engine ("none" would leave a placeholder engine, which still costs that draw: about
        # a third of a PDF's time). Both files then share one layout. ``STYLE`` turns off the
        # rcParams that would make None mean an engine again.
        fig.set_layout_engine(None)
        atomic_write(paths[1], lambda tmp: fig.savefig(tmp, format="pdf", metadata=METADATA["pdf"]))
    plt.close(fig)
    return paths


#: The caption of each figure for ``paper_figures/README.md`` (markdown; the numbers are those
#: of the default scenario), by file stem. The README is where a reader finds them; they are
#: kept here beside the code that draws what they describe.
CAPTIONS = {
    "fig1a_tube_states": (
        "**Fig. 1a** — `fig1a_tube_states.{png,pdf}` (double column). Tube-MPC under a random "
        "actuator delay d_k ∈ [0, 3] (seeded), on the nonlinear plant from the paper's x0. Laid "
        "out as the paper's Fig. 1a, translation left and rotation right, each quantity in its "
        "own panel and unit: (a) position (m), (c) velocity (m/s), (b) attitude (deg), (d) body "
        "rate (deg/s); the x, y, z axes (roll, pitch, yaw) are black circles, blue squares and "
        "orange triangles, the nominal trajectory x_nom grey dashed (it ends at 298 s, the last "
        "planned step). Each panel's range is the trajectories'; the half-widths of the tube E "
        "(the proved certificate that tightens the Tube-MPC, named in `run.csv`: the ε-outer "
        "approximation of the minimal RPI set for the default scenario) are written above it: "
        "±63.9 m, ±1.06 m/s, ±7.74 deg, ±0.499 deg/s, wider than the whole transient, so the "
        "band x_nom ± E would fill every panel. Fig. 1b compares the deviations with E as norms."),
    "fig1b_deviation_norms": (
        "**Fig. 1b** — `fig1b_deviation_norms.{png,pdf}` (single column). Euclidean norms of the "
        "deviations, one unit per panel (the paper draws both in one panel): (a) position (m): "
        "‖p − p_r‖₂ to the reference (solid blue, as the paper's), ‖p − p_nom‖₂ to the nominal "
        "(dotted), the paper's heuristic tube radius 3.0668 m (dashed, as the paper's red line) "
        "and the certified bound max_{e∈E} ‖e_p‖₂ ≤ ‖half-widths of E on p‖₂ = 111 m (dash-dot); "
        "the grey dotted vertical line is the entry time, 220 s, after which ‖p − p_r‖₂ stays "
        "below 3.0668 (the paper reads ≈ 200 s). (b) attitude (deg): the same for Θ (orange), "
        "certified bound 13.4 deg. Log axes, each floored at the decade below its smallest value; "
        "the deviation from the nominal is 0 at t = 0 (the rigid tube starts on it) and is not "
        "drawn there."),
    "fig2_baseline": (
        "**Fig. 2** — `fig2_baseline.{png,pdf}` (double column). Nominal MPC without delay (the "
        "baseline), in the layout of Fig. 1a: (a) position, (b) attitude, (c) velocity, (d) rate."),
    "fig3_nominal_delay2": (
        "**Fig. 3** — `fig3_nominal_delay2.{png,pdf}` (double column). Nominal MPC under a constant "
        "two-step actuator delay beside the delay-free baseline of Fig. 2 (dashed), in the same "
        "axes: (a) attitude, in deg and, on the right axis, in rad as the paper's Fig. 3; (b) body "
        "rate. (c), (d): what the delay does to the translation, p − p_base (m) and v − v_base "
        "(m/s). The delayed roll peaks at 0.0635 rad (baseline 0.0474 rad), the pitch's maximum "
        "is its initial 0.06 rad; the paper reports peaks above 0.10 rad."),
    "fig_inputs_tube": (
        "**Fig. 4** — `fig_inputs_tube.{png,pdf}` (double column). Applied forces (N, a) and "
        "torques (N·m, b) of the Tube-MPC case of Fig. 1a, each panel on its signals' own range, "
        "held to the end of the run. A bound within that range is drawn: the tightened force bound "
        "U ⊖ KE, ±2.67 N (dashed), which bounds the nominal input u_nom in the QP; the applied "
        "input u = u_nom − K(x − x_nom) may exceed it by the feedback term (which lies in −KE), and "
        "the plateau of the force during the first minute is u_nom held at it. Bounds beyond the "
        "range are written above the panel: the true bounds ±20 N and ±5 N·m, the tightened "
        "torque bound ±4.55 N·m. Peaks: 3.07 N and 0.149 N·m (the paper reports 7.58 N and 0.13 N·m)."),
    "fig_certificates_2d": (
        "**Fig. 5** — `fig_certificates_2d.{png,pdf}` (double column). Every certificate's set for "
        "the error dynamics e⁺ = A_cl e + w, w ∈ W (W the paper's disturbance box), projected onto "
        "the (x-position, x-velocity) error plane (a, b; m, m/s) and the (roll, roll rate) plane "
        "(c, d; deg, deg/s), on linear axes: all sets on the left, a detail window on the small "
        "ones on the right (its frame dotted on the left; ×29 in x for the first plane, ×3 in x "
        "and ×37 in y for the second). Sets an exact check proved RPI are solid and shaded (the "
        "LMI ellipsoids of minimum trace and minimum volume, the ε-outer approximation of the "
        "minimal RPI set); the paper's heuristic sets, which the exact check refutes, are dashed "
        "(its Lyapunov ellipsoid, the covariance form, the box of the tube radius ‖w‖∞/(1 − ρ) = "
        "1.45 for this W). Each set has its own colour and marker."),
}


#: File stem of each figure ``write_paper_figures`` writes, in order.
FIGURES = ("fig1a_tube_states", "fig1b_deviation_norms", "fig2_baseline", "fig3_nominal_delay2",
           "fig_inputs_tube", "fig_certificates_2d")


def write_figure(name: str, results: dict[str, SimResult], out_dir: Path, E: Any = None,
                 certificates: Sequence[Any] | None = None) -> list[Path]:
    """One figure of ``FIGURES`` (by file stem) as PNG and PDF; [] for the certificate figure
    without certificates. Each figure depends only on its arguments, so the figures can be
    written in any order or in separate processes with identical bytes."""
    if name == FIGURES[5]:
        with_set = [c for c in certificates or () if getattr(c, "set", None) is not None]
        return save(fig_certificates(with_set), out_dir, name) if with_set else []
    tube = results.get("tube_random")
    build = {FIGURES[0]: lambda: fig1a(tube, E), FIGURES[1]: lambda: fig1b(tube, E),
             FIGURES[2]: lambda: fig2(results["baseline"]),
             FIGURES[3]: lambda: fig3(results["nominal_delay"], results["baseline"]),
             FIGURES[4]: lambda: fig_inputs(tube)}
    if name not in build:
        raise ValueError(f"write_figure: unknown figure {name!r}; expected one of {FIGURES}")
    return save(build[name](), out_dir, name)


def write_paper_figures(results: dict[str, SimResult], out_dir: Path, E: Any = None,
                        certificates: Sequence[Any] | None = None) -> list[Path]:
    """The figures of ``FIGURES`` from ``cases.run_cases`` results, as PNG and PDF.

    ``E``: the certified set of the Tube-MPC case (half-widths in Fig. 1a, bounds of Fig. 1b);
    ``certificates``: the certificates of the 2-D projection figure (skipped when None).
    """
    return [p for name in FIGURES for p in write_figure(name, results, out_dir, E, certificates)]


__all__ = ["AXIS_STYLE", "CAPTIONS", "DOUBLE", "DPI", "FIGURES", "LAYOUT_TABLES", "METADATA", "MIN_FONT_PT",
           "PLANES", "SET_NAMES", "SINGLE", "STYLE", "attitude_bound", "detail_window", "fig1a",
           "fig1b", "fig2", "fig3", "fig_certificates", "fig_inputs", "luminance", "paper_style",
           "position_bound", "save", "set_label", "verdict", "write_figure", "write_paper_figures"]
