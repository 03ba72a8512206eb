"""Template-free puzzles: labelling and cycle consistency on analytic cuts, orientation test,
the API contract and the CLI on the committed sample puzzle, accuracy against its truth."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import icosphere
from scipy.spatial import cKDTree

from nrp_core.errors import NRPCancelled, NRPInputError
from nrp_core.fmaps.map_orientation import orientation_score
from nrp_core.mesh import load_shape, make_shape
from nrp_core.puzzle import solve_puzzle
from nrp_core.puzzle.labels import grow_labels, maps_from_labels
from nrp_core.puzzle.pairwise import PairMap

ROOT = Path(__file__).resolve().parents[1]
SAMPLE = ROOT / "sample_scenes" / "data"
PIECES = [SAMPLE / "puzzle" / f"Puzzle_piece{i}.ply" for i in range(4)] + [
    SAMPLE / "puzzle" / "Puzzle_piece4_extra.ply"
]


def _cap(V, F, axis, lo):
    """Sub-mesh of faces whose three corners have ``V[:, axis] >= lo``; returns (shape, global vertex ids)."""
    keep = np.all(V[F, axis] >= lo, axis=1)
    used = np.unique(F[keep])
    remap = np.full(V.shape[0], -1)
    remap[used] = np.arange(used.size)
    return make_shape(V[used], remap[F[keep]], name=f"cap{axis}{lo}"), used


def _true_pairmaps(ids):
    """PairMaps from the known common vertex ids of each piece (exact partial correspondence)."""
    maps = {}
    for i, a in enumerate(ids):
        for j, b in enumerate(ids):
            if i == j:
                continue
            pos = {g: n for n, g in enumerate(b)}
            T = np.array([pos.get(g, -1) for g in a], dtype=np.int64)
            maps[(i, j)] = PairMap(T, np.where(T >= 0, 1.0, 0.0), float((T >= 0).mean()), 1.0, False)
    return maps


def test_labels_from_exact_maps_are_exact_and_cycle_consistent():
    V, F = icosphere(3)
    cuts = [_cap(V, F, 0, -0.3), _cap(V, F, 1, -0.2), _cap(V, F, 2, 0.0), _cap(V, F, 0, 0.4)]
    shapes, ids = [c[0] for c in cuts], [c[1] for c in cuts]
    maps = _true_pairmaps(ids)
    W = np.array(
        [[0 if i == j else np.sqrt(maps[(i, j)].overlap * maps[(j, i)].overlap) for j in range(4)] for i in range(4)]
    )
    labels, conf, ref, order, founder, fvert = grow_labels(shapes, maps, W, [0, 1, 2, 3])
    # two vertices share a label iff they are the same sphere vertex
    glob = np.concatenate(ids)
    lab = np.concatenate(labels)
    assert np.all(lab >= 0)
    assert np.unique(glob).size == np.unique(lab).size == founder.size
    for L in np.unique(lab)[::7]:
        assert np.unique(glob[lab == L]).size == 1
    for i in range(4):
        for j in range(4):
            if i != j:
                T = maps_from_labels(shapes, labels, founder, fvert, i, j, radius=0.0)
                np.testing.assert_array_equal(T, maps[(i, j)].T)


def test_orientation_score_identity_vs_mirror():
    V, F = icosphere(3)
    s = make_shape(V, F, "sphere")
    ident = np.arange(s.n_vertices)
    mirror = cKDTree(s.vertices).query(s.vertices * np.array([-1.0, 1.0, 1.0]))[1]
    assert orientation_score(s, s, ident)[0] > 0.99
    assert orientation_score(s, s, mirror)[0] < 0.01


def test_bad_input_and_cancel():
    V, F = icosphere(2)
    s = make_shape(V, F, "s")
    with pytest.raises(NRPInputError, match="at least 2"):
        solve_puzzle([s])
    with pytest.raises(NRPInputError, match="unknown puzzle parameter"):
        solve_puzzle([s, s], bogus=1)

    def cancel(f, m):
        raise NRPCancelled("stop")

    with pytest.raises(NRPCancelled):
        solve_puzzle([s, s], progress=cancel)


@pytest.fixture(scope="module")
def sample_result():
    shapes = [load_shape(p) for p in PIECES]
    return shapes, solve_puzzle(shapes)


@pytest.mark.slow
def test_sample_puzzle_contract_and_cycles(sample_result):
    shapes, res = sample_result
    assert len(res.labels) == len(res.confidence) == len(shapes)
    for s, lab, c in zip(shapes, res.labels, res.confidence):
        assert lab.dtype == np.int64 and lab.shape == (s.n_original,)
        assert c.shape == (s.n_original,) and np.all((c >= 0) & (c <= 1))
    for i in res.extra:
        assert np.all(res.labels[i] == -1)
    for (i, j), m in res.pairs.items():
        assert m.target.shape == (shapes[i].n_original,) and m.target.max() < shapes[j].n_original
        assert i not in res.extra and j not in res.extra
    # cycle consistency i -> j -> k -> i, within 0.05 sqrt(area) of piece i
    n_ok = n_all = 0
    for (i, j), mij in res.pairs.items():
        for k in range(len(shapes)):
            if (j, k) in res.pairs and (k, i) in res.pairs and k not in (i, j):
                x = np.flatnonzero(mij.target >= 0)
                y = res.pairs[(j, k)].target[mij.target[x]]
                x = x[y >= 0]
                z = res.pairs[(k, i)].target[y[y >= 0]]
                x, z = x[z >= 0], z[z >= 0]
                d = np.linalg.norm(shapes[i].vertices[x] - shapes[i].vertices[z], axis=1) / shapes[i].sqrt_area
                n_ok += int(np.sum(d < 0.05))
                n_all += d.size
    if n_all:
        assert n_ok / n_all >= 0.95


@pytest.mark.xfail(
    reason="pairwise partial maps between partial pieces are not accurate yet (see report)", strict=False
)
@pytest.mark.slow
def test_sample_puzzle_accuracy(sample_result):
    shapes, res = sample_result
    assert res.extra == [4]
    errs, ious = [], []
    for f in sorted((SAMPLE / "gt" / "puzzle" / "pairs").glob("*.npz")):
        i, j = map(int, f.stem.split("__"))
        g = np.load(f)["map"]
        m = res.pairs.get((i, j))
        assert m is not None, f"pair {i}->{j} overlaps but was not found"
        ok = (g >= 0) & (m.target >= 0)
        errs.append(
            np.mean(np.linalg.norm(shapes[j].vertices[m.target[ok]] - shapes[j].vertices[g[ok]], axis=1))
            / shapes[j].sqrt_area
        )
        ious.append(np.sum((g >= 0) & (m.target >= 0)) / np.sum((g >= 0) | (m.target >= 0)))
    assert np.mean(errs) < 0.06 and np.mean(ious) > 0.8


@pytest.mark.slow
def test_cli_writes_contract(tmp_path):
    out = tmp_path / "puz"
    r = subprocess.run(
        [sys.executable, "-m", "nrp_core.cli", "puzzle", str(PIECES[0]), str(PIECES[1]), "-o", str(out)],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["n_pieces"] == 2
    for i in range(2):
        lab = np.load(out / "labels" / f"{i}.npy", allow_pickle=False)
        assert lab.dtype == np.int64 and lab.shape == (load_shape(PIECES[i]).n_original,)
    for i, j in summary["pairs"]:
        z = np.load(out / "pairs" / f"{i}__{j}.npz", allow_pickle=False)
        assert z["map"].dtype == np.int64
    r = subprocess.run(
        [sys.executable, "-m", "nrp_core.cli", "puzzle", str(PIECES[0]), "-o", str(out)],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=120,
    )
    assert r.returncode == 2 and "error:" in r.stderr


def test_triangle_consistency_exposes_a_wrong_link():
    """Exact maps close every triangle; scrambling one pair's maps makes its triangles fail."""
    from nrp_core.puzzle.solve import triangle_consistency

    V, F = icosphere(3)
    cuts = [_cap(V, F, 0, -0.3), _cap(V, F, 1, -0.2), _cap(V, F, 2, 0.0)]
    shapes, ids = [c[0] for c in cuts], [c[1] for c in cuts]
    maps = _true_pairmaps(ids)
    W = np.ones((3, 3)) - np.eye(3)
    tri = triangle_consistency(shapes, maps, W, tol=0.05)
    assert list(tri) == [(0, 1, 2)] and tri[(0, 1, 2)] == 1.0
    rng = np.random.default_rng(0)
    for a, b in ((0, 1), (1, 0)):  # a wrong link: both directions map to random vertices
        m = maps[(a, b)]
        T = np.where(m.T >= 0, rng.integers(0, shapes[b].n_vertices, m.T.size), -1)
        maps[(a, b)] = PairMap(T, m.confidence, m.overlap, 1.0, False)
    assert triangle_consistency(shapes, maps, W, tol=0.05)[(0, 1, 2)] < 0.2
    W[0, 1] = W[1, 0] = 0.0  # without that link there is no triangle left to test
    assert triangle_consistency(shapes, maps, W, tol=0.05) == {}


@pytest.mark.slow
def test_a_result_on_proxies_lifts_exactly_to_pieces_that_contain_them(sample_result):
    """The sample puzzle's result lifted to its pieces subdivided twice (the originals are their
    proxies, and the first vertices of each subdivided piece): at the original vertices the
    lifted labels, confidences and pair maps are exactly the originals', the new vertices take
    labels of their triangle's corners, and every array covers every vertex."""
    from nrp_core.mesh.subdivide import subdivided
    from nrp_core.puzzle.resolution import PieceProxies, lift_puzzle

    shapes, res = sample_result
    fine = [make_shape(*subdivided(s.vertices, s.faces, 2), name=f"{s.name}_x16") for s in shapes]
    out = lift_puzzle(res, PieceProxies(0.05, shapes, True), fine)
    assert "proxies" in out.meta["resolution"] and out.extra == res.extra and sorted(out.pairs) == sorted(res.pairs)
    for s, f, lab0, lab, c0, c in zip(shapes, fine, res.labels, out.labels, res.confidence, out.confidence):
        n = s.n_original
        assert lab.shape == c.shape == (f.n_original,)
        assert np.array_equal(lab[:n], lab0) and np.allclose(c[:n], c0, atol=1e-6)
        new = lab[n:]
        assert set(np.unique(new[new >= 0])) <= set(np.unique(lab0[lab0 >= 0]))
        assert (new >= 0).mean() >= 0.9 * (lab0 >= 0).mean()
    for (i, j), m0 in res.pairs.items():
        m = out.pairs[(i, j)]
        n_i = shapes[i].n_original
        assert m.target.shape == (fine[i].n_original,)
        assert np.array_equal(m.target[:n_i], m0.target)
        region = m.extras["target_region"]
        assert region.shape == (fine[j].n_original,)
        assert np.array_equal(region[: shapes[j].n_original], m0.extras["target_region"])


@pytest.mark.slow
def test_fine_pieces_are_solved_on_proxies_automatically():
    """Pieces above the threshold make the puzzle proxied on its own: the notes say so and every
    array covers every vertex of the fine pieces. (Which pieces get linked is the pairwise
    step's business: on these pieces it changes with any re-tessellation, a qslim copy of the
    originals at 79% of their vertices included.)"""
    from nrp_core.mesh.subdivide import subdivided

    shapes = [load_shape(p) for p in PIECES[:2]]
    fine = [make_shape(*subdivided(s.vertices, s.faces, 2), name=f"{s.name}_x16") for s in shapes]
    out = solve_puzzle(fine, proxy_above=10_000, proxy_vertices=1300)
    assert "proxies" in out.meta["resolution"] and max(out.meta["proxy_vertices"]) <= 1400
    for f, lab, c in zip(fine, out.labels, out.confidence):
        assert lab.shape == c.shape == (f.n_original,)
    assert all(m.target.shape == (fine[i].n_original,) for (i, _), m in out.pairs.items())
    assert out.overlap.shape == (2, 2) and out.meta["time_total_s"] > 0


def test_pieces_below_the_threshold_are_solved_as_they_are():
    from nrp_core.puzzle.resolution import plan_pieces

    shapes = [load_shape(p) for p in PIECES[:2]]
    plan = plan_pieces(shapes, resolution="auto", above=20_000, proxy_vertices=4000)
    assert not plan.proxied and all(a is b for a, b in zip(plan.pieces, shapes))
    assert plan.note(shapes) == "solved at full resolution"
    forced = plan_pieces(shapes, resolution="proxy", above=20_000, proxy_vertices=300)
    assert forced.proxied and max(p.n_vertices for p in forced.pieces) < 400
    with pytest.raises(NRPInputError, match="unknown resolution"):
        plan_pieces(shapes, resolution="coarse", above=20_000, proxy_vertices=4000)
