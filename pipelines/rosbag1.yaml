# A ROS 1 bag (.bag, any chunk compression) with one image topic (sensor_msgs/Image or
# CompressedImage). Set `topic:` when the bag has several image topics.
name: rosbag1
x-calibration: &calibration ../demo-out/calibration.yaml
inputs: ["../demo-out/scenario/paper-site.bag"]
reader:
  use: rosbag
  time: header                        # the camera's stamps; `log` for the recorder's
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
output: ../demo-out/rosbag1-run
