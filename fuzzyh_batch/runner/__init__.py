"""The batch runner: recordings through the stages, results and a manifest out."""

from fuzzyh_batch.runner.batch import BatchResult, discover_recordings, run_batch
from fuzzyh_batch.runner.executors import make_executor
from fuzzyh_batch.runner.recording import RecordingRef, process_recording

__all__ = ["BatchResult", "RecordingRef", "discover_recordings", "make_executor", "process_recording", "run_batch"]
