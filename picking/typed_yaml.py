"""Strict YAML -> dataclass loading with errors that name the file, the field and what is allowed.

Each dataclass field may carry metadata made by :func:`spec`: a one-line doc, a numeric range, or a set of
choices. Unknown fields, wrong types and out-of-range values raise :class:`ConfigError`.
"""

from __future__ import annotations

import dataclasses
import types
import typing
from pathlib import Path
from typing import Any

import yaml


class ConfigError(ValueError):
    """A configuration file is malformed; the message names file, field and the allowed values."""


def spec(default: Any = dataclasses.MISSING, doc: str = "", *, low: float | None = None,
         high: float | None = None, choices: tuple | None = None, length: int | None = None,
         default_factory: Any = dataclasses.MISSING) -> Any:
    """A dataclass field with a doc line and validation rules (``low``/``high`` apply to every element
    of a list; ``length`` fixes a list's length)."""
    metadata = {"doc": doc, "low": low, "high": high, "choices": choices, "length": length}
    if default_factory is not dataclasses.MISSING:
        return dataclasses.field(default_factory=default_factory, metadata=metadata)
    return dataclasses.field(default=default, metadata=metadata)


def _describe(tp: Any) -> str:
    origin = typing.get_origin(tp)
    if origin in (list, tuple):
        args = typing.get_args(tp)
        return f"a list of {_describe(args[0])}" if args else "a list"
    if dataclasses.is_dataclass(tp):
        return f"a mapping ({tp.__name__})"
    return getattr(tp, "__name__", str(tp))


def _convert(value: Any, tp: Any, where: str, source: str, meta: dict) -> Any:
    def fail(why: str) -> typing.NoReturn:
        raise ConfigError(f"{source}: field '{where}': {why}")

    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        if value is None:
            return None
        return _convert(value, args[0], where, source, meta)
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            fail(f"expected {_describe(tp)}, got {type(value).__name__} {value!r}")
        return build(tp, value, source, where + ".")
    if origin in (list, tuple):
        if not isinstance(value, (list, tuple)):
            fail(f"expected {_describe(tp)}, got {type(value).__name__} {value!r}")
        if meta.get("length") is not None and len(value) != meta["length"]:
            fail(f"expected exactly {meta['length']} values, got {len(value)}")
        (item_tp,) = typing.get_args(tp)[:1] or (Any,)
        items = [_convert(v, item_tp, f"{where}[{i}]", source, meta) for i, v in enumerate(value)]
        return items
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            fail(f"expected a number, got {type(value).__name__} {value!r}")
        value = float(value)
    elif tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            fail(f"expected an integer, got {type(value).__name__} {value!r}")
    elif tp is bool:
        if not isinstance(value, bool):
            fail(f"expected true or false, got {value!r}")
    elif tp is str:
        if not isinstance(value, str):
            fail(f"expected a string, got {type(value).__name__} {value!r}")
    if meta.get("choices") is not None and value not in meta["choices"]:
        fail(f"{value!r} is not allowed; choose one of {', '.join(map(str, meta['choices']))}")
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        low, high = meta.get("low"), meta.get("high")
        if (low is not None and value < low) or (high is not None and value > high):
            fail(f"{value} is out of range; allowed [{low}, {high}]")
    return value


def build(cls: type, data: dict, source: str = "<config>", prefix: str = "") -> Any:
    """Builds dataclass ``cls`` from a mapping, strictly."""
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - set(fields))
    if unknown:
        raise ConfigError(
            f"{source}: unknown field '{prefix}{unknown[0]}'; allowed fields here: {', '.join(fields)}")
    kwargs = {}
    for name, value in data.items():
        kwargs[name] = _convert(value, hints[name], prefix + name, source, dict(fields[name].metadata))
    missing = [n for n, f in fields.items() if n not in kwargs and f.default is dataclasses.MISSING
               and f.default_factory is dataclasses.MISSING]
    if missing:
        raise ConfigError(f"{source}: missing required field '{prefix}{missing[0]}'")
    obj = cls(**kwargs)
    check = getattr(obj, "validate", None)
    if check is not None:
        try:
            check()
        except ConfigError as e:
            raise ConfigError(f"{source}: {e}") from None
    return obj


def load(cls: type, path: str | Path) -> Any:
    """Reads a YAML file into dataclass ``cls``."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as e:
        raise ConfigError(f"{path}: cannot read: {e.strerror}") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as e:
        raise ConfigError(f"{path}: not valid YAML: {e}") from None
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: the top level must be a mapping of fields, got {type(data).__name__}")
    return build(cls, data, str(path))


def describe_fields(cls: type, prefix: str = "", instance: Any = None) -> list[str]:
    """One markdown line per field (name, type, default, allowed values, doc), for the format docs."""
    lines = []
    hints = typing.get_type_hints(cls)
    instance = instance if instance is not None else cls()
    for f in dataclasses.fields(cls):
        tp = hints[f.name]
        m = f.metadata
        default = getattr(instance, f.name)
        if dataclasses.is_dataclass(tp):
            lines.append(f"- `{prefix}{f.name}`: {m.get('doc', '')}")
            lines += describe_fields(tp, prefix + f.name + ".", default)
            continue
        allowed = ""
        if m.get("choices"):
            allowed = f"; one of {', '.join(map(str, m['choices']))}"
        elif m.get("low") is not None or m.get("high") is not None:
            allowed = f"; range [{m.get('low')}, {m.get('high')}]"
        lines.append(f"- `{prefix}{f.name}` ({_describe(tp)}, default `{default}`{allowed}): {m.get('doc', '')}")
    return lines
