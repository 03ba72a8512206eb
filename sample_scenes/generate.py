"""Build the whole sample set into a folder: meshes, ground truth, ``scenes.json``.

Layout (``DIR`` = the output folder; file stems are the Blender object names)::

    creature/Creature_pose{0..3}.ply          full poses, each meshed on its own
    creature/Creature_pose1_partial_cut.ply   plane cut of pose 1
    creature/Creature_pose2_partial_holes.ply pose 2 with geodesic holes
    creature/Creature_pose3_partial_cut_noisy.ply  a cut of pose 3 with normal noise
    creature/Creature_pose1_scan_{a,b}.ply    two overlapping pieces of pose 1, each from
                                              its own meshing (front / back)
    creature/Creature_leg_query.ply           the front-left leg of pose 0
    creature/Creature_legs_scene.ply          the four legs of pose 2 alone (4 components)
    hand/Hand_pose{0..2}.ply, hand/Hand_pose2_partial_cut.ply, hand/Hand_finger_query.ply
    puzzle/Puzzle_piece{0..3}.ply             overlapping pieces, each from its own pose
    puzzle/Puzzle_piece4_extra.ply            the extra piece again (5th puzzle piece)
    extra/Extra_blob.ply                      belongs to nothing (its maps are all -1)
    gt/<source>__<target>.npz                 map files (nrp_core.maps contract)
    gt/<pose i>__<pose j>.sym.npz             creature: the left-right mirrored truth
    gt/parts/<query>__<target>.npz            multi-part truth: maps (K, n_query), sizes, names
    gt/parts/<query>__<target>.<instance>.npz one map file per instance
    gt/puzzle/pairs/<i>__<j>.npz, gt/puzzle/labels/<i>.npy, gt/puzzle/pieces.json
    scenes.json                               every file: what it is, sizes, sha256; every
                                              ground truth: which pair it maps

Every random choice comes from ``numpy.random.default_rng([seed, tag])`` with a fixed
tag per item, so each item depends only on the seed; no timestamps are written.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Callable

import numpy as np

from sample_scenes import files
from sample_scenes.creatures import Body, Creature, Hand
from sample_scenes.pieces import SampleMesh, extract, ground_truth, holes, plane_cut, with_noise
from sample_scenes.remesh import mesh_rest_surface
from sample_scenes.sdf import Capsule, Ellipsoid, Model, Part, Torus
from sample_scenes.skinning import skin

SIZES = {"small": 1.0, "full": 0.5}  # grid spacing factor: full has about 4x the vertices
FORMAT_VERSION = 1


class _Writer:
    """Collects what was written for ``scenes.json``."""

    def __init__(self, root: Path, progress: Callable[[str], None]):
        self.root = root
        self.progress = progress
        self.meshes: dict[str, dict] = {}
        self.truth: list[dict] = []
        self.paths: dict[str, str] = {}  # mesh name -> relative path

    def mesh(self, m: SampleMesh, rel: str, what: str, **info) -> None:
        files.write_ply(self.root / rel, m.vertices, m.faces)
        self.paths[m.name] = rel
        self.meshes[rel] = {
            "object": m.name,
            "what": what,
            "body": m.body,
            "vertices": m.n_vertices,
            "faces": int(len(m.faces)),
            "parent": self.paths.get(m.parent.name) if m.parent is not None else None,
            **info,
        }

    def gt(self, a: SampleMesh, b: SampleMesh, what: str, rel: str | None = None, transform=None) -> np.ndarray:
        t = ground_truth(a, b, transform)
        rel = rel or f"gt/{a.name}__{b.name}.npz"
        files.write_map(
            self.root / rel,
            t,
            self.paths[a.name],
            self.paths[b.name],
            {"method": "ground_truth", "generator": "sample_scenes", "what": what},
        )
        self.truth.append(
            {
                "file": rel,
                "kind": "map",
                "source": self.paths[a.name],
                "target": self.paths[b.name],
                "what": what,
                "matched": int((t >= 0).sum()),
                "n_source": a.n_vertices,
            }
        )
        return t


def _rng(seed: int, tag: int) -> np.random.Generator:
    return np.random.default_rng([seed, tag])


def _spacing(body: Body, size: str, rng: np.random.Generator) -> float:
    return body.spacing_small * SIZES[size] * rng.uniform(0.93, 1.07)


def posed_mesh(
    body: Body, pose: tuple, mesh_rng: np.random.Generator, size: str, name: str, refine: float = 1.0
) -> SampleMesh:
    """A fresh meshing of ``body``'s rest surface, moved into ``pose`` by skinning.

    ``refine`` scales the grid spacing (0.6: about 2.8 times the vertices)."""
    rest, faces = mesh_rest_surface(body.model, refine * _spacing(body, size, mesh_rng), mesh_rng)
    a, t = body.skeleton.forward(*pose)
    posed = skin(rest, body.model.bone_weights(rest), a, t)
    return SampleMesh(name, posed, faces, rest, body.name)


def instance_transform(body: Body, i: int, j: int):
    """Rest points of instance ``i`` -> the corresponding rest points of instance ``j``."""
    oi, ri = body.instances[i]
    oj, rj = body.instances[j]
    m = rj @ ri.T
    return lambda p: (p - oi) @ m.T + oj


def instance_mask(body: Body, rest: np.ndarray, i: int, radius: float, extend: float = 0.0) -> np.ndarray:
    """``(n,) bool``: rest points on instance ``i`` past its cut (the repeated part
    proper); ``extend`` (model units) moves the cut towards the body."""
    o, _ = body.instances[i]
    ax = body.instance_axis[i]
    d = rest - o
    along = d @ ax
    perp = np.linalg.norm(d - along[:, None] * ax, axis=1)
    return (along > body.instance_cut - extend) & (perp < radius)


def extra_blob(size: str, rng: np.random.Generator) -> SampleMesh:
    """An unrelated closed surface: a knotted-looking torus with two lumps."""
    model = Model(
        [
            Part(Torus((0.0, 0.0, 0.0), 0.32, 0.09, ((1.0, 0.0, 0.0), (0.0, 0.8, 0.6), (0.0, -0.6, 0.8))), 0, 0.0, 0),
            Part(Ellipsoid((0.34, 0.0, 0.05), (0.16, 0.13, 0.12)), 0, 0.08, 1),
            Part(Capsule((-0.3, 0.1, 0.0), (-0.55, 0.25, 0.2), 0.08, 0.05), 0, 0.06, 2),
        ],
        n_bones=1,
        name="extra",
    )
    v, f = mesh_rest_surface(model, 0.03 * SIZES[size] * rng.uniform(0.95, 1.05), rng)
    v = v + np.array([0.0, 1.2, 0.3])
    return SampleMesh("Extra_blob", v, f, np.full_like(v, np.nan), "extra")


def _creature(w: _Writer, seed: int, size: str, extra: SampleMesh) -> None:
    body = Creature()
    poses = [body.sample_pose(_rng(seed, 100 + i)) for i in range(4)]
    full = []
    for i, pose in enumerate(poses):
        w.progress(f"creature pose {i}")
        m = posed_mesh(body, pose, _rng(seed, 200 + i), size, f"Creature_pose{i}")
        w.mesh(m, f"creature/{m.name}.ply", f"creature, pose {i}, full, its own meshing")
        full.append(m)
    mirror = np.array([1.0, -1.0, 1.0])  # the body is left-right symmetric but for the ears
    for i in range(len(full)):
        for j in range(len(full)):
            if i != j:
                w.gt(full[i], full[j], "full to full, near-isometric")
                w.gt(
                    full[i],
                    full[j],
                    "left-right mirrored truth (symmetric flips), like FAUST's .sym.vts",
                    f"gt/{full[i].name}__{full[j].name}.sym.npz",
                    lambda p: p * mirror,
                )
    p0, p1, p2, p3 = full
    w.progress("creature partial pieces")
    cut = plane_cut(p1, _rng(seed, 300), 0.6, "Creature_pose1_partial_cut")
    w.mesh(cut, f"creature/{cut.name}.ply", "pose 1 cut by a random plane (about 60% kept)")
    torso_like = np.flatnonzero(p2.rest[:, 2] > 0.5)
    hol = holes(p2, _rng(seed, 301), torso_like, 3, 0.09 * np.sqrt(_area(p2)), "Creature_pose2_partial_holes")
    w.mesh(hol, f"creature/{hol.name}.ply", "pose 2 with three geodesic holes")
    rng = _rng(seed, 302)
    noisy = with_noise(plane_cut(p3, rng, 0.7, "tmp"), rng, 0.2 * p3.mean_edge(), "Creature_pose3_partial_cut_noisy")
    w.mesh(noisy, f"creature/{noisy.name}.ply", "pose 3 cut by a plane, Gaussian noise along normals (0.2 mean edge)")
    scans = []
    for k, (tag, sel) in enumerate((("a", lambda r: r[:, 0] > -0.2), ("b", lambda r: r[:, 0] < 0.25))):
        m = posed_mesh(body, poses[1], _rng(seed, 310 + k), size, f"Creature_pose1_scan_{tag}_full")
        s = extract(m, sel(m.rest), f"Creature_pose1_scan_{tag}")
        w.mesh(
            s,
            f"creature/{s.name}.ply",
            f"pose 1, its own meshing, {'front' if tag == 'a' else 'back'} piece; the two scans overlap in the middle",
        )
        scans.append(s)
    for piece, parent in ((cut, p1), (hol, p2), (noisy, p3)):
        w.gt(piece, p0, "partial to full (another pose)")
        w.gt(piece, parent, "partial to full (the pose it was cut from)")
    w.gt(scans[0], scans[1], "partial to partial, overlapping")
    w.gt(scans[1], scans[0], "partial to partial, overlapping")
    for s in scans:
        w.gt(s, p0, "partial to full (another pose)")
    w.gt(extra, p0, "unrelated piece: every vertex -1")

    w.progress("creature multi-part query")
    q = 0
    # a leg is small: the query comes from its own, finer meshing of pose 0
    fine = posed_mesh(body, poses[0], _rng(seed, 320), size, "Creature_pose0_fine", refine=0.6)
    leg = extract(fine, instance_mask(body, fine.rest, q, 0.135), "Creature_leg_query")
    w.mesh(
        leg,
        f"creature/{leg.name}.ply",
        f"the {body.instance_names[q]} leg of pose 0, its own finer meshing (the query for 'nrp parts')",
    )
    _parts_truth(w, body, leg, q, p1)
    legs = np.zeros(p2.n_vertices, dtype=bool)
    for k in range(len(body.instances)):
        legs |= instance_mask(body, p2.rest, k, 0.135, extend=0.03)  # a little more than the query
    scene = extract(p2, legs, "Creature_legs_scene", largest_only=False)
    w.mesh(
        scene,
        f"creature/{scene.name}.ply",
        "the four legs of pose 2 without the body: one mesh of four components, a multi-part scene",
    )
    _parts_truth(w, body, leg, q, scene)

    w.progress("puzzle pieces")
    regions = (
        lambda r: r[:, 0] > 0.1,
        lambda r: np.abs(r[:, 0]) < 0.35,
        lambda r: r[:, 0] < -0.1,
        lambda r: r[:, 1] > 0.0,
    )
    pieces = []
    for k, sel in enumerate(regions):
        pose = body.sample_pose(_rng(seed, 400 + k))
        m = posed_mesh(body, pose, _rng(seed, 410 + k), size, f"Puzzle_piece{k}_full")
        s = extract(m, sel(m.rest), f"Puzzle_piece{k}")
        w.mesh(
            s,
            f"puzzle/{s.name}.ply",
            ["front", "middle", "back", "left side"][k] + " of the creature, its own pose and meshing",
        )
        pieces.append(s)
    # the unrelated piece again under a puzzle name, so that the pieces sorted by name
    # (as Blender's selection is) are in the truth's order
    extra_piece = SampleMesh("Puzzle_piece4_extra", extra.vertices, extra.faces, extra.rest, extra.body)
    w.mesh(
        extra_piece,
        f"puzzle/{extra_piece.name}.ply",
        "the unrelated extra piece (same mesh as extra/Extra_blob.ply), 5th puzzle piece",
    )
    pieces.append(extra_piece)
    _puzzle_truth(w, pieces, p0)


def _area(m: SampleMesh) -> float:
    v, f = m.vertices, m.faces
    return float(0.5 * np.linalg.norm(np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]), axis=1).sum())


def _parts_truth(w: _Writer, body: Body, query: SampleMesh, q: int, target: SampleMesh) -> None:
    """``nrp parts`` truth: one map per repeated instance of the query's part on ``target``."""
    maps, names = [], []
    base = f"gt/parts/{query.name}__{target.name}"
    for k, name in enumerate(body.instance_names):
        t = w.gt(
            query,
            target,
            f"multi-part: query -> the {name} instance",
            f"{base}.{name}.npz",
            instance_transform(body, q, k),
        )
        maps.append(t)
        names.append(name)
    maps_arr = np.stack(maps)
    files.write_arrays(
        w.root / f"{base}.npz",
        maps=maps_arr,
        sizes=(maps_arr >= 0).sum(1).astype(np.int64),
        names=np.array(names),
        source=np.array(w.paths[query.name]),
        target=np.array(w.paths[target.name]),
    )
    w.truth.append(
        {
            "file": f"{base}.npz",
            "kind": "parts",
            "source": w.paths[query.name],
            "target": w.paths[target.name],
            "what": f"multi-part: K={len(names)} instances ({', '.join(names)}); maps (K, n_query) int64, -1 none",
            "instances": names,
        }
    )


def _puzzle_truth(w: _Writer, pieces: list[SampleMesh], reference: SampleMesh) -> None:
    """``nrp puzzle`` truth, pieces in the listed order: pairs that overlap, global labels."""
    order = [w.paths[p.name] for p in pieces]
    files.write_json(
        w.root / "gt/puzzle/pieces.json",
        {"pieces": order, "labels": f"vertex of {w.paths[reference.name]} (rest-space nearest), -1 none"},
    )
    pairs, labels = [], []
    for i, a in enumerate(pieces):
        lab = ground_truth(a, reference)
        files.write_npy(w.root / f"gt/puzzle/labels/{i}.npy", lab)
        labels.append(f"gt/puzzle/labels/{i}.npy")
        for j, b in enumerate(pieces):
            if i == j:
                continue
            t = ground_truth(a, b)
            if (t >= 0).sum() >= 0.02 * a.n_vertices:
                rel = f"gt/puzzle/pairs/{i}__{j}.npz"
                files.write_map(
                    w.root / rel,
                    t,
                    order[i],
                    order[j],
                    {"method": "ground_truth", "generator": "sample_scenes", "what": "puzzle pair"},
                )
                pairs.append([i, j])
                w.truth.append(
                    {
                        "file": rel,
                        "kind": "map",
                        "source": order[i],
                        "target": order[j],
                        "what": "puzzle pair (overlapping pieces)",
                        "matched": int((t >= 0).sum()),
                        "n_source": a.n_vertices,
                    }
                )
    w.truth.append(
        {
            "file": "gt/puzzle/pieces.json",
            "kind": "puzzle",
            "pieces": order,
            "pairs": pairs,
            "labels": labels,
            "what": "puzzle truth in the 'nrp puzzle -o DIR' layout: pairs/<i>__<j>.npz, labels/<i>.npy",
        }
    )


def _hand(w: _Writer, seed: int, size: str) -> None:
    body = Hand()
    full = []
    for i in range(3):
        w.progress(f"hand pose {i}")
        m = posed_mesh(body, body.sample_pose(_rng(seed, 500 + i)), _rng(seed, 510 + i), size, f"Hand_pose{i}")
        w.mesh(m, f"hand/{m.name}.ply", f"hand, pose {i}, full, its own meshing")
        full.append(m)
    for i in range(3):
        for j in range(3):
            if i != j:
                w.gt(full[i], full[j], "full to full, near-isometric")
    cut = plane_cut(full[2], _rng(seed, 520), 0.6, "Hand_pose2_partial_cut")
    w.mesh(cut, f"hand/{cut.name}.ply", "hand pose 2 cut by a random plane")
    w.gt(cut, full[0], "partial to full (another pose)")
    w.gt(cut, full[2], "partial to full (the pose it was cut from)")
    q = 0
    fine = posed_mesh(body, body.sample_pose(_rng(seed, 500)), _rng(seed, 530), size, "Hand_pose0_fine", refine=0.6)
    finger = extract(fine, instance_mask(body, fine.rest, q, 0.07), "Hand_finger_query")
    w.mesh(
        finger,
        f"hand/{finger.name}.ply",
        f"the {body.instance_names[q]} finger of hand pose 0, its own finer meshing (the query for 'nrp parts')",
    )
    _parts_truth(w, body, finger, q, full[1])


def _remove_previous(root: Path) -> None:
    """Delete the files a previous run listed in ``root/scenes.json`` (and nothing else)."""
    import json

    index_path = root / "scenes.json"
    if not index_path.is_file():
        return
    try:
        index = json.loads(index_path.read_text())
        listed = list(index.get("meshes", {}))
        for t in index.get("ground_truth", []):
            listed.append(t["file"])
            listed += t.get("labels", [])
    except (ValueError, KeyError, TypeError, AttributeError):
        return
    for rel in listed:
        p = (root / rel).resolve()
        if root.resolve() in p.parents and p.is_file():
            p.unlink()


def generate(
    out_dir: str | os.PathLike, seed: int = 0, size: str = "small", progress: Callable[[str], None] | None = None
) -> dict:
    """Write the sample set into ``out_dir``; returns the ``scenes.json`` content."""
    if size not in SIZES:
        raise ValueError(f"size must be one of {sorted(SIZES)}")
    root = Path(out_dir)
    _remove_previous(root)
    w = _Writer(root, progress or (lambda msg: None))
    extra = extra_blob(size, _rng(seed, 600))
    w.mesh(
        extra,
        f"extra/{extra.name}.ply",
        "an unrelated piece (torus with lumps): belongs to no body, every map from it is -1",
    )
    _creature(w, seed, size, extra)
    _hand(w, seed, size)
    index = {
        "format_version": FORMAT_VERSION,
        "generator": "sample_scenes.generate (nrp make-samples)",
        "seed": int(seed),
        "size": size,
        "units": "model units; the creature is about 2 long, the hand about 0.9",
        "ground_truth_rule": (
            "each mesh vertex carries its point on the body's implicit rest surface; a map A->B sends a vertex "
            "of A to the vertex of B nearest in rest space, -1 where that rest point is not covered by B; "
            "multi-part maps first move the rest point rigidly onto the other instance"
        ),
        "meshes": {rel: {**info, "sha256": files.sha256(root / rel)} for rel, info in sorted(w.meshes.items())},
        "ground_truth": [{**t, "sha256": files.sha256(root / t["file"])} for t in w.truth],
        "scenes": {
            "creature_full": [w.paths[f"Creature_pose{i}"] for i in range(4)],
            "creature_partial": [
                w.paths[n]
                for n in (
                    "Creature_pose0",
                    "Creature_pose1_partial_cut",
                    "Creature_pose2_partial_holes",
                    "Creature_pose3_partial_cut_noisy",
                    "Creature_pose1_scan_a",
                    "Creature_pose1_scan_b",
                    "Extra_blob",
                )
            ],
            "creature_parts": [
                w.paths["Creature_leg_query"],
                w.paths["Creature_pose1"],
                w.paths["Creature_legs_scene"],
            ],
            "hand": [
                w.paths[n]
                for n in ("Hand_pose0", "Hand_pose1", "Hand_pose2", "Hand_pose2_partial_cut", "Hand_finger_query")
            ],
            "puzzle": [w.paths[f"Puzzle_piece{k}"] for k in range(4)] + [w.paths["Puzzle_piece4_extra"]],
        },
    }
    files.write_json(root / "scenes.json", index)
    return index
