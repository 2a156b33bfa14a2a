"""The model contract (avtl/models/onnx.py, docs/models-contract.md) and the tie rule (avtl/core/states.py).

Every refusal here is checked on real files run through real ONNX Runtime: the shipped models, copies of
them with a doctored manifest, and files that are not ONNX at all (a pickle and a zip whose sha256 matches
their manifest, random bytes).
"""

from __future__ import annotations

import json
import pickle
import shutil
import zipfile
from pathlib import Path

import numpy as np
import pytest

from avtl.core.fusion import decision_level, hsv_decision, state_from_probabilities
from avtl.core.hsv import decide
from avtl.core.states import state_and_confidence, state_from_scores, states_from_scores
from avtl.core.types import LightState
from avtl.models.audio_classifier import AudioClassifier, AudioModel
from avtl.models.detector import DetectorModel, OnnxDetector
from avtl.models.fusion import FusionModel
from avtl.models.manifest import MANIFEST_FORMAT, Manifest, ManifestError, load_manifest, sha256_of
from avtl.models.onnx import ModelContractError, OnnxModel
from avtl.models.onnx_file import NotOnnxError, read_onnx_info
from avtl.models.registry import SHIPPED_MODELS, models_dir

RED, GREEN, UNAVAILABLE = LightState.RED, LightState.GREEN, LightState.UNAVAILABLE


def _copy_model(name: str, dest: Path, edit=None, payload: bytes | None = None) -> Path:
    """Copy a shipped model into ``dest`` (optionally replacing the ONNX bytes, keeping the sha256 valid)
    with its manifest edited by ``edit(dict)``; returns the copy's .onnx path."""
    src = models_dir() / f"{name}.onnx"
    onnx = dest / f"{name}.onnx"
    if payload is None:
        shutil.copyfile(src, onnx)
    else:
        onnx.write_bytes(payload)
    manifest = json.loads(src.with_suffix(".json").read_text())
    manifest["sha256"] = sha256_of(onnx)
    if edit is not None:
        edit(manifest)
    onnx.with_suffix(".json").write_text(json.dumps(manifest, indent=2))
    return onnx


# --- manifests -------------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", SHIPPED_MODELS)
def test_shipped_manifests_carry_version_format_and_data(name):
    manifest, onnx = load_manifest(models_dir() / f"{name}.json")  # sha256 verified
    raw = json.loads((models_dir() / f"{name}.json").read_text())
    assert raw["format"] == MANIFEST_FORMAT
    from packaging.version import Version

    assert Version(raw["avtl_version"]) >= Version("0.1.0")
    assert manifest.data["source"], "what the training data were"
    assert manifest.data["made_with"], "how to remake the training data"
    if "ptl-korea" in manifest.data["source"]:  # trained on the real photos: their licence asks for credit
        assert "CC BY 4.0" in manifest.data["credit"] and "chanyoung" in manifest.data["credit"]
    info = read_onnx_info(onnx)
    assert info.inputs and info.outputs


def test_manifest_json_error_names_file_line_and_column(tmp_path):
    onnx = _copy_model("audio-rf-au", tmp_path)
    text = onnx.with_suffix(".json").read_text().replace('"kind": "audio",', '"kind": "audio"', 1)
    onnx.with_suffix(".json").write_text(text)
    line = next(i for i, row in enumerate(text.splitlines(), 1) if '"kind"' in row) + 1
    with pytest.raises(ManifestError, match=rf"audio-rf-au\.json:{line}:\d+: not valid JSON"):
        AudioModel.load(onnx)


def test_newer_manifest_format_is_refused_with_both_versions(tmp_path):
    def newer(m):
        m["format"] = MANIFEST_FORMAT + 1
        m["avtl_version"] = "9.0.0"

    onnx = _copy_model("audio-rf-au", tmp_path, newer)
    from avtl import __version__

    with pytest.raises(ManifestError) as err:
        AudioModel.load(onnx)
    assert (
        f"made by avtl 9.0.0 (manifest format {MANIFEST_FORMAT + 1}); this avtl ({__version__}) reads up to "
        f"format {MANIFEST_FORMAT}: upgrade avtl" in str(err.value)
    )


def test_manifest_without_format_is_format_1_and_loads(tmp_path):
    onnx = _copy_model("audio-rf-au", tmp_path, lambda m: m.pop("format"))
    assert AudioModel.load(onnx).manifest.format == 1


def test_wrong_kind_and_wrong_checksum_are_refused(tmp_path):
    onnx = _copy_model("audio-rf-au", tmp_path)
    with pytest.raises(ManifestError, match="manifest kind is 'audio', but FusionModel loads 'fusion'"):
        FusionModel.load(onnx)
    with open(onnx, "r+b") as f:  # flip one byte of the weights
        f.seek(1000)
        b = f.read(1)
        f.seek(1000)
        f.write(bytes([b[0] ^ 0xFF]))
    with pytest.raises(ManifestError, match="sha256 does not match its manifest"):
        AudioModel.load(onnx)


def test_manifest_may_not_point_outside_its_folder(tmp_path):
    onnx = _copy_model("audio-rf-au", tmp_path, lambda m: m.update(onnx="../audio-rf-au.onnx"))
    with pytest.raises(ManifestError, match="must be a file name beside the manifest"):
        AudioModel.load(onnx)


# --- files that are not ONNX (their sha256 matches, so only the content check stops them) -----------------


def test_pickle_named_onnx_is_refused_without_unpickling(tmp_path):
    payload = pickle.dumps({"model": list(range(10))}, protocol=4)
    onnx = _copy_model("audio-rf-au", tmp_path, payload=payload)
    with pytest.raises(NotOnnxError) as err:
        AudioModel.load(onnx)
    assert str(err.value) == f"{onnx} is a Python pickle, not an ONNX model; avtl never unpickles models"


def test_protocol_0_pickle_is_recognised(tmp_path):
    onnx = _copy_model("fusion-rf", tmp_path, payload=pickle.dumps([1, 2], protocol=0))
    with pytest.raises(NotOnnxError, match="is a Python pickle"):
        FusionModel.load(onnx)


def test_zip_archive_is_refused(tmp_path):
    archive = tmp_path / "ckpt.zip"
    with zipfile.ZipFile(archive, "w") as z:
        z.writestr("archive/data.pkl", pickle.dumps({"w": 1}))
    onnx = _copy_model("ptl-detector-single", tmp_path, payload=archive.read_bytes())
    with pytest.raises(NotOnnxError, match="is a zip archive .* not an ONNX model; avtl never unpickles"):
        DetectorModel.load(onnx)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_random_bytes_are_not_an_onnx_model(tmp_path, seed):
    payload = np.random.default_rng(seed).integers(0, 256, 50_000, dtype=np.uint8).tobytes()
    onnx = _copy_model("audio-rf-au", tmp_path, payload=payload)
    with pytest.raises(NotOnnxError, match=r"is not an ONNX model"):
        AudioModel.load(onnx)


def test_truncated_onnx_is_refused(tmp_path):
    data = (models_dir() / "fusion-rf.onnx").read_bytes()
    onnx = _copy_model("fusion-rf", tmp_path, payload=data[: len(data) // 2])
    with pytest.raises(NotOnnxError, match="is not an ONNX model"):
        FusionModel.load(onnx)


# --- the graph against the manifest ----------------------------------------------------------------------


def test_feature_count_of_graph_must_match_the_manifest(tmp_path):
    def fewer_mfcc(m):
        m["feature_config"]["n_mfcc"] = 12
        m["feature_config"].pop("feature_names")
        m["input"]["features"] = 24

    onnx = _copy_model("audio-rf-au", tmp_path, fewer_mfcc)
    with pytest.raises(ModelContractError, match="graph input takes 48 features, the manifest gives 24"):
        AudioModel.load(onnx)


def test_manifest_input_must_agree_with_its_feature_config(tmp_path):
    onnx = _copy_model("fusion-rf", tmp_path, lambda m: m["input"].update(features=26))
    with pytest.raises(
        ModelContractError, match="manifest input says 26 features, its feature_config gives 50"
    ):
        FusionModel.load(onnx)


def test_detector_size_and_class_count_must_match(tmp_path):
    onnx = _copy_model("ptl-detector-single", tmp_path, lambda m: m["input"].update(height=320))
    with pytest.raises(ModelContractError, match="graph input is 384x640, the manifest says 320x640"):
        DetectorModel.load(onnx)
    onnx.unlink()
    onnx = _copy_model("ptl-detector-single", tmp_path, lambda m: m.update(classes=["red", "green"]))
    with pytest.raises(ModelContractError, match="has 1 class rows, the manifest names 2 classes"):
        DetectorModel.load(onnx)


def test_wrong_input_shapes_are_refused_never_reshaped():
    fusion = FusionModel.load()
    with pytest.raises(ValueError, match="fusion-rf expects 50 features per row, got 26"):
        fusion.predict_proba(np.zeros((3, 26), np.float32))
    with pytest.raises(ValueError, match="expects 50 features per row"):
        fusion.predict_proba(np.zeros(100, np.float32))  # 2 x 50 flattened: not silently two rows
    audio = AudioModel.load()
    with pytest.raises(ValueError, match="audio-rf-au expects 48 features per row, got 24"):
        audio.predict_proba(np.zeros((5, 24), np.float32))


@pytest.mark.parametrize("cls,name,n", [(AudioModel, "audio-rf-au", 48), (FusionModel, "fusion-rf", 50)])
def test_predict_proba_is_n_by_classes_float32(cls, name, n):
    model = cls.load(name)
    X = np.random.default_rng(0).normal(0, 10, (7, n)).astype(np.float32)
    p = model.predict_proba(X)
    assert p.shape == (7, 2) and p.dtype == np.float32
    np.testing.assert_allclose(p.sum(axis=1), 1.0, atol=1e-5)
    assert model.predict_proba(X[0]).shape == (1, 2)  # one row given as a vector is one row
    assert model.predict_proba(X[:0]).shape == (0, 2)


def test_columns_are_mapped_by_class_name(tmp_path):
    """The same graph with the manifest's classes swapped must swap the returned columns: the label ids
    of the graph are read and looked up by name, not assumed to be (red, green)."""
    X = np.random.default_rng(1).normal(0, 10, (20, 48)).astype(np.float32)
    original = AudioModel.load("audio-rf-au").predict_proba(X)
    assert not np.allclose(original[:, 0], original[:, 1])
    onnx = _copy_model("audio-rf-au", tmp_path, lambda m: m.update(classes=["green", "red"]))
    swapped = AudioModel.load(onnx).predict_proba(X)
    np.testing.assert_array_equal(swapped, original[:, ::-1])


def test_non_finite_rows_get_nan_probabilities_and_no_state():
    audio = AudioModel.load()
    X = np.zeros((3, 48), np.float32)
    X[1, 5] = np.nan
    X[2, 0] = np.inf
    p = audio.predict_proba(X)
    assert np.all(np.isfinite(p[0])) and np.all(np.isnan(p[1:]))
    states = audio.predict(X)
    assert states[0] in (RED, GREEN) and states[1:] == [UNAVAILABLE, UNAVAILABLE]


def test_old_names_stay_importable():
    from avtl.pipeline.models import FusionClassifier

    assert OnnxDetector is DetectorModel and FusionClassifier is FusionModel
    assert issubclass(AudioClassifier, AudioModel) and issubclass(AudioModel, OnnxModel)
    old = AudioClassifier.load()
    with pytest.warns(DeprecationWarning):
        p = old.predict_proba(np.zeros(old.frame_samples, np.float32))  # one raw frame, the old contract
    assert p.shape == (2,)
    np.testing.assert_array_equal(p, AudioModel.load().predict_proba_frame(np.zeros(4000, np.float32))[0])


def test_written_manifest_records_version_format_and_data(tmp_path):
    from avtl import __version__
    from avtl.models.manifest import write_manifest

    onnx = tmp_path / "m.onnx"
    shutil.copyfile(models_dir() / "fusion-rf.onnx", onnx)
    m = Manifest("m", "fusion", ["red", "green"], "", training={"images": "/d/images", "audio": "/d/a"})
    write_manifest(onnx, m)
    raw = json.loads(onnx.with_suffix(".json").read_text())
    assert raw["avtl_version"] == __version__ and raw["format"] == MANIFEST_FORMAT
    assert raw["data"] == {"images": "/d/images", "audio": "/d/a"}
    assert raw["sha256"] == sha256_of(onnx)


# --- the one tie rule, stage by stage --------------------------------------------------------------------


def test_state_from_scores_rule():
    assert state_from_scores(0.6, 0.4) is RED and state_from_scores(1, 3) is GREEN
    for red, green in [(0.5, 0.5), (0, 0), (np.nan, 0.2), (0.9, np.nan), (np.inf, 0.0), (-np.inf, 1.0)]:
        assert state_from_scores(red, green) is UNAVAILABLE, (red, green)
    assert state_and_confidence(3, 1) == (RED, 0.75)
    assert state_and_confidence(0.5, 0.5) == (UNAVAILABLE, 0.0)
    assert states_from_scores(np.array([[1, 0], [0, 1], [1, 1]])) == [RED, GREEN, UNAVAILABLE]


def test_hsv_stage_tie_and_garbage():
    assert decide(50, 50).state is UNAVAILABLE and decide(0, 0).state is UNAVAILABLE
    assert decide(51, 50).state is RED and decide(50, 51).state is GREEN
    assert hsv_decision(40.0, 40.0) is UNAVAILABLE and hsv_decision(np.nan, 10.0) is UNAVAILABLE


def test_fusion_stage_tie_and_nan():
    assert state_from_probabilities([0.5, 0.5]) == (UNAVAILABLE, 0.0)
    assert state_from_probabilities([np.nan, np.nan]) == (UNAVAILABLE, 0.0)
    assert state_from_probabilities([0.25, 0.75]) == (GREEN, 0.75)


def test_decision_level_tie_and_nan_audio():
    state, conf, scores = decision_level([0.75, 0.25], GREEN, 0.5)  # 0.75 vs 0.25 + 0.5: an exact tie
    assert state is UNAVAILABLE and conf == 0.0 and scores.tolist() == [0.75, 0.75]
    assert decision_level([0.5, 0.5], UNAVAILABLE, 0.0)[0] is UNAVAILABLE
    # Garbage audio (NaN probabilities) counts as missing audio: vision still decides.
    state, conf, _ = decision_level([np.nan, np.nan], RED, 0.7)
    assert state is RED and conf == 1.0
    assert decision_level([np.nan, np.nan], UNAVAILABLE, 0.0)[0] is UNAVAILABLE


@pytest.fixture(scope="module")
def tie_audio_model(tmp_path_factory) -> Path:
    """An audio forest whose every answer is exactly [0.5, 0.5] (one tree, one leaf holding both classes),
    with the shipped model's feature configuration."""
    pytest.importorskip("skl2onnx")
    from sklearn.ensemble import RandomForestClassifier

    from avtl.models.manifest import write_manifest
    from avtl.train.audio import export_onnx

    shipped, _ = load_manifest(models_dir() / "audio-rf-au.json")
    forest = RandomForestClassifier(n_estimators=1, bootstrap=False, random_state=0)
    forest.fit(np.zeros((2, 48), np.float32), [0, 1])
    out = tmp_path_factory.mktemp("tie") / "tie.onnx"
    export_onnx(forest, 48, out)
    write_manifest(
        out,
        Manifest(
            "tie",
            "audio",
            ["red", "green"],
            "",
            input={"features": 48},
            feature_config=shipped.feature_config,
        ),
    )
    return out


def test_audio_tie_is_unavailable_not_red(tie_audio_model):
    model = AudioModel.load(tie_audio_model)
    frame = np.random.default_rng(0).normal(0, 0.1, model.frame_samples).astype(np.float32)
    proba = model.predict_proba_frame(frame)
    assert proba.tolist() == [[0.5, 0.5]]
    assert int(np.argmax(proba[0])) == 0  # the old rule (argmax) called this red
    assert model.predict_frame(frame) is UNAVAILABLE
    assert model.predict(model.features(frame)[None]) == [UNAVAILABLE]
    assert AudioClassifier.load(tie_audio_model).predict(frame) is UNAVAILABLE  # the old name too


def test_audio_tie_is_unavailable_in_the_pipeline(tie_audio_model):
    from avtl.pipeline.analyzers import AudioAnalyzer

    model = AudioModel.load(tie_audio_model)
    obs = AudioAnalyzer(model).analyze(np.zeros(model.frame_samples, np.float32) + 0.01)
    assert obs.probabilities == (0.5, 0.5) and obs.state is UNAVAILABLE
