"""Trackers: objects followed from frame to frame, and their distances smoothed over the recording."""
