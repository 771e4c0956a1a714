"""The closed-loop engine for any plant with ``step(x, u, Ts)`` and any controller with ``command``.

Per step k: u_k = controller(x_k), x_{k+1} = plant.step(x_k, u_k, Ts). Before step 0 the loop
resets the controller at x0 (``reset(x0)`` or ``reset()``), so a reused controller starts afresh.

With a ``TubeDesign`` each step's certificate premises are monitored, one frame column each
(``PREMISES``), and a step is *certified* only when all of them held on it:

* ``qp_solved``: the nominal QP solved (status in ``OK_STATUSES``, no fallback), so the
  nominal moved by x_nom⁺ = A x_nom + B u_nom and u_k = u_nom − K e_k unclipped;
* ``E_proved``: the design's E carries the verdict ``proved`` (A_cl E ⊕ W ⊆ E);
* ``w_in_W``: the realised disturbance of the error model, w_k = x_{k+1} − A x_k − B u_k with the
  design's A and B, lies in the design's W by W's own test ``W.contains(w_k, tol=w_tol)``. For a
  nonlinear plant w_k includes the linearisation residual, which is exactly what must be bounded.

The tolerance ``w_tol`` (default ``W_TOL`` = 1e-9) is relative: W is inflated about its centre by
the factor 1 + w_tol (gauge γ_W(w_k) ≤ 1 + w_tol). It covers the round-off of recomputing w_k,
≈ 1e-15·(|x_{k+1}| + |A x_k| + |B u_k|), while the state stays below ~1e6 times W's size.
``contained`` (x_k − x_nom,k ∈ E) is the certificate's conclusion, evaluated on every step whose
QP solved. ``LinearPlant`` is x⁺ = Ax + Bu + w, w sampled from W; ``FunctionPlant(f)`` wraps a
discrete map f(x, u) -> x⁺ (a bare function is refused rather than guessed at: f(x, u) and
f(x, u, Ts) are both common).
"""

from __future__ import annotations

import inspect
import operator
from dataclasses import dataclass, field
from functools import cached_property
from typing import TYPE_CHECKING, Any, Callable, Protocol, Sequence

import numpy as np

if TYPE_CHECKING:  # the frame's type; pandas itself is imported when a run is recorded
    import pandas as pd

from .. import jsonio
from ..control.tube import TubeDesign
from ..sets import Box, ConvexSet
from ..sets.base import SAMPLE_MODES
from ..synthesis.linearize import as_discrete, looks_like_statespace
from .engine import run_lockstep
from .monitors import W_TOL, Monitor, StepRecord, premise_monitors, realised_disturbance, w_in_W

#: Relative tolerance for x0 ∈ X (the same convention, X's own ``contains``).
X0_TOL = 1e-9
#: The per-step premises of the tube certificate, one frame column each; certified = all held.
PREMISES = ("qp_solved", "E_proved", "w_in_W")


_FIXED = ("step", "time", "status", "fallback", "contained", "certified") + PREMISES


class Plant(Protocol):
    """Anything with x_{k+1} = step(x_k, u_k, Ts)."""

    def step(self, x: np.ndarray, u: np.ndarray, Ts: float) -> np.ndarray: ...


class Controller(Protocol):
    """Anything that turns a (measured) state into a ``ControlStep`` (``workbench.control.mpc``)
    and has ``reset(x0)`` or ``reset()`` (or declares ``stateless = True``)."""

    def command(self, x: np.ndarray) -> Any: ...


class ClosedLoopError(ValueError):
    """A plant or controller returned something unusable at ``step``; ``run`` holds the steps
    finished before it (its last row is the state x_step, status 'end')."""

    def __init__(self, message: str, *, step: int, run: "ClosedLoopRun"):
        super().__init__(message)
        self.step, self.run = step, run


def _check_set(name: str, S: Any, dim: int | None, owner: str) -> None:
    if S is None:
        return
    if not isinstance(S, ConvexSet):
        raise TypeError(f"{owner}: {name} must be a workbench.sets ConvexSet, got {type(S).__name__}; "
                        f"wrap bounds as Box.symmetric(r) or Box(lo=..., hi=...), or a polytope as "
                        f"HPolytope(A=..., b=...)")
    if dim is not None and S.dim != dim:
        raise ValueError(f"{owner}: {name} has dimension {S.dim}, expected {dim}")


def _as_AB(A: Any, B: Any, owner: str) -> tuple[np.ndarray, np.ndarray, float | None]:
    """(A, B, Ts) from arrays (Ts None) or a discrete python-control StateSpace given alone as A
    (``workbench.synthesis.as_discrete``; a continuous one is refused there, with the fix)."""
    if B is None and not looks_like_statespace(A):
        raise TypeError(f"{owner}: B is missing; pass (A, B) or a discrete control.StateSpace")
    try:
        return as_discrete(A, B)
    except (TypeError, ValueError) as exc:  # the same message, under the name the user called
        raise type(exc)(f"{owner}: {exc}") from None


class LinearPlant:
    """x⁺ = A x + B u + w, w ∈ W drawn from its own seeded stream (``mode``: 'uniform' or 'extreme').

    (A, B) are arrays, or A is a discrete ``control.StateSpace`` with B omitted (read by
    ``workbench.synthesis.as_discrete``; its dt becomes ``Ts``, which ``closed_loop`` uses when no
    other Ts is given). W is a ``ConvexSet`` or None (no disturbance).
    The stream is not reset between runs: a fresh plant with the same seed repeats a run.
    """

    def __init__(self, A, B=None, W: ConvexSet | None = None, *, seed: int = 0, mode: str = "uniform"):
        self.A, self.B, self.Ts = _as_AB(A, B, "LinearPlant")
        _check_set("W", W, self.A.shape[0], "LinearPlant")
        if mode not in SAMPLE_MODES:
            raise ValueError(f"LinearPlant: mode {mode!r} is not one of {list(SAMPLE_MODES)}")
        self.W, self.mode = W, mode
        self.rng = np.random.default_rng(seed)
        self.last_w: np.ndarray | None = None  # the disturbance of the latest step (for checks)

    def disturbance(self) -> np.ndarray:
        """A point of W by ``W.sample(1, rng, mode)`` (the one sampling rule of ``workbench.sets``)."""
        if self.W is None:
            return np.zeros(self.A.shape[0])
        return self.W.sample(1, self.rng, self.mode)[0]

    def step(self, x: np.ndarray, u: np.ndarray, Ts: float = 1.0) -> np.ndarray:
        self.last_w = self.disturbance()
        return self.A @ x + self.B @ u + self.last_w


class FunctionPlant:
    """A plant from a discrete map f(x, u) -> x⁺ (Ts is the map's own; the loop's Ts is ignored)."""

    def __init__(self, f: Callable[[np.ndarray, np.ndarray], Any]):
        if not callable(f):
            raise TypeError(f"FunctionPlant: f must be callable f(x, u) -> x_next, got {type(f).__name__}")
        self.f = f

    def __repr__(self) -> str:
        return f"FunctionPlant({getattr(self.f, '__name__', repr(self.f))})"

    def step(self, x: np.ndarray, u: np.ndarray, Ts: float = 1.0) -> np.ndarray:
        return self.f(x, u)


@dataclass(frozen=True)
class RunMetrics:
    """The run's summary over its steps k < T (the last row is the final state only)."""

    steps: int
    certified_steps: int
    certified_fraction: float
    contained_fraction: float
    """Mean of 1[x_k − x_nom,k ∈ E] over the steps whose QP solved (nan if none did)."""
    fallback_steps: int
    fallbacks: dict = field(default_factory=dict)
    """Fallback kind ('shifted-plan', 'ancillary-clipped', ...) -> number of steps."""
    premise_failures: dict = field(default_factory=dict)
    """Premise -> number of steps on which it was monitored and failed (every premise listed)."""
    first_failure: dict = field(default_factory=dict)
    """Premise -> first step on which it failed (failed premises only)."""
    premises_unmonitored: int = 0
    """Steps on which some premise could not be evaluated (no design): never certified."""

    def as_dict(self) -> dict[str, Any]:
        return {"steps": self.steps, "certified_steps": self.certified_steps,
                "certified_fraction": self.certified_fraction,
                "contained_fraction": self.contained_fraction, "fallback_steps": self.fallback_steps,
                "fallbacks": dict(self.fallbacks), "premise_failures": dict(self.premise_failures),
                "first_failure": dict(self.first_failure),
                "premises_unmonitored": self.premises_unmonitored}


@dataclass(frozen=True)
class ClosedLoopRun:
    """Per-step frame and its summary (``metrics``, ``summary()``).

    Columns: step, time (k·Ts in s when Ts is known, else k), the states by name, ``<state>_nom``,
    the inputs by name, ``<input>_nom`` (u_nom), status, fallback, one column per premise
    (``premises``: ``PREMISES`` and the premise monitors passed to ``closed_loop``), ``w_<state>``
    (the realised w_k), contained and the other monitors, certified. Flags are 1.0/0.0, nan
    where not evaluated; the last row (step T, status 'end') holds the final state only.
    """

    frame: pd.DataFrame
    design: TubeDesign | None
    state_names: tuple[str, ...]
    input_names: tuple[str, ...]
    Ts: float | None = None
    w_tol: float = W_TOL
    premises: tuple[str, ...] = PREMISES
    """The frame's premise columns: certified = every one held on the step."""

    # ------------------------------------------------------------ arrays (name-free access)
    def _cols(self, cols: Sequence[str], last: bool) -> np.ndarray:
        f = self.frame if last else self.frame.iloc[:-1]
        return f[list(cols)].to_numpy(dtype=float)

    @property
    def time(self) -> np.ndarray:
        return self.frame["time"].to_numpy(dtype=float)

    @property
    def states(self) -> np.ndarray:
        """x_0 … x_T, (T+1, n)."""
        return self._cols(self.state_names, True)

    @property
    def nominal_states(self) -> np.ndarray:
        """x_nom,0 … x_nom,T−1, (T, n)."""
        return self._cols([s + "_nom" for s in self.state_names], False)

    @property
    def inputs(self) -> np.ndarray:
        """u_0 … u_T−1, (T, m)."""
        return self._cols(self.input_names, False)

    @property
    def nominal_inputs(self) -> np.ndarray:
        return self._cols([s + "_nom" for s in self.input_names], False)

    @property
    def disturbances(self) -> np.ndarray:
        """The realised w_k = x_{k+1} − A x_k − B u_k, (T, n) (nan without a design)."""
        return self._cols(["w_" + s for s in self.state_names], False)

    # ------------------------------------------------------------ summary
    @property
    def certified_fraction(self) -> float:
        return self.metrics.certified_fraction

    @property
    def contained_fraction(self) -> float:
        """Fraction of the steps whose QP solved on which x − x_nom ∈ E."""
        return self.metrics.contained_fraction

    @cached_property
    def metrics(self) -> RunMetrics:
        f = self.frame.iloc[:-1]
        T = len(f)
        cert = f["certified"].to_numpy(dtype=float)
        cont = f["contained"].dropna().to_numpy(dtype=float)
        fb = f["fallback"].astype(str)
        kinds = fb[fb != "none"].value_counts()
        failures, first = {}, {}
        for p in self.premises:
            v = f[p].to_numpy(dtype=float)
            bad = np.flatnonzero(v == 0.0)
            failures[p] = int(bad.size)
            if bad.size:
                first[p] = int(f["step"].iloc[bad[0]])
        unmon = int(np.sum(np.isnan(f[list(self.premises)].to_numpy(dtype=float)).any(axis=1)))
        return RunMetrics(steps=T, certified_steps=int(np.sum(cert == 1.0)),
                          certified_fraction=float(np.mean(cert == 1.0)) if T else float("nan"),
                          contained_fraction=float(cont.mean()) if cont.size else float("nan"),
                          fallback_steps=int(kinds.sum()), fallbacks={str(k): int(v) for k, v in kinds.items()},
                          premise_failures=failures, first_failure=first, premises_unmonitored=unmon)

    def summary(self) -> str:
        """One paragraph: certified and contained steps, each failed premise, each fallback."""
        m = self.metrics
        parts = [f"{m.certified_steps} of {m.steps} steps certified"]
        if not np.isnan(m.contained_fraction):
            parts.append(f"x - x_nom in E on {m.contained_fraction:.1%} of the solved steps")
        for p, c in m.premise_failures.items():
            if c:
                parts.append(f"premise {p} failed on {c} step{'s' * (c != 1)} (first at step {m.first_failure[p]})")
        if m.premises_unmonitored:
            parts.append(f"premises not monitored on {m.premises_unmonitored} steps (no design given)")
        if m.fallback_steps:
            kinds = ", ".join(f"{k} {v}" for k, v in m.fallbacks.items())
            parts.append(f"fallback on {m.fallback_steps} step{'s' * (m.fallback_steps != 1)} ({kinds})")
        else:
            parts.append("no fallback")
        return "; ".join(parts)

    def to_parquet(self, path) -> None:
        """The frame as Parquet; names, Ts, w_tol and the metrics (strict JSON text, ``jsonio``:
        a NaN or inf metric is null) go in ``frame.attrs``."""
        out = self.frame.copy()
        out.attrs = {"state_names": list(self.state_names), "input_names": list(self.input_names),
                     "Ts": self.Ts, "w_tol": self.w_tol,
                     "metrics": jsonio.dumps(self.metrics.as_dict())}
        out.to_parquet(path)

    # ------------------------------------------------------------ plot
    def _groups(self, groups) -> list[list[int]]:
        n = len(self.state_names)
        if groups is None:
            return [[i] for i in range(n)]

        def index(s) -> int:
            if isinstance(s, str):
                if s not in self.state_names:
                    raise ValueError(f"plot: no state named {s!r}; states are {list(self.state_names)}")
                return self.state_names.index(s)
            i = operator.index(s)
            if not 0 <= i < n:
                raise ValueError(f"plot: state index {i} is outside 0..{n - 1}")
            return i

        return [[index(s)] if isinstance(s, (str, int, np.integer)) else [index(t) for t in s]
                for s in groups]

    def plot(self, groups=None, *, figsize=None):
        """One panel per state (or per group: ``groups=[["p", "v"], ["q"]]``, names or indices)
        and an inputs panel: the signals, the nominal (dashed), the tube band x_nom + E's interval
        hull, and the bounds of X and U (the support in each axis direction; exact for boxes)
        against time in s when Ts is known, else the step. Returns the Figure (Agg-safe)."""
        import matplotlib.pyplot as plt  # local: only plotting pays matplotlib's import time

        panels = self._groups(groups)
        has_u = bool(self.input_names)
        fig, axes = plt.subplots(len(panels) + has_u, 1, sharex=True, squeeze=False,
                                 figsize=figsize or (6.4, 1.6 * (len(panels) + has_u) + 0.8))
        axes = axes[:, 0]
        t = self.time
        x, xn = self.states, self.nominal_states
        d = self.design
        E_hull = d.E.interval_hull() if d is not None else None
        X, U = (getattr(d, "X", None), getattr(d, "U", None)) if d is not None else (None, None)

        def bounds(ax, S, sname, i, color):
            if S is None:
                return
            lo, hi = S.interval_hull()  # a box's bounds; for other sets h_S(±e_i), the axis support
            kind = "bound" if isinstance(S, Box) else "support"
            for v in (lo[i], hi[i]):
                ax.axhline(v, color=color, ls=":", lw=1.0, gid=f"constraint:{kind}", label="_nolegend_")

        for ax, idx in zip(axes, panels):
            for i in idx:
                name = self.state_names[i]
                c = ax.plot(t, x[:, i], label=name, gid=f"state:{name}")[0].get_color()
                ax.plot(t[:-1], xn[:, i], color=c, ls="--", lw=0.9, label="_nolegend_",
                        gid=f"nominal:{name}")
                if E_hull is not None:
                    ax.fill_between(t[:-1], xn[:, i] + E_hull[0][i], xn[:, i] + E_hull[1][i],
                                    color=c, alpha=0.2, lw=0, label="_nolegend_", gid=f"tube:{name}")
                bounds(ax, X, "X", i, c)
            ax.set_ylabel(", ".join(self.state_names[i] for i in idx))
            if len(idx) > 1:  # which colour is which signal; the line styles have one key above
                ax.legend(frameon=False, fontsize="small", loc="upper left", bbox_to_anchor=(1.0, 1.0))
        if has_u:
            ax = axes[-1]
            # u_k holds over [t_k, t_{k+1}): repeat the last value so the last interval is drawn
            u, un = (np.vstack([a, a[-1:]]) for a in (self.inputs, self.nominal_inputs))
            for j, name in enumerate(self.input_names):
                c = ax.step(t, u[:, j], where="post", label=name, gid=f"input:{name}")[0].get_color()
                ax.step(t, un[:, j], where="post", color=c, ls="--", lw=0.9,
                        label="_nolegend_", gid=f"nominal:{name}")
                bounds(ax, U, "U", j, c)
            ax.set_ylabel(", ".join(self.input_names))
            if len(self.input_names) > 1:
                ax.legend(frameon=False, fontsize="small", loc="upper left", bbox_to_anchor=(1.0, 1.0))
        axes[-1].set_xlabel("time (s)" if self.Ts is not None else "step k")
        # one key for the line styles, above the panels (outside the data)
        from matplotlib.lines import Line2D  # local: with pyplot above
        from matplotlib.patches import Patch  # local: with pyplot above

        key = [Line2D([], [], color="0.3", label="measured"),
               Line2D([], [], color="0.3", ls="--", lw=0.9, label="nominal"),
               *([Patch(color="0.3", alpha=0.2, lw=0, label="nominal + E (tube)")] if E_hull is not None else []),
               *([Line2D([], [], color="0.3", ls=":", lw=1.0, label="constraint")] if (X, U) != (None, None) else [])]
        fig.tight_layout(rect=(0, 0, 1, 1 - 0.35 / fig.get_figheight()))
        fig.legend(handles=key, loc="upper center", ncol=len(key), frameon=False, fontsize="small",
                   bbox_to_anchor=(0.5, 1.0))
        return fig


# ---------------------------------------------------------------------- checks before step 0
def _names(given, from_design, n: int, prefix: str, what: str) -> tuple[str, ...]:
    names = given if given is not None else from_design
    if names is None:
        return tuple(f"{prefix}{i}" for i in range(n))
    names = tuple(names)
    if len(names) != n or not all(isinstance(s, str) and s for s in names):
        raise ValueError(f"closed_loop: {what} must be {n} non-empty strings, got {list(names)!r}")
    return names


def _check_columns(states: tuple[str, ...], inputs: tuple[str, ...]) -> None:
    cols = (list(_FIXED) + list(states) + [s + "_nom" for s in states] + list(inputs)
            + [s + "_nom" for s in inputs] + ["w_" + s for s in states])
    dup = sorted({c for c in cols if cols.count(c) > 1})
    if dup:
        raise ValueError(f"closed_loop: the state/input names give repeated frame columns {dup}; "
                         f"rename them (reserved: {list(_FIXED)})")


def _check_Ts(sources: Sequence[tuple[Any, str]]) -> float | None:
    """The one sample time of the given (value, source) pairs that are not None; all must agree."""
    given = [(v, src) for v, src in sources if v is not None]
    for v, src in given:
        if isinstance(v, bool) or not (isinstance(v, (int, float, np.number)) and np.isfinite(v) and v > 0):
            raise ValueError(f"closed_loop: {src} must be a finite number > 0 (seconds), got {v!r}")
    for v, src in given[1:]:
        if float(v) != float(given[0][0]):
            raise ValueError(f"closed_loop: {given[0][1]} = {given[0][0]!r} disagrees with {src} = {v!r}; "
                             f"give one sample time (drop one of them or make them equal)")
    return float(given[0][0]) if given else None


def _check_plant(plant: Any) -> None:
    step = getattr(plant, "step", None)
    if callable(step):
        return
    if callable(plant):
        name = getattr(plant, "__name__", type(plant).__name__)
        raise TypeError(f"closed_loop: plant {name!r} is a function; plant must be an object with "
                        f"step(x, u, Ts) -> x_next. Wrap a discrete map as FunctionPlant({name}) "
                        f"(workbench.simulation.FunctionPlant, for f(x, u) -> x_next)")
    raise TypeError(f"closed_loop: plant must have a method step(x, u, Ts) -> x_next, got "
                    f"{type(plant).__name__}")


def _reset_controller(controller: Any, x0: np.ndarray) -> None:
    """reset(x0) if reset takes an argument, reset() otherwise; refuse a controller without reset
    unless it declares ``stateless = True`` (its state would leak from one run into the next)."""
    if not callable(getattr(controller, "command", None)):
        raise TypeError(f"closed_loop: controller must have a method command(x) -> ControlStep, got "
                        f"{type(controller).__name__}")
    reset = getattr(controller, "reset", None)
    if reset is None:
        if getattr(controller, "stateless", False):
            return
        raise TypeError(f"closed_loop: controller {type(controller).__name__} has no reset(); the loop "
                        f"resets the controller at x0 so that a reused one does not carry the previous "
                        f"run's state. Add reset(self, x0=None), or set stateless = True if it holds none")
    if not callable(reset):
        raise TypeError(f"closed_loop: controller {type(controller).__name__}.reset is not callable")
    try:
        params = list(inspect.signature(reset).parameters.values())
    except (TypeError, ValueError):  # builtins without a signature: assume reset(x0)
        params = [None]
    takes_x0 = any(p is None or p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD, p.VAR_POSITIONAL)
                   for p in params)
    if takes_x0:
        reset(np.array(x0))
    else:
        reset()


def _check_x0(x0: Any, n: int, source: str, X: ConvexSet | None, allow_outside: bool) -> np.ndarray:
    x = np.asarray(x0, float)
    if x.ndim != 1 or x.size != n:
        raise ValueError(f"closed_loop: x0 has shape {x.shape} (length {x.size}), expected a vector of "
                         f"length n = {n} ({source})")
    if not np.all(np.isfinite(x)):
        raise ValueError(f"closed_loop: x0 must be finite, got {x.tolist()}")
    if X is not None and not allow_outside and not X.contains(x, tol=X0_TOL):
        lo, hi = X.interval_hull()
        out = np.flatnonzero((x < lo) | (x > hi))
        where = (", ".join(f"x0[{i}] = {x[i]:g} outside [{lo[i]:g}, {hi[i]:g}]" for i in out)
                 if out.size else f"gauge {float(X.gauge(x)):.6g} > 1 (no single coordinate is out)")
        raise ValueError(f"closed_loop: x0 lies outside the design's X: {where}; start inside X or pass "
                         f"allow_outside=True")
    return x.copy()


def _check_monitors(monitors: Any) -> tuple:
    mons = tuple(monitors)
    for mon in mons:
        if not (isinstance(getattr(mon, "name", None), str) and callable(getattr(mon, "observe", None))
                and isinstance(getattr(mon, "premise", None), bool)):
            raise TypeError(f"closed_loop: monitors must have name (str), premise (bool) and "
                            f"observe(step) -> float (workbench.simulation.monitors.Monitor), got "
                            f"{type(mon).__name__}")
    names = [m.name for m in mons]
    taken = sorted(set(names) & (set(_FIXED) | {m.name for m in premise_monitors(None, W_TOL)})
                   | {n for n in names if names.count(n) > 1})
    if taken:
        raise ValueError(f"closed_loop: monitor names {taken} repeat a built-in column or each "
                         f"other; give each monitor its own name")
    return mons


def _check_steps(steps: Any) -> int:
    if isinstance(steps, bool):
        raise TypeError(f"closed_loop: steps must be a positive integer, got {steps!r}")
    try:
        T = operator.index(steps)
    except TypeError:
        raise TypeError(f"closed_loop: steps must be a positive integer, got {steps!r} "
                        f"({type(steps).__name__})") from None
    if T < 1:
        raise ValueError(f"closed_loop: steps must be a positive integer, got {steps!r}")
    return T


def _describe(v: Any) -> str:
    try:
        a = np.asarray(v, float)
        return f"shape {a.shape}: {np.array2string(a, threshold=12, precision=6)}"
    except (TypeError, ValueError):
        return f"{type(v).__name__} {v!r:.80}"


def _vector(v: Any, n: int) -> np.ndarray | None:
    """v as a finite float vector of length n, or None (the caller says what was wrong)."""
    try:
        a = np.asarray(v, float)
    except (TypeError, ValueError):
        return None
    if a.shape != (n,) or not np.all(np.isfinite(a)):
        return None
    return a


# ---------------------------------------------------------------------- the loop
def closed_loop(plant: Plant, controller: Controller, x0, steps: int, *, Ts: float | None = None,
                design: TubeDesign | None = None, state_names: Sequence[str] | None = None,
                input_names: Sequence[str] | None = None, allow_outside: bool = False,
                w_tol: float = W_TOL, monitors: Sequence[Monitor] = ()) -> ClosedLoopRun:
    """Run ``steps`` steps of ``controller`` on ``plant`` from x0 through the one time loop
    (``workbench.simulation.engine``); see the module docstring.

    ``monitors`` adds checks (``workbench.simulation.monitors.Monitor``) to the built-in ones, one
    frame column each; those with ``premise = True`` must hold for a step to be certified.

    Everything is checked before step 0 (TypeError/ValueError naming the argument and the fix);
    the controller is reset at x0. Names come from the arguments, else from the design's
    ``state_names``/``input_names``; Ts from the argument, ``design.Ts`` or a ``LinearPlant``'s
    StateSpace dt (those given must agree). ``plant.step`` gets
    Ts, or 1.0 when none is known. A plant or controller returning a wrong shape or a non-finite
    value raises ``ClosedLoopError`` (a ValueError) carrying the finished steps as ``exc.run``.
    """
    T = _check_steps(steps)
    _check_plant(plant)
    if design is not None and not all(hasattr(design, a) for a in ("A", "B", "W", "E", "verdict")):
        raise TypeError(f"closed_loop: design must be a TubeDesign (workbench.control.design_tube), "
                        f"got {type(design).__name__}")
    if not (isinstance(w_tol, (int, float)) and 0 <= w_tol < 1):
        raise ValueError(f"closed_loop: w_tol must be a relative tolerance in [0, 1), got {w_tol!r}")
    Ts = _check_Ts([(Ts, "Ts"), (getattr(design, "Ts", None), "design.Ts"),
                    (getattr(plant, "Ts", None) if isinstance(plant, LinearPlant) else None, "plant.Ts")])
    if design is not None:
        A, B = np.asarray(design.A, float), np.asarray(design.B, float)
        n, m, source = A.shape[0], B.shape[1], "the design's state dimension"
    else:
        A = B = None
        pA = getattr(plant, "A", None)
        if state_names is not None:
            n, source = len(tuple(state_names)), "the number of state_names"
        elif isinstance(pA, np.ndarray) and pA.ndim == 2:
            n, source = pA.shape[0], "the plant's A"
        else:
            n, source = np.asarray(x0, float).size, "x0 itself"
        m = None
    monitors = _check_monitors(monitors)
    x = _check_x0(x0, n, source, getattr(design, "X", None), allow_outside)
    names = _names(state_names, getattr(design, "state_names", None), n, "x", "state_names")
    u_names: tuple[str, ...] | None = None
    if m is not None:  # known from the design: check the names now; otherwise at the first command
        u_names = _names(input_names, getattr(design, "input_names", None), m, "u", "input_names")
        _check_columns(names, u_names)
    _reset_controller(controller, x)

    dt = Ts if Ts is not None else 1.0  # the plant's step and the time column without a known Ts
    run = _CoreRun(plant, controller, x, T, dt, Ts, design, names, u_names, input_names, n, m,
                   float(w_tol), tuple(monitors))
    run_lockstep(plant, [run], dt)
    if run.error is not None:
        raise run.error
    return run.finish(run.x)


class _CoreRun:
    """One ``closed_loop`` run as an ``engine.Run``: the controller's command, the checks of what
    the controller and the plant returned, and the premise monitors of each step."""

    def __init__(self, plant, controller, x0, T, dt, Ts, design, names, u_names, input_names, n, m,
                 w_tol, extra: tuple) -> None:
        self.plant, self.controller, self.x, self.steps, self.dt = plant, controller, x0, T, dt
        self.Ts = Ts
        self.design, self.names, self.u_names, self.input_names = design, names, u_names, input_names
        self.n, self.m, self.w_tol, self.done = n, m, w_tol, False
        self.error: ClosedLoopError | None = None
        self.monitors: tuple[Monitor, ...] = premise_monitors(design, w_tol) + extra
        self.rows: list[dict[str, Any]] = []
        self._st: Any = None

    def finish(self, x_last: np.ndarray) -> ClosedLoopRun:
        import pandas as pd  # local: importing the core (e.g. for a design) needs no pandas

        rows = self.rows + [{"step": len(self.rows), "time": len(self.rows) * self.dt,
                             **dict(zip(self.names, x_last)), "status": "end"}]
        return ClosedLoopRun(frame=pd.DataFrame(rows), design=self.design, state_names=self.names,
                             input_names=self.u_names or (), Ts=self.Ts,
                             w_tol=self.w_tol,
                             premises=tuple(m.name for m in self.monitors if m.premise))

    def _fail(self, k: int, message: str) -> None:
        self.error = ClosedLoopError(message, step=k, run=self.finish(self.x))
        self.done = True

    def command(self, k: int) -> np.ndarray:
        st = self.controller.command(self.x)
        n, name = self.n, type(self.controller).__name__
        missing = [a for a in ("u", "u_nom", "x_nom", "status", "fallback") if not hasattr(st, a)]
        if missing:
            raise ClosedLoopError(f"closed_loop: controller {name}.command returned a "
                                  f"{type(st).__name__} without {missing} at step {k}; return a "
                                  f"workbench.control.mpc.ControlStep (u, u_nom, x_nom, status, fallback)",
                                  step=k, run=self.finish(self.x))
        if self.m is None:
            self.m = np.asarray(st.u).size if np.ndim(st.u) == 1 else 0
        if self.u_names is None:
            self.u_names = _names(self.input_names, getattr(self.design, "input_names", None), self.m,
                                  "u", "input_names")
            _check_columns(self.names, self.u_names)
        u, u_nom, x_nom = _vector(st.u, self.m), _vector(st.u_nom, self.m), np.asarray(st.x_nom, float)
        if u is None or u_nom is None or x_nom.shape != (n,):
            raise ClosedLoopError(f"closed_loop: controller {name}.command returned at "
                                  f"step {k} u {_describe(st.u)}, u_nom {_describe(st.u_nom)}, x_nom "
                                  f"{_describe(st.x_nom)}; expected finite u, u_nom of length {self.m} "
                                  f"and x_nom of length {n}", step=k, run=self.finish(self.x))
        self._st, self._u, self._u_nom, self._x_nom = st, u, u_nom, x_nom
        return u

    def advance(self, k: int, x_next_raw: np.ndarray) -> None:
        n, x, u = self.n, self.x, self._u
        x_next = _vector(x_next_raw, n)
        if x_next is None:
            self._fail(k, f"closed_loop: plant {type(self.plant).__name__}.step returned at step {k} "
                          f"{_describe(x_next_raw)}; expected a finite vector of length n = {n}")
            return
        step = StepRecord(k=k, x=x, u=u, x_next=x_next, x_nom=self._x_nom, u_nom=self._u_nom,
                          status=self._st.status, fallback=self._st.fallback)
        values = {mon.name: mon.observe(step) for mon in self.monitors}
        w = (realised_disturbance(np.asarray(self.design.A, float), np.asarray(self.design.B, float), x, u,
                                  x_next) if self.design is not None
             else np.full(n, np.nan))
        premises = {mon.name: values[mon.name] for mon in self.monitors if mon.premise}
        others = {name: v for name, v in values.items() if name not in premises}
        self.rows.append({"step": k, "time": k * self.dt, **dict(zip(self.names, x)),
                          **{s + "_nom": v for s, v in zip(self.names, self._x_nom)},
                          **dict(zip(self.u_names, u)),
                          **{s + "_nom": v for s, v in zip(self.u_names, self._u_nom)},
                          "status": self._st.status, "fallback": self._st.fallback, **premises,
                          **{"w_" + s: v for s, v in zip(self.names, w)}, **others,
                          "certified": float(all(v == 1.0 for v in premises.values()))})
        self.x = x_next


__all__ = ["ClosedLoopError", "ClosedLoopRun", "closed_loop", "Controller", "FunctionPlant",
           "LinearPlant", "Plant", "PREMISES", "RunMetrics", "W_TOL", "realised_disturbance", "w_in_W"]
