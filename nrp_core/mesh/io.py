"""Read meshes from files without reordering vertices.

OBJ, PLY, OFF, STL and glTF/GLB go through trimesh with ``process=False`` and
``maintain_order=True`` so that vertex ``i`` of the file is vertex ``i`` of the
arrays: index-based ground truth and user attributes stay valid. OFF, PLY and OBJ files are
first checked against their own headers (:mod:`nrp_core.mesh.file_checks`: counts, OBJ's
1-based indices). Anything trimesh cannot parse becomes one :class:`NRPInputError` naming
the file.
"""

from __future__ import annotations

import os
import warnings
from pathlib import Path

import numpy as np

from nrp_core.errors import MeshRepairWarning, NRPInputError
from nrp_core.fileio import atomic_path
from nrp_core.input_files import check_input_file, read_input_bytes
from nrp_core.mesh.file_checks import CHECKS, check_mesh_file
from nrp_core.mesh.shape import Shape
from nrp_core.mesh.validate import make_shape, size_limits

SUPPORTED_SUFFIXES = (".obj", ".ply", ".off", ".stl", ".glb", ".gltf")


def read_mesh_arrays(
    path: str | os.PathLike, *, max_vertices: int | None = None, max_faces: int | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Return ``(vertices (n, 3) float64, faces (m, 3) int64)`` in file order.

    Point clouds come back with ``faces`` of shape ``(0, 3)``. Several meshes in one
    glTF scene are concatenated in the scene's order, with node transforms applied.
    The file is checked first (:func:`nrp_core.input_files.check_input_file`: a regular,
    readable file within ``MAX_BYTES['mesh']``), and the counts its header declares against
    ``max_vertices`` / ``max_faces`` (default :func:`~nrp_core.mesh.validate.size_limits`)
    before it is parsed.
    """
    import trimesh  # local: keeps `import nrp_core` light

    p = check_input_file(path, "mesh")
    max_vertices, max_faces = size_limits(max_vertices, max_faces)
    suffix = p.suffix.lower()
    if suffix not in SUPPORTED_SUFFIXES:
        raise NRPInputError(
            f"cannot read '{p}': unsupported format '{suffix or '(none)'}'. "
            f"Fix: convert it to one of {', '.join(SUPPORTED_SUFFIXES)}."
        )
    if p.stat().st_size == 0:
        raise NRPInputError(f"cannot read '{p}': the file is empty. Fix: export the mesh again.")
    if suffix in CHECKS:  # content against its own header: trimesh would read a truncated file silently
        check_mesh_file(p, read_input_bytes(p, "mesh"), max_vertices=max_vertices, max_faces=max_faces)
    try:
        loaded = trimesh.load(str(p), process=False, maintain_order=True)
    except FileNotFoundError as exc:  # trimesh's resolver: a file the mesh refers to (or guessed) is missing
        raise NRPInputError(
            f"cannot read '{p}': the {suffix[1:].upper()} file is corrupt or refers to a missing file "
            f"({Path(exc.filename).name if getattr(exc, 'filename', None) else exc}). Fix: re-export it "
            "(glTF: as a single-file .glb)."
        ) from None
    except Exception as exc:  # trimesh raises many types on malformed files
        raise NRPInputError(
            f"cannot read '{p}': the {suffix[1:].upper()} file is corrupt or malformed ({type(exc).__name__}: {exc}). "
            "Fix: re-export it, or open it in Blender or MeshLab to repair it."
        ) from None
    if isinstance(loaded, trimesh.Scene):
        parts = []
        for node in loaded.graph.nodes_geometry:
            transform, geom_name = loaded.graph[node]
            g = loaded.geometry[geom_name]
            verts = np.asarray(g.vertices, dtype=np.float64)
            verts = verts @ transform[:3, :3].T + transform[:3, 3]
            faces = np.asarray(getattr(g, "faces", np.zeros((0, 3))), dtype=np.int64).reshape(-1, 3)
            parts.append((verts, faces))
        if not parts:
            raise NRPInputError(f"cannot read '{p}': the scene holds no mesh. Fix: export a mesh object.")
        offset = 0
        vs, fs = [], []
        for verts, faces in parts:
            vs.append(verts)
            fs.append(faces + offset)
            offset += len(verts)
        return np.concatenate(vs), np.concatenate(fs)
    verts = np.asarray(getattr(loaded, "vertices", np.zeros((0, 3))), dtype=np.float64).reshape(-1, 3)
    faces = getattr(loaded, "faces", None)
    faces = np.zeros((0, 3), dtype=np.int64) if faces is None else np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    return verts, faces


def load_shape(
    path: str | os.PathLike, *, name: str | None = None, max_vertices: int | None = None, max_faces: int | None = None
) -> Shape:
    """Read, validate and repair a mesh file; see :func:`nrp_core.mesh.validate.make_shape`.

    Each repair (``Shape.warnings``) is also emitted as a :class:`~nrp_core.errors.MeshRepairWarning`
    naming the file, so the CLI can say that the input was changed."""
    v, f = read_mesh_arrays(path, max_vertices=max_vertices, max_faces=max_faces)
    shape = make_shape(v, f, name=name or Path(path).name, max_vertices=max_vertices, max_faces=max_faces)
    for note in shape.warnings:
        warnings.warn(MeshRepairWarning(f"'{Path(path).name}': {note}"), stacklevel=2)
    return shape


def save_mesh(
    path: str | os.PathLike, vertices: np.ndarray, faces: np.ndarray, vertex_colors: np.ndarray | None = None
) -> None:
    """Write a mesh atomically in the format given by the suffix, keeping vertex order."""
    import trimesh

    mesh = trimesh.Trimesh(vertices=np.asarray(vertices), faces=np.asarray(faces), process=False)
    if vertex_colors is not None:
        mesh.visual.vertex_colors = np.asarray(vertex_colors)
    p = Path(path)
    with atomic_path(p) as tmp:
        mesh.export(str(tmp), file_type=p.suffix.lower().lstrip("."))
