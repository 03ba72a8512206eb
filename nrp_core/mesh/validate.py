"""Check and repair user meshes; one clear :class:`NRPInputError` per unfixable problem.

Repairs (each recorded in ``Shape.warnings``, and each keeping the index map back to
the user's vertices): polygon faces are fan-triangulated, exact duplicate vertices
merged, faces with repeated corners or zero area dropped, duplicate faces dropped,
unreferenced vertices dropped, triangles that wind against their neighbours flipped. Non-manifold edges and several connected components
are reported, not fatal: the Laplacian falls back to a robust (tufted, intrinsic
Delaunay) operator, and each method decides how to treat components.
"""

from __future__ import annotations

import os

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from nrp_core.errors import NRPInputError
from nrp_core.mesh.orientation import orientation_flips, same_direction_edges
from nrp_core.mesh.rows import unique_id_rows, unique_rows_bitwise
from nrp_core.mesh.shape import Shape

#: Largest accepted mesh, in vertices: large pairs are matched on proxies, and above two
#: million vertices the meshes, their decimation and the lift no longer fit a workstation's
#: memory and an interactive wait. Decimate first.
MAX_VERTICES = 2_000_000

#: Largest accepted number of triangles (after fan triangulation; a file's own face count
#: is checked against it before parsing). Four million faces (about two million vertices):
#: large meshes are matched on bounded-size proxies (:mod:`nrp_core.fmaps.multires`), so
#: what grows with the mesh is its own arrays, the decimation and the lift, a few hundred
#: bytes per vertex. Decimate first, or pass ``max_faces`` (``$NRP_MAX_FACES`` for the CLI).
MAX_FACES = 4_000_000

#: Most triangles per vertex a mesh may have (counted when it has more than
#: :data:`FACES_PER_VERTEX_FROM` triangles). A surface has about two per vertex (Euler's formula),
#: a non-manifold one a few more; far more means overlapping, repeated or random faces, a
#: corrupt file, whose adjacency would fill the memory long before matching meant anything.
MAX_FACES_PER_VERTEX = 8
FACES_PER_VERTEX_FROM = 10_000

#: A triangle whose doubled area ``|e1 x e2|`` is below this fraction of its own longest
#: edge squared is degenerate (zero area, or collinear corners to float precision). The
#: test is per face, so it does not depend on the mesh's scale or on other faces: one far
#: vertex cannot make good faces count as zero-area.
ZERO_AREA_REL = 1e-12

#: Coordinates of larger magnitude are refused: areas are products of two coordinates and
#: their norms and the Laplacian's weights square them again (coordinate**4), which must stay
#: below float64's 1.8e308 with room to spare.
MAX_COORDINATE = 1e50

#: A mesh whose extent (largest side of its bounding box) is below this is refused: the same
#: fourth powers would underflow to 0. Scale-free otherwise: 1e-30-sized meshes work.
MIN_EXTENT = 1e-50

#: A vertex used by a face (any vertex of a point cloud) farther from the vertices' median
#: than this many times their median distance to it is a stray vertex (e.g. one coordinate
#: typed as 1e30): refused with its index, since every step downstream would be driven by it.
OUTLIER_RATIO = 1e6


def size_limits(max_vertices: int | None = None, max_faces: int | None = None) -> tuple[int, int]:
    """``(max_vertices, max_faces)``: the given values, else ``$NRP_MAX_VERTICES`` /
    ``$NRP_MAX_FACES``, else :data:`MAX_VERTICES` / :data:`MAX_FACES`."""
    out = []
    for given, env, default in (
        (max_vertices, "NRP_MAX_VERTICES", MAX_VERTICES),
        (max_faces, "NRP_MAX_FACES", MAX_FACES),
    ):
        if given is not None:
            out.append(int(given))
            continue
        raw = os.environ.get(env, "").strip().replace("_", "")
        if not raw:
            out.append(default)
            continue
        try:
            value = int(raw)
        except ValueError:
            value = 0
        if value < 1:
            raise NRPInputError(
                f"${env}='{os.environ[env]}' is not a positive whole number. Fix: set it to e.g. {default} or unset it."
            )
        out.append(value)
    return out[0], out[1]


def too_many(name: str, n: int, limit: int, what: str) -> NRPInputError:
    """The error for a mesh with ``n`` ``what`` (``"vertices"`` / ``"faces"``) above ``limit``."""
    env, arg = ("NRP_MAX_VERTICES", "max_vertices") if what == "vertices" else ("NRP_MAX_FACES", "max_faces")
    return NRPInputError(
        f"'{name}' has {n:,} {what}; the limit is {limit:,} because reading, decimating and lifting a mesh "
        f"take about 1 KB and several microseconds per vertex. Fix: decimate the mesh (Blender: Decimate "
        f"modifier) and match the decimated copies, or raise the limit (${env}, or {arg}= in Python) if "
        "this machine can take it."
    )


def check_faces_per_vertex(name: str, n_vertices: int, n_faces: int) -> None:
    """Refuse ``n_faces`` triangles on ``n_vertices`` vertices when there are more than
    :data:`MAX_FACES_PER_VERTEX` per vertex (and more than :data:`FACES_PER_VERTEX_FROM` in all)."""
    if n_faces > FACES_PER_VERTEX_FROM and n_faces > MAX_FACES_PER_VERTEX * max(n_vertices, 1):
        raise NRPInputError(
            f"'{name}' has {n_faces:,} faces on {n_vertices:,} vertices; a surface has about two faces per "
            f"vertex, and more than {MAX_FACES_PER_VERTEX} means overlapping, repeated or random faces (a "
            "corrupt or mis-exported file). Fix: re-export the mesh (Blender: Mesh > Clean Up > Merge by "
            "Distance, then Delete Loose), or check that the file is not damaged."
        )


def _count(n: int, one: str, many: str) -> str:
    return f"{n} {one if n == 1 else many}"


def _as_vertices(vertices: object, name: str) -> np.ndarray:
    try:
        v = np.asarray(vertices, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise NRPInputError(
            f"'{name}': vertex coordinates are not numbers ({exc}). Fix: pass an (n, 3) array of floats."
        ) from None
    if v.size == 0:
        raise NRPInputError(f"'{name}' is empty (no vertices). Fix: select or export a mesh that has geometry.")
    if v.ndim != 2 or v.shape[1] != 3:
        raise NRPInputError(
            f"'{name}': vertices have shape {v.shape}; nrp needs (n, 3) 3-D points. Fix: pass x, y, z per vertex."
        )
    bad = ~np.isfinite(v).all(axis=1)
    if bad.any():
        first = int(np.flatnonzero(bad)[0])
        raise NRPInputError(
            f"'{name}': {int(bad.sum())} vertices have NaN or infinite coordinates (first: vertex {first}). "
            "Fix: remove or repair those vertices (in Blender: Mesh > Clean Up) and export again."
        )
    huge = (np.abs(v) > MAX_COORDINATE).any(axis=1)
    if huge.any():
        first = int(np.flatnonzero(huge)[0])
        raise NRPInputError(
            f"'{name}': {_count(int(huge.sum()), 'vertex has', 'vertices have')} coordinates beyond +-{MAX_COORDINATE:g} (first: vertex {first} "
            f"at {np.abs(v[first]).max():.3g}), where areas overflow. Fix: rescale the mesh to ordinary units "
            "(e.g. metres) and export again, or remove the stray vertices."
        )
    return v


def _check_extent(v: np.ndarray, f: np.ndarray, name: str) -> None:
    """Refuse a mesh too small for float64 areas, or one whose used vertices include a far stray.

    ``v`` (n, 3) float64 original vertices, ``f`` (m, 3) int64 triangles (empty: point cloud).
    """
    if f.shape[0]:
        mask = np.zeros(v.shape[0], dtype=bool)
        mask[f.ravel()] = True
        ids = np.flatnonzero(mask)
    else:
        ids = np.arange(v.shape[0])
    used = v[ids]
    extent = float((used.max(axis=0) - used.min(axis=0)).max())  # no squares: they underflow
    if 0.0 < extent < MIN_EXTENT:
        raise NRPInputError(
            f"'{name}' is {extent:.3g} across, below {MIN_EXTENT:g}, where areas underflow to 0. "
            "Fix: rescale the mesh (e.g. by 1e6) and export again."
        )
    if used.shape[0] < 3:
        return
    centre = np.median(used, axis=0)
    d = np.linalg.norm(used - centre, axis=1)
    typical = float(np.median(d))
    if typical <= 0.0:
        nz = d[d > 0]
        typical = float(nz.min()) if nz.size else 0.0
    if typical <= 0.0:
        return
    far = d > OUTLIER_RATIO * typical
    if far.any():
        worst = int(ids[far][int(np.argmax(d[far]))])
        raise NRPInputError(
            f"'{name}': {_count(int(far.sum()), 'vertex lies', 'vertices lie')} more than {OUTLIER_RATIO:g} times the typical distance "
            f"({typical:.3g}) from the mesh's centre (vertex {worst} at {float(d[far].max()):.3g}): "
            f"{'a stray vertex' if far.sum() == 1 else 'stray vertices'}, not part of the surface. Fix: delete them (Blender: select the vertex in Edit Mode, X) or correct "
            "their coordinates, and export again."
        )


def _polygons(faces: object, name: str) -> tuple[np.ndarray, np.ndarray]:
    """Any face input as flat polygons: ``corner_verts (c,) int64`` and ``sizes (p,) int64``."""
    if (
        isinstance(faces, tuple)
        and len(faces) == 2
        and not np.isscalar(faces[0])
        and np.ndim(faces[1]) == 1
        and np.ndim(faces[0]) == 1
    ):
        corner_verts, sizes = (np.asarray(x) for x in faces)
    elif isinstance(faces, np.ndarray) and faces.dtype != object and faces.ndim == 2:
        corner_verts = faces.reshape(-1)
        sizes = np.full(faces.shape[0], faces.shape[1], dtype=np.int64)
    else:
        rows = [np.asarray(r).reshape(-1) for r in faces]  # ragged polygons
        sizes = np.fromiter((len(r) for r in rows), dtype=np.int64, count=len(rows))
        corner_verts = np.concatenate(rows) if rows else np.zeros(0, dtype=np.int64)
    if corner_verts.size and not np.issubdtype(corner_verts.dtype, np.integer):
        cv = corner_verts.astype(np.float64)
        if not np.all(np.isfinite(cv)) or not np.all(cv == np.round(cv)):
            raise NRPInputError(
                f"'{name}': face indices are not whole numbers. Fix: faces must list integer vertex indices."
            )
    sizes = sizes.astype(np.int64)
    if sizes.sum() != corner_verts.size:
        raise NRPInputError(
            f"'{name}': face sizes add up to {int(sizes.sum())} corners but {corner_verts.size} are given. Fix: pass consistent polygons."
        )
    if sizes.size and sizes.min() < 3:
        raise NRPInputError(
            f"'{name}': a face has {int(sizes.min())} corners; nrp needs polygons of 3 or more. Fix: remove loose edges and points."
        )
    return corner_verts.astype(np.int64), sizes


def _triangulate(faces: object, name: str) -> tuple[np.ndarray, np.ndarray, int]:
    """Fan-triangulate polygons, vectorised.

    Returns ``(tris (m, 3) int64 vertex ids, corners (m, 3) int64 flat corner ids, n_polygons)``
    where a flat corner id indexes the polygons' corners in input order (Blender's loops).
    """
    corner_verts, sizes = _polygons(faces, name)
    starts = np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(np.int64)
    n_tri = sizes - 2
    tri_poly = np.repeat(np.arange(sizes.size), n_tri)
    offsets = np.concatenate([[0], np.cumsum(n_tri)[:-1]]).astype(np.int64)
    j = np.arange(tri_poly.size) - offsets[tri_poly] + 1  # 1 .. k-2 within each polygon
    c0 = starts[tri_poly]
    corners = np.stack([c0, c0 + j, c0 + j + 1], axis=1)
    return corner_verts[corners], corners, int((sizes > 3).sum())


def _oriented(v: np.ndarray, f: np.ndarray, corners: np.ndarray, warnings: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """``f (m, 3)`` and its ``corners (m, 3)`` with the triangles that wind against their
    neighbours flipped (the orientation of the larger area kept in each patch), the repair
    noted in ``warnings``."""
    area = 0.5 * np.linalg.norm(np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]), axis=1)
    flip, non_orientable = orientation_flips(f, v.shape[0], area)
    if flip.any():
        warnings.append(f"flipped {int(flip.sum())} faces that wound against their neighbours")
        f, corners = f.copy(), corners.copy()
        f[flip] = f[flip][:, [0, 2, 1]]
        corners[flip] = corners[flip][:, [0, 2, 1]]
    if non_orientable.any():
        seam = int(same_direction_edges(f, v.shape[0]).sum())
        warnings.append(f"{seam} faces on the seam of a non-orientable patch (no consistent outside there)")
    return f, corners


def make_shape(
    vertices: object,
    faces: object | None = None,
    name: str = "shape",
    *,
    max_vertices: int | None = None,
    max_faces: int | None = None,
) -> Shape:
    """Validate and repair a mesh given as arrays.

    Parameters
    ----------
    vertices : array-like ``(n, 3)`` float, model units.
    faces : array-like ``(m, k)`` int (k >= 3), a list of polygons, or a tuple
        ``(corner_verts (c,), face_sizes (p,))`` of flat polygons (Blender's
        ``corner_vert`` / ``loop_total``); ``None`` or empty for a point cloud.
    name : used in messages.
    max_vertices, max_faces : the size limits (default: :func:`size_limits`, i.e.
        ``$NRP_MAX_VERTICES`` / ``$NRP_MAX_FACES`` or :data:`MAX_VERTICES` / :data:`MAX_FACES`).
        Coordinates beyond :data:`MAX_COORDINATE`, an extent below :data:`MIN_EXTENT` and
        stray far vertices (:data:`OUTLIER_RATIO`) are refused.

    Returns
    -------
    Shape, whose ``original_to_internal`` maps the given vertex order to the repaired one.
    """
    max_vertices, max_faces = size_limits(max_vertices, max_faces)
    v = _as_vertices(vertices, name)
    n_orig = v.shape[0]
    if n_orig > max_vertices:
        raise too_many(name, n_orig, max_vertices, "vertices")
    warnings: list[str] = []
    if faces is None or (hasattr(faces, "__len__") and len(faces) == 0):
        f = np.zeros((0, 3), dtype=np.int64)
        corners = np.zeros((0, 3), dtype=np.int64)
    else:
        f, corners, n_poly = _triangulate(faces, name)
        if f.shape[0] > max_faces:
            raise too_many(name, f.shape[0], max_faces, "faces")
        check_faces_per_vertex(name, n_orig, f.shape[0])
        if n_poly:
            warnings.append(f"triangulated {n_poly} polygon faces")
        if f.size and (f.min() < 0 or f.max() >= n_orig):
            bad = int(((f < 0) | (f >= n_orig)).any(axis=1).sum())
            raise NRPInputError(
                f"'{name}': {bad} faces index vertices that do not exist (indices must be in 0..{n_orig - 1}, "
                f"found {int(f.min())}..{int(f.max())}). Fix: the file is inconsistent; re-export it, "
                "and note OBJ/OFF indices must match the vertex list."
            )
    _check_extent(v, f, name)

    # Merge exact duplicates, keeping first-occurrence order (no repairs: identity map).
    first_idx, inverse = unique_rows_bitwise(v)
    order = np.argsort(first_idx, kind="stable")
    rank = np.empty_like(order)
    rank[order] = np.arange(order.size)
    orig_to_int = rank[inverse].astype(np.int64)
    int_to_orig = first_idx[order].astype(np.int64)
    n_dup = n_orig - int_to_orig.size
    if n_dup:
        warnings.append(f"merged {n_dup} duplicate vertices")
    v = v[int_to_orig]

    if f.shape[0]:
        f = orig_to_int[f]
        repeated = (f[:, 0] == f[:, 1]) | (f[:, 1] == f[:, 2]) | (f[:, 0] == f[:, 2])
        e1, e2 = v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]
        area2 = np.linalg.norm(np.cross(e1, e2), axis=1)
        longest2 = np.maximum(
            np.maximum(np.einsum("ij,ij->i", e1, e1), np.einsum("ij,ij->i", e2, e2)),
            np.einsum("ij,ij->i", e2 - e1, e2 - e1),
        )
        zero = ~repeated & (area2 <= ZERO_AREA_REL * longest2)
        drop = repeated | zero
        if drop.any():
            warnings.append(
                f"dropped {int(drop.sum())} degenerate faces ({int(repeated.sum())} with repeated corners, {int(zero.sum())} of zero area)"
            )
            f = f[~drop]
            corners = corners[~drop]
        if f.shape[0] == 0:
            raise NRPInputError(
                f"'{name}': every face is degenerate (zero area or repeated corners). "
                "Fix: the mesh has no usable surface; check the export, or pass it as a point cloud without faces."
            )
        _, uniq = unique_id_rows(np.sort(f, axis=1), v.shape[0], return_index=True)
        if uniq.size < f.shape[0]:
            warnings.append(f"dropped {f.shape[0] - uniq.size} duplicate faces")
            keep_faces = np.sort(uniq)
            f = f[keep_faces]
            corners = corners[keep_faces]
        used = np.zeros(v.shape[0], dtype=bool)
        used[f.ravel()] = True
        if not used.all():
            warnings.append(f"dropped {int((~used).sum())} vertices that no face uses (they map to -1)")
            new_index = np.cumsum(used) - 1
            f = new_index[f]
            orig_to_int = np.where(used[orig_to_int], new_index[orig_to_int], -1)
            int_to_orig = int_to_orig[used]
            v = v[used]

    if f.shape[0]:
        f, corners = _oriented(v, f, corners, warnings)

    nm = 0
    labels = None
    if f.shape[0]:
        e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
        e.sort(axis=1)
        _, counts = unique_id_rows(e, v.shape[0], return_counts=True)
        nm = int((counts > 2).sum())
        if nm:
            warnings.append(f"{nm} non-manifold edges (shared by more than two faces): using a robust Laplacian")
        n = v.shape[0]
        adj = sp.coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n))
        n_comp, labels = connected_components(adj, directed=False)
        labels = labels.astype(np.int64)
        if n_comp > 1:
            sizes = np.bincount(labels)
            warnings.append(f"{n_comp} disconnected components (sizes {sorted(sizes.tolist(), reverse=True)[:8]})")
        if not np.isfinite(v).all() or float(np.linalg.norm(v.max(0) - v.min(0))) == 0.0:
            raise NRPInputError(f"'{name}': all vertices coincide. Fix: the mesh has no extent; check its scale.")
    else:
        warnings.append("no faces: a point cloud (matching, parts, puzzles and predictions need a surface)")

    return Shape(
        vertices=np.ascontiguousarray(v),
        faces=np.ascontiguousarray(f.astype(np.int64)),
        face_corners=np.ascontiguousarray(corners.astype(np.int64)),
        internal_to_original=int_to_orig,
        original_to_internal=orig_to_int,
        name=name,
        warnings=warnings,
        component_labels=labels,
        non_manifold_edges=nm,
    )
