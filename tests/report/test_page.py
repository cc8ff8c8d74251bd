"""The review page (index.html): the objects it shows (tracks, or detection clusters without a
tracker), the crops cut from the recording in one pass, and the page itself."""

from __future__ import annotations

import base64
import json
import re

import cv2
import numpy as np
import pytest
from click.testing import CliRunner

from support_review_run import FPS, FRAMES, RECORDING, SPIKE_FRAME, make_review_run, person

from fuzzyh_batch.cli.main import cli
from fuzzyh_batch.report.build import make_report, write_report
from fuzzyh_batch.report.crops import CropRequest, crop_window, cut_crops
from fuzzyh_batch.report.data import load_run
from fuzzyh_batch.report.objects import ClusterConfig, cluster_detections, review_objects
from fuzzyh_batch.report.page import PageConfig, foxglove_url, rfc3339, write_page
from fuzzyh_batch.types import Frame


@pytest.fixture(scope="module")
def untracked(tmp_path_factory):
    return make_review_run(tmp_path_factory.mktemp("untracked"))


@pytest.fixture(scope="module")
def tracked(tmp_path_factory):
    return make_review_run(tmp_path_factory.mktemp("tracked"), tracked=True)


def cards_of(html: str) -> list[str]:
    return re.findall(r'<article class="card" id="([^"]+)"', html)


def images_of(html: str) -> list[np.ndarray]:
    return [
        cv2.imdecode(np.frombuffer(base64.b64decode(b), np.uint8), cv2.IMREAD_COLOR)
        for b in re.findall(r'src="data:image/jpeg;base64,([A-Za-z0-9+/=]+)"', html)
    ]


def test_clusters_link_detections_close_in_time_and_image():
    frame = np.array([0, 1, 2, 3, 0, 1, 2, 20, 21])
    foot = np.array([[10, 50], [10.5, 50], [11, 50.5], [11.5, 51], [40, 50], [40, 50], [40, 50], [11, 51], [11, 51]], float)
    height = np.full(len(frame), 6.0)
    labels = cluster_detections(frame, foot, height, ClusterConfig(max_gap_frames=5, link_px=3.0))
    # one walking person, one standing 30 px away, the first person again after a long gap
    assert len(set(labels[:4])) == 1 and len(set(labels[4:7])) == 1 and len(set(labels[7:])) == 1
    assert len(set(labels.tolist())) == 3
    # tall (near) boxes link over larger steps
    big = cluster_detections(np.array([0, 1]), np.array([[10, 100], [18, 104]], float), np.array([30.0, 30.0]))
    assert big[0] == big[1]
    assert len(cluster_detections(np.zeros(0, int), np.zeros((0, 2)), np.zeros(0))) == 0


def test_without_a_tracker_objects_are_detection_clusters_with_their_moments(untracked):
    run = load_run(untracked)
    assert not run.tracked
    (rec,) = review_objects(run)
    assert rec.kind == "cluster" and rec.hidden_detections == 1  # the one-frame hot spot
    walker, stander = rec.objects
    dets = run.detections
    assert (walker.first_frame, walker.last_frame, walker.frames) == (0, FRAMES - 1, FRAMES)
    assert (stander.first_frame, stander.last_frame) == (4, 21)
    assert walker.on_track_share == 1.0 and stander.on_track_share == 0.0
    assert walker.first["near"] == pytest.approx(600.0) and walker.closest["near"] == pytest.approx(500.0)
    assert walker.closest["far"] == pytest.approx(510.0)
    # 100 m in 2.3 s, 500 m left at the end
    speed = 100.0 / ((FRAMES - 1) / FPS)
    assert walker.closing_speed_mps == pytest.approx(speed, rel=0.05)
    assert walker.time_to_reach_s == pytest.approx(500.0 * 1.01 / speed, rel=0.05)
    assert np.isnan(stander.time_to_reach_s)  # not closing
    assert dets.frame[walker.moments["first"]] == 0
    assert dets.frame[walker.moments["closest"]] == FRAMES - 1
    assert dets.frame[walker.moments["disagreement"]] == SPIKE_FRAME


def test_with_a_tracker_objects_are_the_tracks_of_the_tracks_table(tracked):
    run = load_run(tracked)
    assert run.tracked and list(run.tracks) == [RECORDING]
    (rec,) = review_objects(run)
    assert rec.kind == "track" and [o.id for o in rec.objects] == [7, 9]
    assert rec.hidden_detections == 1  # the unconfirmed detection
    t7, t9 = rec.objects
    assert t7.smoothed and t7.first == {"near": 600.0, "far": 612.0} and t7.closest == {"near": 500.0, "far": 510.0}
    # the tracker's closing speed and time to reach, as the tracks table has them
    speed = 100.0 / ((FRAMES - 1) / FPS)
    assert t7.closing_speed_mps == pytest.approx(speed, abs=0.01) and t7.time_to_reach_s == pytest.approx(500.0 / speed, abs=0.01)
    assert len(t7.rows) == FRAMES and (t9.first_frame, t9.last_frame) == (4, 21) and np.isnan(t9.time_to_reach_s)
    # the smoothed distances have no spike: the largest disagreement is still found in the raw ones
    assert run.detections.frame[t7.moments["disagreement"]] == SPIKE_FRAME


def test_a_six_pixel_person_is_shown_large_with_its_box(tmp_path):
    x0, y0, x1, y1 = crop_window((98, 54, 101, 60), 200, 150)
    assert y1 - y0 >= 32 and x0 <= 98 and x1 >= 101 and y0 <= 54 and y1 >= 60
    image = np.full((150, 200), 60, np.uint8)
    image[54:60, 98:101] = 250
    frames = [Frame("r", i, i * 100_000_000, image) for i in range(10)]
    seen = []

    def counted():
        for f in frames:
            seen.append(f.index)
            yield f

    rails = [np.array([[96.0, 40.0], [60.0, 149.0]]), np.array([[104.0, 40.0], [140.0, 149.0]])]
    requests = [CropRequest(("a", "first"), 2, (98, 54, 101, 60), True), CropRequest(("a", "later"), 5, (98, 54, 101, 60), None)]
    crops = cut_crops(counted(), requests, rails_for=lambda f: rails)
    assert seen == [0, 1, 2, 3, 4, 5]  # one pass, stopped after the last frame wanted
    crop = crops[("a", "first")]
    assert crop.frame == 2 and crop.timestamp_ns == 200_000_000 and crop.rails_drawn
    img = cv2.imdecode(np.frombuffer(crop.jpeg, np.uint8), cv2.IMREAD_COLOR)
    assert img.shape[0] == crop.height == 180 and crop.scale >= 5
    bright = np.argwhere(img.min(axis=2) > 200)  # the person, not covered by the box
    assert np.ptp(bright[:, 0]) + 1 >= 6 * crop.scale - 4
    red = (img[:, :, 2] > 150) & (img[:, :, 1] < 90) & (img[:, :, 0] < 90)  # on-track box colour
    assert red.sum() > 50


def test_the_page_holds_the_run_the_recordings_and_a_card_per_cluster(tmp_path, untracked):
    report = make_report(untracked)
    result = write_page(report, tmp_path / "rep")
    html = result.path.read_text()
    assert result.path.name == "index.html" and result.cards == 2 and result.crops == 6
    assert cards_of(html) == [f"{RECORDING}-cluster-1", f"{RECORDING}-cluster-2"]
    assert "0123456789abcdef" in html and "review-test" in html
    assert "unreadable: 2" in html and "reader (video): cannot open broken.mkv" in html  # skipped frames, the failed one
    images = images_of(html)
    assert len(images) == 6 and all(im is not None and im.shape[0] == 180 for im in images)
    # every chart's specification is there, with its data
    specs = json.loads(re.search(r'<script type="application/json" id="chart-specs">(.*?)</script>', html, re.S).group(1))
    assert len(specs) == 2
    assert all(spec["$schema"].startswith("https://vega.github.io/schema/vega-lite/") for spec in specs.values())
    # no resource from outside the file: scripts inline, images as data
    markup = re.sub(r"<script>.*?</script>", "", html, flags=re.S)
    assert not re.search(r'<(script|img|link|iframe)[^>]+(src|href)=', markup.replace('src="data:', ""))
    assert "vegaEmbed" in html and len(html) < 2_000_000
    # the Foxglove pieces: the MCAP, its layout, each moment's time
    assert f"{RECORDING}.mcap" in html and f"{RECORDING}.layout.json" in html
    assert rfc3339(int(SPIKE_FRAME * 1e9 / FPS)) in html


def test_with_a_tracker_there_is_a_card_per_track(tmp_path, tracked):
    html = write_page(make_report(tracked), tmp_path / "rep").path.read_text()
    assert cards_of(html) == [f"{RECORDING}-track-7", f"{RECORDING}-track-9"]
    card = html[html.index(f'id="{RECORDING}-track-7"') :]
    card = card[: card.index("</article>")]
    assert "43.5 m/s" in card and "11.5 s" in card and "smoothed distance" in card and "612 m" in card
    assert "largest disagreement (frame 15, raw)" in card and "695 m" in card


def test_text_from_the_files_is_shown_not_interpreted(tmp_path):
    run = make_review_run(tmp_path / "evil", label="<script>alert(1)</script>")
    html = write_page(make_report(run), tmp_path / "rep").path.read_text()
    assert "<script>alert(1)" not in html and "&lt;script&gt;alert(1)&lt;/script&gt;" in html


def test_a_recording_that_cannot_be_read_again_leaves_cards_without_crops(tmp_path):
    run = make_review_run(tmp_path / "moved")
    (tmp_path / "moved" / f"{RECORDING}.mkv").unlink()
    result = write_page(make_report(run), tmp_path / "rep")
    html = result.path.read_text()
    assert result.cards == 2 and result.crops == 0 and not images_of(html)
    (note,) = result.notes
    assert "trip.mkv not found" in note and note in html.replace("&#39;", "'")


def test_with_truth_the_accuracy_tables_and_true_distances(tmp_path, untracked):
    truth = tmp_path / "truth.csv"
    lines = ["recording,frame,timestamp_s,object,distance_m,lateral_m,x1,y1,x2,y2,foot_u,foot_v"]
    for i in range(FRAMES):
        for obj in (1, 2):
            p = person(obj, i)
            if p is not None:
                x1, y1, x2, y2 = p[2]
                lines.append(f"{RECORDING},{i},{i / FPS},{obj},{p[0] + 5},0,{x1},{y1},{x2},{y2},{(x1 + x2) / 2},{y2}")
    truth.write_text("\n".join(lines) + "\n")
    html = write_page(make_report(untracked, truth), tmp_path / "rep").path.read_text()
    assert "Accuracy over all distances" in html and "Accuracy per distance band" in html
    assert "true 605 m" in html  # the walker at first sight


def test_foxglove_links_open_the_file_at_the_time():
    assert rfc3339(1_700_000_000_123_456_789) == "2023-11-14T22:13:20.123456789Z"
    url = foxglove_url("https://data.example/run/trip 1.mcap", 1_500_000_000)
    assert url.startswith("https://app.foxglove.dev/~/view?ds=remote-file&ds.url=https%3A%2F%2Fdata.example%2Frun%2Ftrip+1.mcap")
    assert url.endswith("&time=1970-01-01T00%3A00%3A01.500000000Z")


def test_mcap_url_links_every_crop(tmp_path, untracked):
    html = write_page(make_report(untracked), tmp_path / "rep", PageConfig(mcap_url="https://files.example/run")).path.read_text()
    links = re.findall(r'href="(https://app\.foxglove\.dev/[^"]+)"', html)
    assert len(links) == 6 and all("files.example%2Frun%2Ftrip.mcap" in u for u in links)


def test_the_report_command_writes_the_page(tmp_path, untracked):
    result = CliRunner().invoke(cli, ["report", str(untracked), "-o", str(tmp_path / "rep")])
    assert result.exit_code == 0, result.output
    assert f"review page: {tmp_path / 'rep' / 'index.html'}  (2 cards)" in result.output
    assert (tmp_path / "rep" / "report.md").exists()
    result = CliRunner().invoke(cli, ["report", str(untracked), "-o", str(tmp_path / "bare"), "--no-page"])
    assert result.exit_code == 0 and not (tmp_path / "bare" / "index.html").exists()
