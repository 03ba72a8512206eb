"""How each point moved between matched shapes, and whether it stayed within tolerance.

Given a map SOURCE -> TARGET (one target vertex per source vertex, -1 none), the
displacement of source vertex x is ``target[map[x]] - align(source[x])`` after an
optional best alignment of the matched points (``none``, ``rigid`` or ``similarity``,
fitted robustly so that local changes do not tilt it). Local stretch comes from a
least-squares fit, per source vertex, of the local map that takes the offsets of its
neighbours (every vertex within ceil(``stretch_radius`` x sqrt(area) / mean edge length)
edge rings) to their displaced offsets: a linear part J (3 x 2) on the tangent-plane
coordinates u, a term on the offset's height over the tangent plane (so a rigid motion of
a curved patch is fitted exactly) and, by default, quadratic terms in u (bending and
curvature). J's singular values s1 >= s2 give the
principal stretches, ``s1*s2 - 1`` the area change, and the mean of
``|(|J u|/|u|) - 1|`` over the neighbours the relative edge-length change. Fitting over
a neighbourhood averages out the one-vertex snapping of vertex-to-vertex maps.

All per-vertex outputs are on the SOURCE's original vertex order, NaN where the map
has no counterpart (or the vertex was dropped by repairs).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np

from nrp_core.align import Alignment, robust_alignment
from nrp_core.errors import NRPInputError
from nrp_core.maps import Map, map_to_internal
from nrp_core.mesh.neighbourhoods import ring_pairs
from nrp_core.mesh.shape import Shape


@dataclass
class DeformationReport:
    """Per-vertex fields ``(n_source_original, ...)`` float64 (NaN = unmatched) and summaries."""

    displacement: np.ndarray  # (n, 3) model units
    magnitude: np.ndarray  # (n,) model units
    normal_displacement: np.ndarray  # (n,) signed, along the aligned source normal
    stretch: np.ndarray  # (n,) max |s_i - 1|
    area_change: np.ndarray  # (n,) s1*s2 - 1
    edge_change: np.ndarray  # (n,) mean relative edge-length change
    alignment: Alignment
    summary: dict[str, Any]
    regions: dict[str, dict[str, Any]] = field(default_factory=dict)
    tolerance: dict[str, Any] | None = None

    @property
    def within_tolerance(self) -> bool:
        return self.tolerance is None or bool(self.tolerance["passed"])

    def to_json(self) -> dict[str, Any]:
        return {
            "alignment": {
                "mode": self.alignment.mode,
                "scale": self.alignment.scale,
                "matrix": self.alignment.matrix().tolist(),
            },
            "summary": self.summary,
            "regions": self.regions,
            "tolerance": self.tolerance,
        }


def _stats(values: np.ndarray) -> dict[str, float | int]:
    v = values[np.isfinite(values)]
    if v.size == 0:
        return {"count": 0}
    return {
        "count": int(v.size),
        "mean": float(v.mean()),
        "median": float(np.median(v)),
        "p95": float(np.percentile(v, 95)),
        "max": float(v.max()),
        "rms": float(np.sqrt(np.mean(v**2))),
    }


def _tangent_bases(normals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit tangents ``(n, 3)`` orthogonal to each normal."""
    helper = np.where(np.abs(normals[:, [0]]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    t1 = np.cross(normals, helper)
    t1 /= np.maximum(np.linalg.norm(t1, axis=1, keepdims=True), 1e-300)
    t2 = np.cross(normals, t1)
    return t1, t2


def local_stretch(
    src: np.ndarray,
    dst: np.ndarray,
    normals: np.ndarray,
    edges: np.ndarray,
    rings: int,
    valid: np.ndarray,
    min_neighbors: int = 6,
    free_scale: bool = False,
    order: int = 1,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """Per-vertex (stretch, area_change, edge_change), each ``(n,)``; NaN where not estimable; and the scale.

    ``src``/``dst``: ``(n, 3)`` positions before/after (dst finite where ``valid``);
    ``normals``: ``(n, 3)`` source normals; the neighbourhood of a vertex is every vertex
    within ``rings`` edges of it in ``edges`` ``(e, 2)`` (geodesically local, so limbs
    that touch in space do not mix). ``free_scale``: measure stretch relative to the
    uniform scale ``c`` that best explains the local Jacobians (the median of
    ``sqrt(s1 * s2)``), not relative to 1; the returned float is ``c`` (1.0 otherwise).
    """
    n = len(src)
    out = np.full((3, n), np.nan)
    if valid.sum() < min_neighbors:
        return out[0], out[1], out[2], 1.0
    a, b = ring_pairs(edges, n, rings)
    keep = valid[a] & valid[b]
    a, b = a[keep], b[keep]
    if a.size == 0:
        return out[0], out[1], out[2], 1.0
    t1, t2 = _tangent_bases(normals)
    off_s = src[b] - src[a]
    off_d = dst[b] - dst[a]
    u = np.stack([np.einsum("ij,ij->i", off_s, t1[a]), np.einsum("ij,ij->i", off_s, t2[a])], axis=1)  # (p, 2)
    # Per centre, least squares dst_offset ~ X phi with phi = (u1, u2, w) (order 1; w = the
    # offset's height over the tangent plane, so a similarity of a curved patch is exact) or
    # (u1, u2, w, u1^2/2, u1 u2, u2^2/2) (order 2: bending goes into the quadratic terms, so
    # a wider neighbourhood averages more noise without reading it as stretch).
    # J = the linear part X[:, :, :2]. Normal equations accumulated by bincount.
    w = np.einsum("ij,ij->i", off_s, normals[a])  # the source offset's height over the tangent plane
    basis = (
        np.column_stack([u, w])
        if order == 1
        else np.column_stack([u, w, 0.5 * u[:, 0] ** 2, u[:, 0] * u[:, 1], 0.5 * u[:, 1] ** 2])
    )
    q = basis.shape[1]
    G = np.zeros((n, q, q))
    R = np.zeros((n, 3, q))
    for i in range(q):
        for j in range(i, q):
            G[:, i, j] = G[:, j, i] = np.bincount(a, weights=basis[:, i] * basis[:, j], minlength=n)
        for d in range(3):
            R[:, d, i] = np.bincount(a, weights=off_d[:, d] * basis[:, i], minlength=n)
    counts = np.bincount(a, minlength=n)
    det2 = G[:, 0, 0] * G[:, 1, 1] - G[:, 0, 1] ** 2
    size = (G[:, 0, 0] + G[:, 1, 1]) ** 2
    ok = valid & (counts >= max(min_neighbors, 2 * q)) & (det2 > 1e-6 * np.maximum(size, 1e-300))
    J = np.zeros((n, 3, 2))
    if ok.any():
        Gk = G[ok]
        # a tiny ridge, relative to each term's own scale (the height and quadratic columns are
        # O(h^2) smaller than u's) plus a floor: well-posed where a term vanishes (flat patch)
        diag = np.einsum("kii->ki", Gk)
        Gk = Gk + (1e-9 * diag + 1e-12 * diag.sum(axis=1, keepdims=True))[:, :, None] * np.eye(q)
        X = np.linalg.solve(Gk, np.transpose(R[ok], (0, 2, 1)))  # (k, q, 3)
        J[ok] = np.transpose(X[:, :2, :], (0, 2, 1))
    sv = np.linalg.svd(J[ok], compute_uv=False)  # (k, 2), descending
    scale = float(np.median(np.sqrt(np.abs(sv[:, 0] * sv[:, 1])))) if free_scale and sv.size else 1.0
    if not np.isfinite(scale) or scale <= 0:
        scale = 1.0
    J = J / scale
    sv = sv / scale
    out[0, ok] = np.max(np.abs(sv - 1.0), axis=1)
    out[1, ok] = sv[:, 0] * sv[:, 1] - 1.0
    ju = np.einsum("pij,pj->pi", J[a], u)
    ratio = np.linalg.norm(ju, axis=1) / np.maximum(np.linalg.norm(u, axis=1), 1e-300)
    edge = np.bincount(a, weights=np.abs(ratio - 1.0), minlength=n) / np.maximum(counts, 1)
    out[2, ok] = edge[ok]
    return out[0], out[1], out[2], scale


def _region_table(
    report_fields: Mapping[str, np.ndarray], regions: Mapping[str, np.ndarray]
) -> dict[str, dict[str, Any]]:
    table = {}
    for name, idx in regions.items():
        table[str(name)] = {key: _stats(vals[idx]) for key, vals in report_fields.items()}
    return table


def deformation_report(
    source: Shape,
    target: Shape,
    vertex_map: Map | np.ndarray,
    *,
    align: str = "rigid",
    tolerance: float | None = None,
    critical: np.ndarray | None = None,
    regions: Mapping[str, np.ndarray] | np.ndarray | None = None,
    stretch_radius: float = 0.08,
    stretch_order: int = 2,
    worst: int = 10,
) -> DeformationReport:
    """Displacement, stretch and tolerance verdict of ``source`` deformed into ``target``.

    Parameters
    ----------
    vertex_map : a :class:`Map` or ``(n_source_original,) int64`` target original vertex per
        source original vertex (-1 none), as ``nrp match SOURCE TARGET`` writes it.
    align : ``none`` | ``rigid`` | ``similarity``; fitted on matched vertices, weighted by
        the map's confidence, re-fitted without outliers.
    tolerance : allowed displacement magnitude (model units); ``None`` = no verdict.
    critical : source original vertex indices that must stay within tolerance (default:
        all matched vertices). An unmatched critical vertex fails (it cannot be verified).
    regions : ``{name: original indices}`` or ``(n_source_original,) int`` labels (-1 none),
        summarised separately (e.g. per part id).
    stretch_radius : neighbourhood size for stretch, relative to sqrt(source area), as edge rings.
    stretch_order : 1 = local linear fit, 2 = linear plus quadratic terms (default: wider
        neighbourhoods average the snapping noise of vertex maps without reading bending as stretch).
    """
    source.require_faces("a deformation report")
    target.require_faces("a deformation report")
    if not (np.isfinite(stretch_radius) and 0 < stretch_radius <= 1):
        raise NRPInputError(
            f"stretch_radius must lie in (0, 1] (a fraction of sqrt(area)), got {stretch_radius}. Fix: use e.g. 0.08."
        )
    if tolerance is not None and not (np.isfinite(tolerance) and tolerance >= 0):
        raise NRPInputError(
            f"tolerance must be a finite number >= 0, got {tolerance}. Fix: pass the allowed displacement in model units."
        )
    t_int = map_to_internal(
        vertex_map,
        source,
        target,
        "pass the map written by 'nrp match SOURCE TARGET' for these two files, in that order.",
    )
    conf_orig = vertex_map.confidence.astype(np.float64) if isinstance(vertex_map, Map) else np.ones(source.n_original)
    valid = t_int >= 0
    if valid.sum() < 3:
        raise NRPInputError("the map matches fewer than 3 vertices. Fix: check the map; nothing can be measured.")
    conf = conf_orig[source.internal_to_original]
    src = source.vertices
    dst = np.full_like(src, np.nan)
    dst[valid] = target.vertices[t_int[valid]]
    al = robust_alignment(src[valid], dst[valid], align, weights=np.maximum(conf[valid], 1e-6))
    src_al = al.apply(src)
    normals = source.vertex_normals @ al.rotation.T
    disp = dst - src_al
    mag = np.linalg.norm(disp, axis=1)
    ndisp = np.einsum("ij,ij->i", disp, normals)
    mean_edge = float(np.linalg.norm(src[source.edges[:, 0]] - src[source.edges[:, 1]], axis=1).mean())
    rings = int(np.clip(np.ceil(stretch_radius * source.sqrt_area / mean_edge), 1, 12))
    # Stretch is rotation-free (singular values); with "similarity" the uniform scale it is
    # measured against is the one the local Jacobians agree on, not the positional fit's:
    # when limbs articulate, a least-squares similarity shrinks its scale below the area ratio's,
    # which would show as a uniform stretch everywhere.
    stretch, area_change, edge_change, metric_scale = local_stretch(
        src_al,
        np.where(valid[:, None], dst, 0.0),
        normals,
        source.edges,
        rings,
        valid,
        free_scale=(al.mode == "similarity"),
        order=stretch_order,
    )

    fields_int = {
        "magnitude": mag,
        "normal_displacement": ndisp,
        "stretch": stretch,
        "area_change": area_change,
        "edge_change": edge_change,
    }
    fields = {k: source.values_to_original(v) for k, v in fields_int.items()}
    disp_o = source.values_to_original(disp)

    summary: dict[str, Any] = {
        "source": source.name,
        "target": target.name,
        "matched_fraction": float(np.isfinite(fields["magnitude"]).mean()),
        "sqrt_area_source": source.sqrt_area,
        "stretch_scale": metric_scale * al.scale,  # uniform scale stretch is measured against
        **{k: _stats(v) for k, v in fields.items()},
    }
    region_map: dict[str, np.ndarray] = {}
    if regions is not None:
        if isinstance(regions, np.ndarray) and regions.ndim == 1 and regions.shape == (source.n_original,):
            for lab in np.unique(regions[regions >= 0]):
                region_map[f"part_{int(lab)}"] = np.flatnonzero(regions == lab)
        elif isinstance(regions, Mapping):
            region_map = {k: np.asarray(v, dtype=np.int64) for k, v in regions.items()}
        else:
            raise NRPInputError(
                "regions must be per-vertex integer labels or a {name: indices} mapping. Fix: pass one of those."
            )
    verdict = None
    if tolerance is not None:
        if not np.isfinite(tolerance) or tolerance < 0:
            raise NRPInputError(
                f"tolerance {tolerance} is not a non-negative number. Fix: give it in model units, e.g. 0.5."
            )
        if critical is None:
            crit = np.flatnonzero(np.isfinite(fields["magnitude"]))
            label = "all matched vertices"
        else:
            crit = np.unique(np.asarray(critical, dtype=np.int64).reshape(-1))
            if crit.size and (crit.min() < 0 or crit.max() >= source.n_original):
                raise NRPInputError(
                    f"critical vertex ids must lie in 0..{source.n_original - 1}. Fix: check the critical list."
                )
            label = f"{crit.size} critical vertices"
            region_map.setdefault("critical", crit)
        m = fields["magnitude"][crit]
        fails = ~(m <= tolerance)  # NaN (unmatched) fails
        order = np.argsort(-np.nan_to_num(m, nan=np.inf))[: max(worst, 0)]
        verdict = {
            "tolerance": float(tolerance),
            "checked": label,
            "passed": bool(not fails.any()),
            "n_checked": int(crit.size),
            "n_failed": int(fails.sum()),
            "n_unmatched": int(np.isnan(m).sum()),
            "worst": [
                {"vertex": int(crit[i]), "magnitude": (None if np.isnan(m[i]) else float(m[i]))}
                for i in order
                if fails[i]
            ],
        }
    region_table = _region_table(fields, region_map) if region_map else {}
    return DeformationReport(
        disp_o,
        fields["magnitude"],
        fields["normal_displacement"],
        fields["stretch"],
        fields["area_change"],
        fields["edge_change"],
        al,
        summary,
        region_table,
        verdict,
    )
