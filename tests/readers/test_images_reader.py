"""The images reader: folders and globs of frame files."""

import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest
from pydantic import ValidationError

from fuzzyh_batch.errors import RecordingError
from fuzzyh_batch.readers.images import ImagesParams, ImagesReader
from fuzzyh_batch.readers.normalize import NormalizeParams

FLIR = Path(__file__).resolve().parents[1] / "data" / "thermal" / "flirpy_example_radiometric.tiff"


def write_frames(folder: Path, names, images):
    folder.mkdir(parents=True, exist_ok=True)
    for name, image in zip(names, images):
        assert cv2.imwrite(str(folder / name), image)
    return folder


def read(path, **params):
    with ImagesReader(ImagesParams(**params)).open(path) as source:
        return list(source), source


def grey(value, shape=(6, 8), dtype=np.uint8):
    return np.full(shape, value, dtype)


def test_natural_order_and_fps_times(tmp_path):
    names = ["frame10.png", "frame2.png", "frame1.png", "frame0.png"]
    folder = write_frames(tmp_path / "run1", names, [grey(10), grey(2), grey(1), grey(0)])
    frames, source = read(folder, fps=50)
    assert [int(f.image[0, 0]) for f in frames] == [0, 1, 2, 10]
    assert [f.index for f in frames] == [0, 1, 2, 3]
    assert [f.timestamp_ns for f in frames] == [0, 20_000_000, 40_000_000, 60_000_000]
    assert {f.recording for f in frames} == {"run1"}
    assert source.frame_count == 4 and source.partial is None


def test_times_from_file_names(tmp_path):
    names = ["cam_1700000000100000000.png", "cam_1700000000000000000.png"]
    folder = write_frames(tmp_path / "a", names, [grey(1), grey(0)])
    frames, _ = read(folder)
    assert [f.timestamp_ns for f in frames] == [1_700_000_000_000_000_000, 1_700_000_000_100_000_000]
    names = ["t_12.5_x.png", "t_12.75_x.png"]
    folder = write_frames(tmp_path / "b", names, [grey(0), grey(1)])
    frames, _ = read(folder, name_pattern=r"t_(?P<t>[\d.]+)_", name_unit="s")
    assert [f.timestamp_ns for f in frames] == [12_500_000_000, 12_750_000_000]


def test_names_without_time_need_fps(tmp_path):
    folder = write_frames(tmp_path / "a", ["first.png", "second.png"], [grey(0), grey(1)])
    with pytest.raises(RecordingError, match="finds no time in the file name; set fps"):
        ImagesReader(ImagesParams()).open(folder)
    with pytest.raises(ValidationError, match="not a regular expression"):
        ImagesParams(name_pattern="(unclosed")


def test_bit_depths_and_colour_are_kept(tmp_path):
    rng = np.random.default_rng(1)
    mono16 = rng.integers(0, 65535, (6, 8)).astype(np.uint16)
    bgr = rng.integers(0, 255, (6, 8, 3)).astype(np.uint8)
    bgra = np.dstack([bgr, np.full((6, 8), 128, np.uint8)])
    folder = write_frames(tmp_path / "a", ["0.png", "1.tiff", "2.png", "3.png"], [mono16, mono16, bgr, bgra])
    frames, _ = read(folder, fps=10)
    np.testing.assert_array_equal(frames[0].image, mono16)
    np.testing.assert_array_equal(frames[1].image, mono16)
    np.testing.assert_array_equal(frames[2].image, bgr)
    np.testing.assert_array_equal(frames[3].image, bgr)  # alpha dropped
    jpeg = write_frames(tmp_path / "j", ["0.jpg"], [np.full((16, 16), 100, np.uint8)])
    frames, _ = read(jpeg, fps=10)
    assert frames[0].image.ndim == 2 and abs(int(frames[0].image.mean()) - 100) <= 1


def test_start_stop_stride_use_source_indices(tmp_path):
    folder = write_frames(tmp_path / "a", [f"{i}.png" for i in range(10)], [grey(i) for i in range(10)])
    with ImagesReader(ImagesParams(fps=10, start=1, stop=8, stride=3)).open(folder) as source:
        assert source.frame_count == 3
        frames = list(source)
    assert [f.index for f in frames] == [1, 4, 7]
    assert [int(f.image[0, 0]) for f in frames] == [1, 4, 7]
    assert [f.timestamp_ns for f in frames] == [100_000_000, 400_000_000, 700_000_000]


def test_undecodable_file_is_skipped_and_counted(tmp_path):
    folder = write_frames(tmp_path / "a", ["0.png", "2.png"], [grey(0), grey(2)])
    (folder / "1.png").write_bytes(b"\x89PNG but cut")
    frames, source = read(folder, fps=1)
    assert [f.index for f in frames] == [0, 2]
    assert source.skipped == {"undecodable": 1}
    assert source.partial is None


def test_flir_tiff_normalised_keeps_raw(tmp_path):
    folder = tmp_path / "flir"
    folder.mkdir()
    shutil.copy(FLIR, folder / "frame_000.tiff")
    frames, _ = read(folder, fps=30, normalize=NormalizeParams(agc="percentile", low=1, high=99))
    frame = frames[0]
    assert frame.image.dtype == np.uint8 and frame.image.shape == (512, 640)
    assert frame.raw.dtype == np.uint16 and int(frame.raw.min()) == 6743 and int(frame.raw.max()) == 7077
    assert frame.image.min() == 0 and frame.image.max() == 255


def test_recordings_folders_globs_and_files(tmp_path):
    write_frames(tmp_path / "runs" / "b", ["0.png"], [grey(0)])
    write_frames(tmp_path / "runs" / "a", ["0.png", "1.png"], [grey(0), grey(1)])
    (tmp_path / "runs" / "empty").mkdir()
    reader = ImagesReader(ImagesParams(fps=10))
    assert reader.recordings(tmp_path / "runs") == [tmp_path / "runs" / "a", tmp_path / "runs" / "b"]
    assert reader.recordings(tmp_path / "runs" / "a") == [tmp_path / "runs" / "a"]
    pattern = tmp_path / "runs" / "a" / "*.png"
    assert reader.recordings(pattern) == [pattern]
    with reader.open(pattern) as source:
        frames = list(source)
    assert len(frames) == 2 and frames[0].recording == "a"
    with reader.open(tmp_path / "runs" / "*" / "*.png") as source:
        assert source.recording == "runs" and len(list(source)) == 3
    single = tmp_path / "runs" / "a" / "1.png"
    assert reader.recordings(single) == [single]
    with pytest.raises(RecordingError, match="no file matches"):
        reader.recordings(tmp_path / "runs" / "*.jpg")
    with pytest.raises(RecordingError, match="no frame files"):
        reader.open(tmp_path / "runs" / "empty")


def test_pattern_selects_files_in_a_folder(tmp_path):
    folder = write_frames(tmp_path / "a", ["l_0.png", "r_0.png", "l_1.png"], [grey(0), grey(9), grey(1)])
    frames, _ = read(folder, fps=1, pattern="l_*.png")
    assert [int(f.image[0, 0]) for f in frames] == [0, 1]
