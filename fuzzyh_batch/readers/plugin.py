"""Built-in readers, registered exactly as a third-party plugin registers its stages."""

from fuzzyh_batch import hookimpl
from fuzzyh_batch.readers.images import ImagesParams, ImagesReader
from fuzzyh_batch.readers.rosbag import RosbagParams, RosbagReader
from fuzzyh_batch.readers.video import VideoParams, VideoReader


@hookimpl
def register_readers(register):
    register("video", VideoReader, description="Video files through OpenCV (mp4, avi, mkv, ...), timestamps from the container", params=VideoParams)
    register("images", ImagesReader, description="A folder or glob of PNG/TIFF/JPEG frames (8/16-bit) as one recording, natural order", params=ImagesParams)
    register("rosbag", RosbagReader, description="An image topic of ROS 1 bags and ROS 2 bags (sqlite3, MCAP); damaged bags read up to the damage", params=RosbagParams)
