"""Acceptance tests of the sample scenes (issue 3).

The committed set in ``sample_scenes/data`` is checked directly (fast: it is read, not
regenerated); one fresh generation (``nrp make-samples --size small``, seed 0) checks
the command and byte-determinism against the committed files.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from nrp_core.cli import main as nrp_main
from nrp_core.geodesics import heat_geodesics
from nrp_core.maps import Map
from nrp_core.mesh import load_shape, make_shape

DATA = Path(__file__).resolve().parents[1] / "sample_scenes" / "data"


@pytest.fixture(scope="module")
def index() -> dict:
    return json.loads((DATA / "scenes.json").read_text())


_shapes: dict[str, object] = {}


def shape(rel: str):
    if rel not in _shapes:
        _shapes[rel] = load_shape(DATA / rel)
    return _shapes[rel]


def mean_edge(s) -> float:
    e = s.edges
    return float(np.linalg.norm(s.vertices[e[:, 0]] - s.vertices[e[:, 1]], axis=1).mean())


def map_entries(index, what: str | None = None):
    return [g for g in index["ground_truth"] if g["kind"] == "map" and (what is None or what in g["what"])]


def geodesic_distortion(a, b, gt: np.ndarray, n_src: int = 16, n_tgt: int = 300, seed: int = 0) -> np.ndarray:
    """Relative change |d_A - d_B| / d_A of heat geodesics between sampled pairs mapped by ``gt``."""
    rng = np.random.default_rng(seed)
    ok = np.flatnonzero(gt >= 0)
    src = rng.choice(ok, n_src, replace=False)
    tgt = rng.choice(ok, n_tgt, replace=False)
    ha, hb = heat_geodesics(a), heat_geodesics(b)
    da = np.stack([ha.distances(np.array([s]))[tgt] for s in src])
    db = np.stack([hb.distances(np.array([gt[s]]))[gt[tgt]] for s in src])
    far = da > 0.05 * a.sqrt_area  # relative error of tiny distances is meshing noise
    return np.abs(da - db)[far] / da[far]


# ------------------------------------------------------------------------ committed set
@pytest.mark.slow
def test_committed_set_is_small_and_complete(index):
    total = sum(p.stat().st_size for p in DATA.rglob("*") if p.is_file())
    assert total < 5 * 1024 * 1024, f"sample data is {total / 1e6:.2f} MB, budget 5 MB"
    for rel, info in index["meshes"].items():
        s = shape(rel)
        # files are clean: load_shape repairs nothing, so file order == internal order
        repairs = [w for w in s.warnings if "disconnected components" not in w]  # the legs scene has 4
        assert s.n_vertices == info["vertices"] == s.n_original and not repairs, (rel, s.warnings)
        assert s.n_faces == info["faces"]
        if "pose" in Path(rel).stem and "partial" not in rel and "scan" not in rel:
            assert 1500 <= s.n_vertices <= 5000 and s.is_manifold and s.n_components == 1
            assert s.n_vertices - len(s.edges) + s.n_faces == 2  # closed, genus 0
    for g in index["ground_truth"]:
        assert (DATA / g["file"]).is_file()


@pytest.mark.slow
def test_ground_truth_files_follow_the_map_contract_and_are_smooth(index):
    for g in map_entries(index):
        with np.load(DATA / g["file"], allow_pickle=False) as z:
            assert z["map"].dtype == np.int64 and z["confidence"].dtype == np.float32
        m = Map.load(DATA / g["file"])
        a, b = shape(g["source"]), shape(g["target"])
        t = m.target
        assert t.shape == (a.n_vertices,)
        assert t.min() >= -1 and t.max() < b.n_vertices, g["file"]
        assert np.array_equal(m.confidence > 0, t >= 0)
        ok = t >= 0
        if not ok.any():
            assert "unrelated" in g["what"]
            continue
        e = a.edges[ok[a.edges[:, 0]] & ok[a.edges[:, 1]]]
        d = np.linalg.norm(b.vertices[t[e[:, 0]]] - b.vertices[t[e[:, 1]]], axis=1) / mean_edge(b)
        assert d.mean() < 1.6 and np.percentile(d, 95) < 2.5, (g["file"], d.mean(), np.percentile(d, 95))


def test_full_poses_are_near_isometric(index):
    figures = {}
    for body, pair in (("Creature", (0, 1)), ("Hand", (0, 1))):
        sub = body.lower()
        g = f"gt/{body}_pose{pair[0]}__{body}_pose{pair[1]}.npz"
        a, b = shape(f"{sub}/{body}_pose{pair[0]}.ply"), shape(f"{sub}/{body}_pose{pair[1]}.ply")
        rel = geodesic_distortion(a, b, Map.load(DATA / g).target)
        figures[body] = rel.mean()
        assert rel.mean() <= 0.05, (body, rel.mean())
        assert np.median(rel) <= 0.04, (body, np.median(rel))


def test_mirrored_truth_is_a_different_near_isometry():
    a, b = shape("creature/Creature_pose0.ply"), shape("creature/Creature_pose1.ply")
    gt = Map.load(DATA / "gt/Creature_pose0__Creature_pose1.npz").target
    sym = Map.load(DATA / "gt/Creature_pose0__Creature_pose1.sym.npz").target
    ok = sym >= 0
    assert ok.mean() > 0.95
    apart = np.linalg.norm(b.vertices[gt[ok]] - b.vertices[sym[ok]], axis=1)
    assert np.median(apart) > 3 * mean_edge(b)  # left goes to right
    assert geodesic_distortion(a, b, sym).mean() <= 0.05  # the body is (nearly) symmetric


@pytest.mark.slow
def test_skinning_alone_is_near_isometric():
    """Same connectivity at rest and posed: the distortion due to the deformation only."""
    from sample_scenes.creatures import Creature, Hand
    from sample_scenes.generate import _rng, posed_mesh

    for body in (Creature(), Hand()):
        m = posed_mesh(body, body.sample_pose(_rng(7, 1)), _rng(7, 2), "small", "probe")
        rest, posed = make_shape(m.rest, m.faces), make_shape(m.vertices, m.faces)
        rel = geodesic_distortion(rest, posed, np.arange(m.n_vertices))
        assert rel.mean() <= 0.03, (body.name, rel.mean())
        assert np.percentile(rel, 95) <= 0.10, (body.name, np.percentile(rel, 95))


@pytest.mark.slow
def test_partial_truth_is_minus_one_exactly_outside_the_other_piece():
    """Two overlapping pieces of independent meshings: -1 beyond the other's region, matched inside."""
    from sample_scenes.creatures import Creature
    from sample_scenes.generate import _rng, posed_mesh
    from sample_scenes.pieces import extract, ground_truth

    body = Creature()
    pose = body.sample_pose(_rng(5, 1))
    m1 = posed_mesh(body, pose, _rng(5, 2), "small", "m1")
    m2 = posed_mesh(body, body.sample_pose(_rng(5, 3)), _rng(5, 4), "small", "m2")
    a = extract(m1, m1.rest[:, 0] > -0.2, "a")  # front
    b = extract(m2, m2.rest[:, 0] < 0.25, "b")  # back
    t = ground_truth(a, b)
    h = 2 * b.mean_edge(rest=True)
    x = a.rest[:, 0]
    assert (t[x < 0.25 - h] >= 0).all() and (t[x > 0.25 + h] == -1).all()
    # matched partners sit at the same rest point, within a vertex spacing
    ok = t >= 0
    assert np.linalg.norm(a.rest[ok] - b.rest[t[ok]], axis=1).max() < h


def test_remeshed_poses_share_no_vertex_order(index):
    for body, n in (("Creature", 4), ("Hand", 3)):
        sub = body.lower()
        shapes_ = [shape(f"{sub}/{body}_pose{i}.ply") for i in range(n)]
        assert len({s.n_vertices for s in shapes_}) == n  # different vertex counts
        for i in range(n):
            for j in range(n):
                if i == j:
                    continue
                a, b = shapes_[i], shapes_[j]
                t = Map.load(DATA / f"gt/{body}_pose{i}__{body}_pose{j}.npz").target
                k = min(a.n_vertices, b.n_vertices)
                # vertex i of A is not (near) vertex i of B: the true partner is far from it
                far = np.linalg.norm(b.vertices[t[:k]] - b.vertices[np.arange(k)], axis=1)
                assert (t[:k] == np.arange(k)).mean() < 0.01
                assert np.median(far) > 10 * mean_edge(b)
                # and the connectivity differs: almost no face of A is a face of B under the map
                fa = np.sort(t[a.faces], axis=1)
                fb = {tuple(f) for f in np.sort(b.faces, axis=1)}
                shared = np.mean([tuple(f) in fb for f in fa[:500]])
                assert shared < 0.5, shared


def test_partial_pieces(index):
    m = index["meshes"]
    full = m["creature/Creature_pose1.ply"]["vertices"]
    cut = shape("creature/Creature_pose1_partial_cut.ply")
    assert 0.4 * full < cut.n_vertices < 0.8 * full
    hol = shape("creature/Creature_pose2_partial_holes.ply")
    # three holes: three boundary loops
    f = hol.faces
    e = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
    u, c = np.unique(e, axis=0, return_counts=True)
    bnd = u[c == 1]
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    g = coo_matrix((np.ones(len(bnd)), (bnd[:, 0], bnd[:, 1])), shape=(hol.n_vertices,) * 2)
    n_lab, lab = connected_components(g, directed=False)
    loops = len(np.unique(lab[np.unique(bnd)]))
    assert loops == 3
    # overlapping scans: each covers part of the other, not all
    ab = Map.load(DATA / "gt/Creature_pose1_scan_a__Creature_pose1_scan_b.npz")
    assert 0.1 < ab.matched_fraction < 0.9
    # noise moved vertices off the clean surface but kept the truth
    noisy = shape("creature/Creature_pose3_partial_cut_noisy.ply")
    parent = shape("creature/Creature_pose3.ply")
    t = Map.load(DATA / "gt/Creature_pose3_partial_cut_noisy__Creature_pose3.npz").target
    off = np.linalg.norm(noisy.vertices - parent.vertices[t], axis=1)
    assert 0.05 * mean_edge(parent) < off.mean() < 0.5 * mean_edge(parent)
    # the unrelated extra piece maps to nothing
    assert Map.load(DATA / "gt/Extra_blob__Creature_pose0.npz").matched_fraction == 0.0


def test_multi_part_truth_covers_distinct_instances(index):
    for g in [g for g in index["ground_truth"] if g["kind"] == "parts"]:
        with np.load(DATA / g["file"], allow_pickle=False) as z:
            maps, sizes, names = z["maps"], z["sizes"], list(z["names"])
        q = shape(g["source"])
        assert maps.dtype == np.int64 and maps.shape == (len(names), q.n_vertices) and len(names) == 4
        assert (sizes >= 0.9 * q.n_vertices).all()
        # four different copies, not one found four times: their images are disjoint
        images = [set(m[m >= 0].tolist()) for m in maps]
        for i in range(len(images)):
            for j in range(i + 1, len(images)):
                assert not images[i] & images[j], (names[i], names[j])
        for k, name in enumerate(names):  # the per-instance map files agree
            assert np.array_equal(Map.load(DATA / g["file"].replace(".npz", f".{name}.npz")).target, maps[k])


def test_puzzle_truth_is_consistent(index):
    p = [g for g in index["ground_truth"] if g["kind"] == "puzzle"][0]
    pieces = [shape(rel) for rel in p["pieces"]]
    assert 4 <= len(pieces) <= 6 and len(p["pairs"]) >= 6
    labels = [np.load(DATA / rel) for rel in p["labels"]]
    assert (labels[-1] == -1).all()  # the extra piece
    ref = shape("creature/Creature_pose0.ply")
    for i, j in p["pairs"]:
        t = Map.load(DATA / f"gt/puzzle/pairs/{i}__{j}.npz").target
        ok = t >= 0
        # a pair's map and the global labels tell the same story (within a few edges)
        d = np.linalg.norm(ref.vertices[labels[i][ok]] - ref.vertices[labels[j][t[ok]]], axis=1)
        assert np.percentile(d, 95) < 3 * mean_edge(ref)


# ------------------------------------------------------------------ generator and command
@pytest.fixture(scope="module")
def generated(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("samples") / "set"
    assert nrp_main(["--quiet", "make-samples", "-o", str(out), "--seed", "0", "--size", "small"]) == 0
    return out


@pytest.mark.slow
def test_same_seed_gives_byte_identical_files(generated, index, tmp_path):
    fresh = json.loads((generated / "scenes.json").read_text())
    assert fresh["meshes"].keys() == index["meshes"].keys()
    listed = list(fresh["meshes"]) + [g["file"] for g in fresh["ground_truth"]]
    same_as_committed = all((generated / r).read_bytes() == (DATA / r).read_bytes() for r in listed + ["scenes.json"])
    if not same_as_committed:
        # another platform's floating point may differ from the committed set; the
        # generator must still be deterministic: a second run gives the same bytes
        again = tmp_path / "again"
        assert nrp_main(["--quiet", "make-samples", "-o", str(again)]) == 0
        for r in listed + ["scenes.json"]:
            assert (generated / r).read_bytes() == (again / r).read_bytes(), r


@pytest.mark.slow
def test_regenerating_replaces_the_previous_set(generated, tmp_path):
    # before writing, a run removes what the previous run listed, and nothing else
    import shutil

    d = tmp_path / "copy"
    shutil.copytree(generated, d)
    (d / "mine.txt").write_text("not ours")
    from sample_scenes.generate import _remove_previous

    _remove_previous(d)
    left = sorted(str(p.relative_to(d)) for p in d.rglob("*") if p.is_file())
    assert left == ["mine.txt", "scenes.json"]


def test_make_samples_bad_output_is_a_clear_error(tmp_path, capsys):
    f = tmp_path / "file.txt"
    f.write_text("x")
    assert nrp_main(["make-samples", "-o", str(f)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and "Fix:" in err


# ----------------------------------------------------------------------------- Blender
@pytest.mark.blender
@pytest.mark.slow
def test_blend_scenes_match_the_meshes(index, tmp_path):
    bpy = pytest.importorskip("bpy")
    from sample_scenes.make_blend import BLEND_FILES, READY_FOR
    from sample_scenes.make_blend import main as make_blend

    assert make_blend(["--data", str(DATA), "--out", str(tmp_path)]) == 0
    for fname, scenes in BLEND_FILES.items():
        for path in (tmp_path / fname, DATA / "blend" / fname):
            if not path.is_file():
                continue
            bpy.ops.wm.open_mainfile(filepath=str(path))
            for scene in scenes:
                coll = bpy.data.collections[scene]
                for rel in index["scenes"][scene]:
                    info = index["meshes"][rel]
                    obj = coll.objects[info["object"]]
                    assert obj.type == "MESH" and obj["nrp_file"] == rel
                    assert len(obj.data.vertices) == info["vertices"] and len(obj.data.polygons) == info["faces"]
                    v = np.empty(len(obj.data.vertices) * 3, np.float32)
                    obj.data.attributes["position"].data.foreach_get("vector", v)
                    assert np.allclose(v.reshape(-1, 3), shape(rel).vertices, atol=1e-6)  # same order
            _, selected, active = READY_FOR[fname]
            assert bpy.context.view_layer.objects.active.name == active
            assert sorted(o.name for o in bpy.context.selected_objects) == sorted(set(selected + [active]))
    bpy.ops.wm.read_homefile(use_empty=True)


@pytest.mark.slow
def test_nrp_evaluate_reads_the_ground_truth(capsys):
    """The truth evaluated against itself: ``nrp evaluate GT GT TARGET`` runs and reports 0 error."""
    from nrp_core.cli import COMMAND_MODULES

    if "nrp_core.commands.evaluate" not in COMMAND_MODULES:
        pytest.skip("'nrp evaluate' is not registered yet")
    capsys.readouterr()
    # (small targets: evaluate's geodesics cost about 10 s of CPU on a 2.5k-vertex target)
    for gt, target in (
        ("gt/Creature_pose1_scan_a__Creature_pose1_scan_b.npz", "creature/Creature_pose1_scan_b.ply"),
        ("gt/parts/Hand_finger_query__Hand_pose1.middle.npz", "hand/Hand_pose1.ply"),
    ):
        assert nrp_main(["--json", "--quiet", "evaluate", str(DATA / gt), str(DATA / gt), str(DATA / target)]) == 0
        out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
        assert out["ok"]
        flat = json.dumps(out)
        means = [v for k, v in _walk(out) if "mean" in k and "error" in k and isinstance(v, (int, float))]
        assert means and all(abs(v) < 1e-9 for v in means), flat
    # and a wrong map (another finger) is scored as wrong
    wrong, gt = (
        DATA / "gt/parts/Hand_finger_query__Hand_pose1.ring.npz",
        DATA / "gt/parts/Hand_finger_query__Hand_pose1.middle.npz",
    )
    assert nrp_main(["--json", "--quiet", "evaluate", str(wrong), str(gt), str(DATA / "hand/Hand_pose1.ply")]) == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    means = [v for k, v in _walk(out) if "mean" in k and "error" in k and isinstance(v, (int, float))]
    assert means and min(means) > 0.02, out


def _walk(d, prefix=""):
    if isinstance(d, dict):
        for k, v in d.items():
            yield from _walk(v, f"{prefix}.{k}" if prefix else str(k))
    else:
        yield prefix, d
