"""Pipeline files: the declarative description of a batch run."""

from fuzzyh_batch.pipeline.loader import apply_overrides, build_pipeline, load_pipeline, parse_yaml
from fuzzyh_batch.pipeline.model import Pipeline, StageConfig

__all__ = ["Pipeline", "StageConfig", "apply_overrides", "build_pipeline", "load_pipeline", "parse_yaml"]
