"""``find_parts``: the whole pipeline (see :mod:`nrp_core.parts` for the contract)."""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from nrp_core.cache import using_cache
from nrp_core.errors import NRPInputError
from nrp_core.geodesics import farthest_point_sampling, mean_edge_length
from nrp_core.limits import require_min_vertices
from nrp_core.memory import without_hugepage_advice
from nrp_core.mesh.shape import Shape
from nrp_core.parts.auto import auto_psi, scene_psi
from nrp_core.parts.chirality import chirality, mirrored_shape, region_support
from nrp_core.parts.clusters import extract_clusters, ring_ball, vertex_adjacency
from nrp_core.parts.completion import complete_part, whole_or_partial
from nrp_core.parts.consistency import consistency_matrix
from nrp_core.parts.context import ContextSignatures, query_anchor_order
from nrp_core.parts.discs import DiscStore, query_distances
from nrp_core.parts.labels import target_labels
from nrp_core.parts.orientation import orientation_fraction, sparse_orientation
from nrp_core.parts.params import PartsParams
from nrp_core.parts.propagate import DensePart, link_pattern, null_distance, propagate, trim_by_descriptor
from nrp_core.parts.pruning import query_disc_csr
from nrp_core.parts.rank import rank_parts
from nrp_core.parts.raw import candidates_per_vertex, descriptor_sq_dist, raw_correspondences, shot_features
from nrp_core.parts.resolution import lift_result, plan_proxies
from nrp_core.parts.result import PartsResult
from nrp_core.parts.scene import build_scene, scene_meshes
from nrp_core.parts.verify import anchor_consistent
from nrp_core.progress import reports_progress


def _check_k(k) -> int | None:
    if k is None:
        return None
    try:
        ki = int(k)
    except (TypeError, ValueError):
        raise NRPInputError(
            f"k must be a positive integer or None (automatic), got {k!r}. Fix: pass e.g. k=4."
        ) from None
    if ki < 1 or ki != k:
        raise NRPInputError(f"k must be a positive integer or None (automatic), got {k!r}. Fix: pass e.g. k=4.")
    return ki


@without_hugepage_advice
@reports_progress
def find_parts(
    query: Shape,
    target,
    k: int | None = None,
    params: PartsParams | Mapping[str, Any] | None = None,
    *,
    progress: Callable[[float, str], None] | None = None,
    cache: Any = None,
    **options: Any,
) -> PartsResult:
    """Find the ``k`` parts of ``target`` that match ``query`` (``k=None``: chosen automatically).

    ``query``: Shape of the part; ``target``: a Shape or a list of Shapes (a scene);
    ``params``: None (defaults), a :class:`~nrp_core.parts.params.PartsParams` or a mapping of
    its field names; ``options``: the same names as keywords, over ``params`` (an unknown name
    is an :class:`~nrp_core.errors.NRPInputError` naming it and the valid ones);
    ``progress(fraction, message)`` is called between stages and may raise
    :class:`~nrp_core.errors.NRPCancelled`; ``cache``: the per-shape disk cache for any
    cached step of the call (:func:`nrp_core.cache.using_cache`; the stages of this method
    read none today). See :class:`PartsResult` for the output.
    """
    if not isinstance(query, Shape):
        raise NRPInputError("the query must be a Shape. Fix: load it with nrp_core.mesh.load_shape.")
    query.require_faces("finding parts")
    require_min_vertices(
        query, "finding parts", "pass a query part of at least that many vertices (subdivide it in Blender)"
    )
    k = _check_k(k)
    p = PartsParams.resolve(params, options)
    meshes = scene_meshes(target)
    with using_cache(cache):
        plan = plan_proxies(
            query,
            meshes,
            query_vertices=p.proxy_query_vertices,
            scene_vertices=p.proxy_scene_vertices,
            mode=p.resolution,
        )
        res = _find_parts(plan.query, plan.targets, k, p, progress)
        return lift_result(res, plan, query, meshes)


def _find_parts(query: Shape, target, k: int | None, p: PartsParams, progress) -> PartsResult:
    """:func:`find_parts` after its checks: ``k`` checked, ``p`` validated."""
    report = progress if progress is not None else (lambda f, m: None)
    timings: dict[str, float] = {}
    t0 = time.perf_counter()

    scene = build_scene(target)
    tgt = scene.shape
    n_q, n_t = query.n_vertices, tgt.n_vertices
    diam = query.bbox_diagonal
    if not diam > 0:
        raise NRPInputError("the query part has zero extent. Fix: select a part with some area.")
    delta = p.delta * diam
    report(0.0, "SHOT descriptors")
    shot_r = max(p.shot_radius * diam, p.shot_min_edges * mean_edge_length(query))
    desc_q = shot_features(query, shot_r)
    desc_t = shot_features(tgt, shot_r)
    desc_qm = shot_features(mirrored_shape(query), shot_r)
    n_s = min(n_q, p.query_samples)
    fps = farthest_point_sampling(query, n_s)
    samples = np.sort(fps)
    border_d = _border_distance(query)
    if p.interior_samples:
        inner = border_d > shot_r
        if inner[samples].sum() >= max(20, samples.size // 4):
            samples = samples[inner[samples]]
    m = candidates_per_vertex(n_q, n_t, p.r, p.min_candidates)
    row, col, _ = raw_correspondences(desc_q[samples], desc_t, m, scene.offsets if p.per_mesh_candidates else None)
    cq, ct = samples[row], col
    report(0.1, "local geodesic discs")
    dq = query_distances(query, delta)
    qd = query_disc_csr(dq)
    store = DiscStore(tgt, delta)
    store.ensure(np.unique(ct))
    timings["preprocessing"] = time.perf_counter() - t0

    t1 = time.perf_counter()
    report(0.3, "isometric consistency matrix")
    k_mat = consistency_matrix(cq, ct, dq, store, tgt.vertices, delta, p.c0)
    timings["consistency_matrix"] = time.perf_counter() - t1

    t2 = time.perf_counter()
    report(0.4, "clusters")
    want = k if k is not None else p.max_parts_auto
    clusters, cinfo = extract_clusters(
        cq,
        ct,
        k_mat,
        qd,
        tgt,
        query.area,
        tau_factor=p.tau_factor,
        min_cluster=p.min_cluster,
        tol=p.dp_tolerance,
        max_clusters=want + 4,
        merge=p.merge_sources,
        check=lambda: report(0.5, "clusters"),
    )
    sizes_sparse = np.array([c.size for c in clusters], dtype=np.int64)
    # the same sparse stage for the query's mirror image: its clusters are the evidence
    # that a region is the other side's limb (see nrp_core.parts.chirality)
    row_m, col_m, _ = raw_correspondences(desc_qm[samples], desc_t, m, scene.offsets if p.per_mesh_candidates else None)
    cq_m, ct_m = samples[row_m], col_m
    store.ensure(np.unique(ct_m))
    k_mir = consistency_matrix(cq_m, ct_m, dq, store, tgt.vertices, delta, p.c0)
    clusters_m, _ = extract_clusters(
        cq_m,
        ct_m,
        k_mir,
        qd,
        tgt,
        query.area,
        tau_factor=p.tau_factor,
        min_cluster=p.min_cluster,
        tol=p.dp_tolerance,
        max_clusters=want + 4,
        merge=p.merge_sources,
        check=lambda: report(0.5, "clusters"),
    )
    null_d2 = null_distance(desc_q)
    support_q = [ct[c] for c in clusters]
    support_m = [ct_m[c] for c in clusters_m]
    interleave = p.scene_interleave and len(scene.meshes) > 1
    if k is not None:
        psi = k
    elif interleave:
        psi = 2 * len(scene.meshes)  # grow enough for both sides on every mesh; chosen after ranking
    else:
        psi = auto_psi(sizes_sparse, p.max_parts_auto, floor=p.min_cluster - 1)
    timings["clusters"] = time.perf_counter() - t2

    t3 = time.perf_counter()
    pmask, pqd = link_pattern(dq, p.link_samples, fps)
    found: list[dict] = []
    covered: list[dict] = []  # per reported region: its quality, whole area and grown image
    covered_mask = np.zeros(n_t, dtype=bool)
    skipped = 0
    n_try = min(len(clusters), psi + max(p.extra_clusters, psi // 2))

    def grow(seed_q, seed_t, dsc, frac):
        # the descriptor bound only where the seed itself agrees better than chance
        # (where SHOT is uninformative, e.g. small smooth parts, geometry alone decides)
        bound = p.trim * null_d2 if p.trim > 0 else None
        if bound is not None and float(np.median(descriptor_sq_dist(dsc[seed_q], desc_t[seed_t]))) > bound:
            bound = None
        part = propagate(
            seed_q,
            seed_t,
            dq,
            pqd,
            store,
            tgt.vertices,
            dsc,
            desc_t,
            delta=delta,
            c0=p.c0,
            h=p.h,
            n_anchors=p.n_anchors,
            tol=p.dp_tolerance,
            max_rounds=p.max_rounds,
            pair_mask=pmask,
            max_d2=bound if p.gate_proposals else None,
            check=lambda: report(frac, "dense correspondences"),
        )
        if bound is not None:
            part = trim_by_descriptor(part, dsc, desc_t, bound)
        if p.verify_anchors:
            ok = anchor_consistent(part.f, seed_q, query, tgt, delta, 1.0 - p.c0)
            part = DensePart(
                np.where(ok, part.f, -1), np.where(ok, part.confidence, 0.0).astype(np.float32), part.rounds
            )
        return part

    def make_whole(dense, desc=desc_q):
        # the part made whole (every query vertex mapped, its target region); None: off or too few matches
        if not p.whole_parts:
            return None
        return complete_part(query, tgt, dense.f, n_anchors=p.whole_anchors, descriptors=(desc, desc_t))

    ctx = ContextSignatures(scene) if interleave and p.context_scale > 0 else None
    anchor_order = query_anchor_order(np.minimum(border_d, 1e300))
    todo = _clusters_to_grow(clusters, ct, scene, n_try, p.scene_interleave)
    n_try = n_first = len(todo)

    def consider(ci, step, out):
        # grow sparse cluster ``ci`` densely; a new region is appended to ``out``
        nonlocal skipped
        frac = 0.6 + 0.4 * step / max(n_try, 1)
        report(frac, f"dense correspondences, cluster {step + 1} of {n_try}")
        members = clusters[ci]
        if covered_mask[ct[members]].mean() > 0.5:
            skipped += 1
            return  # its sparse correspondences already lie in a found part: a duplicate
        dense = grow(cq[members], ct[members], desc_q, frac)
        tv = np.unique(dense.f[dense.f >= 0])
        if tv.size < p.min_cluster:
            return
        whole = make_whole(dense)
        area = whole.region if whole is not None else tv
        mv = np.flatnonzero(dense.f >= 0)
        d2 = descriptor_sq_dist(desc_q[mv], desc_t[dense.f[mv]]).astype(np.float64)
        quality = -float(d2.mean()) / null_d2
        # the same region again (seed Figure 6) is reported once: the better-fitting of the two
        rivals = [e for e in covered if _overlaps(area, e["area"], p.overlap)]
        if any(e["quality"] >= quality for e in rivals):
            return
        if rivals:  # the new region replaces them
            covered[:] = [e for e in covered if not any(e is r for r in rivals)]
            for lst in (found, out):
                lst[:] = [x for x in lst if not any(x is r for r in rivals)]
            covered_mask[:] = False
            for e in covered:
                covered_mask[e["tv"]] = True
        covered_mask[tv] = True
        orient = orientation_fraction(query, tgt, dense.f)
        orient_sparse = sparse_orientation(query, tgt, cq[members], ct[members])
        if orient < 0.5 and not p.allow_mirrored:
            covered.append({"quality": quality, "area": area, "tv": tv})  # blocks its region, not reported
            return
        chir = chirality(dense.f, desc_q, desc_qm, desc_t)
        region = ring_ball(vertex_adjacency(tgt), tv, 1)
        ev_q, ev_m = region_support(support_q, region), region_support(support_m, region)
        mirrored = ev_m > ev_q
        tied = min(ev_q, ev_m) > 0 and max(ev_q, ev_m) <= p.side_margin * min(ev_q, ev_m)
        entry = {
            "sparse": float(members.size),
            "dense": int(mv.size),
            "mirrored": bool(orient < 0.5 or mirrored),
            "d2_m": None,
            "tied": bool(tied and orient >= 0.5),
            "region": region,
            "mesh": int(np.bincount(scene.mesh_of[tv]).argmax()),
            "ev_q": ev_q,
            "ev_m": ev_m,
            "chir": chir,
            "f": dense.f,
            "conf": dense.confidence,
            "whole": whole,
            "size": float(ev_q),
            "cluster": ci,
            "quality": quality,
            "area": area,
            "tv": tv,
            "signature": ctx.signature(dense.f, anchor_order) if ctx is not None else None,
            "anchor": ctx.anchor(dense.f, anchor_order) if ctx is not None else None,
            "orient": orient,
            "orient_sparse": orient_sparse,
            "d2": float(d2.mean()),
            "rounds": dense.rounds,
        }
        out.append(entry)
        covered.append(entry)

    for step, ci in enumerate(todo):
        consider(ci, step, found)
    pair_d = ctx.pair_distance if ctx is not None and p.pair_check else None

    def grow_mirror(d):
        # the mirrored query's own sparse cluster in the part's region, grown with the
        # mirrored query's descriptors (the map a mirror-image part should carry)
        if "mirror_map" not in d:
            d["mirror_map"] = None
            hits = [int(d["region"][c].sum()) for c in support_m]
            if hits and max(hits) > 0:
                cm = clusters_m[int(np.argmax(hits))]
                dm = grow(cq_m[cm], ct_m[cm], desc_qm, 0.95)
                mm = np.flatnonzero(dm.f >= 0)
                if mm.size >= p.min_cluster:
                    d["d2_m"] = float(descriptor_sq_dist(desc_qm[mm], desc_t[dm.f[mm]]).astype(np.float64).mean())
                    d["mirror_map"] = dm
        return d["mirror_map"]

    # a mesh's second same-side part in a scene is suspect (one object has one left and one
    # right limb of a kind): when mirror images can be reported (psi > meshes), it is tested too
    second = interleave and psi > len(scene.meshes)

    def settle(parts):
        # rank; then sparse support nearly tied (within side_margin) for a part that may be
        # reported, or a suspect second part: the mirror image grows its own dense map
        # there and the lower mean descriptor d2 decides the side; rank again if one flipped
        parts = rank_parts(parts, interleave, p.context_scale, pair_distance=pair_d)
        retie = False
        for d in parts[: psi + len(scene.meshes)]:
            if not (d["tied"] or (second and not d["mirrored"] and d["side_rank"] >= 1)):
                continue
            if grow_mirror(d) is not None:
                retie |= d["mirrored"] != (d["d2_m"] < d["d2"])
                d["mirrored"] = d["d2_m"] < d["d2"]
                if d["mirrored"]:
                    d["quality"] = -d["d2_m"] / null_d2
        return rank_parts(parts, interleave, p.context_scale, pair_distance=pair_d) if retie else parts

    found = settle(found)
    covered[:] = [e for e in covered if "cluster" not in e] + found  # ranking copied the entries
    if interleave and p.refill_clusters > 0:
        # a mesh left without a part of a side: its next clusters get a turn (a copy whose
        # true limb is only its 5th-largest cluster; seen on a 594-vertex crop)
        extra = _refill(clusters, ct, scene, todo, found, second, p.refill_clusters)
        if extra:
            n_try = len(todo) + len(extra)
            more: list[dict] = []
            for j, ci in enumerate(extra):
                consider(ci, len(todo) + j, more)
            todo = todo + extra
            if more:
                found = settle(found + more)
    if k is None and interleave:
        psi = scene_psi(found)
    found = found[:psi]
    for d in found:
        d["from_mirror"] = False
        if not (d["mirrored"] and p.mirror_maps):
            continue
        dm = grow_mirror(d)
        if dm is not None and d["d2_m"] < d["d2"]:
            d.update(f=dm.f, conf=dm.confidence, d2=d["d2_m"], from_mirror=True, whole=make_whole(dm, desc_qm))
    parts_whole = [whole_or_partial(d["whole"], d["f"], d["conf"], n_t) for d in found]
    parts_f = [w.f for w in parts_whole]
    parts_c = [w.confidence for w in parts_whole]
    parts_inverse = [w.inverse for w in parts_whole]
    parts_score = [d["score"] for d in found]
    parts_cluster = [d["cluster"] for d in found]
    part_d2 = [d["d2"] for d in found]
    part_orient = [d["orient"] for d in found]
    part_orient_sparse = [d["orient_sparse"] for d in found]
    timings["propagation"] = time.perf_counter() - t3
    timings["total"] = time.perf_counter() - t0
    report(1.0, "done")
    return _result(
        query,
        scene,
        parts_f,
        parts_c,
        parts_inverse,
        parts_score,
        sizes_sparse,
        k is None,
        timings,
        p,
        {
            **cinfo,
            "n_query": n_q,
            "n_target": n_t,
            "query_samples": int(n_s),
            "candidates_per_vertex": int(m),
            "k_nnz": int(k_mat.nnz),
            "delta": float(delta),
            "shot_radius": float(shot_r),
            "target_discs_built": int(store.built),
            "clusters_used": parts_cluster,
            "part_shot_d2": part_d2,
            "part_orientation": part_orient,
            "part_orientation_sparse": part_orient_sparse,
            "part_rounds": [d["rounds"] for d in found],
            "part_chirality": [d["chir"] for d in found],
            "part_support": [d["ev_q"] for d in found],
            "part_support_mirror": [d["ev_m"] for d in found],
            "clusters_propagated": int(n_try - skipped),
            "clusters_refilled": int(n_try - n_first),
            "clusters_skipped_inside_parts": int(skipped),
            "psi_chosen": int(psi),
            "null_shot_d2": float(null_d2),
            "part_dense_support": [d["dense"] for d in found],
            "part_mirror_shot_d2": [d["d2_m"] for d in found],
            "part_context_dev": [d["context_dev"] for d in found],
            "part_map_from_mirror": [d["from_mirror"] for d in found],
            "part_pair_penalty": [d.get("pair_penalty", 0.0) for d in found],
            "part_filled": [w.filled for w in parts_whole],
            "part_region_size": [int((w.inverse >= 0).sum()) for w in parts_whole],
        },
    )


def _overlaps(a: np.ndarray, b: np.ndarray, fraction: float) -> bool:
    """Whether sorted unique vertex sets ``a`` and ``b`` share more than ``fraction`` of the smaller."""
    return np.intersect1d(a, b, assume_unique=True).size > fraction * min(a.size, b.size)


def _clusters_to_grow(clusters, ct, scene, n_try: int, interleave: bool) -> list[int]:
    """Indices of the sparse clusters to propagate, largest first: the ``n_try`` largest;
    in a scene with ``interleave``, instead the ``max(2, ceil(n_try / meshes))``
    largest of every mesh (a mesh whose copies give small clusters still gets its turn)."""
    n_mesh = len(scene.meshes)
    if not interleave or n_mesh == 1:
        return list(range(min(n_try, len(clusters))))
    per = max(2, -(-n_try // n_mesh))
    taken = np.zeros(n_mesh, dtype=np.int64)
    out = []
    for ci, members in enumerate(clusters):  # clusters are sorted by size, descending
        mesh = int(np.bincount(scene.mesh_of[ct[members]]).argmax())
        if taken[mesh] < per:
            taken[mesh] += 1
            out.append(ci)
    return out


def _refill(clusters, ct, scene, todo, found, want_mirrored: bool, per: int) -> list[int]:
    """Up to ``per`` more cluster indices (largest first, not in ``todo``) for each mesh of the
    scene that has no found same-side part (or, with ``want_mirrored``, no mirror-image part)."""
    n_mesh = len(scene.meshes)
    has = np.zeros((n_mesh, 2), dtype=bool)
    for d in found:
        has[d["mesh"], int(d["mirrored"])] = True
    lacking = ~has[:, 0] | (~has[:, 1] if want_mirrored else False)
    if not lacking.any():
        return []
    done = set(todo)
    taken = np.zeros(n_mesh, dtype=np.int64)
    out = []
    for ci, members in enumerate(clusters):
        if ci in done:
            continue
        mesh = int(np.bincount(scene.mesh_of[ct[members]]).argmax())
        if lacking[mesh] and taken[mesh] < per:
            taken[mesh] += 1
            out.append(ci)
    return out


def _border_distance(shape: Shape) -> np.ndarray:
    """``(n,) float64`` Euclidean distance of each vertex to the mesh boundary (model units;
    inf for a closed mesh). Vertices farther than the SHOT radius have a complete SHOT
    support (a cropped part's border descriptors are not)."""
    border = np.flatnonzero(shape.boundary_mask)
    if border.size == 0:
        return np.full(shape.n_vertices, np.inf)
    d, _ = cKDTree(shape.vertices[border]).query(shape.vertices)
    return d


def _result(query, scene, parts_f, parts_c, parts_inverse, scores, sizes_sparse, auto, timings, p, info) -> PartsResult:
    n_orig = query.n_original
    kk = len(parts_f)
    maps = np.full((kk, n_orig), -1, dtype=np.int64)
    conf = np.zeros((kk, n_orig), dtype=np.float32)
    tindex = np.full(kk, -1, dtype=np.int64)
    sizes = np.zeros(kk, dtype=np.int64)
    o2i = query.original_to_internal
    has = o2i >= 0
    for i, (f, c) in enumerate(zip(parts_f, parts_c)):
        mesh, orig = scene.to_original(f)
        ok = f >= 0
        tindex[i] = int(np.bincount(mesh[ok]).argmax()) if ok.any() else -1
        maps[i, has] = orig[o2i[has]]
        conf[i, has] = c[o2i[has]]
        sizes[i] = int(ok.sum())
    offsets, labels, inverse = target_labels(scene, parts_inverse, query.internal_to_original)
    return PartsResult(
        maps=maps,
        target_index=tindex,
        confidence=conf,
        scores=np.asarray(scores, dtype=np.float64),
        sizes=sizes,
        cluster_sizes=sizes_sparse,
        psi_auto=auto,
        labels=labels,
        inverse=inverse,
        target_offsets=offsets,
        timings=timings,
        params=p.as_dict(),
        info=info,
    )
