import pytest

from support_trackers import write_calibration


@pytest.fixture(scope="session")
def calibration_file(tmp_path_factory):
    return write_calibration(tmp_path_factory.mktemp("cal") / "calibration.yaml")
