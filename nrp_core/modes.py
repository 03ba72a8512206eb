"""The one list of matching modes and resolutions, with the proxy sizes, used by the API, the
CLI, batch manifests and the add-on."""

from __future__ import annotations

#: Modes of :func:`nrp_core.match.match_shapes`: ``auto`` decides between the other three from
#: the shapes; ``full`` (both complete), ``partial`` (source is a part of the target),
#: ``partial2partial`` (both partial, overlap unknown).
MATCH_MODES: tuple[str, ...] = ("auto", "full", "partial", "partial2partial")

#: Modes a batch job may name: the matching modes plus ``learned`` (a trained model's prediction).
BATCH_MODES: tuple[str, ...] = MATCH_MODES + ("learned",)

#: How a pair's meshes are sampled for matching (``match_shapes(resolution=...)``, ``nrp match
#: --resolution``): auto (proxies above a vertex count), proxy (always), full (never).
MATCH_RESOLUTIONS = ("auto", "proxy", "full")

#: A pair is matched on proxies when either mesh has more vertices than this
#: (:mod:`nrp_core.fmaps.multires`).
PROXY_ABOVE_VERTICES = 64_000
#: Vertices of each proxy in full mode.
PROXY_VERTICES = 12_000
#: Vertices of the larger mesh's proxy in the partial modes.
PARTIAL_PROXY_VERTICES = 8_000
#: Fewest vertices a proxy may be asked for: the matchers' samples (1000 per shape in full
#: mode) and eigenbases (120 functions) need a few thousand vertices to stand on.
MIN_PROXY_VERTICES = 2_000
