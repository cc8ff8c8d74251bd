"""Loading pipeline files: safe YAML, stage lookup, parameter validation, ``--set`` overrides.

Every problem is a :class:`PipelineError` whose message is one line naming the file, the stage
and the key at fault, e.g.::

    night.yaml: detector (hotspot): unknown key 'threshhold'; valid keys: threshold, ...
"""

from __future__ import annotations

import copy
import glob
from pathlib import Path
from typing import Any, Iterable, Sequence

import yaml
from pydantic import ValidationError

from fuzzyh_batch import yamlfile
from fuzzyh_batch.errors import PipelineError
from fuzzyh_batch.motion.pitch import MotionParams
from fuzzyh_batch.params import BASE_DIR_KEY, nested_model
from fuzzyh_batch.pipeline.model import (
    LIST_STAGE_KEYS,
    SINGLE_STAGE_KEYS,
    TOP_LEVEL_KEYS,
    Pipeline,
    StageConfig,
)
from fuzzyh_batch.plugins.manager import Registry, get_registry

DEFAULT_WRITERS = [{"use": "csv"}]
DEFAULT_OUTPUT = "out"
OPTIONAL_STAGES = {"rails", "tracker"}
EXTENSION_PREFIX = "x-"


def load_pipeline(
    path: str | Path,
    *,
    overrides: Sequence[str] = (),
    inputs: Sequence[str] | None = None,
    output: str | Path | None = None,
    registry: Registry | None = None,
    check_files: bool = True,
) -> Pipeline:
    """Read and validate a pipeline file.

    ``overrides`` are ``--set`` strings (``detector.threshold=5``, ``fuzzyh.calibration=c.yaml``,
    ``writers.csv.decimals=2``); ``inputs``/``output`` replace the file's (relative to the
    current directory, as command-line paths are).
    """
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise PipelineError(f"{path}: cannot read pipeline file: {exc.strerror or exc}") from None
    data = parse_yaml(text, str(path))
    data = apply_overrides(data, overrides, str(path))
    if inputs:
        data["inputs"] = [str(Path(p).absolute()) for p in inputs]
    if output is not None:
        data["output"] = str(Path(output).absolute())
    return build_pipeline(data, source=str(path), base_dir=path.parent.absolute(), registry=registry, check_files=check_files)


def parse_yaml(text: str, source: str) -> dict[str, Any]:
    try:
        data = yamlfile.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" (line {mark.line + 1}, column {mark.column + 1})" if mark is not None else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise PipelineError(f"{source}: not valid YAML{where}: {problem}") from None
    except (ValueError, TypeError, RecursionError) as exc:  # e.g. absurd numbers, deep nesting
        raise PipelineError(f"{source}: not valid YAML: {exc}") from None
    if data is None:
        raise PipelineError(f"{source}: the pipeline file is empty")
    if not isinstance(data, dict):
        raise PipelineError(f"{source}: a pipeline file is a mapping of keys ({', '.join(TOP_LEVEL_KEYS)}), not a {type(data).__name__}")
    return data


def build_pipeline(
    data: dict[str, Any],
    *,
    source: str,
    base_dir: Path,
    registry: Registry | None = None,
    check_files: bool = True,
) -> Pipeline:
    """Validate a parsed pipeline document against the registered stages."""
    registry = registry or get_registry()
    for key in data:
        # `x-...` keys are the file's own (e.g. a YAML anchor for a shared path), as in compose files
        if key not in TOP_LEVEL_KEYS and not str(key).startswith(EXTENSION_PREFIX):
            raise PipelineError(f"{source}: unknown key {_show(key)}; valid keys: {', '.join(TOP_LEVEL_KEYS)} (or x-NAME)")

    name = data.get("name", Path(source).stem)
    if not isinstance(name, str) or not name.strip():
        raise PipelineError(f"{source}: key 'name' must be a non-empty string, not {_show(name)}")

    inputs = _inputs(data.get("inputs", []), source)
    context = {BASE_DIR_KEY: base_dir, "check_files": check_files}

    stages: dict[str, StageConfig | None] = {}
    for key, kind in SINGLE_STAGE_KEYS.items():
        if data.get(key) is None:
            if key in OPTIONAL_STAGES:
                stages[key] = None
                continue
            raise PipelineError(f"{source}: missing key {key!r}: the pipeline needs a {kind} stage, e.g. {key}: {{use: NAME}}")
        stages[key] = _stage(registry, kind, data[key], key, source, context)

    lists: dict[str, list[StageConfig]] = {}
    for key, kind in LIST_STAGE_KEYS.items():
        items = data.get(key)
        if items is None:
            items = copy.deepcopy(DEFAULT_WRITERS) if key == "writers" else []
        if not isinstance(items, list):
            raise PipelineError(f"{source}: key {key!r} must be a list of stages, not {_show(items)}")
        configs = [_stage(registry, kind, item, f"{key}[{i}]", source, context) for i, item in enumerate(items)]
        seen: dict[str, str] = {}
        for cfg in configs:
            if cfg.name in seen:
                raise PipelineError(
                    f"{source}: {cfg.where}: key 'name': {cfg.name!r} is already the name of {seen[cfg.name]}; "
                    f"{key} need unique names (set name: ...)"
                )
            seen[cfg.name] = cfg.where
        lists[key] = configs

    output = data.get("output", DEFAULT_OUTPUT)
    if not isinstance(output, (str, Path)) or not str(output).strip():
        raise PipelineError(f"{source}: key 'output' must be a folder path, not {_show(output)}")
    output_path = Path(output).expanduser()
    if not output_path.is_absolute():
        output_path = base_dir / output_path

    motion = _motion(data.get("motion"), stages["rails"], lists["estimators"], source, context)
    resolved_inputs = tuple(_resolve_input(p, base_dir) for p in inputs)
    pipeline = Pipeline(
        name=name,
        source=source,
        base_dir=base_dir,
        inputs=resolved_inputs,
        reader=stages["reader"],
        detector=stages["detector"],
        rails=stages["rails"],
        estimators=tuple(lists["estimators"]),
        writers=tuple(lists["writers"]),
        output=output_path,
        motion=motion,
        raw=data,
        tracker=stages["tracker"],
    )
    if check_files:
        for raw_input, resolved in zip(inputs, resolved_inputs):
            if _is_glob(raw_input):
                if not glob.glob(resolved, recursive=True):
                    raise PipelineError(f"{source}: key 'inputs': no file matches {raw_input!r} (looked in {base_dir})")
            elif not Path(resolved).exists():
                raise PipelineError(f"{source}: key 'inputs': input not found: {raw_input!r} ({resolved})")
    return pipeline


def build_stage(
    kind: str,
    item: Any,
    *,
    where: str,
    source: str,
    base_dir: Path,
    registry: Registry | None = None,
    check_files: bool = True,
) -> StageConfig:
    """One stage from its mapping in a pipeline document (``{use: NAME, ...parameters}``),
    validated as :func:`build_pipeline` validates it; e.g. the reader of a run's effective
    pipeline, to read a recording again."""
    context = {BASE_DIR_KEY: base_dir, "check_files": check_files}
    return _stage(registry or get_registry(), kind, item, where, source, context)


def _inputs(value: Any, source: str) -> list[str]:
    if isinstance(value, (str, Path)):
        value = [value]
    if not isinstance(value, list) or not all(isinstance(v, (str, Path)) and str(v).strip() for v in value):
        raise PipelineError(f"{source}: key 'inputs' must be a list of files, folders or globs, not {_show(value)}")
    return [str(v) for v in value]


def _is_glob(text: str) -> bool:
    return any(c in text for c in "*?[")


def _resolve_input(text: str, base_dir: Path) -> str:
    path = Path(text).expanduser()
    return str(path if path.is_absolute() else base_dir / path)


def _motion(item: Any, rails: StageConfig | None, estimators: list[StageConfig], source: str, context: dict) -> MotionParams:
    """The ``motion:`` section, its calibration defaulting to the rail finder's, else to the
    first estimator's that compensates for the pitch."""
    if item is None:
        item = {}
    if not isinstance(item, dict):
        raise PipelineError(f"{source}: key 'motion' must be a mapping of its parameters, not {_show(item)}")
    try:
        motion = MotionParams.model_validate(item, context=context)
    except ValidationError as exc:
        raise PipelineError(f"{source}: motion: {_explain(exc, MotionParams)}") from None
    if motion.pitch == "rails" and motion.calibration is None:
        candidates = ([rails] if rails is not None else []) + [e for e in estimators if getattr(e.params, "compensate", None) == "rails"]
        found = next((c.params.calibration for c in candidates if getattr(c.params, "calibration", None) is not None), None)
        if found is not None:
            motion = motion.model_copy(update={"calibration": found})
    return motion


def _stage(registry: Registry, kind: str, item: Any, where: str, source: str, context: dict) -> StageConfig:
    if isinstance(item, str):  # shorthand: `detector: hotspot`
        item = {"use": item}
    if not isinstance(item, dict):
        raise PipelineError(f"{source}: {where}: a stage is a mapping with 'use: NAME' and its parameters, not {_show(item)}")
    use = item.get("use")
    if not isinstance(use, str) or not use:
        raise PipelineError(f"{source}: {where}: key 'use' must name a registered {kind} ({', '.join(registry.names(kind)) or 'none'})")
    try:
        spec = registry.get(kind, use)
    except PipelineError as exc:
        raise PipelineError(f"{source}: {where}: key 'use': {exc}") from None
    name = item.get("name", use)
    if not isinstance(name, str) or not name.strip():
        raise PipelineError(f"{source}: {where} ({use}): key 'name' must be a non-empty string, not {_show(name)}")
    label = f"{where} ({use})" if name == use else f"{where} ({use} {name!r})"
    params = {k: v for k, v in item.items() if k not in ("use", "name")}
    try:
        model = spec.params.model_validate(params, context=context)
    except ValidationError as exc:
        raise PipelineError(f"{source}: {label}: {_explain(exc, spec.params)}") from None
    except (ValueError, TypeError, OSError) as exc:  # raised by a model's own checks outside pydantic's wrapping
        raise PipelineError(f"{source}: {label}: {exc}") from None
    return StageConfig(kind=kind, use=use, name=name, spec=spec, params=model, where=label)


def _explain(exc: ValidationError, model) -> str:
    """pydantic's first error as one line naming the key and the value."""
    err = exc.errors(include_url=False)[0]
    loc = ".".join(str(p) for p in err["loc"])
    msg = err["msg"]
    if msg.startswith("Value error, "):
        msg = msg[len("Value error, "):]
    if msg.startswith("Assertion failed, "):
        msg = msg[len("Assertion failed, "):]
    typ = err["type"]
    if typ == "extra_forbidden":
        valid = _valid_keys(model, err["loc"][:-1])
        return f"unknown key {loc!r}; valid keys: {', '.join(valid) or '(none)'}"
    if typ == "missing":
        return f"missing required key {loc!r}"
    if not loc:
        return msg.splitlines()[0]
    return f"key {loc!r} = {_show(err.get('input'))}: {msg.splitlines()[0]}"


def _valid_keys(model, loc: Iterable[Any]) -> list[str]:
    """The valid keys at a (possibly nested) location of a parameter model."""
    current = model
    for part in loc:
        fields = getattr(current, "model_fields", None)
        if not fields or part not in fields:
            break
        annotation = fields[part].annotation
        nested = nested_model(annotation)
        if nested is None:
            break
        current = nested
    return list(getattr(current, "model_fields", {}))


def _show(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


# --- --set overrides -------------------------------------------------------------------------


def apply_overrides(data: dict[str, Any], overrides: Sequence[str], source: str) -> dict[str, Any]:
    """Apply ``--set`` overrides to a parsed pipeline document (a copy is returned).

    Forms: ``reader.stride=2`` / ``detector.long_range.mode=tiles`` (single stages, nested keys
    by dots), ``estimators.fuzzyh.calibration=c.yaml`` or ``fuzzyh.calibration=c.yaml`` (an
    estimator or writer by its name, or by its index), ``motion.hold_frames=3`` (the motion
    section), ``output=runs/2`` (top-level keys).
    Values are read as YAML scalars (``5``, ``true``, ``[1, 2]``).
    """
    data = copy.deepcopy(data)
    for text in overrides:
        if "=" not in text:
            raise PipelineError(f"--set {text!r}: expected KEY=VALUE, e.g. detector.threshold=5")
        key, _, raw_value = text.partition("=")
        try:
            value = yamlfile.safe_load(raw_value) if raw_value.strip() else ""
        except yaml.YAMLError:
            value = raw_value
        parts = [p for p in key.strip().split(".") if p]
        if not parts:
            raise PipelineError(f"--set {text!r}: empty key")
        target, rest = _override_target(data, parts, text, source)
        if not rest:
            raise PipelineError(f"--set {text!r}: name a parameter of the stage, e.g. {key}.KEY=VALUE")
        for part in rest[:-1]:
            nxt = target.get(part)
            if not isinstance(nxt, dict):
                nxt = {}
                target[part] = nxt
            target = nxt
        target[rest[-1]] = value
    return data


def _override_target(data: dict, parts: list[str], text: str, source: str) -> tuple[dict, list[str]]:
    head = parts[0]
    if head in SINGLE_STAGE_KEYS:
        stage = data.get(head)
        if isinstance(stage, str):
            stage = {"use": stage}
        if not isinstance(stage, dict):
            stage = {}
        data[head] = stage
        return stage, parts[1:]
    if head in LIST_STAGE_KEYS:
        if len(parts) < 2:
            raise PipelineError(f"--set {text!r}: name the {LIST_STAGE_KEYS[head]}, e.g. {head}.NAME.KEY=VALUE")
        return _find_in_list(data, head, parts[1], text, source), parts[2:]
    if head == "motion" and len(parts) > 1:  # a section of parameters that is not a stage
        section = data.get(head)
        if not isinstance(section, dict):
            section = data[head] = {}
        return section, parts[1:]
    if head in TOP_LEVEL_KEYS and len(parts) == 1:
        return data, parts
    for list_key in LIST_STAGE_KEYS:  # an estimator or writer named directly
        for item in data.get(list_key) or []:
            if isinstance(item, dict) and item.get("name", item.get("use")) == head:
                return item, parts[1:]
    names = [
        str(item.get("name", item.get("use")))
        for k in LIST_STAGE_KEYS
        for item in (data.get(k) or [])
        if isinstance(item, dict)
    ]
    raise PipelineError(
        f"{source}: --set {text!r}: no stage {head!r}; use reader, detector, rails, tracker, estimators.NAME, writers.NAME"
        + (f" (names: {', '.join(names)})" if names else "")
    )


def _find_in_list(data: dict, list_key: str, ref: str, text: str, source: str) -> dict:
    items = data.get(list_key)
    if not isinstance(items, list):
        items = copy.deepcopy(DEFAULT_WRITERS) if list_key == "writers" else []
        data[list_key] = items
    for item in items:
        if isinstance(item, dict) and str(item.get("name", item.get("use"))) == ref:
            return item
    if ref.isdigit() and int(ref) < len(items) and isinstance(items[int(ref)], dict):
        return items[int(ref)]
    names = [str(i.get("name", i.get("use"))) for i in items if isinstance(i, dict)]
    raise PipelineError(f"{source}: --set {text!r}: no {LIST_STAGE_KEYS[list_key]} named {ref!r} (names: {', '.join(names) or 'none'})")
