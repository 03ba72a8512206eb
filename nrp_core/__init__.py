"""nrp_core: dense correspondences between non-rigidly deformed, partial 3D meshes.

Pure Python (numpy, scipy, trimesh, libigl); never imports Blender.

Main entry points
-----------------
- :func:`nrp_core.mesh.load_shape` / :func:`nrp_core.mesh.make_shape`: files or arrays
  in, a validated :class:`nrp_core.mesh.Shape` out (original vertex order kept).
- :class:`nrp_core.maps.Map`: a vertex map in the map-file contract.
"""

__version__ = "0.1.0"

from nrp_core.errors import NRPError, NRPInputError  # noqa: E402,F401
