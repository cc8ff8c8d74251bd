"""The threaded and rails-process frame loops against the plain one: the same results byte for
byte, stateful stages see frames in order, failures leave the same partial outputs, memory
stays bounded."""

from __future__ import annotations

import csv
import gc
import hashlib
import os
import signal
import threading
import time
import weakref
from pathlib import Path

import numpy as np
import pytest
import yaml

from support_video import write_video
from fuzzyh_batch.calibration import calibrate
from fuzzyh_batch.pipeline import build_pipeline, load_pipeline
from fuzzyh_batch.runner import make_executor, run_batch
from fuzzyh_batch.runner.frame_loop import FrameCounter, RecordingStages, StageFailure, run_frames
from fuzzyh_batch.synth import Renderer, load_scenario
from fuzzyh_batch.types import Detections, DistanceEstimates, Frame

ORDER_PIPELINE = """
inputs: ["videos"]
reader: {use: video}
rails: {use: frame-order}
detector: {use: hint-echo}
estimators:
  - {use: focal, name: f1000, focal_px: 1000}
writers:
  - {use: csv}
output: out
"""


def run_with(loop: str, path: Path, output: Path, **kwargs):
    return run_batch(load_pipeline(path, output=output, **kwargs), executor=make_executor("local", loop=loop))


PARALLEL_LOOPS = ["threaded", "rails-process"]


@pytest.mark.parametrize("loop", PARALLEL_LOOPS)
def test_parallel_loops_give_the_plain_loops_csv_and_stages_see_frames_in_order(loop, tmp_path, test_plugins):
    (tmp_path / "videos").mkdir()
    write_video(tmp_path / "videos" / "a.mkv", frames=20)
    (tmp_path / "p.yaml").write_text(ORDER_PIPELINE)
    plain = run_with("plain", tmp_path / "p.yaml", tmp_path / "plain")
    parallel = run_with(loop, tmp_path / "p.yaml", tmp_path / loop)
    assert plain.exit_code == parallel.exit_code == 0  # the stages raise on a frame out of order
    assert parallel.entries[0]["frame_loop"] == loop
    assert (tmp_path / "plain" / "a.csv").read_bytes() == (tmp_path / loop / "a.csv").read_bytes()
    rows = list(csv.DictReader((tmp_path / loop / "a.csv").open()))
    assert [int(r["frame"]) for r in rows] == list(range(20))
    for row in rows:
        i = int(row["frame"])
        # the hint is the frame's own rails, else the last found (frames 2, 5, 8, ... have none)
        hint = max(j for j in range(i + 1) if j % 3 != 2)
        assert float(row["score"]) == round(1.0 / (3.0 + hint), 4)
        assert row["on_track"] == ("" if i % 3 == 2 else "1")


@pytest.mark.parametrize(
    "detector, rails, error",
    [
        ("{use: failing, fail_at: 7}", "{use: frame-order}", "detector (failing): RuntimeError: detector broke on frame 7"),
        ("{use: hint-echo}", "{use: frame-order, fail_at: 7}", "rails (frame-order): RuntimeError: rails broke on frame 7"),
    ],
)
def test_a_stage_failing_mid_recording_leaves_the_same_partial_output_in_both_loops(tmp_path, test_plugins, detector, rails, error):
    (tmp_path / "videos").mkdir()
    write_video(tmp_path / "videos" / "a.mkv", frames=12)
    text = ORDER_PIPELINE.replace("{use: hint-echo}", detector).replace("{use: frame-order}", rails)
    (tmp_path / "p.yaml").write_text(text)
    loops = ["plain", *PARALLEL_LOOPS]
    entries = [run_with(loop, tmp_path / "p.yaml", tmp_path / loop).entries[0] for loop in loops]
    for entry in entries:
        assert entry["status"] == "failed" and entry["error"] == error and entry["frames_read"] == 7
        assert not (tmp_path / "out" / "a.csv").exists()
    plain, *parallel = (Path(e["incomplete_outputs"][0]).read_bytes() for e in entries)
    assert parallel == [plain] * len(PARALLEL_LOOPS) and plain.count(b"\n") == 1 + 7


def test_the_rail_finders_counts_come_back_from_its_process(tmp_path, test_plugins):
    (tmp_path / "videos").mkdir()
    write_video(tmp_path / "videos" / "a.mkv", frames=10)
    (tmp_path / "p.yaml").write_text(ORDER_PIPELINE)
    entries = [run_with(loop, tmp_path / "p.yaml", tmp_path / loop).entries[0] for loop in ("plain", "rails-process")]
    assert entries[0]["counts"]["rails"] == entries[1]["counts"]["rails"] == {"frame-order": {"frames": 10, "without_rails": 3}}


def test_a_rail_finder_killed_in_its_process_fails_that_recording_only_after_the_frames_before(tmp_path, test_plugins):
    (tmp_path / "videos").mkdir()
    write_video(tmp_path / "videos" / "a.mkv", frames=12)
    write_video(tmp_path / "videos" / "b.mkv", frames=6)
    text = ORDER_PIPELINE.replace("{use: frame-order}", "{use: frame-order, crash_at: 8}")
    (tmp_path / "p.yaml").write_text(text)
    result = run_with("rails-process", tmp_path / "p.yaml", tmp_path / "out")
    a, b = sorted(result.entries, key=lambda e: e["recording"])
    assert a["status"] == "failed" and a["frames_read"] == 8
    assert a["error"] == "rails (frame-order): RuntimeError: the rail finder's process ended without a result (killed by signal 9)"
    assert Path(a["incomplete_outputs"][0]).read_bytes().count(b"\n") == 1 + 8
    assert b["status"] == "ok" and b["frames_read"] == 6 and result.exit_code == 1


class _DiesAfterFrame:
    """Rails that kill their own process a moment after returning those of frame ``at``: it
    dies waiting for the next frame, not while finding rails. Its process id goes to
    ``pid_file``."""

    def __init__(self, at: int, pid_file: Path):
        self.at = at
        self.pid_file = pid_file

    def find(self, frame):
        if frame.index == self.at:
            self.pid_file.write_text(str(os.getpid()))
            threading.Timer(0.05, os.kill, (os.getpid(), signal.SIGKILL)).start()
        return None


def _wait_until_dead(pid_file: Path, timeout_s: float = 30.0) -> None:
    """Until the process named in ``pid_file`` has ended (gone, or a zombie not yet reaped)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if pid_file.exists() and pid_file.read_text():
            try:
                state = Path(f"/proc/{pid_file.read_text()}/stat").read_text().rsplit(")", 1)[1].split()[0]
            except FileNotFoundError:
                return
            if state in ("Z", "X"):
                return
        time.sleep(0.01)
    raise AssertionError("the finder's process did not end")


def test_a_finder_process_dying_between_frames_fails_the_recording_rather_than_hanging(test_plugins, tmp_path):
    from dataclasses import replace

    pid_file = tmp_path / "finder.pid"

    def after_the_finder_died():
        for i in range(5):
            if i == 3:
                _wait_until_dead(pid_file)  # the finder's process is gone before frame 3 is sent
            yield Frame("r", i, i, np.zeros((8, 8), np.uint8))

    writer = _Count()
    stages = replace(_stages(writer), rails=(_rails_config(), _DiesAfterFrame(2, pid_file)))
    with pytest.raises(StageFailure) as info:
        run_frames(stages, after_the_finder_died(), FrameCounter(), "rails-process")
    assert info.value.stage.kind == "rails" and "killed by signal 9" in str(info.value.error)
    assert writer.frames == [0, 1, 2]


def test_auto_puts_the_rail_finder_in_a_process_when_each_recording_has_two_cores(monkeypatch):
    from fuzzyh_batch.runner.frame_loop import choose_loop

    monkeypatch.setattr("os.sched_getaffinity", lambda pid: {0, 1}, raising=False)
    assert choose_loop("auto", 1, has_rails=True, threads=1) == "rails-process"
    assert choose_loop("auto", 1, has_rails=False, threads=1) == "threaded"
    assert choose_loop("auto", 2, has_rails=True, threads=1) == "plain"
    assert choose_loop("threaded", 2, has_rails=True) == "threaded"


def test_auto_does_not_fork_from_a_process_running_other_threads(monkeypatch):
    from fuzzyh_batch.runner.frame_loop import choose_loop

    monkeypatch.setattr("os.sched_getaffinity", lambda pid: {0, 1}, raising=False)
    release = threading.Event()
    other = threading.Thread(target=release.wait)
    other.start()
    try:
        assert choose_loop("auto", 1, has_rails=True) == "threaded"
        assert choose_loop("rails-process", 1, has_rails=True) == "rails-process"  # asked for by name: as asked
    finally:
        release.set()
        other.join()


def _frames(n: int, alive: list[int], peak: list[int]):
    """Frames made on demand, counting how many are alive at once."""

    def gone():
        alive[0] -= 1

    for i in range(n):
        frame = Frame("r", i, i * 1000, np.zeros((48, 64), np.uint8))
        alive[0] += 1
        peak[0] = max(peak[0], alive[0])
        weakref.finalize(frame.image, gone)
        yield frame


class _OneBox:
    def detect(self, frame, hint):
        return Detections([[1, 2, 3, 10]], [0.9], ["person"])


class _Constant:
    def estimate(self, frame, dets, rails):
        return DistanceEstimates("c", np.full(len(dets), 100.0))


class _Count:
    def __init__(self):
        self.frames = []

    def write(self, result):
        self.frames.append(result.frame.index)  # an int, not the frame


def _stages(writer):
    pipeline = build_pipeline(
        {"reader": {"use": "video"}, "detector": {"use": "failing"}, "estimators": [{"use": "focal"}]},
        source="test",
        base_dir=Path("."),
    )
    return RecordingStages(pipeline.reader, (pipeline.detector, _OneBox()), None, [(pipeline.estimators[0], _Constant())], [(pipeline.writers[0], writer)])


@pytest.mark.parametrize("loop", ["plain", *PARALLEL_LOOPS])
def test_frames_in_flight_are_bounded_whatever_the_recordings_length(loop, test_plugins):
    alive, peak = [0], [0]
    writer = _Count()
    counter = FrameCounter()
    run_frames(_stages(writer), _frames(400, alive, peak), counter, loop)
    gc.collect()
    assert writer.frames == list(range(400)) and counter.frames == 400 and counter.detections == 400
    assert peak[0] <= 30 and alive[0] == 0


@pytest.mark.parametrize("loop", PARALLEL_LOOPS)
def test_a_reader_breaking_mid_recording_is_raised_after_the_frames_before_it(loop, test_plugins):
    from dataclasses import replace

    def broken():
        for i in range(5):
            yield Frame("r", i, i, np.zeros((8, 8), np.uint8))
        raise OSError("disk gone")

    writer = _Count()
    stages = replace(_stages(writer), rails=(_rails_config(), _FixedRails()))
    with pytest.raises(StageFailure) as info:
        run_frames(stages, broken(), FrameCounter(), loop)
    assert info.value.stage.kind == "reader" and isinstance(info.value.error, OSError)
    assert writer.frames == [0, 1, 2, 3, 4]


def _pitch_handed_over_at(monkeypatch, frame: int) -> None:
    """The rails-process loop moves the pitch meter to the finder's process after ``frame``
    frames, whatever the CPU times."""
    monkeypatch.setattr("fuzzyh_batch.runner.frame_loop.PITCH_MEASURED_FROM", 1)
    monkeypatch.setattr("fuzzyh_batch.runner.frame_loop.PITCH_HANDOVER_FRAME", frame)
    monkeypatch.setattr("fuzzyh_batch.runner.frame_loop.pitch_goes_to_finder", lambda *ms: True)


def test_the_pitch_meter_moves_to_the_busier_lane_only_when_that_lightens_the_busiest():
    from fuzzyh_batch.runner.frame_loop import pitch_goes_to_finder

    assert pitch_goes_to_finder(here_ms=10.0, finder_ms=5.0, pitch_ms=2.5)  # 10 -> 7.5
    assert not pitch_goes_to_finder(here_ms=10.0, finder_ms=12.0, pitch_ms=2.5)  # the finder is the busier
    assert not pitch_goes_to_finder(here_ms=10.0, finder_ms=8.0, pitch_ms=2.5)  # 10 -> 10.5


@pytest.mark.e2e
@pytest.mark.parametrize("pitch_moves", [False, True])
def test_paper_site_with_its_real_stages_is_byte_identical_in_both_loops(tmp_path, monkeypatch, pitch_moves):
    """pipelines/paper-site.yaml's stages on rendered paper-site footage: hot-spot with its
    rails hint, region-growing following the rails of the last frame, the five estimators and
    the ground tracker (stateful all)."""
    calibrate(Renderer(load_scenario("paper-site")).marks()).save(tmp_path / "cal.yaml")
    data = yaml.safe_load((Path(__file__).resolve().parents[2] / "pipelines" / "paper-site.yaml").read_text())
    data.pop("x-calibration")
    data.pop("inputs")
    data["reader"] = {"use": "synthetic", "scenario": "paper-site", "duration_s": 0.2}
    data["detector"]["long_range"] = {"mode": "rails"}  # the detector uses its rails hint
    data["writers"] = [{"use": "csv"}]
    for stage in [data[k] for k in ("detector", "rails", "tracker") if data.get(k)] + data["estimators"]:
        if "calibration" in stage:
            stage["calibration"] = "cal.yaml"
    (tmp_path / "p.yaml").write_text(yaml.safe_dump(data, sort_keys=False))
    if pitch_moves:  # the rails-process loop's pitch meter moves to the finder's process mid-recording
        _pitch_handed_over_at(monkeypatch, 5)
    entries = {loop: run_with(loop, tmp_path / "p.yaml", tmp_path / loop).entries[0] for loop in ("plain", *PARALLEL_LOOPS)}
    assert all(e["status"] == "ok" for e in entries.values())
    plain = (tmp_path / "plain" / "paper-site.csv").read_bytes()
    assert plain.count(b"\n") > 12 * 4  # five people a frame or so: rows to compare
    for loop in PARALLEL_LOOPS:
        assert (tmp_path / loop / "paper-site.csv").read_bytes() == plain
        assert entries[loop]["pitch"] == entries["plain"]["pitch"] and sum(entries[loop]["pitch"].values()) == 12


def _rails_config():
    return build_pipeline({"reader": {"use": "video"}, "detector": {"use": "failing"}, "rails": {"use": "hough"}}, source="t", base_dir=Path(".")).rails


class _FixedRails:
    def find(self, frame):
        from fuzzyh_batch.types import Rails

        return Rails(np.array([[2.0, 0.0], [1.0, 7.0]]), np.array([[5.0, 0.0], [6.0, 7.0]]))


def _frame_key(frame: Frame) -> float:
    """A digest of everything a frame carries, as a float that holds it exactly."""
    digest = hashlib.sha1(repr((frame.recording, frame.index, frame.timestamp_ns, frame.source_name)).encode())
    for array in (frame.image, frame.raw):
        digest.update(b"-" if array is None else repr((array.shape, array.dtype.str)).encode() + array.tobytes())
    return float(int.from_bytes(digest.digest()[:6], "big"))


class _KeyRails:
    """Rails whose left rail's column is the digest of the frame the finder got."""

    def find(self, frame):
        from fuzzyh_batch.types import Rails

        key = _frame_key(frame)
        return Rails(np.array([[key, 0.0], [key, 7.0]]), np.array([[key + 5, 0.0], [key + 5, 7.0]]))


class _Keys:
    def __init__(self):
        self.keys = []

    def write(self, result):
        self.keys.append(float(result.rails.left[0, 0]))


def test_the_rail_finders_process_gets_every_frame_whole_whatever_its_arrays(test_plugins):
    """Grey, colour, 16-bit with a raw frame, a strided view, one larger than a shared slot:
    the finder in its process sees each as the recording's process has it."""
    from dataclasses import replace

    rng = np.random.default_rng(3)
    colour = rng.integers(0, 255, (40, 30, 3), dtype=np.uint8)
    frames = [
        Frame("r", 0, 10, rng.integers(0, 255, (48, 64), dtype=np.uint8)),
        Frame("r", 1, 20, colour),
        Frame("r", 2, 30, rng.integers(0, 255, (48, 64), dtype=np.uint8), rng.integers(0, 65535, (48, 64), dtype=np.uint16), "f2.png"),
        Frame("r", 3, 40, colour[:, ::2, 1]),  # not contiguous
        Frame("r", 4, 50, np.full((4200, 4100), 7, np.uint8)),  # over 16 MiB
        *(Frame("r", i, 10 * i, rng.integers(0, 255, (48, 64), dtype=np.uint8)) for i in range(5, 30)),  # slots reused
    ]
    writer = _Keys()
    stages = replace(_stages(writer), rails=(_rails_config(), _KeyRails()))
    run_frames(stages, iter(frames), FrameCounter(), "rails-process")
    assert writer.keys == [_frame_key(f) for f in frames]


@pytest.mark.parametrize("loop", ["plain", *PARALLEL_LOOPS, "rails-process, the pitch meter moved"])
def test_the_pitch_meter_runs_with_the_rails_and_a_failure_names_the_motion_section(loop, test_plugins, monkeypatch):
    """The runner's pitch meter sees each frame's rails before the estimators; a calibration
    for other frames fails the recording as ``motion: ...`` after the frames before it, also
    where the meter has moved to the finder's process (its counts come back)."""
    from dataclasses import replace

    if loop.endswith("moved"):
        loop = "rails-process"
        _pitch_handed_over_at(monkeypatch, 2)

    from fuzzyh_batch.motion import GaugeLaw, MotionParams, RailPitch

    marks = Renderer(load_scenario("approach")).marks()
    pitch = RailPitch(GaugeLaw.from_marks(marks, 15.0), MotionParams(), (8, 8))
    writer = _Count()
    stages = replace(_stages(writer), rails=(_rails_config(), _FixedRails()), pitch=pitch)
    frames = [Frame("r", i, i, np.zeros((8, 8) if i < 3 else (9, 9), np.uint8)) for i in range(5)]
    with pytest.raises(StageFailure) as info:
        run_frames(stages, frames, FrameCounter(), loop)
    assert info.value.stage.where == "motion" and "image_size [8, 8]" in str(info.value.error)
    assert writer.frames == [0, 1, 2] and sum(pitch.counts.values()) == 3  # each frame measured (a few_near_rows here)


class _OpenCVThreads:
    """A detector that notes how many threads OpenCV would use for each frame."""

    def __init__(self):
        self.seen = []

    def detect(self, frame, hint):
        import cv2

        self.seen.append(cv2.getNumThreads())
        return Detections([[1, 2, 3, 10]], [0.9], ["person"])


@pytest.mark.parametrize("loop", ["plain", *PARALLEL_LOOPS])
def test_every_loop_runs_opencv_single_threaded_and_gives_the_setting_back(loop, test_plugins):
    import cv2
    from dataclasses import replace

    detector = _OpenCVThreads()
    stages = replace(_stages(_Count()), detector=(_stages(_Count()).detector[0], detector), rails=(_rails_config(), _FixedRails()))
    before = cv2.getNumThreads()
    cv2.setNumThreads(2)
    try:
        run_frames(stages, _frames(5, [0], [0]), FrameCounter(), loop)
        assert detector.seen == [1] * 5 and cv2.getNumThreads() == 2
    finally:
        cv2.setNumThreads(before)
