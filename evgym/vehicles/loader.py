"""Load vehicle parameter files (configs/vehicles/*.yaml) into validated dataclasses."""

from __future__ import annotations

import difflib
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from evgym.config import ConfigError, configs_dir, from_mapping, read_yaml

_TYPES: dict[str, type] = {}


def register_vehicle_type(name: str, cls: type) -> None:
    """Make ``type: name`` in a vehicle YAML build ``cls``."""
    _TYPES[name] = cls


def bundled_vehicle_names() -> list[str]:
    return sorted(p.stem for p in (configs_dir() / "vehicles").glob("*.yaml")
                  if not p.stem.startswith("_"))


_ALIASES = {"bolt2": "bolt_2speed", "bolt2speed": "bolt_2speed", "volt": "volt_gen2"}


def resolve_vehicle_path(name_or_path: str | os.PathLike) -> Path:
    """A bundled vehicle name (or alias) or a path to a YAML file."""
    text = str(name_or_path)
    path = Path(text)
    if path.suffix in (".yaml", ".yml") or path.exists():
        if not path.is_file():
            raise ConfigError(f"{path}: vehicle config file not found")
        return path
    key = _ALIASES.get(text.lower(), text.lower())
    bundled = configs_dir() / "vehicles" / f"{key}.yaml"
    if bundled.is_file():
        return bundled
    bundled_names = bundled_vehicle_names()
    names = bundled_names + sorted(a for a, t in _ALIASES.items() if t in bundled_names)
    close = difflib.get_close_matches(text, names, n=1)
    hint = f"; did you mean '{close[0]}'?" if close else ""
    raise ConfigError(f"unknown vehicle '{text}'{hint} (bundled: {', '.join(names)})")


def vehicle_from_mapping(data: Mapping[str, Any], source: str = "<mapping>"):
    """Build the parameter dataclass named by ``data['type']``."""
    _ensure_types()
    if "type" not in data:
        raise ConfigError(f"{source}: missing required key 'type' "
                          f"(one of: {', '.join(sorted(_TYPES))})")
    kind = data["type"]
    if not isinstance(kind, str) or kind not in _TYPES:
        close = difflib.get_close_matches(str(kind), list(_TYPES), n=1)
        hint = f"; did you mean '{close[0]}'?" if close else ""
        raise ConfigError(f"{source}: key 'type' = {kind!r} is not a vehicle type{hint} "
                          f"(one of: {', '.join(sorted(_TYPES))})")
    body = {k: v for k, v in data.items() if k != "type"}
    aux = body.get("aux")
    if kind == "volt" and isinstance(aux, Mapping) and \
            aux.get("cabin_heat_capacity_j_per_k", 0.0) not in (0, 0.0):
        # the Volt's heater is part of its engine and coolant model; the BEVs' cabin
        # warm-up term has no counterpart there yet, and would otherwise be ignored
        raise ConfigError(f"{source}: key 'aux.cabin_heat_capacity_j_per_k': the cabin "
                          "warm-up is a BEV term; the Volt model has none (leave it 0)")
    return from_mapping(_TYPES[kind], body, source=source)


def _deep_merge(base: Mapping[str, Any], over: Mapping[str, Any]) -> dict:
    out = dict(base)
    for key, value in over.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), Mapping):
            out[key] = _deep_merge(out[key], value)
        else:
            out[key] = value
    return out


def read_vehicle_mapping(path: Path, _seen: tuple = ()) -> dict:
    """Read a vehicle YAML, resolving ``extends:`` (a bundled name or a relative path).

    The file's keys override those of the file it extends, section by section. A
    file that extends another without a ``name`` of its own is named after itself
    (its file stem), so a variant is never reported under its parent's name.
    """
    data = read_yaml(path)
    parent = data.pop("extends", None)
    if parent is None:
        return data
    data.setdefault("name", path.stem)
    candidate = path.parent / str(parent)
    try:
        target = candidate if candidate.is_file() else resolve_vehicle_path(parent)
    except ConfigError as exc:
        raise ConfigError(f"{path}: key 'extends' = {parent!r}: {exc}") from exc
    if target.resolve() in _seen:
        raise ConfigError(f"{path}: key 'extends' makes a cycle through {target}")
    base = read_vehicle_mapping(target, _seen + (path.resolve(),))
    return _deep_merge(base, data)


def load_vehicle(name_or_path: str | os.PathLike):
    """Load a bundled vehicle (``bolt``, ``bolt2``, ``volt``) or a YAML path."""
    path = resolve_vehicle_path(name_or_path)
    return vehicle_from_mapping(read_vehicle_mapping(path), source=str(path))


def _ensure_types() -> None:
    if "bev" not in _TYPES:
        from evgym.vehicles.bev import BEVParams

        register_vehicle_type("bev", BEVParams)
    if "volt" not in _TYPES:
        from evgym.vehicles.volt import VoltParams

        register_vehicle_type("volt", VoltParams)
