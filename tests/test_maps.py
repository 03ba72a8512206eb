"""The map-file contract: round trip, validation, corrupt files, byte-identical writes."""

from __future__ import annotations

import numpy as np
import pytest

from nrp_core.errors import NRPInputError
from nrp_core.maps import Map


def test_round_trip_keeps_contract_dtypes(tmp_path):
    t = np.array([3, -1, 0, 2])
    m = Map(
        t,
        [0.5, 0.9, 2.0, np.nan],
        "s.ply",
        "t.ply",
        {"method": "x"},
        topk_index=np.array([[3, 1]] * 4),
        topk_prob=np.array([[0.7, 0.3]] * 4),
        extras={"target_region": np.array([1, 0, 1, 1], np.uint8)},
    )
    m.save(tmp_path / "m.npz")
    with np.load(tmp_path / "m.npz", allow_pickle=False) as z:
        assert z["map"].dtype == np.int64 and z["confidence"].dtype == np.float32
        assert z["topk_index"].dtype == np.int64 and z["topk_prob"].dtype == np.float32
    back = Map.load(tmp_path / "m.npz")
    np.testing.assert_array_equal(back.target, t)
    # clipped to [0, 1], NaN -> 0, and 0 where unmatched
    np.testing.assert_allclose(back.confidence, [0.5, 0.0, 1.0, 0.0])
    assert back.meta == {"method": "x"} and back.source_name == "s.ply"
    np.testing.assert_array_equal(back.extras["target_region"], [1, 0, 1, 1])


def test_identical_maps_give_identical_bytes(tmp_path):
    m = Map(np.arange(100), np.linspace(0, 1, 100), "a", "b", {"k": 1})
    m.save(tmp_path / "1.npz")
    m.save(tmp_path / "2.npz")
    assert (tmp_path / "1.npz").read_bytes() == (tmp_path / "2.npz").read_bytes()


def test_corrupt_and_foreign_files(tmp_path):
    (tmp_path / "bad.npz").write_bytes(b"PK\x03\x04 truncated")
    with pytest.raises(NRPInputError, match="corrupt"):
        Map.load(tmp_path / "bad.npz")
    np.savez(tmp_path / "other.npz", x=np.zeros(3))
    with pytest.raises(NRPInputError, match="not an nrp map file"):
        Map.load(tmp_path / "other.npz")
    np.savez(tmp_path / "obj.npz", map=np.array([object()], dtype=object), confidence=np.zeros(1))
    with pytest.raises(NRPInputError):  # pickled objects are never loaded
        Map.load(tmp_path / "obj.npz")
    with pytest.raises(NRPInputError, match="no such file"):
        Map.load(tmp_path / "missing.npz")


def test_inverse_holes_are_closed_but_matched_regions_do_not_grow():
    import trimesh

    from nrp_core.maps import fill_inverse_holes

    s = trimesh.creation.icosphere(4)
    V, F = np.asarray(s.vertices), np.asarray(s.faces)
    n = len(V)
    rng = np.random.default_rng(3)
    inv = np.where(V[:, 0] > 0.05, np.arange(n), -1)  # half the sphere matched ...
    half = inv >= 0
    holes = rng.choice(np.flatnonzero(V[:, 0] > 0.3), 40, replace=False)
    inv[holes] = -1  # ... with scattered holes inside
    conf = np.where(inv >= 0, 0.8, 0.0)
    out, out_conf = fill_inverse_holes(inv, conf, F)
    assert np.all(out[holes] >= 0) and np.all(out_conf[holes] == 0.8)
    assert np.array_equal(out >= 0, half)  # every hole closed, nothing outside the half filled
    # each filled vertex took the partner of one of its neighbours
    nbrs = {int(h): set(F[np.any(F == h, axis=1)].ravel()) for h in holes}
    assert all(int(out[h]) in nbrs[int(h)] for h in holes)
    # only where allowed
    allowed = np.ones(n, bool)
    allowed[holes[:10]] = False
    out2, _ = fill_inverse_holes(inv, conf, F, allowed=allowed)
    assert np.all(out2[holes[:10]] == -1) and np.all(out2[holes[10:]] >= 0)
