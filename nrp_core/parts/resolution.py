"""Multi-part search at one sample density, whatever the input meshes' resolutions.

The search (:func:`nrp_core.parts.api.find_parts`) compares local geodesic discs and SHOT
supports between the query and the scene, and grows maps ring by ring: it behaves the same
when both are sampled alike, and its cost grows with the query's vertex count squared. So
every mesh is brought to one spacing ``h`` (model units; a vertex per ``h x h`` of area):

``h = max(sqrt(area(query) / query_vertices), sqrt(area(scene) / scene_vertices))``, each
term counted only when its input has more vertices than the cap (``mode="proxy"``: both).

Meshes finer than ``h`` by more than ``1 / keep_ratio`` in vertex count are decimated
(:func:`nrp_core.mesh.decimate.decimated`); the others are searched as they are. The result
found on the proxies is lifted to every vertex of the inputs:

- a query vertex takes the closest point on the query proxy, the proxy map of that
  triangle's corners blended by its barycentric weights (corners whose images are far apart
  fall back to the heaviest corner), and the nearest vertex of the full target mesh;
- a target vertex takes the part label of the nearest vertex of its mesh's proxy, and, inside
  a part, the query vertex whose lifted image is nearest to it.

Memory beyond the proxies' search: a few vectors per full vertex and one KD-tree per mesh.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from nrp_core.fmaps.elastic import surface_points_near
from nrp_core.mesh.proxy import blend_corner_points, proxy_of
from nrp_core.mesh.shape import Shape
from nrp_core.parts.labels import vertex_offsets
from nrp_core.parts.result import PartsResult


@dataclass
class ProxyPlan:
    """``spacing`` (model units) and the shapes searched: ``query`` and ``targets`` (a proxy or
    the input itself, per input); ``proxied``: whether anything was decimated."""

    spacing: float
    query: Shape
    targets: list[Shape]
    proxied: bool

    def note(self, query: Shape, targets: list[Shape]) -> str:
        """One line for the result's notes: what was searched at which density."""
        if not self.proxied:
            return "searched at full resolution"
        n_full = query.n_vertices + sum(t.n_vertices for t in targets)
        n_proxy = self.query.n_vertices + sum(t.n_vertices for t in self.targets)
        return (
            f"searched on proxies at one spacing of {self.spacing:.4g} model units "
            f"({n_proxy} of {n_full} vertices; query {self.query.n_vertices} of {query.n_vertices}), "
            "then lifted to every vertex"
        )


def plan_proxies(
    query: Shape,
    targets: list[Shape],
    *,
    query_vertices: int,
    scene_vertices: int,
    mode: str = "auto",
    keep_ratio: float = 0.8,
) -> ProxyPlan:
    """The shapes to search (see the module doc). ``mode``: ``"auto"`` decimates what is finer
    than the common spacing, ``"proxy"`` the same (named for forcing it in the notes),
    ``"full"`` searches the inputs as they are."""
    if mode == "full":
        return ProxyPlan(0.0, query, list(targets), False)
    caps = [0.0]  # a cap binds only where its input is larger than it
    if mode == "proxy" or query.n_vertices > query_vertices:
        caps.append(np.sqrt(query.area / query_vertices))
    if mode == "proxy" or sum(t.n_vertices for t in targets) > scene_vertices:
        caps.append(np.sqrt(sum(t.area for t in targets) / scene_vertices))
    h = max(caps)
    if h == 0.0:
        return ProxyPlan(0.0, query, list(targets), False)

    q = proxy_of(query, query.area / h**2, keep_ratio)
    t = [proxy_of(m, m.area / h**2, keep_ratio) for m in targets]
    proxied = q is not query or any(a is not b for a, b in zip(t, targets))
    return ProxyPlan(float(h), q, t, proxied)


def _lift_query(proxy_f: np.ndarray, face: np.ndarray, bary: np.ndarray, proxy_q: Shape, xyz: np.ndarray, far: float):
    """``(points (n, 3), ok (n,))``: each full query vertex's target point (proxy target
    coordinates ``xyz``), blended from its proxy triangle's corner images (see module doc)."""
    img = proxy_f[proxy_q.faces[face]]  # (n, 3) proxy target vertex or -1
    return blend_corner_points(xyz[np.maximum(img, 0)], bary, img >= 0, far)


def lift_result(res: PartsResult, plan: ProxyPlan, query: Shape, targets: list[Shape]) -> PartsResult:
    """The proxy search's ``res`` on the inputs ``query`` and ``targets`` (see the module doc)."""
    if not plan.proxied:
        return res
    pq = plan.query
    # full query vertex (original id) -> closest point on the query proxy
    face, bary = surface_points_near(query.vertices, pq)
    o2i_proxy = pq.original_to_internal
    kk, n_orig = res.k, query.n_original
    maps = np.full((kk, n_orig), -1, dtype=np.int64)
    conf = np.zeros((kk, n_orig), dtype=np.float32)
    q_int = query.original_to_internal
    has = q_int >= 0
    ok_p = o2i_proxy >= 0  # proxy query ids with a vertex
    trees = [cKDTree(t.vertices) for t in targets]
    full_images: list[np.ndarray] = []
    for i in range(kk):
        ti = int(res.target_index[i])
        if ti < 0:
            full_images.append(np.full(query.n_vertices, -1, dtype=np.int64))
            continue
        pt = plan.targets[ti]
        proxy_f = np.full(pq.n_vertices, -1, dtype=np.int64)  # proxy query internal -> proxy target internal
        orig_t = res.maps[i][ok_p]
        proxy_f[o2i_proxy[ok_p]] = np.where(orig_t >= 0, pt.original_to_internal[np.maximum(orig_t, 0)], -1)
        pts, ok = _lift_query(proxy_f, face, bary, pq, pt.vertices, 2.0 * plan.spacing)
        f_int = np.full(query.n_vertices, -1, dtype=np.int64)
        f_int[ok] = trees[ti].query(pts[ok])[1]
        full_images.append(f_int)
        pconf = np.zeros(pq.n_vertices, dtype=np.float32)
        pconf[o2i_proxy[ok_p]] = res.confidence[i][ok_p]
        c_int = np.where(ok, np.einsum("nc,nc->n", bary, pconf[pq.faces[face]]), 0.0).astype(np.float32)
        maps[i, has] = np.where(
            f_int[q_int[has]] >= 0, targets[ti].internal_to_original[np.maximum(f_int[q_int[has]], 0)], -1
        )
        conf[i, has] = c_int[q_int[has]]
    offsets, labels, inverse = _lift_labels(res, plan, query, targets, full_images)
    notes = dict(res.info)
    notes["resolution"] = plan.note(query, targets)
    notes["proxy_vertices"] = {"query": pq.n_vertices, "targets": [t.n_vertices for t in plan.targets]}
    return PartsResult(
        maps=maps,
        target_index=res.target_index.copy(),
        confidence=conf,
        scores=res.scores,
        sizes=(maps >= 0).sum(axis=1).astype(np.int64),
        cluster_sizes=res.cluster_sizes,
        psi_auto=res.psi_auto,
        labels=labels,
        inverse=inverse,
        target_offsets=offsets,
        timings=res.timings,
        params=res.params,
        info=notes,
    )


def _lift_labels(res: PartsResult, plan: ProxyPlan, query: Shape, targets: list[Shape], full_images):
    """``(offsets, labels, inverse)`` over the inputs' ORIGINAL target vertices (as in
    :class:`PartsResult`) from the proxies' labels; ``full_images``: per part, the full target
    internal vertex of each full query internal vertex (-1 none)."""
    offsets = vertex_offsets(targets)
    labels = np.full(int(offsets[-1]), -1, dtype=np.int64)
    inverse = np.full(int(offsets[-1]), -1, dtype=np.int64)
    for m, (full, proxy) in enumerate(zip(targets, plan.targets)):
        p_lab, _ = res.mesh_labels(m)
        # proxy label per proxy internal vertex, then per full internal vertex (nearest proxy vertex)
        lab_int = p_lab[proxy.internal_to_original]
        near = cKDTree(proxy.vertices).query(full.vertices)[1] if proxy is not full else np.arange(full.n_vertices)
        full_lab = lab_int[near]
        full_inv = np.full(full.n_vertices, -1, dtype=np.int64)
        for i in np.unique(full_lab[full_lab >= 0]):
            members = np.flatnonzero(full_lab == i)
            img = full_images[i]
            src = np.flatnonzero(img >= 0)
            if src.size == 0:
                full_lab[members] = -1
                continue
            j = cKDTree(full.vertices[img[src]]).query(full.vertices[members])[1]
            full_inv[members] = query.internal_to_original[src[j]]
        orig = full.internal_to_original
        labels[offsets[m] + orig] = full_lab
        inverse[offsets[m] + orig] = full_inv
    return offsets, labels, inverse
