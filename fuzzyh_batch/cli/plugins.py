"""`fuzzyh-batch plugins`: every stage of every kind, with its parameters."""

from __future__ import annotations

import json

import click

from fuzzyh_batch.params import describe_params
from fuzzyh_batch.plugins.manager import KIND_TITLES, KINDS, get_registry


def registry_listing() -> list[dict]:
    registry = get_registry()
    out = []
    for kind in KINDS:
        for spec in registry.stages(kind):
            out.append(
                {
                    "kind": kind,
                    "name": spec.name,
                    "plugin": spec.plugin,
                    "description": spec.description,
                    "parameters": describe_params(spec.params),
                }
            )
    return out


@click.command()
@click.option("--json", "as_json", is_flag=True, help="Machine-readable listing.")
@click.option("--kind", type=click.Choice(list(KINDS)), help="Only stages of this kind.")
def plugins(as_json, kind):
    """List every registered stage: kind, name, plugin, description, and each parameter's
    type, default and description."""
    listing = [s for s in registry_listing() if kind is None or s["kind"] == kind]
    if as_json:
        click.echo(json.dumps(listing, indent=2))
        return
    current = None
    for stage in listing:
        if stage["kind"] != current:
            current = stage["kind"]
            click.secho(f"\n{KIND_TITLES[current]} ({current}):", bold=True)
        click.echo(f"  {stage['name']}  - {stage['description']}  [plugin: {stage['plugin']}]")
        for p in stage["parameters"]:
            default = "required" if p["required"] else f"default {json.dumps(p['default'])}"
            click.echo(f"      {p['name']} ({p['type']}, {default}): {p['description']}")
