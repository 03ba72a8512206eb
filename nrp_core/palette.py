"""Colours that make a correspondence visible, shared by the Blender add-on and the core (no bpy).

The reference mesh is cut into about a dozen regions around far-apart centres (along
the surface when the triangles are given), each painted a saturated colour of its own
that differs from its neighbours' and fades darker towards the region's border
(:func:`region_colors`). Every other mesh takes the colour of the vertex it is matched
to (:func:`pull_colors`), so matched vertices share a colour, a region that lands in
the wrong place shows at once, and unmatched vertices are grey (:data:`UNMATCHED`).
Colours are scene-linear RGBA ``float32``, as Blender's FLOAT_COLOR attributes store
them.
"""

from __future__ import annotations

import numpy as np

from nrp_core.geodesics.fps import farthest_point_order, squared_euclidean_field
from nrp_core.mesh.neighbourhoods import triangle_edges

#: Linear RGBA for vertices without a counterpart.
UNMATCHED = np.array([0.18, 0.18, 0.18, 1.0], dtype=np.float32)


def srgb_to_linear(c: np.ndarray) -> np.ndarray:
    """sRGB-encoded ``[0, 1]`` values to scene-linear (same shape, float64)."""
    c = np.asarray(c, dtype=np.float64)
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def heat_colors(values: np.ndarray, vmax: float | None = None) -> np.ndarray:
    """``(n,)`` float values -> ``(n, 4) float32`` linear RGBA: blue at 0, white at ``vmax / 2``, red at
    ``vmax`` and above; NaN or infinite (unmatched) -> :data:`UNMATCHED`. ``vmax`` ``None`` or not
    positive: the largest finite value (1 when there is none). The one heat colour map of the CLI's
    coloured PLY files and the add-on's attributes."""
    v = np.asarray(values, dtype=np.float64).reshape(-1)
    finite = np.isfinite(v)
    top = (
        float(vmax)
        if vmax is not None and np.isfinite(vmax) and vmax > 0
        else (float(v[finite].max()) if finite.any() else 1.0)
    )
    t = np.clip(np.where(finite, v, 0.0) / (top if top > 0 else 1.0), 0.0, 1.0)[:, None]
    blue, white, red = np.array([0.2, 0.3, 1.0]), np.ones(3), np.array([0.9, 0.1, 0.1])
    srgb = np.where(t < 0.5, blue + (white - blue) * (2 * t), white + (red - white) * (2 * t - 1))
    out = np.ones((v.size, 4), dtype=np.float32)
    out[:, :3] = srgb_to_linear(srgb)
    out[~finite] = UNMATCHED
    return out


def linear_to_srgb8(rgba: np.ndarray) -> np.ndarray:
    """``(n, 4)`` linear RGBA in [0, 1] -> ``(n, 4) uint8`` sRGB-encoded (alpha kept linear), for files."""
    c = np.clip(np.asarray(rgba, dtype=np.float64), 0.0, 1.0)
    rgb = np.where(c[:, :3] <= 0.0031308, 12.92 * c[:, :3], 1.055 * c[:, :3] ** (1 / 2.4) - 0.055)
    return (np.concatenate([rgb, c[:, 3:4]], axis=1) * 255).round().astype(np.uint8)


def coordinate_colors(vertices: np.ndarray) -> np.ndarray:
    """``(n, 3)`` positions -> ``(n, 4) float32`` linear RGBA, smooth over the surface.

    Each axis of the bounding box is mapped to one channel (x -> red, y -> green,
    z -> blue), kept away from black and white so every vertex is distinguishable
    under shading.
    """
    v = np.asarray(vertices, dtype=np.float64)
    lo, hi = v.min(axis=0), v.max(axis=0)
    x = (v - lo) / np.where(hi - lo > 0, hi - lo, 1.0)
    rgb = srgb_to_linear(0.12 + 0.8 * x)
    out = np.ones((v.shape[0], 4), dtype=np.float32)
    out[:, :3] = rgb
    return out


#: sRGB colours of the regions: saturated, far apart from each other and from grey.
PALETTE_SRGB = np.array(
    [
        [0.90, 0.10, 0.12],  # red
        [0.10, 0.45, 0.95],  # blue
        [0.98, 0.82, 0.08],  # yellow
        [0.05, 0.62, 0.28],  # green
        [0.62, 0.22, 0.88],  # violet
        [1.00, 0.50, 0.00],  # orange
        [0.00, 0.80, 0.82],  # cyan
        [0.95, 0.30, 0.70],  # magenta
        [0.58, 0.85, 0.10],  # lime
        [0.55, 0.30, 0.12],  # brown
        [0.10, 0.15, 0.55],  # navy
        [1.00, 0.68, 0.72],  # pink
    ]
)

#: How many regions :func:`region_colors` cuts a mesh into.
DEFAULT_REGIONS = 12


def _farthest_points(v: np.ndarray, k: int) -> np.ndarray:
    """Up to ``k`` vertex ids spread over ``v (n, 3)``: farthest-point sampling
    (:func:`~nrp_core.geodesics.fps.farthest_point_order`, squared straight-line distances, ties
    to the lowest index) from the vertex farthest from the centroid, stopping early once every
    vertex coincides with a centre."""
    c = v - v.mean(axis=0)
    first = int(np.argmax(np.einsum("ij,ij->i", c, c)))
    ids, radii, _ = farthest_point_order(squared_euclidean_field(v), len(v), k, first)
    covered = np.flatnonzero(radii[: k - 1] <= 0)
    return ids[: covered[0] + 1] if covered.size else ids


def region_labels(
    vertices: np.ndarray,
    triangles: np.ndarray | None = None,
    regions: int = DEFAULT_REGIONS,
    *,
    edges: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(labels (n,), distance to the region's centre (n,), centres (k,))``; ``edges``: the
    triangles' unique edges when the caller has them (:func:`triangle_edges`).

    Regions are the nearest-centre cells of far-apart centres, measured along the mesh
    edges when ``triangles`` are given (so two legs that nearly touch stay apart), else
    straight; vertices no edge path reaches take the straight nearest centre."""
    v = np.asarray(vertices, dtype=np.float64)
    n = len(v)
    centres = _farthest_points(v, max(1, min(int(regions), n)))
    straight = np.stack([np.linalg.norm(v - v[c], axis=1) for c in centres])
    labels, dist = np.argmin(straight, axis=0), straight.min(axis=0)
    if triangles is not None and len(triangles):
        from scipy.sparse import coo_matrix
        from scipy.sparse.csgraph import dijkstra

        e = triangle_edges(triangles, n) if edges is None else edges
        w = np.linalg.norm(v[e[:, 0]] - v[e[:, 1]], axis=1) + 1e-12  # explicit zeros are no edges
        g = coo_matrix((w, (e[:, 0], e[:, 1])), shape=(n, n)).tocsr()
        gd, _, src = dijkstra(g, directed=False, indices=centres, min_only=True, return_predecessors=True)
        region_of = np.full(n, -1, dtype=np.int64)
        region_of[centres] = np.arange(len(centres))
        ok = (src >= 0) & np.isfinite(gd)
        labels = np.where(ok, region_of[np.maximum(src, 0)], labels)
        dist = np.where(ok, gd, dist)
    return labels.astype(np.int64), dist, centres


def region_colors(
    vertices: np.ndarray, triangles: np.ndarray | None = None, regions: int = DEFAULT_REGIONS
) -> np.ndarray:
    """``(n, 3)`` positions (and ``(m, 3)`` triangles) -> ``(n, 4) float32`` linear RGBA.

    A high-contrast colouring for the reference of a match: :func:`region_labels`
    cells, each a colour of :data:`PALETTE_SRGB` chosen as far as possible from its
    neighbouring cells' colours, full at the cell's centre and darker towards its
    border (so positions inside a cell differ too), softened over two rings of
    vertices at the borders. Deterministic: the same mesh always gets the same colours.
    """
    v = np.asarray(vertices, dtype=np.float64)
    n = len(v)
    if n == 0:
        return np.ones((0, 4), dtype=np.float32)
    have_edges = triangles is not None and len(triangles) > 0
    e = triangle_edges(triangles, n) if have_edges else np.zeros((0, 2), np.int64)
    labels, dist, centres = region_labels(v, triangles, regions, edges=e if have_edges else None)
    k = len(centres)
    # neighbouring cells: across a mesh edge, else the 4 nearest centres
    nbrs = [set() for _ in range(k)]
    if have_edges:
        a, b = labels[e[:, 0]], labels[e[:, 1]]
        for x, y in np.unique(np.stack([a, b], 1)[a != b], axis=0):
            nbrs[x].add(int(y))
            nbrs[y].add(int(x))
    else:
        c = v[centres]
        for i in range(k):
            for j in np.argsort(np.linalg.norm(c - c[i], axis=1))[1:5]:
                nbrs[i].add(int(j))
                nbrs[int(j)].add(i)
    pal = PALETTE_SRGB
    pd = np.linalg.norm(pal[:, None] - pal[None], axis=2)
    choice = np.full(k, -1, dtype=np.int64)
    uses = np.zeros(len(pal), dtype=np.int64)
    for r in range(k):  # farthest-point order: far-apart cells choose first
        taken = [choice[q] for q in nbrs[r] if choice[q] >= 0]
        sep = pd[:, taken].min(axis=1) if taken else np.full(len(pal), np.inf)
        # far enough from the neighbours (0.6 in sRGB) counts the same: then the least used
        score = np.minimum(sep, 0.6) * 1000 - uses
        choice[r] = int(np.argmax(score))
        uses[choice[r]] += 1
    # inside a cell: full colour at the centre, 60% at the farthest point
    far = np.zeros(k)
    np.maximum.at(far, labels, dist)
    t = dist / np.where(far[labels] > 0, far[labels], 1.0)
    rgb = pal[choice[labels]] * (1.0 - 0.4 * t[:, None] ** 2)
    if len(e):  # soften the borders: two rounds of averaging with the edge neighbours
        deg = np.bincount(e.ravel(), minlength=n).astype(np.float64)
        for _ in range(2):
            acc = np.zeros_like(rgb)
            np.add.at(acc, e[:, 0], rgb[e[:, 1]])
            np.add.at(acc, e[:, 1], rgb[e[:, 0]])
            rgb = np.where(deg[:, None] > 0, 0.5 * rgb + 0.5 * acc / np.maximum(deg, 1)[:, None], rgb)
    out = np.ones((n, 4), dtype=np.float32)
    out[:, :3] = srgb_to_linear(np.clip(rgb, 0.0, 1.0))
    return out


def label_colors(labels: np.ndarray) -> np.ndarray:
    """``(n,)`` int labels (-1 none) -> ``(n, 4) float32`` linear RGBA, one hue per label."""
    labels = np.asarray(labels, dtype=np.int64)
    golden = 0.618033988749895
    h = (np.maximum(labels, 0) * golden) % 1.0
    # HSV (s=0.65, v=0.9) -> RGB, vectorised.
    s, val = 0.65, 0.9
    i = np.floor(h * 6).astype(int) % 6
    f = h * 6 - np.floor(h * 6)
    p, q, t = val * (1 - s), val * (1 - s * f), val * (1 - s * (1 - f))
    r = np.choose(i, [val, q, p, p, t, val])
    g = np.choose(i, [t, val, val, q, p, p])
    b = np.choose(i, [p, p, t, val, val, q])
    out = np.ones((labels.shape[0], 4), dtype=np.float32)
    out[:, :3] = srgb_to_linear(np.stack([r, g, b], axis=1))
    out[labels < 0] = UNMATCHED
    return out


def pull_colors(reference_colors: np.ndarray, match: np.ndarray) -> np.ndarray:
    """Colour each vertex like its matched reference vertex: ``(n,) int`` -> ``(n, 4)``."""
    match = np.asarray(match, dtype=np.int64)
    out = np.tile(UNMATCHED, (match.shape[0], 1))
    ok = match >= 0
    out[ok] = reference_colors[match[ok]]
    return out
