"""Checks of a mesh file's content against what its own header promises, before parsing.

trimesh reads a truncated or inconsistent file without a word: an ASCII PLY with fewer data
lines than its header declares (face lines are then taken for vertices), an OFF that lost
half its faces, an OBJ whose face indices start at 0 (read as the last vertex, every face
rewired). These checks read the file once and raise one :class:`NRPInputError` naming the
problem and the fix; a file that passes is handed to trimesh unchanged.

- OFF: the counts line ``nV nF [nE]`` against the data lines that follow;
- PLY ASCII: ``element`` counts against the data lines after ``end_header``;
- PLY binary: the bytes after ``end_header`` against the fixed-size part (vertices, and
  every element before the faces) that the header declares;
- OBJ: face indices are 1-based (negative ones count back from the last vertex so far):
  0 and indices beyond the vertices read so far are refused;
- binary STL: the triangle count in its header against the bytes that follow;
- glTF (``.gltf``): valid JSON (nesting bounded), and every buffer or image file it names
  present beside it (trimesh would report a missing one as ``FileNotFoundError``).

Every check also refuses a file whose declared (PLY, OFF, STL) or counted (OBJ) vertices or
faces exceed the size limits (``max_vertices`` / ``max_faces``, see
:func:`nrp_core.mesh.validate.size_limits`), before trimesh spends minutes and gigabytes
parsing it.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Iterator

from nrp_core.errors import NRPInputError
from nrp_core.mesh.validate import check_faces_per_vertex, size_limits, too_many

#: byte sizes of PLY scalar types
_PLY_SIZES = {
    "char": 1,
    "uchar": 1,
    "int8": 1,
    "uint8": 1,
    "short": 2,
    "ushort": 2,
    "int16": 2,
    "uint16": 2,
    "int": 4,
    "uint": 4,
    "int32": 4,
    "uint32": 4,
    "float": 4,
    "float32": 4,
    "double": 8,
    "float64": 8,
}

_FIX = "Fix: export the mesh again (the file is truncated or was written wrongly)."


def _data_lines(text: str) -> Iterator[str]:
    """Non-empty lines without ``#`` comments, one at a time (a large file is not copied)."""
    for line in text.splitlines():
        line = line.split("#", 1)[0].strip()
        if line:
            yield line


def _limit(path: Path, n_v: int, n_f: int, max_vertices: int, max_faces: int) -> None:
    if n_v > max_vertices:
        raise too_many(path.name, n_v, max_vertices, "vertices")
    if n_f > max_faces:
        raise too_many(path.name, n_f, max_faces, "faces")
    check_faces_per_vertex(path.name, n_v, n_f)


def check_off(path: Path, data: bytes, max_vertices: int, max_faces: int) -> None:
    lines = _data_lines(data.decode("latin-1"))
    head = next(lines, None)
    if head is None:
        return
    if head.upper().endswith("OFF") and len(head.split()) == 1:
        second = next(lines, None)
        if second is None:
            raise NRPInputError(f"cannot read '{path}': the OFF file ends after its first line. {_FIX}")
        counts = second.split()
    elif head.upper().startswith("OFF"):  # "OFF nV nF nE" on one line
        counts = head.split()[1:]
    else:
        return  # not a plain OFF header: trimesh decides
    try:
        n_v, n_f = int(counts[0]), int(counts[1])
    except (IndexError, ValueError):
        raise NRPInputError(
            f"cannot read '{path}': the OFF counts line '{' '.join(counts)}' is not 'vertices faces edges'. {_FIX}"
        ) from None
    if n_v < 0 or n_f < 0:
        raise NRPInputError(f"cannot read '{path}': the OFF header declares {n_v} vertices and {n_f} faces. {_FIX}")
    _limit(path, n_v, n_f, max_vertices, max_faces)
    n_body = sum(1 for _ in lines)
    if n_body < n_v + n_f:
        got_v = min(n_body, n_v)
        got_f = max(0, n_body - n_v)
        raise NRPInputError(
            f"cannot read '{path}': the OFF header declares {n_v} vertices and {n_f} faces, but the file holds "
            f"{got_v} vertices and {got_f} faces. {_FIX}"
        )


def _ply_header(data: bytes) -> tuple[str, list[tuple[str, int, list[list[str]]]], int] | None:
    """``(format, [(element, count, properties)], header byte length)``, or None when no header end."""
    end = re.search(rb"end_header[ \t]*\r?\n", data[: 1 << 20])
    if end is None:
        return None
    fmt, elements = "", []
    for raw in data[: end.start()].decode("latin-1").splitlines():
        parts = raw.split()
        if not parts:
            continue
        if parts[0] == "format" and len(parts) > 1:
            fmt = parts[1]
        elif parts[0] == "element" and len(parts) >= 3:
            try:
                elements.append((parts[1], int(parts[2]), []))
            except ValueError:
                return None
        elif parts[0] == "property" and elements:
            elements[-1][2].append(parts[1:])
    return fmt, elements, end.end()


def check_ply(path: Path, data: bytes, max_vertices: int, max_faces: int) -> None:
    header = _ply_header(data)
    if header is None:
        return  # trimesh reports a PLY without a header
    fmt, elements, start = header
    if any(count < 0 for _, count, _ in elements):
        raise NRPInputError(f"cannot read '{path}': the PLY header declares a negative element count. {_FIX}")
    counts = {name: count for name, count, _ in elements}
    _limit(path, counts.get("vertex", 0), counts.get("face", 0), max_vertices, max_faces)
    declared = " and ".join(f"{count} '{name}'" for name, count, _ in elements) + " elements"
    if fmt == "ascii":
        n_lines = sum(1 for ln in data[start:].decode("latin-1").splitlines() if ln.strip())
        need = sum(count for _, count, _ in elements)
        if n_lines < need:
            raise NRPInputError(
                f"cannot read '{path}': the PLY header declares {declared} ({need} data lines), but the file holds "
                f"{n_lines} data lines. {_FIX}"
            )
        return
    # binary: every element with only fixed-size properties, up to the first list element
    fixed = 0
    for _name, count, props in elements:
        if any(p and p[0] == "list" for p in props):
            break
        sizes = [_PLY_SIZES.get(p[0]) for p in props if p]
        if None in sizes:
            return  # an unknown type: trimesh decides
        fixed += count * sum(sizes)
    have = len(data) - start
    if have < fixed:
        raise NRPInputError(
            f"cannot read '{path}': the PLY header declares {declared}, which need at least {fixed} bytes of "
            f"data, but the file holds {have}. {_FIX}"
        )


def check_obj(path: Path, data: bytes, max_vertices: int, max_faces: int) -> None:
    n_vertices = n_faces = 0
    for number, raw in enumerate(data.decode("latin-1").splitlines(), start=1):
        line = raw.strip()
        if line.startswith("v ") or line.startswith("v\t"):
            n_vertices += 1
            if n_vertices > max_vertices:
                raise too_many(path.name, n_vertices, max_vertices, "vertices")
            coords = line.split()[1:4]
            try:
                if len(coords) < 3:
                    raise ValueError
                [float(c) for c in coords]
            except ValueError:  # a cut-off last line, or text where a number belongs
                raise NRPInputError(
                    f"cannot read '{path}': line {number} is a vertex with the coordinates "
                    f"'{' '.join(coords)}', not three numbers (the file may be cut off). {_FIX}"
                ) from None
        elif line.startswith("f ") or line.startswith("f\t"):
            n_faces += 1
            if n_faces > max_faces:
                raise too_many(path.name, n_faces, max_faces, "faces")
            for token in line.split()[1:]:
                head = token.split("/", 1)[0]
                try:
                    index = int(head)
                except ValueError:
                    raise NRPInputError(
                        f"cannot read '{path}': line {number} has the face index '{head}', which is "
                        f"not a whole number. {_FIX}"
                    ) from None
                if index == 0:
                    raise NRPInputError(
                        f"cannot read '{path}': line {number} has the face index 0, but OBJ counts vertices from 1, "
                        "so every face would be rewired. Fix: export the mesh again with a tool that writes "
                        "1-based indices (or add 1 to every face index)."
                    )
                if index > n_vertices or -index > n_vertices:
                    raise NRPInputError(
                        f"cannot read '{path}': line {number} refers to vertex {index}, but only {n_vertices} "
                        f"vertices come before it. {_FIX}"
                    )


def check_stl(path: Path, data: bytes, max_vertices: int, max_faces: int) -> None:
    if data[:5].lower() == b"solid" and b"facet" in data[:4096]:
        return  # ASCII STL: trimesh parses it; its size is bounded by the file limit
    if len(data) < 84:
        raise NRPInputError(
            f"cannot read '{path}': the binary STL file is {len(data)} bytes, shorter than its 84-byte header. {_FIX}"
        )
    n_f = int.from_bytes(data[80:84], "little")
    _limit(path, 0, n_f, max_vertices, max_faces)
    if len(data) < 84 + 50 * n_f:
        raise NRPInputError(
            f"cannot read '{path}': the STL header declares {n_f} triangles ({84 + 50 * n_f} bytes), "
            f"but the file holds {len(data)} bytes. {_FIX}"
        )


def check_gltf(path: Path, data: bytes, max_vertices: int, max_faces: int) -> None:
    import json

    try:
        doc = json.loads(data.decode("utf-8-sig"))
    except (UnicodeDecodeError, ValueError, RecursionError) as exc:
        what = "nested too deeply" if isinstance(exc, RecursionError) else f"{type(exc).__name__}: {exc}"
        raise NRPInputError(
            f"cannot read '{path}': the GLTF file is corrupt or malformed (not valid JSON: {what}). {_FIX}"
        ) from None
    if not isinstance(doc, dict):
        raise NRPInputError(
            f"cannot read '{path}': the GLTF file is corrupt or malformed (its JSON is not an object). {_FIX}"
        )
    for group in ("buffers", "images"):
        entries = doc.get(group) or []
        for entry in entries if isinstance(entries, list) else []:
            uri = entry.get("uri") if isinstance(entry, dict) else None
            if not isinstance(uri, str) or uri.startswith("data:") or "://" in uri:
                continue
            from urllib.parse import unquote

            if not (path.parent / unquote(uri)).is_file():
                raise NRPInputError(
                    f"cannot read '{path}': the GLTF file refers to '{uri}', which is missing beside it. Fix: put the "
                    ".bin/texture files next to the .gltf, or export a single-file .glb."
                )


CHECKS = {".off": check_off, ".ply": check_ply, ".obj": check_obj, ".stl": check_stl, ".gltf": check_gltf}


def check_mesh_file(path: Path, data: bytes, *, max_vertices: int | None = None, max_faces: int | None = None) -> None:
    """Raise :class:`NRPInputError` when the file's content contradicts its header or its declared
    size exceeds the limits (see the module docstring). ``data``: the file's bytes."""
    check = CHECKS.get(path.suffix.lower())
    if check is not None:
        check(path, data, *size_limits(max_vertices, max_faces))
