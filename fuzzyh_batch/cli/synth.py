"""`fuzzyh-batch synth SCENARIO -o DIR`: render a scenario to footage with exact ground truth."""

from __future__ import annotations

import click

from fuzzyh_batch.runner.progress import progress_enabled, recording_bar
from fuzzyh_batch.synth.export import DEFAULT_FORMATS, DEFAULT_TOPIC, FORMATS, export, output_names
from fuzzyh_batch.synth.render import Renderer
from fuzzyh_batch.synth.scenario import load_scenario, shipped_scenarios


@click.command(
    epilog="Shipped scenarios: " + ", ".join(shipped_scenarios()) + ". Scenario files are described in docs/scenarios.md."
)
@click.argument("scenario")
@click.option("-o", "--output", "output", required=True, type=click.Path(file_okay=False), help="Output folder.")
@click.option("--duration", type=click.FloatRange(min=0, min_open=True), help="Replace the scenario's duration, seconds.")
@click.option("--seed", type=click.IntRange(min=0), help="Replace the scenario's random seed.")
@click.option(
    "--format",
    "formats",
    multiple=True,
    type=click.Choice(FORMATS),
    help="Write only these outputs (repeatable): video (MP4), mkv (lossless FFV1 video), mcap (ROS 2 bag), "
    "bag (ROS 1), truth (truth.csv and camera.csv), marks (marks.yaml), preview (first frame with rails, marks and boxes, PNG). "
    "Default: " + ", ".join(DEFAULT_FORMATS) + ".",
)
@click.option("--topic", default=DEFAULT_TOPIC, show_default=True, help="Image topic in the bags.")
@click.pass_context
def synth(ctx, scenario, output, duration, seed, formats, topic):
    """Render SCENARIO (a shipped scenario name or a scenario YAML file) into the folder given by
    -o: an MP4 video, a ROS 2 bag (MCAP) and a ROS 1 bag of sensor_msgs/Image, truth.csv (every
    person in every frame: distance, box, foot point, the frame's pitch offset), camera.csv (every
    frame: where the camera is along the track, its pitch offset), marks.yaml (rail marks for
    calibration; on a train, those of the camera as mounted, over a level straight track),
    a preview of the first frame with the truth drawn on it, and the scenario as rendered
    (scenario.yaml)."""
    scn = load_scenario(scenario)
    changes = {k: v for k, v in (("duration_s", duration), ("seed", seed)) if v is not None}
    if changes:
        scn = scn.with_overrides(**changes)
    renderer = Renderer(scn)
    formats = formats or FORMATS
    # the same progress bar as `run`: silent with -q or when stderr is not a terminal
    show = progress_enabled(bool(ctx.obj and ctx.obj.get("quiet")))
    with recording_bar(scn.name, renderer.frame_count, show) as bar:
        paths = export(renderer, output, formats, topic=topic, progress=bar.update)
    names = output_names(scn.name)
    click.echo(f"{scn.name}: {renderer.frame_count} frames {renderer.width}x{renderer.height} at {renderer.fps:g} fps -> {output}")
    for fmt in formats:
        click.echo(f"  {names[fmt]}")
    if "camera" in paths:
        click.echo(f"  {paths['camera'].name}")
    click.echo(f"  {paths['scenario'].name}")
