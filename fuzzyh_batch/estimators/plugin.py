"""Built-in estimators, registered exactly as a third-party plugin registers its stages."""

from fuzzyh_batch import hookimpl
from fuzzyh_batch.estimators.fuzzyh import FuzzyhEstimator, FuzzyhParams
from fuzzyh_batch.estimators.homography import HomographyEstimator, HomographyParams
from fuzzyh_batch.estimators.multi_homography import MultiHomographyEstimator, MultiHomographyParams
from fuzzyh_batch.estimators.pinhole_height import PinholeHeightEstimator, PinholeHeightParams
from fuzzyh_batch.estimators.rail_gauge import RailGaugeEstimator, RailGaugeParams


@hookimpl
def register_estimators(register):
    register("homography", HomographyEstimator, params=HomographyParams,
             description="One calibration matrix (default the full-range one): distance = y of H^-1 (u, v, 1) at the foot point.")
    register("multi-homography", MultiHomographyEstimator, params=MultiHomographyParams,
             description="The range matrix whose image rows contain the foot row (nearest range centre where ranges overlap).")
    register("pinhole-height", PinholeHeightEstimator, params=PinholeHeightParams,
             description="Distance from the box height: fy * class height / box height in pixels.")
    register("rail-gauge", RailGaugeEstimator, params=RailGaugeParams,
             description="Distance from the gauge in pixels between the rails at the foot row.")
    register("fuzzyh", FuzzyhEstimator, params=FuzzyhParams,
             description="FuzzyH: range matrices blended by weights from Mamdani inference on (dh, v), as in the paper.")
