"""Pipeline files: valid ones load; each malformed one gives exit 2 and one line naming the key."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml
from click.testing import CliRunner
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from fuzzyh_batch.cli.main import cli
from fuzzyh_batch.errors import PipelineError
from fuzzyh_batch.pipeline import build_pipeline, load_pipeline, parse_yaml

GOOD = """
name: night-run-compare
inputs: ["videos/*.mkv"]
reader: {use: video, stride: 2}
detector: {use: threshold, level: 100}
estimators:
  - {use: focal, name: near, focal_px: 1000}
  - {use: focal, name: far, focal_px: 4000}
writers:
  - {use: csv}
output: out/
"""


@pytest.fixture
def site(tmp_path, video_factory):
    (tmp_path / "videos").mkdir()
    video_factory("videos/a.mkv", frames=2)
    return tmp_path


def write(site: Path, text: str, name="p.yaml") -> Path:
    path = site / name
    path.write_text(text)
    return path


def test_a_good_pipeline_loads_with_paths_relative_to_the_file(site, test_plugins, monkeypatch):
    monkeypatch.chdir("/")
    p = load_pipeline(write(site, GOOD))
    assert p.name == "night-run-compare"
    assert p.inputs == (str(site / "videos/*.mkv"),)
    assert p.output == site / "out"
    assert p.reader.params.stride == 2 and p.detector.params.level == 100
    assert p.estimator_names == ["near", "far"]
    assert [w.use for w in p.writers] == ["csv"]


def test_hash_depends_on_parameters_not_on_inputs(site, test_plugins):
    path = write(site, GOOD)
    base = load_pipeline(path)
    assert load_pipeline(path, inputs=[str(site / "videos")]).hash() == base.hash()
    assert load_pipeline(path, overrides=["near.focal_px=1001"]).hash() != base.hash()


def test_set_overrides_reach_every_kind_of_stage(site, test_plugins):
    p = load_pipeline(
        write(site, GOOD),
        overrides=["reader.start=1", "detector.level=7", "estimators.far.height_m=1.8", "near.focal_px=10", "writers.csv.decimals=1", "output=o2"],
    )
    assert p.reader.params.start == 1 and p.detector.params.level == 7
    assert p.estimators[1].params.height_m == 1.8 and p.estimators[0].params.focal_px == 10
    assert p.writers[0].params.decimals == 1 and p.output == site / "o2"


# (pipeline text, words the one-line message must contain)
MALFORMED = {
    "yaml syntax error": ("reader: {use: video\ndetector: x", ["not valid YAML", "line"]),
    "not a mapping": ("- just\n- a list\n", ["mapping"]),
    "empty file": ("", ["empty"]),
    "unknown top-level key": (GOOD + "speed: fast\n", ["'speed'", "valid keys", "inputs"]),
    "unknown stage": (GOOD.replace("use: threshold", "use: yolov99"), ["detector", "'yolov99'", "threshold"]),
    "unknown key in a stage": (GOOD.replace("level: 100", "levle: 100"), ["detector (threshold)", "'levle'", "valid keys", "level"]),
    "wrong type": (GOOD.replace("stride: 2", "stride: two"), ["reader (video)", "'stride'", "'two'"]),
    "value out of range": (GOOD.replace("stride: 2", "stride: 0"), ["reader (video)", "'stride'", "0"]),
    "bad literal": (GOOD.replace("stride: 2", "colour: purple"), ["'colour'", "'purple'"]),
    "missing input": (GOOD.replace("videos/*.mkv", "nowhere/run.mp4"), ["'inputs'", "nowhere/run.mp4"]),
    "glob matching nothing": (GOOD.replace("videos/*.mkv", "videos/*.avi"), ["'inputs'", "videos/*.avi"]),
    "duplicate estimator name": (GOOD.replace("name: far", "name: near"), ["estimators[1]", "'name'", "'near'"]),
    "missing detector": ("\n".join(l for l in GOOD.splitlines() if not l.startswith("detector")), ["'detector'"]),
    "stage not a mapping": (GOOD.replace("reader: {use: video, stride: 2}", "reader: [video]"), ["reader", "mapping"]),
    "estimators not a list": (GOOD.replace("estimators:\n  - {use: focal, name: near, focal_px: 1000}\n  - {use: focal, name: far, focal_px: 4000}", "estimators: {use: focal}"), ["'estimators'", "list"]),
    "inputs not a list of paths": (GOOD.replace('inputs: ["videos/*.mkv"]', "inputs: [1, 2]"), ["'inputs'"]),
    "missing use": (GOOD.replace("{use: csv}", "{decimals: 2}"), ["writers[0]", "'use'"]),
    "stop before start": (GOOD.replace("stride: 2", "start: 5, stop: 2"), ["reader (video)", "stop"]),
    "unknown writer": (GOOD.replace("use: csv", "use: parquet"), ["writers[0]", "'parquet'", "csv"]),
}


@pytest.mark.parametrize("case", sorted(MALFORMED))
def test_malformed_pipeline_exits_2_with_one_line_naming_the_key(site, test_plugins, case):
    text, words = MALFORMED[case]
    path = write(site, text)
    result = CliRunner().invoke(cli, ["validate", str(path)])
    assert result.exit_code == 2, result.output
    message = result.output.strip()
    assert len(message.splitlines()) == 1, message
    assert message.startswith(f"error: {path}"), message
    for word in words:
        assert word in message, (word, message)
    assert "Traceback" not in message


def test_validate_and_run_on_a_missing_pipeline_file(tmp_path):
    result = CliRunner().invoke(cli, ["validate", str(tmp_path / "none.yaml")])
    assert result.exit_code == 2 and "cannot read pipeline file" in result.output


def test_bad_set_override_is_a_usage_error(site, test_plugins):
    path = write(site, GOOD)
    result = CliRunner().invoke(cli, ["validate", str(path), "--set", "nosuchstage.x=1"])
    assert result.exit_code == 2 and "no stage 'nosuchstage'" in result.output
    result = CliRunner().invoke(cli, ["validate", str(path), "--set", "detector.level"])
    assert result.exit_code == 2 and "KEY=VALUE" in result.output


yaml_scalars = st.one_of(st.none(), st.booleans(), st.integers(), st.floats(allow_nan=True), st.text(max_size=12))
yaml_docs = st.recursive(
    yaml_scalars,
    lambda children: st.one_of(
        st.lists(children, max_size=4),
        st.dictionaries(
            st.one_of(st.sampled_from(["name", "inputs", "reader", "detector", "rails", "estimators", "writers", "output", "use", "level", "stride"]), st.text(max_size=6)),
            children,
            max_size=5,
        ),
    ),
    max_leaves=20,
)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(doc=yaml_docs)
def test_arbitrary_yaml_documents_never_raise_anything_but_pipeline_error(tmp_path, test_plugins, doc):
    text = yaml.safe_dump(doc)
    try:
        build_pipeline(parse_yaml(text, "fuzz.yaml"), source="fuzz.yaml", base_dir=tmp_path)
    except PipelineError as exc:
        assert "\n" not in str(exc)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(text=st.text(max_size=200))
def test_arbitrary_text_never_raises_anything_but_pipeline_error(tmp_path, test_plugins, text):
    try:
        build_pipeline(parse_yaml(text, "fuzz.yaml"), source="fuzz.yaml", base_dir=tmp_path)
    except PipelineError as exc:
        assert "\n" not in str(exc)


def test_the_tracker_is_optional_and_leaves_the_hash_of_a_pipeline_without_one(tmp_path):
    base = "reader: {use: video}\ndetector: {use: hotspot}\ninputs: []\n"
    (tmp_path / "a.yaml").write_text(base)
    (tmp_path / "b.yaml").write_text(base + "tracker: {use: ground, gate: 9}\n")
    plain, tracked = load_pipeline(tmp_path / "a.yaml"), load_pipeline(tmp_path / "b.yaml")
    assert plain.tracker is None and "tracker" not in plain.to_dict()
    assert tracked.tracker.name == "ground" and tracked.tracker.params.gate == 9
    assert tracked.tracker in tracked.stages() and plain.hash() != tracked.hash()
    assert load_pipeline(tmp_path / "b.yaml", overrides=["tracker.gate=12"]).tracker.params.gate == 12


def test_a_bad_tracker_is_a_one_line_error(tmp_path):
    (tmp_path / "p.yaml").write_text("reader: {use: video}\ndetector: {use: hotspot}\ntracker: {use: ground, gaet: 3}\n")
    with pytest.raises(PipelineError, match=r"p.yaml: tracker \(ground\): unknown key 'gaet'; valid keys: calibration"):
        load_pipeline(tmp_path / "p.yaml")
    (tmp_path / "q.yaml").write_text("reader: {use: video}\ndetector: {use: hotspot}\ntracker: {use: sort}\n")
    with pytest.raises(PipelineError, match=r"q.yaml: tracker: key 'use': unknown tracker stage 'sort'; registered trackers: ground"):
        load_pipeline(tmp_path / "q.yaml")
