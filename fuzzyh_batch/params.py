"""Stage parameters: declared once, as a pydantic model per stage.

The model is the single source of a stage's parameters: the pipeline loader validates with it,
``fuzzyh-batch plugins`` lists it, and the docs are generated from it. Give each field a
default (or make it required), a type and a ``description`` that states its unit::

    class HotspotParams(StageParams):
        threshold: float = Field(4.0, gt=0, description="contrast threshold, in noise sigmas")

Paths: annotate with :data:`InputPath` (a file or folder that must exist) or :data:`OutputPath`
(may not exist yet). Relative paths are taken relative to the pipeline file.
"""

from __future__ import annotations

import types
import typing
from pathlib import Path
from typing import Annotated, Any

from pydantic import AfterValidator, BaseModel, ConfigDict, ValidationInfo

BASE_DIR_KEY = "base_dir"


def _resolve(value: Path, info: ValidationInfo) -> Path:
    value = Path(value).expanduser()
    base = (info.context or {}).get(BASE_DIR_KEY) if info.context is not None else None
    if not value.is_absolute() and base is not None:
        value = Path(base) / value
    return value


def _resolve_existing(value: Path, info: ValidationInfo) -> Path:
    value = _resolve(value, info)
    check = (info.context or {}).get("check_files", True) if info.context is not None else True
    if check and not value.exists():
        raise ValueError(f"file not found: {value}")
    return value


InputPath = Annotated[Path, AfterValidator(_resolve_existing)]
"""A path to an existing file or folder, relative to the pipeline file."""

OutputPath = Annotated[Path, AfterValidator(_resolve)]
"""A path that need not exist yet, relative to the pipeline file."""


class StageParams(BaseModel):
    """Base of every stage's parameter model: unknown keys are errors, values are validated
    on assignment too, and the model is frozen once built."""

    model_config = ConfigDict(extra="forbid", frozen=True, validate_default=True)


class NoParams(StageParams):
    """For stages without parameters."""


def describe_type(annotation: Any) -> str:
    """A short human-readable name for a field's type, as listings and docs show it."""
    origin = typing.get_origin(annotation)
    if origin is Annotated:
        base, *meta = typing.get_args(annotation)
        if base is Path:
            return "path"
        return describe_type(base)
    if origin is typing.Literal:
        return " | ".join(repr(a) for a in typing.get_args(annotation))
    if origin in (typing.Union, types.UnionType):
        parts = [describe_type(a) for a in typing.get_args(annotation) if a is not type(None)]
        none = any(a is type(None) for a in typing.get_args(annotation))
        return " | ".join(parts) + (" | null" if none else "")
    if origin in (list, tuple, set):
        args = typing.get_args(annotation)
        inner = ", ".join(describe_type(a) for a in args if a is not Ellipsis) if args else "any"
        return f"{origin.__name__}[{inner}]"
    if origin is dict:
        k, v = typing.get_args(annotation) or (Any, Any)
        return f"dict[{describe_type(k)}, {describe_type(v)}]"
    if annotation is Path:
        return "path"
    if isinstance(annotation, type):
        if issubclass(annotation, BaseModel):
            return "mapping"
        return annotation.__name__
    return str(annotation).replace("typing.", "")


def describe_params(model: type[BaseModel], prefix: str = "") -> list[dict[str, Any]]:
    """Every parameter of a model: name, type, default (or required), description. The fields
    of a nested model follow it, named with dots (``normalize.agc``)."""
    out = []
    for name, info in model.model_fields.items():
        required = info.is_required()
        default = None if required else info.get_default(call_default_factory=True)
        if isinstance(default, BaseModel):
            default = default.model_dump(mode="json")
        elif isinstance(default, Path):
            default = str(default)
        out.append(
            {
                "name": prefix + name,
                "type": describe_type(info.annotation if not info.metadata else Annotated[(info.annotation, *info.metadata)]),
                "required": required,
                "default": _jsonable(default),
                "description": info.description or "",
            }
        )
        nested = nested_model(info.annotation)
        if nested is not None:
            out.extend(describe_params(nested, prefix=f"{prefix}{name}."))
    return out


def nested_model(annotation: Any) -> type[BaseModel] | None:
    """The parameter model inside a field's annotation (``Model``, ``Model | None``, ...), if any."""
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return annotation
    if typing.get_origin(annotation) in (typing.Union, types.UnionType, Annotated):
        for arg in typing.get_args(annotation):
            found = nested_model(arg)
            if found is not None:
                return found
    return None


def _jsonable(value: Any) -> Any:
    if isinstance(value, (str, int, float, bool)) or value is None:
        return value
    if isinstance(value, Path):
        return str(value)
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, BaseModel):
        return value.model_dump(mode="json")
    return str(value)
