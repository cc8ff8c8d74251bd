# The approach of `approach` over a gradient change and a gentle curve: a left-hand curve of
# 12000 m radius from 90 m on, and a 1 % climb from 120 m on (level before). The train starts at
# 70 m and runs over both in its first 3 s: its body (the chord between its bogies, 15 m apart)
# turns into the curve and pitches up onto the climb, the camera with it. Until then the track
# ahead rises out of the plane of the track under the train; from then on (136 m) it runs on a
# uniform climbing curve, and the people stand on it ahead, 1100-1400 m away at the start as in
# `approach`. The calibration (marks.yaml) is the camera's mounting: the marks it sees over a
# level straight track.
name: approach-hilly
description: moving train at 80 km/h over a gradient change (0 -> +1 % at 120 m) and a left curve (R 12000 m from 90 m), people on and beside the track, vibrating camera
duration_s: 36
seed: 22
camera:
  image_size: [640, 480]
  fx: 4200
  height_m: 2.4
  pitch_deg: 1.5
  fps: 25
  bit_depth: 8
  noise_k: 0.08
  fixed_pattern_k: 0.05
  blur_px: 0.4
  vibration: {random_deg: 0.035, sway_deg: 0.03, sway_hz: 1.0}
train: {speed_kmh: 80, start_m: 70}
track:
  visible_length_m: 1700
  profile:
    - {from_m: 0, grade_pct: 0}
    - {from_m: 120, grade_pct: 1.0}
  curve: {start_m: 90, radius_m: -12000}
scene:
  temperatures_c: {sky_zenith: -24, sky_horizon: -4, ground: 4, ballast: 6.5, sleepers: 5, rails: 0.5, atmosphere: 2}
  ground_texture_k: 1.2
  attenuation_length_m: 6000
  display_range_c: [-15, 35]
# positions along the track (chainage); the camera starts at 70 m and ends at 870 m. The curve
# brings people on either side of the track into one line of sight: those beside it stand 5-14 m
# from it so that no one hides another's feet at 300-1100 m.
people:
  - {id: 1, height_m: 1.75, width_m: 0.5, temperature_c: 28, trajectory: [{t: 0, distance_m: 1170, lateral_m: 0.45}]}
  - {id: 2, height_m: 1.80, width_m: 0.52, temperature_c: 27, trajectory: [{t: 0, distance_m: 1320, lateral_m: -0.45}]}
  - {id: 3, height_m: 1.70, width_m: 0.48, temperature_c: 29, trajectory: [{t: 0, distance_m: 1250, lateral_m: 6.0}]}
  - {id: 4, height_m: 1.75, width_m: 0.5, temperature_c: 28, trajectory: [{t: 0, distance_m: 1470, lateral_m: -5.0}]}
  - id: 5
    height_m: 1.65
    width_m: 0.46
    temperature_c: 29
    trajectory:  # walks towards the track, stopping 10 m from it
      - {t: 0, distance_m: 1350, lateral_m: -14.0}
      - {t: 30, distance_m: 1350, lateral_m: -10.0}
      - {t: 36, distance_m: 1350, lateral_m: -10.0}
