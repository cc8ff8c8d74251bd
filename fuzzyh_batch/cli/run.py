"""`fuzzyh-batch run` and `fuzzyh-batch validate`."""

from __future__ import annotations

import click

from fuzzyh_batch.errors import PipelineError
from fuzzyh_batch.pipeline import load_pipeline
from fuzzyh_batch.runner import discover_recordings, run_batch

PIPELINE_ARG = click.argument("pipeline", type=click.Path(dir_okay=False, path_type=str))


@click.command()
@PIPELINE_ARG
@click.option("--input", "inputs", multiple=True, metavar="PATH", help="Recording, folder or glob; replaces the pipeline's inputs (repeatable).")
@click.option("--output", "output", metavar="DIR", help="Output folder; replaces the pipeline's output.")
@click.option("--set", "overrides", multiple=True, metavar="STAGE.KEY=VALUE", help="Override a parameter, e.g. detector.threshold=5 or fuzzyh.calibration=c.yaml (repeatable).")
@click.option("--jobs", "-j", default=1, show_default=True, type=click.IntRange(1, 64), help="Recordings processed in parallel processes.")
@click.option("--resume", is_flag=True, help="Skip recordings already done (status ok) with the same effective pipeline.")
@click.pass_context
def run(ctx, pipeline, inputs, output, overrides, jobs, resume):
    """Run PIPELINE over its recordings: one CSV row per object per frame, every estimator side
    by side. Exit 0: all recordings ok; 1: some recording failed; 2: bad pipeline or usage."""
    quiet = bool(ctx.obj and ctx.obj.get("quiet"))
    pipe = load_pipeline(pipeline, overrides=overrides, inputs=inputs or None, output=output)
    result = run_batch(pipe, jobs=jobs, resume=resume, quiet=quiet)
    if not result.entries and not result.skipped_resume:
        raise PipelineError(f"{pipeline}: key 'inputs': no recordings found")
    for entry in result.entries:
        line = f"{entry['status']:8s} {entry['recording']}: {entry['frames_read']} frames, {entry['detections']} detections, {entry['seconds']:.1f} s"
        if entry.get("frames_skipped"):
            line += f", {entry['frames_skipped']} skipped"
        if entry.get("partial_reason"):
            line += f" (partial: {entry['partial_reason']})"
        if entry.get("error"):
            line += f"\n         error: {entry['error']}"
        click.echo(line, err=entry["status"] == "failed")
    if result.skipped_resume:
        click.echo(f"resumed: {len(result.skipped_resume)} recording(s) already done, skipped")
    click.echo(f"output: {result.output} (manifest.json)")
    ctx.exit(result.exit_code)


@click.command()
@PIPELINE_ARG
@click.option("--set", "overrides", multiple=True, metavar="STAGE.KEY=VALUE", help="Override a parameter as `run` does.")
@click.option("--input", "inputs", multiple=True, metavar="PATH", help="Check these inputs instead of the pipeline's.")
def validate(pipeline, overrides, inputs):
    """Check PIPELINE without reading a frame: stages, parameters, that the inputs and every
    referenced file exist. Exit 0 when valid, 2 otherwise."""
    pipe = load_pipeline(pipeline, overrides=overrides, inputs=inputs or None)
    recordings = discover_recordings(pipe)
    bad = [r for r in recordings if r.error]
    if bad:
        raise PipelineError(bad[0].error)
    stages = ", ".join(f"{s.kind} {s.name}" for s in pipe.stages())
    click.echo(f"{pipeline}: ok: {len(recordings)} recording(s); stages: {stages}")
