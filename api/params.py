"""The service's parameter dataclasses (service.fields.param) as the API's pydantic models and
the command line's options: one description, two doors."""

from __future__ import annotations

import argparse
import dataclasses
import types
import typing
from typing import Annotated, Any, Literal, Union

from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, create_model

from service.fields import bounds


def _hints(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def _no_bool(v: Any) -> Any:
    """JSON's true is no number (pydantic would take it as 1): a number field refuses it."""
    if isinstance(v, bool):
        raise ValueError("a number, not a boolean")
    return v


def model_of(cls: type, name: str, doc: str | None = None) -> type[BaseModel]:
    """A pydantic model with the dataclass's fields, defaults, help texts and bounds; extra
    fields are refused, and so is a boolean where a number is asked."""
    hints = _hints(cls)
    fields: dict[str, Any] = {}
    for f in dataclasses.fields(cls):
        default: Any = f.default
        kw: dict[str, Any] = {"description": f.metadata.get("help"), **bounds(f)}
        tp = hints[f.name]
        if _base(tp)[0] in (int, float):
            tp = Annotated[tp, BeforeValidator(_no_bool)]
        fields[f.name] = (tp, Field(default, **kw))
    model: type[BaseModel] = create_model(
        name, __config__=ConfigDict(extra="forbid"), __doc__=doc or cls.__doc__, **fields
    )
    return model


def _base(tp: Any) -> tuple[Any, bool]:
    """The type without Optional, and whether None was allowed."""
    if typing.get_origin(tp) in (Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        return (args[0] if len(args) == 1 else tp), len(args) < len(typing.get_args(tp))
    return tp, False


def flag_of(cls: type, name: str) -> str:
    """The command-line option of the dataclass's field `name` (`--tool-radius`)."""
    f = next((f for f in dataclasses.fields(cls) if f.name == name), None)
    return (f.metadata.get("cli") if f is not None else None) or "--" + name.replace("_", "-")


def add_options(
    parser: argparse.ArgumentParser, cls: type, skip: tuple[str, ...] = (), defaults: dict[str, Any] | None = None
) -> None:
    """An option per field of the dataclass (--kebab-case, or the field's `cli` name): choices
    from a Literal, nargs from a fixed tuple, on/off for a bool."""
    hints = _hints(cls)
    for f in dataclasses.fields(cls):
        if f.name in skip:
            continue
        tp, _ = _base(hints[f.name])
        flag = flag_of(cls, f.name)
        default = (defaults or {}).get(f.name, f.default)
        helptext = f.metadata.get("help", "")
        if default is not None and not isinstance(default, bool):
            helptext += f" (default {default})"
        kw: dict[str, Any] = {"dest": f.name, "default": default, "help": helptext}
        if typing.get_origin(tp) is Literal:
            kw["choices"] = list(typing.get_args(tp))
        elif tp is bool:
            kw["action"] = argparse.BooleanOptionalAction
        elif typing.get_origin(tp) is tuple:
            args = typing.get_args(tp)
            kw.update(type=args[0], nargs=len(args), metavar=tuple(f"{f.name.upper()}{i}" for i in range(len(args))))
        else:
            kw["type"] = tp
        parser.add_argument(flag, **kw)


def from_options(args: argparse.Namespace, cls: type, **extra: Any) -> Any:
    """The dataclass from parsed options (a nargs list becomes the field's tuple)."""
    values = {}
    for f in dataclasses.fields(cls):
        if hasattr(args, f.name):
            v = getattr(args, f.name)
            values[f.name] = tuple(v) if isinstance(v, list) else v
    return cls(**{**values, **extra})
