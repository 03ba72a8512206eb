"""Issue #23, part A: bad output paths, bad numeric options, bad map files and empty or
non-finite results, through every command that writes files.

Every refusal must be exit 2 with exactly one ``error:`` line, no traceback, no file
left in the output folder and the input files unchanged; every check here fires before
any matching work, so each test takes well under a second (small icospheres only).
"""

from __future__ import annotations

import hashlib
import json
import os
import stat
from pathlib import Path

import numpy as np
import pytest
from conftest import icosphere

from nrp_core.cli import main
from nrp_core.cli_checks import check_output_path, flag_non_finite, json_safe
from nrp_core.errors import NRPInputError
from nrp_core.maps import Map
from nrp_core.mesh import save_mesh


# ----------------------------------------------------------------------------- helpers
def run_cli(argv: list[str], capsys) -> tuple[int, str, str]:
    """``nrp ARGV`` in-process: ``(exit code, stdout, stderr)`` (argparse's exit included)."""
    capsys.readouterr()
    try:
        code = main([str(a) for a in argv])
    except SystemExit as exc:
        code = int(exc.code)
    out, err = capsys.readouterr()
    return code, out, err


def snapshot(folder: Path) -> dict[str, str]:
    """``{relative path: sha1}`` of every file under ``folder`` (hidden temp files included)."""
    return {
        str(p.relative_to(folder)): hashlib.sha1(p.read_bytes()).hexdigest()
        for p in sorted(folder.rglob("*"))
        if p.is_file()
    }


def assert_refused(argv: list[str], capsys, folder: Path, *words: str) -> str:
    """Run ``argv``; assert exit 2, one ``error:`` line holding ``words`` and 'Fix:', no
    traceback, and ``folder`` exactly as before. Returns the error line."""
    before = snapshot(folder)
    code, out, err = run_cli(argv, capsys)
    lines = [ln for ln in err.splitlines() if ln.startswith("error:")]
    assert code == 2, (code, err)
    assert len(lines) == 1, err
    assert "Traceback" not in err and "Traceback" not in out
    assert "Fix:" in lines[0], lines[0]
    for w in words:
        assert w in lines[0], (w, lines[0])
    assert snapshot(folder) == before, "files were created, changed or left behind"
    return lines[0]


@pytest.fixture
def files(tmp_path):
    """Small inputs in ``tmp_path``: two 162-vertex spheres, an identity map between them,
    a 3-d per-vertex field; returns ``{name: Path}`` plus ``n``."""
    V, F = icosphere(2)
    n = V.shape[0]
    d = {
        "dir": tmp_path,
        "n": n,
        "a": tmp_path / "a.ply",
        "b": tmp_path / "b.ply",
        "map": tmp_path / "map.npz",
        "field": tmp_path / "field.npy",
    }
    save_mesh(d["a"], V, F)
    save_mesh(d["b"], 2.0 * V, F)
    Map(np.arange(n), np.ones(n)).save(d["map"])
    np.save(d["field"], np.ones((n, 3)))
    return d


def _tiny_meshes(tmp_path) -> dict[str, Path]:
    """A single triangle, a quad (2 triangles) and a tetrahedron."""
    shapes = {
        "triangle": (np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], float), np.array([[0, 1, 2]])),
        "quad": (np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], float), np.array([[0, 1, 2], [0, 2, 3]])),
        "tetrahedron": (
            np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], float),
            np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]]),
        ),
    }
    out = {}
    for name, (V, F) in shapes.items():
        out[name] = tmp_path / f"{name}.ply"
        save_mesh(out[name], V, F)
    return out


# -------------------------------------------------------------------- output paths
#: command line per writing command, OUT = the output path under test
FILE_COMMANDS = {
    "match": lambda f, out: ["match", f["a"], f["b"], "-o", out],
    "parts": lambda f, out: ["parts", f["a"], f["b"], "-o", out],
    "deform": lambda f, out: ["deform", f["map"], f["a"], f["b"], "-o", out],
    "transfer": lambda f, out: ["transfer", f["map"], f["a"], f["b"], "--field", f["field"], "-o", out],
    "evaluate -o": lambda f, out: ["evaluate", f["map"], f["map"], f["b"], "-o", out],
    "evaluate --plot": lambda f, out: ["evaluate", f["map"], f["map"], f["b"], "--plot", out],
    "predict": lambda f, out: ["predict", f["dir"] / "model.npz", f["a"], "-o", out],
    "deform-batch": lambda f, out: ["deform-batch", f["dir"] / "manifest.csv", "-o", out],
    "deform --ply": lambda f, out: ["deform", f["map"], f["a"], f["b"], "-o", f["dir"] / "r.json", "--ply", out],
    "deform --histogram": lambda f, out: [
        "deform",
        f["map"],
        f["a"],
        f["b"],
        "-o",
        f["dir"] / "r.json",
        "--histogram",
        out,
    ],
}
FOLDER_COMMANDS = {
    "puzzle": lambda f, out: ["puzzle", f["a"], f["b"], "-o", out],
    "batch": lambda f, out: ["batch", "--reference", f["a"], "--folder", f["dir"], "-o", out],
    "make-samples": lambda f, out: ["make-samples", "-o", out],
}
SUFFIX = {
    "match": ".npz",
    "parts": ".npz",
    "predict": ".npz",
    "deform": ".json",
    "transfer": ".npy",
    "evaluate -o": ".json",
    "evaluate --plot": ".png",
    "deform-batch": ".json",
    "deform --ply": ".ply",
    "deform --histogram": ".png",
}


@pytest.mark.parametrize("cmd", sorted(FILE_COMMANDS))
def test_a_folder_given_as_the_output_file_is_refused(cmd, files, capsys):
    out = files["dir"] / f"folder{SUFFIX[cmd]}"
    out.mkdir()
    assert_refused(FILE_COMMANDS[cmd](files, out), capsys, files["dir"], "is a folder, not a file")


@pytest.mark.parametrize("cmd", sorted(FILE_COMMANDS))
def test_an_existing_file_used_as_a_folder_is_refused(cmd, files, capsys):
    out = files["a"] / f"x{SUFFIX[cmd]}"  # a.ply is a regular file
    assert_refused(FILE_COMMANDS[cmd](files, out), capsys, files["dir"], "is a file, so it cannot hold the output")


@pytest.mark.parametrize("cmd", sorted(FILE_COMMANDS) + sorted(FOLDER_COMMANDS))
@pytest.mark.parametrize("root", ["/proc", "/sys"])
def test_a_path_under_proc_or_sys_is_refused(cmd, root, files, capsys):
    build = FILE_COMMANDS.get(cmd) or FOLDER_COMMANDS[cmd]
    out = f"{root}/nrp_out{SUFFIX.get(cmd, '')}"
    assert_refused(build(files, out), capsys, files["dir"], f"lies under {root}")


@pytest.mark.parametrize("cmd", sorted(FILE_COMMANDS))
def test_an_extension_the_writer_does_not_know_is_refused(cmd, files, capsys):
    line = assert_refused(FILE_COMMANDS[cmd](files, files["dir"] / "out.xyz"), capsys, files["dir"], "'.xyz'")
    assert SUFFIX[cmd] in line


def test_transfer_without_an_extension_writes_nothing(files, capsys):
    assert_refused(
        FILE_COMMANDS["transfer"](files, files["dir"] / "out"), capsys, files["dir"], "has no extension", ".npy"
    )


def test_deform_with_an_unknown_mesh_extension_leaves_no_side_files(files, capsys):
    assert_refused(FILE_COMMANDS["deform --ply"](files, files["dir"] / "moved.xyz"), capsys, files["dir"], "--ply")
    assert not list(files["dir"].glob("r_*.npy"))


@pytest.mark.parametrize("cmd", sorted(FOLDER_COMMANDS))
def test_an_existing_file_given_as_the_output_folder_is_refused(cmd, files, capsys):
    assert_refused(FOLDER_COMMANDS[cmd](files, files["field"]), capsys, files["dir"], "exists and is not a folder")


@pytest.mark.parametrize("cmd", ["match", "transfer", "deform"])
def test_a_read_only_folder_is_refused(cmd, files, capsys, monkeypatch):
    ro = files["dir"] / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        if os.geteuid() == 0:  # root writes anywhere: stand in for a folder root cannot write either
            import nrp_core.cli_checks as cc

            monkeypatch.setattr(cc, "_can_write_in", lambda folder: Path(folder) != ro)
        assert_refused(FILE_COMMANDS[cmd](files, ro / f"out{SUFFIX[cmd]}"), capsys, files["dir"], "is not writable")
    finally:
        ro.chmod(0o755)


def test_check_output_path_accepts_a_missing_folder_and_creates_nothing(tmp_path):
    p = check_output_path(tmp_path / "new" / "deeper" / "m.npz", (".npz",))
    assert p.name == "m.npz" and not (tmp_path / "new").exists()
    assert check_output_path(tmp_path / "outdir", folder=True) == tmp_path / "outdir"
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(NRPInputError, match="the path is empty"):
        check_output_path("", (".npz",))


def test_a_bad_output_path_fails_before_any_input_is_read(files, capsys, tmp_path):
    # the inputs do not even exist: the output check comes first
    code, _, err = run_cli(["match", tmp_path / "nope.ply", tmp_path / "nope2.ply", "-o", files["dir"]], capsys)
    assert code == 2 and "is a folder" in err


@pytest.mark.parametrize("mask", [0o022, 0o077, 0o002])
def test_output_files_follow_the_umask(mask, tmp_path):
    from nrp_core.fileio import atomic_write_text, save_npz_deterministic

    old = os.umask(mask)
    try:
        atomic_write_text(tmp_path / "a.json", "{}")
        save_npz_deterministic(tmp_path / "b.npz", {"x": np.zeros(3)})
    finally:
        os.umask(old)
    for name in ("a.json", "b.npz"):
        assert stat.S_IMODE((tmp_path / name).stat().st_mode) == 0o666 & ~mask


# ------------------------------------------------------------------ numeric options
NUMERIC = [
    (lambda f: ["match", f["a"], f["b"], "-o", f["dir"] / "m.npz", "--k", "1"], "--k"),
    (lambda f: ["match", f["a"], f["b"], "-o", f["dir"] / "m.npz", "--k", "nan"], "--k"),
    (lambda f: ["match", f["a"], f["b"], "-o", f["dir"] / "m.npz", "--proxy-vertices", "100"], "--proxy-vertices"),
    (lambda f: ["match", f["a"], f["b"], "-o", f["dir"] / "m.npz", "--proxy-vertices", "5e3"], "--proxy-vertices"),
    (
        lambda f: ["deform", f["map"], f["a"], f["b"], "-o", f["dir"] / "r.json", "--stretch-radius", "nan"],
        "--stretch-radius",
    ),
    (
        lambda f: ["deform", f["map"], f["a"], f["b"], "-o", f["dir"] / "r.json", "--stretch-radius", "0"],
        "--stretch-radius",
    ),
    (
        lambda f: ["deform", f["map"], f["a"], f["b"], "-o", f["dir"] / "r.json", "--stretch-radius", "-1"],
        "--stretch-radius",
    ),
    (lambda f: ["deform", f["map"], f["a"], f["b"], "-o", f["dir"] / "r.json", "--tolerance", "inf"], "--tolerance"),
    (lambda f: ["deform", f["map"], f["a"], f["b"], "-o", f["dir"] / "r.json", "--tolerance", "-0.5"], "--tolerance"),
    (lambda f: ["deform-batch", f["dir"] / "m.csv", "-o", f["dir"] / "r.json", "--tolerance", "nan"], "--tolerance"),
    (lambda f: ["puzzle", f["a"], f["b"], "-o", f["dir"] / "pz", "--min-overlap", "nan"], "--min-overlap"),
    (lambda f: ["puzzle", f["a"], f["b"], "-o", f["dir"] / "pz", "--min-overlap", "2"], "--min-overlap"),
    (lambda f: ["parts", f["a"], f["b"], "-o", f["dir"] / "p.npz", "--delta", "1e9"], "--delta"),
    (lambda f: ["parts", f["a"], f["b"], "-o", f["dir"] / "p.npz", "-r", "1e6"], "-r"),
    (lambda f: ["parts", f["a"], f["b"], "-o", f["dir"] / "p.npz", "-r", "nan"], "-r"),
    (lambda f: ["parts", f["a"], f["b"], "-o", f["dir"] / "p.npz", "--c0", "1.5"], "--c0"),
    (lambda f: ["parts", f["a"], f["b"], "-o", f["dir"] / "p.npz", "-k", "0"], "-k"),
    (lambda f: ["parts", f["a"], f["b"], "-o", f["dir"] / "p.npz", "--h", "-3"], "--h"),
    (lambda f: ["predict", f["dir"] / "model.npz", f["a"], "-o", f["dir"] / "m.npz", "-k", "0"], "-k"),
    (
        lambda f: ["batch", "--reference", f["a"], "--folder", f["dir"], "-o", f["dir"] / "bo", "--workers", "-2"],
        "--workers",
    ),
    (
        lambda f: ["batch", "--reference", f["a"], "--folder", f["dir"], "-o", f["dir"] / "bo", "--max-attempts", "0"],
        "--max-attempts",
    ),
    (
        lambda f: [
            "batch",
            "--reference",
            f["a"],
            "--folder",
            f["dir"],
            "-o",
            f["dir"] / "bo",
            "--threads-per-worker",
            "0",
        ],
        "--threads-per-worker",
    ),
    (lambda f: ["train", "--faust", f["dir"], "-o", f["dir"] / "m.npz", "--lr", "nan"], "--lr"),
    (lambda f: ["train", "--faust", f["dir"], "-o", f["dir"] / "m.npz", "--time-limit", "-1"], "--time-limit"),
    (lambda f: ["train", "--faust", f["dir"], "-o", f["dir"] / "m.npz", "--epochs", "0"], "--epochs"),
    (lambda f: ["make-samples", "-o", f["dir"] / "s", "--seed", "-1"], "--seed"),
]


@pytest.mark.parametrize("build, option", NUMERIC, ids=[f"{i}-{o}" for i, (_, o) in enumerate(NUMERIC)])
def test_a_bad_numeric_option_is_a_usage_error_naming_it(build, option, files, capsys):
    line = assert_refused(build(files), capsys, files["dir"], f"argument {option}")
    assert "must be" in line or "is not a" in line


def test_match_k_above_the_vertex_count_is_refused(files, capsys):
    assert_refused(
        ["match", files["a"], files["b"], "-o", files["dir"] / "m.npz", "--k", "200"],
        capsys,
        files["dir"],
        "--k 200",
        "162",
    )


def test_library_parameters_are_bounded_too(files):
    from nrp_core.parts.params import PartsParams

    for bad in ({"delta": 1e9}, {"r": 1e6}, {"r": float("nan")}, {"delta": float("nan")}):
        with pytest.raises(NRPInputError):
            PartsParams.from_options(bad)


# ---------------------------------------------------------------------- map files
def _write_map(path: Path, **arrays) -> Path:
    np.savez(path, **arrays)
    return path


def _bad_maps(n: int) -> dict[str, tuple[dict, str]]:
    """name -> (arrays of a bad map file with n entries, words of the expected message)."""
    idx, one = np.arange(n), np.ones(n, np.float32)
    return {
        "below_minus_one": ({"map": np.full(n, -5), "confidence": one}, "below -1"),
        "int64_min": ({"map": np.full(n, np.iinfo(np.int64).min), "confidence": one}, "below -1"),
        "float_map": ({"map": np.full(n, np.nan), "confidence": one}, "integer"),
        "confidence_length": ({"map": idx, "confidence": one[:-1]}, "'confidence' has shape"),
        "confidence_strings": ({"map": idx, "confidence": np.array(["x"] * n)}, "must hold numbers"),
        "confidence_nan": ({"map": idx, "confidence": np.full(n, np.nan)}, "non-finite"),
        "confidence_above_one": ({"map": idx, "confidence": np.full(n, 7.0)}, "[0, 1]"),
        "topk_index_alone": ({"map": idx, "confidence": one, "topk_index": idx[:, None]}, "without 'topk_prob'"),
        "topk_prob_alone": ({"map": idx, "confidence": one, "topk_prob": one[:, None]}, "without 'topk_index'"),
        "topk_shapes_differ": (
            {
                "map": idx,
                "confidence": one,
                "topk_index": np.zeros((n, 2), int),
                "topk_prob": np.ones((n, 3), np.float32),
            },
            "must match",
        ),
        "topk_wrong_rows": (
            {
                "map": idx,
                "confidence": one,
                "topk_index": np.zeros((n - 1, 2), int),
                "topk_prob": np.ones((n - 1, 2), np.float32),
            },
            "topk_index",
        ),
        "topk_prob_nan": (
            {
                "map": idx,
                "confidence": one,
                "topk_index": np.zeros((n, 2), int),
                "topk_prob": np.full((n, 2), np.nan, np.float32),
            },
            "non-finite",
        ),
        "topk_index_below": (
            {
                "map": idx,
                "confidence": one,
                "topk_index": np.full((n, 2), -9),
                "topk_prob": np.ones((n, 2), np.float32),
            },
            "below -1",
        ),
    }


@pytest.mark.parametrize("case", sorted(_bad_maps(4)))
@pytest.mark.parametrize("cmd", ["evaluate", "transfer", "transfer --soft", "transfer --offsets", "deform"])
def test_a_bad_map_file_is_refused_by_every_reader(case, cmd, files, capsys):
    arrays, words = _bad_maps(files["n"])[case]
    bad = _write_map(files["dir"] / f"{case}.npz", **arrays)
    d = files["dir"]
    argv = {
        "evaluate": ["evaluate", bad, files["map"], files["b"]],
        "transfer": ["transfer", bad, files["a"], files["b"], "--field", files["field"], "-o", d / "t.npy"],
        "transfer --soft": [
            "transfer",
            bad,
            files["a"],
            files["b"],
            "--field",
            files["field"],
            "-o",
            d / "t.npy",
            "--precision",
            "soft",
        ],
        "transfer --offsets": [
            "transfer",
            bad,
            files["a"],
            files["b"],
            "--field",
            files["field"],
            "-o",
            d / "t.npy",
            "--offsets",
        ],
        "deform": ["deform", bad, files["a"], files["b"], "-o", d / "r.json"],
    }[cmd]
    assert_refused(argv, capsys, d, words, case)


def test_topk_index_out_of_range_is_refused_by_soft_transfer(files, capsys):
    n = files["n"]
    bad = _write_map(
        files["dir"] / "far.npz",
        map=np.arange(n),
        confidence=np.ones(n, np.float32),
        topk_index=np.full((n, 2), 10**6),
        topk_prob=np.full((n, 2), 0.5, np.float32),
    )
    assert_refused(
        [
            "transfer",
            bad,
            files["a"],
            files["b"],
            "--field",
            files["field"],
            "-o",
            files["dir"] / "t.npy",
            "--precision",
            "soft",
        ],
        capsys,
        files["dir"],
        "topk_index",
        "1000000",
    )


def test_map_load_keeps_good_files(files):
    n = files["n"]
    good = _write_map(
        files["dir"] / "good.npz",
        map=np.r_[-1, np.arange(1, n)],
        confidence=np.ones(n, np.float64),
        topk_index=np.zeros((n, 2), np.int32),
        topk_prob=np.full((n, 2), 0.5),
    )
    m = Map.load(good)
    assert m.target.dtype == np.int64 and m.confidence.dtype == np.float32 and m.confidence[0] == 0
    assert m.topk_index.dtype == np.int64 and m.topk_prob.dtype == np.float32


# ------------------------------------------------------- ground truth, fields, empty
def test_evaluating_an_all_minus_one_map_is_an_error_not_nan(files, capsys):
    n = files["n"]
    empty = _write_map(files["dir"] / "empty.npz", map=np.full(n, -1), confidence=np.zeros(n, np.float32))
    assert_refused(["evaluate", empty, files["map"], files["b"]], capsys, files["dir"], "matches no vertex")


def test_a_ground_truth_of_nan_is_refused(files, capsys):
    text = files["dir"] / "gt.map"
    text.write_text("nan\n" * files["n"])
    assert_refused(["evaluate", files["map"], text, files["b"]], capsys, files["dir"], "no vertex with a counterpart")
    npz = _write_map(files["dir"] / "gt.npz", map=np.full(files["n"], np.nan), confidence=np.ones(files["n"]))
    assert_refused(["evaluate", files["map"], npz, files["b"]], capsys, files["dir"], "integer")


def test_evaluate_json_never_holds_a_bare_nan(files, capsys, monkeypatch):
    import nrp_core.evaluate as ev

    nan = float("nan")
    monkeypatch.setattr(
        ev,
        "evaluate_map",
        lambda *a, **k: {
            "normalize": "sqrt_area",
            "mean_error": nan,
            "median_error": nan,
            "max_error": float("inf"),
            "n_evaluated": 3,
            "n_gt": 3,
            "princeton_auc": nan,
            "princeton": {"radii": [0.0, 0.1], "fraction": [nan, 1.0]},
        },
    )
    out_json = files["dir"] / "e.json"
    code, out, err = run_cli(
        ["--json", "--quiet", "evaluate", files["map"], files["map"], files["b"], "-o", out_json], capsys
    )
    assert code == 0
    for text in (out, out_json.read_text()):
        assert "NaN" not in text and "Infinity" not in text
    line = json.loads(out)
    assert line["mean_error"] is None and line["warnings"]
    assert json.loads(out_json.read_text())["warnings"]
    assert "warning:" in err


def test_a_field_with_inf_is_refused_and_nan_warned(files, capsys):
    f = np.ones((files["n"], 3))
    f[0, 0] = np.inf
    np.save(files["dir"] / "inf.npy", f)
    assert_refused(
        [
            "transfer",
            files["map"],
            files["a"],
            files["b"],
            "--field",
            files["dir"] / "inf.npy",
            "-o",
            files["dir"] / "t.npy",
        ],
        capsys,
        files["dir"],
        "infinite",
    )
    np.save(files["dir"] / "strings.npy", np.array(["a"] * files["n"]))
    assert_refused(
        [
            "transfer",
            files["map"],
            files["a"],
            files["b"],
            "--field",
            files["dir"] / "strings.npy",
            "-o",
            files["dir"] / "t.npy",
        ],
        capsys,
        files["dir"],
        "array of numbers",
    )
    f[0, 0] = np.nan
    np.save(files["dir"] / "nan.npy", f)
    code, out, err = run_cli(
        [
            "--json",
            "--quiet",
            "transfer",
            files["map"],
            files["a"],
            files["b"],
            "--field",
            files["dir"] / "nan.npy",
            "-o",
            files["dir"] / "t.npy",
        ],
        capsys,
    )
    assert code == 0 and "warning:" in err and "NaN on 1 of" in err
    assert json.loads(out)["warnings"]


def test_transfer_through_an_all_minus_one_map_is_refused(files, capsys):
    n = files["n"]
    empty = _write_map(files["dir"] / "empty.npz", map=np.full(n, -1), confidence=np.zeros(n, np.float32))
    assert_refused(
        ["transfer", empty, files["a"], files["b"], "--field", files["field"], "-o", files["dir"] / "t.npy"],
        capsys,
        files["dir"],
        "matches no vertex",
    )


def test_a_good_transfer_has_an_empty_warnings_list(files, capsys):
    code, out, err = run_cli(
        [
            "--json",
            "--quiet",
            "transfer",
            files["map"],
            files["a"],
            files["b"],
            "--field",
            files["field"],
            "-o",
            files["dir"] / "t.npy",
        ],
        capsys,
    )
    assert code == 0 and json.loads(out)["warnings"] == [] and "warning:" not in err
    assert not [p for p in files["dir"].iterdir() if p.name.startswith(".")], "a stray temp file was left"


@pytest.mark.parametrize("tiny", ["triangle", "quad", "tetrahedron"])
def test_parts_refuses_a_tiny_query_or_target(tiny, files, capsys):
    mesh = _tiny_meshes(files["dir"])[tiny]
    assert_refused(["parts", mesh, files["b"], "-o", files["dir"] / "p.npz"], capsys, files["dir"], "at least 50")
    assert_refused(["parts", files["a"], mesh, "-o", files["dir"] / "p.npz"], capsys, files["dir"], "at least 50")


def test_predict_and_puzzle_use_the_same_minimum(files):
    from nrp_core.learn.predict import predict_map
    from nrp_core.limits import MIN_VERTICES
    from nrp_core.mesh import load_shape
    from nrp_core.puzzle import solve_puzzle

    tiny = load_shape(_tiny_meshes(files["dir"])["tetrahedron"])
    with pytest.raises(NRPInputError, match=f"at least {MIN_VERTICES}"):
        predict_map(None, tiny)  # refused before the model is touched
    with pytest.raises(NRPInputError, match=f"at least {MIN_VERTICES}"):
        solve_puzzle([tiny, load_shape(files["a"])])


def test_deform_removes_its_side_files_when_a_later_writer_fails(files, capsys, monkeypatch):
    import nrp_core.mesh as mesh

    def broken(*a, **k):
        raise NRPInputError("disk full. Fix: free some space.")

    monkeypatch.setattr(mesh, "save_mesh", broken)
    assert_refused(
        [
            "deform",
            files["map"],
            files["a"],
            files["b"],
            "-o",
            files["dir"] / "r.json",
            "--ply",
            files["dir"] / "moved.ply",
        ],
        capsys,
        files["dir"],
        "disk full",
    )


def test_parts_warns_about_empty_maps():
    from nrp_core.commands.parts import empty_part_warnings

    assert empty_part_warnings(np.zeros((2, 5), np.int64)) == []
    assert "no part" in empty_part_warnings(np.zeros((0, 5), np.int64))[0]
    assert "[1]" in empty_part_warnings(np.array([[0, 1], [-1, -1]]))[0]


def test_json_safe_replaces_every_non_finite_number():
    clean, bad = json_safe({"a": float("nan"), "b": [1.0, np.float32("inf")], "c": np.array([0.5, np.nan]), "d": "x"})
    assert clean == {"a": None, "b": [1.0, None], "c": [0.5, None], "d": "x"}
    assert bad == ["a", "b[1]", "c[1]"]
    flagged = flag_non_finite({"x": float("nan")})
    assert flagged["x"] is None and "x" in flagged["warnings"][0]
    json.dumps(flagged, allow_nan=False)


def test_atomic_writes_turn_an_unwritable_path_into_one_input_error(tmp_path):
    from nrp_core.fileio import atomic_write_text

    (tmp_path / "f").write_text("x")
    for bad in (tmp_path / "f" / "out.json", Path("/proc/nrp_out.json")):
        with pytest.raises(NRPInputError, match="cannot write"):
            atomic_write_text(bad, "{}")
    assert (tmp_path / "f").read_text() == "x"
    with pytest.raises(OSError):  # still an OSError for callers that may skip a write (the cache)
        atomic_write_text(tmp_path / "f" / "x.json", "{}")
