"""A Foxglove layout for the MCAP files of a run, written beside them by the mcap writer.

Foxglove's layout JSON (what its "Layouts > Import from file" reads and "Export" writes):
``configById`` holds each panel's settings under an id ``<PanelType>!<name>``; ``layout`` is
the panel tree (``first``/``second`` split in a ``direction`` at ``splitPercentage``). This one
has the Image panel on the frames with the annotations (boxes, labels, rails) switched on, a
Plot panel of every estimator's distance over time (the tracks' smoothed distances when the
run has a tracker, else every detection's), and the raw records, so that opening the MCAP
with it shows the run at once.
"""

from __future__ import annotations

from typing import Sequence

from fuzzyh_batch.writers.viewer_common import field_names

IMAGE_PANEL = "Image!fuzzyh-camera"
PLOT_PANEL = "Plot!fuzzyh-distances"
RAW_PANEL = "RawMessages!fuzzyh-records"


def distance_path(topic: str, field: str, key: str) -> str:
    """The Plot panel's message path of one estimator's distance (``/distances.distance_m.fuzzyh``)."""
    return f"{topic}.{field}.{key}"


def layout(
    image_topic: str,
    annotations_topic: str,
    distances_topic: str,
    estimators: Sequence[str],
    title: str = "fuzzyh-batch",
    tracks_topic: str | None = None,
) -> dict:
    """The layout document for MCAP files with these topics and estimators; with
    ``tracks_topic`` (a tracked run) the plot is of the tracks' smoothed distances."""
    keys = field_names(list(estimators))
    topic, field, what = (tracks_topic, "smoothed_m", "smoothed") if tracks_topic else (distances_topic, "distance_m", "")
    paths = [
        # one dot per hit: the records of all objects share the topic, so no lines
        {"value": distance_path(topic, field, keys[e]), "label": f"{e} {what}".strip(), "enabled": True,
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
                "title": f"{title}: {what + ' ' if what else ''}distance per estimator (m)",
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
            RAW_PANEL: {"topicPath": topic, "diffEnabled": False, "diffMethod": "custom", "diffTopicPath": "",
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
