"""Configs: frozen dataclasses <-> YAML mappings <-> ``--set`` overrides (experiments, ``visfm vio --config``).

1. :func:`from_mapping` builds a config dataclass from a ``yaml.safe_load``
   mapping.  Nested mappings become the nested dataclasses named by the field
   types; keys missing from the mapping keep the value of ``base`` (by default
   the dataclass defaults).  An unknown key raises :class:`ConfigError` listing
   the valid ones.
2. Values are coerced to the field's annotated type: ``bool``, ``int``,
   ``float``, ``str``, an ``Enum`` (by value), ``X | None``, ``tuple[X, ...]``
   (a scalar becomes a 1-tuple), fixed-length ``tuple[X, Y, Z]`` and nested
   dataclasses.  A float field also takes a numeric string (YAML 1.1 reads
   ``1e-5`` without a dot as text).  Range checks live in each dataclass's ``__post_init__``.
3. :func:`apply_overrides` applies ``section.field=value`` strings; the value is
   parsed as YAML (``0.2``, ``[0, 0.1]``, ``true``) except for ``str`` and enum
   fields, which take the text as is.
4. :func:`to_mapping` / :func:`dump_yaml` give the resolved config back as plain
   data (tuples as lists, enums as values), so ``load(dump(cfg)) == cfg``.
"""

from __future__ import annotations

import dataclasses
import enum
import types
import typing
from pathlib import Path
from typing import Any, Mapping, Sequence

import yaml

from .errors import ConfigError

__all__ = ["from_mapping", "to_mapping", "dump_yaml", "load_yaml", "apply_overrides", "load_config", "load_section",
           "field_types"]


def field_types(cls) -> dict[str, Any]:
    """Resolved annotations of a dataclass's fields (``from __future__ import annotations`` safe)."""
    hints = typing.get_type_hints(cls)
    return {f.name: hints[f.name] for f in dataclasses.fields(cls)}


def _describe(value) -> str:
    if isinstance(value, (list, tuple)):
        return f"{type(value).__name__} {list(value)!r}"[:120]
    return f"{type(value).__name__} {value!r}"[:120]


def _type_name(tp) -> str:
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        return " or ".join(_type_name(a) for a in typing.get_args(tp))
    if origin is tuple:
        args = typing.get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            return f"a list of {_type_name(args[0])}"
        return f"a list of {len(args)} values ({', '.join(_type_name(a) for a in args)})"
    if tp is type(None):
        return "null"
    if isinstance(tp, type) and issubclass(tp, enum.Enum):
        return "one of " + ", ".join(repr(m.value) for m in tp)
    if dataclasses.is_dataclass(tp):
        return f"a mapping ({tp.__name__})"
    return getattr(tp, "__name__", str(tp))


def coerce(value, tp, where: str):
    """``value`` as the annotated type ``tp``, or :class:`ConfigError` naming ``where``."""
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        args = typing.get_args(tp)
        if value is None and type(None) in args:
            return None
        errors = []
        for a in args:
            if a is type(None):
                continue
            try:
                return coerce(value, a, where)
            except ConfigError as exc:
                errors.append(exc)
        raise ConfigError(where, _type_name(tp), _describe(value))
    if origin is tuple:
        args = typing.get_args(tp)
        items = list(value) if isinstance(value, (list, tuple)) else [value]
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(coerce(v, args[0], f"{where}[{i}]") for i, v in enumerate(items))
        if len(items) != len(args):
            raise ConfigError(where, _type_name(tp), _describe(value))
        return tuple(coerce(v, a, f"{where}[{i}]") for i, (v, a) in enumerate(zip(items, args)))
    if dataclasses.is_dataclass(tp):
        if isinstance(value, tp):
            return value
        if not isinstance(value, Mapping):
            raise ConfigError(where, _type_name(tp), _describe(value))
        return from_mapping(tp, value, where=where)
    if isinstance(tp, type) and issubclass(tp, enum.Enum):
        if isinstance(value, tp):
            return value
        for m in tp:
            if value == m.value or value == m.name:
                return m
        raise ConfigError(where, _type_name(tp), _describe(value))
    if tp is bool:
        if isinstance(value, bool):
            return value
        raise ConfigError(where, "true or false", _describe(value))
    if tp is int:
        if isinstance(value, bool):
            raise ConfigError(where, "an integer", _describe(value))
        if isinstance(value, int):
            return value
        if isinstance(value, float) and value.is_integer():
            return int(value)
        raise ConfigError(where, "an integer", _describe(value))
    if tp is float:
        if isinstance(value, str):  # YAML 1.1 reads "1e-5" (no dot) as a string
            try:
                return float(value)
            except ValueError:
                raise ConfigError(where, "a number", _describe(value)) from None
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(where, "a number", _describe(value))
        return float(value)
    if tp is str:
        if isinstance(value, str):
            return value
        raise ConfigError(where, "a string", _describe(value))
    raise ConfigError(where, f"a supported field type (not {tp!r})", _describe(value))  # pragma: no cover


def from_mapping(cls, data: Mapping | None, *, base=None, where: str = ""):
    """An instance of the dataclass ``cls`` from ``data``; missing keys come from ``base``."""
    if data is None:
        data = {}
    if not isinstance(data, Mapping):
        raise ConfigError(where or cls.__name__, f"a mapping ({cls.__name__})", _describe(data))
    hints = field_types(cls)
    unknown = [k for k in data if k not in hints]
    if unknown:
        key = unknown[0]
        raise ConfigError(f"{where}.{key}" if where else str(key),
                          f"a known key; valid keys{' of ' + where if where else ''}: {', '.join(hints)}",
                          f"unknown key {key!r}")
    base = base if base is not None else cls()
    values = {}
    for name, tp in hints.items():
        sub = f"{where}.{name}" if where else name
        current = getattr(base, name)
        if name not in data:
            values[name] = current
        elif dataclasses.is_dataclass(tp) and isinstance(data[name], Mapping):
            values[name] = from_mapping(tp, data[name], base=current, where=sub)
        else:
            values[name] = coerce(data[name], tp, sub)
    try:
        return cls(**values)
    except ConfigError:
        raise
    except (TypeError, ValueError) as exc:  # a __post_init__ check that is not a ConfigError
        raise ConfigError(where or cls.__name__, "a valid configuration", str(exc)) from exc


def to_mapping(cfg) -> dict:
    """Plain-data form of a config (nested dicts, lists, enum values)."""
    def conv(v):
        if dataclasses.is_dataclass(v):
            return {f.name: conv(getattr(v, f.name)) for f in dataclasses.fields(v)}
        if isinstance(v, enum.Enum):
            return v.value
        if isinstance(v, (list, tuple)):
            return [conv(x) for x in v]
        return v
    return conv(cfg)


def dump_yaml(cfg) -> str:
    return yaml.safe_dump(to_mapping(cfg), sort_keys=False, default_flow_style=None, width=100)


def load_yaml(path: str | Path) -> dict:
    """``yaml.safe_load`` of a file; an empty file is an empty mapping."""
    p = Path(path)
    if not p.is_file():
        raise ConfigError("--config", "an existing YAML file", repr(str(p)))
    try:
        data = yaml.safe_load(p.read_text())
    except yaml.YAMLError as exc:
        raise ConfigError(str(p), "valid YAML", str(exc).replace("\n", " ")) from exc
    if data is None:
        return {}
    if not isinstance(data, Mapping):
        raise ConfigError(str(p), "a mapping at the top level", _describe(data))
    return dict(data)


def _parse_override(text: str) -> tuple[list[str], str]:
    if "=" not in text:
        raise ConfigError("--set", "KEY=VALUE (e.g. noise.sigma_px=0.2)", repr(text))
    key, raw = text.split("=", 1)
    key = key.strip()
    if not key or any(not part for part in key.split(".")):
        raise ConfigError("--set", "KEY=VALUE with a dotted key such as windows.step", repr(text))
    return key.split("."), raw.strip()


def _strip_optional(tp):
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        if len(args) == 1:
            return args[0]
    return tp


def _set_path(cfg, path: list[str], raw: str, full: str):
    hints = field_types(type(cfg))
    name = path[0]
    where = full.rsplit(".", len(path) - 1)[0] if len(path) > 1 else full
    if name not in hints:
        section = full[: -len(".".join(path))].rstrip(".")
        raise ConfigError(where, f"a known key; valid keys{' of ' + section if section else ''}: "
                                 f"{', '.join(hints)}", f"unknown key {name!r}")
    tp = hints[name]
    if len(path) > 1:
        if not dataclasses.is_dataclass(tp):
            raise ConfigError(where, "a section with sub-keys", f"a plain value of type {_type_name(tp)}")
        return dataclasses.replace(cfg, **{name: _set_path(getattr(cfg, name), path[1:], raw, full)})
    if dataclasses.is_dataclass(tp):
        raise ConfigError(full, f"one of its keys ({', '.join(field_types(tp))})", "a whole section")
    inner = _strip_optional(tp)
    if inner is str or (isinstance(inner, type) and issubclass(inner, enum.Enum)):
        value = None if raw in ("null", "~") and inner is not tp else raw
    else:
        try:
            value = yaml.safe_load(raw) if raw else None
        except yaml.YAMLError as exc:
            raise ConfigError(full, _type_name(tp), f"unparsable text {raw!r}") from exc
    value = coerce(value, tp, full)
    try:
        return dataclasses.replace(cfg, **{name: value})
    except ConfigError:
        raise
    except (TypeError, ValueError) as exc:
        raise ConfigError(full, "a valid value", str(exc)) from exc


def apply_overrides(cfg, overrides: Sequence[str]):
    """``cfg`` with every ``section.key=value`` of ``overrides`` applied in order."""
    for text in overrides or ():
        path, raw = _parse_override(text)
        cfg = _set_path(cfg, path, raw, ".".join(path))
    return cfg


def load_config(cls, path: str | Path | None = None, overrides: Sequence[str] = (), *, base=None):
    """``base`` (default ``cls()``), updated by the YAML file at ``path``, then by ``overrides``."""
    cfg = base if base is not None else cls()
    if path is not None:
        cfg = from_mapping(cls, load_yaml(path), base=cfg)
    return apply_overrides(cfg, overrides)


def load_section(cls, name: str, path: str | Path | None = None, overrides: Sequence[str] = ()):
    """Section ``name`` (dataclass ``cls``) of a configuration tree read as :func:`load_config` reads the
    whole tree -- the file's ``name`` mapping, then the ``name.key=value`` overrides -- with the same
    values and the same errors for that section; the other sections are not looked at (their mistakes
    are the whole tree's loader's to report)."""
    cfg = cls()
    if path is not None:
        cfg = from_mapping(cls, load_yaml(path).get(name), base=cfg, where=name)
    for text in overrides or ():
        keys, raw = _parse_override(text)
        if keys[0] == name and len(keys) > 1:
            cfg = _set_path(cfg, keys[1:], raw, ".".join(keys))
    return cfg

