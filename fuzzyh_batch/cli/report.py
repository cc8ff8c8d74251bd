"""`fuzzyh-batch report`: accuracy and agreement of the estimators over a run."""

from __future__ import annotations

from pathlib import Path

import click

from fuzzyh_batch.report.build import ReportConfig, make_report, parse_bands, write_report
from fuzzyh_batch.report.matching import MatchConfig
from fuzzyh_batch.report.metrics import DEFAULT_BANDS
from fuzzyh_batch.report.render import terminal


@click.command()
@click.argument("run_dir", metavar="RUN_DIR", type=click.Path(path_type=Path))
@click.option("--truth", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Ground truth CSV (recording,frame,timestamp_s,object,distance_m,lateral_m,x1,y1,x2,y2,foot_u,foot_v), "
                   "e.g. the scenario generator's truth.csv, or an OpenLABEL JSON file (OSDaR23): the 2D boxes of --stream, "
                   "distances from the objects' 3D cuboids. Without it: distributions and disagreement only.")
@click.option("--stream", default=None, help="OpenLABEL truth: the camera stream the run saw, e.g. ir_center (default: the only one).")
@click.option("--truth-label", "truth_labels", multiple=True, default=("person",), show_default=True,
              help="OpenLABEL truth: object types to score; repeat for several, '*' for every type.")
@click.option("--truth-recording", default=None,
              help="OpenLABEL truth: the run's recording the file labels (default: the run's only recording).")
@click.option("-o", "--output", required=True, type=click.Path(file_okay=False, path_type=Path),
              help="Folder for report.md, its PNG plots, metrics.json and the review page index.html.")
@click.option("--bands", default=",".join(f"{b:g}" for b in DEFAULT_BANDS), show_default=True,
              help="Edges of the distance bands, metres, comma-separated.")
@click.option("--iou", "iou_threshold", type=click.FloatRange(0, 1, min_open=True), default=MatchConfig.iou_threshold,
              show_default=True, help="Minimum IoU for a detection to match a true object.")
@click.option("--tiny-box", "tiny_box_px", type=click.FloatRange(0), default=MatchConfig.tiny_box_px, show_default=True,
              help="Boxes shorter than this (pixels) may also match by foot point.")
@click.option("--foot-tolerance", "foot_tolerance_px", type=click.FloatRange(0), default=MatchConfig.foot_tolerance_px,
              show_default=True, help="Foot-point match distance for tiny boxes, pixels (at least half the true box height).")
@click.option("--page/--no-page", default=True, show_default=True,
              help="Write the review page index.html (crops of every track or detection cluster, timelines, charts).")
@click.option("--mcap-url", default=None, metavar="URL",
              help="Where the run's MCAP files can be fetched over HTTP(S) (e.g. the run folder on a web server): "
                   "the review page then links every crop's time to Foxglove opening that file there.")
def report(run_dir: Path, truth: Path | None, stream: str | None, truth_labels, truth_recording: str | None, output: Path,
           bands: str, iou_threshold: float, tiny_box_px: float, foot_tolerance_px: float, page: bool, mcap_url: str | None):
    """Compare the estimators over a run: with --truth, detection recall/precision and distance
    errors (MAE, RMSE, bias, max/min, in metres and per cent) overall and per distance band;
    always, the distribution of each estimator's distances and how much they disagree. Prints the
    main tables and writes REPORT_DIR/report.md with plots, and the review page
    REPORT_DIR/index.html: one self-contained file to open in a browser, with a card per track
    (crops at first sight, closest approach and largest disagreement) and interactive charts."""
    config = ReportConfig(
        parse_bands(bands), MatchConfig(iou_threshold, tiny_box_px, foot_tolerance_px), truth_stream=stream,
        truth_labels=None if "*" in truth_labels else tuple(truth_labels), truth_recording=truth_recording,
    )  # fmt: skip
    result = make_report(run_dir, truth, config)
    if not page:
        path = write_report(result, output)
        click.echo(terminal(result))
        click.echo(f"\nreport: {path}")
        return
    from fuzzyh_batch.report.page import PageConfig, write_page_alongside

    path, written = write_page_alongside(result, output, lambda: write_report(result, output), PageConfig(mcap_url=mcap_url))
    click.echo(terminal(result))
    click.echo(f"\nreport: {path}")
    for note in written.notes:
        click.echo(f"note: {note}", err=True)
    click.echo(f"review page: {written.path}  ({written.cards} cards)")
