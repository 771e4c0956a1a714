"""One proof type: products, switched modes and repairs all answer with ``exact.Proof``.

Checked here against closed forms and checks written in this file:

* a product E₁ × E₂ on a 4-state system with two 2-state blocks: its proof is the conjunction
  of the block proofs, each block's disturbance rebuilt here (proj W ⊕ the interval hull
  √(a_iᵀQ_c a_i) of the coupling), and a proved product keeps sampled successors inside;
* a refuted product's witness really leaves the product (e ∈ E, w ∈ W recomputed here);
* a block refuted only through its (loose) coupling hull gives ``undecided``, never ``refuted``:
  the product is RPI there, by the support inequality h_{A₁₁E₁ ⊕ A₁₂E₂ ⊕ W₁} ≤ h_{E₁} on a
  dense circle of directions;
* switched modes: proved iff every mode is, a refuted mode's witness violates that mode;
* the repair: the smallest inflation of the disc for A = aI, W = box(r) is t* = r√2/(1 − a);
* a switched export in the old record layout (before ``Proof.parts``) loads and re-proves.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from workbench.certificates import VERDICTS, conjunction
from workbench.certificates.codesign import (
    ProductTube,
    block_disturbance,
    codesign,
    codesign_product,
    exact_check_product,
    joint_blocks,
    repair_product,
)
from workbench.certificates.exact import Proof, check_rpi, smallest_inflation
from workbench.certificates.export import load_certificate
from workbench.certificates.switched import (
    api_mode_checks,
    exact_mode_checks,
    switched_rpi_ellipsoid,
)
from workbench.delay.lifted import lifted_error_modes
from workbench.sets import Box, Ellipsoid, Zonotope

TWO_BLOCKS = (((0, 1), (0,)), ((2, 3), (1,)))


def _hull_disturbance(tube: ProductTube, A: np.ndarray, W: Box, b: int) -> Box:
    """proj_b W ⊕ Box(Σ_{c≠b} hull(A_bc E_c)), the hull's half-width i = √(a_iᵀ Q_c a_i), as a box."""
    sx = list(tube.blocks[b][0])
    r = np.array(W.radius)[sx].copy()
    for c, ((sy, _), Q) in enumerate(zip(tube.blocks, tube.Qs)):
        if c != b:
            Abc = A[np.ix_(sx, list(sy))]
            r += np.sqrt(np.einsum("ij,jk,ik->i", Abc, Q, Abc))
    return Box.symmetric(r, np.array(W.center)[sx])


def _coupled(k: float, w: float = 0.005):
    """Two 2-D blocks, A_bb = 0.5 I, block 1 fed by block 2 through A₁₂ = k[[1, 0.5], [1, −0.5]]."""
    A = np.zeros((4, 4))
    A[:2, :2] = A[2:, 2:] = 0.5 * np.eye(2)
    A[:2, 2:] = k * np.array([[1.0, 0.5], [1.0, -0.5]])
    tube = ProductTube(TWO_BLOCKS, [np.eye(2), np.eye(2)], np.zeros((2, 4)))
    return A, tube, Box.symmetric(np.full(4, w))


def test_the_three_verdicts_and_nothing_else():
    assert VERDICTS == ("proved", "refuted", "undecided")
    with pytest.raises(ValueError):
        Proof("not proved", "m", 1.0, 1.0, 1e-9, 0.0)


def test_a_product_proof_is_the_conjunction_of_its_block_proofs():
    A, tube, W = _coupled(0.2)
    p = exact_check_product(tube, A, W)
    assert len(p.parts) == 2
    for b, part in enumerate(p.parts):
        sx = list(tube.blocks[b][0])
        mine = check_rpi(Ellipsoid(Q=tube.Qs[b]), A[np.ix_(sx, sx)], _hull_disturbance(tube, A, W, b))
        assert part.verdict == mine.verdict == "proved"
        assert part.growth == pytest.approx(mine.growth, rel=1e-12)
    # block 1: 0.5 + the hull of A₁₂E₂ (half-widths √(k²(1 + 0.25))) ⊕ w, at the box corner
    assert p.parts[0].growth == pytest.approx(0.5 + math.sqrt(2) * (0.2 * math.sqrt(1.25) + 0.005), rel=1e-9)
    assert p.parts[1].growth == pytest.approx(0.5 + math.sqrt(2) * 0.005, rel=1e-9)
    assert p.proved and p.growth == max(q.growth for q in p.parts)
    assert check_rpi(tube, A, W).verdict == "proved"  # check_rpi serves the product (rpi_proof)
    # proved: successors of points of E (block boundaries) under the vertices of W stay inside
    rng = np.random.default_rng(0)
    e = rng.standard_normal((4000, 4))
    e[:, :2] /= np.linalg.norm(e[:, :2], axis=1, keepdims=True)
    e[:, 2:] /= np.linalg.norm(e[:, 2:], axis=1, keepdims=True)
    w = W.radius * rng.choice([-1.0, 1.0], (4000, 4))
    assert np.all(tube.gauge(e) <= 1 + 1e-12)
    assert np.max(tube.gauge(e @ A.T + w)) <= 1.0


def test_a_refuted_product_carries_a_witness_that_leaves_the_product():
    A, tube, W = _coupled(0.2)
    small = tube.scaled([0.5, 1.0])  # E₁ halved: 0.5·E₁ ⊕ coupling ⊕ W leaves it
    p = exact_check_product(small, A, W)
    assert p.parts[0].refuted and p.refuted
    e, w = np.asarray(p.witness["e"]), np.asarray(p.witness["w"])
    assert small.gauge(e) <= 1 + 1e-12 and W.contains(w)
    value = small.gauge(A @ e + w)
    assert value == pytest.approx(p.witness["value"], rel=1e-12) and value > 1 + p.margin
    # the one-block tube: the product check is the ellipsoid's own exact check
    E = Ellipsoid(Q=np.diag([0.05, 0.05, 1.0, 1.0]))
    joint = ProductTube(joint_blocks(4, 2), [E.Q], np.zeros((2, 4)))
    pj, pe = exact_check_product(joint, A, W), check_rpi(E, A, W)
    assert pj.verdict == pe.verdict == "refuted"
    assert joint.gauge(A @ pj.witness["e"] + pj.witness["w"]) >= pe.growth_lower * (1 - 1e-12)


def test_a_block_refuted_through_its_loose_hull_leaves_the_product_undecided():
    # the ellipse A₁₂E₂ has semi-axes k√2 and k√2/2 along (1, ±1); its box hull's corner reaches
    # k√(2·1.25) > k√2, so at k = 0.335 the block check fails (1.036) while the product holds (0.98)
    k, w = 0.335, 0.005
    A, tube, W = _coupled(k, w)
    p = exact_check_product(tube, A, W)
    assert p.parts[0].refuted and p.parts[1].proved
    assert p.verdict == "undecided" and p.witness is None
    ang = np.linspace(0.0, 2 * np.pi, 200001)
    eta = np.c_[np.cos(ang), np.sin(ang)]
    A12 = A[:2, 2:]
    h = 0.5 + np.linalg.norm(eta @ A12, axis=1) + w * np.abs(eta).sum(axis=1)  # h_{E₁} = 1
    assert h.max() < 1 - 1e-3
    assert h.max() == pytest.approx(0.5 + k * math.sqrt(2) + w * math.sqrt(2), rel=1e-6)
    # the repair inflates the refuted block only, until the product is proved
    fixed, proof, s = repair_product(tube, A, W, max_scale=1.2)
    assert proof.proved and fixed is not None and s[1] == 1.0 and 1.0 < s[0] <= 1.2 * (1 + 1e-5)


def test_block_disturbance_is_the_hull_computed_here():
    A, tube, W = _coupled(0.2)
    Wb = block_disturbance(tube, A, W, 0)
    mine = _hull_disturbance(tube, A, W, 0)
    np.testing.assert_allclose(Wb.interval_hull()[1], mine.hi, rtol=1e-11)


def test_a_conjunction_refutes_only_when_a_refuted_part_is_necessary_or_a_witness_is_given():
    ok = Proof("proved", "m", 0.9, 0.8, 1e-9, 0.0)
    bad = Proof("refuted", "m", 1.2, 1.1, 1e-9, 0.0, witness={"e": [0.0], "w": [1.0], "value": 1.1})
    assert conjunction([ok, ok], "all", necessary=True).proved
    assert conjunction([ok, bad], "all", necessary=True).refuted
    assert conjunction([ok, bad], "all", necessary=True).witness == bad.witness
    assert conjunction([ok, bad], "all", necessary=False).verdict == "undecided"
    both = conjunction([ok, bad], "all", necessary=False, witness={"e": [0.0], "w": [2.0], "value": 1.05})
    assert both.refuted and both.growth_lower == 1.05 and both.parts == (ok, bad)
    assert json.loads(json.dumps(both.to_json()))["parts"][1]["verdict"] == "refuted"


def test_switched_mode_proofs_and_a_refuted_modes_witness():
    A1, A2 = np.array([[0.5, 0.2], [0.0, 0.4]]), np.array([[0.3, -0.4], [0.2, 0.5]])
    W = Zonotope(G=np.array([[0.1, 0.0], [0.0, 0.05]]))
    cert = switched_rpi_ellipsoid([A1, A2], W)
    assert cert.proved and cert.api_proof.proved
    assert [p.details["mode"] for p in cert.proof.parts] == [0, 1]
    assert cert.proof.growth == max(p.growth for p in cert.proof.parts) <= 1 - 1e-9
    # a third mode that expands: the conjunction is refuted with that mode's witness
    A3 = 1.05 * np.eye(2)
    p = exact_mode_checks(cert.set, [A1, A2, A3], W)
    assert [q.verdict for q in p.parts] == ["proved", "proved", "refuted"] and p.refuted
    e, w = np.asarray(p.witness["e"]), np.asarray(p.witness["w"])
    assert cert.set.gauge(e) <= 1 + 1e-9 and W.contains(w)
    value = cert.set.gauge(A3 @ e + w)
    assert value == pytest.approx(p.witness["value"], rel=1e-9) and value > 1 + p.margin
    assert api_mode_checks(cert.set, [A1, A2, A3], W).refuted


def test_the_repair_is_the_smallest_inflation_in_closed_form():
    # E the unit disc, A = aI, W = box(r): tE's successor gauge is a + r√2/t, so t* = r√2/(1 − a − margin)
    a, t_star = 0.5, 1.1
    r = t_star * (1 - a) / math.sqrt(2)
    E, W = Ellipsoid(Q=np.eye(2)), Box.symmetric(np.full(2, r))
    t, proof = smallest_inflation(E, a * np.eye(2), W, t_max=1.2, rel_tol=2.0 ** -14)
    assert proof.proved
    exact = r * math.sqrt(2) / (1 - a - proof.margin)
    assert exact <= t <= exact * (1 + 2.0 ** -13)
    assert smallest_inflation(E, a * np.eye(2), W, t_max=1.05) is None  # t* > t_max


def test_the_product_tube_is_a_convex_set():
    rng = np.random.default_rng(2)
    Q1, Q2 = (M @ M.T + 0.1 * np.eye(2) for M in rng.standard_normal((2, 2, 2)))
    tube = ProductTube(TWO_BLOCKS, [Q1, Q2], np.zeros((2, 4)))
    D = rng.standard_normal((50, 4))
    h = (np.sqrt(np.einsum("ij,jk,ik->i", D[:, :2], Q1, D[:, :2]))
         + np.sqrt(np.einsum("ij,jk,ik->i", D[:, 2:], Q2, D[:, 2:])))
    np.testing.assert_allclose(tube.support(D), h, rtol=1e-12)
    P = tube.support_point(D)
    np.testing.assert_allclose(np.einsum("ij,ij->i", P, D), h, rtol=1e-12)
    np.testing.assert_allclose(tube.gauge(P), 1.0, rtol=1e-12)  # support points lie on the boundary
    lo, hi = tube.interval_hull()
    np.testing.assert_allclose(hi, np.sqrt(np.r_[np.diag(Q1), np.diag(Q2)]), rtol=1e-12)
    np.testing.assert_allclose(lo, -hi, rtol=1e-12)
    assert tube.contains(0.999 * P).all() and not tube.contains(1.001 * P).any()
    assert tube.log_volume() == pytest.approx(Ellipsoid(Q=Q1).log_volume() + Ellipsoid(Q=Q2).log_volume())
    with pytest.raises(ValueError, match="partition"):
        ProductTube((((0, 1), (0,)),), [Q1], np.zeros((2, 4)))


def test_codesign_product_with_one_block_is_the_codesign():
    A1 = np.array([[1.0, 1.0], [0.0, 1.0]])
    A = np.kron(np.eye(2), A1)
    B = np.kron(np.eye(2), np.array([[0.5], [1.0]]))
    W = Box.symmetric(np.array([0.01, 0.02, 0.01, 0.02]))
    u, x = np.array([1.0, 1.0]), np.array([5.0, 1.0, 5.0, 1.0])
    K_ref = np.array([[0.4, 1.0, 0, 0], [0, 0, 0.4, 1.0]])
    tube, (res,) = codesign_product(A, B, W, 0.5, u, x, blocks=joint_blocks(4, 2), K_ref=K_ref)
    alone = codesign(A, B, W, 0.5, u, x, K_ref=K_ref)
    np.testing.assert_array_equal(tube.Qs[0], alone.X)
    np.testing.assert_array_equal(tube.K, alone.K)
    # two decoupled axes: the product's blocks are each axis's own co-design, solved once
    prod, results = codesign_product(A, B, W, 0.5, u, x, blocks=TWO_BLOCKS, K_ref=K_ref)
    assert results[0] is results[1]
    axis = codesign(A1, B[:2, :1], Box.symmetric(np.array([0.01, 0.02])), 0.5, u[:1], x[:2], K_ref=K_ref[:1, :2])
    np.testing.assert_allclose(prod.Qs[0], axis.X, rtol=1e-9)
    assert exact_check_product(prod, A - B @ prod.K, W).proved


def test_an_old_switched_export_still_loads_and_reproves(tmp_path):
    """A switched record written before ``Proof.parts``: per-mode entries in the ModeProof form and
    check_rpi entries without ``parts``; the loader re-derives the verdict from the set alone."""
    A = np.array([[1.0, 1.0], [0.0, 1.0]])
    modes, F = lifted_error_modes(A, np.array([[0.5], [1.0]]), np.array([[0.03, 0.25]]), 1)
    cert = switched_rpi_ellipsoid(modes, Zonotope(G=F @ np.diag([0.1])), d_max=1)
    assert cert.proved
    doc = cert.to_json()
    doc["proof"]["modes"] = [{"mode": i, "growth_upper": p.growth, "growth_lower": p.growth_lower,
                              "worst_vertex": p.details["worst_vertex"], "verdict": p.verdict}
                             for i, p in enumerate(cert.proof.parts)]
    for entry in doc["proof"]["check_rpi"]:
        entry.pop("parts")
    path = tmp_path / "switched.json"
    path.write_text(json.dumps(doc))
    loaded = load_certificate(path)
    assert loaded.proved and loaded.stored_status == "proved"
    assert [p.verdict for p in loaded.exact.parts] == ["proved"] * len(modes)
    for p, M in zip(loaded.exact.parts, modes):
        assert p.growth == pytest.approx(check_rpi(cert.set, M, cert.W).growth, rel=1e-12)


def test_no_class_but_proof_carries_a_verdict():
    """The one proof type, checked on the source (ast): ``exact.Proof`` is the only class in the
    package with a ``verdict`` field, and no module of the certificates spells a fourth verdict."""
    import ast
    from pathlib import Path

    root = Path(__file__).resolve().parents[2] / "workbench"
    owners = []
    for path in sorted(root.rglob("*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for cls in (n for n in ast.walk(tree) if isinstance(n, ast.ClassDef)):
            for st in cls.body:
                if isinstance(st, ast.AnnAssign) and isinstance(st.target, ast.Name) and st.target.id == "verdict":
                    owners.append(f"{path.relative_to(root.parent)}:{cls.name}")
        for node in ast.walk(tree):
            if isinstance(node, ast.Constant) and node.value == "not proved" and path.parent.name == "certificates":
                owners.append(f"{path.relative_to(root.parent)}:{node.lineno}: 'not proved'")
    assert owners == ["workbench/certificates/exact.py:Proof"], owners
