# Recorded videos (mp4, avi, mkv, ...) of a calibrated camera. 16-bit radiometric footage comes
# as image folders (reader `images`) or bags (rosbag1.yaml, rosbag2.yaml);
# grey 8-bit video needs no normalisation.
name: video
x-calibration: &calibration ../demo-out/calibration.yaml
inputs: ["../demo-out/scenario/*.mp4"]
reader: {use: video, stride: 1}
detector: {use: hotspot, calibration: *calibration}
rails: {use: region-growing, calibration: *calibration}
estimators:
  - {use: homography, name: h400_950, calibration: *calibration}
  - {use: fuzzyh, calibration: *calibration}
writers:
  - {use: csv}
  - {use: video}
output: ../demo-out/video-run
