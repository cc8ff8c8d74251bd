"""Labelled boxes from outside: CSV (this project's results and the generator's truth.csv),
COCO JSON and OpenLABEL (OSDaR23), as one column table (:class:`BoxTable`); and OpenLABEL's
camera streams and 3D cuboids, for calibration and ground truth.

>>> from fuzzyh_batch.labels import load_boxes
>>> table = load_boxes("truth.csv")            # or a COCO file, or an OpenLABEL file + stream
>>> table.xyxy, table.frame, table.timestamp_ns, table.name, table.recording
"""

from fuzzyh_batch.labels.load import FORMATS, detect_format, load_boxes
from fuzzyh_batch.labels.table import BoxTable, LabelsError

__all__ = ["FORMATS", "BoxTable", "LabelsError", "detect_format", "load_boxes"]
