# The paper's test site: a straight, nominally level track of about 1 km, the camera on a stand
# centred between the rails, people standing and walking between 400 and 950 m. "Level" as a
# surveyed site is: a 0.2 % rise from 600 m (1.4 m over the last 700 m), so that the track is not
# quite one plane and a single homography is off by tens of metres far out, as in the paper's
# field test. For an ideal plane, override the profile (see tests/calibration).
name: paper-site
description: straight nominally level track (0.2 % rise from 600 m), centred long-range camera, people static and walking at 400-950 m
duration_s: 10
seed: 1
camera:
  image_size: [640, 480]
  fx: 5000
  height_m: 3.5
  pitch_deg: 2.0
  fps: 60
  bit_depth: 8
  noise_k: 0.08
  fixed_pattern_k: 0.05
  blur_px: 0.4
track:
  gauge_m: 1.435
  visible_length_m: 1100
  profile:
    - {from_m: 0, grade_pct: 0}
    - {from_m: 600, grade_pct: 0.2}
scene:
  temperatures_c: {sky_zenith: -25, sky_horizon: -3, ground: 4, ballast: 6.5, sleepers: 5, rails: 0.5, atmosphere: 2}
  ground_texture_k: 1.2
  attenuation_length_m: 6000
  display_range_c: [-15, 35]
people:
  - {id: 1, height_m: 1.75, width_m: 0.5, temperature_c: 28, trajectory: [{t: 0, distance_m: 400, lateral_m: 0.0}]}
  - {id: 2, height_m: 1.80, width_m: 0.52, temperature_c: 27, trajectory: [{t: 0, distance_m: 600, lateral_m: -1.8}]}
  - {id: 3, height_m: 1.70, width_m: 0.48, temperature_c: 29, trajectory: [{t: 0, distance_m: 950, lateral_m: 0.0}]}
  - id: 4
    height_m: 1.75
    width_m: 0.5
    temperature_c: 28
    trajectory:  # walks towards the camera just beside the right rail (in the image clear of person 3 behind)
      - {t: 0, distance_m: 900, lateral_m: 1.3}
      - {t: 10, distance_m: 885, lateral_m: 1.3}
  - id: 5
    height_m: 1.65
    width_m: 0.46
    temperature_c: 29
    trajectory:  # walks up to the track at the far end and stops beside the left rail
      - {t: 1, distance_m: 940, lateral_m: -5.0}
      - {t: 9, distance_m: 940, lateral_m: -1.4}
  - id: 6
    height_m: 1.85
    width_m: 0.55
    temperature_c: 27
    trajectory:  # walks away beside the track
      - {t: 0, distance_m: 700, lateral_m: 2.6}
      - {t: 10, distance_m: 714, lateral_m: 2.6}
