"""The yolo detector on tiny ONNX graphs built here, one per output layout, whose output is a
known constant: letterbox, decoding, thresholds, NMS, class filter, names from the metadata,
and the errors a wrong model gives at validation time."""

from __future__ import annotations

import importlib

import numpy as np
import onnx
import pytest
from onnx import TensorProto, helper, numpy_helper
from pydantic import ValidationError

from fuzzyh_batch.detectors.yolo import YoloDetector, YoloParams
from fuzzyh_batch.plugins import get_registry
from fuzzyh_batch.types import Frame

NAMES = "{0: 'Normal', 1: 'Fall'}"


def constant_model(path, output: np.ndarray, metadata: dict[str, str], input_size=(64, 64)):
    """An ONNX model with one image input whose output is ``output`` (plus 0 x the input's mean,
    so that the input is used)."""
    w, h = input_size
    nodes = [
        helper.make_node("ReduceMean", ["images"], ["mean"], axes=[0, 1, 2, 3], keepdims=0),
        helper.make_node("Mul", ["mean", "zero"], ["nothing"]),
        helper.make_node("Add", ["table", "nothing"], ["output0"]),
    ]
    graph = helper.make_graph(
        nodes,
        "constant",
        [helper.make_tensor_value_info("images", TensorProto.FLOAT, [1, 3, h, w])],
        [helper.make_tensor_value_info("output0", TensorProto.FLOAT, list(output.shape))],
        initializer=[
            numpy_helper.from_array(output.astype(np.float32), "table"),
            numpy_helper.from_array(np.zeros(1, np.float32), "zero"),
        ],
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 13)])
    model.ir_version = 8
    helper.set_model_props(model, metadata)
    onnx.checker.check_model(model)
    onnx.save(model, str(path))
    return path


# Candidates in model-input pixels (64 x 64): cx, cy, w, h, score Normal, score Fall.
CANDIDATES = np.array(
    [
        [20, 30, 10, 20, 0.90, 0.05],  # a Normal person
        [21, 30, 10, 20, 0.80, 0.10],  # its duplicate (IoU 0.82): removed by NMS
        [44, 36, 8, 16, 0.05, 0.70],  # a Fall person
        [50, 20, 6, 6, 0.10, 0.15],  # below the score threshold
    ],
    dtype=np.float32,
)

# A 128 x 96 frame goes into 64 x 64 at gain 0.5, 64 x 48, padded 8 rows at the top.
# Input box (x1, y1, x2, y2) -> frame: ((x - 0) / 0.5 - 0.5, (y - 8) / 0.5 - 0.5).
EXPECTED = {
    "Normal": [29.5, 23.5, 49.5, 63.5],
    "Fall": [79.5, 39.5, 95.5, 71.5],
}


def frame(image=None):
    if image is None:
        image = np.full((96, 128, 3), 50, np.uint8)
    return Frame("t", 0, 0, image)


def assert_expected(dets, labels=("Normal", "Fall")):
    assert sorted(dets.label) == sorted(labels)
    for label in labels:
        np.testing.assert_allclose(dets.xyxy[list(dets.label).index(label)], EXPECTED[label], atol=1e-4)


@pytest.fixture(scope="module")
def models(tmp_path_factory):
    folder = tmp_path_factory.mktemp("models")
    v8 = CANDIDATES.T[None]  # [1, 4 + nc, N]
    obj = CANDIDATES[:, 4:].max(axis=1, keepdims=True)
    v5 = np.concatenate([CANDIDATES[:, :4], obj, CANDIDATES[:, 4:] / obj], axis=1)[None]  # [1, N, 5 + nc]
    xyxy = np.concatenate([CANDIDATES[:, :2] - CANDIDATES[:, 2:4] / 2, CANDIDATES[:, :2] + CANDIDATES[:, 2:4] / 2], axis=1)
    e2e = np.array([list(xyxy[0]) + [0.9, 0], list(xyxy[2]) + [0.7, 1], list(xyxy[3]) + [0.15, 1]] + [[0] * 6] * 5, np.float32)[None]
    detect = {"names": NAMES, "task": "detect", "imgsz": "[64, 64]", "stride": "32"}
    return {
        "yolov8": constant_model(folder / "v8.onnx", v8, detect),
        "yolov5": constant_model(folder / "v5.onnx", v5, {"names": NAMES, "stride": "32"}),
        "end2end": constant_model(folder / "e2e.onnx", e2e, {**detect, "args": "{'batch': 1, 'nms': True}"}),
        "classify": constant_model(folder / "cls.onnx", np.zeros((1, 1000)), {"names": "{0: 'a'}", "task": "classify"}),
        "flat": constant_model(folder / "flat.onnx", np.zeros((1, 1000)), {}),
        # Without names the layout is told by the shape: many more candidates than channels.
        "nameless": constant_model(folder / "nameless.onnx", np.concatenate([v8, np.zeros((1, 6, 16))], axis=2), {}),
    }


@pytest.mark.parametrize("layout", ["yolov8", "yolov5", "end2end"])
def test_each_layout_decodes_to_the_known_boxes(models, layout):
    det = YoloDetector(YoloParams(model=str(models[layout])))
    assert det.setup.layout == layout
    dets = det.detect(frame(), None)
    assert_expected(dets)
    np.testing.assert_allclose(np.sort(dets.score), [0.7, 0.9], atol=1e-6)


@pytest.mark.parametrize("layout", ["yolov8", "yolov5", "end2end"])
def test_class_filter_rename_and_threshold(models, layout):
    det = YoloDetector(YoloParams(model=str(models[layout]), classes=["Fall"], rename={"Fall": "person"}))
    dets = det.detect(frame(), None)
    assert list(dets.label) == ["person"]
    np.testing.assert_allclose(dets.xyxy[0], EXPECTED["Fall"], atol=1e-4)
    high = YoloDetector(YoloParams(model=str(models[layout]), score_threshold=0.8)).detect(frame(), None)
    assert list(high.label) == ["Normal"]


def test_layout_given_explicitly_is_checked(models):
    assert YoloDetector(YoloParams(model=str(models["yolov8"]), layout="yolov8")).setup.layout == "yolov8"
    with pytest.raises(ValidationError, match="does not fit layout 'yolov5'"):
        YoloParams(model=str(models["yolov8"]), layout="yolov5")


def test_grey_and_16_bit_frames_are_accepted(models):
    det = YoloDetector(YoloParams(model=str(models["yolov8"])))
    assert_expected(det.detect(frame(np.full((96, 128), 50, np.uint8)), None))
    assert_expected(det.detect(frame(np.random.default_rng(0).integers(0, 60000, (96, 128)).astype(np.uint16)), None))


def test_letterbox_fills_the_input_as_ultralytics_does(models):
    det = YoloDetector(YoloParams(model=str(models["yolov8"])))
    image = np.zeros((96, 128, 3), np.uint8)
    image[..., 0] = 255  # blue in BGR
    det.detect(frame(image), None)
    buf = det._input[0]
    np.testing.assert_allclose(buf[:, :8], 114 / 255, atol=1e-6)  # top padding
    np.testing.assert_allclose(buf[:, 56:], 114 / 255, atol=1e-6)  # bottom padding
    np.testing.assert_allclose(buf[2, 8:56], 1.0)  # blue is the third (RGB) plane
    np.testing.assert_allclose(buf[:2, 8:56], 0.0)


def test_class_names_fall_back_to_indices_without_metadata(models):
    det = YoloDetector(YoloParams(model=str(models["nameless"])))
    assert sorted(det.detect(frame(), None).label) == ["0", "1"]


def test_wrong_models_are_validation_errors(models, tmp_path):
    with pytest.raises(ValidationError, match="file not found"):
        YoloParams(model=str(tmp_path / "missing.onnx"))
    with pytest.raises(ValidationError, match="'classify' model, not an object-detection"):
        YoloParams(model=str(models["classify"]))
    with pytest.raises(ValidationError, match=r"not a detection output \[1, A, B\]"):
        YoloParams(model=str(models["flat"]))
    with pytest.raises(ValidationError, match="classes \\['person'\\] are not in the model; it has: Normal, Fall"):
        YoloParams(model=str(models["yolov8"]), classes=["person"])
    with pytest.raises(ValidationError, match=r"rename \['Norml'\] names no class of the model"):
        YoloParams(model=str(models["yolov8"]), rename={"Norml": "person"})
    junk = tmp_path / "junk.onnx"
    junk.write_bytes(b"not a model")
    with pytest.raises(ValidationError, match="onnxruntime cannot open it"):
        YoloParams(model=str(junk))
    with pytest.raises(ValidationError, match="package 'no_such_package_xyz' is not installed"):
        YoloParams(model="package:no_such_package_xyz/model.onnx")


def test_model_from_a_package_and_relative_to_the_pipeline(models, tmp_path, monkeypatch):
    package = tmp_path / "site" / "detector_models_pkg"
    (package / "weights").mkdir(parents=True)
    (package / "__init__.py").write_text("raise ImportError('importing the package is not needed')\n")
    (package / "weights" / "v8.onnx").write_bytes(models["yolov8"].read_bytes())
    monkeypatch.syspath_prepend(str(tmp_path / "site"))
    importlib.invalidate_caches()
    params = YoloParams(model="package:detector_models_pkg/weights/v8.onnx")
    assert params.model == str(package / "weights" / "v8.onnx")
    with pytest.raises(ValidationError, match="no file 'weights/v5.onnx'"):
        YoloParams(model="package:detector_models_pkg/weights/v5.onnx")
    spec = get_registry().get("detector", "yolo")
    relative = spec.params.model_validate({"model": "v8.onnx"}, context={"base_dir": models["yolov8"].parent})
    assert_expected(spec.build(relative).detect(frame(), None))


def test_sessions_are_shared_between_detectors(models):
    a = YoloDetector(YoloParams(model=str(models["yolov8"])))
    b = YoloDetector(YoloParams(model=str(models["yolov8"])))
    c = YoloDetector(YoloParams(model=str(models["yolov8"]), intra_op_threads=1))
    assert a.session is b.session
    assert c.session is not a.session
