"""Built-in rail finders, registered exactly as a third-party plugin registers its stages."""

from fuzzyh_batch import hookimpl


@hookimpl
def register_rail_finders(register):
    from fuzzyh_batch.rails.hough import HoughFinder, HoughParams
    from fuzzyh_batch.rails.region_growing import RegionGrowingFinder, RegionGrowingParams
    from fuzzyh_batch.rails.static import StaticFinder, StaticParams

    register(
        "region-growing",
        RegionGrowingFinder,
        description="ridge seeds at the bottom of the frame grown upwards row by row, smooth curve per rail, "
        "followed from frame to frame (straight and curved track)",
        params=RegionGrowingParams,
    )
    register(
        "hough",
        HoughFinder,
        description="straight rails from Hough line segments sharing a vanishing point",
        params=HoughParams,
    )
    register(
        "static",
        StaticFinder,
        description="fixed rails through the calibration marks (static camera)",
        params=StaticParams,
    )
