"""Input files that cannot be read are refused before reading, with words that say why:
a folder, a FIFO, a device, a symbolic link loop, a dangling link, an unreadable file, a
missing file, a file above the size limit of its kind. Through the library and through the
commands that read meshes, maps, fields, models and manifests (exit 2, one ``error:`` line,
no traceback, nothing written). Every input is generated in ``tmp_path``."""

from __future__ import annotations

import os
import threading
from pathlib import Path

import numpy as np
import pytest
import trimesh

from nrp_core import input_files
from nrp_core.cli import main
from nrp_core.errors import NRPInputError
from nrp_core.input_files import check_input_file, open_input, read_input_bytes, read_input_text
from nrp_core.mesh.io import save_mesh


def _sphere(path: Path) -> Path:
    m = trimesh.creation.icosphere(2)
    save_mesh(path, np.asarray(m.vertices), np.asarray(m.faces))
    return path


@pytest.fixture()
def bad_paths(tmp_path) -> dict[str, tuple[Path, str]]:
    """name -> (path, words the message must hold)."""
    if not hasattr(os, "mkfifo") or not Path("/dev/zero").exists():
        pytest.skip("needs POSIX FIFOs and /dev/zero")
    folder = tmp_path / "a_folder.ply"
    folder.mkdir()
    fifo = tmp_path / "pipe.ply"
    os.mkfifo(fifo)
    loop_a, loop_b = tmp_path / "loop_a.ply", tmp_path / "loop_b.ply"
    loop_a.symlink_to(loop_b)
    loop_b.symlink_to(loop_a)
    dangling = tmp_path / "dangling.ply"
    dangling.symlink_to(tmp_path / "gone.ply")
    return {
        "missing": (tmp_path / "missing.ply", "no such file"),
        "folder": (folder, "is a folder"),
        "fifo": (fifo, "FIFO"),
        "device": (Path("/dev/zero"), "character device"),
        "loop": (loop_a, "symbolic link loop"),
        "dangling": (dangling, "symbolic link to a file that does not exist"),
        "file_as_folder": (tmp_path / "x.txt" / "m.ply", "no such file"),
    }


def _in_thread(fn, timeout: float = 10.0):
    """Run ``fn()`` in a thread; fail (instead of hanging the suite) when it takes longer than ``timeout``."""
    box: dict = {}

    def target():
        try:
            box["value"] = fn()
        except BaseException as exc:  # noqa: BLE001 - handed to the test
            box["error"] = exc

    t = threading.Thread(target=target, daemon=True)
    t.start()
    t.join(timeout)
    assert not t.is_alive(), "the read blocked"
    if "error" in box:
        raise box["error"]
    return box.get("value")


@pytest.mark.parametrize("case", ["missing", "folder", "fifo", "device", "loop", "dangling", "file_as_folder"])
def test_unreadable_paths_are_named_before_reading(bad_paths, tmp_path, case):
    if case == "file_as_folder":
        (tmp_path / "x.txt").write_text("x")
    path, words = bad_paths[case]
    for fn in (check_input_file, open_input, read_input_bytes):
        with pytest.raises(NRPInputError) as err:
            _in_thread(lambda fn=fn: fn(path, "mesh"))
        msg = str(err.value)
        assert words.lower() in msg.lower() and "Fix:" in msg and str(path) in msg, msg
        assert "corrupt" not in msg


def test_permission_denied_is_not_called_corrupt(tmp_path, monkeypatch):
    p = tmp_path / "secret.ply"
    p.write_text("ply\n")
    if os.geteuid() != 0:  # a real unreadable file where permissions apply
        p.chmod(0)
        with pytest.raises(NRPInputError, match="permission denied"):
            check_input_file(p, "mesh")
        p.chmod(0o600)
    monkeypatch.setattr(input_files.os, "access", lambda path, mode: False)
    with pytest.raises(NRPInputError, match="permission denied.*chmod"):
        check_input_file(p, "mesh")

    def refuse(*a, **k):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(input_files.os, "access", lambda path, mode: True)
    monkeypatch.setattr(input_files.os, "open", refuse)
    with pytest.raises(NRPInputError, match="permission denied"):
        read_input_bytes(p, "mesh")


def test_size_limit_is_checked_before_reading(tmp_path, monkeypatch):
    p = tmp_path / "big.csv"
    with open(p, "wb") as fh:  # sparse: 3 GB on paper, no disk used
        fh.truncate(3 * (1 << 30))
    with pytest.raises(
        NRPInputError, match=r"3\.0 GB, above the 64\.0 MB limit for a manifest.*MAX_BYTES\['manifest'\]"
    ):
        read_input_bytes(p, "manifest")
    with pytest.raises(NRPInputError, match="above the 2.0 GB limit for a mesh"):
        check_input_file(p, "mesh")
    small = tmp_path / "small.txt"
    small.write_bytes(b"x" * 100)
    with pytest.raises(NRPInputError, match="100 bytes, above the 10 bytes limit"):
        check_input_file(small, "field", max_bytes=10)
    monkeypatch.setitem(input_files.MAX_BYTES, "field", 50)
    with pytest.raises(NRPInputError, match="limit for a field"):
        read_input_bytes(small, "field")


def test_good_files_read_and_text_errors_name_the_encoding(tmp_path):
    p = tmp_path / "ok.txt"
    p.write_bytes(b"\xef\xbb\xbfsource,target\n")
    assert read_input_bytes(p) == p.read_bytes()
    assert read_input_text(p, "manifest", encoding="utf-8-sig") == "source,target\n"
    with open_input(p) as fh:
        assert fh.read(3) == b"\xef\xbb\xbf"
    (tmp_path / "latin.txt").write_bytes(b"caf\xe9\n")
    with pytest.raises(NRPInputError, match="not UTF-8 text.*byte 3"):
        read_input_text(tmp_path / "latin.txt", "manifest", encoding="utf-8-sig")
    with pytest.raises(NRPInputError, match="NUL byte"):
        check_input_file("a\x00b.ply", "mesh")


def _cli(capsys, argv: list[str]) -> tuple[int, str]:
    code = _in_thread(lambda: main(["--quiet", *argv]), timeout=60)
    err = capsys.readouterr().err
    return code, err


@pytest.mark.parametrize("case", ["missing", "folder", "fifo", "device", "loop"])
def test_commands_refuse_bad_paths_with_one_error_line(bad_paths, tmp_path, capsys, case):
    bad, words = bad_paths[case]
    mesh = _sphere(tmp_path / "ok.ply")
    np.save(tmp_path / "field.npy", np.zeros(162))
    out = tmp_path / "out"
    calls = {
        "info mesh": ["info", str(bad)],
        "match source": ["match", str(bad), str(mesh), "-o", str(out / "m.npz")],
        "evaluate map": ["evaluate", str(bad), str(tmp_path / "gt.txt"), str(mesh)],
        "transfer field": [
            "transfer",
            str(tmp_path / "m.npz"),
            str(mesh),
            str(mesh),
            "--field",
            str(bad),
            "-o",
            str(out / "f.npy"),
        ],
        "predict model": ["predict", str(bad), str(mesh), "-o", str(out / "p.npz")],
        "batch manifest": ["batch", str(bad), "-o", str(out / "batch")],
        "deform-batch manifest": ["deform-batch", str(bad), "-o", str(out / "r.json")],
    }
    for name, argv in calls.items():
        code, err = _cli(capsys, argv)
        lines = [ln for ln in err.splitlines() if ln.startswith("error:")]
        assert code == 2, (name, err)
        assert len(lines) == 1 and words.lower() in lines[0].lower() and "Fix:" in lines[0], (name, err)
        assert "Traceback" not in err and "internal failure" not in err, (name, err)
    assert not out.exists()  # nothing written, not even an output folder
    assert sorted(p.name for p in tmp_path.iterdir() if p.is_file()) == ["field.npy", "ok.ply"]
