"""Bad input: one clear NRPInputError per problem, repairs keep the original indices."""

from __future__ import annotations

import numpy as np
import pytest

from nrp_core.errors import NRPInputError
from nrp_core.mesh import load_shape, make_shape
from tests.conftest import icosphere


def _quad():
    v = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], float)
    return v


def test_clean_mesh_is_identity():
    v, f = icosphere(2)
    s = make_shape(v, f)
    assert s.warnings == []
    np.testing.assert_array_equal(s.original_to_internal, np.arange(len(v)))
    np.testing.assert_array_equal(s.faces, f)


def test_empty_mesh():
    with pytest.raises(NRPInputError, match="is empty"):
        make_shape(np.zeros((0, 3)), np.zeros((0, 3), int), name="empty")


def test_nan_coordinates():
    v, f = icosphere(1)
    v[5, 1] = np.nan
    with pytest.raises(NRPInputError, match=r"1 vertices have NaN or infinite coordinates \(first: vertex 5\)"):
        make_shape(v, f)


def test_infinite_coordinates():
    v, f = icosphere(1)
    v[2, 0] = np.inf
    with pytest.raises(NRPInputError, match="NaN or infinite"):
        make_shape(v, f)


def test_wrong_vertex_shape():
    with pytest.raises(NRPInputError, match=r"needs \(n, 3\)"):
        make_shape(np.zeros((4, 2)), [[0, 1, 2]])


def test_faces_index_missing_vertices():
    with pytest.raises(NRPInputError, match="index vertices that do not exist"):
        make_shape(_quad(), [[0, 1, 7]])


def test_polygons_are_triangulated():
    s = make_shape(_quad(), [[0, 1, 2, 3]])
    assert s.n_faces == 2 and "triangulated 1 polygon faces" in s.warnings
    assert s.area == pytest.approx(1.0)
    mixed = make_shape(np.r_[_quad(), [[2, 0, 0]]], [[0, 1, 2, 3], [1, 4, 2]])
    assert mixed.n_faces == 3


def test_two_corner_face_rejected():
    with pytest.raises(NRPInputError, match="corners"):
        make_shape(_quad(), np.array([[0, 1], [1, 2]]))


def test_degenerate_faces_dropped():
    v = np.r_[_quad(), [[0.5, 0, 0]]]  # vertex 4 lies on edge 0-1: face (0, 4, 1) has zero area
    s = make_shape(v, [[0, 1, 2], [0, 2, 3], [0, 4, 1], [1, 1, 2]])
    assert s.n_faces == 2
    assert any("dropped 2 degenerate faces" in w for w in s.warnings)
    assert s.original_to_internal[4] == -1  # unreferenced after the drop


def test_all_faces_degenerate():
    v = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0]], float)
    with pytest.raises(NRPInputError, match="every face is degenerate"):
        make_shape(v, [[0, 1, 2]])


def test_duplicate_vertices_merged_and_indices_kept():
    v, f = icosphere(1)
    n = len(v)
    v2 = np.r_[v, v[:1]]  # vertex n duplicates vertex 0
    f2 = f.copy()
    f2[f2 == 0] = n  # some faces use the copy
    f2[0] = f[0]
    s = make_shape(v2, f2)
    assert "merged 1 duplicate vertices" in s.warnings
    assert s.n_vertices == n
    assert s.original_to_internal[n] == s.original_to_internal[0] == 0
    # a map reported on original indices covers both copies
    ident = s.vertex_map_to_original(np.arange(n), s)
    assert ident[n] == 0 and ident[0] == 0


def test_non_manifold_edges_reported():
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1]], float)
    s = make_shape(v, [[0, 1, 2], [1, 0, 3], [0, 1, 4]])
    assert s.non_manifold_edges == 1 and not s.is_manifold
    assert any("non-manifold" in w for w in s.warnings)


def test_disconnected_components_reported():
    v, f = icosphere(1)
    s = make_shape(np.r_[v, v + 5], np.r_[f, f + len(v)])
    assert s.n_components == 2
    assert any("2 disconnected components" in w for w in s.warnings)


def test_point_cloud_needs_faces_message():
    v, _ = icosphere(1)
    s = make_shape(v, None, name="cloud")
    assert s.is_point_cloud
    with pytest.raises(NRPInputError, match="'cloud' is a point cloud"):
        s.require_faces("matching")


def test_absurd_size():
    v, f = icosphere(2)
    with pytest.raises(NRPInputError, match="the limit is 100"):
        make_shape(v, f, max_vertices=100)


def test_corrupt_file(tmp_path):
    p = tmp_path / "broken.ply"
    p.write_bytes(b"ply\nformat binary_little_endian 1.0\nelement vertex 1000\nproperty float x\nend_header\n\x00\x01")
    with pytest.raises(
        NRPInputError,
        match="declares 1000 'vertex' elements, which need at least 4000 bytes of data, but the file holds 2",
    ):
        load_shape(p)
    p.write_bytes(
        b"ply\nformat binary_little_endian 1.0\nelement vertex 1\nproperty float x\nend_header\n\x00\x01\x02\x03"
    )
    with pytest.raises(NRPInputError, match="corrupt or malformed"):  # consistent counts, but no faces or y, z
        load_shape(p)


def test_missing_and_unsupported_files(tmp_path):
    with pytest.raises(NRPInputError, match="no such file"):
        load_shape(tmp_path / "nope.obj")
    bad = tmp_path / "mesh.xyz"
    bad.write_text("1 2 3\n")
    with pytest.raises(NRPInputError, match="unsupported format"):
        load_shape(bad)


@pytest.mark.parametrize("suffix", [".obj", ".ply", ".off", ".stl", ".glb"])
def test_formats_keep_vertex_order(tmp_path, suffix):
    import trimesh

    v, f = icosphere(2)
    rng = np.random.default_rng(0)
    perm = rng.permutation(len(v))  # a vertex order trimesh's processing would not keep
    inv = np.argsort(perm)
    v_p, f_p = v[perm], inv[f]
    path = tmp_path / f"m{suffix}"
    trimesh.Trimesh(v_p, f_p, process=False).export(path)
    s = load_shape(path)
    if suffix == ".stl":  # STL stores corners per face; merged back to the unique vertices
        assert s.n_vertices == len(v)
        assert s.area == pytest.approx(make_shape(v, f).area)
    else:
        np.testing.assert_allclose(s.vertices, v_p, atol=1e-6)
        np.testing.assert_array_equal(s.original_to_internal, np.arange(len(v)))


def test_flat_polygons_and_face_corners():
    """Blender-style flat polygons: triangles keep the user's corner (loop) ids."""
    v = np.r_[_quad(), [[2, 0, 0], [2, 1, 0]]]
    corner_verts = np.array([0, 1, 2, 3, 1, 4, 5, 2])  # a quad, then a quad
    s = make_shape(v, (corner_verts, np.array([4, 4])))
    assert s.n_faces == 4
    np.testing.assert_array_equal(corner_verts[s.face_corners], s.faces)
    assert set(s.face_corners.ravel()) == set(range(8))
    ragged = make_shape(v, [[0, 1, 2, 3], [1, 4, 5, 2]])
    np.testing.assert_array_equal(ragged.faces, s.faces)
    np.testing.assert_array_equal(ragged.face_corners, s.face_corners)


def test_one_far_vertex_is_named_not_allowed_to_erase_faces():
    v, f = icosphere(3)
    far = v.copy()
    far[17] = [1e30, 0.0, 0.0]
    with pytest.raises(NRPInputError) as err:
        make_shape(far, f, name="far")
    msg = str(err.value)
    assert "1 vertex lies" in msg and "vertex 17" in msg and "1e+30" in msg and "Fix:" in msg
    # an unused stray vertex is harmless: dropped with the usual warning
    s = make_shape(np.vstack([v, [[1e30, 0, 0]]]), f)
    assert s.n_faces == len(f) and any("no face uses" in w for w in s.warnings)


def test_degenerate_face_test_is_per_face(monkeypatch):
    """A huge far triangle made 677 of 682 good faces 'zero-area' under the old mean-area test."""
    from nrp_core.mesh import validate

    v, f = icosphere(3)
    monkeypatch.setattr(validate, "OUTLIER_RATIO", np.inf)  # allow the far component for this test
    big = np.array([[1e9, 0, 0], [2e9, 0, 0], [1e9, 1e9, 0]])
    s = make_shape(np.vstack([v, big]), np.vstack([f, [[len(v), len(v) + 1, len(v) + 2]]]))
    assert s.n_faces == len(f) + 1 and not any("degenerate" in w for w in s.warnings)
    # a needle (collinear to float precision) is still dropped, whatever the scale
    for scale in (1.0, 1e-30, 1e30):
        needle = np.vstack([v, np.array([[3, 0, 0], [4, 0, 0], [5, 1e-14, 0]]) * scale]) * 1.0
        needle[: len(v)] *= scale
        s = make_shape(needle, np.vstack([f, [[len(v), len(v) + 1, len(v) + 2]]]))
        assert s.n_faces == len(f) and any("1 of zero area" in w for w in s.warnings), (scale, s.warnings)


@pytest.mark.parametrize("scale", [1e-30, 1e-12, 1e30, 1e45])
def test_tiny_and_huge_but_finite_scales_work(scale):
    v, f = icosphere(2)
    s = make_shape(v * scale, f)
    assert s.warnings == [] and s.n_faces == len(f)
    assert np.isclose(s.area, make_shape(v, f).area * scale**2, rtol=1e-9)


@pytest.mark.parametrize(
    "scale,words", [(1e200, "areas overflow"), (1e60, "areas overflow"), (1e-60, "areas underflow")]
)
def test_scales_where_areas_overflow_are_refused(scale, words):
    v, f = icosphere(2)
    with pytest.raises(NRPInputError, match=words):
        make_shape(v * scale, f)


def test_face_limit_and_env_override(monkeypatch):
    v, f = icosphere(2)
    with pytest.raises(NRPInputError, match=f"has {len(f):,} faces; the limit is 100.*decimate"):
        make_shape(v, f, max_faces=100)
    monkeypatch.setenv("NRP_MAX_VERTICES", "50")
    with pytest.raises(NRPInputError, match="limit is 50.*NRP_MAX_VERTICES"):
        make_shape(v, f)
    assert make_shape(v, f, max_vertices=len(v)).n_vertices == len(v)  # an explicit limit wins


@pytest.mark.parametrize("case", ["far", "huge", "nan"])
def test_info_command_refuses_bad_geometry_with_one_error_line(tmp_path, capsys, case):
    from nrp_core.cli import main

    v, f = icosphere(2)
    v = v.copy()
    v[5] = {"far": [1e30, 0, 0], "huge": [1e200, 1, 1], "nan": [np.nan, 0, 0]}[case]
    path = tmp_path / f"{case} mesh é.obj"  # spaces and unicode in the path
    path.write_text(
        "".join(f"v {float(x)!r} {float(y)!r} {float(z)!r}\n" for x, y, z in v)
        + "".join(f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in f)
    )
    before = path.read_bytes()
    assert main(["--quiet", "info", str(path)]) == 2
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.startswith("error:")]
    assert len(lines) == 1 and "vertex 5" in lines[0] and "Fix:" in lines[0] and "Traceback" not in err, err
    assert path.read_bytes() == before and sorted(p.name for p in tmp_path.iterdir()) == [path.name]
