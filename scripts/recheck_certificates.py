#!/usr/bin/env python3
"""Re-check exported RPI certificates in ball arithmetic, without the workbench package.

Usage: python scripts/recheck_certificates.py DIR [--strict]

Reads every ``*.json`` in DIR written by ``workbench certificates --export DIR`` (format
version 2; version 1 files carry no multipliers) and re-checks each certificate using only
numpy, json, fractions and python-flint (arb). One line per certificate: file, certificate,
disturbance model, the file's status, the re-check's result and the smallest pivot lower bound.
Exit status 1 if a certificate the file calls proved does not re-check (or, with ``--strict``,
is skipped), 2 on a usage error.

What is re-checked, for e⁺ = A_cl e + w, w ∈ W and the stored set E (every float read from the
file is an exact dyadic rational; the residual ρ = A_cl c_E + w_c − c_E is exact, in Fractions):

* Ellipsoid E = {x : (x − c)ᵀQ⁻¹(x − c) ≤ 1}, box or zonotope W, multipliers τ_i (one per vertex
  ω_i of W − w_c, in the order: sign vectors σ over a box's coordinates with positive radius /
  a zonotope's non-zero generators, σ_j = 2·bit_j(i) − 1): with P = Q⁻¹ (enclosed in balls) and
  w̃_i = ρ + Gσ_i, the S-lemma matrix
      M_i = [[τ_i P − AᵀPA, −AᵀPw̃_i], [−w̃_iᵀPA, 1 − τ_i − w̃_iᵀPw̃_i]]
  must be positive definite; its LDLᵀ pivots are those of S = τP − AᵀPA and the Schur
  complement 1 − τ − w̃ᵀ(P + PAS⁻¹AᵀP)w̃, each required certainly > 0. (S-lemma: exact for one
  quadratic constraint, so these multipliers exist iff E is RPI, up to the back-off.)
* Ellipsoid E and ellipsoidal W (or a box / zonotope W relaxed to {Gσ : σᵀσ ≤ m}): the
  two-multiplier matrix [[τP − AᵀPA, −AᵀPG, −AᵀPρ], [−GᵀPA, μΠ − GᵀPG, −GᵀPρ],
  [−ρᵀPA, −ρᵀPG, 1 − τ − μ − ρᵀPρ]] (G = I, Π = Q_W⁻¹; or G, Π = I/m): sufficient, not necessary.
* A switched model (``A_cl_modes``): the above per mode, with the mode's multipliers.
* The mRPI zonotope F(α, s) for a box / zonotope W (the Raković et al. 2005 theorem as the package
  applies it): in arb, U ≥ max_i Σ_j |(A^s G̃)_ij|/r_i, e = Σ_k Σ_cols |Ĝ_k − (1 − α)⁻¹A^k G̃|,
  room R = (α − U)/(1 − α), and e + |A|e + |d| ≤ R·r componentwise, d = A ĉ + w_c − ĉ exactly.
  The mRPI set of an ellipsoidal W is proved in the package with float bounds on a Cholesky and
  an SVD (not ball arithmetic) for shapes it must recompute bit for bit: it is SKIPPED here, and
  the output says so.
"""

from __future__ import annotations

import json
import math
import sys
from fractions import Fraction
from pathlib import Path

import numpy as np
from flint import arb, arb_mat, ctx

PRECISIONS = (128, 256)
EPS = float(np.finfo(float).eps)


class Fail(Exception):
    """The certificate does not re-check (the message says why)."""


class Skip(Exception):
    """The certificate is not of a kind this script re-checks (the message says why)."""


# ----------------------------------------------------------------------------- reading
def _arr(v, ndim: int, where: str) -> np.ndarray:
    a = np.asarray(v, dtype=float)
    if a.ndim != ndim or not np.all(np.isfinite(a)):
        raise Fail(f"{where}: expected a finite {ndim}-D array")
    return a


def read_set(d: dict, where: str) -> dict:
    if not isinstance(d, dict) or "type" not in d:
        raise Fail(f"{where}: not a set")
    kind = d["type"]
    if kind == "box":
        r = _arr(d["radius"], 1, where + ".radius")
        if np.any(r < 0):
            raise Fail(f"{where}.radius: negative entries")
        return {"type": "box", "center": _arr(d["center"], 1, where + ".center"), "radius": r}
    if kind == "zonotope":
        return {"type": "zonotope", "center": _arr(d["center"], 1, where + ".center"),
                "G": _arr(d["generators"], 2, where + ".generators")}
    if kind == "ellipsoid":
        return {"type": "ellipsoid", "center": _arr(d["center"], 1, where + ".center"),
                "Q": _arr(d["shape"], 2, where + ".shape")}
    raise Skip(f"{where}: a set of type {kind!r} (box, zonotope and ellipsoid are re-checked)")


def frac(x) -> Fraction:
    return x if isinstance(x, Fraction) else Fraction(float(x))


def ball(x) -> arb:
    x = frac(x)
    return arb(x.numerator) / arb(x.denominator)


def ball_matrix(X) -> arb_mat:
    return arb_mat([[ball(v) for v in row] for row in X])


def residual(A: np.ndarray, c_E, w_c) -> list[Fraction]:
    """ρ = A c_E + w_c − c_E exactly."""
    n = A.shape[0]
    cf, wf = [frac(x) for x in c_E], [frac(x) for x in w_c]
    return [sum((frac(A[i, j]) * cf[j] for j in range(n) if A[i, j] and cf[j]), Fraction(0)) + wf[i] - cf[i]
            for i in range(n)]


def sign_vectors(m: int) -> np.ndarray:
    if m == 0:
        return np.zeros((1, 0))
    bits = (np.arange(2**m)[:, None] >> np.arange(m)[None, :]) & 1
    return 2.0 * bits - 1.0


def centred_generators(W: dict) -> list[list[Fraction]]:
    """G of W − w_c for the vertex check: a box's positive radii (as columns), a zonotope's
    non-zero generators."""
    n = len(W["center"])
    if W["type"] == "box":
        keep = np.flatnonzero(W["radius"] > 0)
        G = [[Fraction(0)] * len(keep) for _ in range(n)]
        for j, i in enumerate(keep):
            G[i][j] = frac(W["radius"][i])
        return G
    if W["type"] == "zonotope":
        Gf = W["G"][:, np.linalg.norm(W["G"], axis=0) > 0]
        return [[frac(x) for x in row] for row in Gf]
    raise Skip(f"W of type {W['type']} has no vertex form")


# ----------------------------------------------------------------------------- ball algebra
def ldl_pivots(M: arb_mat) -> list[arb]:
    """LDLᵀ pivots of a symmetric ball matrix (lower triangle), up to the first not certainly > 0."""
    n = M.nrows()
    a = [[M[i, j] for j in range(i + 1)] for i in range(n)]
    piv = []
    for k in range(n):
        d = a[k][k]
        piv.append(d)
        if not d > 0:
            return piv
        for i in range(k + 1, n):
            lik = a[i][k] / d
            for j in range(k + 1, i + 1):
                a[i][j] = a[i][j] - lik * a[j][k]
    return piv


def low(x: arb) -> float:
    lo = float(x.lower())
    return float(np.nextafter(lo, -np.inf)) if arb(lo) > x.lower() else lo


def sym_inverse(Q: arb_mat) -> arb_mat:
    try:
        P = Q.inv()
    except (ZeroDivisionError, ValueError):
        raise Fail("a shape matrix is not invertible in ball arithmetic") from None
    return (P + P.transpose()) * arb(0.5)


def with_precision(fn, *args):
    """fn(*args) at each precision in turn until it passes (Fail from the last one propagates)."""
    saved = ctx.prec
    try:
        for k, bits in enumerate(PRECISIONS):
            ctx.prec = bits
            try:
                return fn(*args) + (bits,)
            except Fail:
                if k == len(PRECISIONS) - 1:
                    raise
    finally:
        ctx.prec = saved


# ----------------------------------------------------------------------------- ellipsoid checks
def vertex_check(Q, scale, A, rho, G, tau) -> tuple[float]:
    """Every vertex's S-lemma matrix ≻ 0 (module docstring); returns (smallest pivot lower bound,)."""
    n = A.shape[0]
    m = len(G[0]) if G else 0
    sig = sign_vectors(m)
    tau = np.asarray(tau, float)
    if tau.shape != (len(sig),):
        raise Fail(f"{tau.size} multipliers for {len(sig)} vertices of W")
    if not np.all(np.isfinite(tau)) or np.any(tau < 0):
        raise Fail("a multiplier is negative or not finite")
    P = sym_inverse(ball_matrix(Q) * (ball(scale) * ball(scale)))
    Aa = ball_matrix(A)
    AtP = Aa.transpose() * P
    AtPA = AtP * Aa
    Ga = ball_matrix(G) if m else arb_mat(n, 0)
    rho_a = arb_mat([[ball(x)] for x in rho])
    worst = math.inf
    values, index = np.unique(tau, return_inverse=True)
    for g, t in enumerate(values):
        rows = sig[index == g]
        S = P * arb(float(t)) - AtPA
        piv = ldl_pivots(S)
        worst = min(worst, min(low(d) for d in piv))
        if len(piv) < n or not piv[-1] > 0:
            raise Fail(f"tau = {t!r}: tau P - A'PA is not certainly positive definite (smallest pivot >= {worst:.3e})")
        R = P + AtP.transpose() * S.solve(AtP)
        schur = arb(1) - arb(float(t)) - quadratic_max(R, Ga, rho_a, rows, m)
        worst = min(worst, low(schur))
        if not schur > 0:
            raise Fail(f"tau = {t!r}: a Schur complement 1 - tau - w'Rw is not certainly positive "
                       f"(lower bound {low(schur):.3e})")
    return (worst,)


def quadratic_max(R, Ga, rho_a, rows, m) -> arb:
    """A ball above max over the sign vectors σ (rows) of (ρ + Gσ)ᵀR(ρ + Gσ): the arb matrices
    H = GᵀRG, g = GᵀRρ, c₀ = ρᵀRρ at their float midpoints for all σ at once, plus the balls'
    distance to those midpoints and the float sums' error (N = m² + m + 1 exact terms,
    ≤ 2N·u·Σ|terms|)."""
    c0 = (rho_a.transpose() * R * rho_a)[0, 0]
    if m == 0:
        return c0
    GtR = Ga.transpose() * R
    H, g = GtR * Ga, GtR * rho_a
    Hm = np.array([[float(H[i, j].mid()) for j in range(m)] for i in range(m)])
    gm = np.array([float(g[i, 0].mid()) for i in range(m)])
    c0m = float(c0.mid())
    dev = abs(c0 - arb(c0m)) + 2 * sum((abs(g[i, 0] - arb(gm[i])) for i in range(m)), arb(0)) \
        + sum((abs(H[i, j] - arb(Hm[i, j])) for i in range(m) for j in range(m)), arb(0))
    terms = arb(abs(c0m)) + 2 * sum((arb(abs(x)) for x in gm), arb(0)) + sum((arb(abs(x)) for x in Hm.ravel()), arb(0))
    q = c0m + 2.0 * (rows @ gm) + ((rows @ Hm) * rows).sum(axis=1)
    return arb(float(q.max())) + (arb(2 * (m * m + m + 1)) * arb(EPS) * terms + dev).upper()


def two_multiplier_check(Q, scale, A, rho, W, tau, mu) -> tuple[float]:
    """The two-multiplier S-procedure matrix ≻ 0 (module docstring)."""
    if not (math.isfinite(tau) and math.isfinite(mu) and tau >= 0 and mu >= 0):
        raise Fail("a multiplier is negative or not finite")
    n = A.shape[0]
    P = sym_inverse(ball_matrix(Q) * (ball(scale) * ball(scale)))
    if W["type"] == "ellipsoid":
        Ga = ball_matrix(np.eye(n))
        Pi = sym_inverse(ball_matrix(W["Q"]))
    else:  # W − w_c ⊆ {Gσ : σᵀσ ≤ m}, G = diag(radius) (all n columns) or the generators
        G = np.diag(W["radius"]) if W["type"] == "box" else W["G"]
        Ga = ball_matrix(G)
        m = G.shape[1]
        Pi = arb_mat(m, m)
        for i in range(m):
            Pi[i, i] = arb(1) / m
    p = Ga.ncols()
    Aa = ball_matrix(A)
    rho_a = [ball(x) for x in rho]
    F = arb_mat([[Aa[i, j] for j in range(n)] + [Ga[i, j] for j in range(p)] + [rho_a[i]] for i in range(n)])
    FtPF = F.transpose() * P * F
    size = n + p + 1
    D = arb_mat(size, size)
    for i in range(n):
        for j in range(n):
            D[i, j] = arb(float(tau)) * P[i, j]
    for i in range(p):
        for j in range(p):
            D[n + i, n + j] = arb(float(mu)) * Pi[i, j]
    D[size - 1, size - 1] = arb(1) - arb(float(tau)) - arb(float(mu))
    piv = ldl_pivots(D - FtPF)
    worst = min(low(d) for d in piv)
    if len(piv) < size or not piv[-1] > 0:
        raise Fail(f"the two-multiplier matrix is not certainly positive definite (pivot {len(piv)} of {size}, "
                   f"lower bound {worst:.3e})")
    return (worst,)


def exact_center(S: dict) -> list[Fraction]:
    return [frac(x) for x in S["center"]]


def ellipsoid_check(E: dict, A: np.ndarray, W: dict, proof: dict | None) -> tuple[float, int]:
    """Re-check one (E, A_cl, W) from the proof's multipliers; (smallest pivot, bits)."""
    mult = (proof or {}).get("multipliers")
    if not isinstance(mult, dict) or "tau" not in mult:
        raise Fail("the proof carries no multipliers (a format-1 file, or not an ellipsoid proof)")
    scale = float(mult.get("scale", 1.0))
    rho = residual(A, exact_center(E), exact_center(W))
    if isinstance(mult["tau"], list):
        if W["type"] not in ("box", "zonotope"):
            raise Fail(f"per-vertex multipliers for W of type {W['type']}")
        return with_precision(vertex_check, E["Q"], scale, A, rho, centred_generators(W), mult["tau"])
    if "mu" not in mult:
        raise Fail("a single multiplier tau without mu")
    return with_precision(two_multiplier_check, E["Q"], scale, A, rho, W, float(mult["tau"]), float(mult["mu"]))


# ----------------------------------------------------------------------------- mRPI zonotope
def mrpi_check(F: dict, A: np.ndarray, W: dict, doc: dict) -> tuple[float, int]:
    """The mRPI theorem for the stored zonotope F(α, s) and a box / zonotope W (module docstring)."""
    if F["type"] != "zonotope":
        raise Fail(f"the mRPI set is a {F['type']}, expected a zonotope")
    params = doc.get("params") if isinstance(doc.get("params"), dict) else {}
    stored = doc.get("proof") if isinstance(doc.get("proof"), dict) else {}
    s = params.get("s", stored.get("s"))
    alpha = params.get("alpha", stored.get("alpha"))
    if s is None or alpha is None:
        raise Fail("the file records no s and alpha")
    s, alpha = int(s), float(alpha)
    if not (0.0 <= alpha < 1.0) or s < 1:
        raise Fail(f"alpha = {alpha}, s = {s}: needs 0 <= alpha < 1 and s >= 1")
    n = A.shape[0]
    lift = params.get("lift")
    if W["type"] == "box":
        keep = W["radius"] > 0
        G0 = np.diag(W["radius"])[:, keep]
    else:
        G0 = W["G"]
    if lift is None:
        if W["type"] != "box":
            raise Fail("a zonotope W without a lift has no absorbing box")
        Gs, absorb = np.diag(W["radius"]), W["radius"]
    else:
        absorb = np.asarray(lift, float)
        Gs = np.hstack([G0, np.diag(absorb)])
    if not np.all(absorb > 0):
        raise Fail("the absorbing box has a zero width")
    m = Gs.shape[1]
    if F["G"].shape != (n, s * m):
        raise Fail(f"the set has generators {F['G'].shape}, F(alpha, s) has {(n, s * m)}")
    d = residual(A, F["center"], W["center"])
    rho_abs = float(max(abs(np.linalg.eigvals(np.abs(A)))))
    bits = 128 + int(math.ceil(s * math.log2(max(rho_abs, 1.0))))
    saved = ctx.prec
    try:
        for _ in range(4):
            ctx.prec = bits
            ok, margin = _mrpi_balls(A, Gs, absorb, F["G"].reshape(n, s, m), alpha, d)
            if ok or margin is not None:
                break
            bits *= 2
    finally:
        ctx.prec = saved
    if not ok:
        raise Fail("the mRPI theorem's inequalities are not certain in ball arithmetic"
                   + ("" if margin is None else f" (worst slack {margin:.3e})"))
    return margin, bits


def _mrpi_balls(A, Gs, absorb, G_hat, alpha, d) -> tuple[bool, float | None]:
    """(proved, smallest slack of R·r_i − (e + |A|e + |d|)_i, None if the balls are too wide to tell)."""
    n, s, m = G_hat.shape
    Aa, Ga = ball_matrix(A), ball_matrix(Gs)
    al = arb(float(alpha))
    inv = 1 / (1 - al)
    Pk = arb_mat(n, n)
    for i in range(n):
        Pk[i, i] = 1
    err = [arb(0)] * n
    for k in range(s):
        X = Pk * Ga
        for i in range(n):
            acc = err[i]
            for j in range(m):
                acc += abs(arb(float(G_hat[i, k, j])) - X[i, j] * inv)
            err[i] = acc
        Pk = Aa * Pk
    Y = Pk * Ga  # A^s G̃
    U = max((sum((abs(Y[i, j]) for j in range(m)), arb(0)) / arb(float(absorb[i])) for i in range(n)),
            key=lambda b: float(b.upper()))
    room = (al - U) / (1 - al)
    absA = np.abs(A)
    slack = []
    for i in range(n):
        need = err[i] + sum((arb(float(absA[i, j])) * err[j] for j in range(n)), arb(0)) + abs(ball(d[i]))
        slack.append(room * arb(float(absorb[i])) - need)
    slack.append(al - U)
    if all(x > 0 for x in slack):
        return True, min(low(x) for x in slack)
    if any(x < 0 for x in slack):
        return False, min(float(x.mid()) for x in slack)
    return False, None


# ----------------------------------------------------------------------------- one file
def recheck(doc: dict) -> tuple[str, float, int]:
    """(what the smallest bound is of, its value, bits) for a certificate that re-checks; Fail
    (does not re-check) or Skip (not re-checkable here) otherwise."""
    if doc.get("format_version", 1) not in (1, 2):
        raise Fail(f"format_version {doc.get('format_version')!r} (1 and 2 are read)")
    if doc.get("set") is None:
        raise Skip("no set")
    if doc.get("certificate") == "mrpi-eps" and isinstance(doc.get("W"), dict) and doc["W"].get("type") == "ellipsoid":
        raise Skip("mRPI set of an ellipsoidal W (a Minkowski sum of ellipsoids): the package proves it with "
                   "float bounds on a Cholesky and an SVD of shapes it recomputes bit for bit, which is not a "
                   "ball-arithmetic check this script can repeat from the file")
    E = read_set(doc["set"], "set")
    W = read_set(doc["W"], "W")
    proof = doc.get("proof") if isinstance(doc.get("proof"), dict) else None
    if "A_cl_modes" in doc:
        modes = [_arr(M, 2, "A_cl_modes[]") for M in doc["A_cl_modes"]]
        per_mode = (proof or {}).get("check_rpi")
        if E["type"] != "ellipsoid":
            raise Skip(f"a switched {E['type']} set (ellipsoids are re-checked)")
        if not isinstance(per_mode, list) or len(per_mode) != len(modes):
            raise Fail("the proof carries no per-mode proofs with multipliers (proof.check_rpi)")
        worst, bits = math.inf, 0
        for i, (M, pm) in enumerate(zip(modes, per_mode)):
            try:
                v, b = ellipsoid_check(E, M, W, pm if isinstance(pm, dict) else None)
            except Fail as exc:
                raise Fail(f"mode {i}: {exc}") from None
            worst, bits = min(worst, v), max(bits, b)
        return "smallest pivot lower bound (all modes)", worst, bits
    A = _arr(doc["A_cl"], 2, "A_cl")
    if doc.get("certificate") == "mrpi-eps":
        v, b = mrpi_check(E, A, W, doc)
        return "smallest slack of the mRPI theorem's inequalities", v, b
    if E["type"] != "ellipsoid":
        raise Skip(f"a {E['type']} set: polytope sets are proved by the exact facet test, which carries no "
                   f"multipliers")
    v, b = ellipsoid_check(E, A, W, proof)
    return "smallest pivot lower bound", v, b


def main(argv: list[str]) -> int:
    args = [a for a in argv if not a.startswith("--")]
    strict = "--strict" in argv
    if len(args) != 1 or not Path(args[0]).is_dir():
        print(__doc__.splitlines()[2], file=sys.stderr)
        return 2
    files = sorted(Path(args[0]).glob("*.json"))
    if not files:
        print(f"recheck: no *.json in {args[0]}", file=sys.stderr)
        return 2
    failed = skipped = proved = 0
    for path in files:
        try:
            doc = json.loads(path.read_text())
        except (OSError, ValueError) as exc:
            print(f"{path.name}: unreadable ({exc})")
            failed += 1
            continue
        claim = doc.get("status") if isinstance(doc, dict) else None
        name = f"{path.name}  {doc.get('certificate', '?')}  {doc.get('disturbance', '?')}  [file: {claim}]"
        try:
            what, worst, bits = recheck(doc)
        except Skip as exc:
            if claim == "proved":
                skipped += 1
                print(f"{name}  SKIPPED: {exc}")
            else:
                print(f"{name}  not claimed proved: {exc}")
            continue
        except (Fail, KeyError, TypeError, ValueError, ZeroDivisionError) as exc:
            if claim == "proved":
                failed += 1
                print(f"{name}  NOT proved: {exc}")
            else:
                print(f"{name}  not proved (not claimed): {exc}")
            continue
        proved += 1
        print(f"{name}  re-checked proved; {what} {worst:.3e} ({bits} bits)")
    print(f"# {proved} re-checked proved, {failed} claimed proved but not re-checked, {skipped} skipped")
    return 1 if failed or (strict and skipped) else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
