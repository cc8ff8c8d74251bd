# As reach-graded, on a gentle left-hand curve (R 8000 m from 500 m) and a level track,
# rails warmer than the ballast (day-lit), so the finders are tuned on both polarities.
name: reach-curved
description: left-hand curve (R 8000 m from 500 m), warm rails, f 4200 px, 2.4 m, vibration 0.04 deg, people and posts closing at 22 m/s
duration_s: 10
seed: 12
camera:
  image_size: [640, 480]
  fx: 4200
  height_m: 2.4
  pitch_deg: 1.2
  yaw_deg: -0.6
  fps: 60
  bit_depth: 8
  noise_k: 0.08
  fixed_pattern_k: 0.05
  blur_px: 0.4
  vibration: {amplitude_deg: 0.02, frequency_hz: 0.8, random_deg: 0.04}
track:
  visible_length_m: 1400
  curve: {start_m: 500, radius_m: -8000}
scene:
  temperatures_c: {sky_zenith: -10, sky_horizon: 5, ground: 12, ballast: 14, sleepers: 13, rails: 19, atmosphere: 10}
  ground_texture_k: 1.2
people:
  # on the track: never more than two at a time and on opposite sides, so that the detector
  # sees each (at this height, people on the track 500-1100 m away stand within a few pixels
  # of each other); each one beside a rail hides that rail beyond it to the end of the view
  - {id: 1, height_m: 1.8, width_m: 0.52, temperature_c: 30, trajectory: [{t: 0, distance_m: 900, lateral_m: -0.55}, {t: 6, distance_m: 767, lateral_m: -0.55}]}
  - {id: 2, height_m: 1.7, width_m: 0.48, temperature_c: 32, trajectory: [{t: 0, distance_m: 1150, lateral_m: 0.6}, {t: 6, distance_m: 1017, lateral_m: 0.6}]}
  - {id: 3, temperature_c: 31, trajectory: [{t: 6, distance_m: 800, lateral_m: 0.0}, {t: 10, distance_m: 711, lateral_m: 0.0}]}
  - {id: 4, height_m: 1.65, width_m: 0.46, temperature_c: 31, trajectory: [{t: 5, distance_m: 700, lateral_m: 0.65}, {t: 10, distance_m: 589, lateral_m: 0.65}]}
  # beside the track, 4 to 6 m off its centre line
  - {id: 6, temperature_c: 31, trajectory: [{t: 0, distance_m: 1040, lateral_m: -4.0}, {t: 10, distance_m: 818, lateral_m: -4.0}]}
  - {id: 7, height_m: 1.8, width_m: 0.5, temperature_c: 30, trajectory: [{t: 0, distance_m: 880, lateral_m: 4.5}, {t: 10, distance_m: 658, lateral_m: 4.5}]}
  - {id: 8, temperature_c: 32, trajectory: [{t: 0, distance_m: 740, lateral_m: -6.0}, {t: 10, distance_m: 518, lateral_m: -6.0}]}
  - {id: 9, height_m: 1.7, width_m: 0.48, temperature_c: 31, trajectory: [{t: 0, distance_m: 980, lateral_m: 5.0}, {t: 10, distance_m: 758, lateral_m: 5.0}]}
  # posts 2.8 m beside the track (tall, thin, a little warmer than the ballast)
  - {id: 20, label: post, height_m: 5.5, width_m: 0.25, temperature_c: 17, trajectory: [{t: 0, distance_m: 900, lateral_m: -2.8}, {t: 10, distance_m: 678, lateral_m: -2.8}]}
  - {id: 21, label: post, height_m: 5.5, width_m: 0.25, temperature_c: 17, trajectory: [{t: 0, distance_m: 780, lateral_m: -2.8}, {t: 10, distance_m: 558, lateral_m: -2.8}]}
  - {id: 22, label: post, height_m: 5.5, width_m: 0.25, temperature_c: 17, trajectory: [{t: 0, distance_m: 660, lateral_m: 2.8}, {t: 10, distance_m: 438, lateral_m: 2.8}]}
