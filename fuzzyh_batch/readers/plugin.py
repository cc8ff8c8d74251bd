"""Built-in readers, registered exactly as a third-party plugin registers its stages."""

from fuzzyh_batch import hookimpl
from fuzzyh_batch.readers.video import VideoParams, VideoReader


@hookimpl
def register_readers(register):
    register("video", VideoReader, description="Video files through OpenCV (mp4, avi, mkv, ...), timestamps from the container", params=VideoParams)
