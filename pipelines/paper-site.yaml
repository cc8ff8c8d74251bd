# The paper's field test on the synthetic `paper-site` scenario: a static long-range thermal
# camera over a straight, level track, people standing and walking between 400 and 950 m, every
# distance estimator side by side. `fuzzyh-batch demo` runs it end to end; by hand:
#
#   fuzzyh-batch synth paper-site -o demo-out/scenario
#   fuzzyh-batch calibrate demo-out/scenario/marks.yaml -o demo-out/calibration.yaml
#   fuzzyh-batch run pipelines/paper-site.yaml
#   fuzzyh-batch report demo-out/run --truth demo-out/scenario/truth.csv -o demo-out/report
name: paper-site
x-calibration: &calibration ../demo-out/calibration.yaml
inputs: ["../demo-out/scenario/paper-site.mp4"]
reader: {use: video}
detector:
  use: hotspot
  calibration: *calibration          # bounds box heights by a person's height at that row
rails:
  use: region-growing
  calibration: *calibration          # where to look for the rails first
tracker:                             # tracks in metres on the track plane, distances smoothed
  use: ground
  calibration: *calibration
  closing_speed_from: fuzzyh
estimators:
  - {use: homography, name: h400_950, calibration: *calibration, matrix: H400-950}
  - {use: multi-homography, name: multi_h, calibration: *calibration}
  - {use: fuzzyh, calibration: *calibration}
  - {use: pinhole-height, name: pinhole, calibration: *calibration}
  - {use: rail-gauge, name: gauge, calibration: *calibration}
writers:
  - {use: csv}
  - {use: mcap}
output: ../demo-out/run
