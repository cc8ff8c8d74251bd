# A camera beside the track, looking along it: the track is off-centre and converges towards
# the image centre. A shorter lens, so near people (50 m) are in view too.
name: angled-camera
description: camera 3 m beside the track looking along it, people at 50, 100, 300 and 500 m
duration_s: 10
seed: 2
camera:
  image_size: [640, 480]
  fx: 2000
  height_m: 2.5
  lateral_m: 3.0
  pitch_deg: 3.0
  yaw_deg: -0.34
  fps: 60
  bit_depth: 8
  noise_k: 0.08
  fixed_pattern_k: 0.05
  blur_px: 0.4
track:
  visible_length_m: 800
scene:
  temperatures_c: {sky_zenith: -22, sky_horizon: -2, ground: 5, ballast: 7.5, sleepers: 6, rails: 1, atmosphere: 3}
  ground_texture_k: 1.2
people:
  - {id: 1, temperature_c: 28, trajectory: [{t: 0, distance_m: 50, lateral_m: 0.0}]}
  - {id: 2, height_m: 1.68, width_m: 0.47, temperature_c: 29, trajectory: [{t: 0, distance_m: 100, lateral_m: -0.5}]}
  - {id: 3, height_m: 1.82, width_m: 0.52, temperature_c: 27, trajectory: [{t: 0, distance_m: 300, lateral_m: 0.4}]}
  - {id: 4, temperature_c: 28, trajectory: [{t: 0, distance_m: 500, lateral_m: 0.0}]}
  - id: 5
    height_m: 1.7
    width_m: 0.48
    temperature_c: 28
    trajectory:  # walks away between the rails
      - {t: 0, distance_m: 150, lateral_m: 0.0}
      - {t: 10, distance_m: 165, lateral_m: 0.0}
