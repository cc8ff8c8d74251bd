"""Built-in writers, registered exactly as a third-party plugin registers its stages."""

from fuzzyh_batch import hookimpl
from fuzzyh_batch.writers.csv_writer import CsvParams, CsvWriter


@hookimpl
def register_writers(register):
    register("csv", CsvWriter, description="One CSV per recording: a row per object per frame, a distance column per estimator", params=CsvParams)
