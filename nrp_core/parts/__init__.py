"""Multiple similar non-rigid parts and dense correspondences to each (Tam et al. 2014).

API (stable; the Blender "Find Parts" operator calls it)::

    from nrp_core.parts import find_parts
    res = find_parts(query, target, k=None, params=None, progress=None, cache=None, **options)

- ``query``: :class:`~nrp_core.mesh.Shape` of the part; ``target``: a Shape or a list
  of Shapes (a scene: each mesh is handled separately; a part never spans two meshes).
- ``k``: number of parts, or ``None`` to choose it from the jumps in cluster sizes.
- ``progress(fraction: float, message: str)``: called between stages and between
  parts; it may raise :class:`~nrp_core.errors.NRPCancelled` to stop the job.
- ``params``: a :class:`PartsParams` or a mapping of its fields (``c0=0.7``, ``delta=0.25``
  x query diameter, ``r=2`` percent, ``h=10``, ...); ``options``: the same as keywords.
  Unknown names raise ``NRPInputError`` (:mod:`nrp_core.params`).
- ``cache``: the per-shape disk cache (:mod:`nrp_core.cache`).
- Returns :class:`PartsResult`: ``maps (K, n_query_original) int64`` (target ORIGINAL
  vertex id on mesh ``target_index[k]``, -1 none), ``confidence (K, n) float32``,
  ``scores (K,)`` best first, ``sizes (K,)``, ``cluster_sizes``, ``timings``, and per
  target vertex ``labels``/``inverse`` (the part whose whole region holds it and its query
  vertex; :meth:`PartsResult.mesh_labels` splits them per target mesh).

Pipeline (modules): :mod:`.raw` SHOT candidates C -> :mod:`.consistency` sparse K over
local geodesic discs (:mod:`.discs`) -> :mod:`.clusters` connected components, diffusion
pruning with source tracing (:mod:`.pruning`), tau conflict regions, sorting ->
:mod:`.auto` psi -> :mod:`.propagate` dense growth (Propose / SHOT-diagonal K / prune)
-> :mod:`.completion` each part made whole (every query vertex mapped, its target region)
-> overlapping parts reported once. Meshes above the size caps are searched as decimated
proxies at one spacing and the result lifted to every vertex (:mod:`.resolution`).

Ranking: orientation-preserving parts (:mod:`.orientation`) before mirrored ones, then
by sparse cluster size |C'_i| (Tam et al. 2014's order). ``psi + max(extra_clusters, psi/2)``
clusters are propagated so duplicates can be replaced; a cluster whose sparse
correspondences already lie in a found part is skipped. With numba installed (the
optional 'fast' extra) the greedy pruning loop, K's pair enumeration and disc lookups
are compiled; without it the same results come from numpy / plain Python (slower).
"""

from nrp_core.parts.api import find_parts
from nrp_core.parts.params import PartsParams
from nrp_core.parts.result import PartsResult

__all__ = ["find_parts", "PartsParams", "PartsResult"]
