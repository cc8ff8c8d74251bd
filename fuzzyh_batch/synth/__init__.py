"""Scenario generator: synthetic thermal railway footage with exact ground truth."""
