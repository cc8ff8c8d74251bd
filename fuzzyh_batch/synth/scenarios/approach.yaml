# A train approaching people on and beside a straight, level track: a long-range thermal camera
# on the cab (640x480, fx 4200 px, 2.4 m above the rails) at 80 km/h, from 1100 m to 300 m of
# the nearest person in 36 s. The camera shakes on its mount: white pitch jitter of 0.04 deg
# (about 3 px, a third of the distance at 900 m) and a low-frequency sway of 0.03 deg. The
# calibration (marks.yaml) is the camera's mounting: the marks it sees over a level straight
# track when it stands still.
name: approach
description: moving train at 80 km/h on a level straight track, people on and beside it from 1100 m to 300 m, vibrating camera
duration_s: 36
seed: 21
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
  vibration: {random_deg: 0.04, sway_deg: 0.03, sway_hz: 1.0}
train: {speed_kmh: 80, start_m: 0}
track:
  # to 1200 m ahead at the end of the run: the finder's reach is the rails', not the track's end
  visible_length_m: 2000
scene:
  temperatures_c: {sky_zenith: -25, sky_horizon: -3, ground: 4, ballast: 6.5, sleepers: 5, rails: 0.5, atmosphere: 2}
  ground_texture_k: 1.2
  attenuation_length_m: 6000
  display_range_c: [-15, 35]
# positions along the track (chainage); the camera starts at 0 and ends at 800 m
people:
  # between the rails, one beside each rail so that the nearer never hides the farther one's
  # feet. Each hides the rail beside it from its feet on (up to ~3.7x its distance); the
  # farther one steps off the track at 15-19 s (a track worker clearing it for the train), so
  # that the left rail is in view to 800 m again (with both on the track within 800 m, no
  # camera would see either rail that far: benchmarks/eval_rails.py keeps that case as
  # `approach-both-hidden`)
  - {id: 1, height_m: 1.75, width_m: 0.5, temperature_c: 28, trajectory: [{t: 0, distance_m: 1100, lateral_m: 0.45}]}
  - id: 2
    height_m: 1.80
    width_m: 0.52
    temperature_c: 27
    trajectory:
      - {t: 0, distance_m: 1250, lateral_m: -0.45}
      - {t: 15, distance_m: 1250, lateral_m: -0.45}
      - {t: 19, distance_m: 1250, lateral_m: -3.0}
      - {t: 36, distance_m: 1250, lateral_m: -3.0}
  # beside the track, 4.5 to 10 m from its centre line
  - {id: 3, height_m: 1.70, width_m: 0.48, temperature_c: 29, trajectory: [{t: 0, distance_m: 1180, lateral_m: 4.5}]}
  - {id: 4, height_m: 1.75, width_m: 0.5, temperature_c: 28, trajectory: [{t: 0, distance_m: 1400, lateral_m: -5.0}]}
  - id: 5
    height_m: 1.65
    width_m: 0.46
    temperature_c: 29
    trajectory:  # walks towards the track, stopping 6 m from it
      - {t: 0, distance_m: 1280, lateral_m: -10.0}
      - {t: 30, distance_m: 1280, lateral_m: -6.0}
      - {t: 36, distance_m: 1280, lateral_m: -6.0}
