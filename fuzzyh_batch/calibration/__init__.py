"""Calibration: rail marks in, named homography matrices out."""
