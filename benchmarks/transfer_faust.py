"""Acceptance of issue 8 on FAUST_r: colour, edit and texture transfer against ground truth.

For each test pair (A, B) of ``faust_r_5k/test_pairs.txt`` the field lives on A (the
SOURCE) and is carried to B (the TARGET):

- nrp: the map B -> A from ``match_shapes(B, A, mode="full")`` (the direction a
  pull-back needs), then ``nrp_core.transfer`` at surface-point precision;
- Blender today: the Data Transfer modifier (``POLYINTERP_NEAREST``: nearest face,
  interpolated), run through bpy, after the best rigid alignment of A onto B. Two
  alignments: ``oracle`` (least-squares rotation + translation on the ground-truth
  correspondences: the best any rigid alignment can do, the baseline's upper bound)
  and ``icp`` (principal axes + rigid ICP, what a user can actually get);
- ground truth: the source field pulled through the BCICP ground-truth map B -> A.

Colour: RGB from geodesic distances to three far-apart landmarks on A; error = mean
over B's vertices of the RGB distance to the ground-truth colours.
Edit: a Gaussian bump of height h = 0.02 sqrt(area) and width sigma = 0.05 sqrt(area)
along A's normals around a random vertex; after transfer (offsets re-oriented in B's
frames) the peak must lie within 0.03 sqrt(area) of the true location, its height
within 10% of h, and the rest of B (geodesically beyond 5 sigma = 0.25 sqrt(area) of the
true centre; 4 and 6 sigma are recorded too) must move by less than 1% of h.
Texture: both meshes get their own UV layout (Blender's Smart UV Project); an image
painted on A's UVs is baked into B's layout through nrp's transferred UVs, through
Data Transfer's UV transfer, and through the ground truth; PSNR against ground truth.

    .venv/bin/python benchmarks/transfer_faust.py [--pairs 50] [--no-texture]

Writes ``benchmarks/results/transfer_faust.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.bench_pairwise import data_dir  # noqa: E402
from nrp_core.datasets import bcicp_ground_truth, dataset_pairs  # noqa: E402
from nrp_core.geodesics.heat import heat_geodesics  # noqa: E402
from nrp_core.match import match_shapes  # noqa: E402
from nrp_core.mesh import load_shape, make_shape  # noqa: E402
from nrp_core.transfer import surface_points_for, transfer_field  # noqa: E402

DATA = data_dir()  # $NRP_DATA_DIR or shared/data beside the checkout; exits with a message when absent
#: "the rest of the target" starts this many bump widths (sigma) from the true centre
REST_SIGMAS = 5


# ----------------------------------------------------------------- alignment
def _procrustes(X, Y):
    mx, my = X.mean(0), Y.mean(0)
    U, _, Vt = np.linalg.svd((X - mx).T @ (Y - my))
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(Vt.T @ U.T))])
    R = Vt.T @ D @ U.T
    return R, my - mx @ R.T


def oracle_alignment(A, B, gt_ab):
    ok = gt_ab >= 0
    return _procrustes(A.vertices[ok], B.vertices[gt_ab[ok]])


def icp_alignment(A, B, n_iter=40, n_points=3000, seed=0):
    """Principal axes (4 proper sign choices) + rigid ICP of A onto B, in model units."""
    X, Y = A.vertices, B.vertices
    tree = cKDTree(Y)
    sub = np.random.default_rng(seed).choice(len(X), size=min(n_points, len(X)), replace=False)
    mx, my = X.mean(0), Y.mean(0)
    _, ex = np.linalg.eigh((X - mx).T @ (X - mx))
    _, ey = np.linalg.eigh((Y - my).T @ (Y - my))
    best = (np.inf, None)
    for sx in ([1, 1, 1], [-1, -1, 1], [-1, 1, -1], [1, -1, -1]):
        R = ey @ np.diag(sx) @ ex.T
        if np.linalg.det(R) < 0:
            R = ey @ np.diag(sx) @ np.diag([1, 1, -1]) @ ex.T
        t = my - mx @ R.T
        for _ in range(n_iter):
            _, j = tree.query(X[sub] @ R.T + t)
            R, t = _procrustes(X[sub], Y[j])
        d, _ = tree.query(X[sub] @ R.T + t)
        if float(np.mean(d**2)) < best[0]:
            best = (float(np.mean(d**2)), (R, t))
    return best[1]


# ------------------------------------------------------------ bpy baseline
def _bpy():
    import bpy

    return bpy


def _add_object(bpy, name, V, F):
    me = bpy.data.meshes.new(name)
    me.vertices.add(len(V))
    me.loops.add(F.size)
    me.polygons.add(len(F))
    me.vertices.foreach_set("co", np.ascontiguousarray(V, np.float32).ravel())
    me.loops.foreach_set("vertex_index", np.ascontiguousarray(F, np.int32).ravel())
    me.polygons.foreach_set("loop_start", np.arange(0, F.size, 3, dtype=np.int32))
    me.update(calc_edges=True)
    ob = bpy.data.objects.new(name, me)
    bpy.context.scene.collection.objects.link(ob)
    return ob


def _clear(bpy):
    for ob in list(bpy.data.objects):
        bpy.data.objects.remove(ob)
    for me in list(bpy.data.meshes):
        bpy.data.meshes.remove(me)


def data_transfer_colours(A_aligned, FA, B, FB, colours):
    """Blender's Data Transfer modifier (vertex colours, POLYINTERP_NEAREST): ``(n_B, 3)``."""
    bpy = _bpy()
    _clear(bpy)
    src = _add_object(bpy, "src", A_aligned, FA)
    tgt = _add_object(bpy, "tgt", B, FB)
    ca = src.data.color_attributes.new("col", "FLOAT_COLOR", "POINT")
    rgba = np.concatenate([colours, np.ones((len(colours), 1))], 1)
    ca.data.foreach_set("color", np.ascontiguousarray(rgba, np.float32).ravel())
    tgt.data.color_attributes.new("col", "FLOAT_COLOR", "POINT")
    m = tgt.modifiers.new("DT", "DATA_TRANSFER")
    m.object = src
    m.use_object_transform = True
    m.use_vert_data = True
    m.data_types_verts = {"COLOR_VERTEX"}
    m.vert_mapping = "POLYINTERP_NEAREST"
    dg = bpy.context.evaluated_depsgraph_get()
    ev = tgt.evaluated_get(dg)
    me = ev.to_mesh()
    buf = np.empty(len(me.vertices) * 4, np.float32)
    me.color_attributes["col"].data.foreach_get("color", buf)
    ev.to_mesh_clear()
    return buf.reshape(-1, 4)[:, :3].astype(np.float64)


def smart_uv(V, F, name):
    """Blender's Smart UV Project of a triangle mesh: per-corner UVs ``(3m, 2)`` (corner order = F.ravel())."""
    bpy = _bpy()
    _clear(bpy)
    ob = _add_object(bpy, name, V, F)
    ob.data.uv_layers.new(name="UVMap")
    bpy.context.view_layer.objects.active = ob
    ob.select_set(True)
    with bpy.context.temp_override(active_object=ob, object=ob, selected_objects=[ob], edit_object=ob):
        bpy.ops.object.mode_set(mode="EDIT")
        bpy.ops.mesh.select_all(action="SELECT")
        bpy.ops.uv.smart_project(island_margin=0.01)
        bpy.ops.object.mode_set(mode="OBJECT")
    buf = np.empty(len(ob.data.loops) * 2, np.float32)
    ob.data.uv_layers["UVMap"].data.foreach_get("uv", buf)
    return buf.reshape(-1, 2).astype(np.float64)


def data_transfer_uvs(A_aligned, FA, uvA, B, FB):
    """Data Transfer of UVs (loops, POLYINTERP_NEAREST): target per-corner UVs ``(3m_B, 2)``."""
    bpy = _bpy()
    _clear(bpy)
    src = _add_object(bpy, "src", A_aligned, FA)
    tgt = _add_object(bpy, "tgt", B, FB)
    src.data.uv_layers.new(name="UVMap").data.foreach_set("uv", np.ascontiguousarray(uvA, np.float32).ravel())
    tgt.data.uv_layers.new(name="UVMap")
    m = tgt.modifiers.new("DT", "DATA_TRANSFER")
    m.object = src
    m.use_object_transform = True
    m.use_loop_data = True
    m.data_types_loops = {"UV"}
    m.loop_mapping = "POLYINTERP_NEAREST"
    dg = bpy.context.evaluated_depsgraph_get()
    ev = tgt.evaluated_get(dg)
    me = ev.to_mesh()
    buf = np.empty(len(me.loops) * 2, np.float32)
    me.uv_layers["UVMap"].data.foreach_get("uv", buf)
    ev.to_mesh_clear()
    return buf.reshape(-1, 2).astype(np.float64)


# ------------------------------------------------------------------- fields
def landmark_colours(A, seed):
    """``(n, 3)`` in [0, 1]: normalised geodesic distance to three far-apart landmarks."""
    g = heat_geodesics(A)
    rng = np.random.default_rng(seed)
    lm = [int(rng.integers(A.n_vertices))]
    d = [g.distances([lm[0]])]
    for _ in range(2):  # farthest-point landmarks
        lm.append(int(np.argmax(np.min(np.stack(d), 0))))
        d.append(g.distances([lm[-1]]))
    D = np.stack(d, 1)
    return np.clip(D / D.max(0, keepdims=True), 0, 1), lm


def robust_peak(mag, V):
    """Vertex nearest the magnitude-weighted centroid of the region above half the maximum."""
    region = np.flatnonzero(mag >= 0.5 * mag.max())
    w = mag[region]
    cen = (w[:, None] * V[region]).sum(0) / w.sum()
    return int(region[np.argmin(np.linalg.norm(V[region] - cen, axis=1))])


def texture_image(size=512):
    """A smooth-plus-detail RGB image ``(size, size, 3)`` in [0, 1]."""
    y, x = np.mgrid[0:size, 0:size] / size
    r = 0.5 + 0.5 * np.sin(2 * np.pi * 3 * x)
    g = 0.5 + 0.5 * np.cos(2 * np.pi * 2 * y)
    b = ((np.floor(x * 16) + np.floor(y * 16)) % 2) * 0.5 + 0.25 * (x + y)
    return np.stack([r, g, b], -1)


def psnr(a, b, mask):
    mse = float(np.mean((a[mask] - b[mask]) ** 2))
    return float("inf") if mse == 0 else float(10 * np.log10(1.0 / mse))


# ---------------------------------------------------------------------- run
def _internal_gt(gt_orig, S, T):
    """An original-order ground-truth map S -> T on the repaired (internal) orders, -1 none."""
    g = gt_orig[S.internal_to_original]
    return np.where(g >= 0, T.original_to_internal[np.maximum(g, 0)], -1)


def run_pair(pair, seed, texture, map_cache=None):
    A0, B0 = load_shape(pair.source), load_shape(pair.target)
    # Work on the repaired meshes (FAUST_r has a few dropped vertices), so Blender, nrp
    # and the ground truth all see the same vertex order.
    A, B = make_shape(A0.vertices, A0.faces, name=A0.name), make_shape(B0.vertices, B0.faces, name=B0.name)
    gt_ba = _internal_gt(bcicp_ground_truth(pair.gt_b_path, pair.gt_path, B0.n_original), B0, A0)  # B -> A
    gt_ab = _internal_gt(pair.ground_truth(A0.n_original), A0, B0)
    okB = gt_ba >= 0
    t0 = time.perf_counter()
    cached = Path(map_cache) / f"{pair.name}.npz" if map_cache else None
    if cached is not None and cached.is_file():
        from nrp_core.maps import Map

        m_ba = Map.load(cached)
    else:
        m_ba = match_shapes(B, A, mode="full")
        if cached is not None:
            cached.parent.mkdir(parents=True, exist_ok=True)
            m_ba.save(cached)
    t_match = time.perf_counter() - t0
    out = {"pair": pair.name, "match_s": t_match}

    # colour
    col, lm = landmark_colours(A, seed)
    gt_col = col[gt_ba[okB]]
    t0 = time.perf_counter()
    pts = surface_points_for(m_ba, A, B)
    nrp_col = transfer_field(m_ba, A, B, col, points=pts)
    out["transfer_s"] = time.perf_counter() - t0
    nrp_vcol = transfer_field(m_ba, A, B, col, precision="vertex")
    aligns = {"oracle": oracle_alignment(A, B, gt_ab), "icp": icp_alignment(A, B)}
    err = lambda c: float(np.mean(np.linalg.norm(np.nan_to_num(c[okB], nan=0.0) - gt_col, axis=1)))  # noqa: E731
    out["colour"] = {"nrp_surface": err(nrp_col), "nrp_vertex": err(nrp_vcol), "landmarks": lm}
    FA, FB = A.faces, B.faces  # FAUST_r meshes are clean: internal == original orders
    aligned = {}
    for name, (R, t) in aligns.items():
        aligned[name] = A.vertices @ R.T + t
        out["colour"][f"data_transfer_{name}"] = err(data_transfer_colours(aligned[name], FA, B.vertices, FB, col))

    # edit: Gaussian bump along A's normals
    rng = np.random.default_rng(seed + 1)
    cands = np.flatnonzero(gt_ab >= 0)
    c = int(cands[rng.integers(len(cands))])
    s = A.sqrt_area
    h, sigma = 0.02 * s, 0.05 * s
    dA = heat_geodesics(A).distances([c])
    bump = h * np.exp(-(dA**2) / (2 * sigma**2))
    offsets = bump[:, None] * A.vertex_normals
    moved = transfer_field(m_ba, A, B, offsets, offsets=True, points=pts)
    mag = np.linalg.norm(np.nan_to_num(moved, nan=0.0), axis=1)
    true_b = int(gt_ab[c])
    peak = int(np.argmax(mag))
    # Robust peak (the bump's top is flat, so its argmax vertex jitters with map noise): the
    # vertex nearest the magnitude-weighted centroid of the half-height region, found the
    # same way on the ground-truth transfer of the bump.
    gt_mag = np.where(gt_ba >= 0, bump[np.maximum(gt_ba, 0)], 0.0)
    peak_r, true_r = robust_peak(mag, B.vertices), robust_peak(gt_mag, B.vertices)
    peak_err_robust = float(np.linalg.norm(B.vertices[peak_r] - B.vertices[true_r]) / B.sqrt_area)
    dB = heat_geodesics(B).distances([true_b])
    # "the rest of the target": geodesically beyond r sigma of the true centre on B. The
    # bump is below 3e-4 h at 4 sigma and 4e-6 h at 5 sigma; the margin beyond its visible
    # support (about 3 sigma) absorbs the map's own error and the shapes' non-isometry.
    rests = {}
    for r in (4, 5, 6):
        far_r = dB > r * sigma * B.sqrt_area / s
        rests[f"rest_max_rel_h_{r}sigma"] = float(mag[far_r].max() / h) if far_r.any() else 0.0
    far = dB > REST_SIGMAS * sigma * B.sqrt_area / s
    peak_err = float(np.linalg.norm(B.vertices[peak] - B.vertices[true_b]) / B.sqrt_area)
    height_err = float(abs(mag[peak] - h) / h)
    rest = float(mag[far].max() / h) if far.any() else 0.0
    out["edit"] = {
        "centre": c,
        "h": h,
        "sigma": sigma,
        "peak_error_rel_sqrt_area": peak_err,
        "peak_error_robust_rel_sqrt_area": peak_err_robust,
        "height_error_rel": height_err,
        "rest_max_rel_h": rest,
        "rest_sigmas": REST_SIGMAS,
        **rests,
        "passed": bool(peak_err <= 0.03 and height_err <= 0.10 and rest < 0.01),
        "passed_robust_peak": bool(peak_err_robust <= 0.03 and height_err <= 0.10 and rest < 0.01),
    }

    if texture:
        from nrp_core.transfer.texture import bake_texture
        from nrp_core.transfer.uv import transfer_uvs

        uvA = smart_uv(A.vertices, FA, "A")
        uvB = smart_uv(B.vertices, FB, "B")
        img = texture_image()
        size = (512, 512)
        tri_uvB = uvB[B.face_corners]
        gt_pts = surface_points_for(gt_ba, A, B, precision="vertex")
        res = {}
        uv_sets = {
            "ground_truth": transfer_uvs(gt_ba, A, B, uvA, points=gt_pts),
            "nrp": transfer_uvs(m_ba, A, B, uvA, points=pts),
        }
        for name in aligns:
            uv_sets[f"data_transfer_{name}"] = data_transfer_uvs(aligned[name], FA, uvA, B.vertices, FB)
        baked = {k: bake_texture(tri_uvB, v[B.face_corners], img, size) for k, v in uv_sets.items()}
        ref, cov = baked.pop("ground_truth")
        for k, (im, cv) in baked.items():
            res[f"psnr_{k}"] = psnr(im, ref, cov & cv)
        out["texture"] = res
    return out


def _versions():
    import importlib.metadata as md

    v = {}
    for p in ("numpy", "scipy", "libigl", "bpy"):
        try:
            v[p] = md.version(p)
        except md.PackageNotFoundError:
            v[p] = None
    return v


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--pairs", type=int, default=50)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--no-texture", action="store_true")
    ap.add_argument(
        "-o",
        "--output",
        default="benchmarks/results/transfer_faust.json",
        help="the JSON to write (relative paths: from the repository root)",
    )
    ap.add_argument(
        "--map-cache", metavar="DIR", help="keep nrp's maps here and reuse them (match_s is then the load time)"
    )
    ap.add_argument("--resummarise", action="store_true", help="recompute the summary of the existing output file")
    args = ap.parse_args(argv)
    if args.resummarise:
        doc = json.loads((ROOT / args.output).read_text())
        write(doc["pairs"], argparse.Namespace(**{**doc["settings"], "output": args.output}), machine=doc["machine"])
        return 0
    pairs = dataset_pairs(DATA, "faust")[: args.pairs]
    rows = []
    for i, p in enumerate(pairs):
        t0 = time.perf_counter()
        r = run_pair(p, args.seed + i, not args.no_texture, args.map_cache)
        rows.append(r)
        c = r["colour"]
        print(
            f"[{i + 1}/{len(pairs)}] {p.name}: colour nrp {c['nrp_surface']:.4f} DT(oracle) {c['data_transfer_oracle']:.4f} "
            f"DT(icp) {c['data_transfer_icp']:.4f}; edit peak {r['edit']['peak_error_rel_sqrt_area']:.3f} "
            f"height {r['edit']['height_error_rel']:.3f} rest {r['edit']['rest_max_rel_h']:.4f}"
            + (f"; psnr {r['texture']}" if "texture" in r else "")
            + f" ({time.perf_counter() - t0:.0f} s)",
            flush=True,
        )
        write(rows, args)
    return 0


def write(rows, args, machine=None):
    for r in rows:  # per pair, the better of the two rigid alignments: the baseline at its best
        r["colour"]["data_transfer_best"] = min(r["colour"]["data_transfer_oracle"], r["colour"]["data_transfer_icp"])
        if "texture" in r:
            r["texture"]["psnr_data_transfer_best"] = max(
                r["texture"]["psnr_data_transfer_oracle"], r["texture"]["psnr_data_transfer_icp"]
            )
    col = {
        k: float(np.mean([r["colour"][k] for r in rows]))
        for k in ("nrp_surface", "nrp_vertex", "data_transfer_oracle", "data_transfer_icp", "data_transfer_best")
    }
    edit_pass = float(np.mean([r["edit"]["passed"] for r in rows]))
    summary = {
        "pairs": len(rows),
        "colour_mean_error": col,
        "colour_median_error": {k: float(np.median([r["colour"][k] for r in rows])) for k in col},
        "colour_pairs_nrp_worse_than_dt_best": int(
            sum(r["colour"]["nrp_surface"] > r["colour"]["data_transfer_best"] for r in rows)
        ),
        "colour_ratio_dt_oracle_over_nrp": col["data_transfer_oracle"] / col["nrp_surface"],
        "colour_ratio_dt_icp_over_nrp": col["data_transfer_icp"] / col["nrp_surface"],
        "colour_ratio_dt_best_over_nrp": col["data_transfer_best"] / col["nrp_surface"],
        "colour_accept_5x": bool(col["data_transfer_best"] / col["nrp_surface"] >= 5),
        "edit_pass_fraction_peak": float(np.mean([r["edit"]["peak_error_rel_sqrt_area"] <= 0.03 for r in rows])),
        "edit_pass_fraction_peak_robust": float(
            np.mean([r["edit"].get("peak_error_robust_rel_sqrt_area", np.inf) <= 0.03 for r in rows])
        ),
        "edit_pass_fraction_robust_peak": float(np.mean([r["edit"].get("passed_robust_peak", False) for r in rows])),
        "edit_median_peak_error_robust_rel_sqrt_area": float(
            np.median([r["edit"].get("peak_error_robust_rel_sqrt_area", np.inf) for r in rows])
        ),
        "edit_pass_fraction_height": float(np.mean([r["edit"]["height_error_rel"] <= 0.10 for r in rows])),
        "edit_pass_fraction_rest": float(np.mean([r["edit"]["rest_max_rel_h"] < 0.01 for r in rows])),
        **{
            f"edit_pass_fraction_rest_{k}sigma": float(
                np.mean([r["edit"].get(f"rest_max_rel_h_{k}sigma", np.inf) < 0.01 for r in rows])
            )
            for k in (4, 5, 6)
        },
        "edit_pass_fraction": edit_pass,
        "edit_accept_90pct": bool(edit_pass >= 0.9),
        "edit_median_peak_error_rel_sqrt_area": float(np.median([r["edit"]["peak_error_rel_sqrt_area"] for r in rows])),
        "edit_median_height_error_rel": float(np.median([r["edit"]["height_error_rel"] for r in rows])),
        "edit_median_rest_rel_h": float(np.median([r["edit"]["rest_max_rel_h"] for r in rows])),
        "median_match_s": float(np.median([r["match_s"] for r in rows])),
        "median_transfer_s": float(np.median([r["transfer_s"] for r in rows])),
    }
    if rows and "texture" in rows[0]:
        for k in rows[0]["texture"]:
            summary[f"texture_median_{k}"] = float(np.median([r["texture"][k] for r in rows]))
    machine = machine or {"platform": platform.platform(), "cpu_count": os.cpu_count(), "load_avg": os.getloadavg()}
    doc = {
        "benchmark": "transfer_faust",
        "machine": machine,
        "versions": _versions(),
        "settings": vars(args),
        "summary": summary,
        "pairs": rows,
    }
    out = ROOT / args.output  # an absolute path stays itself
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_suffix(".tmp")
    tmp.write_text(json.dumps(doc, indent=2, default=float))
    tmp.replace(out)


if __name__ == "__main__":
    sys.exit(main())
