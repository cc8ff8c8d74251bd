# A ROS 2 bag folder (metadata.yaml with sqlite3 or MCAP storage). 16-bit thermal frames
# (mono16/16UC1) are normalised to 8 bits for the detector; the raw counts stay on the frame.
name: rosbag2
x-calibration: &calibration ../demo-out/calibration.yaml
inputs: ["../demo-out/scenario/paper-site_ros2"]
reader:
  use: rosbag
  topic: /thermal/image_raw
  # high 99.99, not 99: a person 1 km away is a few pixels, far fewer than 1 % of the frame,
  # and a 99th-percentile ceiling would clip them to the same white as warm ground
  normalize: {agc: percentile, low: 1, high: 99.99, polarity: white-hot}
detector: {use: hotspot, calibration: *calibration}
rails: {use: region-growing, calibration: *calibration}
estimators:
  - {use: homography, name: h400_950, calibration: *calibration}
  - {use: fuzzyh, calibration: *calibration}
writers:
  - {use: csv}
  - {use: mcap}
output: ../demo-out/rosbag2-run
