"""The plugin manager and the stage registry built from it."""

from __future__ import annotations

import importlib
import os
from dataclasses import dataclass
from typing import Any, Callable, Iterable

import pluggy

from fuzzyh_batch import hookspecs
from fuzzyh_batch.errors import PluginError, PipelineError
from fuzzyh_batch.params import NoParams, StageParams

# Stage kind -> the hook that registers stages of that kind.
KINDS: dict[str, str] = {
    "reader": "register_readers",
    "detector": "register_detectors",
    "rails": "register_rail_finders",
    "estimator": "register_estimators",
    "tracker": "register_trackers",
    "writer": "register_writers",
}

KIND_TITLES = {
    "reader": "readers",
    "detector": "detectors",
    "rails": "rail finders",
    "estimator": "estimators",
    "tracker": "trackers",
    "writer": "writers",
}


@dataclass(frozen=True)
class StageSpec:
    """A registered stage: how to build it and what it accepts."""

    kind: str
    name: str
    factory: Callable[[StageParams], Any]
    description: str
    params: type[StageParams]
    plugin: str

    def build(self, params: StageParams) -> Any:
        return self.factory(params)


class Registry:
    """Every stage of every kind, by name. Built once per plugin manager."""

    def __init__(self, specs: Iterable[StageSpec] = ()):
        self._by_kind: dict[str, dict[str, StageSpec]] = {k: {} for k in KINDS}
        for spec in specs:
            self.add(spec)

    def add(self, spec: StageSpec) -> None:
        if spec.kind not in self._by_kind:
            raise PluginError(f"unknown stage kind {spec.kind!r}")
        existing = self._by_kind[spec.kind].get(spec.name)
        if existing is not None:
            raise PluginError(
                f"{spec.kind} stage {spec.name!r} is registered twice: by plugin {existing.plugin!r} "
                f"and by plugin {spec.plugin!r}"
            )
        self._by_kind[spec.kind][spec.name] = spec

    def names(self, kind: str) -> list[str]:
        return sorted(self._by_kind[kind])

    def stages(self, kind: str) -> list[StageSpec]:
        return [self._by_kind[kind][n] for n in self.names(kind)]

    def get(self, kind: str, name: str) -> StageSpec:
        try:
            return self._by_kind[kind][name]
        except KeyError:
            known = ", ".join(self.names(kind)) or "(none)"
            raise PipelineError(f"unknown {kind} stage {name!r}; registered {KIND_TITLES[kind]}: {known}") from None


PLUGINS_ENV = "FUZZYH_BATCH_PLUGINS"


def _plugin_name(pm: pluggy.PluginManager, plugin: object, dists: dict[int, str]) -> str:
    """``distribution:entry point`` for installed plugins, else the registered name."""
    name = pm.get_name(plugin)
    if not name or name == str(id(plugin)):  # registered without a name: say what it is
        name = getattr(plugin, "__name__", None) or f"{type(plugin).__module__}.{type(plugin).__qualname__}"
    dist = dists.get(id(plugin))
    return f"{dist}:{name}" if dist else name


def collect_registry(pm: pluggy.PluginManager) -> Registry:
    """Ask every plugin to register its stages, remembering which plugin gave which."""
    registry = Registry()
    dists = {id(plugin): dist.metadata["name"] for plugin, dist in pm.list_plugin_distinfo()}
    for kind, hook_name in KINDS.items():
        hook = getattr(pm.hook, hook_name)
        for impl in hook.get_hookimpls():
            plugin_name = _plugin_name(pm, impl.plugin, dists)

            def register(
                name: str,
                factory: Callable[[StageParams], Any],
                *,
                description: str,
                params: type[StageParams] = NoParams,
                _kind: str = kind,
                _plugin: str = plugin_name,
            ) -> None:
                if not isinstance(name, str) or not name:
                    raise PluginError(f"plugin {_plugin!r} registered a {_kind} with an invalid name {name!r}")
                if not (isinstance(params, type) and issubclass(params, StageParams)):
                    raise PluginError(
                        f"plugin {_plugin!r}: {_kind} {name!r} params must subclass fuzzyh_batch.params.StageParams"
                    )
                registry.add(StageSpec(_kind, name, factory, description.strip().splitlines()[0], params, _plugin))

            impl.function(register=register)
    return registry


def get_plugin_manager(*, load_entry_points: bool = True, extra_plugins: Iterable[object] = ()) -> pluggy.PluginManager:
    """A plugin manager with the hookspecs, every plugin installed under the entry point group
    ``fuzzyh_batch`` (the built-in stages among them), the modules named in the environment
    variable ``FUZZYH_BATCH_PLUGINS`` (comma-separated, importable; for trying a plugin without
    installing it) and any ``extra_plugins``."""
    pm = pluggy.PluginManager(hookspecs.PROJECT)
    pm.add_hookspecs(hookspecs)
    if load_entry_points:
        pm.load_setuptools_entrypoints(hookspecs.PROJECT)
    for module_name in filter(None, (m.strip() for m in os.environ.get(PLUGINS_ENV, "").split(","))):
        try:
            module = importlib.import_module(module_name)
        except ImportError as exc:
            raise PluginError(f"{PLUGINS_ENV}: cannot import plugin module {module_name!r}: {exc}") from None
        if not pm.is_registered(module):
            pm.register(module, name=module_name)
    for plugin in extra_plugins:
        if not pm.is_registered(plugin):
            pm.register(plugin)
    return pm


_default_registry: Registry | None = None


def clear_registry_cache() -> None:
    """Forget the cached registry (after installing a plugin or changing FUZZYH_BATCH_PLUGINS)."""
    global _default_registry
    _default_registry = None


def get_registry(extra_plugins: Iterable[object] = ()) -> Registry:
    """The registry of every installed plugin (cached unless extra plugins are given)."""
    global _default_registry
    extra_plugins = list(extra_plugins)
    if extra_plugins:
        return collect_registry(get_plugin_manager(extra_plugins=extra_plugins))
    if _default_registry is None:
        _default_registry = collect_registry(get_plugin_manager())
    return _default_registry
