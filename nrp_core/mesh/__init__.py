"""Meshes in: files or arrays become validated :class:`Shape` objects."""

from nrp_core.mesh.io import SUPPORTED_SUFFIXES, load_shape, read_mesh_arrays, save_mesh
from nrp_core.mesh.shape import Shape
from nrp_core.mesh.validate import MAX_VERTICES, make_shape

__all__ = ["Shape", "make_shape", "load_shape", "read_mesh_arrays", "save_mesh", "SUPPORTED_SUFFIXES", "MAX_VERTICES"]
