"""Built-in detectors, registered exactly as a third-party plugin registers its stages."""

from fuzzyh_batch import hookimpl
from fuzzyh_batch.detectors.external import BoxesDetector, BoxesParams
from fuzzyh_batch.detectors.hotspot import HotspotDetector, HotspotParams
from fuzzyh_batch.detectors.yolo import YoloDetector, YoloParams


@hookimpl
def register_detectors(register):
    register("hotspot", HotspotDetector, params=HotspotParams,
             description="Warm blobs against the night background (top-hat contrast, noise-adaptive threshold, shape filters); no model needed.")
    register("boxes", BoxesDetector, params=BoxesParams,
             description="Boxes from a file (CSV such as truth.csv or a results CSV, COCO JSON, OpenLABEL 2D boxes of a stream), by frame file name, index or timestamp.")
    register("yolo", YoloDetector, params=YoloParams,
             description="Any Ultralytics-format ONNX detection model (YOLOv5, YOLOv8/YOLO11, end-to-end exports) through onnxruntime.")
