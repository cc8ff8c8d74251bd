"""`fuzzyh-batch demo`: the paper's field test on a synthetic site, end to end, with nothing to
download: render the scenario, calibrate from its rail marks, run the pipeline, write the report.

It runs the same steps a user would type (see README), with the demo folder substituted for the
paths in the pipeline file:

    fuzzyh-batch synth paper-site -o DIR/scenario
    fuzzyh-batch calibrate DIR/scenario/marks.yaml -o DIR/calibration.yaml
    fuzzyh-batch run pipelines/paper-site.yaml --input DIR/scenario/paper-site.mp4 --output DIR/run \
        --set <every stage's calibration>=DIR/calibration.yaml
    fuzzyh-batch report DIR/run --truth DIR/scenario/truth.csv -o DIR/report   (report.md, index.html)
"""

from __future__ import annotations

import time
from pathlib import Path

import click
import yaml

from fuzzyh_batch import yamlfile
from fuzzyh_batch.errors import PipelineError
from fuzzyh_batch.pipeline.model import LIST_STAGE_KEYS, SINGLE_STAGE_KEYS

REPO_PIPELINES = Path(__file__).resolve().parents[2] / "pipelines"


def calibration_overrides(pipeline_file: Path, calibration: Path) -> list[str]:
    """``--set`` strings pointing every stage parameter named ``calibration`` at one file."""
    data = yamlfile.safe_load(pipeline_file.read_text()) or {}
    sets = []
    for key in SINGLE_STAGE_KEYS:
        stage = data.get(key)
        if isinstance(stage, dict) and "calibration" in stage:
            sets.append(f"{key}.calibration={calibration}")
    for key in LIST_STAGE_KEYS:
        for i, stage in enumerate(data.get(key) or []):
            if isinstance(stage, dict) and "calibration" in stage:
                sets.append(f"{key}.{i}.calibration={calibration}")
    return sets


@click.command()
@click.option("-o", "--output", "output", default="demo-out", show_default=True, type=click.Path(file_okay=False, path_type=Path), help="Folder for everything the demo makes.")
@click.option("--scenario", default="paper-site", show_default=True, help="Shipped scenario name or scenario YAML file.")
@click.option("--pipeline", "pipeline_file", type=click.Path(dir_okay=False, exists=True, path_type=Path), default=None,
              help="Pipeline file (default: pipelines/paper-site.yaml of this repository).")
@click.option("--duration", type=click.FloatRange(min=0, min_open=True), default=None, help="Replace the scenario's duration, seconds.")
@click.option("--jobs", "-j", default=1, show_default=True, type=click.IntRange(1, 64), help="Parallel processes for the run step.")
@click.pass_context
def demo(ctx, output: Path, scenario: str, pipeline_file: Path | None, duration: float | None, jobs: int):
    """Render a synthetic site, calibrate from its rail marks, run every estimator over it and
    report their errors against the exact ground truth (DIR/report/report.md) and write the
    review page (DIR/report/index.html)."""
    from fuzzyh_batch.calibration import calibrate, load_marks
    from fuzzyh_batch.pipeline import load_pipeline
    from fuzzyh_batch.report.build import ReportConfig, make_report, write_report
    from fuzzyh_batch.report.page import write_page_alongside
    from fuzzyh_batch.report.render import terminal
    from fuzzyh_batch.runner import run_batch
    from fuzzyh_batch.synth.export import export, output_names
    from fuzzyh_batch.synth.render import Renderer
    from fuzzyh_batch.synth.scenario import load_scenario

    quiet = bool(ctx.obj and ctx.obj.get("quiet"))
    pipeline_file = pipeline_file or REPO_PIPELINES / "paper-site.yaml"
    if not pipeline_file.exists():
        raise PipelineError(f"{pipeline_file}: no such pipeline file; give one with --pipeline")
    started = time.perf_counter()
    scn = load_scenario(scenario)
    if duration is not None:
        scn = scn.with_overrides(duration_s=duration)

    scenario_dir = output / "scenario"
    click.echo(f"1/4 synth: {scn.name} -> {scenario_dir}")
    export(Renderer(scn), scenario_dir, ("video", "marks", "truth"))
    names = output_names(scn.name)

    calibration = output / "calibration.yaml"
    click.echo(f"2/4 calibrate: {scenario_dir / 'marks.yaml'} -> {calibration}")
    calibrate(load_marks(scenario_dir / "marks.yaml")).save(calibration)

    run_dir = output / "run"
    click.echo(f"3/4 run: {pipeline_file} -> {run_dir}")
    pipeline = load_pipeline(
        pipeline_file,
        overrides=calibration_overrides(pipeline_file, calibration.absolute()),
        inputs=[str(scenario_dir / names["video"])],
        output=run_dir,
    )
    batch = run_batch(pipeline, jobs=jobs, quiet=quiet)
    for entry in batch.entries:
        click.echo(f"    {entry['status']} {entry['recording']}: {entry['frames_read']} frames, {entry['detections']} detections")
        if entry.get("error"):
            click.echo(f"    error: {entry['error']}", err=True)

    report_dir = output / "report"
    click.echo(f"4/4 report: {run_dir} + {scenario_dir / 'truth.csv'} -> {report_dir}")
    result = make_report(run_dir, scenario_dir / "truth.csv", ReportConfig())
    path, page = write_page_alongside(result, report_dir, lambda: write_report(result, report_dir))
    click.echo(terminal(result))
    for note in page.notes:
        click.echo(f"note: {note}", err=True)
    click.echo(f"\nreport: {path}  ({time.perf_counter() - started:.0f} s)")
    click.echo(f"review page: {page.path}  ({page.cards} cards; open it in a browser)")
    ctx.exit(batch.exit_code)
