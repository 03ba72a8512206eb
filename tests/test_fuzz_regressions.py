"""Quick regression tests for the bugs the fuzz corpus (#23 items 5-6) found, one per fix,
outside the slow corpus run: each names the old failure."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import icosphere

from nrp_core.cli import main
from nrp_core.errors import NRPInputError
from nrp_core.maps import Map
from nrp_core.mesh import load_shape, make_shape, save_mesh


def _cli(argv, capsys) -> tuple[int, str]:
    capsys.readouterr()
    try:
        code = main(["--quiet", *map(str, argv)])
    except SystemExit as exc:
        code = int(exc.code)
    return code, capsys.readouterr().err


def _cut(V, F, keep):
    new = -np.ones(len(V), np.int64)
    new[keep] = np.arange(int(keep.sum()))
    return V[keep], new[F[keep[F].all(axis=1)]]


@pytest.mark.parametrize("scale", [1e30, 1e-30, 1.0])
@pytest.mark.slow
def test_rigid_placement_is_the_same_at_any_scale(scale):
    """was: 'x' must be finite (scipy cKDTree) for a whole at 1e30, from ill-conditioned ICP steps."""
    from nrp_core.fmaps.partial_rigid import rigid_placements

    V, F = icosphere(2)
    V = V * np.array([1.3, 1.0, 0.8])
    P, _ = _cut(V, F, V[:, 2] > 0.2)
    whole = make_shape(V * scale, F)
    pls = rigid_placements(P * scale, whole.vertices, whole.sqrt_area, whole_faces=whole.faces, n_keep=2)
    assert all(np.isfinite(p.R).all() and np.isfinite(p.t).all() for p in pls)
    assert pls[0].residual < 1e-3, pls[0].residual  # the cut lies in place


def test_rigid_placement_on_a_flat_whole_stays_finite():
    """was: 'x' must be finite: a flat whole leaves rotations about its normal unconstrained."""
    from nrp_core.fmaps.partial_rigid import rigid_placements

    g = np.linspace(0, 1, 12)
    X, Y = np.meshgrid(g, g)
    W = np.c_[X.ravel(), Y.ravel(), np.zeros(X.size)]
    i = np.arange(11)[:, None] * 12 + np.arange(11)[None, :]
    F = np.concatenate(
        [np.c_[i.ravel(), i.ravel() + 1, i.ravel() + 12], np.c_[i.ravel() + 1, i.ravel() + 13, i.ravel() + 12]]
    )
    pls = rigid_placements(W[:30], W, 1.0, whole_faces=F, n_keep=2)
    assert all(np.isfinite(p.R).all() and np.isfinite(p.t).all() for p in pls)


@pytest.mark.slow
def test_match_k_with_auto_mode(tmp_path, capsys):
    """was: TypeError: match_full() got an unexpected keyword argument 'k_whole'."""
    V, F = icosphere(2)
    save_mesh(tmp_path / "a.ply", V, F)
    save_mesh(tmp_path / "b.ply", 2 * V, F)
    code, err = _cli(["match", tmp_path / "a.ply", tmp_path / "b.ply", "--k", "20", "-o", tmp_path / "m.npz"], capsys)
    assert code == 0, err
    assert Map.load(tmp_path / "m.npz").meta["mode"] == "full"


def test_a_cut_off_obj_vertex_line_is_refused(tmp_path):
    """was: ValueError: cannot reshape array of size 238 into shape (3)."""
    p = tmp_path / "cut.obj"
    p.write_text("v 0 0 0\nv 1 0 0\nv 0 1\n")
    with pytest.raises(NRPInputError, match=r"line 3 is a vertex with the coordinates '0 1', not three numbers"):
        load_shape(p)


def test_repairs_are_warning_lines_and_a_point_cloud_says_so(tmp_path, capsys):
    """was: exit 0 with nothing on stderr for a repaired mesh (the repair only in 'info' output)."""
    V, F = icosphere(2)
    save_mesh(tmp_path / "dup.ply", V, np.concatenate([F, F[:4]]))
    code, err = _cli(["info", tmp_path / "dup.ply"], capsys)
    assert code == 0 and "warning: 'dup.ply': dropped 4 duplicate faces" in err, err
    assert any("point cloud" in w for w in make_shape(V, np.zeros((0, 3), np.int64)).warnings)


@pytest.fixture
def pair(tmp_path):
    V, F = icosphere(2)
    n = len(V)
    save_mesh(tmp_path / "b.ply", V, F)
    save_mesh(tmp_path / "a.ply", V, F)
    Map(np.arange(n), np.ones(n)).save(tmp_path / "map.npz")
    return tmp_path, n


def test_evaluate_refuses_empty_output_paths_and_topk_past_the_mesh(pair, capsys):
    """was: -o '' taken as "no output" (exit 0); topk_index past the target accepted by evaluate."""
    d, n = pair
    for opt in ("-o", "--plot"):
        code, err = _cli(["evaluate", d / "map.npz", d / "map.npz", d / "b.ply", opt, ""], capsys)
        assert code == 2 and err.count("error:") == 1, err
    Map(
        np.arange(n), np.ones(n), topk_index=np.c_[np.arange(n), np.arange(n) + 10_000], topk_prob=np.full((n, 2), 0.5)
    ).save(d / "topk.npz")
    for argv in (
        ["evaluate", d / "topk.npz", d / "map.npz", d / "b.ply"],
        ["evaluate", d / "map.npz", d / "topk.npz", d / "b.ply"],
    ):
        code, err = _cli(argv, capsys)
        assert code == 2 and "'topk_index' points to vertex" in err, err


def test_transfer_refuses_an_empty_field(pair, capsys):
    """was: ValueError: cannot reshape array of size 0 into shape (0,newaxis)."""
    d, _ = pair
    np.save(d / "empty.npy", np.zeros((0, 3)))
    code, err = _cli(
        ["transfer", d / "map.npz", d / "a.ply", d / "b.ply", "--field", d / "empty.npy", "-o", d / "out.npy"], capsys
    )
    assert code == 2 and "holds no values" in err, err
    assert not (d / "out.npy").exists()


def test_find_parts_in_reports_maps_per_original_query_vertex():
    """was: cannot reshape array of size 324 into shape (323) for a query with a vertex no face uses."""
    from nrp_core.scene_calls import find_parts_in

    V, F = icosphere(2)
    Q, G = _cut(V, F, V[:, 2] > -0.2)
    Qx = np.vstack([Q, [[5.0, 5.0, 5.0]]])  # one stray, unused vertex: n_original = n_vertices + 1
    res = find_parts_in(("q", Qx, G), [("t", 2 * V, F)], 1, lambda f, m: None)
    assert res["maps"].shape[1] == len(Qx) and res["confidence"].shape == res["maps"].shape
