"""The `fuzzyh-batch` command: a click group whose subcommands load only when used.

Each subcommand lives in its own module of this package; add one line to ``COMMANDS``.
Errors derived from :class:`fuzzyh_batch.errors.FuzzyhError` print as one line (exit 2 unless
the command chooses otherwise); ``-v`` shows the traceback.
"""

from __future__ import annotations

import importlib
import sys

import click

from fuzzyh_batch import __version__
from fuzzyh_batch.errors import FuzzyhError

# name -> "module:attribute" of a click command
COMMANDS: dict[str, str] = {
    "run": "fuzzyh_batch.cli.run:run",
    "validate": "fuzzyh_batch.cli.run:validate",
    "plugins": "fuzzyh_batch.cli.plugins:plugins",
    "docs": "fuzzyh_batch.cli.docs:docs",
    "demo": "fuzzyh_batch.cli.demo:demo",
    "calibrate": "fuzzyh_batch.cli.calibrate:calibrate",
    "calibrate-footage": "fuzzyh_batch.cli.calibrate:calibrate_footage",
    "calibrate-camera": "fuzzyh_batch.cli.calibrate:calibrate_camera",
    "report": "fuzzyh_batch.cli.report:report",
    "synth": "fuzzyh_batch.cli.synth:synth",
}

EXIT_OK, EXIT_RECORDING_FAILED, EXIT_USAGE = 0, 1, 2


class LazyGroup(click.Group):
    def list_commands(self, ctx):
        return sorted(COMMANDS)

    def get_command(self, ctx, name):
        target = COMMANDS.get(name)
        if target is None:
            return None
        module_name, attr = target.split(":")
        return getattr(importlib.import_module(module_name), attr)

    def invoke(self, ctx):
        try:
            return super().invoke(ctx)
        except FuzzyhError as exc:
            if ctx.obj and ctx.obj.get("verbose"):
                raise
            click.echo(f"error: {exc}", err=True)
            ctx.exit(getattr(exc, "exit_code", EXIT_USAGE))


@click.group(cls=LazyGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="fuzzyh-batch")
@click.option("-v", "--verbose", is_flag=True, help="Show tracebacks and debug output.")
@click.option("-q", "--quiet", is_flag=True, help="No progress bars.")
@click.pass_context
def cli(ctx, verbose, quiet):
    """Offline batch analysis of recorded railway thermal-camera footage: find obstacles and
    rails, and estimate each obstacle's distance with several estimators side by side."""
    ctx.ensure_object(dict)
    ctx.obj["verbose"] = verbose
    ctx.obj["quiet"] = quiet


def main(argv=None):
    try:
        cli.main(args=argv, prog_name="fuzzyh-batch", standalone_mode=True)
    except KeyboardInterrupt:  # pragma: no cover - interactive
        click.echo("interrupted", err=True)
        sys.exit(130)


if __name__ == "__main__":  # pragma: no cover
    main()
