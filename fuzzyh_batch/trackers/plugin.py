"""Built-in trackers, registered exactly as a third-party plugin registers its stages."""

from fuzzyh_batch import hookimpl
from fuzzyh_batch.trackers.ground import GroundTracker, GroundTrackerParams


@hookimpl
def register_trackers(register):
    register(
        "ground",
        GroundTracker,
        params=GroundTrackerParams,
        description="Tracks in the track's ground plane (metres through the calibration, else pixels): Kalman constant "
        "velocity, Mahalanobis gate, optimal assignment; each track's distances smoothed offline per estimator.",
    )
