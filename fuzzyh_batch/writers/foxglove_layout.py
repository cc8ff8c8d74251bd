"""A Foxglove layout for the MCAP files of a run, written beside them by the mcap writer.

Foxglove's layout JSON (what its "Layouts > Import from file" reads and "Export" writes):
``configById`` holds each panel's settings under an id ``<PanelType>!<name>``; ``layout`` is
the panel tree (``first``/``second`` split in a ``direction`` at ``splitPercentage``). This one
has the Image panel on the frames with the annotations (boxes, labels, rails) switched on, a
Plot panel of every estimator's distance over time, and the raw ``/distances`` records, so
that opening the MCAP with it shows the run at once.
"""

from __future__ import annotations

from typing import Sequence

from fuzzyh_batch.writers.viewer_common import field_names

IMAGE_PANEL = "Image!fuzzyh-camera"
PLOT_PANEL = "Plot!fuzzyh-distances"
RAW_PANEL = "RawMessages!fuzzyh-records"


def distance_path(topic: str, key: str) -> str:
    """The Plot panel's message path of one estimator's distance (``/distances.distance_m.fuzzyh``)."""
    return f"{topic}.distance_m.{key}"


def layout(
    image_topic: str, annotations_topic: str, distances_topic: str, estimators: Sequence[str], title: str = "fuzzyh-batch"
) -> dict:
    """The layout document for MCAP files with these topics and estimators."""
    keys = field_names(list(estimators))
    paths = [
        # one dot per detection: the records of all objects share the topic, so no lines
        {"value": distance_path(distances_topic, keys[e]), "label": e, "enabled": True,
         "timestampMethod": "receiveTime", "showLine": False}
        for e in estimators
    ]  # fmt: skip
    return {
        "configById": {
            IMAGE_PANEL: {
                "imageMode": {
                    "imageTopic": image_topic,
                    "annotations": {annotations_topic: {"visible": True}},
                },
            },
            PLOT_PANEL: {
                "title": f"{title}: distance per estimator (m)",
                "paths": paths,
                "showXAxisLabels": True,
                "showYAxisLabels": True,
                "showLegend": True,
                "legendDisplay": "floating",
                "showPlotValuesInLegend": True,
                "isSynced": True,
                "xAxisVal": "timestamp",
                "sidebarDimension": 240,
            },
            RAW_PANEL: {"topicPath": distances_topic, "diffEnabled": False, "diffMethod": "custom", "diffTopicPath": "",
                        "showFullMessageForDiff": False},  # fmt: skip
        },
        "globalVariables": {},
        "userNodes": {},
        "playbackConfig": {"speed": 1},
        "layout": {
            "direction": "row",
            "first": IMAGE_PANEL,
            "second": {"direction": "column", "first": PLOT_PANEL, "second": RAW_PANEL, "splitPercentage": 65},
            "splitPercentage": 55,
        },
    }
