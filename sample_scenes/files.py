"""Byte-deterministic writers: binary PLY meshes, map files, and ``.npy``/JSON.

Same inputs give the same bytes: no timestamps, fixed float formatting, sorted JSON
keys. Map files are written with :meth:`nrp_core.maps.Map.save` (the contract) and
then re-packed with fixed zip timestamps, because ``numpy.savez`` stamps every entry
with the current time.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import zipfile
from pathlib import Path

import numpy as np

_FIXED_TIME = (1980, 1, 1, 0, 0, 0)


def ply_bytes(vertices: np.ndarray, faces: np.ndarray) -> bytes:
    """Binary little-endian PLY: float32 x y z, faces as uchar count + int32 indices."""
    v = np.ascontiguousarray(vertices, dtype="<f4")
    f = np.asarray(faces, dtype="<i4")
    header = (
        "ply\nformat binary_little_endian 1.0\n"
        f"element vertex {len(v)}\nproperty float x\nproperty float y\nproperty float z\n"
        f"element face {len(f)}\nproperty list uchar int vertex_indices\nend_header\n"
    ).encode("ascii")
    rec = np.empty(len(f), dtype=[("n", "u1"), ("i", "<i4", (3,))])
    rec["n"] = 3
    rec["i"] = f
    return header + v.tobytes() + rec.tobytes()


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    from nrp_core.fileio import atomic_write_bytes as write  # lazy: read_ply works without nrp_core

    write(path, data)


def write_ply(path: str | os.PathLike, vertices: np.ndarray, faces: np.ndarray) -> None:
    atomic_write_bytes(path, ply_bytes(vertices, faces))


def canonical_npz(path: str | os.PathLike) -> None:
    """Rewrite an ``.npz`` in place with fixed entry timestamps and sorted entries."""
    p = Path(path)
    with zipfile.ZipFile(p) as z:
        entries = sorted((info.filename, z.read(info.filename)) for info in z.infolist())
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_DEFLATED) as z:
        for name, data in entries:
            info = zipfile.ZipInfo(name, date_time=_FIXED_TIME)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            z.writestr(info, data, compress_type=zipfile.ZIP_DEFLATED, compresslevel=9)
    atomic_write_bytes(p, buf.getvalue())


def write_map(path: str | os.PathLike, target: np.ndarray, source: str, target_name: str, meta: dict) -> None:
    """A ground-truth map file (contract: ``map`` int64, ``confidence`` float32 = 1 or 0)."""
    from nrp_core.maps import Map

    target = np.asarray(target, dtype=np.int64)
    Map(target, (target >= 0).astype(np.float32), source, target_name, meta).save(path)
    canonical_npz(path)


def write_arrays(path: str | os.PathLike, **arrays: np.ndarray) -> None:
    """A deterministic ``.npz`` of named arrays (e.g. the multi-part ground truth)."""
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    atomic_write_bytes(path, buf.getvalue())
    canonical_npz(path)


def write_npy(path: str | os.PathLike, array: np.ndarray) -> None:
    buf = io.BytesIO()
    np.save(buf, np.asarray(array), allow_pickle=False)
    atomic_write_bytes(path, buf.getvalue())


def write_json(path: str | os.PathLike, obj: object) -> None:
    atomic_write_bytes(path, (json.dumps(obj, indent=1, sort_keys=True) + "\n").encode("utf-8"))


def sha256(path: str | os.PathLike) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def read_ply(path: str | os.PathLike) -> tuple[np.ndarray, np.ndarray]:
    """Read a PLY written by :func:`write_ply`: ``(V (n, 3) float32, F (m, 3) int32)``.

    Needs neither trimesh nor nrp_core, so it also works inside Blender's Python.
    """
    data = Path(path).read_bytes()
    end = data.index(b"end_header\n") + len(b"end_header\n")
    header = data[:end].decode("ascii").split("\n")
    if not header[1].startswith("format binary_little_endian"):
        raise ValueError(f"{path}: not a binary little-endian PLY written by sample_scenes")
    counts = {line.split()[1]: int(line.split()[2]) for line in header if line.startswith("element")}
    n, m = counts["vertex"], counts["face"]
    v = np.frombuffer(data, dtype="<f4", count=3 * n, offset=end).reshape(n, 3)
    rec = np.frombuffer(data, dtype=[("n", "u1"), ("i", "<i4", (3,))], count=m, offset=end + 12 * n)
    if m and not (rec["n"] == 3).all():
        raise ValueError(f"{path}: only triangle faces are supported")
    return v.copy(), rec["i"].astype(np.int32)
