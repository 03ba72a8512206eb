"""Learned correspondence (issue #7): patch operators, numpy == torch forward, model files, predict, CLI."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import icosphere

from nrp_core.errors import NRPInputError
from nrp_core.learn.architectures import diffusion_net, seed_gcnn
from nrp_core.learn.features import FeatureSpec, shape_features
from nrp_core.learn.model import FORMAT, VERSION, LearnedModel, expected_shapes, forward_numpy, softmax_topk
from nrp_core.learn.patches import PatchSpec, patch_operator
from nrp_core.mesh import make_shape

SPEC = FeatureSpec(shot_radius=0.0, n_wks=16, n_eig=32)


def bumpy(seed: int = 0, subdiv: int = 3, amp: float = 0.25):
    """An asymmetric bumpy sphere (V (n, 3), F): smooth random radial bumps on an icosphere."""
    v, f = icosphere(subdiv)
    rng = np.random.default_rng(seed)
    c = rng.normal(size=(6, 3))
    c /= np.linalg.norm(c, axis=1, keepdims=True)
    r = 1.0 + amp * np.sum(
        rng.uniform(0.5, 1.0, 6) * np.exp(-np.sum((v[:, None] - c[None]) ** 2, axis=2) / 0.3), axis=1
    )
    return v * r[:, None], f


def random_model(layers, n_ref, rng, features=SPEC, patches=None) -> LearnedModel:
    cfg = {
        "format": FORMAT,
        "version": VERSION,
        "layers": layers,
        "n_reference": n_ref,
        "reference": "ref",
        "features": features.to_dict(),
    }
    if patches is not None:
        cfg["patches"] = patches.to_dict()
    params = {}
    for i, shapes in enumerate(expected_shapes(layers)):
        for name, shp in shapes.items():
            a = rng.normal(size=shp).astype(np.float32) * 0.3
            if name == "bn_var":
                a = rng.uniform(0.5, 2.0, shp).astype(np.float32)
            params[f"{i}.{name}"] = a
    return LearnedModel(cfg, params)


@pytest.fixture(scope="module")
def small_shape():
    v, f = bumpy(0, subdiv=3)
    return make_shape(v, f, name="bumpy")


@pytest.fixture(scope="module")
def small_patch(small_shape):
    return patch_operator(small_shape, PatchSpec(radius=0.25, n_rho=3, n_theta=6), cache=False)


# ---------------------------------------------------------------------- patch operators
def test_patch_rows_sum_to_one_over_valid_bins(small_shape, small_patch):
    P = small_patch
    n, R, T = small_shape.n_vertices, 3, 6
    assert P.shape == (n * R * T, n)
    s = np.asarray(P.sum(axis=1)).ravel()
    valid = s > 0
    np.testing.assert_allclose(s[valid], 1.0, atol=1e-5)
    assert valid.mean() > 0.95  # a patch of radius 0.25 sqrt(area) on a 642-vertex sphere fills nearly every bin
    assert P.min() >= 0
    # the first ring holds the centre itself
    ring0 = P[np.arange(n) * R * T]  # bin (r=0, t=0) of every vertex
    assert np.all(ring0[np.arange(n), np.arange(n)].A.ravel() > 0)


def test_patch_rotation_is_cyclic_shift_in_theta(small_shape, small_patch):
    R, T = 3, 6
    spec = PatchSpec(radius=0.25, n_rho=R, n_theta=T)
    P1 = patch_operator(small_shape, spec, frame_angle=2 * np.pi / T, cache=False)
    n = small_shape.n_vertices
    rows = np.arange(n * R * T).reshape(n, R, T)
    shifted = np.roll(rows, -1, axis=2).ravel()  # P1[i, r, t] == P0[i, r, t + 1]
    d = abs(P1 - small_patch[shifted])
    assert d.max() < 1e-5


def test_ic_layer_invariant_to_frame_rotation(small_shape, small_patch):
    rng = np.random.default_rng(1)
    R, T = 3, 6
    spec = PatchSpec(radius=0.25, n_rho=R, n_theta=T)
    layers = [
        {"type": "ic", "in": 5, "out": 4, "n_rho": R, "n_theta": T, "bn": False, "relu": False},
        {"type": "classifier", "in": 4, "out": 3},
    ]
    m = random_model(layers, 3, rng, FeatureSpec(0.0, 5, 8), spec)
    feats = {"x": rng.normal(size=(small_shape.n_vertices, 5)).astype(np.float32)}
    P2 = patch_operator(small_shape, spec, frame_angle=2 * 2 * np.pi / T, cache=False)
    np.testing.assert_allclose(forward_numpy(m, feats, small_patch), forward_numpy(m, feats, P2), atol=1e-4)


# ---------------------------------------------------------------------- numpy == torch
def test_numpy_forward_equals_torch(small_shape, small_patch):
    torch = pytest.importorskip("torch")
    from nrp_core.learn.train_torch import build_network, export, forward_torch, network_from_model

    R, T = 3, 6
    n = small_shape.n_vertices
    feats = shape_features(small_shape, SPEC, cache=False)
    for layers in (
        diffusion_net(SPEC.n_inputs, 40, width=16, n_blocks=2, head=24),
        seed_gcnn(SPEC.n_inputs, 40, n_rho=R, n_theta=T, widths=(8, 8, 12, 16, 32, 24)),
    ):
        for L in layers[: len(layers) // 2]:  # both batch-norm modes: running statistics and per-shape statistics
            if L.get("bn"):
                L["bn_mode"] = "running"
        torch.manual_seed(0)
        net = build_network(layers)
        for m in net.mods:  # non-trivial batch-norm statistics and diffusion times
            if hasattr(m, "bn") and m.bn.track_running_stats:
                m.bn.running_mean.uniform_(-1, 1)
                m.bn.running_var.uniform_(0.5, 2.0)
            if hasattr(m, "bn"):
                m.bn.weight.data.uniform_(0.5, 2.0)
            if hasattr(m, "t"):
                m.t.data.uniform_(1e-3, 0.1)
        cfg = {
            "format": FORMAT,
            "version": VERSION,
            "layers": layers,
            "n_reference": 40,
            "reference": "ref",
            "features": SPEC.to_dict(),
            "patches": PatchSpec(0.25, R, T).to_dict(),
        }
        model = export(net, cfg)
        # the same arithmetic: float64 on both sides agrees to rounding
        a64 = forward_numpy(model, feats, small_patch, dtype=np.float64)
        b64 = forward_torch(net, feats, small_patch, dtype=np.float64)
        np.testing.assert_allclose(a64, b64, atol=1e-9)
        # float32, as predict runs: the probabilities equal to 1e-5 (float32 logits differ by up to ~1e-4
        # of their range here: per-shape batch norm amplifies rounding in this random net's low-variance channels)
        a = forward_numpy(model, feats, small_patch)
        b = forward_torch(net, feats, small_patch)
        assert a.shape == (n, 40) and a.dtype == np.float32
        # the model file's weights rebuild the same torch network
        np.testing.assert_allclose(forward_torch(network_from_model(model), feats, small_patch), b, atol=1e-6)
        pa, pb = (np.exp(z - z.max(1, keepdims=True)) for z in (a, b))
        np.testing.assert_allclose(pa / pa.sum(1, keepdims=True), pb / pb.sum(1, keepdims=True), atol=1e-5)


# ---------------------------------------------------------------------- model files
def test_model_round_trip_and_bad_files(tmp_path, small_shape):
    rng = np.random.default_rng(3)
    m = random_model(diffusion_net(SPEC.n_inputs, 30, width=8, n_blocks=1, head=8), 30, rng)
    p = tmp_path / "m.npz"
    m.save(p)
    m2 = LearnedModel.load(p)
    assert m2.config == m.config and set(m2.params) == set(m.params)
    feats = shape_features(small_shape, SPEC, cache=False)
    np.testing.assert_array_equal(forward_numpy(m, feats), forward_numpy(m2, feats))
    # corrupt, truncated, foreign and wrong-shaped files
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    (tmp_path / "trunc.npz").write_bytes(p.read_bytes()[:200])
    np.savez(tmp_path / "foreign.npz", a=np.zeros(3))
    bad = dict(m.params)
    bad["0.W"] = bad["0.W"][:, :3]
    LearnedModel(m.config, bad).save(tmp_path / "shape.npz")
    for name in ("junk", "trunc", "foreign", "shape", "missing"):
        with pytest.raises(NRPInputError, match="Fix"):
            LearnedModel.load(tmp_path / f"{name}.npz")
    # wrong feature size
    with pytest.raises(NRPInputError, match="channels"):
        forward_numpy(m, {**feats, "x": feats["x"][:, :5]})


def test_point_cloud_is_refused(small_shape):
    from nrp_core.learn.predict import predict_map

    m = random_model(diffusion_net(SPEC.n_inputs, 30, width=8, n_blocks=1, head=8), 30, np.random.default_rng(4))
    cloud = make_shape(small_shape.vertices, None, name="cloud")
    with pytest.raises(NRPInputError, match="point cloud"):
        predict_map(m, cloud)


def test_softmax_topk_matches_full_sort():
    rng = np.random.default_rng(5)
    z = rng.normal(size=(50, 200)).astype(np.float32) * 3
    idx, pr = softmax_topk(z, 4)
    full = np.exp(z - z.max(1, keepdims=True))
    full /= full.sum(1, keepdims=True)
    np.testing.assert_array_equal(idx, np.argsort(-full, axis=1)[:, :4])
    np.testing.assert_allclose(pr, np.sort(full, axis=1)[:, ::-1][:, :4], rtol=1e-5)
    assert np.all(np.diff(pr, axis=1) <= 0)


# ---------------------------------------------------------------------- train + predict end to end
def _deformed(seed: int, base_v, f):
    """A smooth non-rigid deformation of the base shape with its vertices shuffled; returns (V, F, perm)."""
    rng = np.random.default_rng(100 + seed)
    a = rng.normal(size=3) * 0.3
    v = base_v.copy()
    v[:, 0] += a[0] * np.sin(2 * v[:, 1]) + a[1] * v[:, 2] ** 2 * 0.3
    v[:, 1] *= 1.0 + 0.1 * a[2]
    perm = rng.permutation(len(v))  # new vertex k is old vertex perm[k]
    inv = np.argsort(perm)
    return v[perm], inv[f], perm


def test_train_then_predict_recovers_labels(tmp_path):
    pytest.importorskip("torch")
    from nrp_core.cli import main
    from nrp_core.learn.predict import predict_map
    from nrp_core.learn.train_torch import Sample, train
    from nrp_core.learn.training import make_config
    from nrp_core.maps import Map

    base_v, f = bumpy(7, subdiv=2, amp=0.4)
    n = len(base_v)
    samples = []
    for s in range(4):
        v, ff, perm = _deformed(s, base_v, f)
        sh = make_shape(v, ff, name=f"train{s}")
        samples.append(Sample(shape_features(sh, SPEC, cache=False), perm[sh.internal_to_original]))
    cfg = make_config("diffusion", SPEC, n, "base", width=32, n_blocks=2, head=64, dropout=0.0)
    model, rec = train(samples, cfg, epochs=60, lr=3e-3, n_rows=n, seed=0)
    assert rec["loss"][-1] < rec["loss"][0] * 0.5
    v, ff, perm = _deformed(9, base_v, f)
    test = make_shape(v, ff, name="test")
    m = predict_map(model, test, k=3)
    acc = np.mean(m.target == perm)
    assert acc > 0.5, acc  # chance is 1/162
    assert np.mean(np.any(m.topk_index == perm[:, None], axis=1)) >= acc
    assert m.topk_index.shape == (n, 3) and np.all(np.diff(m.topk_prob, axis=1) <= 0)
    np.testing.assert_allclose(m.confidence, m.topk_prob[:, 0])
    # the CLI writes the same map from the saved model; a corrupt model exits 2
    from nrp_core.mesh import save_mesh

    model.save(tmp_path / "model.npz")
    save_mesh(tmp_path / "test.ply", test.vertices, test.faces)
    assert (
        main(
            [
                "--quiet",
                "predict",
                str(tmp_path / "model.npz"),
                str(tmp_path / "test.ply"),
                "-o",
                str(tmp_path / "map.npz"),
            ]
        )
        == 0
    )
    out = Map.load(tmp_path / "map.npz")
    assert np.mean(out.target == m.target) > 0.99 and out.topk_index.shape == (n, 5)
    (tmp_path / "bad.npz").write_bytes(b"PK\x03\x04 truncated")
    assert (
        main(
            [
                "--quiet",
                "predict",
                str(tmp_path / "bad.npz"),
                str(tmp_path / "test.ply"),
                "-o",
                str(tmp_path / "m2.npz"),
            ]
        )
        == 2
    )
    assert not (tmp_path / "m2.npz").exists()


def test_zoomout_refine_keeps_a_correct_map(small_shape):
    from nrp_core.learn.refine import zoomout_refine

    feats = shape_features(small_shape, FeatureSpec(0.0, 8, 40), cache=False)
    n = small_shape.n_vertices
    T = np.arange(n)
    rng = np.random.default_rng(6)
    noisy = T.copy()
    bad = rng.choice(n, n // 10, replace=False)
    noisy[bad] = rng.integers(0, n, bad.size)  # 10% wrong
    out = zoomout_refine(
        noisy, np.ones(n), feats, feats, small_shape.vertices, small_shape.vertices, k0=10, k_final=30, n_samples=300
    )
    assert out.shape == (n,) and out.dtype == np.int64
    assert np.mean(out == T) > 0.95  # the outliers are repaired, the rest kept


# ---------------------------------------------------------------------- fused prediction, subnormals, incomplete training
def test_forward_topk_equals_logits_then_softmax(small_shape):
    from nrp_core.learn.model import forward_topk

    rng = np.random.default_rng(11)
    n = small_shape.n_vertices
    model = random_model(diffusion_net(SPEC.n_inputs, 97, width=16, n_blocks=2, head=24), 97, rng)
    feats = shape_features(small_shape, SPEC, cache=False)
    i0, p0 = softmax_topk(forward_numpy(model, feats), 4)
    for block in (7, 64, n + 5):  # blocks that do and do not divide n
        i1, p1 = forward_topk(model, feats, None, 4, block=block)
        np.testing.assert_array_equal(i1, i0)
        np.testing.assert_allclose(p1, p0, rtol=1e-5, atol=1e-7)


def test_spectral_diffusion_flushes_only_negligible_coefficients():
    from nrp_core.learn.model import spectral_diffusion

    rng = np.random.default_rng(12)
    n, k, c = 300, 40, 8
    basis = np.column_stack([np.ones(n), rng.normal(size=(n, k - 1))])
    evecs = np.linalg.qr(basis)[0] * np.sqrt(n)  # M-orthonormal for mass 1/n, the first one constant
    mass = np.full(n, 1.0 / n)
    evals = np.linspace(0.0, 3000.0, k)  # large enough that exp(-lam t) reaches float32 subnormals
    t = np.array([1e-3, 1e-2, 0.03, 0.1, 0.5, 1.0, 2.0, 5.0])
    x = rng.normal(size=(n, c))
    exact = evecs @ ((evecs.T @ (mass[:, None] * x)) * np.exp(-evals[:, None] * t[None, :]))
    f32 = [a.astype(np.float32) for a in (x, evals, evecs, mass, t)]
    got = spectral_diffusion(*f32)
    pre = spectral_diffusion(*f32, evecs_mass_t=np.ascontiguousarray((f32[2] * f32[3][:, None]).T))
    np.testing.assert_allclose(got, exact, atol=1e-4 * np.abs(x).max())
    np.testing.assert_allclose(pre, got, rtol=1e-5, atol=1e-6)
    # the long times keep only the constant: the mean of x
    np.testing.assert_allclose(got[:, -1], x[:, -1].mean(), atol=1e-4)


def test_training_schedule_is_deterministic_and_disjoint_from_the_benchmark():
    from nrp_core.learn.incomplete import benchmark_schedule, make_incomplete, training_schedule

    a, b = training_schedule(10, 2), training_schedule(10, 2)
    assert a == b and len(a) == 20
    assert {s for *_, s in a}.isdisjoint({s for *_, s in benchmark_schedule(20)})
    assert all(0.10 <= f <= 0.45 and k in ("cut", "holes") for _, f, k, _ in a)
    assert sorted({j for j, *_ in a}) == list(range(10))
    v, f = bumpy(3, subdiv=3)
    sh = make_shape(v, f, name="b")
    j, frac, kind, seed = a[0]
    p1, p2 = make_incomplete(sh, frac, kind, seed), make_incomplete(sh, frac, kind, seed)
    np.testing.assert_array_equal(p1.kept, p2.kept)
    assert frac - 0.03 <= p1.fraction_removed <= frac + 0.03


def _deformed_items(tmp_path, n_shapes: int):
    """``n_shapes`` deformed, permuted copies of one bumpy sphere saved as PLY, labelled by
    their permutation: ``(items, n_reference)``."""
    from nrp_core.learn.data import LabelledShape
    from nrp_core.mesh import save_mesh

    base_v, f = bumpy(7, subdiv=2, amp=0.4)
    items = []
    for s in range(n_shapes):
        v, ff, perm = _deformed(s, base_v, f)
        save_mesh(tmp_path / f"t{s}.ply", v, ff)
        items.append(LabelledShape(f"t{s}", tmp_path / f"t{s}.ply", perm))
    return items, len(base_v)


def test_fine_tune_from_a_model_with_incomplete_copies(tmp_path):
    pytest.importorskip("torch")
    from nrp_core.learn.training import train_model

    items, n = _deformed_items(tmp_path, 2)
    kw = dict(
        spec=SPEC,
        epochs=2,
        lr=3e-3,
        n_rows=n,
        cache=False,
        arch_kwargs=dict(width=16, n_blocks=1, head=32, dropout=0.0),
    )
    m0, r0 = train_model(items, n, "base", **kw)
    m1, r1 = train_model(items, n, "base", **{**kw, "epochs": 1}, init=m0, incomplete_copies=1)
    assert m1.layers == m0.layers and m1.config["features"] == m0.config["features"]
    assert r1["init"]["epochs"] == 2 and r1["incomplete_copies"] == 1
    assert r1["total_train_time_s"] >= r1["train_time_s"] + r0["train_time_s"] - 1e-9
    assert any(not np.array_equal(m0.params[k], m1.params[k]) for k in m0.params)  # it did train
    m1.save(tmp_path / "ft.npz")
    assert LearnedModel.load(tmp_path / "ft.npz").config["training"]["init"]["epochs"] == 2


@pytest.mark.slow
def test_partial_zoomout_refine_repairs_a_noisy_part_to_whole_map():
    from nrp_core.learn.incomplete import make_incomplete
    from nrp_core.learn.refine import partial_zoomout_refine

    v, f = bumpy(4, subdiv=4, amp=0.3)
    whole = make_shape(v, f, name="whole")
    piece = make_incomplete(whole, 0.3, "cut", 2)
    part = piece.shape
    spec = FeatureSpec(0.0, 8, 60)
    fw, fp = shape_features(whole, spec, cache=False), shape_features(part, spec, cache=False)
    truth = whole.original_to_internal[piece.kept[part.internal_to_original]]  # part internal -> whole internal
    rng = np.random.default_rng(8)
    noisy = truth.copy()
    bad = rng.choice(part.n_vertices, part.n_vertices // 10, replace=False)
    noisy[bad] = rng.integers(0, whole.n_vertices, bad.size)  # 10% wrong, anywhere on the whole
    conf = np.ones(part.n_vertices)
    conf[bad] = 0.0  # the network is unsure where it is wrong
    out = partial_zoomout_refine(
        noisy, conf, fp, fw, part.area, whole.area, part.vertices, whole.vertices, k0=10, k_final=40, n_samples=400
    )
    assert out.shape == (part.n_vertices,) and out.dtype == np.int64
    err = np.linalg.norm(whole.vertices[out] - whole.vertices[truth], axis=1)
    assert np.mean(err[bad] < 0.15) > 0.8  # the wrong ones come back near the truth (sphere radius ~1.2)
    assert np.mean(err < 0.15) > 0.9


def test_cosine_schedule_and_subnormal_flush_are_scoped_to_training():
    """The cosine schedule ends near lr/50; subnormal flushing is on only while training."""
    torch = pytest.importorskip("torch")
    from nrp_core.errors import NRPInputError
    from nrp_core.learn.train_torch import Sample, train
    from nrp_core.learn.training import make_config

    base_v, f = bumpy(5, subdiv=1, amp=0.4)
    n = len(base_v)
    sh = make_shape(base_v, f, name="one")
    samples = [Sample(shape_features(sh, SPEC, cache=False), sh.internal_to_original.copy())]
    cfg = make_config("diffusion", SPEC, n, "base", width=16, n_blocks=1, head=16, dropout=0.0)
    _, rec = train(samples, cfg, epochs=5, lr=1e-2, n_rows=n, seed=0, lr_schedule="cosine")
    assert rec["lr_schedule"] == "cosine" and rec["epochs"] == 5
    assert rec["lr_final"] == pytest.approx(1e-2 / 50, rel=1e-6)
    tiny = torch.tensor([1e-42], dtype=torch.float32)
    assert float(tiny * 1.0) != 0.0  # flushing was switched off again after training
    with pytest.raises(NRPInputError, match="schedule"):
        train(samples, cfg, epochs=1, lr_schedule="step")


def test_saved_model_predicts_in_a_fresh_process_without_torch(tmp_path, small_shape):
    """A trained (torch-exported) model file, loaded by a new interpreter in which importing
    torch fails, gives the torch model's probabilities to 1e-5."""
    pytest.importorskip("torch")
    import subprocess
    import sys
    from pathlib import Path

    from nrp_core.learn.train_torch import build_network, export, forward_torch

    layers = diffusion_net(SPEC.n_inputs, 30, width=16, n_blocks=2, head=24, dropout=0.0)
    net = build_network(layers)
    cfg = {
        "format": FORMAT,
        "version": VERSION,
        "layers": layers,
        "n_reference": 30,
        "reference": "ref",
        "features": SPEC.to_dict(),
    }
    export(net, cfg).save(tmp_path / "model.npz")
    feats = shape_features(small_shape, SPEC, cache=False)
    np.savez(tmp_path / "feats.npz", **feats)
    z = forward_torch(net, feats)
    p_torch = np.exp(z - z.max(1, keepdims=True))
    p_torch /= p_torch.sum(1, keepdims=True)
    code = (
        "import sys; sys.modules['torch'] = None\n"  # any 'import torch' now raises ImportError
        "import numpy as np\n"
        "from nrp_core.learn.model import LearnedModel, forward_numpy\n"
        f"d = '{tmp_path.as_posix()}'\n"
        "m = LearnedModel.load(d + '/model.npz')\n"
        "f = dict(np.load(d + '/feats.npz'))\n"
        "z = forward_numpy(m, f)\n"
        "p = np.exp(z - z.max(1, keepdims=True)); p /= p.sum(1, keepdims=True)\n"
        "np.save(d + '/p.npy', p)\n"
        "assert 'torch' not in sys.modules or sys.modules['torch'] is None\n"
    )
    root = Path(__file__).resolve().parents[1]
    r = subprocess.run([sys.executable, "-c", code], cwd=root, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    np.testing.assert_allclose(np.load(tmp_path / "p.npy"), p_torch, atol=1e-5)


def test_time_limit_stops_at_the_step_that_passes_it(tmp_path):
    """``--time-limit`` is a wall-clock cap: with a limit of 0 s the first step passes it, so
    training stops mid-epoch after one shape (3 shapes, 5 epochs asked), and says so."""
    pytest.importorskip("torch")
    from nrp_core.learn.training import train_model

    items, n = _deformed_items(tmp_path, 3)
    logs = []
    kw = dict(
        spec=SPEC,
        epochs=5,
        lr=3e-3,
        n_rows=n,
        cache=False,
        arch_kwargs=dict(width=16, n_blocks=1, head=32, dropout=0.0),
    )
    _, rec = train_model(items, n, "base", time_limit_s=0.0, log=logs.append, **kw)
    assert rec["epochs"] == 1 and rec["stopped_by_time_limit"]
    assert any("stopped after 1 of 3 shapes" in m for m in logs), logs
    _, rec2 = train_model(
        items, n, "base", epochs=1, time_limit_s=None, **{k: v for k, v in kw.items() if k != "epochs"}
    )
    assert rec2["epochs"] == 1 and not rec2["stopped_by_time_limit"]
