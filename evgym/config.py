"""Typed, validated configuration: YAML -> frozen dataclasses.

Every parameter dataclass in :mod:`evgym.physics` declares its fields with
:func:`param`, which records the unit, the allowed range and a one-line meaning.
:func:`from_mapping` builds a dataclass from a plain mapping and rejects, with
an error that names the file and the dotted key:

- unknown keys (with a close-match hint, like Gymnasium's registry),
- missing keys (fields without a default),
- values of the wrong type, non-finite numbers and values out of range, values
  outside a ``Literal``'s choices (with a hint), and values a field's own
  ``check`` rejects (:func:`param`; for forms a type cannot say, such as the
  SB3 hyperparameters ``"lin_3e-4"`` or ``[4, "step"]``).

The same rules check the physics parameters (:mod:`evgym.physics`) and the
training configuration (:mod:`evgym.agents.training.config`, whose schemas are
dataclasses built per algorithm and env).

Nothing passed in is modified: the mapping is read, never written.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import os
import types
import typing
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, TypeVar

import yaml

from evgym.errors import EvgymUserError

T = TypeVar("T")


class ConfigError(EvgymUserError):
    """A configuration file or mapping is invalid; the message names file and key."""


def param(
    default: Any = dataclasses.MISSING,
    *,
    unit: str = "-",
    lo: float | None = None,
    hi: float | None = None,
    doc: str = "",
    default_factory: Any = dataclasses.MISSING,
    check: Callable[[Any], str | None] | None = None,
) -> Any:
    """A dataclass field with unit, inclusive range [lo, hi] and a description.

    ``check(value)``, where given, decides alone whether a value is valid: it
    returns ``None`` for a valid one (kept as it is) or what the field expects
    ("an integer >= 1"), which the error shows as ``... must be <that>, got <value>``.
    """
    meta = {"unit": unit, "lo": lo, "hi": hi, "doc": doc, "check": check}
    if default_factory is not dataclasses.MISSING:
        return dataclasses.field(default_factory=default_factory, metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


def _where(source: str, key: str) -> str:
    return f"{source}: key '{key}'" if key else source


def close_match(word: Any, valid) -> str:
    """``"; did you mean 'x'?"`` for the entry of ``valid`` closest to ``word``, or ``""``."""
    close = difflib.get_close_matches(str(word), [str(v) for v in valid], n=1)
    return f"; did you mean '{close[0]}'?" if close else ""


def _expects(tp: Any) -> str:
    """What a value of type ``tp`` looks like, for an error message."""
    origin = typing.get_origin(tp)
    if origin is typing.Literal:
        return "one of " + ", ".join(str(c) for c in typing.get_args(tp))
    if dataclasses.is_dataclass(tp):
        return f"a mapping of {tp.__name__} fields"
    if tp in (dict, Mapping) or origin in (dict, Mapping):
        return "a mapping"
    if origin in (tuple, list):
        return "a list"
    return {bool: "true or false", float: "a number", int: "an integer",
            str: "a string"}.get(tp, getattr(tp, "__name__", str(tp)))


def _fits(tp: Any, value: Any) -> bool:
    """Whether ``value`` has the shape of type ``tp`` (a union picks its member by it)."""
    origin = typing.get_origin(tp)
    if origin is typing.Literal:
        return value in typing.get_args(tp)
    if dataclasses.is_dataclass(tp) or tp in (dict, Mapping) or origin in (dict, Mapping):
        return isinstance(value, Mapping)
    if origin in (tuple, list):
        return isinstance(value, (list, tuple))
    if tp is bool:
        return isinstance(value, bool)
    if tp in (float, int):
        return isinstance(value, (int, float) if tp is float else int) and not isinstance(
            value, bool)
    if tp is str:
        return isinstance(value, str)
    return True


SHOWN_CHARS = 80  # an error message echoes at most this much of a value


def shown(value: Any) -> str:
    """``repr(value)`` for an error message, shortened beyond :data:`SHOWN_CHARS`
    (a 400-digit number, a long list) to its start, its end and its length."""
    text = repr(value)
    if len(text) <= SHOWN_CHARS:
        return text
    return f"{text[:SHOWN_CHARS - 24]}...{text[-12:]} ({len(text)} characters)"


def _check_number(value: Any, f: dataclasses.Field, source: str, key: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(
            f"{_where(source, key)} must be a number, got {type(value).__name__} {shown(value)}"
        )
    try:
        value = float(value)
    except OverflowError:  # an int too large for a float
        raise ConfigError(f"{_where(source, key)} must be finite, got {shown(value)}") from None
    if not math.isfinite(value):
        raise ConfigError(f"{_where(source, key)} must be finite, got {shown(value)}")
    lo, hi = f.metadata.get("lo"), f.metadata.get("hi")
    unit = f.metadata.get("unit", "-")
    if (lo is not None and value < lo) or (hi is not None and value > hi):
        rng = f"[{'-inf' if lo is None else lo}, {'inf' if hi is None else hi}]"
        raise ConfigError(f"{_where(source, key)} = {value} {unit} is out of range {rng}")
    return value


def _convert(tp: Any, value: Any, f: dataclasses.Field, source: str, key: str) -> Any:
    check = f.metadata.get("check")
    if check is not None:
        expected = check(value)
        if expected is not None:
            raise ConfigError(f"{_where(source, key)} must be {expected}, got {shown(value)}")
        return value
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        members = typing.get_args(tp)
        args = [a for a in members if a is not type(None)]
        if value is None:
            return None
        if len(args) == 1:
            return _convert(args[0], value, f, source, key)
        for arg in args:
            if _fits(arg, value):
                return _convert(arg, value, f, source, key)
        null = ", or null" if len(args) < len(members) else ""
        raise ConfigError(f"{_where(source, key)} must be "
                          f"{', or '.join(_expects(a) for a in args)}{null}, got {shown(value)}")
    if origin is typing.Literal:
        choices = typing.get_args(tp)
        if value not in choices:
            raise ConfigError(f"{_where(source, key)} must be {_expects(tp)}, got "
                              f"{shown(value)}{close_match(value, choices)}")
        return value
    if tp in (dict, Mapping) or origin in (dict, Mapping):
        if not isinstance(value, Mapping):
            raise ConfigError(f"{_where(source, key)} must be a mapping, got {shown(value)}")
        return value
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, Mapping):
            raise ConfigError(f"{_where(source, key)} must be a mapping of {tp.__name__} fields")
        return from_mapping(tp, value, source=source, prefix=key)
    if origin in (tuple, list):
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{_where(source, key)} must be a list, got {shown(value)}")
        (inner, *_rest) = typing.get_args(tp) or (float,)
        items = [
            _convert(inner, v, f, source, f"{key}[{i}]") for i, v in enumerate(value)
        ]
        return tuple(items)
    if tp is float:
        return _check_number(value, f, source, key)
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{_where(source, key)} must be an integer, got {shown(value)}")
        _check_number(value, f, source, key)
        return int(value)
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{_where(source, key)} must be true or false, got {shown(value)}")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{_where(source, key)} must be a string, got {shown(value)}")
        return value
    return value


def from_mapping(cls: type[T], data: Mapping[str, Any], *, source: str = "<mapping>",
                 prefix: str = "") -> T:
    """Build dataclass ``cls`` from ``data``, validating every key (see module doc)."""
    if not isinstance(data, Mapping):
        raise ConfigError(f"{_where(source, prefix)} must be a mapping, got {type(data).__name__}")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    unknown = [k for k in data if k not in fields]
    if unknown:
        k = unknown[0]
        hint = close_match(k, fields)
        full = f"{prefix}.{k}" if prefix else str(k)
        raise ConfigError(
            f"{source}: unknown key '{full}' for {cls.__name__}{hint} "
            f"(valid keys: {', '.join(sorted(fields))})"
        )
    kwargs = {}
    for name, f in fields.items():
        key = f"{prefix}.{name}" if prefix else name
        if name not in data:
            if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
                raise ConfigError(f"{source}: missing required key '{key}' ({cls.__name__})")
            continue
        kwargs[name] = _convert(hints[name], data[name], f, source, key)
    try:
        return cls(**kwargs)
    except (ValueError, TypeError) as exc:  # cross-field checks in __post_init__
        raise ConfigError(f"{_where(source, prefix)}: {exc}") from exc


def to_mapping(obj: Any) -> Any:
    """Inverse of :func:`from_mapping`: plain dicts/lists/floats, YAML-safe."""
    if dataclasses.is_dataclass(obj):
        return {f.name: to_mapping(getattr(obj, f.name)) for f in dataclasses.fields(obj)
                if f.init}
    if isinstance(obj, (list, tuple)):
        return [to_mapping(v) for v in obj]
    return obj


def configs_dir() -> Path:
    """Folder of the bundled configs: ``configs/`` in a checkout, ``evgym/configs`` installed."""
    # evgym.configs is a namespace package (no __init__.py): importlib.resources gives
    # a MultiplexedPath for it, whose str() is not a path, so look for the folder
    here = Path(__file__).resolve().parent
    installed = here / "configs"
    if (installed / "vehicles").is_dir():
        return installed
    return here.parent / "configs"


def read_yaml(path: str | os.PathLike) -> dict:
    """Read a YAML mapping; errors name the file."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read config ({exc.strerror})") from exc
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{path}: not a UTF-8 text file (byte {exc.start}: "
                          f"{exc.reason})") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: invalid YAML: {_yaml_problem(exc, text)}") from exc
    except RecursionError:  # PyYAML composes nested collections recursively
        raise ConfigError(f"{path}: invalid YAML: lists or mappings nested too deeply (beyond "
                          "Python's recursion limit)") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: top level must be a mapping, got {type(data).__name__}")
    return data


def _yaml_problem(exc: yaml.YAMLError, text: str) -> str:
    """A YAML error as "line L, column C: problem" (1-based, of the file)."""
    if isinstance(exc, yaml.reader.ReaderError):  # a character YAML does not accept
        line = text.count("\n", 0, exc.position) + 1
        column = exc.position - (text.rfind("\n", 0, exc.position) + 1) + 1
        char = exc.character if isinstance(exc.character, int) else ord(exc.character)
        return f"line {line}, column {column}: unacceptable character U+{char:04X}"
    mark = getattr(exc, "problem_mark", None) or getattr(exc, "context_mark", None)
    problem = getattr(exc, "problem", None) or str(exc)
    context = getattr(exc, "context", None)
    detail = f"{problem} ({context})" if context else problem
    if mark is None:
        return detail
    return f"line {mark.line + 1}, column {mark.column + 1}: {detail}"


def describe(cls: type) -> list[dict]:
    """Flat list of parameters of ``cls`` (dotted key, unit, range, doc), for docs and CLI."""
    rows: list[dict] = []
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        tp = hints[f.name]
        if dataclasses.is_dataclass(tp):
            rows += [{**r, "key": f"{f.name}.{r['key']}"} for r in describe(tp)]
        else:
            rows.append({"key": f.name, "unit": f.metadata.get("unit", "-"),
                         "lo": f.metadata.get("lo"), "hi": f.metadata.get("hi"),
                         "doc": f.metadata.get("doc", "")})
    return rows
