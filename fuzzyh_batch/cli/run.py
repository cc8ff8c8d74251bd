"""`fuzzyh-batch run` and `fuzzyh-batch validate`."""

from __future__ import annotations

import click

from fuzzyh_batch.errors import PipelineError
from fuzzyh_batch.pipeline import load_pipeline
from fuzzyh_batch.runner import discover_recordings, make_executor, run_batch
from fuzzyh_batch.runner.executors import EXECUTORS
from fuzzyh_batch.runner.frame_loop import DEFAULT_LOOP, LOOPS

PIPELINE_ARG = click.argument("pipeline", type=click.Path(dir_okay=False, path_type=str))


@click.command()
@PIPELINE_ARG
@click.option("--input", "inputs", multiple=True, metavar="PATH", help="Recording, folder or glob; replaces the pipeline's inputs (repeatable).")
@click.option("--output", "output", metavar="DIR", help="Output folder; replaces the pipeline's output.")
@click.option("--set", "overrides", multiple=True, metavar="STAGE.KEY=VALUE", help="Override a parameter, e.g. detector.threshold=5 or fuzzyh.calibration=c.yaml (repeatable).")
@click.option("--jobs", "-j", default=1, show_default=True, type=click.IntRange(1, 64),
              help="Recordings processed in parallel processes (with --executor dask and no --scheduler: local Dask workers).")
@click.option("--resume", is_flag=True, help="Skip recordings already done (status ok) with the same effective pipeline.")
@click.option("--executor", type=click.Choice(EXECUTORS), default="local", show_default=True,
              help="Where recordings run: this machine, or a Dask cluster (pip install 'fuzzyh-batch[dask]'; docs/scale-out.md).")
@click.option("--scheduler", metavar="ADDRESS", default=None,
              help="Dask scheduler to send recordings to, e.g. tcp://HOST:8786 (default: a local cluster of --jobs workers).")
@click.option("--loop", "loop", type=click.Choice(LOOPS), default=DEFAULT_LOOP, show_default=True,
              help="Frame loop (same results in each): rails-process runs the rail finder in a process of its own beside the rest (Linux); "
                   "threaded decodes ahead and detects on threads of their own; plain runs one step at a time; "
                   "auto: rails-process with a rail finder in a process running no other thread, else threaded, or plain when the recordings running at once leave fewer than two cores each.")
@click.pass_context
def run(ctx, pipeline, inputs, output, overrides, jobs, resume, executor, scheduler, loop):
    """Run PIPELINE over its recordings: one CSV row per object per frame, every estimator side
    by side. Exit 0: all recordings ok; 1: some recording failed; 2: bad pipeline or usage."""
    quiet = bool(ctx.obj and ctx.obj.get("quiet"))
    runner = make_executor(executor, jobs=jobs, scheduler=scheduler, loop=loop)
    pipe = load_pipeline(pipeline, overrides=overrides, inputs=inputs or None, output=output)
    result = run_batch(pipe, executor=runner, resume=resume, quiet=quiet)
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
