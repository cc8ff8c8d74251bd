"""Real thermal frames without a railway (tests/data/thermal, see tests/data/NOTICE): the
finders must not make up rails, on 16-bit radiometric counts or a colour-palette photo."""

from pathlib import Path

import cv2
import pytest

from fuzzyh_batch.plugins import get_registry
from fuzzyh_batch.rails.hough import HoughParams
from fuzzyh_batch.rails.region_growing import RegionGrowingParams
from fuzzyh_batch.types import Frame

DATA = Path(__file__).resolve().parents[1] / "data" / "thermal"


@pytest.mark.parametrize(
    "name, flags",
    [("flirpy_example_radiometric.tiff", cv2.IMREAD_UNCHANGED), ("street_two_people_flir.jpg", cv2.IMREAD_COLOR)],
)
@pytest.mark.parametrize("finder, params", [("region-growing", RegionGrowingParams), ("hough", HoughParams)])
def test_no_rails_where_there_is_no_track(name, flags, finder, params):
    image = cv2.imread(str(DATA / name), flags)
    assert image is not None
    if name.endswith(".tiff"):
        assert image.dtype.name == "uint16"
    stage = get_registry().get("rails", finder).build(params())
    for i in range(3):  # and while it keeps looking
        assert stage.find(Frame("real", i, 0, image)) is None
