"""The review page of the 10 s demo: its size and how long `fuzzyh-batch report` takes to write
it. Runs the demo once (or reuses a demo folder), then times, in fresh processes as a user
types them, the report command with the page and without it (`--no-page`): page_s is the
whole command with the page (imports, reading the run, the PNG plots, the page), the extra
time the page costs is printed beside it, and the CPU time of each (on a shared machine wall
time grows with the load, CPU time much less). Last line: page_mb=<a> page_s=<b>.

    python benchmarks/bench_report.py [--demo DIR] [--duration 10] [--repeat 3]
"""

from __future__ import annotations

import argparse
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def run(cmd: list[str]) -> tuple[float, float]:
    """Wall and CPU seconds of a command."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    started = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    wall = time.perf_counter() - started
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--demo", type=Path, default=None, help="an existing `fuzzyh-batch demo` output folder")
    ap.add_argument("--duration", type=float, default=10.0, help="demo length, seconds (when the demo is run here)")
    ap.add_argument("--repeat", type=int, default=3, help="timed runs of each command (the best counts)")
    args = ap.parse_args()
    cli = [sys.executable, "-m", "fuzzyh_batch.cli.main"]
    with tempfile.TemporaryDirectory() as tmp:
        demo = args.demo
        if demo is None:
            demo = Path(tmp) / "demo"
            print(f"running the {args.duration:g} s demo into {demo} ...", flush=True)
            run([*cli, "-q", "demo", "-o", str(demo), "--duration", str(args.duration)])
        report = [*cli, "report", str(demo / "run"), "--truth", str(demo / "scenario" / "truth.csv")]
        out = Path(tmp) / "report"
        with_page, with_cpu = min(run([*report, "-o", str(out)]) for _ in range(args.repeat))
        without, without_cpu = min(run([*report, "-o", str(Path(tmp) / "bare"), "--no-page"]) for _ in range(args.repeat))
        page = out / "index.html"
        size_mb = page.stat().st_size / 1e6
        print(f"report with the page {with_page:.2f} s (CPU {with_cpu:.2f} s), without it {without:.2f} s (CPU {without_cpu:.2f} s): "
              f"the page costs {with_page - without:.2f} s (CPU {with_cpu - without_cpu:.2f} s)")
        print(f"page {page.stat().st_size} bytes")
        print(f"page_mb={size_mb:.2f} page_s={with_page:.2f}")


if __name__ == "__main__":
    main()
