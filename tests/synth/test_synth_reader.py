"""The `synthetic` reader stage, built through the plugin registry as the runner builds it."""

from pathlib import Path

import numpy as np
import pytest

from fuzzyh_batch.errors import RecordingError
from fuzzyh_batch.params import BASE_DIR_KEY
from fuzzyh_batch.plugins import get_registry
from fuzzyh_batch.stages import Reader
from fuzzyh_batch.synth import Renderer, load_scenario


def build(**params):
    spec = get_registry().get("reader", "synthetic")
    return spec.build(spec.params.model_validate(params))


def test_renders_the_named_scenario_when_the_pipeline_has_no_inputs():
    reader = build(scenario="angled-camera", duration_s=0.1, seed=7)
    assert isinstance(reader, Reader)
    (rec,) = reader.default_recordings()
    source = reader.open(rec)
    assert source.frame_count == 6 and source.partial is None and not source.skipped
    frames = list(source)
    source.close()
    assert [f.index for f in frames] == list(range(6))
    expected = Renderer(load_scenario("angled-camera").with_overrides(duration_s=0.1, seed=7)).frame(4)
    assert np.array_equal(frames[4].image, expected.image)
    assert frames[4].recording == "angled-camera"


def test_scenario_files_given_as_inputs_are_recordings(tmp_path):
    for name in ("a", "b"):
        (tmp_path / f"{name}.yaml").write_text(f"name: {name}\nduration_s: 0.05\ncamera: {{fx: 3000}}\n")
    (tmp_path / "notes.txt").write_text("not a scenario")
    (tmp_path / "marks.yaml").write_text("image_size: [640, 480]\ngauge_m: 1.435\nmarks: []\n")  # as synth writes beside
    reader = build()
    found = reader.recordings(tmp_path)
    assert [p.name for p in found] == ["a.yaml", "b.yaml"]
    assert reader.recordings(found[0]) == [found[0]]
    frames = list(reader.open(found[1]))
    assert len(frames) == 3 and frames[0].recording == "b"


def test_relative_scenario_paths_are_taken_from_the_pipeline_folder(tmp_path):
    (tmp_path / "mine.yaml").write_text("name: mine\nduration_s: 0.05\n")
    spec = get_registry().get("reader", "synthetic")
    params = spec.params.model_validate({"scenario": "mine.yaml"}, context={BASE_DIR_KEY: tmp_path})
    reader = spec.build(params)
    assert len(list(reader.open(reader.default_recordings()[0]))) == 3


def test_unknown_or_broken_scenarios_are_one_line_recording_errors(tmp_path):
    reader = build()
    with pytest.raises(RecordingError, match="unknown scenario 'nowhere'.*paper-site"):
        reader.open(Path("nowhere"))
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: bad\ncamera: {fx: -5}\n")
    with pytest.raises(RecordingError, match=r"bad.yaml: camera.fx: Input should be greater than 0"):
        reader.open(bad)
    (tmp_path / "empty").mkdir()
    with pytest.raises(RecordingError, match="no scenario files"):
        reader.recordings(tmp_path / "empty")


def test_parameters_are_validated():
    spec = get_registry().get("reader", "synthetic")
    with pytest.raises(Exception, match="greater than 0"):
        spec.params.model_validate({"duration_s": 0})
    with pytest.raises(Exception, match="Extra inputs"):
        spec.params.model_validate({"scenery": "x"})


def test_the_minimal_scenario_of_the_docs_renders(tmp_path):
    text = (Path(__file__).resolve().parents[2] / "docs" / "scenarios.md").read_text()
    block = text.split("A minimal file:", 1)[1].split("```yaml", 1)[1].split("```", 1)[0]
    (tmp_path / "my-site.yaml").write_text(block)
    r = Renderer(load_scenario(tmp_path / "my-site.yaml").with_overrides(duration_s=0.05))
    assert r.scenario.name == "my-site" and len(r.truth(0)) == 2
    assert r.frame(0).image.shape == (480, 640)
