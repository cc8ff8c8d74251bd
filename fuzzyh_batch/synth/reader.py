"""The `synthetic` reader: renders a scenario on the fly, so a pipeline runs with no files.

With no ``inputs`` in the pipeline it renders the scenario named by its ``scenario`` parameter;
with inputs, each scenario YAML file given (or found in a given folder) is one recording.
"""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import yaml
from pydantic import Field, ValidationInfo, field_validator

from fuzzyh_batch import yamlfile
from fuzzyh_batch.errors import RecordingError
from fuzzyh_batch.params import BASE_DIR_KEY, StageParams
from fuzzyh_batch.synth.render import Renderer
from fuzzyh_batch.synth.scenario import Scenario, ScenarioError, load_scenario


class SyntheticParams(StageParams):
    scenario: str = Field(
        "paper-site",
        description="shipped scenario name (paper-site, angled-camera, hilly, night-noisy, curved, approach, "
        "approach-hilly) or path to a "
        "scenario YAML file (relative to the pipeline file); used when the pipeline has no inputs",
    )
    duration_s: float | None = Field(None, gt=0, description="replaces the scenario's duration, seconds")
    seed: int | None = Field(None, ge=0, description="replaces the scenario's random seed")

    @field_validator("scenario")
    @classmethod
    def _resolve(cls, value: str, info: ValidationInfo) -> str:
        base = (info.context or {}).get(BASE_DIR_KEY)
        if value.endswith((".yaml", ".yml")) and base is not None and not Path(value).expanduser().is_absolute():
            return str(Path(base) / value)
        return value


class SyntheticSource:
    """One rendered recording: frames are made as iteration asks for them."""

    def __init__(self, renderer: Renderer):
        self.renderer = renderer
        self.skipped: Counter = Counter()
        self.partial: str | None = None

    @property
    def frame_count(self) -> int:
        return self.renderer.frame_count

    def __iter__(self):
        return iter(self.renderer)

    def close(self) -> None:
        pass


class SyntheticReader:
    def __init__(self, params: SyntheticParams):
        self.params = params

    def default_recordings(self) -> list[Path]:
        return [Path(self.params.scenario)]

    def recordings(self, path: Path) -> list[Path]:
        path = Path(path)
        if path.is_dir():
            # only the YAML files that are scenarios (a synth output folder also holds marks.yaml)
            found = sorted(p for p in path.iterdir() if p.suffix in (".yaml", ".yml") and _looks_like_scenario(p))
            if not found:
                raise RecordingError(f"{path}: no scenario files (*.yaml with camera, track, scene or people) in this folder")
            return found
        return [path]

    def scenario(self, path: Path) -> Scenario:
        try:
            scenario = load_scenario(path)
        except ScenarioError as exc:
            raise RecordingError(str(exc)) from None
        changes = {}
        if self.params.duration_s is not None:
            changes["duration_s"] = self.params.duration_s
        if self.params.seed is not None:
            changes["seed"] = self.params.seed
        return scenario.with_overrides(**changes) if changes else scenario

    def open(self, path: Path) -> SyntheticSource:
        return SyntheticSource(Renderer(self.scenario(path)))


def _looks_like_scenario(path: Path) -> bool:
    try:
        data = yamlfile.safe_load(path.read_text())
    except (OSError, yaml.YAMLError):
        return True  # let opening it report the problem
    return isinstance(data, dict) and set(data) <= set(Scenario.model_fields) and bool(set(data) & _SCENARIO_PARTS)


_SCENARIO_PARTS = {"camera", "track", "scene", "people", "duration_s"}
