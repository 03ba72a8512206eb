"""The one list of matching modes, used by the API, the CLI, batch manifests and the add-on."""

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
