"""Nested frozen dataclasses <- YAML trees and `a.b.c=value` overrides, validated.

A field whose default is a dataclass is a section; every other field is a value checked
against its type hint: int (an integral float such as 3.0 is taken, 2.7 never), float (ints
and YAML 1.1's dot-less `1e-4`, which PyYAML reads as a string), bool (true/false only),
str, tuple[X, ...] (a list, or one scalar as a 1-tuple), tuple[tuple[str, X], ...] (a
mapping {name: X}, e.g. losses.weights) and X | None (null accepted; a field defaulting to
None must be hinted so). Errors are one ValueError naming where, the key, the value and
what the field expects.
"""

from __future__ import annotations

import dataclasses
import difflib
import functools
import re
import typing
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import Any

import yaml

_NUMBER = re.compile(r"[-+]?(\d+(\.\d*)?|\.\d+)([eE][-+]?\d+)?")
_NONE = type(None)


class ConfigError(ValueError):
    """A config file or override that does not fit the config's dataclasses."""


# Checks beyond the type, by (dataclass, field name): each raises ValueError with the reason.
FIELD_CHECKS: dict[tuple[type, str], Callable[[Any], None]] = {}


@functools.cache
def _hints(cls: type) -> dict[str, Any]:
    """Field name -> resolved type hint (falls back to the default's type)."""
    try:
        hints = typing.get_type_hints(cls)
    except (NameError, TypeError):
        hints = {}
    out = {}
    for f in dataclasses.fields(cls):
        hint = hints.get(f.name, f.type if not isinstance(f.type, str) else Any)
        if f.default is None and hint is not Any and _NONE not in typing.get_args(hint):
            hint = hint | None
        out[f.name] = hint
    return out


def _is_section(obj: Any) -> bool:
    return dataclasses.is_dataclass(obj) and not isinstance(obj, type)


def _is_pairs(hint: Any) -> bool:
    """tuple[tuple[str, X], ...]: a mapping written as a tuple of (name, value) pairs."""
    args = typing.get_args(hint)
    if typing.get_origin(hint) is not tuple or len(args) != 2 or args[1] is not Ellipsis:
        return False
    inner = typing.get_args(args[0])
    return typing.get_origin(args[0]) is tuple and len(inner) == 2 and inner[0] is str


def _describe(hint: Any) -> str:
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if hint is bool:
        return "true or false"
    if hint is int:
        return "an integer"
    if hint is float:
        return "a number (e.g. 0.5 or 1e-4)"
    if hint is str:
        return "a string"
    if _is_pairs(hint):
        return f"a mapping {{name: {_describe(typing.get_args(args[0])[1])}}}"
    if origin is tuple and len(args) == 2 and args[1] is Ellipsis:
        return f"a list, each item {_describe(args[0])}"
    if origin is tuple:
        return f"a list of {len(args)}: " + ", ".join(_describe(a) for a in args)
    if origin is typing.Literal:
        return "one of " + ", ".join(repr(a) for a in args)
    if _NONE in args:
        return " or ".join(_describe(a) for a in args if a is not _NONE) + " or null"
    return getattr(hint, "__name__", str(hint))


def _coerce(value: Any, hint: Any, key: str) -> Any:
    """value (from YAML) -> the field's type, or ConfigError naming key."""
    origin, args = typing.get_origin(hint), typing.get_args(hint)

    def bad() -> ConfigError:
        return ConfigError(f"{key} expects {_describe(hint)}, got {value!r}")

    if hint is Any:
        return value
    if _NONE in args:
        if value is None:
            return None
        rest = tuple(a for a in args if a is not _NONE)
        if len(rest) == 1:
            try:
                return _coerce(value, rest[0], key)
            except ConfigError:
                raise bad() from None
        for a in rest:
            try:
                return _coerce(value, a, key)
            except ConfigError:
                continue
        raise bad()
    if isinstance(value, str) and hint in (int, float) and _NUMBER.fullmatch(value.strip()):
        value = float(value)  # `1e-4`: a number YAML 1.1 reads as a string
    if hint is bool:
        if isinstance(value, bool):
            return value
        raise bad()
    if hint is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return value
        if isinstance(value, float) and value.is_integer():
            return int(value)
        raise bad()
    if hint is float:
        if isinstance(value, int | float) and not isinstance(value, bool):
            return float(value)
        raise bad()
    if hint is str:
        if isinstance(value, str):
            return value
        raise bad()
    if origin is typing.Literal:
        if value in args:
            return value
        raise bad()
    if origin is tuple:
        if _is_pairs(hint) and isinstance(value, Mapping):
            value = list(value.items())
        if isinstance(value, Mapping) or value is None:
            raise bad()
        if not isinstance(value, list | tuple) and _is_pairs(hint):
            raise bad()
        items = list(value) if isinstance(value, list | tuple) else [value]
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_coerce(v, args[0], f"{key}[{i}]") for i, v in enumerate(items))
        if len(items) != len(args):
            raise bad()
        return tuple(_coerce(v, a, f"{key}[{i}]")
                     for i, (v, a) in enumerate(zip(items, args, strict=True)))
    if isinstance(hint, type) and not isinstance(value, hint):
        raise bad()
    return value


def _unknown(obj: Any, name: Any, prefix: str) -> ConfigError:
    names = [f.name for f in dataclasses.fields(obj)]
    key = f"{prefix}{name}"
    close = difflib.get_close_matches(str(name), names, n=1)
    hint = f" (did you mean {prefix}{close[0]}?)" if close else ""
    where = f"{prefix[:-1]} has" if prefix else "top-level keys are"
    return ConfigError(f"unknown key {key}{hint}; {where}: {', '.join(names)}")


def _not_a_section(obj: Any, key: str, value: Any) -> ConfigError:
    names = ", ".join(f.name for f in dataclasses.fields(obj))
    return ConfigError(f"{key} is a section, not a value (got {value!r}); "
                       f"set its keys ({key}.KEY) instead: {names}")


def _replace(obj: Any, changes: dict[str, Any], prefix: str) -> Any:
    """dataclasses.replace with the field checks; __post_init__ errors get the section name."""
    for name, value in changes.items():
        check = FIELD_CHECKS.get((type(obj), name))
        if check is not None:
            try:
                check(value)
            except ValueError as e:
                shown = "" if isinstance(value, tuple) else f"={value!r}"
                raise ConfigError(f"{prefix}{name}{shown}: {e}") from None
    try:
        return dataclasses.replace(obj, **changes)
    except (ValueError, TypeError) as e:
        raise ConfigError(f"{prefix[:-1] or type(obj).__name__}: {e}") from None


def update(obj: Any, tree: Any, prefix: str = "") -> Any:
    """Dataclass `obj` with the fields of the nested mapping `tree` replaced (validated)."""
    if not isinstance(tree, Mapping):
        what = prefix[:-1] or "the top level"
        raise ConfigError(f"{what} expects a mapping of keys, got {tree!r}")
    hints, changes = _hints(type(obj)), {}
    for name, value in tree.items():
        if name not in hints:
            raise _unknown(obj, name, prefix)
        current = getattr(obj, name)
        if _is_section(current):
            if not isinstance(value, Mapping):
                raise _not_a_section(current, prefix + name, value)
            current = _section_for(current, hints[name], value)
            changes[name] = update(current, value, f"{prefix}{name}.")
        else:
            changes[name] = _coerce(value, hints[name], prefix + name)
    return _replace(obj, changes, prefix)


def _section_for(current: Any, hint: Any, tree: Mapping) -> Any:
    """A section hinted as a union of dataclasses (e.g. `net: DepthNetConfig | BaseNetConfig`)
    takes the first member that has every key of `tree`, the current one's type first; with
    none, the current section (whose update then names the unknown key)."""
    keys = set(tree)
    for cls in (type(current), *typing.get_args(hint)):
        if dataclasses.is_dataclass(cls) and keys <= {f.name for f in dataclasses.fields(cls)}:
            return current if cls is type(current) else cls()
    return current


def _yaml_problem(e: Exception) -> str:
    """One line: 'line L, column C: problem' (PyYAML's own text spans several lines)."""
    mark, problem = getattr(e, "problem_mark", None), getattr(e, "problem", None)
    if mark is not None and problem:
        return f"line {mark.line + 1}, column {mark.column + 1}: {problem}"
    return " ".join(str(e).split())


def _parse_value(text: str, hint: Any, key: str) -> Any:
    """An override's text as YAML; a str field takes the text itself if YAML reads no string."""
    strings = hint is str or (_NONE in typing.get_args(hint) and str in typing.get_args(hint))
    try:
        value = yaml.safe_load(text)
    except yaml.YAMLError as e:
        if strings:
            return text
        raise ConfigError(f"{key}: value {text!r} is not valid YAML ({_yaml_problem(e)})"
                          ) from None
    if strings and value is not None and not isinstance(value, str):
        return text.strip()
    return value


def override(obj: Any, item: str) -> Any:
    """Dataclass `obj` with one `a.b.c=value` override applied (value parsed as YAML)."""
    key, sep, text = item.partition("=")
    key = key.strip()
    if not sep or not key or any(not p for p in key.split(".")):
        raise ConfigError(f"{item!r} is not KEY=VALUE (e.g. refine.lr=1e-4)")
    return _override(obj, key.split("."), text, "")


def _override(obj: Any, parts: list[str], text: str, prefix: str) -> Any:
    name, rest = parts[0], parts[1:]
    hints = _hints(type(obj))
    if name not in hints:
        raise _unknown(obj, name, prefix)
    key, current, hint = prefix + name, getattr(obj, name), hints[name]
    if _is_section(current):
        if rest:
            return _replace(obj, {name: _override(current, rest, text, key + ".")}, prefix)
        value = _parse_value(text, Any, key)
        if not isinstance(value, Mapping):
            raise _not_a_section(current, key, value)
        return _replace(obj, {name: update(current, value, key + ".")}, prefix)
    if rest and _is_pairs(hint) and len(rest) == 1:  # losses.weights.consistency=0
        item_hint = typing.get_args(typing.get_args(hint)[0])[1]
        value = _parse_value(text, item_hint, f"{key}.{rest[0]}")
        merged = {**dict(current), rest[0]: _coerce(value, item_hint, f"{key}.{rest[0]}")}
        return _replace(obj, {name: _coerce(merged, hint, key)}, prefix)
    if rest:
        raise ConfigError(f"{key} is a value ({_describe(hint)}), not a section; "
                          f"drop .{'.'.join(rest)}")
    return _replace(obj, {name: _coerce(_parse_value(text, hint, key), hint, key)}, prefix)


def read_yaml(path: str | Path) -> Any:
    """A YAML file's tree (FileNotFoundError / ValueError naming the file)."""
    p = Path(path)
    if not p.is_file():
        what = "not found" if not p.exists() else "is not a file"
        raise FileNotFoundError(f"config file {p} {what} (from {Path.cwd()}); give a YAML file "
                                f"such as experiments/configs/paper.yaml")
    try:
        return yaml.safe_load(p.read_text()) or {}
    except (yaml.YAMLError, UnicodeDecodeError) as e:
        raise ConfigError(f"config file {p}: invalid YAML ({_yaml_problem(e)})") from None


def load(root: Any, path: str | Path | None = None,
         overrides: Iterable[str] | None = ()) -> Any:
    """Defaults `root` (a dataclass instance) <- YAML file <- `a.b=value` overrides, validated."""
    cfg = root
    overrides = [overrides] if isinstance(overrides, str) else overrides
    if path is not None:
        tree = read_yaml(path)
        try:
            cfg = update(cfg, tree)
        except ConfigError as e:
            raise ConfigError(f"config file {path}: {e}") from None
    for item in overrides or ():
        try:
            cfg = override(cfg, item)
        except ConfigError as e:
            raise ConfigError(f"--set {item}: {e}") from None
    return cfg


def _plain(value: Any, hint: Any) -> Any:
    if _is_section(value):
        return to_dict(value)
    if _is_pairs(hint):
        return {k: v for k, v in value}
    if isinstance(value, tuple):
        return [_plain(v, Any) for v in value]
    return value


def to_dict(cfg: Any) -> dict[str, Any]:
    """Config -> plain dict (sections as dicts, tuples as lists, weights as a mapping)."""
    hints = _hints(type(cfg))
    return {f.name: _plain(getattr(cfg, f.name), hints[f.name]) for f in dataclasses.fields(cfg)}
