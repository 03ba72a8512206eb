"""Size limits shared by every entry point (CLI, library, add-on).

One place for the smallest mesh nrp works on, so ``match``, ``puzzle``, ``parts`` and
``predict`` refuse the same inputs with the same words.
"""

from __future__ import annotations

from nrp_core.errors import NRPInputError

#: Fewest vertices a mesh may have for matching, puzzles, part search or prediction:
#: below this the descriptors (SHOT supports, WKS) and spectral bases have too few
#: samples to mean anything, and a 3-7-vertex mesh gives empty or arbitrary maps.
MIN_VERTICES = 50


def require_min_vertices(
    shape, task: str, fix: str = "subdivide the mesh (Blender: Subdivide) or pass a denser mesh"
) -> None:
    """Raise :class:`NRPInputError` when ``shape`` (a :class:`~nrp_core.mesh.Shape`) has
    fewer than :data:`MIN_VERTICES` vertices; ``task`` names what needs them ("matching")
    and ``fix`` ends the message."""
    n = int(shape.n_vertices)
    if n < MIN_VERTICES:
        raise NRPInputError(f"'{shape.name}' has only {n} vertices; {task} needs at least {MIN_VERTICES}. Fix: {fix}.")
