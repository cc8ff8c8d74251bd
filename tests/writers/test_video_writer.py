"""The video writer: an MP4 that OpenCV opens with the right frames, size, rate and overlay."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from support_writer_results import PERIOD_NS, make_results, recording_info, run_writer

from fuzzyh_batch.errors import StageError
from fuzzyh_batch.plugins import get_registry
from fuzzyh_batch.runner.outputs import AtomicOutputs
from fuzzyh_batch.writers import annotate
from fuzzyh_batch.writers.video_writer import VideoParams, VideoWriter, fps_from_timestamps


def read_video(path):
    cap = cv2.VideoCapture(str(path))
    assert cap.isOpened()
    frames = []
    while True:
        ok, img = cap.read()
        if not ok:
            break
        frames.append(img)
    fps = cap.get(cv2.CAP_PROP_FPS)
    count = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
    cap.release()
    return frames, fps, count


@pytest.mark.parametrize("kind", ["mono8", "colour", "mono16"])
def test_video_opens_with_the_frame_count_size_and_rate(tmp_path, kind):
    results = make_results(n=12, size=(320, 240), bit16=kind == "mono16", colour=kind == "colour")
    writer = get_registry().get("writer", "video").build(VideoParams())
    (path,) = run_writer(writer, results, tmp_path)
    assert path.name == "rec01.mp4"
    frames, fps, count = read_video(path)
    assert count == len(frames) == 12
    assert frames[0].shape == (240, 320, 3)
    assert fps == pytest.approx(1e9 / PERIOD_NS, rel=1e-3)  # 60 fps, from the timestamps


def test_overlay_is_burnt_in(tmp_path):
    results = make_results(n=3, size=(320, 240))
    (path,) = run_writer(VideoWriter(VideoParams(fps=10)), results, tmp_path)
    frames, fps, count = read_video(path)
    assert (count, fps) == (3, 10.0)
    r = results[0]
    x1, y1, x2, y2 = r.detections.xyxy[1].astype(int)  # the off-track person: amber box
    edge = frames[0][(y1 + y2) // 2, x1 - 1 : x1 + 2].astype(int)  # the left edge, BGR
    amber = np.array([annotate.COLOUR_OFF_TRACK[2], annotate.COLOUR_OFF_TRACK[1], annotate.COLOUR_OFF_TRACK[0]]) * 255
    assert np.abs(edge - amber).sum(axis=1).min() < 120  # lossy codec: close, not equal
    # the same spot in the plain frame is grey
    plain = cv2.cvtColor(r.frame.image, cv2.COLOR_GRAY2BGR)[(y1 + y2) // 2, x1]
    assert abs(int(plain[0]) - int(plain[2])) < 5
    # rails are green in the video
    v = 200
    u = float(r.rails.u_at(v)[0])
    pixel = frames[0][v, int(round(u))].astype(int)
    assert pixel[1] > pixel[0] + 60 and pixel[1] > pixel[2] + 60


def test_draw_labels_every_estimator_and_marks_on_track():
    r = make_results(n=1, size=(640, 480))[0]
    overlay = annotate.overlay_for(r, ["fuzzyh", "homography"])
    on, off = overlay.boxes
    assert on.lines == ["person #3 0.90", "fuzzyh: 490 m", "homography: 500 m"]
    assert off.lines == ["person #7 0.75", "fuzzyh: -", "homography: 120 m"]
    assert on.colour == annotate.COLOUR_ON_TRACK and off.colour == annotate.COLOUR_OFF_TRACK
    canvas = annotate.draw(r.frame.image, overlay)
    assert canvas.shape == (480, 640, 3) and canvas.dtype == np.uint8
    assert not np.array_equal(canvas[:, :, 0], canvas[:, :, 2])  # colour was drawn on a grey frame


def test_missing_codec_is_a_clear_error_not_a_missing_file(tmp_path):
    writer = VideoWriter(VideoParams(codec="VP80"))  # no VP8 in MP4 in OpenCV's wheels
    outputs = AtomicOutputs(tmp_path)
    with pytest.raises(StageError, match=r"writer 'video': codec 'VP80' \(key 'codec'\) is not available"):
        writer.open(recording_info(), outputs)
    assert list(tmp_path.iterdir()) == []


def test_frame_size_change_and_unknown_estimator_are_stage_errors(tmp_path):
    results = make_results(n=2, size=(64, 48)) + make_results(n=1, size=(80, 48))
    writer = VideoWriter(VideoParams(fps=25))
    outputs = AtomicOutputs(tmp_path)
    writer.open(recording_info(), outputs)
    writer.write(results[0])
    writer.write(results[1])
    with pytest.raises(StageError, match="is 80x48, the video is 64x48"):
        writer.write(results[2])
    writer.abort()
    (partial,) = outputs.leftovers()
    assert read_video(partial)[2] == 2  # plays up to the failure
    with pytest.raises(StageError, match="estimators_in_labels names 'nope'"):
        VideoWriter(VideoParams(estimators_in_labels=["nope"])).open(recording_info(), AtomicOutputs(tmp_path))


def test_fps_from_timestamps_is_robust_to_a_dropped_frame():
    ts = [0, 40_000_000, 80_000_000, 160_000_000, 200_000_000]
    assert fps_from_timestamps(ts) == pytest.approx(25.0)
    assert fps_from_timestamps([5]) == 30.0


def overlaps(a, b) -> bool:
    return a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]


def test_labels_of_crowded_far_people_do_not_cover_each_other_or_any_box():
    # five people a few pixels apart near the horizon, as at 600-950 m
    boxes = [annotate.Box((300.0 + 6 * k, 80.0 + k, 303.0 + 6 * k, 88.0 + k), k % 2 == 0, ["person #1 0.9", "fuzzyh: 950 m"]) for k in range(5)]
    places = annotate.layout_labels(boxes, 12.0, lambda t: 6.0 * len(t), (640, 480))
    rects = [(p.x, p.y, p.x + p.width, p.y + p.height) for p in places]
    for i, a in enumerate(rects):
        assert 0 <= a[0] and a[2] <= 640 and 0 <= a[1] and a[3] <= 480
        assert not any(overlaps(a, b) for b in rects[i + 1 :])
        assert not any(overlaps(a, b.xyxy) for b in boxes)
    assert any(p.moved for p in places)  # some had to move away: they get a leader line


def test_unnormalised_16bit_frames_are_stretched_for_drawing(tmp_path):
    results = make_results(n=4, size=(160, 120), bit16=True)
    for r in results:  # a reader that kept the counts as the image itself
        r.frame.image, r.frame.raw = r.frame.raw, None
    canvas = annotate.to_display(results[0].frame.image)
    assert canvas.dtype == np.uint8 and canvas.shape == (120, 160, 3)
    assert canvas.min() <= 5 and canvas.max() >= 250  # the 0.5-99.5 percentile stretch
    (path,) = run_writer(VideoWriter(VideoParams()), results, tmp_path)
    frames, _, count = read_video(path)
    assert count == 4 and frames[0].shape == (120, 160, 3)


def test_scale_enlarges_frames_and_overlay(tmp_path):
    results = make_results(n=2, size=(160, 120))
    (path,) = run_writer(VideoWriter(VideoParams(scale=2.0)), results, tmp_path)
    frames, _, count = read_video(path)
    assert count == 2 and frames[0].shape == (240, 320, 3)
    overlay = annotate.scaled(annotate.overlay_for(results[0]), 2.0)
    np.testing.assert_allclose(overlay.boxes[0].xyxy, 2.0 * results[0].detections.xyxy[0])


def test_dashes_cut_a_polyline_along_its_length():
    line = np.array([[0.0, 0.0], [0.0, 10.0], [5.0, 10.0]])  # 15 px long, with a corner
    d = annotate.dashes(line, 3.0)
    np.testing.assert_allclose(d[:, 0], [[0, 0], [0, 6], [2, 10]])  # every 6 px along ...
    np.testing.assert_allclose(d[:, 1], [[0, 3], [0, 9], [5, 10]])  # ... 3 px long
    assert annotate.dashes(np.array([[2.0, 2.0], [2.0, 2.0]])).shape == (0, 2, 2)


def test_video_draws_found_rails_solid_and_the_extrapolated_track_dashed():
    from fuzzyh_batch.types import Rails

    r = make_results(n=1, size=(640, 480))[0]
    r.rails = Rails(r.rails.left, r.rails.right, found_top_row=300.0)
    overlay = annotate.overlay_for(r)
    assert [p[:, 1].min() for p in overlay.rails] == [300.0, 300.0]
    assert [(p[:, 1].min(), p[:, 1].max()) for p in overlay.extrapolated] == [(168.0, 300.0)] * 2
    canvas = annotate.draw(r.frame.image, overlay).astype(int)
    green, cyan = np.array(annotate.bgr(annotate.COLOUR_RAILS)), np.array(annotate.bgr(annotate.COLOUR_EXTRAPOLATED))

    def along(v0, v1):  # the drawn pixel nearest the left rail's colour on rows v0..v1
        rows = np.arange(v0, v1)
        u = np.round(r.rails.u_at(rows)[0]).astype(int)
        return canvas[rows, u]

    near = along(320, 460)
    assert (np.abs(near - green).sum(axis=1) < 120).all()  # solid: on every row
    far = along(175, 295)
    dashed = np.abs(far - cyan).sum(axis=1) < 120
    assert 0.3 < dashed.mean() < 0.8  # dashes with gaps between
