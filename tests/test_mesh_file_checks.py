"""Mesh files whose content contradicts their header are refused with one clear error;
consistent files (quads, binary PLY, comments, relative OBJ indices) still load."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from nrp_core.errors import NRPInputError
from nrp_core.mesh import read_mesh_arrays


@pytest.fixture(scope="module")
def sphere():
    s = trimesh.creation.icosphere(2)
    return np.asarray(s.vertices), np.asarray(s.faces)


def _ascii_ply(V, F, n_v=None, n_f=None):
    head = (
        f"ply\nformat ascii 1.0\nelement vertex {len(V) if n_v is None else n_v}\nproperty float x\n"
        f"property float y\nproperty float z\nelement face {len(F) if n_f is None else n_f}\n"
        "property list uchar int vertex_indices\nend_header\n"
    )
    return head + "".join(f"{x} {y} {z}\n" for x, y, z in V) + "".join(f"3 {a} {b} {c}\n" for a, b, c in F)


def _off(V, F, n_v=None, n_f=None):
    return (
        f"OFF\n# a comment\n{len(V) if n_v is None else n_v} {len(F) if n_f is None else n_f} 0\n"
        + "".join(f"{x} {y} {z}\n" for x, y, z in V)
        + "".join(f"3 {a} {b} {c}\n" for a, b, c in F)
    )


def _obj(V, F, base=1):
    return "".join(f"v {x} {y} {z}\n" for x, y, z in V) + "".join(
        f"f {a + base} {b + base} {c + base}\n" for a, b, c in F
    )


def test_consistent_files_load_in_file_order(tmp_path, sphere):
    V, F = sphere
    for name, text in (("a.ply", _ascii_ply(V, F)), ("a.off", _off(V, F)), ("a.obj", _obj(V, F))):
        (tmp_path / name).write_text(text)
        v, f = read_mesh_arrays(tmp_path / name)
        assert np.allclose(v, V, atol=1e-6) and np.array_equal(f, F), name
    # relative (negative) OBJ indices and quads are fine
    (tmp_path / "quad.obj").write_text("v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf -4 -3 -2 -1\n")
    assert read_mesh_arrays(tmp_path / "quad.obj")[1].shape == (2, 3)
    (tmp_path / "quad.off").write_text("OFF\n4 1 0\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n4 0 1 2 3\n")
    assert read_mesh_arrays(tmp_path / "quad.off")[1].shape == (2, 3)
    # binary PLY as trimesh writes it
    trimesh.Trimesh(V, F, process=False).export(tmp_path / "b.ply")
    assert read_mesh_arrays(tmp_path / "b.ply")[0].shape == V.shape


@pytest.mark.parametrize(
    "case",
    ["ply_truncated", "ply_claims_more", "off_half_faces", "obj_zero_index", "obj_beyond", "ply_binary_truncated"],
)
def test_files_that_contradict_their_header_are_refused(tmp_path, sphere, case):
    V, F = sphere
    if case == "ply_truncated":
        path, text = tmp_path / "t.ply", _ascii_ply(V, F)
        text = "\n".join(text.splitlines()[: 10 + len(V) // 2]) + "\n"
        words = "data lines"
    elif case == "ply_claims_more":
        path, text, words = tmp_path / "m.ply", _ascii_ply(V, F, n_v=len(V) + 100), "data lines"
    elif case == "off_half_faces":
        path, text = tmp_path / "h.off", _off(V, F)
        text = "\n".join(text.splitlines()[: 3 + len(V) + len(F) // 2]) + "\n"
        words = f"{len(F) // 2} faces"
    elif case == "obj_zero_index":
        path, text, words = tmp_path / "z.obj", _obj(V, F, base=0), "face index 0"
    elif case == "obj_beyond":
        path, text, words = tmp_path / "x.obj", _obj(V, F) + f"f 1 2 {len(V) + 5}\n", "only"
    else:
        path = tmp_path / "bt.ply"
        trimesh.Trimesh(V, F, process=False).export(path)
        data = path.read_bytes()
        path.write_bytes(data[: len(data) // 3])
        words = "bytes of data"
    if case != "ply_binary_truncated":
        path.write_text(text)
    with pytest.raises(NRPInputError) as err:
        read_mesh_arrays(path)
    msg = str(err.value)
    assert msg.startswith(f"cannot read '{path}'") and words in msg and "Fix:" in msg, msg


def _binary_ply_header(n_v: int, n_f: int) -> bytes:
    return (
        f"ply\nformat binary_little_endian 1.0\nelement vertex {n_v}\nproperty float x\nproperty float y\n"
        f"property float z\nelement face {n_f}\nproperty list uchar int vertex_indices\nend_header\n"
    ).encode()


def test_a_five_million_face_file_is_refused_before_parsing(tmp_path):
    """A real 5M-face binary PLY (1M vertices, 77 MB, written by numpy in about a second)."""
    import time

    n_f, n_v = 5_000_000, 1_000_000
    rng = np.random.default_rng(0)
    faces = np.zeros(n_f, dtype=[("n", "u1"), ("i", "<i4", (3,))])
    faces["n"] = 3
    faces["i"] = rng.integers(0, n_v, size=(n_f, 3))
    path = tmp_path / "big.ply"
    with open(path, "wb") as fh:
        fh.write(_binary_ply_header(n_v, n_f))
        fh.write(rng.random((n_v, 3), dtype=np.float32).tobytes())
        fh.write(faces.tobytes())
    t0 = time.perf_counter()
    with pytest.raises(NRPInputError) as err:
        read_mesh_arrays(path)
    assert time.perf_counter() - t0 < 5.0
    msg = str(err.value)
    assert "5,000,000 faces" in msg and "limit is 4,000,000" in msg and "decimate" in msg and "NRP_MAX_FACES" in msg


@pytest.mark.parametrize("fmt", ["ply", "off", "obj", "stl"])
def test_declared_or_counted_sizes_above_the_limits_are_refused(tmp_path, sphere, fmt, monkeypatch):
    V, F = sphere
    path = tmp_path / f"s.{fmt}"
    if fmt == "ply":
        path.write_text(_ascii_ply(V, F))
    elif fmt == "off":
        path.write_text(_off(V, F))
    elif fmt == "obj":
        path.write_text(_obj(V, F))
    else:
        trimesh.Trimesh(V, F, process=False).export(path)
    assert read_mesh_arrays(path)[1].shape == F.shape
    monkeypatch.setenv("NRP_MAX_FACES", str(len(F) - 1))  # the CLI's way to change the limit
    with pytest.raises(NRPInputError, match=f"limit is {len(F) - 1:,}.*NRP_MAX_FACES"):
        read_mesh_arrays(path)
    monkeypatch.delenv("NRP_MAX_FACES")
    if fmt != "stl":  # STL stores triangles only
        with pytest.raises(NRPInputError, match="vertices; the limit is 100"):
            read_mesh_arrays(path, max_vertices=100)
    monkeypatch.setenv("NRP_MAX_FACES", "many")
    with pytest.raises(NRPInputError, match="NRP_MAX_FACES='many' is not a positive whole number"):
        read_mesh_arrays(path)


def test_truncated_binary_stl_and_broken_gltf_are_named(tmp_path, sphere):
    V, F = sphere
    stl = tmp_path / "t.stl"
    trimesh.Trimesh(V, F, process=False).export(stl)
    stl.write_bytes(stl.read_bytes()[: 84 + 50 * 10])
    with pytest.raises(NRPInputError, match=f"declares {len(F)} triangles"):
        read_mesh_arrays(stl)
    good = tmp_path / "g.gltf"
    trimesh.Trimesh(V, F, process=False).export(good)
    assert read_mesh_arrays(good)[0].shape == V.shape
    for name, text, words in (
        ("truncated.gltf", good.read_text()[:40], "not valid JSON"),
        ("nested.gltf", "[" * 100000 + "]" * 100000, "corrupt or malformed"),
        ("list.gltf", "[1, 2]", "not an object"),
        (
            "nobin.gltf",
            '{"asset": {"version": "2.0"}, "buffers": [{"uri": "gone.bin", "byteLength": 8}]}',
            "'gone.bin', which is missing",
        ),
    ):
        (tmp_path / name).write_text(text)
        with pytest.raises(NRPInputError) as err:
            read_mesh_arrays(tmp_path / name)
        assert words in str(err.value) and "Fix:" in str(err.value), str(err.value)
        assert "FileNotFoundError" not in str(err.value)
