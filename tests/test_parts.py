"""nrp_core.parts: K from Eqns 1-3, pruning, auto psi, the find_parts contract, real data."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from nrp_core.errors import NRPCancelled, NRPInputError
from nrp_core.mesh import load_shape, make_shape
from nrp_core.parts import find_parts
from nrp_core.parts.auto import auto_psi
from nrp_core.parts.consistency import consistency_matrix
from nrp_core.parts.discs import DiscStore, query_distances
from nrp_core.parts.pruning import diffusion_prune, query_disc_csr

ROOT = Path(__file__).resolve().parents[1]
SAMPLES = ROOT / "sample_scenes" / "data"


@pytest.fixture(scope="module")
def leg():
    return load_shape(SAMPLES / "creature" / "Creature_leg_query.ply")


@pytest.fixture(scope="module")
def pose1():
    return load_shape(SAMPLES / "creature" / "Creature_pose1.ply")


def _rigid(shape, seed=0):
    rng = np.random.default_rng(seed)
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    q *= np.sign(np.linalg.det(q))
    return make_shape(shape.vertices @ q.T + rng.normal(size=3), shape.faces, name="moved")


def test_consistency_matrix_isometric_copy(leg):
    """Identity correspondences to a rigid copy: every in-disc pair is perfectly consistent (K = 1)."""
    moved = _rigid(leg)
    delta = 0.25 * leg.bbox_diagonal
    dq = query_distances(leg, delta)
    store = DiscStore(moved, delta)
    ids = np.arange(0, leg.n_vertices, 3)
    k = consistency_matrix(ids, ids, dq, store, moved.vertices, delta, 0.7)
    assert k.diagonal().max() == 0
    assert abs(k - k.T).max() == 0
    sub = np.isfinite(dq[np.ix_(ids, ids)])
    np.fill_diagonal(sub, False)
    # the graph metric of a rigid copy is the same up to quantisation: all in-disc pairs link, weight ~1
    linked = k.toarray() > 0
    assert (linked & sub).sum() >= 0.98 * sub.sum()
    assert np.asarray(k[linked]).min() > 0.95
    # a shuffled map is mostly inconsistent
    rng = np.random.default_rng(1)
    wrong = rng.permutation(ids)
    kw = consistency_matrix(ids, wrong, dq, store, moved.vertices, delta, 0.7)
    assert kw.nnz < 0.2 * k.nnz and kw.sum() < 0.1 * k.sum()


def test_pruning_keeps_the_consistent_group(leg):
    moved = _rigid(leg, 2)
    delta = 0.25 * leg.bbox_diagonal
    dq = query_distances(leg, delta)
    store = DiscStore(moved, delta)
    rng = np.random.default_rng(3)
    ids = np.arange(0, leg.n_vertices, 2)
    junk_q = rng.choice(ids, 3 * ids.size)
    junk_t = rng.integers(0, moved.n_vertices, junk_q.size)
    cq = np.concatenate([ids, junk_q])
    ct = np.concatenate([ids, junk_t])
    k = consistency_matrix(cq, ct, dq, store, moved.vertices, delta, 0.7)
    group, _ = diffusion_prune(cq, ct, k, query_disc_csr(dq), moved.n_vertices, 0.1)
    correct = np.mean(cq[group] == ct[group])
    assert group.size >= 0.8 * ids.size and correct >= 0.95


def test_auto_psi_picks_the_largest_jump():
    assert auto_psi([40, 39, 38, 10, 9, 9, 8], 30, floor=3) == 3
    # the seed's Figure 9 shape: two plateaus of six
    assert auto_psi([30, 29, 30, 28, 29, 31, 10, 9, 11, 10, 12, 9], 30, floor=3) in (6, 12)
    assert auto_psi([202, 150, 135, 89, 87, 84, 40, 36, 36, 35, 33, 29, 28, 20, 12, 8, 6, 5, 4], 30, floor=3) == 6
    assert auto_psi([50], 30, floor=3) == 1
    assert auto_psi([], 30) == 0
    assert auto_psi([10, 9, 8, 1, 1], 2) == 2  # the jump at 3 is beyond max_parts
    # scale free
    assert auto_psi(np.array([40, 39, 38, 10, 9, 9, 8]) * 7, 30, floor=21) == 3


@pytest.mark.slow
def test_find_parts_scene_finds_the_exact_copy_and_maps_original_ids(leg, pose1):
    """Target = [pose1, a rigidly moved copy of the query]: part 1 is the copy, near-identity."""
    moved = _rigid(leg, 4)
    res = find_parts(leg, [pose1, moved], 2)
    assert res.maps.shape == (res.k, leg.n_original) and res.maps.dtype == np.int64
    assert res.k >= 1 and res.target_index[0] == 1
    m = res.maps[0]
    ok = m >= 0
    assert ok.mean() >= 0.8
    err = np.linalg.norm(
        moved.vertices[moved.original_to_internal[m[ok]]]
        - moved.vertices[moved.original_to_internal[np.flatnonzero(ok)]],
        axis=1,
    )
    assert np.mean(err <= 0.05 * moved.sqrt_area) >= 0.95
    assert np.all(np.diff(res.scores) <= 0)
    assert res.confidence.dtype == np.float32 and res.confidence.max() <= 1 and res.confidence.min() >= 0
    assert set(res.timings) >= {"preprocessing", "consistency_matrix", "clusters", "propagation", "total"}


def test_find_parts_errors_and_cancel(leg, pose1):
    with pytest.raises(NRPInputError):
        find_parts(leg, pose1, 0)
    with pytest.raises(NRPInputError, match="unknown parts parameter"):
        find_parts(leg, pose1, 2, c_zero=0.7)
    with pytest.raises(NRPInputError):
        find_parts(leg, [], 2)

    def cancel(fraction, message):
        if fraction >= 0.3:
            raise NRPCancelled("stop")

    with pytest.raises(NRPCancelled):
        find_parts(leg, pose1, 2, progress=cancel)


@pytest.mark.slow
def test_cli_writes_the_contract(tmp_path, leg):
    out = tmp_path / "parts.npz"
    cmd = [
        sys.executable,
        "-m",
        "nrp_core.cli",
        "parts",
        str(SAMPLES / "creature" / "Creature_leg_query.ply"),
        str(SAMPLES / "creature" / "Creature_pose1.ply"),
        "-k",
        "2",
        "-o",
        str(out),
    ]
    r = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    z = np.load(out, allow_pickle=False)
    assert z["maps"].dtype == np.int64 and z["maps"].shape[1] == leg.n_original
    assert z["scores"].dtype == np.float64 and z["sizes"].dtype == np.int64
    assert z["confidence"].dtype == np.float32
    assert z["maps"].max() < 5000


@pytest.mark.slow
def test_tosca_two_centaurs_back_leg(data_dir):
    """Real data: a back leg cropped from centaur3, scene = centaur3 + centaur0, K = 4: part 1 is
    the leg itself and the same leg of centaur0 is among the parts, both with a true-positive
    rate >= 94 % (BCICP truth, within 0.05 sqrt(area))."""
    sys.path.insert(0, str(ROOT / "benchmarks"))
    from parts_data import crop, gt_from_source, hoof_seeds, load_tosca
    from scipy.sparse.csgraph import dijkstra

    from nrp_core.geodesics import edge_graph

    src = load_tosca(data_dir, "centaur3")
    q, sel = crop(src, hoof_seeds(src)["back_right"], 300)
    names = ["centaur3", "centaur0"]
    targets = [load_tosca(data_dir, n) for n in names]
    res = find_parts(q, targets, 4)
    tps = []
    for i in range(res.k):
        ti = int(res.target_index[i])
        gt = gt_from_source(data_dir, "centaur3", names[ti], src.n_vertices)[sel]
        m = res.maps[i]
        ok = (m >= 0) & (gt >= 0)
        u = np.unique(gt[ok])
        d = dijkstra(edge_graph(targets[ti]), indices=u)
        tps.append(
            (ti, float(np.mean(d[np.searchsorted(u, gt[ok]), m[ok]] <= 0.05 * targets[ti].sqrt_area)), int(ok.sum()))
        )
    assert tps[0][0] == 0 and tps[0][1] >= 0.99 and tps[0][2] >= 0.9 * len(sel) * 0.7
    assert any(ti == 1 and tp >= 0.94 and n >= 100 for ti, tp, n in tps[1:]), tps


def test_consistency_matrix_numpy_and_compiled_paths_agree(leg, pose1):
    delta = 0.25 * leg.bbox_diagonal
    dq = query_distances(leg, delta)
    store = DiscStore(pose1, delta)
    rng = np.random.default_rng(5)
    cq = np.repeat(np.arange(0, leg.n_vertices, 4), 6)
    ct = rng.integers(0, pose1.n_vertices, cq.size)
    a = consistency_matrix(cq, ct, dq, store, pose1.vertices, delta, 0.7, use_numba=True)
    b = consistency_matrix(cq, ct, dq, store, pose1.vertices, delta, 0.7, use_numba=False)
    assert a.nnz == b.nnz and abs(a - b).max() < 1e-12


def test_disc_store_lookup_matches_disc_rows(pose1):
    delta = 0.1 * pose1.sqrt_area
    store = DiscStore(pose1, delta)
    c = np.arange(0, pose1.n_vertices, 50)
    pos, vert, dist = store.rows(c)
    assert np.allclose(store.lookup(c[pos], vert), dist)
    assert np.all(dist <= delta * (1 + 1e-6))
    far = np.isinf(store.lookup(c, (c + pose1.n_vertices // 2) % pose1.n_vertices))
    assert far.mean() > 0.5


def test_plain_python_paths_give_the_same_result(leg, monkeypatch):
    """Without numba (the optional 'fast' extra) pruning and disc lookups give identical results."""
    from nrp_core.parts import _greedy, discs

    moved = _rigid(leg, 6)
    delta = 0.25 * leg.bbox_diagonal
    dq = query_distances(leg, delta)
    rng = np.random.default_rng(7)
    ids = np.arange(0, leg.n_vertices, 3)
    cq = np.concatenate([ids, rng.choice(ids, ids.size)])
    ct = np.concatenate([ids, rng.integers(0, moved.n_vertices, ids.size)])
    store = DiscStore(moved, delta)
    k = consistency_matrix(cq, ct, dq, store, moved.vertices, delta, 0.7)
    g1, _ = diffusion_prune(cq, ct, k, query_disc_csr(dq), moved.n_vertices, 0.1)
    h = ct.size // 2
    d1 = store.lookup(ct[:h], ct[h : 2 * h])
    monkeypatch.setattr(_greedy, "greedy", _greedy._greedy_py)
    monkeypatch.setattr(discs, "row_lookup", None)
    g2, _ = diffusion_prune(cq, ct, k, query_disc_csr(dq), moved.n_vertices, 0.1)
    assert np.array_equal(g1, g2)
    assert np.array_equal(d1, store.lookup(ct[:h], ct[h : 2 * h]))


def test_raw_candidates_per_mesh_of_a_scene():
    """With mesh offsets, every query row gets its top m in *each* mesh, nearest first."""
    from nrp_core.parts.raw import raw_correspondences

    rng = np.random.default_rng(5)
    dq = rng.normal(size=(7, 16)).astype(np.float32)
    dt = rng.normal(size=(50, 16)).astype(np.float32)
    dt[:3] = dq[0]  # mesh 0 holds exact copies of row 0: they must not crowd mesh 1 out
    groups = np.array([0, 20, 50])
    row, col, d2 = raw_correspondences(dq, dt, 4, groups)
    assert row.size == 7 * 8
    for r in range(7):
        c = col[row == r]
        assert np.sum(c < 20) == 4 and np.sum(c >= 20) == 4
        full = ((dt - dq[r]) ** 2).sum(1)
        for lo, hi in zip(groups[:-1], groups[1:]):
            best = np.sort(full[lo:hi])[:4]
            got = np.sort(d2[row == r][(c >= lo) & (c < hi)])
            assert np.allclose(got, best, rtol=1e-4, atol=1e-4)
    _, col1, _ = raw_correspondences(dq, dt, 4)
    assert np.all(col1[:3] < 3) and np.sum(col1[:4] >= 20) <= 1  # without groups the copies come first


@pytest.mark.slow
def test_mirror_image_is_told_apart_by_the_mirrored_query(leg):
    """Target = [the query rigidly moved, its mirror image]: the copy ranks first and is
    same-side; the mirror image's support comes from the mirrored query (SHOT is chiral)."""
    from nrp_core.parts.chirality import mirrored_shape, region_support
    from nrp_core.parts.raw import descriptor_sq_dist, shot_features

    mir = mirrored_shape(leg)
    assert np.allclose(mir.area, leg.area) and np.array_equal(mir.faces, leg.faces[:, ::-1])
    r = 0.12 * leg.bbox_diagonal
    a, b = shot_features(leg, r), shot_features(mir, r)
    # reflecting changes SHOT (right-handed frame) far more than a rigid motion does
    c = shot_features(_rigid(leg, 6), r)
    assert np.median(descriptor_sq_dist(a, b)) > 5 * np.median(descriptor_sq_dist(a, c))
    region = np.zeros(10, bool)
    region[:5] = True
    assert region_support([np.array([0, 1, 2]), np.array([3, 8, 9]), np.array([4, 4])], region) == 5

    res = find_parts(leg, [_rigid(leg, 7), _rigid(mirrored_shape(leg), 8)], 2)
    assert res.k == 2 and list(res.target_index) == [0, 1]
    sup, sup_m = res.info["part_support"], res.info["part_support_mirror"]
    assert sup[0] > sup_m[0] and sup_m[1] > sup[1]


def test_rank_parts_tiers_and_scene_psi():
    from nrp_core.parts.auto import scene_psi
    from nrp_core.parts.rank import rank_parts

    def part(mesh, mirrored, quality, size, cluster):
        return {"mesh": mesh, "mirrored": mirrored, "quality": quality, "size": size, "cluster": cluster}

    found = [
        part(0, False, -0.2, 100, 0),
        part(0, True, -0.5, 60, 1),
        part(1, False, -0.9, 30, 2),
        part(1, False, -0.7, 20, 3),
        part(1, True, -0.8, 40, 4),
        part(0, False, -1.0, 50, 5),
    ]
    ranked = rank_parts(found, True)
    # each mesh's best same-side part (by quality: cluster 3 beats the larger cluster 2), then
    # each mesh's best mirror image, then the rest
    assert [d["cluster"] for d in ranked] == [0, 3, 1, 4, 5, 2]
    assert np.all(np.diff([d["score"] for d in ranked]) < 0)
    assert scene_psi(ranked) == 4
    assert scene_psi(rank_parts(found[:1] + found[2:4], True)) == 2  # no mirror images: psi = meshes
    flat = rank_parts(found, False)
    assert [d["mirrored"] for d in flat] == [False] * 4 + [True] * 2


def test_anchor_check_drops_a_displaced_region(leg):
    """Identity onto a rigid copy passes; a block of vertices sent elsewhere is dropped."""
    from nrp_core.parts.verify import anchor_consistent

    moved = _rigid(leg, 9)
    n = leg.n_vertices
    f = np.arange(n)
    delta = 0.25 * leg.bbox_diagonal
    core = np.arange(0, n, 5)
    assert anchor_consistent(f, core, leg, moved, delta, 0.3).mean() >= 0.97
    far = np.argsort(-np.linalg.norm(leg.vertices - leg.vertices[0], axis=1))[: n // 10]
    near = np.argsort(np.linalg.norm(leg.vertices - leg.vertices[0], axis=1))[: far.size]
    g = f.copy()
    g[far] = near  # the far end mapped onto the near end: locally plausible, globally wrong
    keep = anchor_consistent(g, core, leg, moved, delta, 0.3)
    assert keep[far].mean() <= 0.1
    rest = np.setdiff1d(np.arange(n), np.concatenate([far, near]))
    assert keep[rest].mean() >= 0.95


@pytest.mark.slow
def test_tosca_hard_centaurs_first_parts_are_the_leg(data_dir):
    """Real data, the two centaurs whose back leg was missed or weak before (centaur1,
    centaur5) beside the source: with K = 3 the first 3 parts are the query's back-right
    leg on the 3 distinct meshes, each with >= 94 % true positives (BCICP truth)."""
    sys.path.insert(0, str(ROOT / "benchmarks"))
    from parts_data import crop, hoof_seeds, load_tosca

    src = load_tosca(data_dir, "centaur3")
    q, sel = crop(src, hoof_seeds(src)["back_right"], 300)
    names = ["centaur1", "centaur3", "centaur5"]
    targets = [load_tosca(data_dir, n) for n in names]
    for whole in (False, True):
        res = find_parts(q, targets, 3, whole_parts=whole)
        _assert_one_true_part_per_mesh(data_dir, res, "centaur3", src, sel, names, targets, whole)


def test_context_signature_is_isometry_invariant_and_place_specific(pose1):
    """The same anchor on a rigid copy gives the same signature (deviation ~0); an anchor
    at the far end of the mesh gives a clearly different one."""
    from nrp_core.parts.context import ContextSignatures, context_deviation
    from nrp_core.parts.scene import build_scene

    scene = build_scene([pose1, _rigid(pose1, 4)])
    cs = ContextSignatures(scene)
    n = pose1.n_vertices
    a = 0
    b = int(np.argmax(np.linalg.norm(pose1.vertices - pose1.vertices[a], axis=1)))
    order = np.arange(3)

    def at(v):
        return np.array([v, -1, -1])

    sig = np.stack([cs.signature(at(a), order), cs.signature(at(n + a), order), cs.signature(at(n + b), order)])
    assert np.all(np.isfinite(sig)) and np.all(np.diff(sig, axis=1) >= 0)  # quantiles ascend
    assert np.abs(sig[0] - sig[1]).max() < 1e-9
    assert np.abs(sig[0] - sig[2]).mean() > 0.05  # sqrt(area) units
    # the anchor is the first matched vertex in ``order``
    assert np.allclose(cs.signature(np.array([-1, n + a, n + b]), order), sig[1])
    dev = context_deviation(sig, np.array([0, 1, 1]), np.array([True, True, False]))
    assert dev[1] < 1e-9 and dev[2] > 0.05 and dev[0] < 1e-9
    assert np.all(np.isnan(cs.signature(np.array([-1, -1, -1]), order)))


def test_rank_parts_context_prefers_the_consensus_place():
    """Mesh 2 holds a part that fits the descriptors better but sits elsewhere on its mesh
    than the other meshes' parts: with the context term the consistent part wins there."""
    from nrp_core.parts.rank import rank_parts

    levels = np.linspace(0.0, 1.0, 16)

    def part(mesh, quality, cluster, shift):
        return {
            "mesh": mesh,
            "mirrored": False,
            "quality": quality,
            "size": 10.0,
            "cluster": cluster,
            "signature": levels + shift,
        }

    found = [part(0, -0.5, 0, 0.0), part(1, -0.6, 1, 0.01), part(2, -0.7, 2, 0.005), part(2, -0.4, 3, 0.3)]
    best2 = [d["cluster"] for d in rank_parts(found, True, 0.05) if d["mesh"] == 2][0]
    assert best2 == 2
    plain = [d["cluster"] for d in rank_parts(found, True, 0.0) if d["mesh"] == 2][0]
    assert plain == 3
    # small deviations (within the references' own spread) do not override the descriptor fit
    found[3]["signature"] = levels + 0.012
    assert [d["cluster"] for d in rank_parts(found, True, 0.05) if d["mesh"] == 2][0] == 3


@pytest.mark.slow
def test_tosca_horse7_back_leg_beats_its_front_leg(data_dir):
    """Real data: horse7's front leg fits a back-leg query's SHOT better than its own
    (deformed) back leg; in a scene with one other horse the context term still makes the
    first 2 parts the query's back-right leg on both meshes, each >= 94 % true positives
    (with ``context_scale=0`` horse7's part is its front leg)."""
    sys.path.insert(0, str(ROOT / "benchmarks"))
    from parts_data import crop, hoof_seeds, load_tosca

    src = load_tosca(data_dir, "horse0")
    q, sel = crop(src, hoof_seeds(src)["back_right"], 300)
    names = ["horse5", "horse7"]
    targets = [load_tosca(data_dir, n) for n in names]
    for whole in (False, True):
        res = find_parts(q, targets, 2, whole_parts=whole)
        _assert_one_true_part_per_mesh(data_dir, res, "horse0", src, sel, names, targets, whole)


def test_pair_distance_is_isometry_invariant_and_per_mesh(pose1):
    """Anchor-to-anchor geodesic distance (per sqrt(area)) is the same on a rigid copy,
    symmetric, 0 to itself, and NaN across meshes or for an unmatched anchor."""
    from nrp_core.parts.context import ContextSignatures
    from nrp_core.parts.scene import build_scene

    scene = build_scene([pose1, _rigid(pose1, 5)])
    cs = ContextSignatures(scene)
    n = pose1.n_vertices
    a, b = 0, int(np.argmax(np.linalg.norm(pose1.vertices - pose1.vertices[0], axis=1)))
    d0 = cs.pair_distance(a, b)
    assert d0 > 0.1 and abs(cs.pair_distance(n + a, n + b) - d0) < 1e-9
    assert abs(cs.pair_distance(b, a) - d0) < 1e-9 and cs.pair_distance(a, a) == 0.0
    assert np.isnan(cs.pair_distance(a, n + b)) and np.isnan(cs.pair_distance(-1, b))
    assert cs.anchor(np.array([-1, n + a, b]), np.arange(3)) == n + a


def test_rank_parts_pair_check_picks_the_consistent_mirror_image():
    """Mesh 3's better-fitting mirror-image candidate sits at another distance from its
    same-side part than the other meshes' mirror images (a head tip for the other hoof):
    with the pair check the consistent candidate is mesh 3's best mirror image."""
    from nrp_core.parts.rank import rank_parts

    sig = np.linspace(0.0, 1.0, 16)
    dist = {}  # (anchor, anchor) -> distance per sqrt(area)

    def part(mesh, mirrored, quality, cluster, anchor):
        return {
            "mesh": mesh,
            "mirrored": mirrored,
            "quality": quality,
            "size": 10.0,
            "cluster": cluster,
            "signature": sig,
            "anchor": anchor,
        }

    found = []
    for m in range(4):
        found.append(part(m, False, -0.3, 10 * m, 100 * m))
        found.append(part(m, True, -0.6, 10 * m + 1, 100 * m + 1))
        dist[(100 * m + 1, 100 * m)] = 0.40 + 0.01 * m
    found.append(part(3, True, -0.5, 39, 399))  # fits better, but far from mesh 3's part
    dist[(399, 300)] = 1.2

    def pair(a, b):
        return dist.get((a, b), float("nan"))

    def best_mirror(ranked):
        return [d["cluster"] for d in ranked if d["mesh"] == 3 and d["mirrored"]][0]

    assert best_mirror(rank_parts(found, True, 0.05)) == 39  # descriptors alone
    ranked = rank_parts(found, True, 0.05, pair_distance=pair)
    assert best_mirror(ranked) == 31
    assert [d["cluster"] for d in ranked[:4]] == [0, 10, 20, 30]  # same-side parts untouched
    # a small spread in the distance (pose noise) does not override the descriptor fit
    dist[(399, 300)] = 0.415
    assert best_mirror(rank_parts(found, True, 0.05, pair_distance=pair)) == 39


def test_refill_gives_a_mesh_without_a_same_side_part_its_next_clusters():
    """After the first pass, only meshes lacking a side get more clusters (largest first)."""
    from types import SimpleNamespace

    from nrp_core.parts.api import _refill

    scene = SimpleNamespace(meshes=[0, 1, 2], mesh_of=np.repeat(np.arange(3), 10))
    ct = np.arange(30)
    clusters = [np.array([m * 10 + j]) for j in range(4) for m in range(3)]  # cluster i on mesh i % 3
    todo = [0, 1, 2, 3, 4, 5]
    found = [
        {"mesh": 0, "mirrored": False},
        {"mesh": 1, "mirrored": True},
        {"mesh": 2, "mirrored": False},
        {"mesh": 2, "mirrored": True},
    ]
    assert _refill(clusters, ct, scene, todo, found, False, 2) == [7, 10]  # mesh 1 lacks a same-side part
    assert _refill(clusters, ct, scene, todo, found, True, 1) == [6, 7]  # and mesh 0 a mirror image
    assert _refill(clusters, ct, scene, todo, found[:1] + found[1:], False, 0) == []


def _assert_one_true_part_per_mesh(data_dir, res, source_name, src, sel, names, targets, whole=False):
    """Part i lies on a distinct mesh. Grown maps (``whole=False``): >= 50 query vertices with
    ground truth mapped, >= 94% of them within 0.05 sqrt(area) (edge-graph geodesic) of the
    BCICP truth. Whole parts: every query vertex with truth mapped, and >= 60% of them (the
    share of the whole query, which the grown map alone reaches on the source mesh only)
    within that distance."""
    from parts_data import gt_from_source
    from scipy.sparse.csgraph import dijkstra

    from nrp_core.geodesics import edge_graph

    n = len(names)
    assert res.k == n and sorted(res.target_index.tolist()) == list(range(n))
    for i in range(n):
        ti = int(res.target_index[i])
        gt = gt_from_source(data_dir, source_name, names[ti], src.n_vertices)[sel]
        m = res.maps[i]
        ok = (m >= 0) & (gt >= 0)
        u = np.unique(gt[ok])
        d = dijkstra(edge_graph(targets[ti]), indices=u)
        good = d[np.searchsorted(u, gt[ok]), m[ok]] <= 0.05 * targets[ti].sqrt_area
        if whole:
            assert ok.sum() == (gt >= 0).sum()
            assert good.mean() >= 0.6, (names[ti], float(good.mean()))
            continue
        assert ok.sum() >= 50
        tp = float(np.mean(good))
        assert tp >= 0.94, (names[ti], tp, int(ok.sum()))
