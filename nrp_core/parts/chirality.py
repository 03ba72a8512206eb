"""Which side a part is on: the query's SHOT against its mirror image's SHOT.

SHOT's local frame is right-handed (y = z x x), so a leg and its mirror image have
different descriptors; a part map's orientation cannot tell them apart (a left leg
mapped to a right one with front and back swapped keeps orientation). Instead the
query is reflected (x -> -x, faces rewound so normals stay outward) and its SHOT
recomputed: along a part's map ``f``, the same-side part agrees better with the
query's own descriptors, a mirror-image part with the reflected query's.
"""

from __future__ import annotations

import numpy as np

from nrp_core.mesh import make_shape
from nrp_core.mesh.shape import Shape
from nrp_core.parts.raw import descriptor_sq_dist


def mirrored_shape(shape: Shape) -> Shape:
    """The reflection ``x -> -x`` of ``shape`` with rewound faces; same internal vertex order."""
    v = shape.vertices * np.array([-1.0, 1.0, 1.0])
    m = make_shape(v, shape.faces[:, ::-1].copy(), name=f"{shape.name}-mirrored")
    if m.n_vertices != shape.n_vertices or not np.array_equal(m.internal_to_original, np.arange(shape.n_vertices)):
        raise RuntimeError("mirroring changed the vertex set")  # impossible for a valid Shape
    return m


def chirality(f: np.ndarray, desc_q: np.ndarray, desc_qm: np.ndarray, desc_t: np.ndarray) -> float:
    """``log(mean d2_mirrored / mean d2_direct)`` over the matched query vertices of ``f``.

    ``f (n_q,) int64`` target vertex per query vertex (-1 none); ``desc_q`` / ``desc_qm``
    ``(n_q, d)``: SHOT of the query and of its mirror image; ``desc_t (n_t, d)``.
    Positive: the part is on the query's side; negative: a mirror image; 0 if unmatched.
    """
    mv = np.flatnonzero(f >= 0)
    if mv.size == 0:
        return 0.0
    d_dir = float(descriptor_sq_dist(desc_q[mv], desc_t[f[mv]]).astype(np.float64).mean())
    d_mir = float(descriptor_sq_dist(desc_qm[mv], desc_t[f[mv]]).astype(np.float64).mean())
    return float(np.log(max(d_mir, 1e-12) / max(d_dir, 1e-12)))


def region_support(cluster_targets: list[np.ndarray], region: np.ndarray) -> int:
    """Sparse correspondences of the clusters that lie mostly (more than half) in ``region``.

    ``cluster_targets``: per cluster, ``(s_i,) int64`` target vertices of its members;
    ``region``: ``(n_t,) bool`` a part's target vertices (a part found by several
    clusters collects all their support). Returns 0 for no clusters.
    """
    return int(sum(c.size for c in cluster_targets if c.size and region[c].mean() > 0.5))
