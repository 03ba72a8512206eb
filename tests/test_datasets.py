"""Readers of the shared benchmark formats (files written here, and the real data when present)."""

from __future__ import annotations

import pytest

from nrp_core import datasets
from nrp_core.errors import NRPInputError


def test_bcicp_rows_are_one_based(tmp_path):
    (tmp_path / "A.vts").write_text("1\n3\n2\n")
    (tmp_path / "B.vts").write_text("2\n1\n3\n")
    gt = datasets.bcicp_ground_truth(tmp_path / "A.vts", tmp_path / "B.vts", 4)
    assert gt.tolist() == [1, 2, 0, -1]


def test_zero_based_maps_with_minus_one_and_nan(tmp_path):
    (tmp_path / "x.vts").write_text("0\n-1\n5\nNaN\n")
    assert datasets.read_map_0based(tmp_path / "x.vts").tolist() == [0, -1, 5, -1]
    (tmp_path / "bad.map").write_text("0\n1.5\n")
    with pytest.raises(NRPInputError):
        datasets.read_map_0based(tmp_path / "bad.map")
    with pytest.raises(NRPInputError):
        datasets.read_vts_rows(tmp_path / "x.vts")  # has 0 and -1: not 1-based


def test_landmarks_and_pairs(tmp_path):
    (tmp_path / "l.txt").write_text("3 4\n5 6\n")
    assert datasets.read_landmarks(tmp_path / "l.txt").tolist() == [[3, 4], [5, 6]]
    (tmp_path / "p.txt").write_text("a\tb\nc\td\n\n")
    assert datasets.read_pairs(tmp_path / "p.txt") == [("a", "b"), ("c", "d")]


@pytest.mark.data
@pytest.mark.slow
def test_real_sets_are_consistent(data_dir):
    from nrp_core.mesh import read_mesh_arrays

    counts = {"faust": 300, "tosca": 284, "pfarm": 25, "smal": 304, "shrec16": 2, "catlion": 1, "shrec19": 62}
    for name, n in counts.items():
        pairs = datasets.dataset_pairs(data_dir, name)
        assert len(pairs) == n, name
        p = pairs[0]
        Vs, _ = read_mesh_arrays(p.source)
        Vt, _ = read_mesh_arrays(p.target)
        gt = p.ground_truth(Vs.shape[0])
        assert gt.shape == (Vs.shape[0],)
        assert gt.max() < Vt.shape[0] and gt.min() >= -1
    sym = datasets.dataset_pairs(data_dir, "faust")[0]
    Vs, _ = read_mesh_arrays(sym.source)
    assert sym.symmetric_ground_truth(Vs.shape[0]) is not None
