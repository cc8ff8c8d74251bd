# An OpenLABEL sequence (OSDaR23 from Deutsche Bahn, or any OpenLABEL file with a camera stream):
# the labelled 2D boxes of one camera stream stand in for the detector, the calibration comes
# from the same file's camera (intrinsics and extrinsics), and every estimator is scored
# against the distances of the objects' 3D cuboids. OSDaR23's layout:
#
#   osdar23/1_calibration_1.1/1_calibration_1.1_labels.json
#   osdar23/1_calibration_1.1/ir_center/012_1631441453.300465560.png   (frame id _ Unix time)
#
#   fuzzyh-batch calibrate-camera --openlabel osdar23/1_calibration_1.1/1_calibration_1.1_labels.json \
#       --stream ir_center -o osdar23/ir_center.calibration.yaml
#   fuzzyh-batch run pipelines/openlabel.yaml
#   fuzzyh-batch report osdar23-run --truth osdar23/1_calibration_1.1/1_calibration_1.1_labels.json \
#       --stream ir_center -o osdar23-report
#
# OSDaR23's people are 20-150 m away, nearer than the paper's 400-950 m matrices: calibrate with
# e.g. --full-range 50 400 --range 50 150 --range 100 250 --range 200 400 for that range.
name: openlabel
x-labels: &labels ../osdar23/1_calibration_1.1/1_calibration_1.1_labels.json
x-calibration: &calibration ../osdar23/ir_center.calibration.yaml
inputs: ["../osdar23/1_calibration_1.1/ir_center"]
reader:
  use: images
  name_unit: s                       # frame times from the file names: the last number, Unix seconds
detector:
  use: boxes
  path: *labels
  stream: ir_center                  # the camera whose boxes, matched to frames by image file name
  labels: [person]
rails: {use: static, calibration: *calibration}   # the straight level track of the camera model
estimators:
  - {use: homography, name: homography, calibration: *calibration}
  - {use: multi-homography, name: multi_h, calibration: *calibration}
  - {use: fuzzyh, calibration: *calibration}
  - {use: pinhole-height, name: pinhole, calibration: *calibration}
  - {use: rail-gauge, name: gauge, calibration: *calibration}
writers:
  - {use: csv}
output: ../osdar23-run
