""":func:`solve_puzzle`: pairwise partial maps -> overlaps -> extra pieces -> virtual template -> maps."""

from __future__ import annotations

import time
from typing import Any, Callable, Mapping

import numpy as np

from nrp_core.cache import using_cache
from nrp_core.errors import NRPInputError
from nrp_core.limits import require_min_vertices
from nrp_core.maps import Map, inverse_vertex_map
from nrp_core.memory import without_hugepage_advice
from nrp_core.mesh.shape import Shape
from nrp_core.progress import reports_progress
from nrp_core.puzzle.labels import grow_labels, maps_from_labels
from nrp_core.puzzle.pairwise import PairMap, consistent_pair, partial_maps
from nrp_core.puzzle.params import PuzzleParams
from nrp_core.puzzle.resolution import lift_puzzle, plan_pieces
from nrp_core.puzzle.result import PuzzleResult

ProgressFn = Callable[[float, str], None]


def _check(pieces: list[Shape]) -> None:
    if len(pieces) < 2:
        raise NRPInputError(f"a puzzle needs at least 2 pieces, got {len(pieces)}. Fix: pass two or more meshes.")
    for p in pieces:
        p.require_faces("puzzle solving")
        require_min_vertices(p, "the puzzle", "subdivide it (Blender: Subdivide) or leave it out")


def _round_trip_share(pieces: list[Shape], pm: dict, i: int, j: int, k: int, tol: float) -> float | None:
    """Share of piece i's vertices making the trip i -> j -> k -> i through ``pm`` that return
    within ``tol * sqrt(area_i)`` (Euclidean on piece i); None when fewer than 10 make it."""
    t1 = pm[(i, j)].T
    ok = np.flatnonzero(t1 >= 0)
    t2 = pm[(j, k)].T[t1[ok]]
    t3 = np.full(ok.shape, -1, dtype=np.int64)
    t3[t2 >= 0] = pm[(k, i)].T[t2[t2 >= 0]]
    done = t3 >= 0
    if done.sum() < 10:
        return None
    V = pieces[i].vertices
    d = np.linalg.norm(V[ok[done]] - V[t3[done]], axis=1) / max(pieces[i].sqrt_area, 1e-300)
    return float(np.mean(d < tol))


def triangle_consistency(
    pieces: list[Shape], pm: dict, W: np.ndarray, *, tol: float
) -> dict[tuple[int, int, int], float]:
    """``{(i, j, k): share}`` for every triangle of linked pieces (``W > 0`` on its three
    edges, i < j < k): the best over its rotations and directions of :func:`_round_trip_share`.
    Triangles that no trip crosses are absent."""
    N = len(pieces)
    out: dict[tuple[int, int, int], float] = {}
    for i in range(N):
        for j in range(i + 1, N):
            for k in range(j + 1, N):
                if W[i, j] <= 0 or W[j, k] <= 0 or W[i, k] <= 0:
                    continue
                shares = [
                    _round_trip_share(pieces, pm, a, b, c, tol)
                    for a, b, c in ((i, j, k), (j, k, i), (k, i, j), (i, k, j), (k, j, i), (j, i, k))
                ]
                shares = [x for x in shares if x is not None]
                if shares:
                    out[(i, j, k)] = max(shares)
    return out


@without_hugepage_advice
@reports_progress
def solve_puzzle(
    pieces: list[Shape],
    params: PuzzleParams | Mapping[str, Any] | None = None,
    *,
    progress: ProgressFn | None = None,
    cache: Any = None,
    **options: Any,
) -> PuzzleResult:
    """Solve a template-free non-rigid puzzle; see :mod:`nrp_core.puzzle` for the contract.

    ``params``: None (defaults), a :class:`~nrp_core.puzzle.params.PuzzleParams` or a mapping
    of its field names; ``options``: the same names as keywords, over ``params`` (an unknown
    name is an :class:`~nrp_core.errors.NRPInputError` naming it and the valid ones).
    ``cache``: the per-shape disk cache of the pairwise maps (eigenbases; a
    :class:`~nrp_core.cache.DiskCache`, a folder, False, or None for ``$NRP_CACHE_DIR`` or
    the per-user cache).
    """
    par = PuzzleParams.resolve(params, options)
    _check(pieces)
    report = progress or (lambda f, m: None)
    t0 = time.perf_counter()
    N = len(pieces)
    report(0.0, f"{N} pieces")
    inputs = pieces
    plan = plan_pieces(pieces, resolution=par.resolution, above=par.proxy_above, proxy_vertices=par.proxy_vertices)
    pieces = plan.pieces
    ordered = [(i, j) for i in range(N) for j in range(N) if i != j]
    opts = {"k_whole": int(par.k_whole), "n_samples": int(par.n_samples), "n_outer": int(par.n_outer)}
    with using_cache(cache):  # the pairwise partial maps read the cache through the block
        raw = partial_maps(
            pieces, ordered, progress=lambda f, m: report(0.02 + 0.8 * f, m), method=par.pair_method, **opts
        )
    t_pair = time.perf_counter() - t0
    report(0.85, "overlaps")
    pm: dict[tuple[int, int], PairMap] = {}
    for i, j in ordered:
        pm[(i, j)] = consistent_pair(
            pieces[i], pieces[j], raw[(i, j)], raw[(j, i)], cycle_tol=par.cycle_tol, close_radius=par.close_radius
        )
    n_flip_fixed = 0
    for i, j in ordered:  # explicit left/right: a mirrored map is replaced by the inverse of the other direction
        a, b = pm[(i, j)], pm[(j, i)]
        if a.flipped and not b.flipped:
            inv, c = inverse_vertex_map(b.T, b.confidence, pieces[i].n_vertices)
            pm[(i, j)] = PairMap(inv, c, a.overlap, 1.0 - a.orientation, False)
            n_flip_fixed += 1
    ov = np.zeros((N, N))
    for (i, j), m in pm.items():
        ov[i, j] = m.overlap
    W = np.sqrt(ov * ov.T)
    for (i, j), m in pm.items():
        if m.flipped or pm[(j, i)].flipped:
            W[i, j] = 0.0
    W[W < par.min_overlap] = 0.0
    np.fill_diagonal(W, 0.0)
    # three pieces of one object whose pairwise maps disagree around the triangle: one of the
    # links is wrong; the weakest one goes (an unrelated piece loses its links this way)
    tri = triangle_consistency(pieces, pm, W, tol=par.cycle_tol)
    first_tri = dict(tri)
    dropped, in_failing = [], set()
    while tri and min(tri.values()) < par.min_cycle:
        i, j, k = min(tri, key=tri.get)
        in_failing |= {i, j, k}
        a, b = min(((i, j), (j, k), (i, k)), key=lambda e: W[e])
        W[a, b] = W[b, a] = 0.0
        dropped.append([int(a), int(b)])
        # the maps are unchanged: only the triangles on the dropped link are gone
        tri = {t: v for t, v in tri.items() if not (a in t and b in t)}
    # where some pieces close consistent triangles, a piece that sat in a failing one and
    # closes none is not part of the object: it keeps no link
    in_consistent = {p for t in tri for p in t}
    if in_consistent:
        for p in sorted(in_failing - in_consistent):
            W[p, :] = 0.0
            W[:, p] = 0.0
    extra = [i for i in range(N) if not (W[i] > 0).any()]
    active = [i for i in range(N) if i not in extra]
    report(0.9, "growing the virtual template")
    labels, conf, ref, order, founder, fvert = grow_labels(pieces, pm, W, active, min_share=par.min_share)
    pairs: dict[tuple[int, int], Map] = {}
    for i, j in ordered:
        if i in extra or j in extra:
            continue
        T = maps_from_labels(pieces, labels, founder, fvert, i, j, radius=par.label_radius)
        if W[i, j] <= 0 and (T >= 0).mean() < par.min_overlap:
            continue
        c = np.where(T >= 0, conf[i] * np.where(pm[(i, j)].T >= 0, 1.0, 0.5), 0.0)
        T_orig = pieces[i].vertex_map_to_original(T, pieces[j])
        region = np.zeros(pieces[j].n_vertices, dtype=np.uint8)
        region[T[T >= 0]] = 1
        m = Map(
            T_orig,
            pieces[i].values_to_original(c, fill=0.0),
            pieces[i].name,
            pieces[j].name,
            {
                "method": "template-free puzzle (partial fmaps + virtual template)",
                "pair_overlap": float(W[i, j]),
                "orientation": pm[(i, j)].orientation,
            },
        )
        m.extras = {"target_region": pieces[j].values_to_original(region, fill=0).astype(np.uint8)}
        pairs[(i, j)] = m
    lab_orig = [
        p.values_to_original(lab.astype(np.float64), fill=-1).astype(np.int64) for p, lab in zip(pieces, labels)
    ]
    conf_orig = [p.values_to_original(c, fill=0.0).astype(np.float32) for p, c in zip(pieces, conf)]
    meta = {
        "params": par.as_dict(),
        "time_pairwise_s": t_pair,
        "time_total_s": time.perf_counter() - t0,
        "flips_fixed": n_flip_fixed,
        "triangle_consistency": {"-".join(map(str, t)): round(v, 3) for t, v in first_tri.items()},
        "links_dropped": dropped,
        "pair_strength": np.round(W, 4).tolist(),
        "orientation": {f"{i}__{j}": round(m.orientation, 3) for (i, j), m in pm.items()},
    }
    res = PuzzleResult(pairs, lab_orig, conf_orig, extra, ov, ref, order, int(founder.shape[0]), meta)
    if plan.proxied:
        report(0.95, "lifting the result to every vertex")
    res = lift_puzzle(res, plan, inputs)
    res.meta["time_total_s"] = time.perf_counter() - t0
    report(1.0, "done")
    return res
