# The paper site on a wet, foggy night: everything close to the same temperature, strong
# temporal and fixed-pattern noise, a soft lens; 16-bit radiometric counts.
name: night-noisy
description: low contrast, strong noise and fog, 16-bit counts; straight level track
duration_s: 10
seed: 4
camera:
  image_size: [640, 480]
  fx: 5000
  height_m: 3.5
  pitch_deg: 2.0
  fps: 60
  bit_depth: 16
  noise_k: 0.35
  fixed_pattern_k: 0.25
  blur_px: 0.7
track:
  visible_length_m: 1100
scene:
  temperatures_c: {sky_zenith: -8, sky_horizon: -1, ground: 1.0, ballast: 1.6, sleepers: 1.2, rails: 0.2, atmosphere: 0.5}
  ground_texture_k: 0.4
  attenuation_length_m: 2500
  display_range_c: [-6, 12]
people:
  - {id: 1, temperature_c: 9, trajectory: [{t: 0, distance_m: 420, lateral_m: 0.5}]}
  - {id: 2, height_m: 1.8, width_m: 0.52, temperature_c: 8, trajectory: [{t: 0, distance_m: 650, lateral_m: -1.6}]}
  - {id: 3, height_m: 1.7, width_m: 0.48, temperature_c: 10, trajectory: [{t: 0, distance_m: 900, lateral_m: 0.5}]}
  - id: 4
    temperature_c: 9
    trajectory:
      - {t: 0, distance_m: 760, lateral_m: -0.5}
      - {t: 10, distance_m: 745, lateral_m: -0.5}
