"""Frames per second of the rosbag reader against a bare rosbags deserialise loop.

Writes a 1000-frame 640x480 mono16 ROS 2 MCAP bag into a temporary folder, then reads it
(best of several runs each, after a warm-up pass so both read from the page cache):

* bare: ``AnyReader.messages`` + ``AnyReader.deserialize`` of every message, nothing else;
* reader: iterating the ``rosbag`` reader's FrameSource (deserialise, check size/step, make
  the uint16 image, build the Frame).

Also reports the reader with percentile normalisation to 8-bit. Last line:
``reader_fps=<x> bare_fps=<y> ratio=<x/y>`` (goal: ratio >= 0.8).

    /work/venv/bin/python benchmarks/bench_readers.py [--frames 1000] [--repeat 3]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np
from rosbags.highlevel import AnyReader

from fuzzyh_batch.readers.bagwriter import write_image_bag
from fuzzyh_batch.readers.normalize import NormalizeParams
from fuzzyh_batch.readers.rosbag import RosbagParams, RosbagReader

TOPIC = "/thermal/image_raw"


def thermal_frames(n: int, width: int = 640, height: int = 480):
    """Plausible 16-bit radiometric frames: a sky-to-ground gradient, warm blobs, sensor noise
    (a few distinct frames, cycled: the content does not change the reading cost)."""
    rng = np.random.default_rng(0)
    yy, xx = np.mgrid[0:height, 0:width]
    base = 7000 + 3 * yy
    distinct = []
    for k in range(8):
        blobs = 400 * np.exp(-(((xx - 80 * k - 40) ** 2 + (yy - 300) ** 2) / 200.0))
        distinct.append((base + blobs + rng.normal(0, 20, (height, width))).astype(np.uint16))
    for i in range(n):
        yield distinct[i % len(distinct)]


def bare_loop(path: Path) -> int:
    count = 0
    with AnyReader([path]) as reader:
        connections = [c for c in reader.connections if c.topic == TOPIC]
        for connection, _timestamp, raw in reader.messages(connections):
            reader.deserialize(raw, connection.msgtype)
            count += 1
    return count


def reader_loop(path: Path, params: RosbagParams) -> int:
    count = 0
    with RosbagReader(params).open(path) as source:
        for _frame in source:
            count += 1
    return count


def best_fps(fn, repeat: int) -> float:
    best = float("inf")
    frames = 0
    for _ in range(repeat):
        t0 = time.perf_counter()
        frames = fn()
        best = min(best, time.perf_counter() - t0)
    return frames / best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=1000)
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="bench-readers-") as tmp:
        path = Path(tmp) / "thermal_mono16"
        t0 = time.perf_counter()
        write_image_bag(path, thermal_frames(args.frames), storage="mcap", topic=TOPIC, encoding="mono16")
        size_mb = sum(p.stat().st_size for p in path.iterdir()) / 1e6
        print(f"wrote {args.frames} frames 640x480 mono16, {size_mb:.0f} MB MCAP in {time.perf_counter() - t0:.1f} s")
        plain = RosbagParams()
        normalised = RosbagParams(normalize=NormalizeParams(agc="percentile", low=1, high=99))
        assert bare_loop(path) == reader_loop(path, plain) == args.frames  # warm-up and sanity
        bare = best_fps(lambda: bare_loop(path), args.repeat)
        reader = best_fps(lambda: reader_loop(path, plain), args.repeat)
        with_agc = best_fps(lambda: reader_loop(path, normalised), args.repeat)
        print(f"reader with percentile normalisation to 8-bit: {with_agc:.0f} fps")
        print(f"reader_fps={reader:.0f} bare_fps={bare:.0f} ratio={reader / bare:.3f}")


if __name__ == "__main__":
    main()
