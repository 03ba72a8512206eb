"""Deterministic query crops and scenes for the parts acceptance runs (read from ../shared/data).

Nothing derived from the data is written into the repository: crops are rebuilt in memory.

Crop rule (documented, deterministic): on the source mesh, the feet are the lowest
vertices (z up in TOSCA); the four hooves are split by k-means-free geometry: the
forward axis is the horizontal principal direction of the hoof points, oriented from
the rear pair towards the torso (the highest vertices); "right" = forward x up. The
crop is the ``n_crop`` vertices nearest (edge-graph geodesic) to the lowest vertex of
the chosen hoof, faces kept where all three corners are kept.

Hand crop (FAUST_r, y up): the tip of the hand with the larger x (``hand_seeds``), and
the 440 vertices nearest to it (edge-graph geodesic): on tr_reg_000 the vertices within
0.18 m of the tip number 439, i.e. the whole hand up to the wrist (fingertip to wrist
~0.18-0.19 m for an adult). A 150-vertex crop holds only the fingers.
"""

from __future__ import annotations

import numpy as np
from scipy.sparse.csgraph import dijkstra

from nrp_core.datasets import bcicp_ground_truth
from nrp_core.geodesics import edge_graph
from nrp_core.mesh import load_shape, make_shape


def load_tosca(data_dir, name, dataset="tosca_r_5k_iso"):
    return load_shape(f"{data_dir}/{dataset}/off/{name}.off", name=name)


def hand_seeds(shape, up=1):
    """FAUST (y up): the two hand tips = the vertices (above the knees) farthest, by edge-graph
    geodesic, from the top of the head; returned as {'hand_low_x', 'hand_high_x'}."""
    v = shape.vertices
    y = v[:, up]
    d = dijkstra(edge_graph(shape), indices=[int(np.argmax(y))])[0]
    cand = np.flatnonzero(y > y.min() + 0.35 * (y.max() - y.min()))
    a = int(cand[np.argmax(d[cand])])
    far = cand[np.linalg.norm(v[cand] - v[a], axis=1) > 0.2 * (y.max() - y.min())]
    b = int(far[np.argmax(d[far])])
    lo, hi = sorted((a, b), key=lambda i: v[i, 0])
    return {"hand_low_x": lo, "hand_high_x": hi}


def hoof_seeds(shape, up=2):
    """Lowest vertex of each of the 4 feet: dict {'back_right', 'back_left', 'front_right', 'front_left'} -> vertex."""
    v = shape.vertices
    z = v[:, up]
    low = np.flatnonzero(z <= z.min() + 0.04 * (z.max() - z.min()))
    h = v[low][:, [a for a in range(3) if a != up]]
    c = h - h.mean(0)
    _, _, vt = np.linalg.svd(c, full_matrices=False)
    fwd2 = vt[0]
    top = v[np.argsort(z)[-50:]][:, [a for a in range(3) if a != up]].mean(0) - h.mean(0)
    if fwd2 @ top < 0:
        fwd2 = -fwd2
    side2 = np.array([fwd2[1], -fwd2[0]])  # forward x up, in the horizontal plane (x, y, z-up)
    s = c @ fwd2
    t = c @ side2
    out = {}
    for fb, selfb in (("front", s > 0), ("back", s <= 0)):
        for lr, sellr in (("right", t > 0), ("left", t <= 0)):
            sel = low[selfb & sellr]
            if sel.size:
                out[f"{fb}_{lr}"] = int(sel[np.argmin(z[sel])])
    return out


def crop(shape, seed, n_crop, name="query"):
    """``(query Shape, sel (n_crop,) int64 source vertex per ORIGINAL query vertex)``."""
    d = dijkstra(edge_graph(shape), indices=[seed], limit=np.inf)[0]
    sel = np.sort(np.argsort(d, kind="stable")[:n_crop])
    keep = np.zeros(shape.n_vertices, bool)
    keep[sel] = True
    f = shape.faces[keep[shape.faces].all(1)]
    remap = np.full(shape.n_vertices, -1)
    remap[sel] = np.arange(sel.size)
    q = make_shape(shape.vertices[sel], remap[f], name=name)
    return q, sel  # the query's ORIGINAL vertex i is source vertex sel[i] (maps use original ids)


def gt_from_source(data_dir, src, dst, n_src, sym=False, dataset="tosca_r_5k_iso"):
    base = f"{data_dir}/{dataset}/corres"
    return bcicp_ground_truth(f"{base}/{src}.vts", f"{base}/{dst}{'.sym' if sym else ''}.vts", n_src)
