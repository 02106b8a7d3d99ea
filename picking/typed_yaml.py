"""Strict YAML -> dataclass loading with errors that name the file, the field and what is allowed.

Each dataclass field may carry metadata made by :func:`spec`: a one-line doc, a numeric range, or a set of
choices. Unknown fields, wrong types and out-of-range values raise :class:`ConfigError`.
"""

from __future__ import annotations

import dataclasses
import math
import reprlib
import types
import typing
from pathlib import Path
from typing import Any

import yaml

MESSAGE_MAX = 1000  # characters of any ConfigError message
VALUE_MAX = 200  # characters of a value shown in a message
MAX_DEPTH = 32  # nesting of YAML collections (the scene format needs 4)


class ConfigError(ValueError):
    """A configuration file is malformed; the message names file, field and the allowed values.

    The message is one line of at most ``MESSAGE_MAX`` characters, whatever the file holds."""

    def __init__(self, message: str = "", *args: Any):
        message = " ".join(str(message).split())
        if len(message) > MESSAGE_MAX:
            message = message[:MESSAGE_MAX - 3] + "..."
        super().__init__(message, *args)


_repr = reprlib.Repr()
_repr.maxlevel, _repr.maxlist, _repr.maxtuple, _repr.maxdict = 3, 8, 8, 8
_repr.maxstring, _repr.maxother = VALUE_MAX // 2, VALUE_MAX // 2


def show(value: Any) -> str:
    """``repr(value)`` bounded to about ``VALUE_MAX`` characters, without ever building the whole text (a
    value may be a huge nested structure)."""
    if isinstance(value, int) and not isinstance(value, bool) and value.bit_length() > 512:
        return f"an integer of about {int(value.bit_length() * 0.30103)} digits"
    try:
        text = _repr.repr(value)
    except Exception:  # an object whose repr fails
        text = f"<{type(value).__name__}>"
    return text if len(text) <= VALUE_MAX else text[:VALUE_MAX - 3] + "..."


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
            fail(f"expected {_describe(tp)}, got {type(value).__name__} {show(value)}")
        return build(tp, value, source, where + ".")
    if origin in (list, tuple):
        if not isinstance(value, (list, tuple)):
            fail(f"expected {_describe(tp)}, got {type(value).__name__} {show(value)}")
        if meta.get("length") is not None and len(value) != meta["length"]:
            fail(f"expected exactly {meta['length']} values, got {len(value)}")
        (item_tp,) = typing.get_args(tp)[:1] or (Any,)
        items = [_convert(v, item_tp, f"{where}[{i}]", source, meta) for i, v in enumerate(value)]
        return items
    low, high = meta.get("low"), meta.get("high")
    allowed = f"; allowed [{low}, {high}]" if low is not None or high is not None else ""
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            fail(f"expected a number, got {type(value).__name__} {show(value)}")
        try:
            value = float(value)
        except OverflowError:  # an integer beyond any float
            fail(f"{show(value)} is out of range{allowed or '; expected a finite number'}")
        # NaN passes every comparison (nan < low and nan > high are both false), and no field is infinite
        if not math.isfinite(value):
            fail(f"{value} is not a finite number{allowed}")
    elif tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            fail(f"expected an integer, got {type(value).__name__} {show(value)}")
    elif tp is bool and not isinstance(value, bool):
        fail(f"expected true or false, got {show(value)}")
    elif tp is str and not isinstance(value, str):
        fail(f"expected a string, got {type(value).__name__} {show(value)}")
    if meta.get("choices") is not None and value not in meta["choices"]:
        fail(f"{show(value)} is not allowed; choose one of {', '.join(map(str, meta['choices']))}")
    # written so that anything that is not a number inside the range (NaN included) fails
    number = isinstance(value, (int, float)) and not isinstance(value, bool)
    if number and not ((low is None or value >= low) and (high is None or value <= high)):
        fail(f"{show(value)} is out of range{allowed}")
    return value


def build(cls: type, data: dict, source: str = "<config>", prefix: str = "") -> Any:
    """Builds dataclass ``cls`` from a mapping, strictly."""
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted((k for k in data if not isinstance(k, str) or k not in fields), key=str)
    if unknown:
        first = unknown[0]
        name = first if isinstance(first, str) and len(first) <= VALUE_MAX else show(first)
        raise ConfigError(f"{source}: unknown field '{prefix}{name}'; allowed fields here: {', '.join(fields)}")
    kwargs = {}
    for name, value in data.items():
        kwargs[name] = _convert(value, hints[name], prefix + name, source, dict(fields[name].metadata))
    missing = [n for n, f in fields.items() if n not in kwargs and f.default is dataclasses.MISSING
               and f.default_factory is dataclasses.MISSING]
    if missing:
        raise ConfigError(f"{source}: missing required field '{prefix}{missing[0]}'")
    try:
        obj = cls(**kwargs)
    except ValueError as e:  # the class's __post_init__: a field's declared rule, or a check across fields
        raise ConfigError(f"{source}: {e}") from None
    check = getattr(obj, "validate", None)
    if check is not None:
        try:
            check()
        except ConfigError as e:
            raise ConfigError(f"{source}: {e}") from None
    return obj


def check_fields(obj: Any, prefix: str = "") -> None:
    """Checks each field of the dataclass instance ``obj`` declared with :func:`spec` against its type and
    rules (``low``/``high``, ``choices``): a one-line ConfigError naming the field (``prefix`` + name) and what
    is allowed. For a class's ``__post_init__``, so that the rule declared with the field holds however the
    object is made (a config file, ``--set``, a saved policy file, code)."""
    hints = typing.get_type_hints(type(obj))
    for f in dataclasses.fields(obj):
        if "doc" in f.metadata:  # declared with spec()
            _convert(getattr(obj, f.name), hints[f.name], prefix + f.name, type(obj).__name__, dict(f.metadata))


class _Refused(Exception):
    """YAML that the loader refuses although it is valid YAML (aliases, anchors, tags, deep nesting)."""


class _StrictLoader(yaml.SafeLoader):
    """``yaml.SafeLoader`` (nothing runs code) that also refuses anchors and aliases (``&a`` / ``*a``: an
    alias bomb expands to gigabytes; no scene needs them), explicit tags (``!!python/...``, ``!foo``,
    ``!!str``) and collections nested deeper than ``MAX_DEPTH``."""

    def __init__(self, stream):
        super().__init__(stream)
        self._depth = 0

    def compose_node(self, parent, index):
        event = self.peek_event()
        where = f"line {event.start_mark.line + 1}, column {event.start_mark.column + 1}"
        if isinstance(event, yaml.AliasEvent):
            raise _Refused(f"YAML aliases (*{show(event.anchor)[1:-1]}) are not allowed ({where})")
        if getattr(event, "anchor", None) is not None:
            raise _Refused(f"YAML anchors (&{show(event.anchor)[1:-1]}) are not allowed ({where})")
        tag = getattr(event, "tag", None)
        if tag is not None and tag != "!":
            raise _Refused(f"YAML tags ({show(tag)[1:-1]}) are not allowed ({where})")
        collection = isinstance(event, (yaml.SequenceStartEvent, yaml.MappingStartEvent))
        if collection:
            self._depth += 1
            if self._depth > MAX_DEPTH:
                raise _Refused(f"nested more than {MAX_DEPTH} levels deep ({where})")
        try:
            return super().compose_node(parent, index)
        finally:
            if collection:
                self._depth -= 1


def _yaml_problem(e: yaml.YAMLError) -> str:
    if isinstance(e, yaml.MarkedYAMLError):
        mark = e.problem_mark or e.context_mark
        parts = [p for p in (e.context, e.problem) if p]
        where = f" (line {mark.line + 1}, column {mark.column + 1})" if mark is not None else ""
        return ", ".join(parts) + where
    return str(e)


def parse_yaml(text: str, source: str) -> Any:
    """The plain data in YAML ``text`` (strictly: see :class:`_StrictLoader`); ConfigError naming ``source``."""
    loader = _StrictLoader(text)
    try:
        return loader.get_single_data()
    except _Refused as e:
        raise ConfigError(f"{source}: {e}") from None
    except yaml.YAMLError as e:
        raise ConfigError(f"{source}: not valid YAML: {_yaml_problem(e)}") from None
    except (ValueError, OverflowError, TypeError, RecursionError) as e:  # e.g. an integer of 5,000 digits
        raise ConfigError(f"{source}: not valid YAML: {type(e).__name__}: {e}") from None
    finally:
        loader.dispose()


def load(cls: type, path: str | Path) -> Any:
    """Reads a YAML file into dataclass ``cls``."""
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as e:
        raise ConfigError(f"{path}: cannot read: {e.strerror or e}") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as e:
        raise ConfigError(f"{path}: not UTF-8 text (byte 0x{raw[e.start]:02x} at offset {e.start})") from None
    data = parse_yaml(text, str(path))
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
        optional = [a for a in typing.get_args(tp) if a is not type(None)]
        if default is None and len(optional) == 1 and dataclasses.is_dataclass(optional[0]):
            # An optional section (absent by default): its own line, then its fields with their defaults.
            lines.append(f"- `{prefix}{f.name}` (optional, absent by default): {m.get('doc', '')}")
            lines += describe_fields(optional[0], prefix + f.name + ".")
            continue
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
