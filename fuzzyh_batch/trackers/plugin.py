"""Built-in trackers, registered exactly as a third-party plugin registers its stages."""

from fuzzyh_batch import hookimpl
from fuzzyh_batch.trackers.params import GroundTrackerParams


def _ground(params: GroundTrackerParams):
    # imported when a tracker is built, so that listing plugins does not pay for scipy's imports
    from fuzzyh_batch.trackers.ground import GroundTracker

    return GroundTracker(params)


@hookimpl
def register_trackers(register):
    register(
        "ground",
        _ground,
        params=GroundTrackerParams,
        description="Tracks in the track's ground plane (metres through the calibration, else pixels): Kalman constant "
        "velocity, Mahalanobis gate, optimal assignment; each track's distances smoothed offline per estimator.",
    )
