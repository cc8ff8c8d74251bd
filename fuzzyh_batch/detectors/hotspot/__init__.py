"""``hotspot``: warm people against the night background, without a model (see detector.py)."""

from fuzzyh_batch.detectors.hotspot.detector import HotspotDetector, HotspotParams

__all__ = ["HotspotDetector", "HotspotParams"]
