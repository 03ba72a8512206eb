"""Top-level matching API: :func:`match_shapes` (what ``nrp match`` and the Blender add-on call)."""

from __future__ import annotations

import time
from typing import Any, Callable, Mapping

import numpy as np

from nrp_core.cache import as_disk_cache, using_cache
from nrp_core.errors import NRPInputError
from nrp_core.fmaps.detect import detect_mode
from nrp_core.fmaps.full import match_full
from nrp_core.fmaps.full.components import match_full_components
from nrp_core.fmaps.full.quality import quality_of
from nrp_core.fmaps.full.two_way import RECHECK_BELOW, agreed_both_ways, with_second_opinion
from nrp_core.fmaps.multires import checked_proxy_vertices, lift_map, plan_pair, second_plan
from nrp_core.fmaps.params import MATCH_PARAMS
from nrp_core.fmaps.partial import match_partial
from nrp_core.fmaps.partial2partial import match_partial2partial
from nrp_core.maps import Map
from nrp_core.memory import without_hugepage_advice
from nrp_core.mesh.shape import Shape
from nrp_core.modes import MATCH_MODES as MODES
from nrp_core.params import Params
from nrp_core.progress import reports_progress

ProgressFn = Callable[[float, str], None]


def _check_inputs(source: Shape, target: Shape) -> None:
    for s in (source, target):
        s.require_faces("shape matching")
        if s.n_vertices < 50:
            raise NRPInputError(
                f"'{s.name}' has only {s.n_vertices} vertices; matching needs at least 50. "
                "Fix: subdivide the mesh (Blender: Subdivide) or pass a denser mesh."
            )


def _confidence(residual: np.ndarray) -> np.ndarray:
    """Per-vertex confidence in [0, 1] from the spectral nearest-neighbour residual (n,)."""
    med = float(np.median(residual)) + 1e-12
    return np.exp(-0.5 * (residual / (2.0 * med)) ** 2)


def match_params(
    mode: str, params: Params | Mapping[str, Any] | None = None, options: Mapping[str, Any] | None = None
) -> Params:
    """The validated parameters of the resolved matching ``mode`` (``full``, ``partial`` or
    ``partial2partial``): ``params`` (None, that mode's dataclass or a mapping of its field
    names) with ``options`` over it (:meth:`nrp_core.params.Params.resolve`)."""
    return MATCH_PARAMS[mode].resolve(params, options)


@without_hugepage_advice
@reports_progress
def match_shapes(
    source: Shape,
    target: Shape,
    mode: str = "auto",
    params: Params | Mapping[str, Any] | None = None,
    *,
    progress: ProgressFn | None = None,
    cache: Any = None,
    resolution: str = "auto",
    proxy_vertices: int | None = None,
    **options: Any,
) -> Map:
    """Dense correspondence SOURCE -> TARGET as a :class:`~nrp_core.maps.Map`.

    ``mode``: ``full`` (both complete surfaces), ``partial`` (source is a part of the target),
    ``partial2partial`` (both partial, overlap unknown) or ``auto`` (decided from the shapes,
    see :func:`detect_mode`). ``params``: None (defaults), the mode's dataclass
    (:class:`~nrp_core.fmaps.params.FullParams`, :class:`~nrp_core.fmaps.params.PartialParams`,
    :class:`~nrp_core.fmaps.params.PartialToPartialParams`) or a mapping of its field names;
    with ``mode='auto'`` a mapping is validated against the detected mode's dataclass, and
    ``k`` names the final basis size in every mode (:mod:`nrp_core.params`). ``options``:
    the same field names as keywords, over ``params``. An unknown name is an
    :class:`~nrp_core.errors.NRPInputError` naming it, the mode and the valid names.
    ``cache``: the per-shape disk cache (eigenbases): a :class:`~nrp_core.cache.DiskCache`,
    a folder, False for none, or None for ``$NRP_CACHE_DIR`` or the per-user cache.
    ``resolution``: ``"auto"`` matches a pair with a mesh above
    :data:`~nrp_core.modes.PROXY_ABOVE_VERTICES` vertices on decimated proxies and
    lifts the map to every vertex (:mod:`nrp_core.fmaps.multires`; ``meta['resolution']``
    says what was done), ``"proxy"`` forces that, ``"full"`` matches the meshes as they are.
    ``proxy_vertices``: the proxies' size when proxies are made (None: the mode's default,
    :data:`~nrp_core.modes.PROXY_VERTICES` in full mode,
    :data:`~nrp_core.modes.PARTIAL_PROXY_VERTICES` in the partial ones).

    The map covers the SOURCE's original vertices; ``target`` holds target original vertex
    ids or -1; ``confidence`` in [0, 1]. ``progress(fraction, message)`` is called at each
    stage and, from inside the stages, at least every few tenths of a second
    (:mod:`nrp_core.progress`); it may raise :class:`~nrp_core.errors.NRPCancelled` to stop.
    In partial modes ``Map.extras['target_region']`` (uint8 per target original vertex) marks
    the matched region on the target. In full mode (elastic step on) ``Map.extras['surface_corners']``
    ``(n_source_original, 3) int64`` and ``['surface_bary']`` ``(n_source_original, 3) float64``
    give each image as a point on a target triangle (its corners' user ids, -1 none), which
    transfer uses for surface-point precision.
    """
    if mode not in MODES:
        raise NRPInputError(f"unknown mode '{mode}'. Fix: use one of {', '.join(MODES)}.")
    if mode != "auto":  # bad options are refused before any work
        match_params(mode, params, options)
    proxy_vertices = checked_proxy_vertices(proxy_vertices)
    _check_inputs(source, target)
    t0 = time.perf_counter()
    report = progress or (lambda f, m: None)
    report(0.0, "checking shapes")
    detected = mode
    detect_info: dict[str, Any] = {}
    if mode == "auto":
        detected, detect_info = detect_mode(source, target)
    p = match_params(detected, params, options)
    plan = plan_pair(
        source,
        target,
        detected,
        resolution=resolution,
        proxy_vertices=proxy_vertices,
        progress=lambda f, m: report(0.05 * f, m),
    )
    if plan.proxied:
        return _match_on_proxies(plan, source, target, mode, detected, detect_info, params, options, report, cache, t0)
    store = as_disk_cache(cache)
    inner = lambda f, m: report(0.05 + 0.9 * f, m)  # noqa: E731
    extras: dict[str, np.ndarray] = {}
    if detected == "full":
        if source.n_components > 1 or target.n_components > 1:  # the main bodies get the second opinion there
            res = match_full_components(source, target, p, progress=inner, cache=store)
        else:
            res = with_second_opinion(match_full, source, target, p, progress=inner, cache=store)
        T_int, conf_int, meta = res.T, _confidence(res.residual), res.meta
        region_int = None
        if res.surface_face is not None:  # images as surface points, in the users' vertex ids
            corners = target.internal_to_original[target.faces[res.surface_face]]
            corners[T_int < 0] = -1
            extras["surface_corners"] = source.values_to_original(corners, fill=-1).astype(np.int64)
            extras["surface_bary"] = source.values_to_original(res.surface_bary, fill=0.0)
    else:
        solver = match_partial if detected == "partial" else match_partial2partial
        with using_cache(store):  # the partial matchers read the cache through the block
            res = solver(source, target, progress=inner, **p.as_dict())
        T_int, conf_int, meta, region_int = res.T, res.confidence, res.meta, res.target_region
    T_orig = source.vertex_map_to_original(T_int, target)
    conf = source.values_to_original(np.where(T_int >= 0, conf_int, 0.0), fill=0.0)
    if region_int is not None:
        extras["target_region"] = target.values_to_original(region_int.astype(np.uint8), fill=0).astype(np.uint8)
    meta = dict(meta)
    meta.update(
        {
            "mode_requested": mode,
            "mode": detected,
            "detect": detect_info,
            "time_total_s": time.perf_counter() - t0,
            "n_source": source.n_original,
            "n_target": target.n_original,
            "resolution": "matched at full resolution",
        }
    )
    report(1.0, "done")
    m = Map(T_orig, conf, source.name, target.name, meta)
    if extras:
        m.extras = extras
    return m


def _match_on_proxies(plan, source, target, mode, detected, detect_info, params, options, report, cache, t0) -> Map:
    """:func:`match_shapes` of ``plan``'s proxies in the resolved mode ``detected``, lifted to
    ``source`` and ``target`` (:func:`nrp_core.fmaps.multires.lift_map`). A full map whose
    quality is below :data:`~nrp_core.fmaps.full.two_way.RECHECK_BELOW` is matched again on
    a second pair of proxies (:func:`~nrp_core.fmaps.multires.second_plan`), unless its
    second opinion (the reverse match) already agreed with it; the map of the higher quality
    is kept and ``meta['proxy_trials']`` records both."""
    t_proxy = time.perf_counter() - t0

    def on(pl, lo, hi):
        inner = lambda f, m: report(lo + (hi - lo) * f, m)  # noqa: E731
        return match_shapes(
            pl.source, pl.target, detected, params, progress=inner, cache=cache, resolution="full", **options
        )

    m = on(plan, 0.05, 0.9)
    q = quality_of(m.meta)
    if q is not None and q < RECHECK_BELOW and not agreed_both_ways(m.meta):
        report(0.9, "doubtful map: matching a second pair of proxies")
        plan2 = second_plan(plan)
        m2 = on(plan2, 0.9, 0.95)
        q2 = quality_of(m2.meta)
        trials = [
            {"proxy_vertices": [p.source.n_vertices, p.target.n_vertices], "quality": v}
            for p, v in ((plan, q), (plan2, q2))
        ]
        if q2 is not None and q2 > q:
            m, plan = m2, plan2
        m.meta["proxy_trials"] = trials
    report(0.96, "lifting the map to every vertex")
    t1 = time.perf_counter()
    out = lift_map(m, plan, source, target)
    out.meta.update(
        {
            "mode_requested": mode,
            "detect": detect_info,
            "time_proxies_s": t_proxy,
            "time_lift_s": time.perf_counter() - t1,
            "time_total_s": time.perf_counter() - t0,
        }
    )
    report(1.0, "done")
    return out
