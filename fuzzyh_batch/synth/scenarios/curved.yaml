# A right-hand curve of 2000 m radius from 100 m on, seen through a lens like OSDaR23's
# infrared cameras (fx 3535 px, 3.5 m above the rails): for rail finders.
name: curved
description: right-hand curve (R 2000 m from 100 m), OSDaR23-like optics, people on the curve
duration_s: 10
seed: 5
camera:
  image_size: [640, 480]
  fx: 3535
  height_m: 3.5
  pitch_deg: 2.2
  yaw_deg: 1.5
  fps: 60
  bit_depth: 8
  noise_k: 0.08
  fixed_pattern_k: 0.05
  blur_px: 0.4
track:
  visible_length_m: 750
  curve: {start_m: 100, radius_m: 2000}
scene:
  temperatures_c: {sky_zenith: -22, sky_horizon: -2, ground: 4, ballast: 6.5, sleepers: 5, rails: 0.5, atmosphere: 2}
  ground_texture_k: 1.2
people:
  - {id: 1, temperature_c: 28, trajectory: [{t: 0, distance_m: 200, lateral_m: 0.0}]}
  - {id: 2, height_m: 1.8, width_m: 0.52, temperature_c: 27, trajectory: [{t: 0, distance_m: 350, lateral_m: -0.5}]}
  - {id: 3, temperature_c: 28, trajectory: [{t: 0, distance_m: 500, lateral_m: 0.3}]}
  - id: 4
    height_m: 1.7
    width_m: 0.48
    temperature_c: 29
    trajectory:
      - {t: 0, distance_m: 620, lateral_m: 0.0}
      - {t: 10, distance_m: 605, lateral_m: 0.0}
