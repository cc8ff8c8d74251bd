"""`fuzzyh-batch calibrate` (rail marks in, calibration file out) and `calibrate-footage`
(frames of people standing at known distances in, rail marks out)."""

from __future__ import annotations

from pathlib import Path

import click
import numpy as np

from fuzzyh_batch.calibration import Calibration, calibrate as compute_calibration, load_marks
from fuzzyh_batch.calibration.calibration import TRACK_SHAPES
from fuzzyh_batch.errors import FuzzyhError


def mark_errors(cal: Calibration) -> list[dict]:
    """For every matrix and every mark: the distance the matrix gives for the mark's centre
    point (midpoint of its left and right rail points) and the error."""
    marks = cal.ideal_marks().sorted().marks  # where the matrices see them (undistorted)
    centres = np.array([[(k.left[0] + k.right[0]) / 2, (k.left[1] + k.right[1]) / 2] for k in marks])
    truth = np.array([k.distance_m for k in marks])
    rows = []
    for m in cal.matrices.values():
        est = m.distance(centres)
        for d, e, inside in zip(truth, est, m.in_range(truth)):
            rows.append({"matrix": m.name, "mark_m": d, "estimate_m": e, "error_m": e - d, "in_range": bool(inside)})
    return rows


def format_report(cal: Calibration) -> list[str]:
    rows = mark_errors(cal)
    lines = [f"{'matrix':<12} {'mark_m':>8} {'estimate_m':>11} {'error_m':>9} {'error_%':>8}"]
    for r in rows:
        # round() + 0.0 turns a rounded -0.0 into 0.0: no "-0.000" in the table.
        est = "nan" if np.isnan(r["estimate_m"]) else f"{r['estimate_m']:.3f}"
        err = "nan" if np.isnan(r["error_m"]) else f"{round(r['error_m'], 3) + 0.0:+.3f}"
        pct = "nan" if np.isnan(r["error_m"]) else f"{round(100 * r['error_m'] / r['mark_m'], 3) + 0.0:+.3f}"
        note = "" if r["in_range"] else "  (outside its range)"
        lines.append(f"{r['matrix']:<12} {r['mark_m']:>8g} {est:>11} {err:>9} {pct:>8}{note}")
    lines.append("")
    for m in cal.matrices.values():
        errs = [abs(r["error_m"]) for r in rows if r["matrix"] == m.name and r["in_range"]]
        worst = max(errs) if errs else float("nan")
        v_near, v_far = m.rows
        lines.append(
            f"{m.name}: {m.method}, marks {', '.join(f'{d:g}' for d in m.marks_m)} m, rows {v_near:.1f}..{v_far:.1f}, "
            f"horizon v={float(m.horizon_v(cal.image_size[0] / 2)):.1f}, max |error| in range {worst:.3f} m"
        )
    return lines


def matrix_options(command):
    """The options that choose the matrices, shared by `calibrate` and `calibrate-camera`."""
    options = [
        click.option("-o", "--output", required=True, type=click.Path(dir_okay=False, path_type=Path), help="Calibration file to write (YAML)."),
        click.option("--full-range", nargs=2, type=float, default=None, metavar="NEAR FAR",
                     help="Range of the full-range matrix, metres (default 400 950 if marked there, else nearest to farthest mark)."),
        click.option("--range", "ranges", nargs=2, type=float, multiple=True, metavar="NEAR FAR",
                     help="A range matrix, metres; repeat for several (default the paper's five: 400-600 ... 800-950, if marked)."),
        click.option("--consecutive", is_flag=True, help="Also fit a matrix for every pair of consecutive marks."),
        click.option("--method", type=click.Choice(["ends", "lstsq"]), default="ends", show_default=True,
                     help="ends: the four rail points at the two ends of each range (the paper's way); "
                          "lstsq: least squares over every mark inside the range."),
    ]  # fmt: skip
    for option in reversed(options):
        command = option(command)
    return command


track_option = click.option(
    "--track", type=click.Choice(TRACK_SHAPES), default="auto", show_default=True, metavar="SHAPE",
    help="auto, straight or curved. straight: the marks are points of a straight track (the paper's way); "
         "curved: fit a centre line (straight, then an arc) jointly with the ground plane, distances along it; "
         "auto: curved where the marks' centre points leave a straight image line by more than 1 px.",
)  # fmt: skip


def _write(cal: Calibration, output: Path) -> None:
    if cal.centreline is not None:
        c = cal.centreline
        click.echo(
            f"curved track: straight to {c.start_m:.1f} m, then radius {c.radius_m:.1f} m "
            f"({'right' if c.radius_m > 0 else 'left'}-hand); marks fitted to {c.rms_px:.3f} px RMS"
        )
    for line in format_report(cal):
        click.echo(line)
    cal.save(output)
    click.echo(f"wrote {output} ({len(cal.matrices)} matrices: {', '.join(cal.matrices)})")


@click.command()
@click.argument("marks_file", metavar="MARKS", type=click.Path(dir_okay=False, path_type=Path))
@matrix_options
@track_option
def calibrate(marks_file: Path, output: Path, full_range, ranges, consecutive: bool, method: str, track: str):
    """Compute the named homography matrices from a rail marks file and write a calibration
    file. Prints, for every matrix and every mark, the distance the matrix gives and its error."""
    marks = load_marks(marks_file)
    cal = compute_calibration(
        marks,
        full_range=tuple(full_range) if full_range else None,
        ranges=[tuple(r) for r in ranges] if ranges else None,
        method=method,
        consecutive=consecutive,
        source=marks_file,
        track=track,
    )
    _write(cal, output)


@click.command("calibrate-camera")
@click.argument("camera_file", metavar="[CAMERA]", required=False, type=click.Path(dir_okay=False, path_type=Path))
@click.option("--openlabel", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Take the camera from this OpenLABEL file (e.g. OSDaR23's labels JSON) instead of a CAMERA file.")
@click.option("--stream", default=None, help="The OpenLABEL camera stream, e.g. ir_center (default: the file's only camera stream).")
@click.option("--mounting", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="YAML file with the mounting (height_m, pitch_deg, roll_deg, yaw_deg, lateral_m), e.g. for a CameraInfo CAMERA.")
@click.option("--height-m", type=float, default=None, help="Height of the optical centre above the rail plane, metres.")
@click.option("--pitch-deg", type=float, default=None, help="Downward tilt of the optical axis, degrees (+ = looking down).")
@click.option("--roll-deg", type=float, default=None, help="Rotation about the optical axis, degrees (+ = clockwise as seen from behind).")
@click.option("--yaw-deg", type=float, default=None, help="Turn of the optical axis from the track direction, degrees (+ = right).")
@click.option("--lateral-m", type=float, default=None, help="Offset of the camera from the track centre line, metres (+ = right).")
@click.option("--gauge", type=float, default=1.435, show_default=True, help="Track gauge, metres.")
@click.option("--distance", "distances", type=float, multiple=True, metavar="METRES",
              help="Distance of a synthesised rail mark; repeat for several (default every 50 m from 50 to 1000 m; those out of view are left out).")
@matrix_options
def calibrate_camera(camera_file: Path | None, openlabel: Path | None, stream: str | None, mounting: Path | None, height_m, pitch_deg,
                     roll_deg, yaw_deg, lateral_m, gauge: float, distances, output: Path, full_range, ranges, consecutive: bool,
                     method: str):
    """Compute the calibration from a camera model instead of surveyed marks: a CAMERA file
    (image_size, fx, fy, cx, cy, k1 k2 p1 p2 k3, height_m, pitch_deg, roll_deg, yaw_deg,
    lateral_m), a ROS CameraInfo YAML plus the mounting, or an OpenLABEL stream (--openlabel FILE
    --stream NAME). Rail marks are synthesised on a straight level track, the named matrices
    fitted to them as `calibrate` does, and the camera model is kept in the calibration file
    (pinhole-height takes its fy; foot points are undistorted before the matrices)."""
    from fuzzyh_batch.calibration.camera import CameraModel
    from fuzzyh_batch.calibration.camera_files import MOUNTING_HINT, load_camera, load_mounting
    from fuzzyh_batch.calibration.from_camera import calibrate_camera as from_camera
    from fuzzyh_batch.calibration.marks import validate_mapping
    from fuzzyh_batch.errors import CalibrationError

    if (camera_file is None) == (openlabel is None):
        raise click.UsageError("give either a CAMERA file or --openlabel FILE (with --stream NAME)")
    if stream is not None and openlabel is None:
        raise click.UsageError("--stream names a stream of the --openlabel file")
    mount = load_mounting(mounting) if mounting is not None else {}
    given = {"height_m": height_m, "pitch_deg": pitch_deg, "roll_deg": roll_deg, "yaw_deg": yaw_deg, "lateral_m": lateral_m}
    mount.update({k: v for k, v in given.items() if v is not None})
    if openlabel is not None:
        from fuzzyh_batch.labels.openlabel import camera_stream, load_scene, stream_camera_keys

        name = camera_stream(load_scene(openlabel), stream, openlabel)[0]
        source = f"{openlabel} (stream {name})"
        keys = stream_camera_keys(openlabel, name)
        if "height_m" not in keys and "height_m" not in mount:
            raise CalibrationError(f"{source}: height_m: the stream has no extrinsics (pose_wrt_parent); {MOUNTING_HINT}")
        camera = validate_mapping({**keys, **mount}, CameraModel, source)
    else:
        source = str(camera_file)
        camera = load_camera(camera_file, mount)
    cal = from_camera(
        camera, source=source, distances=distances or None, gauge_m=gauge,
        full_range=tuple(full_range) if full_range else None, ranges=[tuple(r) for r in ranges] if ranges else None,
        method=method, consecutive=consecutive,
    )  # fmt: skip
    (fx, fy), (cx, cy) = camera.focal, camera.principal_point
    click.echo(
        f"camera from {source}: {camera.image_size[0]}x{camera.image_size[1]}, fx {fx:g}, fy {fy:g}, c ({cx:g}, {cy:g}), "
        f"{'distortion ' + ' '.join(f'{c:g}' for c in camera.dist_coeffs) if camera.distorted else 'no distortion'}; "
        f"{camera.height_m:g} m above the rails, pitch {camera.pitch_deg:.3f}, roll {camera.roll_deg:.3f}, yaw {camera.yaw_deg:.3f} deg, "
        f"lateral {camera.lateral_m:g} m; horizon at row {float(camera.horizon_v(cx)):.1f}"
    )
    _write(cal, output)


@click.command("calibrate-footage")
@click.argument("pipeline", type=click.Path(dir_okay=False, path_type=Path))
@click.argument("points_file", metavar="POINTS", type=click.Path(dir_okay=False, path_type=Path))
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False, path_type=Path), help="Rail marks file to write (YAML).")
@click.option("--input", "inputs", multiple=True, metavar="PATH", help="The recording; replaces the pipeline's inputs.")
@click.option("--set", "overrides", multiple=True, metavar="STAGE.KEY=VALUE", help="Override a stage parameter, as `run` does (repeatable).")
@click.option("--label", default="person", show_default=True, help="Label of the people standing at the marks ('' = any label).")
@click.option("--gauge", type=float, default=None, help="Track gauge in metres (default: the rail finder's).")
@click.option("--clearance", type=float, default=0.0, show_default=True,
              help="A person counts when the foot point is between the rails widened by this much each side, metres.")
@click.option("--extend-rails", is_flag=True,
              help="Continue the rails as straight lines beyond the farthest row the rail finder reached (straight track only).")
@click.option("--calibration", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Also compute a calibration file from the marks (default matrices, as `calibrate` does).")
@track_option
def calibrate_footage(pipeline: Path, points_file: Path, output: Path, inputs, overrides, label: str, gauge, clearance: float,
                      extend_rails: bool, calibration, track: str):
    """Turn frames where people stand on the track at known distances into a rail marks file.

    POINTS lists (frame, distance_m) pairs, YAML or CSV. The PIPELINE's reader opens the one
    recording, its rail finder finds the rails and its detector the people; the rails at each
    person's foot row become the rail mark at that distance."""
    from fuzzyh_batch.calibration.footage import load_stand_points, marks_from_frames
    from fuzzyh_batch.errors import PipelineError
    from fuzzyh_batch.pipeline import load_pipeline
    from fuzzyh_batch.runner import discover_recordings

    points = load_stand_points(points_file)
    # The estimators' calibration files may not exist yet: that is what this command is for.
    pipe = load_pipeline(pipeline, overrides=overrides, inputs=inputs or None, check_files=False)
    if pipe.rails is None:
        raise PipelineError(f"{pipeline}: key 'rails': calibrating from footage needs a rail finder")
    recordings = [r for r in discover_recordings(pipe) if r.path is not None or r.error]
    errors = [r.error for r in recordings if r.error]
    if errors:
        raise PipelineError(errors[0])
    if len(recordings) != 1:
        raise PipelineError(f"{pipeline}: found {len(recordings)} recordings; name the one to use with --input")
    source = pipe.reader.build().open(recordings[0].path)
    try:
        marks, found = marks_from_frames(
            source, points, pipe.detector.build(), pipe.rails.build(), label=label or None, gauge_m=gauge,
            clearance_m=clearance, extend_rails=extend_rails,
        )
    except FuzzyhError as exc:
        raise type(exc)(f"{recordings[0].path}: {exc}") from None
    finally:
        source.close()
    click.echo(f"{'frame':>6} {'distance_m':>10} {'foot_u':>8} {'foot_v':>8} {'left_u':>8} {'right_u':>8} {'gauge_px':>8} {'score':>6}")
    for m in found:
        click.echo(
            f"{m.frame:>6} {m.distance_m:>10g} {m.foot[0]:>8.2f} {m.foot[1]:>8.2f} {m.left[0]:>8.2f} {m.right[0]:>8.2f} "
            f"{m.right[0] - m.left[0]:>8.2f} {m.score:>6.2f}"
        )
    marks.save(output)
    click.echo(f"wrote {output} ({len(marks.marks)} marks at {', '.join(f'{d:g}' for d in marks.distances)} m)")
    if calibration is not None:
        _write(compute_calibration(marks, source=output, track=track), calibration)
