"""The long computations of the Blender add-on, as plain functions of arrays.

Each takes meshes as ``(name, vertices (n, 3) float64, triangles (m, 3) int64)`` tuples and
returns a dict of numpy arrays and :class:`nrp_core.maps.Map` objects, so the same call can
run in a worker thread or, pickled, in a child process (:mod:`nrp_core.process_job`), where
the add-on package itself cannot be imported. ``progress(fraction, message)`` may raise to
stop the computation. ``cache`` is the per-shape disk cache of the call: a
:class:`nrp_core.cache.DiskCache` (picklable; e.g. ``DiskCache(folder, max_bytes=limit)``), a
folder, False for none, or None for ``$NRP_CACHE_DIR`` or the per-user cache; it is passed
down as an argument, no environment variable or context is needed.
"""

from __future__ import annotations

import time
from typing import Any, Callable, Sequence

import numpy as np

from nrp_core import puzzle
from nrp_core.maps import Map, fill_inverse_holes, inverse_vertex_map
from nrp_core.match import match_shapes
from nrp_core.mesh import make_shape
from nrp_core.palette import region_colors
from nrp_core.parts import find_parts

ProgressFn = Callable[[float, str], None]
MeshTuple = tuple  # (name: str, vertices: (n, 3) float64, triangles: (m, 3) int64)


def _shape(mesh: MeshTuple):
    name, V, F = mesh
    return make_shape(V, F, name=name)


def sub_progress(progress: ProgressFn, i: int, n: int, label: str) -> ProgressFn:
    """``progress`` for item ``i`` of ``n``: its fraction scaled into the item's share, its message labelled."""

    def report(fraction: float, message: str) -> None:
        progress((i + min(max(float(fraction), 0.0), 1.0)) / n, f"{label}: {message}")

    return report


def reference_side(m: Map, n_reference: int, triangles: np.ndarray) -> dict[str, np.ndarray]:
    """What the reference of a match shows: ``inverse`` (n,) int64, the source vertex of each
    reference vertex (-1 none; :func:`nrp_core.maps.inverse_vertex_map` with its holes closed
    by :func:`nrp_core.maps.fill_inverse_holes`), ``confidence`` (n,) float32, and ``part``
    (n,) int64: 0 where the source covers the reference (a partial match's target region,
    else where ``inverse`` is set), -1 elsewhere."""
    inv, conf = inverse_vertex_map(np.asarray(m.target, np.int64), np.asarray(m.confidence, np.float32), n_reference)
    region = (getattr(m, "extras", None) or {}).get("target_region")
    covered = np.asarray(region) > 0 if region is not None and np.shape(region) == (n_reference,) else None
    inv, conf = fill_inverse_holes(inv, conf, triangles, allowed=covered)
    part = np.where((inv >= 0) if covered is None else covered, 0, -1).astype(np.int64)
    return {"inverse": inv, "confidence": conf.astype(np.float32), "part": part}


def match_onto(
    reference: MeshTuple, sources: Sequence[MeshTuple], mode: str, progress: ProgressFn, *, cache: Any = None
) -> dict[str, Any]:
    """Match every source onto the reference.

    Returns ``maps`` ({source name: Map}), ``seconds``, and what the reference shows, computed
    here so the add-on's main thread only writes it: ``reference_colors`` ((n, 4) float32,
    :func:`nrp_core.palette.region_colors`) and ``reference_side`` (:func:`reference_side` of
    the first source's map).
    """
    t0 = time.perf_counter()
    progress(0.0, f"checking {reference[0]}")
    ref = _shape(reference)
    maps = {}
    for i, src in enumerate(sources):
        progress(i / len(sources), f"checking {src[0]}")
        shape = _shape(src)
        report = sub_progress(progress, i, len(sources), f"{shape.name} -> {ref.name}")
        maps[shape.name] = match_shapes(shape, ref, mode=mode, progress=report, cache=cache)
    progress(1.0, "colours")
    _, V, F = reference
    out = {"maps": maps, "reference_colors": region_colors(V, F)}
    if maps:
        out["reference_side"] = reference_side(next(iter(maps.values())), len(V), F)
    progress(1.0, "done")
    out["seconds"] = time.perf_counter() - t0
    return out


def find_parts_in(
    query: MeshTuple, targets: Sequence[MeshTuple], k: int | None, progress: ProgressFn, *, cache: Any = None
) -> dict[str, Any]:
    """The parts of the targets (one scene) like the query, best first.

    Returns ``maps`` (K, n_query) int64 target vertex per query vertex (-1 none, in target
    ``target_index[k]``'s numbering), ``target_index`` (K,) int64, ``confidence`` (K, n_query)
    float32 in [0, 1], ``scores`` (K,) float64, ``query_colors`` ((n_query, 4) float32,
    :func:`nrp_core.palette.region_colors`), per target (a list, one ``(n_target,) int64`` array
    each) ``labels`` (the part whose whole region holds the vertex, -1 none) and ``inverse``
    (that part's query vertex, -1 none), ``notes`` (list of str) and ``seconds``.
    """
    t0 = time.perf_counter()
    progress(0.0, f"checking {query[0]}")
    q = _shape(query)
    scene = []
    for t in targets:
        progress(0.0, f"checking {t[0]}")
        scene.append(_shape(t))
    res = find_parts(q, scene if len(scene) > 1 else scene[0], k=(k or None), progress=progress, cache=cache)
    progress(1.0, "colours")
    query_colors = region_colors(query[1], query[2])
    maps = np.asarray(res.maps, dtype=np.int64).reshape(-1, q.n_original)  # per original query vertex
    progress(1.0, "done")
    return {
        "maps": maps,
        "target_index": np.asarray(res.target_index, dtype=np.int64).reshape(-1),
        "confidence": np.asarray(res.confidence, dtype=np.float32).reshape(maps.shape),
        "query_colors": query_colors,
        "scores": np.asarray(res.scores, dtype=np.float64).reshape(-1),
        "labels": [res.mesh_labels(i)[0] for i in range(len(scene))],
        "inverse": [res.mesh_labels(i)[1] for i in range(len(scene))],
        "notes": [res.info["resolution"]] if "resolution" in res.info else [],
        "seconds": time.perf_counter() - t0,
    }


def solve_puzzle_of(pieces: Sequence[MeshTuple], progress: ProgressFn, *, cache: Any = None) -> dict[str, Any]:
    """A puzzle of the pieces: ``labels`` (one (n_i,) int64 array per piece, -1 none),
    ``pairs`` ({(i, j): Map piece i -> piece j}), ``resolution`` (what was solved at which
    size, one line) and ``seconds``."""
    t0 = time.perf_counter()
    shapes = []
    for p in pieces:
        progress(0.0, f"checking {p[0]}")
        shapes.append(_shape(p))
    res = puzzle.solve_puzzle(shapes, progress=progress, cache=cache)
    progress(1.0, "done")
    return {
        "labels": [np.asarray(x, np.int64) for x in res.labels],
        "pairs": dict(res.pairs),
        "resolution": res.meta.get("resolution", "solved at full resolution"),
        "seconds": time.perf_counter() - t0,
    }
