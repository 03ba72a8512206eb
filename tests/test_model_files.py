"""Bad learned-model files (issue #23): every broken config field is one NRPInputError that names
the field and the fix, through ``LearnedModel.load``, ``nrp predict`` (with and without
``--refine``) and a learned batch job. The models are small random ones written to tmp_path."""

from __future__ import annotations

import copy
import json

import numpy as np
import pytest
from test_learn import SPEC, random_model

from nrp_core.cli import main
from nrp_core.errors import NRPInputError
from nrp_core.fileio import save_npz_deterministic
from nrp_core.learn.architectures import diffusion_net, seed_gcnn
from nrp_core.learn.model import LearnedModel
from nrp_core.learn.patches import PatchSpec
from nrp_core.mesh.io import save_mesh
from tests.conftest import icosphere

N_REF = 30


def _layers(config):
    return config["layers"]


#: name -> (edit of the config in place, words the message must hold)
BROKEN = {
    "version_string": (lambda c: c.update(version="1"), "'version' must be a whole number, found '1'"),
    "version_fraction": (lambda c: c.update(version=1.5), "'version' must be a whole number"),
    "version_missing": (lambda c: c.pop("version"), "has no 'version'"),
    "version_newer": (lambda c: c.update(version=99), "newer nrp"),
    "format_foreign": (lambda c: c.update(format="keras"), "not an nrp learned model"),
    "layers_not_dicts": (lambda c: c.update(layers=["fc", "classifier"]), "layer 0 is str 'fc', not an object"),
    "layers_not_list": (lambda c: c.update(layers={"type": "fc"}), "'layers' must be a list"),
    "layers_empty": (lambda c: c.update(layers=[]), "no 'layers' list"),
    "layer_without_in": (lambda c: _layers(c)[0].pop("in"), "layer 0 (fc) has no 'in'"),
    "layer_in_string": (lambda c: _layers(c)[0].update({"in": "16"}), "layer 0 (fc) 'in' must be a whole number"),
    "layer_out_zero": (lambda c: _layers(c)[0].update(out=0), "'out' must be at least 1"),
    "layer_type_unknown": (lambda c: _layers(c)[1].update(type="attention"), "unknown type 'attention'"),
    "layer_width_bool": (lambda c: _layers(c)[1].update(width=True), "'width' must be a whole number"),
    "layer_bn_string": (lambda c: _layers(c)[0].update(bn="yes"), "'bn' must be true or false"),
    "layer_bn_mode": (lambda c: _layers(c)[0].update(bn_mode="batch"), "'bn_mode' must be 'shape' or 'running'"),
    "layer_chain": (lambda c: _layers(c)[2].update({"in": 9}), "layer 2 (fc) takes 9 channels but layer 1 gives 8"),
    "first_layer_inputs": (lambda c: _layers(c)[0].update({"in": 5}), "takes 5 channels but the features have 16"),
    "no_features": (lambda c: c.pop("features"), "no 'features' object"),
    "features_string": (lambda c: c.update(features="shot"), "'features' must be an object"),
    "features_n_wks_string": (lambda c: c["features"].update(n_wks="16"), "'features' 'n_wks' must be a whole number"),
    "features_radius_nan": (
        lambda c: c["features"].update(shot_radius=float("nan")),
        "'shot_radius' must be a finite number",
    ),
    "features_missing_key": (lambda c: c["features"].pop("n_eig"), "'features' has no 'n_eig'"),
    "n_reference_string": (lambda c: c.update(n_reference="30"), "'n_reference' must be a whole number, found '30'"),
    "n_reference_missing": (lambda c: c.pop("n_reference"), "has no 'n_reference'"),
    "n_reference_mismatch": (lambda c: c.update(n_reference=31), "classifier over the 31 reference vertices"),
    "classifier_not_last": (lambda c: _layers(c).insert(1, dict(_layers(c)[-1])), "the classifier must be the last"),
    "config_list": (lambda c: (c.clear(), c.update(_list=True)), "not an nrp learned model"),
}


@pytest.fixture(scope="module")
def good(tmp_path_factory):
    d = tmp_path_factory.mktemp("models")
    model = random_model(
        diffusion_net(SPEC.n_inputs, N_REF, width=8, n_blocks=1, head=8), N_REF, np.random.default_rng(0)
    )
    model.save(d / "good.npz")
    v, f = icosphere(2)
    save_mesh(d / "scan.ply", v, f)
    return d, model


def _write(path, config, params):
    arrays = {"config": np.array(json.dumps(config))}
    arrays.update({k: np.asarray(v, dtype=np.float32) for k, v in params.items()})
    save_npz_deterministic(path, arrays)
    return path


def _broken(tmp_path, model, case):
    config = copy.deepcopy(model.config)
    edit, words = BROKEN[case]
    edit(config)
    if config.pop("_list", False):
        config = [1, 2]
    return _write(tmp_path / f"{case}.npz", config, model.params), words


@pytest.mark.parametrize("case", sorted(BROKEN))
def test_broken_config_fields_are_named(tmp_path, good, case):
    _, model = good
    path, words = _broken(tmp_path, model, case)
    with pytest.raises(NRPInputError) as err:
        LearnedModel.load(path)
    msg = str(err.value)
    assert words in msg and "Fix:" in msg and str(path) in msg, msg


def test_ic_models_need_matching_patches(tmp_path):
    layers = seed_gcnn(SPEC.n_inputs, N_REF, n_rho=3, n_theta=4, widths=(8, 8, 8, 8, 8, 8))
    model = random_model(layers, N_REF, np.random.default_rng(1), patches=PatchSpec(0.2, 3, 4))
    model.save(tmp_path / "ok.npz")
    LearnedModel.load(tmp_path / "ok.npz")
    for edit, words in (
        (lambda c: c.pop("patches"), "no 'patches' object"),
        (lambda c: c["patches"].update(n_theta=5), "'patches' gives (3, 5)"),
        (lambda c: c["patches"].update(radius=-1), "'radius' must be above 0"),
    ):
        config = copy.deepcopy(model.config)
        edit(config)
        with pytest.raises(NRPInputError, match=words.replace("(", r"\(").replace(")", r"\)")):
            LearnedModel.load(_write(tmp_path / "bad.npz", config, model.params))


def test_deeply_nested_config_is_corrupt_not_a_crash(tmp_path, good):
    _, model = good
    path = tmp_path / "deep.npz"
    save_npz_deterministic(path, {"config": np.array("[" * 100000 + "]" * 100000)})
    with pytest.raises(NRPInputError, match="corrupt"):
        LearnedModel.load(path)


@pytest.mark.parametrize(
    "case", ["version_string", "layers_not_dicts", "layer_without_in", "no_features", "n_reference_string"]
)
def test_predict_and_refine_give_one_error_line(tmp_path, good, capsys, case):
    d, model = good
    path, words = _broken(tmp_path, model, case)
    for extra in ([], ["--refine", str(d / "scan.ply")]):
        out = tmp_path / "out.npz"
        code = main(["--quiet", "predict", str(path), str(d / "scan.ply"), "-o", str(out), *extra])
        err = capsys.readouterr().err
        lines = [ln for ln in err.splitlines() if ln.startswith("error:")]
        assert code == 2 and len(lines) == 1 and words in lines[0] and "Traceback" not in err, err
        assert not out.exists()


def test_learned_batch_rows_name_the_broken_field(tmp_path, good):
    from nrp_core.batch import read_manifest, read_summary, run_batch

    d, model = good
    cases = ["version_string", "layers_not_dicts", "layer_without_in", "no_features", "n_reference_string"]
    paths = [_broken(tmp_path, model, c) for c in cases]
    lines = ["scan,model"] + [f"{d / 'scan.ply'},{p}" for p, _ in paths]
    (tmp_path / "m.csv").write_text("\n".join(lines) + "\n")
    rep = run_batch(read_manifest(tmp_path / "m.csv"), tmp_path / "out", workers=1, progress=False, executor=_Inline())
    assert (rep["ok"], rep["errors"]) == (0, len(cases))
    for row, (_, words) in zip(read_summary(tmp_path / "out" / "summary.csv"), paths):
        assert words in row["message"] and "Fix:" in row["message"] and "internal failure" not in row["message"]


class _Inline:
    """Runs batch tasks in this process (the worker code is the same; no process start-up)."""

    description = "inline"

    def run(self, tasks, fn):
        for tid, args in tasks.items():
            yield tid, fn(*args)
