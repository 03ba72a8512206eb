"""The per-mode parameter dataclasses (nrp_core.params): one rule for unknown options, ranges,
the shared basis-size option ``k``, and the ``cache`` argument of the public calls."""

from __future__ import annotations

import inspect
import os
from pathlib import Path

import numpy as np
import pytest
from conftest import icosphere

from nrp_core.cli import main
from nrp_core.errors import NRPInputError
from nrp_core.fmaps.params import MATCH_PARAMS, FullParams, PartialParams, PartialToPartialParams
from nrp_core.maps import Map
from nrp_core.mesh import make_shape
from nrp_core.parts.params import PartsParams
from nrp_core.puzzle.params import PuzzleParams

SAMPLES = Path(__file__).resolve().parents[1] / "sample_scenes" / "data"
ALL = (FullParams, PartialParams, PartialToPartialParams, PartsParams, PuzzleParams)


def _sphere(scale: float = 1.0, name: str = "s"):
    V, F = icosphere(2)
    return make_shape(scale * V, F, name=name)


def _assert_unknown_rule(exc: pytest.ExceptionInfo, mode: str, valid: str) -> None:
    msg = str(exc.value)
    assert "bogus_option" in msg and f"unknown {mode} parameter" in msg and valid in msg, msg


@pytest.mark.parametrize("cls", ALL)
def test_every_mode_refuses_unknown_options_alike(cls):
    with pytest.raises(NRPInputError) as exc:
        cls.from_options({"bogus_option": 1, cls.names()[0]: getattr(cls(), cls.names()[0])})
    _assert_unknown_rule(exc, cls.MODE, cls.names()[0])


@pytest.mark.parametrize("mode", ["full", "partial", "partial2partial"])
def test_match_shapes_refuses_unknown_options_in_every_mode(mode):
    from nrp_core.match import match_shapes

    a, b = _sphere(name="a"), _sphere(2.0, "b")
    valid = MATCH_PARAMS[mode].names()[0]
    with pytest.raises(NRPInputError) as exc:
        match_shapes(a, b, mode, {"bogus_option": 1})
    _assert_unknown_rule(exc, mode, valid)
    with pytest.raises(NRPInputError) as exc:  # the keyword form is the same mapping
        match_shapes(a, b, mode, bogus_option=1)
    _assert_unknown_rule(exc, mode, valid)


def test_auto_mode_validates_against_the_detected_mode():
    from nrp_core.match import match_shapes

    a, b = _sphere(name="a"), _sphere(2.0, "b")  # two complete spheres: full
    with pytest.raises(NRPInputError) as exc:
        match_shapes(a, b, "auto", {"k_whole": 50})  # a partial-mode name
    assert "unknown full parameter(s) 'k_whole'" in str(exc.value)
    with pytest.raises(NRPInputError, match="PartialParams given where full parameters"):
        match_shapes(a, b, "auto", PartialParams())


def test_find_parts_and_solve_puzzle_refuse_unknown_options():
    from nrp_core.parts import find_parts
    from nrp_core.puzzle import solve_puzzle

    a, b = _sphere(name="a"), _sphere(2.0, "b")
    for call in (lambda: find_parts(a, b, 1, {"bogus_option": 1}), lambda: find_parts(a, b, 1, bogus_option=1)):
        with pytest.raises(NRPInputError) as exc:
            call()
        _assert_unknown_rule(exc, "parts", "c0")
    for call in (lambda: solve_puzzle([a, b], {"bogus_option": 1}), lambda: solve_puzzle([a, b], bogus_option=1)):
        with pytest.raises(NRPInputError) as exc:
            call()
        _assert_unknown_rule(exc, "puzzle", "min_overlap")


def test_the_basis_size_option_k_names_each_modes_field():
    assert FullParams.from_options({"k": 60}).k_final == 60
    assert PartialParams.from_options({"k": 60}).k_whole == 60
    assert PuzzleParams.from_options({"k": 60}).k_whole == 60
    assert PartialToPartialParams.from_options({"k": 60}) == PartialToPartialParams()  # no basis: accepted, no effect
    assert FullParams().replace(k=40).k_final == 40
    with pytest.raises(NRPInputError, match="both 'k' and 'k_final'"):
        FullParams.from_options({"k": 60, "k_final": 40})
    with pytest.raises(NRPInputError, match="unknown parts parameter"):  # parts: k is the number of parts
        PartsParams.from_options({"k": 3})


@pytest.mark.parametrize(
    "cls, bad",
    [
        (FullParams, {"k_final": 0}),
        (FullParams, {"k_init": 2.5}),
        (FullParams, {"refine": "x"}),
        (FullParams, {"geodesic_candidate": "x"}),
        (FullParams, {"finalist_overlap": float("nan")}),
        (FullParams, {"w_orient": (0.1, -1)}),
        (FullParams, {"elastic": None}),
        (PartialParams, {"n_samples": -1}),
        (PartialToPartialParams, {"shot_radii": (0.1, -0.2)}),
        (PuzzleParams, {"min_overlap": 1.5}),
        (PuzzleParams, {"pair_method": "x"}),
        (PartsParams, {"c0": 1.0}),
        (PartsParams, {"delta": float("nan")}),
    ],
)
def test_out_of_range_values_are_refused_with_the_range(cls, bad):
    with pytest.raises(NRPInputError, match="out of range"):
        cls.from_options(bad)
    with pytest.raises(NRPInputError, match="out of range"):
        cls().replace(**bad)


def test_optional_fields_take_none_and_defaults_validate():
    for cls in ALL:
        assert cls().validate() == cls.from_options({}) == cls.resolve(None)
    assert FullParams.from_options({"reorient_below": None, "prune_ratio": None, "shot_seeds": None}).shot_seeds is None


def test_resolve_merges_params_and_keywords():
    p = FullParams.resolve({"k_final": 40}, {"n_samples": 200})
    assert (p.k_final, p.n_samples) == (40, 200)
    assert FullParams.resolve(p, {"n_samples": 300}).n_samples == 300 and p.n_samples == 200  # frozen: a copy
    with pytest.raises(NRPInputError, match="must be a mapping"):
        FullParams.resolve([("k_final", 40)])


def test_each_field_is_documented_in_the_class_docstring():
    for cls in ALL:
        for name in cls.names():
            assert f"    {name} = " in cls.__doc__, (cls.__name__, name)


@pytest.mark.parametrize(
    "cls, solver",
    [
        (PartialParams, "nrp_core.fmaps.partial:match_partial"),
        (PartialToPartialParams, "nrp_core.fmaps.partial2partial:match_partial2partial"),
    ],
)
def test_partial_dataclasses_match_the_solver_keywords(cls, solver):
    """match_shapes passes every field as a keyword: names and defaults must be the solver's."""
    import importlib

    module, name = solver.split(":")
    sig = inspect.signature(getattr(importlib.import_module(module), name))
    keywords = {k: v.default for k, v in sig.parameters.items() if v.kind is v.KEYWORD_ONLY and k != "progress"}
    assert keywords == cls().as_dict()


def _cli(argv, capsys) -> tuple[int, str]:
    capsys.readouterr()
    try:
        code = main(["--quiet", *map(str, argv)])
    except SystemExit as exc:
        code = int(exc.code)
    return code, capsys.readouterr().err


@pytest.mark.parametrize(
    "source, target, mode",
    [
        ("hand/Hand_pose0.ply", "hand/Hand_pose1.ply", "full"),
        ("hand/Hand_pose2_partial_cut.ply", "hand/Hand_pose0.ply", "partial"),
    ],
)
def test_match_k_in_auto_mode_on_a_full_and_a_partial_pair(tmp_path, capsys, source, target, mode):
    out = tmp_path / "m.npz"
    code, err = _cli(["match", SAMPLES / source, SAMPLES / target, "--k", "60", "-o", out], capsys)
    assert code == 0, err
    meta = Map.load(out).meta
    assert meta["mode"] == mode
    if mode == "full":
        assert meta["k_final"] == 60


def _entries(folder: Path) -> list[Path]:
    return sorted(folder.rglob("*.npz"))


def test_match_shapes_uses_the_cache_argument_not_the_environment(tmp_path):
    from nrp_core.match import match_shapes

    env_dir = Path(os.environ["NRP_CACHE_DIR"])
    V, F = icosphere(2)
    V = V * (1 + 0.25 * V[:, [0]] + 0.15 * V[:, [1]] ** 2)
    a, b = make_shape(V, F, "a"), make_shape(2 * V, F, "b")
    m = match_shapes(a, b, "full", {"k": 30, "n_samples": 200}, cache=tmp_path / "mine")
    assert _entries(tmp_path / "mine") and not _entries(env_dir)
    a, b = make_shape(V, F, "a"), make_shape(2 * V, F, "b")  # fresh shapes: no memoised eigenbasis
    m2 = match_shapes(a, b, "full", {"k": 30, "n_samples": 200}, cache=False)
    assert not _entries(env_dir) and np.array_equal(m.target, m2.target)
    assert os.environ["NRP_CACHE_DIR"] == str(env_dir)


def test_partial_mode_reads_the_cache_argument_too(tmp_path):
    from nrp_core.match import match_shapes

    env_dir = Path(os.environ["NRP_CACHE_DIR"])
    whole = make_shape(*icosphere(3), name="whole")
    keep = whole.vertices[:, 2] > -0.2
    new = -np.ones(whole.n_vertices, np.int64)
    new[keep] = np.arange(int(keep.sum()))
    F = whole.faces
    part = make_shape(whole.vertices[keep], new[F[keep[F].all(axis=1)]], name="part")
    match_shapes(part, whole, "partial", {"k": 30, "n_samples": 300, "rigid_candidates": 0}, cache=tmp_path / "mine")
    assert _entries(tmp_path / "mine") and not _entries(env_dir)


def test_batch_worker_passes_the_cache_folder_without_the_environment(tmp_path):
    from nrp_core.batch.worker import run_job
    from nrp_core.mesh import save_mesh

    V, F = icosphere(2)
    save_mesh(tmp_path / "a.ply", V, F)
    save_mesh(tmp_path / "b.ply", 2 * V, F)
    before = os.environ["NRP_CACHE_DIR"]
    job = {
        "source": str(tmp_path / "a.ply"),
        "target": str(tmp_path / "b.ply"),
        "mode": "full",
        "options": {"k_final": 20, "n_samples": 100, "k_init": 10},
    }
    res = run_job(job, str(tmp_path / "shared"))
    assert res["status"] == "ok", res["message"]
    assert _entries(tmp_path / "shared") and os.environ["NRP_CACHE_DIR"] == before
    bad = run_job({**job, "options": {"bogus_option": 1}}, None)
    assert bad["status"] == "error" and "unknown full parameter(s) 'bogus_option'" in bad["message"]
