"""Plugin manager and stage registry."""

from fuzzyh_batch.plugins.manager import (
    KINDS,
    Registry,
    StageSpec,
    collect_registry,
    get_plugin_manager,
    get_registry,
)

__all__ = ["KINDS", "Registry", "StageSpec", "collect_registry", "get_plugin_manager", "get_registry"]
