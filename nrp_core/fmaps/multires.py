"""Pairwise matching of large meshes on bounded-size proxies, lifted to every vertex.

A correspondence is smooth at the scale of a few hundred samples, and the matchers' cost
(eigenbases, descriptors, refinement) grows faster than the vertex count. So when either
mesh of a pair has more than ``above`` vertices, both are matched as proxies
(:func:`nrp_core.mesh.proxy.proxy_of`) and the proxy map is lifted:

- sizes: in ``full`` mode each mesh is brought to ``proxy_vertices`` (both are whole
  surfaces; their units may differ); in the partial modes both are brought to one spacing
  ``h = sqrt(max(area) / proxy_vertices)`` (model units), so that a part keeps its density
  relative to the whole;
- lift: each source vertex takes its closest point on the source proxy, and the images of
  that triangle's corners (points on the target proxy: surface points where the map has
  them) blended by its barycentric weights; the full target vertex nearest that point is its
  image, and, where the proxy map carried surface points, the closest point on the full
  target surface is its surface point. Confidence is blended alike; a target region
  (partial modes) goes to each full target vertex from its nearest proxy vertex.

Memory beyond the proxies' matching: a few vectors per full vertex, one KD-tree and one
AABB tree per full mesh.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from nrp_core.errors import NRPInputError
from nrp_core.fmaps.elastic import surface_points_near
from nrp_core.maps import Map
from nrp_core.mesh.decimate import mean_spacing
from nrp_core.mesh.proxy import blend_corner_points, blend_corner_values, proxy_of
from nrp_core.mesh.shape import Shape
from nrp_core.modes import MATCH_RESOLUTIONS as RESOLUTIONS
from nrp_core.modes import MIN_PROXY_VERTICES, PARTIAL_PROXY_VERTICES, PROXY_ABOVE_VERTICES, PROXY_VERTICES
from nrp_core.progress import ProgressFn, tick


@dataclass
class PairProxies:
    """The shapes matched: ``source`` and ``target`` (a proxy or the input itself);
    ``proxied``: whether either was decimated."""

    source: Shape
    target: Shape
    proxied: bool

    def note(self, source: Shape, target: Shape) -> str:
        """One line for the map's notes: what was matched at which size."""
        if not self.proxied:
            return "matched at full resolution"
        return (
            f"matched on proxies of {self.source.n_vertices} and {self.target.n_vertices} vertices "
            f"(of {source.n_vertices} and {target.n_vertices}), then lifted to every vertex"
        )


def checked_proxy_vertices(proxy_vertices: int | None) -> int | None:
    """``proxy_vertices`` as an ``int`` (None stays None, the mode's default), or an
    :class:`~nrp_core.errors.NRPInputError` naming the fix when it is not a whole number of at
    least :data:`MIN_PROXY_VERTICES`."""
    if proxy_vertices is None:
        return None
    whole = isinstance(proxy_vertices, (int, float, np.integer, np.floating)) and not isinstance(proxy_vertices, bool)
    if not whole or not float(proxy_vertices).is_integer() or proxy_vertices < MIN_PROXY_VERTICES:
        raise NRPInputError(
            f"proxy_vertices={proxy_vertices!r} is not a whole number of at least {MIN_PROXY_VERTICES}. "
            f"Fix: pass e.g. {PROXY_VERTICES}, or None for the mode's default."
        )
    return int(proxy_vertices)


def plan_pair(
    source: Shape,
    target: Shape,
    mode: str,
    *,
    resolution: str = "auto",
    above: int = PROXY_ABOVE_VERTICES,
    proxy_vertices: int | None = None,
    keep_ratio: float = 0.8,
    progress: ProgressFn | None = None,
) -> PairProxies:
    """The shapes to match for the resolved ``mode`` (see the module doc). ``resolution``:
    ``"auto"`` proxies a pair with a mesh above ``above`` vertices, ``"proxy"`` any pair
    with a mesh above ``proxy_vertices / keep_ratio`` (default :data:`PROXY_VERTICES` in
    full mode, :data:`PARTIAL_PROXY_VERTICES` in the partial ones), ``"full"`` none. ``progress(fraction,
    message)`` hears of each decimation as it starts (fractions 0 and 0.5)."""
    if resolution not in RESOLUTIONS:
        raise NRPInputError(f"unknown resolution '{resolution}'. Fix: use one of {', '.join(RESOLUTIONS)}.")
    big = max(source.n_vertices, target.n_vertices)
    if proxy_vertices is None:
        proxy_vertices = PROXY_VERTICES if mode == "full" else PARTIAL_PROXY_VERTICES
    if resolution == "full" or (resolution == "auto" and big <= above):
        return PairProxies(source, target, False)
    if mode == "full":
        sizes = (proxy_vertices, proxy_vertices)
    else:
        h2 = max(source.area, target.area) / proxy_vertices
        sizes = (source.area / h2, target.area / h2)
    proxies = []
    for i, (shape, n) in enumerate(zip((source, target), sizes)):
        if progress is not None:
            progress(i / 2, f"making a proxy of '{shape.name}' ({shape.n_vertices:,} vertices)")
        proxies.append(proxy_of(shape, n, keep_ratio))
    ps, pt = proxies
    return PairProxies(ps, pt, ps is not source or pt is not target)


#: The second pair of proxies (for a doubtful map) has this share of the first's vertices.
SECOND_PROXY_SHARE = 0.7


def second_plan(plan: PairProxies) -> PairProxies:
    """Another pair of proxies of the same inputs: ``plan``'s proxies decimated further to
    :data:`SECOND_PROXY_SHARE` of their vertices (cheap whatever the inputs' size). A
    different tessellation of the same surfaces, so a map that went wrong on the first
    (a wrong candidate won on that sampling) gets a second, independent try."""
    ps, pt = (proxy_of(p, SECOND_PROXY_SHARE * p.n_vertices, keep_ratio=1.0) for p in (plan.source, plan.target))
    return PairProxies(ps, pt, True)


def _proxy_images(m: Map, ps: Shape, pt: Shape) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(points (n_ps, 3), ok (n_ps,), confidence (n_ps,))`` per proxy-source internal
    vertex: its image on the target proxy (a surface point where the map has one)."""
    po = ps.internal_to_original
    t_orig = m.target[po]
    ok = t_orig >= 0
    t_int = pt.original_to_internal[np.maximum(t_orig, 0)]
    ok &= t_int >= 0
    points = pt.vertices[np.maximum(t_int, 0)]
    corners = m.extras.get("surface_corners")
    if corners is not None:
        c = corners[po]
        c_int = np.where(c >= 0, pt.original_to_internal[np.maximum(c, 0)], -1)
        surf = ok & (c_int >= 0).all(axis=1)
        bary = m.extras["surface_bary"][po]
        points = np.where(surf[:, None], np.einsum("nc,ncd->nd", bary, pt.vertices[np.maximum(c_int, 0)]), points)
    return points, ok, np.where(ok, m.confidence[po], 0.0)


def lift_map(m: Map, plan: PairProxies, source: Shape, target: Shape, source_on_proxy: tuple | None = None) -> Map:
    """The proxy map ``m`` (``plan.source`` -> ``plan.target``) as a map ``source`` ->
    ``target`` over their original vertices (see the module doc); ``m`` itself when nothing
    was proxied. ``source_on_proxy``: ``surface_points_near(source.vertices, plan.source)``
    when the caller already has it (several maps from one source)."""
    if not plan.proxied:
        return m
    ps, pt = plan.source, plan.target
    pts, ok, conf = _proxy_images(m, ps, pt)
    if ps is not source:
        face, bary = source_on_proxy or surface_points_near(source.vertices, ps)
        corners = ps.faces[face]
        corner_ok = ok[corners]
        conf = blend_corner_values(conf[corners], bary, corner_ok)
        pts, ok = blend_corner_points(pts[corners], bary, corner_ok, 2.0 * mean_spacing(pt))
    tick(detail="nearest vertices")
    t_int = np.full(source.n_vertices, -1, dtype=np.int64)
    t_int[ok] = cKDTree(target.vertices).query(pts[ok])[1]
    tick(detail="surface points")
    extras: dict[str, np.ndarray] = {}
    if "surface_corners" in m.extras:
        s_corners = np.full((source.n_vertices, 3), -1, dtype=np.int64)
        s_bary = np.zeros((source.n_vertices, 3))
        f_t, b_t = surface_points_near(pts[ok], target)
        s_corners[ok] = target.internal_to_original[target.faces[f_t]]
        s_bary[ok] = b_t
        extras["surface_corners"] = source.values_to_original(s_corners, fill=-1).astype(np.int64)
        extras["surface_bary"] = source.values_to_original(s_bary, fill=0.0)
    if "target_region" in m.extras:
        region_p = m.extras["target_region"][pt.internal_to_original]
        near = cKDTree(pt.vertices).query(target.vertices)[1] if pt is not target else np.arange(target.n_vertices)
        extras["target_region"] = target.values_to_original(region_p[near], fill=0).astype(np.uint8)
    meta = dict(m.meta)
    meta.update(
        {
            "resolution": plan.note(source, target),
            "proxy_vertices": {"source": ps.n_vertices, "target": pt.n_vertices},
            "n_source": source.n_original,
            "n_target": target.n_original,
        }
    )
    out = Map(
        source.vertex_map_to_original(t_int, target),
        source.values_to_original(np.where(ok, conf, 0.0), fill=0.0),
        source.name,
        target.name,
        meta,
    )
    out.extras = extras
    return out
