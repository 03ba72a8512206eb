"""Where a part sits on its mesh: an isometry-invariant "context" signature.

A front leg and a back leg can look alike locally (SHOT, geodesic consistency) yet sit
in different places of the body: the back leg is far from the head, the front leg near
it. The signature of a part is the distribution of geodesic distances from the part's
anchor vertex to the whole mesh it lies on (area weighted, divided by the mesh's
sqrt(area)), summarised by ``n_q`` quantiles. It does not change under near-isometric
deformation (a pose), so in a scene of instances of one object the same limb has the
same signature on every mesh; a mirror-image limb has the same signature as its twin
(left/right symmetry), so the signature decides the limb type, never the side.
"""

from __future__ import annotations

import numpy as np
from scipy.sparse.csgraph import dijkstra

from nrp_core.geodesics import edge_graph
from nrp_core.mesh.areas import vertex_areas


def query_anchor_order(interior_distance: np.ndarray) -> np.ndarray:
    """``(n_q,) int64`` query vertices by decreasing distance to the query border: a part's
    anchor is the first of them that the part matches (a deep, well-matched point)."""
    return np.argsort(-np.asarray(interior_distance, dtype=np.float64), kind="stable")


class ContextSignatures:
    """Signatures of parts of one scene; geodesics (edge graph) on each part's own mesh,
    built the first time a part lands on it.

    ``scene``: :class:`nrp_core.parts.scene.Scene`; ``n_q``: quantiles per signature.
    """

    def __init__(self, scene, n_q: int = 32):
        self.scene = scene
        self.levels = (np.arange(n_q, dtype=np.float64) + 0.5) / n_q
        self._mesh: dict[int, tuple] = {}
        self._rows: dict[int, np.ndarray] = {}

    def _of(self, mesh: int):
        if mesh not in self._mesh:
            m = self.scene.meshes[mesh]
            self._mesh[mesh] = (edge_graph(m), vertex_areas(m), m.sqrt_area)
        return self._mesh[mesh]

    def anchor(self, f: np.ndarray, order: np.ndarray) -> int:
        """Scene vertex of the part's anchor: ``f[a]`` for the first ``a`` in ``order`` with
        ``f[a] >= 0``; -1 when nothing is matched."""
        matched = order[f[order] >= 0]
        return int(f[matched[0]]) if matched.size else -1

    def _from(self, src: int) -> np.ndarray:
        """``(n_mesh,) float64`` edge-graph geodesic distances (model units) from scene vertex
        ``src`` to every vertex of its own mesh (cached per source)."""
        if src not in self._rows:
            graph = self._of(int(self.scene.mesh_of[src]))[0]
            self._rows[src] = dijkstra(graph, indices=[int(self.scene.local[src])])[0]
        return self._rows[src]

    def pair_distance(self, a: int, b: int) -> float:
        """Geodesic distance between scene vertices ``a`` and ``b`` per sqrt(area) of their
        mesh (e.g. a left limb's anchor to the right limb's: a consistent quantity across
        instances of one object, unlike head-to-limb); NaN when either is -1, they lie on
        different meshes or in different components."""
        if a < 0 or b < 0 or self.scene.mesh_of[a] != self.scene.mesh_of[b]:
            return float("nan")
        d = float(self._from(int(a))[int(self.scene.local[b])])
        return d / self._of(int(self.scene.mesh_of[a]))[2] if np.isfinite(d) else float("nan")

    def signature(self, f: np.ndarray, order: np.ndarray) -> np.ndarray:
        """``(n_q,) float64`` quantiles of the area-weighted geodesic distances (per sqrt(area)
        of the mesh) from the part's anchor ``f[a]`` (``a`` = first matched vertex in
        ``order``) to every vertex of its mesh. ``f (n_q,) int64`` scene vertex per query
        vertex, -1 unmatched. NaNs when nothing is matched."""
        src = self.anchor(f, order)
        if src < 0:
            return np.full(self.levels.size, np.nan)
        mesh = int(self.scene.mesh_of[src])
        _, w, sqrt_area = self._of(mesh)
        d = self._from(src)
        ok = np.isfinite(d)  # a mesh with several components: only the anchor's
        d, w = d[ok] / sqrt_area, w[ok]
        o = np.argsort(d)
        cw = np.cumsum(w[o])
        return d[o][np.minimum(np.searchsorted(cw, self.levels * cw[-1]), o.size - 1)]


def context_deviation(signatures: np.ndarray, meshes: np.ndarray, is_ref: np.ndarray) -> np.ndarray:
    """``(p,) float64`` per part, the median over reference parts on OTHER meshes of the
    mean absolute quantile difference (a 1-D Wasserstein distance, per sqrt(area)).

    ``signatures (p, n_q)``; ``meshes (p,) int`` mesh per part; ``is_ref (p,) bool`` the
    parts trusted as the consensus (e.g. each mesh's best part per side). 0 where no
    reference lies on another mesh (a single target mesh: no consensus to compare with).
    """
    sig = np.asarray(signatures, dtype=np.float64)
    meshes = np.asarray(meshes)
    refs = np.flatnonzero(np.asarray(is_ref, dtype=bool))
    out = np.zeros(sig.shape[0], dtype=np.float64)
    if refs.size == 0:
        return out
    w1 = np.nanmean(np.abs(sig[:, None, :] - sig[None, refs, :]), axis=2)  # (p, r)
    for i in range(sig.shape[0]):
        other = meshes[refs] != meshes[i]
        vals = w1[i, other]
        vals = vals[np.isfinite(vals)]
        out[i] = float(np.median(vals)) if vals.size else 0.0
    return out
