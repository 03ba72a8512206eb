"""Transfer with surface-point precision: exact on exact maps, smoother than vertex snapping."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from nrp_core.cli import main
from nrp_core.errors import NRPInputError
from nrp_core.maps import Map
from nrp_core.mesh import make_shape, save_mesh
from nrp_core.transfer import transfer_field
from nrp_core.transfer.surface_points import closest_point_barycentric
from tests.conftest import icosphere


def _rotation(seed: int) -> np.ndarray:
    q, _ = np.linalg.qr(np.random.default_rng(seed).normal(size=(3, 3)))
    return q * np.sign(np.linalg.det(q))


def _smooth(p: np.ndarray) -> np.ndarray:
    return np.stack([p[:, 0] ** 2 + p[:, 1], np.sin(2 * p[:, 2])], axis=1)


def test_closest_point_barycentric_matches_brute_force():
    rng = np.random.default_rng(0)
    a, b, c, p = (rng.normal(size=(200, 5)) for _ in range(4))
    bary = closest_point_barycentric(p, a, b, c)
    got = np.sum((bary[:, :1] * a + bary[:, 1:2] * b + bary[:, 2:] * c - p) ** 2, 1)
    u = np.linspace(0, 1, 61)
    U, V = np.meshgrid(u, u)
    m = (U + V) <= 1
    W = np.stack([1 - U[m] - V[m], U[m], V[m]], 1)  # (g, 3) grid over the triangle
    pts = np.einsum("gj,njd->ngd", W, np.stack([a, b, c], 1))
    brute = np.min(np.sum((pts - p[:, None]) ** 2, -1), 1)
    assert np.all(got <= brute + 1e-9)
    assert np.allclose(bary.sum(1), 1) and bary.min() >= 0


def test_identity_map_reproduces_fields_exactly():
    v, f = icosphere(3)
    s = make_shape(v, f)
    field = _smooth(v)
    for precision in ("vertex", "surface"):
        out = transfer_field(np.arange(len(v)), s, s, field, precision=precision)
        np.testing.assert_allclose(out, field, atol=1e-9)


def test_surface_points_beat_vertex_snapping_across_triangulations():
    """Two different triangulations of the unit sphere, nearest-vertex map: the surface
    transfer of a smooth field is much closer to the true field than the snapped one."""
    from scipy.spatial import cKDTree

    vs, fs = icosphere(3)
    rng = np.random.default_rng(1)
    vt, ft = icosphere(4)
    vt = vt @ _rotation(5).T  # same sphere, other vertices
    src, tgt = make_shape(vs, fs), make_shape(vt, ft)
    _, T = cKDTree(vs).query(vt)
    truth = _smooth(vt)
    err = {
        p: np.abs(transfer_field(T, src, tgt, _smooth(vs), precision=p) - truth).mean() for p in ("vertex", "surface")
    }
    assert err["surface"] < 0.5 * err["vertex"], err
    del rng


@pytest.mark.parametrize("embedding", ["spectral", "positions"])
def test_both_refinements_put_points_nearer_the_true_surface_point_than_the_matched_vertex(embedding):
    """Same sphere, two triangulations, nearest-vertex map: the refined surface points lie
    nearer each target vertex's true counterpart (itself, on the sphere) than the vertices."""
    from scipy.spatial import cKDTree

    from nrp_core.transfer.surface_points import refine_to_surface_points

    vs, fs = icosphere(3)
    vt, ft = icosphere(4)
    vt = vt @ _rotation(5).T
    src, tgt = make_shape(vs, fs), make_shape(vt, ft)
    T = cKDTree(src.vertices).query(tgt.vertices)[1]
    points = refine_to_surface_points(src, tgt, T, embedding=embedding).positions(src)
    on_sphere = points / np.linalg.norm(points, axis=1, keepdims=True)
    refined = np.linalg.norm(on_sphere - tgt.vertices, axis=1).mean()
    snapped = np.linalg.norm(src.vertices[T] - tgt.vertices, axis=1).mean()
    assert refined < 0.6 * snapped, (refined, snapped)


def test_candidate_search_in_chunks_gives_the_same_points(monkeypatch):
    from scipy.spatial import cKDTree

    import nrp_core.transfer.surface_points as surface_points

    vs, fs = _bumpy_sphere(3)
    vt, ft = _bumpy_sphere(4)
    src, tgt = make_shape(vs, fs), make_shape(vt @ _rotation(2).T @ _rotation(2), ft)
    T = cKDTree(src.vertices).query(tgt.vertices)[1]
    T[::7] = -1  # unmatched rows stay unmatched in every chunk
    whole = surface_points.refine_to_surface_points(src, tgt, T, embedding="positions")
    monkeypatch.setattr(surface_points, "CANDIDATE_CHUNK", 97)
    chunked = surface_points.refine_to_surface_points(src, tgt, T, embedding="positions")
    assert np.array_equal(whole.face, chunked.face) and np.array_equal(whole.bary, chunked.bary)
    assert np.array_equal(whole.face >= 0, T >= 0)


def test_local_frames_in_chunks_are_the_same_rotations(monkeypatch):
    """Edit transfer's per-vertex rotations fitted a chunk of target vertices at a time (large
    meshes) equal the whole fit bit for bit, unmatched vertices included."""
    from scipy.spatial import cKDTree

    import nrp_core.transfer.offsets as offsets
    from nrp_core.transfer.surface_points import refine_to_surface_points

    vs, fs = _bumpy_sphere(3)
    vt, ft = _bumpy_sphere(4)
    src, tgt = make_shape(vs, fs), make_shape(vt @ _rotation(1).T, ft)
    T = cKDTree(src.vertices @ _rotation(1).T).query(tgt.vertices)[1]
    T[::5] = -1
    pts = refine_to_surface_points(src, tgt, T, embedding="positions")
    R0, s0 = offsets.local_rotations(src, tgt, pts)
    monkeypatch.setattr(offsets, "ROTATION_CHUNK", 101)
    R1, s1 = offsets.local_rotations(src, tgt, pts)
    assert np.array_equal(R0, R1) and np.array_equal(np.isnan(s0), np.isnan(s1))
    assert np.array_equal(s0[~np.isnan(s0)], s1[~np.isnan(s1)])
    assert np.allclose(np.linalg.det(R0), 1.0) and np.isnan(s0).any()


def test_large_meshes_are_refined_without_eigenbases(monkeypatch):
    """Above the size limit the automatic refinement uses positions, never an eigenbasis."""
    from scipy.spatial import cKDTree

    import nrp_core.transfer.surface_points as surface_points

    vs, fs = icosphere(3)
    vt, ft = icosphere(4)
    src, tgt = make_shape(vs, fs), make_shape(vt @ _rotation(5).T, ft)
    T = cKDTree(src.vertices).query(tgt.vertices)[1]

    def no_eigenbasis(*a, **k):
        raise AssertionError("an eigenbasis was computed for a large mesh")

    monkeypatch.setattr(surface_points, "SPECTRAL_UP_TO_VERTICES", tgt.n_vertices - 1)
    monkeypatch.setattr(surface_points, "eigenbasis", no_eigenbasis)
    auto = surface_points.refine_to_surface_points(src, tgt, T, embedding="auto")
    positions = surface_points.refine_to_surface_points(src, tgt, T, embedding="positions")
    assert np.array_equal(auto.face, positions.face)


def _bumpy_sphere(subdiv: int) -> tuple[np.ndarray, np.ndarray]:
    """An icosphere with smooth bumps: no symmetry, so no repeated eigenvalues."""
    v, f = icosphere(subdiv)
    r = 1 + 0.15 * np.sin(3 * v[:, 0] + 1) * np.cos(2 * v[:, 1]) + 0.1 * v[:, 2] ** 3
    return v * r[:, None], f


def test_offsets_follow_the_target_frame():
    """Target = rotated, re-indexed copy; an edit must come out rotated, in the target's order."""
    v, f = _bumpy_sphere(3)
    rng = np.random.default_rng(2)
    perm = rng.permutation(len(v))
    inv = np.argsort(perm)
    R = _rotation(7)
    src = make_shape(v, f)
    tgt = make_shape(v[perm] @ R.T, inv[f])
    T = perm  # target vertex i is source vertex perm[i]
    d = 0.01 * np.exp(-8 * np.sum((v - v[0]) ** 2, 1))[:, None] * src.vertex_normals  # a bump
    for precision in ("vertex", "surface"):
        out = transfer_field(T, src, tgt, d, precision=precision, offsets=True)
        np.testing.assert_allclose(out, d[perm] @ R.T, atol=1e-6)
    scaled_tgt = make_shape(2.0 * v[perm] @ R.T, inv[f])
    out = transfer_field(T, src, scaled_tgt, d, precision="vertex", offsets=True, scale_by_size=True)
    np.testing.assert_allclose(out, 2.0 * d[perm] @ R.T, atol=1e-6)


def test_unmatched_target_vertices_get_nan():
    v, f = icosphere(2)
    s = make_shape(v, f)
    T = np.arange(len(v))
    T[:7] = -1
    out = transfer_field(T, s, s, v[:, :1])
    assert np.isnan(out[:7]).all() and np.isfinite(out[7:]).all()


def test_soft_transfer_blends_topk():
    v, f = icosphere(2)
    s = make_shape(v, f)
    n = len(v)
    idx = np.stack([np.arange(n), np.roll(np.arange(n), 1)], 1)
    prob = np.tile([0.75, 0.25], (n, 1))
    m = Map(idx[:, 0], np.ones(n), topk_index=idx, topk_prob=prob)
    field = np.arange(n, dtype=float)[:, None]
    out = transfer_field(m, s, s, field, precision="soft")
    np.testing.assert_allclose(out[:, 0], 0.75 * field[:, 0] + 0.25 * field[idx[:, 1], 0])
    with pytest.raises(NRPInputError, match="top-k"):
        transfer_field(Map(idx[:, 0], np.ones(n)), s, s, field, precision="soft")


def test_wrong_direction_or_size_is_clear():
    va, fa = icosphere(2)
    vb, fb = icosphere(1)
    a, b = make_shape(va, fa, name="a"), make_shape(vb, fb, name="b")
    with pytest.raises(NRPInputError, match="TARGET -> SOURCE"):
        transfer_field(np.zeros(len(va), int), a, b, va)
    with pytest.raises(NRPInputError, match="one row per source vertex"):
        transfer_field(np.zeros(len(vb), int), a, b, vb)


def test_cli_transfer(tmp_path: Path):
    v, f = icosphere(2)
    save_mesh(tmp_path / "s.ply", v, f)
    save_mesh(tmp_path / "t.ply", v, f)
    Map(np.arange(len(v)), np.ones(len(v))).save(tmp_path / "m.npz")
    np.save(tmp_path / "field.npy", _smooth(v))
    args = [
        "--quiet",
        "transfer",
        str(tmp_path / "m.npz"),
        str(tmp_path / "s.ply"),
        str(tmp_path / "t.ply"),
        "--field",
        str(tmp_path / "field.npy"),
        "-o",
        str(tmp_path / "out.npy"),
        "--precision",
        "vertex",
    ]
    assert main(args) == 0
    np.testing.assert_allclose(np.load(tmp_path / "out.npy"), _smooth(v), atol=1e-6)
    (tmp_path / "bad.npy").write_bytes(b"not numpy")
    args[args.index(str(tmp_path / "field.npy"))] = str(tmp_path / "bad.npy")
    assert main(args) == 2


def test_surface_points_stored_with_the_map_are_used_exactly():
    """A map that carries its images as triangle corners + weights (the full matcher's
    elastic step) transfers a linear field exactly, whatever the stored corner order, in the
    users' vertex ids; corners that are no triangle of the source fall back to refinement."""
    from nrp_core.transfer import surface_points_for
    from nrp_core.transfer.surface_points import surface_points_from_corners

    vs, fs = icosphere(3)
    vt, ft = icosphere(2)
    src, tgt = make_shape(vs, fs), make_shape(vt, ft)
    rng = np.random.default_rng(3)
    face = rng.integers(0, len(fs), len(vt))
    w = rng.dirichlet(np.ones(3), len(vt))
    order = np.argsort(rng.random((len(vt), 3)), axis=1)  # each row's corners shuffled
    corners = np.take_along_axis(fs[face], order, 1)
    bary = np.take_along_axis(w, order, 1)
    linear = vs @ np.array([[1.0, 2.0], [-0.5, 0.3], [0.2, -1.0]])
    expected = np.einsum("nj,njd->nd", w, linear[fs[face]])
    m = Map(fs[face][:, 0], np.ones(len(vt)), extras={"surface_corners": corners, "surface_bary": bary})
    pts, found = surface_points_from_corners(src, tgt, corners, bary)
    assert found.all() and np.array_equal(pts.face, face)
    np.testing.assert_allclose(transfer_field(m, src, tgt, linear), expected, atol=1e-12)
    # a row whose corners are no source triangle (vertex 0 and the two farthest from it) is refined
    bad = corners.copy()
    bad[0] = [0, *np.argsort(np.linalg.norm(vs - vs[0], axis=1))[-2:]]
    m.extras["surface_corners"] = bad
    pts2 = surface_points_for(m, src, tgt)
    assert pts2.face[0] >= 0 and np.array_equal(pts2.face[1:], face[1:])


def test_one_call_carries_a_field_and_an_edit_to_every_found_part():
    """A target holding two copies of the query (one rotated and shifted, vertices shuffled)
    and a PartsResult naming both: one call fills both copies exactly, leaves the rest NaN,
    turns the edit with the rotated copy, and the better-ranked part wins an overlap."""
    from nrp_core.parts import PartsResult
    from nrp_core.transfer import transfer_to_parts

    v, f = _bumpy_sphere(2)
    n = len(v)
    R = _rotation(7)
    perm = np.random.default_rng(4).permutation(n)
    inv = np.argsort(perm)
    V = np.vstack([v, v[perm] @ R.T + 5.0, np.array([[9.0, 9.0, 9.0], [9.5, 9.0, 9.0], [9.0, 9.5, 9.0]])])
    F = np.vstack([f, inv[f] + n, [[2 * n, 2 * n + 1, 2 * n + 2]]])
    src, tgt = make_shape(v, f, "q"), make_shape(V, F, "scene")
    maps = np.stack([np.arange(n), inv + n])  # part 0: the first copy; part 1: the rotated one
    worse = np.full(n, -1)
    worse[:10] = inv[:10] + n  # a worse third part claiming 10 vertices of the rotated copy wrongly shifted
    worse[:10] = np.roll(worse[:10], 1)
    parts = PartsResult(
        np.vstack([maps, worse]),
        np.zeros(3, np.int64),
        np.ones((3, n), np.float32),
        np.array([3.0, 2.0, 1.0]),
        np.array([n, n, 10]),
        np.array([3, 2, 1]),
        False,
    )
    field = _smooth(v)
    (out,) = transfer_to_parts(parts, src, tgt, field)
    np.testing.assert_allclose(out[:n], field, atol=1e-12)
    np.testing.assert_allclose(out[n + inv], field, atol=1e-12)  # the better part 1 won its overlap
    assert np.isnan(out[2 * n :]).all()
    offsets = np.zeros((n, 3))
    offsets[:, 2] = 0.1 * (v[:, 2] > 0.5)
    (moved,) = transfer_to_parts(parts, src, tgt, offsets, offsets=True)
    np.testing.assert_allclose(moved[n + inv], offsets @ R.T, atol=1e-6)
