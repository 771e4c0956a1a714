"""Self-validating ellipsoid proofs: S-procedure multipliers checked in ball arithmetic.

A proved ellipsoid carries its multipliers (``Proof.multipliers``); ``proved`` rests on an LDLᵀ
of the S-lemma matrices in arb. The exported files carry them too, and
``scripts/recheck_certificates.py`` re-checks them with numpy, json and python-flint only.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from flint import arb_mat

import workbench.certificates.exact as exact
from workbench.certificates.base import Certificate
from workbench.certificates.exact import (ball_check_two_multiplier, ball_check_vertices, check_rpi,
                                          ldl_pivots)
from workbench.certificates.export import export_certificate, load_certificate
from workbench.sets import Box, Ellipsoid

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = ROOT / "scripts" / "recheck_certificates.py"

# 2-D closed form: A = aI, W = [−d, d]², E = the disc of radius r about 0. In z = x/r the
# vertex problem is max_{‖z‖≤1} ‖az + b‖ with ‖b‖ = √2·d/r: γ = a + √2·d/r, and the secular
# root (the S-lemma multiplier) is τ = a² + a‖b‖ = a·γ for every vertex.
A2 = 0.5
D2 = 0.1
R_TIGHT = math.sqrt(2.0) * D2 / (1.0 - A2)  # γ = 1 exactly


def _disc(r: float) -> Ellipsoid:
    return Ellipsoid(Q=np.eye(2) * r * r)


def _box() -> Box:
    return Box.symmetric(np.array([D2, D2]))


def test_ldl_pivots_closed_form():
    piv = ldl_pivots(arb_mat([[4, 2], [2, 3]]))
    # 4 and the Schur complement 3 − 2²/4 = 2
    assert [float(p.mid()) for p in piv] == [4.0, 2.0]
    # an indefinite matrix stops at the first pivot that is not certainly positive
    piv = ldl_pivots(arb_mat([[1, 2, 0], [2, 1, 0], [0, 0, 1]]))
    assert len(piv) == 2 and float(piv[1].mid()) == -3.0


def test_disc_multiplier_is_a_times_gamma():
    r = 1.01 * R_TIGHT
    p = check_rpi(_disc(r), A2 * np.eye(2), _box())
    gamma = A2 + math.sqrt(2.0) * D2 / r
    assert p.verdict == "proved"
    assert p.growth == pytest.approx(gamma, rel=1e-12)
    m = p.multipliers
    assert m["form"] == "s-lemma per vertex" and len(m["tau"]) == 4
    assert np.allclose(m["tau"], A2 * gamma, rtol=1e-9, atol=0)
    bc = m["ball_check"]
    assert bc["proved"] and bc["groups"] == 1 and bc["min_pivot_lower"] > 0
    # the last pivot is 1 − τ − w̃ᵀRw̃ = 1 − γ² in z-coordinates, up to the congruence: positive, < 1
    assert bc["min_pivot_lower"] < 1.0


def test_tight_set_shrunk_is_not_proved():
    A = A2 * np.eye(2)
    shrunk = _disc(R_TIGHT * (1.0 - 1e-6))
    p = check_rpi(shrunk, A, _box())
    assert not p.proved
    # the multipliers of a slightly larger proved disc do not prove the shrunk one (the S-lemma is
    # exact: no multiplier can, since the shrunk disc is not RPI)
    ok = check_rpi(_disc(R_TIGHT * (1.0 + 1e-6)), A, _box())
    assert ok.proved
    rho = exact._exact_rho(shrunk, A, _box())
    G, signs, _, _ = exact._vertex_structure(_box())
    res = ball_check_vertices(shrunk.Q, A, rho, G, signs, ok.multipliers["tau"])
    assert not res["proved"] and "Schur complement" in res["reason"]


def test_fooled_float_pass_gives_undecided(monkeypatch):
    """A float pass that reports 10% too little growth calls a non-RPI disc proved; the ball check
    of its multipliers must not, and the verdict is undecided (never refuted without a witness)."""
    real = exact.trust_region_max

    def optimistic(H, G, beta):
        value, lam, Z = real(H, G, beta)
        return 0.81 * value, lam, Z

    monkeypatch.setattr(exact, "trust_region_max", optimistic)
    p = check_rpi(_disc(R_TIGHT * 0.95), A2 * np.eye(2), _box())
    assert p.verdict == "undecided"
    assert "ball-arithmetic check" in p.reason
    assert p.multipliers is not None and not p.multipliers["ball_check"]["proved"]


def test_two_multiplier_ellipsoidal_w():
    """A = aI, W = disc of radius d, E = disc of radius r: γ = a + d/r, proved with (τ, μ)."""
    d, r = 0.1, 0.25
    W = Ellipsoid(Q=np.eye(2) * d * d)
    p = check_rpi(_disc(r), A2 * np.eye(2), W)
    assert p.verdict == "proved"
    m = p.multipliers
    assert m["form"].startswith("two-multiplier") and m["tau"] > 0 and m["mu"] > 0
    assert m["ball_check"]["proved"]
    # (τ, μ) with τ + μ ≥ 1 leave the corner entry 1 − τ − μ − ρᵀPρ negative: not proved
    bad = ball_check_two_multiplier(_disc(r).Q, A2 * np.eye(2), exact._exact_rho(_disc(r), A2 * np.eye(2), W),
                                    np.eye(2), None, 0.6, 0.6, Q_W=W.Q)
    assert not bad["proved"]


def test_offset_sets_carry_exact_residual():
    """E and W away from the origin: the ball check works on w̃ = ρ + ω with ρ exact."""
    c_w = np.array([3.0, -2.0])
    W = Box.symmetric(np.array([D2, D2]), c_w)
    c_E = np.linalg.solve(np.eye(2) - A2 * np.eye(2), c_w)  # the fixed point (exact here: 2c_w)
    E = Ellipsoid(Q=np.eye(2) * (1.01 * R_TIGHT) ** 2, c=c_E)
    p = check_rpi(E, A2 * np.eye(2), W)
    assert p.proved and p.multipliers["ball_check"]["proved"]


def _export_small(tmp_path: Path) -> Path:
    A = A2 * np.eye(2)
    E, W = _disc(1.01 * R_TIGHT), _box()
    cert = Certificate("lmi-trace", E, heuristic=False, proof=check_rpi(E, A, W), A_cl=A, W=W,
                       disturbance="test-box")
    return export_certificate(cert, tmp_path)


def _run_script(directory: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-I", str(SCRIPT), str(directory)], capture_output=True, text=True,
                          timeout=300)


def test_script_rechecks_and_rejects_perturbed_multipliers(tmp_path):
    path = _export_small(tmp_path)
    doc = json.loads(path.read_text())
    assert doc["format_version"] == 2 and len(doc["proof"]["multipliers"]["tau"]) == 4
    ok = _run_script(tmp_path)
    assert ok.returncode == 0, ok.stdout + ok.stderr
    assert "re-checked proved" in ok.stdout
    # τ below ‖A‖²_P = a²: τP − AᵀPA is indefinite
    for bad_tau in (0.1 * A2 * A2, 0.9):
        doc["proof"]["multipliers"]["tau"] = [bad_tau] * 4
        path.write_text(json.dumps(doc))
        bad = _run_script(tmp_path)
        assert bad.returncode == 1, bad.stdout
        assert "NOT proved" in bad.stdout
    # a missing multiplier is not proved either
    doc["proof"]["multipliers"]["tau"] = [A2] * 3
    path.write_text(json.dumps(doc))
    assert _run_script(tmp_path).returncode == 1


def test_script_uses_no_workbench_module(tmp_path):
    _export_small(tmp_path)
    code = ("import runpy, sys\n"
            f"sys.argv = ['recheck', {str(tmp_path)!r}]\n"
            "try:\n"
            f"    runpy.run_path({str(SCRIPT)!r}, run_name='__main__')\n"
            "except SystemExit as exc:\n"
            "    assert exc.code == 0, exc.code\n"
            "bad = sorted(m for m in sys.modules if m == 'workbench' or m.startswith('workbench.'))\n"
            "assert not bad, bad\n"
            "bad = sorted(m for m in ('scipy', 'cvxpy', 'pandas') if m in sys.modules)\n"
            "assert not bad, bad\n")
    res = subprocess.run([sys.executable, "-I", "-c", code], capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stdout + res.stderr
    text = SCRIPT.read_text()
    assert "import workbench" not in text and "from workbench" not in text


def test_format_1_file_still_loads_and_reproves(tmp_path):
    path = _export_small(tmp_path)
    doc = json.loads(path.read_text())
    doc["format_version"] = 1
    doc["proof"].pop("multipliers")
    path.write_text(json.dumps(doc))
    loaded = load_certificate(path)
    assert loaded.proved and loaded.exact.multipliers["ball_check"]["proved"]
    doc["format_version"] = 3
    path.write_text(json.dumps(doc))
    with pytest.raises(ValueError, match="format_version"):
        load_certificate(path)


@pytest.mark.slow
def test_every_exported_certificate_rechecks(tmp_path):
    """The paper's scenario: every certificate of ``workbench certificates --export`` (and the
    switched-delay ones it writes) that is proved re-checks from its multipliers in ball
    arithmetic, by the standalone script."""
    out = tmp_path / "certs"
    res = subprocess.run([sys.executable, "-m", "workbench.cli", "certificates", "--export", str(out)],
                         capture_output=True, text=True, timeout=3600)
    assert res.returncode == 0, res.stderr[-2000:]
    files = sorted(out.glob("*.json"))
    assert any(f.name.startswith("switched-") for f in files)
    claimed = [f.name for f in files if json.loads(f.read_text())["status"] == "proved"]
    assert len(claimed) >= 10
    run = _run_script(out)
    assert run.returncode == 0, run.stdout
    lines = {ln.split()[0]: ln for ln in run.stdout.splitlines() if ln and not ln.startswith("#")}
    for name in claimed:
        line = lines[name]
        if name.startswith("mrpi-eps__ellipsoidal"):
            assert "SKIPPED: mRPI set of an ellipsoidal W" in line
        else:
            assert "re-checked proved" in line, line


def test_polytope_w_checked_vertex_by_vertex():
    """An H-polytope W (the same square as the box) takes the explicit-vertex path: same verdict,
    same multipliers as the box."""
    from workbench.sets import HPolytope

    Wh = HPolytope(A=np.vstack([np.eye(2), -np.eye(2)]), b=np.full(4, D2))
    E = _disc(1.01 * R_TIGHT)
    ph, pb = check_rpi(E, A2 * np.eye(2), Wh), check_rpi(E, A2 * np.eye(2), _box())
    assert ph.proved and pb.proved
    assert ph.multipliers["vertex_order"] == "polytope: its vertices"
    assert np.allclose(ph.multipliers["tau"], A2 * pb.growth, rtol=1e-9)
