"""Built-in writers, registered exactly as a third-party plugin registers its stages."""

from fuzzyh_batch import hookimpl
from fuzzyh_batch.writers.csv_writer import CsvParams, CsvWriter
from fuzzyh_batch.writers.mcap_writer import McapParams, McapWriter
from fuzzyh_batch.writers.rosbag2_writer import Rosbag2Params, Rosbag2Writer
from fuzzyh_batch.writers.video_writer import VideoParams, VideoWriter


@hookimpl
def register_writers(register):
    register("csv", CsvWriter, description="One CSV per recording: a row per object per frame, a distance column per estimator", params=CsvParams)
    register("mcap", McapWriter, description="One MCAP per recording for Foxglove: frames, box/rail annotations, per-object distances, calibration", params=McapParams)
    register("rosbag2", Rosbag2Writer, description="One ROS 2 bag (MCAP) per recording: sensor_msgs images, foxglove_msgs annotations, per-object distances, calibration", params=Rosbag2Params)
    register("video", VideoWriter, description="One annotated MP4 per recording: boxes, distances, rails, on-track highlight", params=VideoParams)
