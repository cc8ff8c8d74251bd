"""`fuzzyh-batch calibrate`: rail marks in, calibration file (named homographies) out."""

from __future__ import annotations

from pathlib import Path

import click
import numpy as np

from fuzzyh_batch.calibration import Calibration, calibrate as compute_calibration, load_marks


def mark_errors(cal: Calibration) -> list[dict]:
    """For every matrix and every mark: the distance the matrix gives for the mark's centre
    point (midpoint of its left and right rail points) and the error."""
    marks = cal.marks.sorted().marks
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
        est = "nan" if np.isnan(r["estimate_m"]) else f"{r['estimate_m']:.2f}"
        err = "nan" if np.isnan(r["error_m"]) else f"{r['error_m']:+.2f}"
        pct = "nan" if np.isnan(r["error_m"]) else f"{100 * r['error_m'] / r['mark_m']:+.2f}"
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


@click.command()
@click.argument("marks_file", metavar="MARKS", type=click.Path(dir_okay=False, path_type=Path))
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False, path_type=Path), help="Calibration file to write (YAML).")
@click.option("--full-range", nargs=2, type=float, default=None, metavar="NEAR FAR",
              help="Range of the full-range matrix, metres (default 400 950 if marked there, else nearest to farthest mark).")
@click.option("--range", "ranges", nargs=2, type=float, multiple=True, metavar="NEAR FAR",
              help="A range matrix, metres; repeat for several (default the paper's five: 400-600 ... 800-950, if marked).")
@click.option("--consecutive", is_flag=True, help="Also fit a matrix for every pair of consecutive marks.")
@click.option("--method", type=click.Choice(["ends", "lstsq"]), default="ends", show_default=True,
              help="ends: the four rail points at the two ends of each range (the paper's way); "
                   "lstsq: least squares over every mark inside the range.")
def calibrate(marks_file: Path, output: Path, full_range, ranges, consecutive: bool, method: str):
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
    )
    for line in format_report(cal):
        click.echo(line)
    cal.save(output)
    click.echo(f"wrote {output} ({len(cal.matrices)} matrices: {', '.join(cal.matrices)})")
