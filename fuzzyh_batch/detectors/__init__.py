"""Detector stages: objects (people first) in a frame."""
