"""The plugin manager: built-in stages arrive through the entry point group like any plugin's;
a name registered twice is an error naming both plugins."""

from __future__ import annotations

import pytest

from fuzzyh_batch import hookimpl
from fuzzyh_batch.errors import PipelineError, PluginError
from fuzzyh_batch.params import StageParams
from fuzzyh_batch.plugins import collect_registry, get_plugin_manager, get_registry


class Nothing:
    def __init__(self, params):
        self.params = params


class CsvAgain:
    """A third-party plugin that wants the name of a built-in writer."""

    @hookimpl
    def register_writers(self, register):
        register("csv", Nothing, description="another csv")


def test_built_in_stages_come_from_the_entry_point_group():
    pm = get_plugin_manager()
    dists = {dist.metadata["name"] for _plugin, dist in pm.list_plugin_distinfo()}
    assert "fuzzyh-batch" in dists
    registry = collect_registry(pm)
    assert "video" in registry.names("reader") and "csv" in registry.names("writer")
    assert registry.get("writer", "csv").plugin == "fuzzyh-batch:writers"


def test_the_same_name_twice_is_an_error_naming_both_plugins():
    with pytest.raises(PluginError) as info:
        get_registry(extra_plugins=[CsvAgain()])
    message = str(info.value)
    assert "'csv'" in message and "fuzzyh-batch:writers" in message and "CsvAgain" in message


def test_unknown_stage_lists_the_registered_names():
    with pytest.raises(PipelineError, match=r"unknown writer stage 'nope'; registered writers: .*csv"):
        get_registry().get("writer", "nope")


def test_params_must_be_a_stage_params_model():
    class BadParams:  # not a StageParams
        pass

    class Bad:
        @hookimpl
        def register_detectors(self, register):
            register("bad", Nothing, description="x", params=BadParams)

    with pytest.raises(PluginError, match="must subclass fuzzyh_batch.params.StageParams"):
        get_registry(extra_plugins=[Bad()])


def test_a_plugin_object_registers_stages_with_their_parameter_model():
    class P(StageParams):
        gain: float = 2.0

    class Mine:
        @hookimpl
        def register_detectors(self, register):
            register("mine", Nothing, description="Mine.\nMore text.", params=P)

    spec = get_registry(extra_plugins=[Mine()]).get("detector", "mine")
    assert spec.description == "Mine." and spec.params is P
    assert spec.build(P(gain=3)).params.gain == 3
