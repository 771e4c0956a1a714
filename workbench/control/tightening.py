"""Support-function constraint tightening for Tube MPC: X ⊖ E and U ⊖ (−K)E.

Boxes (``tighten_boxes``, the form the fast path takes):

With the law u = u_nom − K(x − x_nom) and e = x − x_nom ∈ E, the nominal bounds are

    x_max,i − h_E(e_i),  x_min,i + h_E(−e_i);   u_max,j − h_E(−K_jᵀ),  u_min,j + h_E(K_jᵀ)

(exact Pontryagin differences of boxes by any convex set; no vertex is needed). A constraint whose
tightened interval is empty raises ``TighteningError`` naming it: the tube is too big for it. When
several are, the ones with the least remaining width are named together (ties within
``workbench.ties.TIE_RTOL``, in constraint order), and the others after them.

Polytopes (``tighten_sets``, any X = {x : Hx ≤ h} and U = {u : Gu ≤ g}, Box or HPolytope):

    X ⊖ E = {x : H_i x ≤ h_i − h_E(H_iᵀ)},   U ⊖ (−K)E = {u : G_j u ≤ g_j − h_E(−KᵀG_jᵀ)}

row by row (exact for any E with a support function). A row *empties* when its tightened
half-space misses X (resp. U) altogether, h_i − h_E(H_iᵀ) < min_{x∈X} H_i x; the same tie rule
names the rows with the least remaining width. A tightened set that is empty (or has no
interior) without any single row emptying raises too, naming its least-margin rows.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

import scipy.optimize

from ..sets import Box, ConvexSet, HPolytope
from ..sets.base import frozen
from ..ties import TIE_RTOL, tied_group


class TighteningError(ValueError):
    """A tightened constraint set is empty (the tube does not fit inside the constraint)."""


@dataclass(frozen=True)
class TightenedConstraints:
    """Nominal bounds after tightening, and what the tube consumed per constraint.

    ``*_consumed`` is the support of E (resp. −KE) in each bound's direction (units of the
    constraint); ``*_margin`` is the remaining width as a fraction of the original width.
    """

    x_min: np.ndarray
    x_max: np.ndarray
    u_min: np.ndarray
    u_max: np.ndarray
    x_consumed_lo: np.ndarray
    x_consumed_hi: np.ndarray
    u_consumed_lo: np.ndarray
    u_consumed_hi: np.ndarray
    x_margin: np.ndarray
    u_margin: np.ndarray
    state_names: tuple[str, ...] = ()
    """Constraint names for tables and errors (x0, x1, … unless given)."""
    input_names: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        for name in self.__dataclass_fields__:
            if name.endswith("_names"):
                continue
            object.__setattr__(self, name, frozen(getattr(self, name)))

    def as_rows(self) -> list[dict]:
        """One record per constraint (for tables)."""
        rows = []
        for names, kind, lo, hi, clo, chi, m in (
                (self.state_names, "state", self.x_min, self.x_max, self.x_consumed_lo, self.x_consumed_hi, self.x_margin),
                (self.input_names, "input", self.u_min, self.u_max, self.u_consumed_lo, self.u_consumed_hi, self.u_margin)):
            for i, nm in enumerate(names):
                rows.append({"constraint": nm, "kind": kind, "tightened_min": lo[i], "tightened_max": hi[i],
                             "consumed_lo": clo[i], "consumed_hi": chi[i], "margin_fraction": m[i]})
        return rows

    @property
    def X(self) -> Box:
        """The tightened state set X ⊖ E as a Box."""
        return Box(lo=self.x_min, hi=self.x_max)

    @property
    def U(self) -> Box:
        """The tightened input set U ⊖ (−K)E as a Box."""
        return Box(lo=self.u_min, hi=self.u_max)


def halfspaces(S: ConvexSet, what: str = "set") -> tuple[np.ndarray, np.ndarray, tuple[str, ...]]:
    """(H, h, row names) with S = {x : Hx ≤ h} for a Box (rows e_i ≤ hi_i, then −e_i ≤ −lo_i)
    or an HPolytope (its own rows); other sets have no half-space form here (TypeError)."""
    if isinstance(S, Box):
        I = np.eye(S.dim)
        return (np.vstack([I, -I]), np.concatenate([S.hi, -S.lo]),
                tuple([f"+e{i}" for i in range(S.dim)] + [f"-e{i}" for i in range(S.dim)]))
    if isinstance(S, HPolytope):
        return np.array(S.A), np.array(S.b), tuple(f"row {i}" for i in range(S.A.shape[0]))
    raise TypeError(f"{what} must be a Box or an HPolytope (half-spaces Hx <= h: the tightening and "
                    f"the QP take its rows), got {type(S).__name__}; give an HPolytope inside it")


@dataclass(frozen=True)
class TightenedSets:
    """X ⊖ E = {x : H_x x ≤ h_x} and U ⊖ (−K)E = {u : H_u u ≤ h_u}, row by row (module docstring).

    ``*_consumed`` is h_E(H_iᵀ) (resp. h_E(−KᵀG_jᵀ)), in the units of the row; ``*_margin`` is the
    remaining width h'_i − min_X H_i x as a fraction of the original h_i − min_X H_i x.
    ``x_min`` … ``u_max`` are the interval hulls of the tightened sets (for clipping and tables).
    """

    H_x: np.ndarray
    h_x: np.ndarray
    H_u: np.ndarray
    h_u: np.ndarray
    x_consumed: np.ndarray
    u_consumed: np.ndarray
    x_margin: np.ndarray
    u_margin: np.ndarray
    x_min: np.ndarray
    x_max: np.ndarray
    u_min: np.ndarray
    u_max: np.ndarray
    x_rows: tuple[str, ...] = ()
    u_rows: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        for name in self.__dataclass_fields__:
            if not name.endswith("_rows"):
                object.__setattr__(self, name, frozen(getattr(self, name)))

    @property
    def X(self) -> HPolytope:
        """The tightened state set as an HPolytope."""
        return HPolytope(A=self.H_x, b=self.h_x)

    @property
    def U(self) -> HPolytope:
        """The tightened input set as an HPolytope."""
        return HPolytope(A=self.H_u, b=self.h_u)

    def as_rows(self) -> list[dict]:
        """One record per constraint row (for tables)."""
        rows = []
        for names, kind, H, h, c, m in ((self.x_rows, "state", self.H_x, self.h_x, self.x_consumed, self.x_margin),
                                        (self.u_rows, "input", self.H_u, self.h_u, self.u_consumed, self.u_margin)):
            for i, nm in enumerate(names):
                rows.append({"constraint": nm, "kind": kind, "row": H[i].tolist(), "tightened_offset": h[i],
                             "consumed": c[i], "margin_fraction": m[i]})
        return rows


def _chebyshev_radius(H: np.ndarray, h: np.ndarray) -> float:
    """Radius of the largest ball in {x : Hx ≤ h} (−1 when empty, inf when unbounded)."""
    norms = np.linalg.norm(H, axis=1)
    n = H.shape[1]
    res = scipy.optimize.linprog(np.r_[np.zeros(n), -1.0], A_ub=np.c_[H, norms], b_ub=h,
                                 bounds=[(None, None)] * n + [(0, None)], method="highs")
    if res.status == 3:
        return np.inf
    return float(res.x[-1]) if res.status == 0 else -1.0


def _tighten_rows(S: ConvexSet, E: ConvexSet, M: np.ndarray | None, names, kind: str, what: str, fix: str):
    """Rows of S = {y : Hy ≤ h} tightened by the support of E along (H M)ᵀ (M = −K for inputs)."""
    H, h, rows = named_halfspaces(S, names, what)
    D = H if M is None else H @ M                 # the row's direction in the error space
    consumed = np.atleast_1d(np.asarray(E.support(D), float))
    floor = -np.atleast_1d(np.asarray(S.support(-H), float))   # min over S of H_i y
    new_h = h - consumed
    width = h - floor
    with np.errstate(invalid="ignore", divide="ignore"):
        margin = np.where(width > 0, (new_h - floor) / np.where(width > 0, width, 1.0), 0.0)
    empty = np.flatnonzero(floor - new_h > TIE_RTOL * np.maximum(width, np.abs(h)))
    if empty.size:
        worst, also = _least_margin(empty, margin, rows)
        head = (f"tightening: {kind} constraint{'s' if worst.size > 1 else ''} "
                f"{', '.join(rows[i] for i in worst)} {'are' if worst.size > 1 else 'is'} empty after "
                f"tightening: the tube needs "
                f"{', '.join(f'{consumed[i]:.4g}' for i in worst)} of the row's width "
                f"{', '.join(f'{width[i]:.4g}' for i in worst)}")
        raise TighteningError(f"{head}{also}; {fix}")
    r = _chebyshev_radius(H, new_h)
    if not r > TIE_RTOL * max(1.0, float(np.max(np.abs(h)))):
        worst = tied_group(margin, scale=1.0)
        raise TighteningError(f"tightening: the tightened {kind} set is {'empty' if r < 0 else 'without interior'} "
                              f"(no single row empties; the least remaining width is in "
                              f"{', '.join(rows[i] for i in worst)}); {fix}")
    tight = HPolytope(A=H, b=new_h)
    lo, hi = tight.interval_hull()
    return H, new_h, consumed, margin, lo, hi, rows


def _row_name(names, r: str, what: str) -> str:
    """'x1 max' / 'x1 min' for the rows of a box (+e1 / −e1), 'X row i' for a polytope's rows."""
    if r.startswith("+e") or r.startswith("-e"):
        i = int(r[2:])
        return f"{names[i]} {'max' if r[0] == '+' else 'min'}"
    return f"{what} {r}"


def named_halfspaces(S: ConvexSet, names, what: str) -> tuple[np.ndarray, np.ndarray, tuple[str, ...]]:
    """``halfspaces(S)`` with the rows named for tables and errors: '<name> max' / '<name> min'
    for a box's rows (``names`` the coordinates' names), '<what> row i' for a polytope's."""
    H, h, rows = halfspaces(S, what)
    return H, h, tuple(_row_name(names, r, what) for r in rows)


def _gain_and_names(K, E: ConvexSet, state_names, input_names) -> tuple[np.ndarray, tuple, tuple]:
    """K as an (m, n) array with E checked against it, and the names (x0…, u0… unless given)."""
    if E is None:
        raise ValueError("tighten: the certificate has no set (e.g. a box iteration that does not converge)")
    K = np.atleast_2d(np.asarray(K, float))
    if E.dim != K.shape[1]:
        raise ValueError(f"tighten: E has dimension {E.dim}, expected {K.shape[1]}")
    sn = tuple(state_names or (f"x{i}" for i in range(K.shape[1])))
    un = tuple(input_names or (f"u{j}" for j in range(K.shape[0])))
    return K, sn, un


def tighten_sets(X: ConvexSet, U: ConvexSet, K: np.ndarray, E: ConvexSet, *,
                 state_names=None, input_names=None) -> TightenedSets:
    """X ⊖ E and U ⊖ (−K)E for X, U each a Box or an HPolytope, by support functions per row:
    h_i − h_E(H_iᵀ) and g_j − h_E(−KᵀG_jᵀ) (module docstring); TighteningError names an empty row."""
    K, sn, un = _gain_and_names(K, E, state_names, input_names)
    fix = "use a smaller disturbance model or certificate, or a larger set"
    Hx, hx, cx, mx, xlo, xhi, xr = _tighten_rows(X, E, None, sn, "state", "X", fix)
    # u = v − K e: row G_j of U moves by G_j(−K)e, so its support is h_E(−KᵀG_jᵀ)
    Hu, hu, cu, mu, ulo, uhi, ur = _tighten_rows(U, E, -K, un, "input", "U", fix + " (larger U)")
    return TightenedSets(H_x=Hx, h_x=hx, H_u=Hu, h_u=hu, x_consumed=cx, u_consumed=cu, x_margin=mx,
                         u_margin=mu, x_min=xlo, x_max=xhi, u_min=ulo, u_max=uhi, x_rows=xr, u_rows=ur)


def _least_margin(empty: np.ndarray, margin: np.ndarray, names) -> tuple[np.ndarray, str]:
    """(worst, also) for the empty constraints ``empty``: the indices with the least remaining
    width, ties (``workbench.ties``, scale 1: the margin is a fraction of the range) together in
    index order, and the clause naming every other empty one in index order ('' if none)."""
    worst = empty[tied_group(margin[empty], scale=1.0)]
    others = [names[i] for i in empty if i not in set(worst)]
    return worst, f" (also empty: {', '.join(others)})" if others else ""


def _empty_message(kind: str, names, lo, hi, h_neg, h_pos, empty: np.ndarray, margin: np.ndarray,
                   fix: str) -> str:
    """The error for the empty constraints ``empty`` (named as ``_least_margin`` orders them)."""
    worst, also = _least_margin(empty, margin, names)
    if worst.size == 1:
        i = int(worst[0])
        head = (f"tightening: {kind} constraint {names[i]} is empty after tightening: the tube needs "
                f"[-{h_neg[i]:.4g}, +{h_pos[i]:.4g}] but the bounds are [{lo[i]:.4g}, {hi[i]:.4g}]")
    else:
        head = (f"tightening: {kind} constraints {', '.join(names[i] for i in worst)} are empty after "
                f"tightening (tied for the least remaining width within relative {TIE_RTOL:g}): the tube "
                f"needs {', '.join(f'[-{h_neg[i]:.4g}, +{h_pos[i]:.4g}]' for i in worst)} but the bounds "
                f"are {', '.join(f'[{lo[i]:.4g}, {hi[i]:.4g}]' for i in worst)}")
    return f"{head}{also}; {fix}"


def _tighten_box(lo, hi, S: ConvexSet, M: np.ndarray, names, kind: str, fix: str):
    """Tighten one box by the supports of S along the rows of ±M.

    A constraint is empty when its bounds cross by more than ``TIE_RTOL`` of the original width;
    bounds that cross by less (zero width up to round-off, e.g. a tube that exactly fits) are
    merged into their midpoint, so the same tube fits, or does not, on every machine.
    """
    h_pos = np.asarray(S.support(M), float)   # h(M_i) : largest increase of row i
    h_neg = np.asarray(S.support(-M), float)  # h(−M_i): largest decrease
    new_hi, new_lo = hi - h_pos, lo + h_neg
    with np.errstate(invalid="ignore", divide="ignore"):  # infinite or equal bounds: no fraction
        empty = np.flatnonzero(new_lo - new_hi > TIE_RTOL * (hi - lo))
        margin = (new_hi - new_lo) / (hi - lo)
    if empty.size:
        raise TighteningError(_empty_message(kind, names, lo, hi, h_neg, h_pos, empty, margin, fix))
    crossed = new_lo > new_hi  # by round-off only: one point
    if crossed.any():
        mid = 0.5 * (new_lo + new_hi)
        new_lo, new_hi = np.where(crossed, mid, new_lo), np.where(crossed, mid, new_hi)
        margin = np.where(crossed, 0.0, margin)
    return new_lo, new_hi, h_neg, h_pos, margin


def tighten_boxes(x_min, x_max, u_min, u_max, K: np.ndarray, E: ConvexSet, *,
                  state_names=None, input_names=None) -> TightenedConstraints:
    """X ⊖ E and U ⊖ (−K)E for boxes X = [x_min, x_max], U = [u_min, u_max] (plain arrays).

    h_E(±e_i) is taken off each state bound and h_E(∓K_jᵀ) off each input bound (support
    functions, exact for any E of the sets protocol); an empty result raises TighteningError.
    """
    K, sn, un = _gain_and_names(K, E, state_names, input_names)
    fix = "use a smaller disturbance model or certificate, or wider bounds"
    xlo, xhi, xcl, xch, xm = _tighten_box(np.asarray(x_min, float), np.asarray(x_max, float), E,
                                          np.eye(E.dim), sn, "state", fix)
    # rows of −K: the input deviation is −K e
    ulo, uhi, ucl, uch, um = _tighten_box(np.asarray(u_min, float), np.asarray(u_max, float), E,
                                          -K, un, "input", fix + " (larger u_max)")
    return TightenedConstraints(x_min=xlo, x_max=xhi, u_min=ulo, u_max=uhi, x_consumed_lo=xcl,
                                x_consumed_hi=xch, u_consumed_lo=ucl, u_consumed_hi=uch, x_margin=xm,
                                u_margin=um, state_names=sn, input_names=un)


__all__ = ["halfspaces", "tighten_boxes", "tighten_sets", "TightenedConstraints", "TightenedSets",
           "TighteningError"]
