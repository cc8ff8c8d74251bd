"""The batch runner: recordings through the stages, results and a manifest out."""

from fuzzyh_batch.runner.batch import BatchResult, RecordingRef, discover_recordings, process_recording, run_batch

__all__ = ["BatchResult", "RecordingRef", "discover_recordings", "process_recording", "run_batch"]
