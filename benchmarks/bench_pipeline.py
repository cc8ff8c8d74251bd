"""The paper-site pipeline end to end: the threaded frame loop against the plain one, two
workers against one (local processes and a local Dask cluster), and peak memory against the
recording's length.

Footage and calibration are made as ``fuzzyh-batch demo`` makes them (the paper-site scenario
rendered to an mp4, calibrated from its rail marks); the stages are those of
``pipelines/paper-site.yaml`` (hot-spot, region-growing, five estimators) with the CSV writer
and without its tracker, as the issue's figure is defined.

- ``pipeline_fps`` / ``plain_fps``: frames per second of one recording of ``--frames`` frames
  in this process with the default frame loop (``auto``: here ``rails-process``, the rail
  finder in a process of its own) and with the plain one, interleaved with the threaded loop
  ``--repeat`` times so that machine load hits all alike; the best run of each counts (load
  only ever adds time). The CSVs must be byte-identical. Also printed: the threaded loop's
  frames per second, and the CPU time per frame of this process and of its children.
- ``jobs2_speedup`` / ``dask_speedup``: wall time of a batch of four recordings (``--batch-frames``
  each) on one worker over that on two, local worker processes (``--jobs``) and a local Dask
  cluster (started and warmed before the clock starts). Every worker runs the plain loop: a
  worker per core is how a batch scales out (one threaded worker already uses more than one core,
  which is the point of the threaded loop, and is not what this figure measures).
- ``rss_growth``: peak resident memory of a process that runs a recording 10x as long as one
  of ``--rss-frames`` frames (the same footage played ten times), over that of the 1x run, minus
  one; each run in a fresh process, with the default loop (its rail finder's process included).

Last line: ``pipeline_fps=<a> plain_fps=<b> jobs2_speedup=<c> dask_speedup=<d> rss_growth=<e>``.

    python benchmarks/bench_pipeline.py [--frames 600] [--batch-frames 300] [--rss-frames 300] [--repeat 2]
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import cv2
import yaml

REPO = Path(__file__).resolve().parents[1]


def make_footage(folder: Path, frames: int) -> tuple[Path, Path]:
    """The paper-site scenario rendered to ``frames`` frames of mp4, and its calibration."""
    from fuzzyh_batch.calibration import calibrate, load_marks
    from fuzzyh_batch.synth.export import export, output_names
    from fuzzyh_batch.synth.render import Renderer
    from fuzzyh_batch.synth.scenario import load_scenario

    scenario = load_scenario("paper-site")
    scenario = scenario.with_overrides(duration_s=frames / scenario.camera.fps)
    export(Renderer(scenario), folder, ("video", "marks"))
    calibration = folder / "calibration.yaml"
    calibrate(load_marks(folder / "marks.yaml")).save(calibration)
    return folder / output_names(scenario.name)["video"], calibration


def repeat_video(source: Path, target: Path, times: int, frames: int | None = None) -> Path:
    """``source`` (its first ``frames`` frames) played ``times`` times over, as one video."""
    cap = cv2.VideoCapture(str(source))
    images = []
    while frames is None or len(images) < frames:
        ok, image = cap.read()
        if not ok:
            break
        images.append(image)
    fps = cap.get(cv2.CAP_PROP_FPS) or 60.0
    cap.release()
    height, width = images[0].shape[:2]
    writer = cv2.VideoWriter(str(target), cv2.VideoWriter_fourcc(*"mp4v"), fps, (width, height))
    for _ in range(times):
        for image in images:
            writer.write(image)
    writer.release()
    return target


def pipeline_file(folder: Path, calibration: Path, inputs: list[Path], output: Path) -> Path:
    """pipelines/paper-site.yaml's stages, every calibration pointed at ours, CSV out."""
    data = yaml.safe_load((REPO / "pipelines" / "paper-site.yaml").read_text())
    data = {k: v for k, v in data.items() if not k.startswith("x-") and k != "tracker"}
    for stage in [data["detector"], data["rails"], *data["estimators"]]:
        if "calibration" in stage:
            stage["calibration"] = str(calibration)
    data["inputs"] = [str(p) for p in inputs]
    data["writers"] = [{"use": "csv"}]
    data["output"] = str(output)
    path = folder / f"{output.name}.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def run(path: Path, executor) -> tuple[float, list[dict]]:
    from fuzzyh_batch.pipeline import load_pipeline
    from fuzzyh_batch.runner import run_batch

    pipeline = load_pipeline(path)
    start = time.perf_counter()
    result = run_batch(pipeline, executor=executor)
    elapsed = time.perf_counter() - start
    assert result.exit_code == 0, [e["error"] for e in result.failed]
    return elapsed, result.entries


def loops(folder: Path, video: Path, calibration: Path, repeat: int) -> tuple[float, float]:
    from fuzzyh_batch.runner import make_executor

    fps: dict[str, list[float]] = {"auto": [], "threaded": [], "plain": []}
    cpu_ms: dict[str, list[str]] = {loop: [] for loop in fps}
    chosen = None
    for i in range(repeat):
        for loop in fps:
            out = folder / f"loop-{loop}-{i}"
            before = (resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN))
            elapsed, (entry,) = run(pipeline_file(folder, calibration, [video], out), make_executor("local", loop=loop))
            after = (resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN))
            used = [1000 * (b.ru_utime + b.ru_stime - a.ru_utime - a.ru_stime) / entry["frames_read"] for a, b in zip(before, after)]
            cpu_ms[loop].append(f"{used[0]:.1f}+{used[1]:.1f}")
            fps[loop].append(entry["frames_read"] / elapsed)
            if loop == "auto":
                chosen = entry["frame_loop"]
        name = video.stem + ".csv"
        reference = (folder / f"loop-plain-{i}" / name).read_bytes()
        for loop in ("auto", "threaded"):
            assert (folder / f"loop-{loop}-{i}" / name).read_bytes() == reference, f"the {loop} loop's CSV differs from the plain loop's"
    print(
        f"frames/s, auto ({chosen}): {[round(f, 1) for f in fps['auto']]}, threaded: {[round(f, 1) for f in fps['threaded']]}, "
        f"plain: {[round(f, 1) for f in fps['plain']]} (CSVs identical)"
    )
    print("CPU ms a frame, this process + children: " + ", ".join(f"{loop} {' '.join(v)}" for loop, v in cpu_ms.items()))
    return max(fps["auto"]), max(fps["plain"])


def batches(folder: Path, video: Path, calibration: Path, batch_frames: int) -> tuple[float, float]:
    from fuzzyh_batch.runner import make_executor
    from fuzzyh_batch.runner.dask_executor import DaskExecutor, local_cluster

    recordings = [repeat_video(video, folder / f"rec{i}.mp4", 1, batch_frames) for i in range(4)]
    local = {}
    for jobs in (1, 2):
        path = pipeline_file(folder, calibration, recordings, folder / f"jobs{jobs}")
        local[jobs], _ = run(path, make_executor("local", jobs=jobs, loop="plain"))
    dask = {}
    for workers in (1, 2):
        with local_cluster(workers) as cluster:
            executor = DaskExecutor(cluster.scheduler_address, loop="plain")
            run(pipeline_file(folder, calibration, recordings[:1], folder / f"warm{workers}"), executor)  # workers import the stages
            path = pipeline_file(folder, calibration, recordings, folder / f"dask{workers}")
            dask[workers], _ = run(path, executor)
    for name in [f"rec{i}.csv" for i in range(4)]:
        reference = (folder / "jobs1" / name).read_bytes()
        assert all((folder / d / name).read_bytes() == reference for d in ("jobs2", "dask1", "dask2")), name
    total = 4 * batch_frames
    print(f"batch of 4 x {batch_frames} frames, seconds: local jobs 1 {local[1]:.1f}, 2 {local[2]:.1f}; "
          f"dask workers 1 {dask[1]:.1f}, 2 {dask[2]:.1f} (2 workers: {total / local[2]:.0f} and {total / dask[2]:.0f} frames/s)")
    return local[1] / local[2], dask[1] / dask[2]


def peak_rss(folder: Path, video: Path, calibration: Path, name: str) -> int:
    """Peak RSS in bytes of a fresh process that runs the pipeline over ``video``."""
    path = pipeline_file(folder, calibration, [video], folder / name)
    out = subprocess.run([sys.executable, __file__, "--rss-child", str(path)], capture_output=True, text=True, check=True)
    return int(out.stdout.split()[-1])


def rss_child(path: str) -> None:
    from fuzzyh_batch.runner import make_executor

    run(Path(path), make_executor("local"))
    # with the rail finder's process (the default loop forks one): the sum of both peaks, an
    # upper bound of their peak together (the pages they share count twice)
    peaks = [resource.getrusage(who).ru_maxrss for who in (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN)]
    print(sum(peaks) * 1024)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=600, help="frames of the recording the loops run on")
    parser.add_argument("--batch-frames", type=int, default=300, help="frames of each of the four recordings of a batch")
    parser.add_argument("--rss-frames", type=int, default=300, help="frames of the 1x recording of the memory test")
    parser.add_argument("--repeat", type=int, default=2)
    parser.add_argument("--rss-child", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.rss_child:
        rss_child(args.rss_child)
        return
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        video, calibration = make_footage(folder / "scenario", max(args.frames, args.batch_frames, args.rss_frames))
        print(f"paper-site footage: {video.name}, cores: {len(os.sched_getaffinity(0))}, load average: {os.getloadavg()[0]:.1f}")
        pipeline_fps, plain_fps = loops(folder, video, calibration, args.repeat)
        jobs2, dask2 = batches(folder, video, calibration, args.batch_frames)
        one = peak_rss(folder, repeat_video(video, folder / "x1.mp4", 1, args.rss_frames), calibration, "rss1")
        ten = peak_rss(folder, repeat_video(video, folder / "x10.mp4", 10, args.rss_frames), calibration, "rss10")
        print(f"peak RSS: {args.rss_frames} frames {one / 2**20:.0f} MiB, {10 * args.rss_frames} frames {ten / 2**20:.0f} MiB; "
              f"load average now: {os.getloadavg()[0]:.1f}")
        print(
            f"pipeline_fps={pipeline_fps:.1f} plain_fps={plain_fps:.1f} jobs2_speedup={jobs2:.2f} "
            f"dask_speedup={dask2:.2f} rss_growth={ten / one - 1:.3f}"
        )


if __name__ == "__main__":
    main()
