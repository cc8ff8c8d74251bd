# Every distance estimator over a folder of recordings, side by side: the CSVs get one
# distance column per estimator and `fuzzyh-batch report OUT` compares them (with --truth,
# against ground truth). Point `inputs` at your recordings and `calibration` at your camera's
# calibration file (fuzzyh-batch calibrate, docs/calibration.md).
name: compare-estimators
x-calibration: &calibration ../demo-out/calibration.yaml
inputs: ["../demo-out/scenario"]
reader: {use: video}
detector: {use: hotspot, calibration: *calibration}
rails: {use: region-growing, calibration: *calibration}
estimators:
  - {use: homography, name: h400_950, calibration: *calibration}
  - {use: homography, name: h400_600, calibration: *calibration, matrix: H400-600}
  - {use: homography, name: h800_950, calibration: *calibration, matrix: H800-950}
  - {use: multi-homography, name: multi_h, calibration: *calibration}
  - {use: multi-homography, name: multi_h50, calibration: *calibration, ranges: consecutive}
  - {use: fuzzyh, calibration: *calibration}
  - {use: pinhole-height, name: pinhole, calibration: *calibration}
  - {use: rail-gauge, name: gauge, calibration: *calibration}
writers:
  - {use: csv}
output: ../demo-out/compare
