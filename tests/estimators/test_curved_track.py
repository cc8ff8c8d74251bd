"""The calibrated estimators on a curve: distances along the track, from one conversion."""

import numpy as np
import pytest
from calib_flat_track import CurvedTrackCamera, build_estimator as build

from fuzzyh_batch.calibration import calibrate
from fuzzyh_batch.types import REASON_EXTRAPOLATED, Frame

CAM = CurvedTrackCamera()
FRAME = Frame("rec", 0, 0, np.zeros((480, 640), np.uint8))
CHAINAGE = np.array([60.0, 125.0, 260.0, 333.0, 475.0, 590.0, 640.0])
LATERAL = np.array([0.0, 1.0, -1.5, 0.0, 2.5, 0.0, -0.5])


@pytest.fixture(scope="module")
def cal_path(tmp_path_factory):
    path = tmp_path_factory.mktemp("curve") / "cal.yaml"
    calibrate(CAM.marks(range(50, 601, 50)), consecutive=True).save(path)
    return path


@pytest.mark.parametrize("name, params", [
    ("homography", {}), ("homography", {"matrix": "H300-350"}), ("multi-homography", {}),
    ("multi-homography", {"ranges": "consecutive"}), ("fuzzyh", {}),
])  # fmt: skip
def test_every_plane_estimator_gives_the_distance_along_the_curve(cal_path, name, params):
    est = build(name, calibration=cal_path, **params)
    got = est.estimate(FRAME, CAM.person_boxes(CHAINAGE, LATERAL), None)
    np.testing.assert_allclose(got.metres, CHAINAGE, rtol=1e-7)


def test_fuzzyh_flags_the_distances_beyond_the_marks(cal_path):
    got = build("fuzzyh", calibration=cal_path).estimate(FRAME, CAM.person_boxes(CHAINAGE, LATERAL), None)
    assert list(got.reasons) == [None] * 6 + [REASON_EXTRAPOLATED]
