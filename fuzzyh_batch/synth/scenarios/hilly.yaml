# Level track to 600 m, then a 1.8 % climb: the far track leaves the plane of the near track,
# so one homography through marks at 400 and 950 m cannot fit it. Lens distortion and a
# vibrating mount on top.
name: hilly
description: gradient change (0 % -> +1.8 % at 600 m), lens distortion, pitch vibration
duration_s: 10
seed: 3
camera:
  image_size: [640, 480]
  fx: 4500
  height_m: 3.5
  pitch_deg: 1.6
  k1: -2.5
  k2: 8.0
  fps: 60
  bit_depth: 16
  noise_k: 0.06
  fixed_pattern_k: 0.05
  blur_px: 0.4
  vibration: {amplitude_deg: 0.005, frequency_hz: 1.7, random_deg: 0.001}
track:
  visible_length_m: 1100
  profile:
    - {from_m: 0, grade_pct: 0}
    - {from_m: 600, grade_pct: 1.8}
scene:
  temperatures_c: {sky_zenith: -24, sky_horizon: -4, ground: 4, ballast: 6.5, sleepers: 5, rails: 0.5, atmosphere: 2}
  ground_texture_k: 1.2
people:
  - {id: 1, temperature_c: 28, trajectory: [{t: 0, distance_m: 420, lateral_m: -0.5}]}
  - {id: 2, height_m: 1.8, width_m: 0.52, temperature_c: 27, trajectory: [{t: 0, distance_m: 550, lateral_m: 0.5}]}
  - {id: 3, height_m: 1.7, width_m: 0.48, temperature_c: 29, trajectory: [{t: 0, distance_m: 680, lateral_m: -0.3}]}
  - {id: 4, temperature_c: 28, trajectory: [{t: 0, distance_m: 800, lateral_m: -0.5}]}
  - id: 5
    height_m: 1.75
    width_m: 0.5
    temperature_c: 28
    trajectory:  # walks towards the camera down the slope
      - {t: 0, distance_m: 930, lateral_m: 0.2}
      - {t: 10, distance_m: 915, lateral_m: 0.2}
