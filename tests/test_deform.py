"""Deformation report: exact displacements, near-zero stretch on isometric poses, bump recovery."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from nrp_core.cli import main
from nrp_core.deform import deformation_report
from nrp_core.errors import NRPInputError
from nrp_core.maps import Map
from nrp_core.mesh import load_shape, make_shape, save_mesh
from tests.conftest import REPO, icosphere

SAMPLE = REPO / "sample_scenes" / "data" / "creature" / "Creature_pose0.ply"


def _rotation(seed: int) -> np.ndarray:
    q, _ = np.linalg.qr(np.random.default_rng(seed).normal(size=(3, 3)))
    return q * np.sign(np.linalg.det(q))


def test_displacement_equals_position_differences_after_alignment():
    v, f = icosphere(3)
    rng = np.random.default_rng(1)
    src = make_shape(v, f)
    moved = v * (1 + 0.02 * rng.normal(size=(len(v), 1)))  # a small real deformation
    R, t = _rotation(2), np.array([0.3, -1.0, 2.0])
    tgt = make_shape(moved @ R.T + t, f)
    ident = np.arange(len(v))
    none = deformation_report(src, tgt, ident, align="none")
    np.testing.assert_allclose(none.displacement, tgt.vertices - src.vertices, atol=1e-12)
    rigid = deformation_report(src, tgt, ident, align="rigid")
    np.testing.assert_allclose(rigid.alignment.rotation, R, atol=1e-2)
    expected = tgt.vertices - rigid.alignment.apply(src.vertices)
    np.testing.assert_allclose(rigid.displacement, expected, atol=1e-12)
    # after the rigid fit only the radial noise is left
    assert np.nanmax(rigid.magnitude) < 0.1 and np.nanmean(rigid.magnitude) < 0.03


def test_similarity_recovers_scale_and_zero_stretch():
    v, f = icosphere(3)
    src = make_shape(v, f)
    tgt = make_shape(2.5 * v @ _rotation(3).T, f)
    rep = deformation_report(src, tgt, np.arange(len(v)), align="similarity")
    assert rep.alignment.scale == pytest.approx(2.5, rel=1e-9)
    assert np.nanmax(rep.magnitude) < 1e-9
    # the fit has a term for the offsets' height over the tangent plane: exact for a similarity
    assert np.nanmax(np.abs(rep.edge_change)) < 1e-6 and np.nanmax(np.abs(rep.area_change)) < 1e-6
    rigid = deformation_report(src, tgt, np.arange(len(v)), align="rigid")  # scale left in: stretch 1.5
    assert np.nanmedian(rigid.stretch) == pytest.approx(1.5, rel=2e-3)


def test_unmatched_vertices_are_nan_and_fail_tolerance():
    v, f = icosphere(2)
    src = make_shape(v, f)
    m = np.arange(len(v))
    m[:5] = -1
    rep = deformation_report(src, src, m, align="none", tolerance=1e-6, critical=np.array([0, 10]))
    assert np.isnan(rep.magnitude[:5]).all() and np.all(rep.magnitude[5:] == 0)
    assert not rep.within_tolerance and rep.tolerance["n_unmatched"] == 1
    ok = deformation_report(src, src, m, align="none", tolerance=1e-6, critical=np.array([10, 11]))
    assert ok.within_tolerance


def test_wrong_map_length_is_clear():
    v, f = icosphere(2)
    s = make_shape(v, f, name="a")
    with pytest.raises(NRPInputError, match="the map has 3 entries but 'a' has"):
        deformation_report(s, s, np.array([0, 1, 2]))


@pytest.mark.parametrize("order", [1, 2])
def test_anisotropic_stretch_matches_the_analytic_value(order):
    """A sphere stretched by 1+e along x: at a vertex with normal n the largest principal
    stretch is sqrt(1 + ((1+e)^2 - 1) (1 - n_x^2)) - 1 (x's tangential part is stretched)."""
    v, f = icosphere(4)
    e = 0.1
    src = make_shape(v, f)
    tgt = make_shape(v * [1 + e, 1, 1], f)
    rep = deformation_report(src, tgt, np.arange(len(v)), align="none", stretch_order=order)
    n = src.vertex_normals
    expected = np.sqrt(1 + ((1 + e) ** 2 - 1) * (1 - n[:, 0] ** 2)) - 1
    assert np.nanmax(np.abs(rep.stretch - expected)) < 0.01  # 10% of the stretch, at the worst vertex
    assert np.nanmedian(np.abs(rep.stretch - expected)) < 0.002
    # similarity does not hide anisotropy: the free scale only removes the uniform part
    sim = deformation_report(src, tgt, np.arange(len(v)), align="similarity", stretch_order=order)
    assert 0.03 < np.nanmedian(sim.stretch) < 0.1


@pytest.mark.data
@pytest.mark.slow
def test_faust_same_person_pose_change_has_small_stretch(data_dir):
    """FAUST_r person 0, ground-truth maps: displacement exact, median edge change < 5%."""
    from nrp_core.datasets import bcicp_ground_truth

    d = data_dir / "faust_r_5k"
    a = load_shape(d / "off" / "tr_reg_000.off")
    medians = []
    for j in (1, 2, 5):
        b = load_shape(d / "off" / f"tr_reg_{j:03d}.off")
        gt = bcicp_ground_truth(d / "corres" / "tr_reg_000.vts", d / "corres" / f"tr_reg_{j:03d}.vts", a.n_original)
        rep = deformation_report(a, b, gt, align="similarity")
        ok = gt >= 0
        expected = b.vertices[gt[ok]] - rep.alignment.apply(a.vertices[ok])
        np.testing.assert_allclose(rep.displacement[ok], expected, atol=1e-12)
        assert np.isnan(rep.magnitude[~ok]).all()
        medians.append(rep.summary["edge_change"]["median"])
    assert max(medians) < 0.05, medians


@pytest.mark.slow
def test_bump_recovered_through_an_nrp_map():
    """A Gaussian bump added to a copy is found through nrp's own map, not the ground truth."""
    from nrp_core.match import match_shapes

    a = load_shape(SAMPLE)
    v = a.vertices
    peak = int(np.argmax(v[:, 2]))
    h = 0.02 * a.sqrt_area
    d = np.linalg.norm(v - v[peak], axis=1)
    bumped = make_shape(v + (h * np.exp(-0.5 * (d / (0.04 * a.sqrt_area)) ** 2))[:, None] * a.vertex_normals, a.faces)
    m = match_shapes(a, bumped, mode="full")
    rep = deformation_report(a, bumped, m, align="rigid")
    found = int(np.nanargmax(rep.normal_displacement))
    one_ring = set(a.edges[(a.edges == peak).any(axis=1)].ravel().tolist()) | {peak}
    assert found in one_ring
    assert rep.normal_displacement[found] == pytest.approx(h, rel=0.02)


def test_cli_exit_codes_and_outputs(tmp_path: Path):
    v, f = icosphere(2)
    src_p, tgt_p = tmp_path / "a.ply", tmp_path / "b.ply"
    save_mesh(src_p, v, f)
    w = v.copy()
    w[0] *= 1.5  # one vertex moves by 0.5
    save_mesh(tgt_p, w, f)
    map_p = tmp_path / "m.npz"
    Map(np.arange(len(v)), np.ones(len(v))).save(map_p)
    out = tmp_path / "rep.json"
    base = ["--quiet", "deform", str(map_p), str(src_p), str(tgt_p), "--align", "none", "-o", str(out)]
    assert main(base + ["--tolerance", "0.6"]) == 0
    assert main(base + ["--tolerance", "0.1", "--ply", str(tmp_path / "c.ply")]) == 3
    rep = json.loads(out.read_text())
    assert rep["tolerance"]["worst"][0]["vertex"] == 0
    assert rep["tolerance"]["worst"][0]["magnitude"] == pytest.approx(0.5, rel=1e-5)
    mags = np.load(tmp_path / "rep_magnitude.npy")
    assert mags.shape == (len(v),) and mags[0] == pytest.approx(0.5, rel=1e-5)
    assert (tmp_path / "c.ply").is_file()
    crit = tmp_path / "crit.txt"
    crit.write_text("1\n2\n3\n")
    assert main(base + ["--tolerance", "0.1", "--critical", str(crit)]) == 0
    assert main(["--quiet", "deform", str(tmp_path / "missing.npz"), str(src_p), str(tgt_p), "-o", str(out)]) == 2


def test_deform_batch_lists_pairs_out_of_tolerance(tmp_path: Path):
    v, f = icosphere(2)
    save_mesh(tmp_path / "ref.ply", v, f)
    rows = ["id,map,source,target"]
    Map(np.arange(len(v)), np.ones(len(v))).save(tmp_path / "m.npz")
    for i, push in enumerate([0.0, 0.05, 0.3, 0.0]):
        w = v.copy()
        w[i] *= 1 + push
        save_mesh(tmp_path / f"scan{i}.ply", w, f)
        rows.append(f"scan{i},m.npz,ref.ply,scan{i}.ply")
    rows.append("broken,missing.npz,ref.ply,scan0.ply")
    (tmp_path / "batch.csv").write_text("\n".join(rows) + "\n")
    out = tmp_path / "report.json"
    code = main(
        [
            "--quiet",
            "deform-batch",
            str(tmp_path / "batch.csv"),
            "--align",
            "none",
            "--tolerance",
            "0.1",
            "-o",
            str(out),
        ]
    )
    rep = json.loads(out.read_text())
    assert code == 3
    assert [o["id"] for o in rep["out_of_tolerance"]] == ["scan2"]
    assert [e["id"] for e in rep["errors"]] == ["broken"] and "no such file" in rep["errors"][0]["error"]
    assert rep["n_pairs"] == 5 and rep["pairs"][2]["status"] == "out_of_tolerance"
    (tmp_path / "ok.csv").write_text("map,source,target\nm.npz,ref.ply,scan0.ply\n")
    assert main(["--quiet", "deform-batch", str(tmp_path / "ok.csv"), "--tolerance", "0.1", "-o", str(out)]) == 0
