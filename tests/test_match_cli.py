"""``nrp match`` / ``nrp evaluate`` end to end, and clear errors on bad input."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import icosphere

from nrp_core.cli import main
from nrp_core.maps import Map
from nrp_core.mesh import save_mesh


def _bumpy_files(tmp_path):
    V, F = icosphere(3)
    V = V * (1 + 0.25 * V[:, [0]] + 0.15 * V[:, [1]] ** 2 + 0.1 * V[:, [2]] ** 3)
    a, b = tmp_path / "a.ply", tmp_path / "b.ply"
    save_mesh(a, V, F)
    save_mesh(b, 2.0 * V + 1.0, F)
    return a, b, V


@pytest.mark.slow
def test_match_writes_a_valid_map_and_evaluate_reads_it(tmp_path, capsys):
    a, b, V = _bumpy_files(tmp_path)
    out = tmp_path / "m.npz"
    assert main(["--quiet", "match", str(a), str(b), "-o", str(out), "--mode", "full", "--k", "40"]) == 0
    m = Map.load(out)
    assert m.n_source == V.shape[0]
    assert m.target.min() >= 0 and m.target.max() < V.shape[0]
    assert np.all((m.confidence >= 0) & (m.confidence <= 1))
    assert np.mean(m.target == np.arange(V.shape[0])) > 0.9
    q = m.meta["quality"]  # the map's own quality score travels in the map file
    assert 0.0 <= q["quality"] <= 1.0 and q["quality"] >= 0.3, q  # a right map is not flagged
    capsys.readouterr()
    assert main(["--json", "--quiet", "match", str(a), str(b), "-o", str(out), "--mode", "full", "--k", "40"]) == 0
    line = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert line["quality"] == pytest.approx(q["quality"]) and line["low_quality"] is False
    gt = tmp_path / "gt.npz"
    Map(np.arange(V.shape[0]), np.ones(V.shape[0])).save(gt)
    capsys.readouterr()
    assert main(["--quiet", "evaluate", str(out), str(gt), str(b), "-o", str(tmp_path / "e.json")]) == 0
    res = json.loads((tmp_path / "e.json").read_text())
    assert res["mean_error"] < 0.01 and 0.9 < res["princeton_auc"] <= 1.0


def test_match_point_cloud_is_exit_2(tmp_path, capsys):
    a, _, V = _bumpy_files(tmp_path)
    pc = tmp_path / "cloud.ply"
    save_mesh(pc, V, np.zeros((0, 3), dtype=np.int64))
    assert main(["match", str(pc), str(a), "-o", str(tmp_path / "m.npz")]) == 2
    err = capsys.readouterr().err
    assert "error:" in err and "point cloud" in err


def test_match_corrupt_file_is_exit_2(tmp_path, capsys):
    a, _, _ = _bumpy_files(tmp_path)
    bad = tmp_path / "bad.off"
    bad.write_text("OFF\n3 1 0\n0 0 0\n1 0\n")
    assert main(["match", str(bad), str(a), "-o", str(tmp_path / "m.npz")]) == 2
    assert "error:" in capsys.readouterr().err
    assert not (tmp_path / "m.npz").exists()


def test_partial_mode_refuses_a_source_larger_than_its_target(tmp_path, capsys):
    V, F = icosphere(3)
    small = tmp_path / "small.ply"
    save_mesh(small, V[F[:100].ravel()].reshape(-1, 3), np.arange(300).reshape(-1, 3))
    a, _, _ = _bumpy_files(tmp_path)
    code = main(["match", str(a), str(small), "-o", str(tmp_path / "m.npz"), "--mode", "partial"])
    assert code == 2
    assert "error:" in capsys.readouterr().err
