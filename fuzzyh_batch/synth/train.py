"""The camera on a moving train: where it is along the track, and how it is turned, frame by frame.

The train runs along the track's centre line at constant speed. Its body lies along the chord
from the rear bogie to the front one (``bogie_spacing_m`` apart; the camera is above the front
one), so it pitches with the gradient and turns with the curve the way a rail vehicle does: a
gradient change or a curve entry turns it smoothly over one bogie spacing. The camera is mounted
on the body as the scenario's camera says: ``height_m`` above the rail plane and ``lateral_m``
right of the centre line, along the body's up and right axes, turned by ``pitch_deg``,
``yaw_deg`` and ``roll_deg`` against the body. On a level straight track the body axes are the
world axes, so the mounting is exactly the camera of a still scenario.
"""

from __future__ import annotations

import numpy as np

from fuzzyh_batch.synth.camera import rotation_world_to_camera
from fuzzyh_batch.synth.scenario import Scenario
from fuzzyh_batch.synth.track import Track

UP = np.array([0.0, 0.0, 1.0])


class TrainPath:
    def __init__(self, scenario: Scenario, track: Track):
        cam = scenario.camera
        self.track = track
        self.train = scenario.train
        self.mount = rotation_world_to_camera(cam.pitch_deg, cam.yaw_deg, cam.roll_deg)  # camera axes in body axes
        self.offset = np.array([cam.lateral_m, 0.0, cam.height_m])  # camera in body axes (right, forward, up)

    def chainage(self, t: float) -> float:
        """Where along the track the camera is at time t, metres."""
        return float(self.train.start_m + self.train.speed_m_s * t)

    def body(self, chainage: float) -> tuple[np.ndarray, np.ndarray]:
        """(front point on the centre line (3,), body axes (3, 3): columns right, forward, up in
        world coordinates) with the front bogie at ``chainage``."""
        front = self.track.to_world(0.0, chainage)
        spacing = self.train.bogie_spacing_m
        if spacing > 0:
            forward = front - self.track.to_world(0.0, chainage - spacing)
            forward = forward / np.linalg.norm(forward)
        else:
            forward = self.track.tangent(chainage)
        right = np.cross(forward, UP)
        right /= np.linalg.norm(right)
        up = np.cross(right, forward)
        return front, np.stack([right, forward, up], axis=1)

    def pose(self, chainage: float) -> tuple[np.ndarray, np.ndarray]:
        """(camera position (3,), world -> camera rotation (3, 3)) with the camera at ``chainage``."""
        front, axes = self.body(chainage)
        return front + axes @ self.offset, self.mount @ axes.T
