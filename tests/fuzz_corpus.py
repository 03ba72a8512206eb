"""Generator of the bad-input corpus of issue #23 (item 5): code, not stored files.

Each :class:`Case` writes one input (or a few files) into a folder it is given and says
which kind of input it is (``mesh``, ``map``, ``gt``, ``field``, ``model``, ``manifest``,
``option``, ``output``). Meshes are generated as arrays ``(V (n, 3) float64, F (m, k) int64)``
and written in every format nrp reads (PLY ascii and binary, OFF, OBJ, STL, GLB), plus
raw-byte cases per extension (empty, garbage, truncated headers, counts that lie, bad
indices, a header claiming 2 million faces) and path cases (unicode and spaces, folder,
FIFO, symbolic link loop, unreadable file). ``valid=True`` marks an input that is fine
(a clean exit 0 without a warning is then the sensible answer).
"""

from __future__ import annotations

import json
import os
import struct
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np
from conftest import join_meshes

#: good base inputs every case may refer to (written by :func:`write_base`)
BASE_NAMES = ("a.ply", "b.ply", "half.ply", "map.npz", "field.npy", "model.npz")


@dataclass(frozen=True)
class Case:
    """One corpus input: ``build(folder) -> Path`` writes it under ``folder`` and returns
    the path to hand to a command. ``n_vertices``: vertices the file holds (sizes the map
    and field that go with a mesh), ``patch``: ``name`` of a simulated condition
    (``'unreadable'``), ``valid``: the input is fine."""

    kind: str
    name: str
    build: Callable[[Path], Path]
    n_vertices: int = 3
    valid: bool = False
    patch: str | None = None


# --------------------------------------------------------------------------- geometry
def sphere(subdivisions: int = 2) -> tuple[np.ndarray, np.ndarray]:
    """Icosphere ``(V (n, 3) float64, F (m, 3) int64)``; 2 -> 162 vertices."""
    import trimesh

    m = trimesh.creation.icosphere(subdivisions=subdivisions)
    return np.asarray(m.vertices, dtype=np.float64), np.asarray(m.faces, dtype=np.int64)


def half_sphere() -> tuple[np.ndarray, np.ndarray]:
    """The upper part (z > -0.2) of :func:`sphere`: a partial piece (~100 vertices)."""
    V, F = sphere()
    keep = V[:, 2] > -0.2
    new = -np.ones(len(V), dtype=np.int64)
    new[keep] = np.arange(int(keep.sum()))
    return V[keep], new[F[keep[F].all(axis=1)]]


def _tetra(offset=(0.0, 0.0, 0.0), size: float = 0.1) -> tuple[np.ndarray, np.ndarray]:
    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], dtype=np.float64) * size + np.asarray(offset)
    return V, np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]], dtype=np.int64)


def geometry_cases() -> dict[str, tuple[np.ndarray, np.ndarray, bool]]:
    """name -> ``(V, F, valid)``: broken or unusual geometry, independent of the file format."""
    V, F = sphere()
    n = len(V)
    out: dict[str, tuple[np.ndarray, np.ndarray, bool]] = {}
    out["empty_mesh"] = (np.zeros((0, 3)), np.zeros((0, 3), np.int64), False)
    out["point_cloud"] = (V, np.zeros((0, 3), np.int64), False)
    v = V.copy()
    v[5] = np.nan
    out["nan_vertex"] = (v, F, False)
    v = V.copy()
    v[7, 1] = np.inf
    out["inf_vertex"] = (v, F, False)
    out["all_nan"] = (np.full_like(V, np.nan), F, False)
    out["identical_vertices"] = (np.zeros_like(V), F, False)
    out["degenerate_faces"] = (V, np.concatenate([F, [[0, 0, 1], [2, 3, 3], [4, 4, 4]]]), False)
    mid = (V[F[0, 0]] + V[F[0, 1]]) / 2  # a zero-area sliver: a corner on an edge's midpoint
    out["zero_area_face"] = (np.vstack([V, mid]), np.concatenate([F, [[F[0, 0], F[0, 1], n]]]), False)
    out["duplicate_faces"] = (V, np.concatenate([F, F[:10]]), False)
    out["flipped_duplicate_faces"] = (V, np.concatenate([F, F[:10, ::-1]]), False)
    out["duplicate_vertices"] = (np.vstack([V, V[:5]]), np.concatenate([F, [[n, n + 1, n + 2]]]), False)
    e = F[0, :2]  # a fin: a third face on one edge
    out["non_manifold_edge"] = (
        np.vstack([V, V[e].mean(0) + [0, 0, 0.5]]),
        np.concatenate([F, [[e[0], e[1], n]]]),
        False,
    )
    W, G = sphere()
    W = W + [2.0 - (W[:, 0].min() + 1.0) + 1.0, 0, 0]  # second sphere shifted so that one vertex touches
    a, b = int(np.argmax(V[:, 0])), int(np.argmin(W[:, 0]))
    W = W + (V[a] - W[b])
    G2 = np.where(G == b, a - n, G)  # the touching vertex is shared: a bow tie
    out["bow_tie_vertex"] = (np.vstack([V, W]), np.concatenate([F, G2 + n]), False)
    out["isolated_vertices"] = (np.vstack([V, [[3, 3, 3], [4, 4, 4]]]), F, False)
    out["many_components"] = (
        join_meshes((V, F), *[_tetra((3 + i % 8, 3 + i // 8, 0)) for i in range(40)]),
        None,
        False,
    )
    out["only_small_components"] = (join_meshes(*[_tetra((i, 0, 0)) for i in range(30)]), None, False)
    out["scale_1e30"] = (V * 1e30, F, True)
    out["scale_1e-30"] = (V * 1e-30, F, True)
    out["scale_1e200"] = (V * 1e200, F, False)
    out["shift_1e20"] = (V + 1e20, F, False)
    v = V.copy()
    v[3] = [1e30, 0, 0]
    out["one_far_vertex"] = (v, F, False)
    out["two_vertices"] = (V[:2], np.array([[0, 1, 1]]), False)
    out["single_triangle"] = (V[:3], np.array([[0, 1, 2]]), True)
    out["single_quad"] = (
        np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], float),
        np.array([[0, 1, 2], [0, 2, 3]]),
        True,
    )
    out["tetrahedron"] = (*_tetra(size=1.0), True)
    out["flat_sheet"] = (np.c_[V[:, :2], np.zeros(n)], F, False)
    out["collinear"] = (np.c_[V[:, 0], np.zeros((n, 2))], F, False)
    out["inverted_faces"] = (V, np.concatenate([F[: len(F) // 2], F[len(F) // 2 :, ::-1]]), True)
    for key, (v, f, ok) in list(out.items()):
        if f is None:
            out[key] = (v[0], v[1], ok)
    return out


# ----------------------------------------------------------------------- format writers
def _ply_ascii(V, F) -> bytes:
    head = (
        f"ply\nformat ascii 1.0\nelement vertex {len(V)}\nproperty float x\nproperty float y\nproperty float z\n"
        f"element face {len(F)}\nproperty list uchar int vertex_indices\nend_header\n"
    )
    body = "".join(f"{x!r} {y!r} {z!r}\n" for x, y, z in V.tolist()) + "".join(
        f"{len(f)} {' '.join(map(str, f))}\n" for f in F.tolist()
    )
    return (head + body).encode()


def _ply_binary(V, F) -> bytes:
    head = (
        f"ply\nformat binary_little_endian 1.0\nelement vertex {len(V)}\nproperty double x\nproperty double y\n"
        f"property double z\nelement face {len(F)}\nproperty list uchar int vertex_indices\nend_header\n"
    ).encode()
    faces = b"".join(struct.pack("<B", len(f)) + np.asarray(f, "<i4").tobytes() for f in F.tolist())
    return head + np.asarray(V, "<f8").tobytes() + faces


def _off(V, F) -> bytes:
    lines = ["OFF", f"{len(V)} {len(F)} 0"] + [f"{x!r} {y!r} {z!r}" for x, y, z in V.tolist()]
    lines += [f"{len(f)} {' '.join(map(str, f))}" for f in F.tolist()]
    return ("\n".join(lines) + "\n").encode()


def _obj(V, F) -> bytes:
    lines = [f"v {x!r} {y!r} {z!r}" for x, y, z in V.tolist()] + [
        f"f {' '.join(str(i + 1) for i in f)}" for f in F.tolist()
    ]
    return ("\n".join(lines) + "\n").encode()


def _stl(V, F) -> bytes:
    rec = np.zeros(len(F), dtype=[("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")])
    if len(F):
        with np.errstate(over="ignore"):  # 1e200 becomes inf in float32: that is the case
            rec["v"] = np.asarray(V, dtype=np.float64)[np.asarray(F)[:, :3]].astype("<f4")
    return b"\0" * 80 + struct.pack("<I", len(F)) + rec.tobytes()


def _glb(V, F) -> bytes:
    """A minimal single-buffer GLB with POSITION (float32) and uint32 indices, written by hand
    (so NaN and empty arrays survive: no exporter in between)."""
    with np.errstate(over="ignore"):
        pos = np.asarray(V, "<f4").tobytes()
    idx = np.asarray(F, "<u4").reshape(-1).tobytes()
    blob = pos + idx
    blob += b"\0" * (-len(blob) % 4)
    prim = {"attributes": {"POSITION": 0}, "mode": 4}
    accessors = [{"bufferView": 0, "componentType": 5126, "count": len(V), "type": "VEC3"}]
    views = [{"buffer": 0, "byteOffset": 0, "byteLength": len(pos)}]
    if len(F):
        prim["indices"] = 1
        accessors.append({"bufferView": 1, "componentType": 5125, "count": int(np.asarray(F).size), "type": "SCALAR"})
        views.append({"buffer": 0, "byteOffset": len(pos), "byteLength": len(idx)})
    doc = {
        "asset": {"version": "2.0"},
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0}],
        "meshes": [{"primitives": [prim]}],
        "accessors": accessors,
        "bufferViews": views,
        "buffers": [{"byteLength": len(blob)}],
    }
    js = json.dumps(doc).encode()
    js += b" " * (-len(js) % 4)
    chunks = struct.pack("<I4s", len(js), b"JSON") + js + struct.pack("<I4s", len(blob), b"BIN\0") + blob
    return struct.pack("<4sII", b"glTF", 2, 12 + len(chunks)) + chunks


#: format name -> (suffix, writer)
WRITERS: dict[str, tuple[str, Callable[[np.ndarray, np.ndarray], bytes]]] = {
    "ply_ascii": (".ply", _ply_ascii),
    "ply_binary": (".ply", _ply_binary),
    "off": (".off", _off),
    "obj": (".obj", _obj),
    "stl": (".stl", _stl),
    "glb": (".glb", _glb),
}


def _bytes_case(
    kind: str, name: str, filename: str, data: bytes | Callable[[], bytes], n: int = 3, valid: bool = False
) -> Case:
    def build(folder: Path) -> Path:
        p = folder / filename
        p.write_bytes(data() if callable(data) else data)
        return p

    return Case(kind, name, build, n_vertices=n, valid=valid)


# ----------------------------------------------------------------------- mesh cases
def _raw_mesh_cases() -> list[Case]:
    V, F = sphere()
    n = len(V)
    good = {fmt: w(V, F) for fmt, (_, w) in WRITERS.items()}
    rng = np.random.default_rng(23)
    cases: list[Case] = []
    for ext in (".ply", ".off", ".obj", ".stl", ".glb", ".gltf"):
        tag = ext[1:]
        cases.append(_bytes_case("mesh", f"{tag}/empty_file", f"empty{ext}", b""))
        cases.append(_bytes_case("mesh", f"{tag}/garbage", f"garbage{ext}", rng.bytes(4096)))
        cases.append(_bytes_case("mesh", f"{tag}/text_garbage", f"text{ext}", b"hello world\n" * 20))
        cases.append(_bytes_case("mesh", f"{tag}/nul_bytes", f"nul{ext}", b"\0" * 1000))
    for fmt, data in good.items():
        suffix = WRITERS[fmt][0]
        for frac in (0.02, 0.5, 0.97):
            cut = data[: int(len(data) * frac)]
            cases.append(
                _bytes_case(
                    "mesh", f"{fmt}/truncated_{int(frac * 100)}", f"trunc{int(frac * 100)}_{fmt}{suffix}", cut, n
                )
            )
    ply = good["ply_ascii"].decode()
    cases += [
        _bytes_case(
            "mesh",
            "ply_ascii/more_vertices_declared",
            "lie_v.ply",
            ply.replace(f"element vertex {n}", f"element vertex {n + 100}").encode(),
            n,
        ),
        _bytes_case(
            "mesh",
            "ply_ascii/fewer_vertices_declared",
            "lie_v2.ply",
            ply.replace(f"element vertex {n}", f"element vertex {n - 10}").encode(),
            n,
        ),
        _bytes_case(
            "mesh",
            "ply_ascii/more_faces_declared",
            "lie_f.ply",
            ply.replace(f"element face {len(F)}", f"element face {len(F) + 5}").encode(),
            n,
        ),
        _bytes_case("mesh", "ply_ascii/no_end_header", "noend.ply", ply.replace("end_header\n", "").encode(), n),
        _bytes_case(
            "mesh", "ply_ascii/header_only", "header.ply", ply.split("end_header\n")[0].encode() + b"end_header\n", n
        ),
        _bytes_case(
            "mesh",
            "ply_ascii/unknown_format",
            "fmt.ply",
            ply.replace("format ascii 1.0", "format ebcdic 9.0").encode(),
            n,
        ),
        _bytes_case(
            "mesh",
            "ply_ascii/negative_count",
            "negc.ply",
            ply.replace(f"element vertex {n}", "element vertex -5").encode(),
            n,
        ),
        _bytes_case(
            "mesh",
            "ply_ascii/huge_count",
            "hugec.ply",
            ply.replace(f"element vertex {n}", "element vertex 99999999999999999999").encode(),
            n,
        ),
        _bytes_case("mesh", "ply_ascii/text_coordinate", "textc.ply", ply.replace("\n0.0 ", "\nabc ", 1).encode(), n),
        _bytes_case(
            "mesh",
            "ply_binary/claims_2M_faces",
            "big2m.ply",
            lambda: _ply_binary(V, F).replace(f"element face {len(F)}".encode(), b"element face 2000000"),
            n,
        ),
        _bytes_case("mesh", "ply_binary/2M_faces_real", "real2m.ply", lambda: _two_million_faces(), 1000),
        _bytes_case(
            "mesh",
            "stl/claims_2M_faces",
            "big2m.stl",
            lambda: _stl(V, F)[:80] + struct.pack("<I", 2_000_000) + _stl(V, F)[84:],
            n,
        ),
        _bytes_case(
            "mesh",
            "stl/count_lies",
            "lie.stl",
            lambda: _stl(V, F)[:80] + struct.pack("<I", len(F) + 7) + _stl(V, F)[84:],
            n,
        ),
        _bytes_case(
            "mesh",
            "off/fewer_faces_present",
            "lie_f.off",
            lambda: b"\n".join(_off(V, F).split(b"\n")[: 2 + n + len(F) // 2]) + b"\n",
            n,
        ),
        _bytes_case(
            "mesh",
            "off/more_vertices_declared",
            "lie_v.off",
            lambda: _off(V, F).replace(f"{n} {len(F)} 0".encode(), f"{n + 50} {len(F)} 0".encode(), 1),
            n,
        ),
        _bytes_case("mesh", "off/no_magic", "nomagic.off", lambda: _off(V, F)[4:], n),
        _bytes_case("mesh", "obj/only_comments", "comments.obj", b"# nothing\n# here\n"),
        _bytes_case("mesh", "gltf/broken_json", "broken.gltf", b'{"asset": {"version": "2.0"}, "meshes": ['),
        _bytes_case(
            "mesh",
            "gltf/missing_buffer",
            "nobuf.gltf",
            json.dumps(
                {
                    "asset": {"version": "2.0"},
                    "scene": 0,
                    "scenes": [{"nodes": [0]}],
                    "nodes": [{"mesh": 0}],
                    "meshes": [{"primitives": [{"attributes": {"POSITION": 0}}]}],
                    "accessors": [{"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3"}],
                    "bufferViews": [{"buffer": 0, "byteLength": 36}],
                    "buffers": [{"uri": "missing.bin", "byteLength": 36}],
                }
            ).encode(),
        ),
        _bytes_case("mesh", "gltf/deep_json", "deep.gltf", b"[" * 100000 + b"]" * 100000),
        _bytes_case(
            "mesh",
            "glb/accessor_count_lies",
            "acc.glb",
            lambda: _glb(V, F).replace(f'"count": {n},'.encode(), f'"count": {n * 50},'.encode()),
            n,
        ),
        _bytes_case("mesh", "glb/wrong_magic", "magic.glb", lambda: b"glTX" + _glb(V, F)[4:], n),
    ]
    # bad indices, per text format
    big = n + 10
    for label, bad in (("out_of_range", big), ("negative", -5)):
        Fb = F.copy()
        Fb[3, 1] = bad
        cases.append(_bytes_case("mesh", f"ply_ascii/index_{label}", f"idx_{label}.ply", _ply_ascii(V, Fb), n))
        cases.append(_bytes_case("mesh", f"ply_binary/index_{label}", f"idxb_{label}.ply", _ply_binary(V, Fb), n))
        cases.append(_bytes_case("mesh", f"off/index_{label}", f"idx_{label}.off", _off(V, Fb), n))
        cases.append(
            _bytes_case("mesh", f"glb/index_{label}", f"idx_{label}.glb", _glb(V, np.where(Fb < 0, 2**31, Fb)), n)
        )
    obj = _obj(V, F).decode()
    cases += [
        _bytes_case("mesh", "obj/index_0", "idx0.obj", obj.replace(f"f {F[0, 0] + 1} ", "f 0 ", 1).encode(), n),
        _bytes_case("mesh", "obj/index_out_of_range", "idxbig.obj", (obj + f"f 1 2 {n + 40}\n").encode(), n),
        _bytes_case("mesh", "obj/negative_beyond_start", "idxneg.obj", (obj + f"f 1 2 -{n + 40}\n").encode(), n),
        _bytes_case(
            "mesh", "obj/relative_indices", "rel.obj", (obj + "v 0 0 2\nf -1 -2 -3\n").encode(), n + 1, valid=True
        ),
        _bytes_case("mesh", "obj/text_index", "idxtext.obj", (obj + "f a b c\n").encode(), n),
        _bytes_case("mesh", "obj/nan_text", "nantext.obj", obj.replace("v ", "v nan ", 1).encode(), n),
    ]
    return [Case(c.kind, c.name, c.build, c.n_vertices, c.valid) for c in cases]


def _two_million_faces() -> bytes:
    """A real binary PLY of 1000 vertices and 2,000,000 faces (about 26 MB, written fast)."""
    V = np.random.default_rng(0).normal(size=(1000, 3))
    head = (
        b"ply\nformat binary_little_endian 1.0\nelement vertex 1000\nproperty double x\nproperty double y\n"
        b"property double z\nelement face 2000000\nproperty list uchar int vertex_indices\nend_header\n"
    )
    rec = np.zeros(2_000_000, dtype=[("c", "u1"), ("i", "<i4", 3)])
    rec["c"] = 3
    rec["i"] = np.random.default_rng(1).integers(0, 1000, size=(2_000_000, 3))
    return head + V.astype("<f8").tobytes() + rec.tobytes()


def _path_cases() -> list[Case]:
    V, F = sphere()
    data = _ply_binary(V, F)
    n = len(V)

    def named(filename):
        def build(folder: Path) -> Path:
            p = folder / filename
            p.write_bytes(data)
            return p

        return build

    def folder_case(folder: Path) -> Path:
        p = folder / "a_folder.ply"
        p.mkdir()
        return p

    def fifo_case(folder: Path) -> Path:
        p = folder / "pipe.ply"
        os.mkfifo(p)
        return p

    def loop_case(folder: Path) -> Path:
        a, b = folder / "loop_a.ply", folder / "loop_b.ply"
        a.symlink_to(b)
        b.symlink_to(a)
        return a

    def missing(folder: Path) -> Path:
        return folder / "missing.ply"

    def no_suffix(folder: Path) -> Path:
        p = folder / "mesh"
        p.write_bytes(data)
        return p

    def wrong_suffix(folder: Path) -> Path:
        p = folder / "mesh.txt"
        p.write_bytes(data)
        return p

    def ply_as_obj(folder: Path) -> Path:
        p = folder / "really_ply.obj"
        p.write_bytes(data)
        return p

    cases = [
        Case("mesh", "path/unicode", named("sphère_✓_网格.ply"), n, valid=True),
        Case("mesh", "path/spaces", named("my mesh file.ply"), n, valid=True),
        Case("mesh", "path/leading_dash", named("-dash.ply"), n, valid=True),
        Case("mesh", "path/folder", folder_case, n),
        Case("mesh", "path/missing", missing, n),
        Case("mesh", "path/symlink_loop", loop_case, n),
        Case("mesh", "path/no_suffix", no_suffix, n),
        Case("mesh", "path/unknown_suffix", wrong_suffix, n),
        Case("mesh", "path/ply_named_obj", ply_as_obj, n),
        Case("mesh", "path/unreadable", named("secret.ply"), n, patch="unreadable"),
    ]
    if hasattr(os, "mkfifo"):
        cases.append(Case("mesh", "path/fifo", fifo_case, n))
    return cases


def mesh_cases() -> list[Case]:
    """Every mesh input: each broken geometry in every format, raw-byte cases and path cases."""
    cases: list[Case] = []
    for gname, (V, F, valid) in geometry_cases().items():
        for fmt, (suffix, writer) in WRITERS.items():
            if fmt == "stl" and len(F) == 0 and len(V):
                continue  # STL cannot hold a point cloud
            if fmt == "stl" and gname in ("isolated_vertices", "duplicate_vertices"):
                continue  # STL has no shared vertices: these are other cases there
            cases.append(
                _bytes_case(
                    "mesh",
                    f"{fmt}/{gname}",
                    f"{gname}_{fmt}{suffix}",
                    (lambda V=V, F=F, w=writer: w(V, F)),
                    len(V),
                    valid,
                )
            )
    return cases + _raw_mesh_cases() + _path_cases()


# ------------------------------------------------------------------ map, gt, field cases
def _npz_case(kind: str, name: str, arrays: dict, n: int = 162, filename: str | None = None) -> Case:
    def build(folder: Path) -> Path:
        p = folder / (filename or f"{kind}_{name.replace('/', '_')}.npz")
        with open(p, "wb") as fh:
            np.savez(fh, **arrays)
        return p

    return Case(kind, name, build, n)


#: map-file cases that are fine: another integer dtype holding the same vertex ids
VALID_MAPS = {"map_uint8"}
#: field cases that are fine: per-vertex blocks, a mask, large but finite values
VALID_FIELDS = {"3d", "bool", "huge_values"}
#: manifest cases nrp handles sensibly: repeated ids get suffixes, ids are made safe file names,
#: a CSV is read whatever its suffix
VALID_MANIFESTS = {"duplicate_ids", "id_with_slash", "unknown_suffix"}


def map_cases(kind: str = "map", n: int = 162) -> list[Case]:
    """Broken map files (``kind`` 'map' or 'gt': a ground truth is a map file too)."""
    ident = np.arange(n, dtype=np.int64)
    conf = np.ones(n, np.float32)
    arrs: dict[str, dict] = {
        "no_map_key": {"confidence": conf},
        "map_float": {"map": ident.astype(float) + 0.5, "confidence": conf},
        "map_strings": {"map": ident.astype(str), "confidence": conf},
        "map_2d": {"map": ident.reshape(-1, 2), "confidence": conf},
        "map_nan": {"map": np.full(n, np.nan), "confidence": conf},
        "map_below_minus_one": {"map": np.full(n, -7, np.int64), "confidence": conf},
        "map_int64_min": {"map": np.full(n, np.iinfo(np.int64).min), "confidence": conf},
        "map_out_of_range": {"map": ident + 10_000, "confidence": conf},
        "map_too_short": {"map": ident[:10], "confidence": conf[:10]},
        "map_too_long": {"map": np.arange(2 * n), "confidence": np.ones(2 * n, np.float32)},
        "map_empty": {"map": np.zeros(0, np.int64), "confidence": np.zeros(0, np.float32)},
        "map_all_minus_one": {"map": np.full(n, -1, np.int64), "confidence": np.zeros(n, np.float32)},
        "map_bool": {"map": np.ones(n, bool), "confidence": conf},
        "map_uint8": {"map": ident.astype(np.uint8), "confidence": conf},
        "map_object": {"map": np.array([None] * n, dtype=object), "confidence": conf},
        "confidence_wrong_length": {"map": ident, "confidence": conf[:5]},
        "confidence_strings": {"map": ident, "confidence": np.array(["x"] * n)},
        "confidence_nan": {"map": ident, "confidence": np.full(n, np.nan, np.float32)},
        "confidence_above_one": {"map": ident, "confidence": np.full(n, 7.0, np.float32)},
        "confidence_negative": {"map": ident, "confidence": np.full(n, -1.0, np.float32)},
        "topk_index_without_prob": {"map": ident, "confidence": conf, "topk_index": ident[:, None]},
        "topk_prob_without_index": {"map": ident, "confidence": conf, "topk_prob": conf[:, None]},
        "topk_shape_mismatch": {
            "map": ident,
            "confidence": conf,
            "topk_index": np.c_[ident, ident],
            "topk_prob": np.ones((n, 3), np.float32),
        },
        "topk_out_of_range": {
            "map": ident,
            "confidence": conf,
            "topk_index": np.c_[ident, ident + 10_000],
            "topk_prob": np.full((n, 2), 0.5, np.float32),
        },
        "topk_below_minus_one": {
            "map": ident,
            "confidence": conf,
            "topk_index": np.full((n, 2), -3),
            "topk_prob": np.full((n, 2), 0.5, np.float32),
        },
        "topk_prob_nan": {
            "map": ident,
            "confidence": conf,
            "topk_index": np.c_[ident, ident],
            "topk_prob": np.full((n, 2), np.nan, np.float32),
        },
        "topk_prob_negative": {
            "map": ident,
            "confidence": conf,
            "topk_index": np.c_[ident, ident],
            "topk_prob": np.full((n, 2), -0.5, np.float32),
        },
        "topk_wrong_rows": {
            "map": ident,
            "confidence": conf,
            "topk_index": np.zeros((3, 2), np.int64),
            "topk_prob": np.full((3, 2), 0.5, np.float32),
        },
        "meta_not_json": {"map": ident, "confidence": conf, "meta": np.array("{not json")},
    }
    cases = [_npz_case(kind, name, a, n) for name, a in arrs.items()]
    cases = [Case(c.kind, c.name, c.build, c.n_vertices, valid=c.name in VALID_MAPS) for c in cases]
    cases += [
        _bytes_case(kind, "empty_file", f"{kind}_empty.npz", b"", n),
        _bytes_case(kind, "garbage", f"{kind}_garbage.npz", np.random.default_rng(5).bytes(2000), n),
        _bytes_case(
            kind, "truncated_zip", f"{kind}_trunc.npz", lambda: _saved_npz({"map": ident, "confidence": conf})[:200], n
        ),
        _bytes_case(
            kind,
            "pickle_object",
            f"{kind}_pickle.npz",
            lambda: _saved_npz({"map": np.array([{"a": 1}] * n, dtype=object)}),
            n,
        ),
        _bytes_case(kind, "a_npy_named_npz", f"{kind}_npy.npz", lambda: _saved_npy(ident), n),
    ]
    if kind == "gt":
        cases += [
            _bytes_case(kind, "vts_text_garbage", "gt_garbage.vts", b"one\ntwo\n", n),
            _bytes_case(kind, "vts_negative", "gt_neg.vts", b"-5\n" * n, n),
            _bytes_case(kind, "vts_floats", "gt_float.vts", b"1.5\n" * n, n),
            _bytes_case(kind, "vts_nan", "gt_nan.vts", b"nan\n" * n, n),
            _bytes_case(kind, "vts_empty", "gt_empty.vts", b"", n),
            _bytes_case(kind, "vts_huge_values", "gt_huge.vts", b"99999999999999999999999\n" * n, n),
            _bytes_case(kind, "map_text_wrong_length", "gt_short.map", b"1\n2\n3\n", n),
            _bytes_case(kind, "unknown_suffix", "gt.xyz", b"1\n", n),
        ]
    return cases


def _saved_npz(arrays: dict) -> bytes:
    import io

    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()


def _saved_npy(a: np.ndarray) -> bytes:
    import io

    buf = io.BytesIO()
    np.save(buf, a)
    return buf.getvalue()


def field_cases(n: int = 162) -> list[Case]:
    """Broken ``--field`` files for ``nrp transfer`` (the source has ``n`` vertices)."""
    arrs = {
        "wrong_length": np.ones((n - 1, 3)),
        "too_long": np.ones((n + 5, 3)),
        "empty": np.zeros((0, 3)),
        "all_inf": np.full((n, 3), np.inf),
        "all_nan": np.full((n, 3), np.nan),
        "some_nan": np.r_[np.full((1, 3), np.nan), np.ones((n - 1, 3))],
        "strings": np.array([["a", "b", "c"]] * n),
        "object": np.array([None] * n, dtype=object),
        "scalar": np.array(3.0),
        "3d": np.ones((n, 2, 2)),
        "complex": np.ones((n, 3), complex),
        "bool": np.ones((n, 3), bool),
        "huge_values": np.full((n, 3), 1e308),
    }
    cases = [
        _bytes_case("field", name, f"field_{name}.npy", (lambda a=a: _saved_npy(a)), n, valid=name in VALID_FIELDS)
        for name, a in arrs.items()
    ]
    cases += [
        _bytes_case("field", "garbage", "field_garbage.npy", np.random.default_rng(6).bytes(500), n),
        _bytes_case("field", "empty_file", "field_emptyfile.npy", b"", n),
        _bytes_case("field", "truncated", "field_trunc.npy", lambda: _saved_npy(np.ones((n, 3)))[:150], n),
        _bytes_case("field", "npz_given", "field.npz", lambda: _saved_npz({"a": np.ones((n, 3))}), n),
        _bytes_case(
            "field",
            "header_lies",
            "field_lies.npy",
            lambda: _saved_npy(np.ones((n, 3))).replace(f"({n}, 3)".encode(), f"({n * 1000}, 3)".encode()),
            n,
        ),
    ]
    return cases


# ----------------------------------------------------------------------------- models
def model_cases(good: Path) -> list[Case]:
    """Broken model files, derived from the good model file ``good`` (written by the test)."""

    def edited(name: str, edit: Callable[[dict, dict], None]) -> Case:
        def build(folder: Path) -> Path:
            with np.load(good, allow_pickle=False) as z:
                arrays = {k: z[k] for k in z.files}
            cfg = json.loads(str(arrays["config"]))
            edit(cfg, arrays)
            if "config" in arrays:
                arrays["config"] = np.array(json.dumps(cfg))
            p = folder / f"model_{name}.npz"
            with open(p, "wb") as fh:
                np.savez(fh, **arrays)
            return p

        return Case("model", name, build)

    def drop_param(cfg, arrays):
        arrays.pop(next(k for k in arrays if k != "config"))

    def nan_param(cfg, arrays):
        k = next(k for k in arrays if k != "config")
        arrays[k] = np.full_like(arrays[k], np.nan)

    def reshape_param(cfg, arrays):
        k = next(k for k in arrays if k != "config")
        arrays[k] = arrays[k].reshape(-1)[:3]

    def no_config(cfg, arrays):
        arrays.pop("config")
        arrays["config_gone"] = np.array(1)

    cases = [
        edited("version_string", lambda c, a: c.update(version="1")),
        edited("version_float", lambda c, a: c.update(version=1.5)),
        edited("layers_not_dicts", lambda c, a: c.update(layers=["fc"])),
        edited("layer_without_in", lambda c, a: c["layers"][0].pop("in", None)),
        edited("no_features", lambda c, a: c.pop("features")),
        edited("n_reference_string", lambda c, a: c.update(n_reference="30")),
        edited("n_reference_negative", lambda c, a: c.update(n_reference=-3)),
        edited("n_wks_huge", lambda c, a: c["features"].update(n_wks=10**9)),
        edited("n_eig_zero", lambda c, a: c["features"].update(n_eig=0)),
        edited("format_foreign", lambda c, a: c.update(format="keras")),
        edited("parameter_missing", drop_param),
        edited("parameter_nan", nan_param),
        edited("parameter_wrong_shape", reshape_param),
        edited("no_config", no_config),
        _bytes_case("model", "empty_file", "model_empty.npz", b""),
        _bytes_case("model", "garbage", "model_garbage.npz", np.random.default_rng(7).bytes(3000)),
        _bytes_case(
            "model",
            "pickle_inside",
            "model_pickle.npz",
            lambda: _saved_npz({"config": np.array([{"a": 1}], dtype=object)}),
        ),
        _bytes_case("model", "config_not_json", "model_cfgjson.npz", lambda: _saved_npz({"config": np.array("{oops")})),
        _bytes_case(
            "model",
            "config_deep_json",
            "model_deep.npz",
            lambda: _saved_npz({"config": np.array("[" * 100000 + "]" * 100000)}),
        ),
        _bytes_case(
            "model",
            "a_map_file",
            "model_map.npz",
            lambda: _saved_npz({"map": np.arange(10), "confidence": np.ones(10, np.float32)}),
        ),
    ]
    return cases


# --------------------------------------------------------------------------- manifests
def manifest_cases(base: Path) -> list[Case]:
    """Broken batch manifests; rows refer to the good meshes in ``base`` by absolute path
    (the manifest lives elsewhere)."""
    a, b = base / "a.ply", base / "b.ply"

    def text(name: str, filename: str, body: Callable[[Path], str | bytes]) -> Case:
        def build(folder: Path) -> Path:
            p = folder / filename
            content = body(folder)
            p.write_bytes(content if isinstance(content, bytes) else content.encode())
            return p

        return Case("manifest", name, build, valid=name in VALID_MANIFESTS)

    def fifo_row(folder: Path) -> str:
        fifo = folder / "rowpipe.ply"
        os.mkfifo(fifo)
        return f"source,target\n{fifo},{b}\n"

    def folder_row(folder: Path) -> str:
        (folder / "rowdir.ply").mkdir()
        return f"source,target\n{folder / 'rowdir.ply'},{b}\n"

    cases = [
        text("empty_file", "m_empty.csv", lambda f: b""),
        text("header_only", "m_header.csv", lambda f: "source,target\n"),
        text("nul_byte_row", "m_nul.csv", lambda f: f"source,target\n{a}\0,{b}\n".encode()),
        text("deep_json_line", "m_deep.jsonl", lambda f: "[" * 100000 + "]" * 100000 + "\n"),
        text("json_not_object", "m_list.jsonl", lambda f: "[1, 2, 3]\n"),
        text("json_broken", "m_broken.jsonl", lambda f: '{"source": "a.ply", \n'),
        text("json_wrong_types", "m_types.jsonl", lambda f: json.dumps({"source": 5, "target": [1]}) + "\n"),
        text("missing_columns", "m_cols.csv", lambda f: f"mesh,other\n{a},{b}\n"),
        text("missing_file_row", "m_missing.csv", lambda f: f"source,target\n{f / 'nope.ply'},{b}\n"),
        text("dev_zero_row", "m_zero.csv", lambda f: f"source,target\n/dev/zero,{b}\n"),
        text("folder_row", "m_folder.csv", folder_row),
        text("bad_mode", "m_mode.csv", lambda f: f"source,target,mode\n{a},{b},sideways\n"),
        text(
            "bad_options_json",
            "m_opts.jsonl",
            lambda f: json.dumps({"source": str(a), "target": str(b), "options": "{oops"}) + "\n",
        ),
        text(
            "options_not_dict",
            "m_opts2.jsonl",
            lambda f: json.dumps({"source": str(a), "target": str(b), "options": [1]}) + "\n",
        ),
        text("garbage_bytes", "m_garbage.csv", lambda f: np.random.default_rng(8).bytes(2000)),
        text("duplicate_ids", "m_dupid.csv", lambda f: f"source,target,id\n{a},{b},x\n{b},{a},x\n"),
        text("id_with_slash", "m_slash.csv", lambda f: f"source,target,id\n{a},{b},../../escape\n"),
        text("unknown_suffix", "m.xlsx", lambda f: f"source,target\n{a},{b}\n"),
        text("quote_unbalanced", "m_quote.csv", lambda f: f'source,target\n"{a},{b}\n'),
        text("many_columns", "m_wide.csv", lambda f: f"source,target\n{a},{b},x,y,z,w,v\n"),
    ]
    if hasattr(os, "mkfifo"):
        cases.append(text("fifo_row", "m_fifo.csv", fifo_row))

        def fifo_manifest(folder: Path) -> Path:
            p = folder / "manifest_pipe.csv"
            os.mkfifo(p)
            return p

        cases.append(Case("manifest", "manifest_is_fifo", fifo_manifest))
    return cases


# ---------------------------------------------------------------------- options, outputs
#: (command, option, value) for numeric options: nan, inf, negative, zero, huge, text
OPTION_VALUES = ("nan", "inf", "-inf", "-1", "0", "1e308", "1e9", "abc", "")
NUMERIC_OPTIONS = {
    "match": ["--k"],
    "deform": ["--tolerance", "--stretch-radius"],
    "parts": ["-k", "--c0", "--delta", "-r", "--h"],
    "puzzle": ["--min-overlap"],
    "predict": ["-k"],
    "batch": ["--workers", "--max-attempts", "--threads-per-worker"],
    "deform-batch": ["--tolerance"],
}


#: output-path cases: name -> builder(folder) returning the output path to pass
def output_cases() -> dict[str, Callable[[Path], Path | str]]:
    def folder_as_file(folder: Path) -> Path:
        p = folder / "out_dir.npz"
        p.mkdir()
        return p

    def read_only(folder: Path) -> Path:
        d = folder / "ro"
        d.mkdir()
        return d / "out.npz"

    def file_as_folder(folder: Path) -> Path:
        p = folder / "plain.txt"
        p.write_text("x")
        return p / "out.npz"

    return {
        "folder_given": folder_as_file,
        "read_only_folder": read_only,
        "under_proc": lambda f: "/proc/nrp_out.npz",
        "file_as_parent": file_as_folder,
        "no_extension": lambda f: f / "out",
        "wrong_extension": lambda f: f / "out.xyz",
        "empty_string": lambda f: "",
    }
