"""Configs: frozen dataclasses with defaults, JSON load/save, dotted overrides.

    cfg = load(GenerateConfig, "exp.json", ["expert.planner=RRTstar", "envs=140"])
    save(cfg, "out/config.json")
    print(describe(GenerateConfig))       # every field, its default and its help

Each field carries its help text in `metadata["help"]`. Nested dataclasses
are addressed by dotted keys; a `dict` field accepts arbitrary sub-keys
(`scene.seats_max=12` for a family's parameters, validated by the family).
Values on the command line are parsed as JSON when they look like JSON
(numbers, true/false, lists, quoted strings) and taken as strings otherwise.
"""
from __future__ import annotations

import dataclasses
import json
import math
import types
import typing
from pathlib import Path
from typing import Any, TypeVar

from .errors import UserError

T = TypeVar("T")


def _is_dc(tp) -> bool:
    return isinstance(tp, type) and dataclasses.is_dataclass(tp)


def _hints(cls) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def _finite(value, key: str, allow_inf: bool = False):
    """NaN is never a setting; infinity only where the field's default is infinite (an 'unbounded')."""
    if isinstance(value, float) and (math.isnan(value) or (math.isinf(value) and not allow_inf)):
        raise UserError(f"config key {key!r}: must be a finite number, got {value!r}")
    return value


def check_finite_tree(value, key: str):
    """UserError naming the first NaN/inf inside a free-form value (dict/list fields)."""
    if isinstance(value, float):
        _finite(value, key)
    elif isinstance(value, dict):
        for k, v in value.items():
            check_finite_tree(v, f"{key}.{k}")
    elif isinstance(value, (list, tuple)):
        for i, v in enumerate(value):
            check_finite_tree(v, f"{key}[{i}]")
    return value


def _coerce(value: Any, tp: Any, key: str, allow_inf: bool = False) -> Any:
    """Check/convert a JSON value to the annotated type, naming `key` on failure."""
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        if value is None and type(None) in typing.get_args(tp):
            return None
        for a in args:
            try:
                return _coerce(value, a, key, allow_inf)
            except UserError as e:
                if "finite" in str(e):
                    raise
        raise UserError(f"config key {key!r}: {value!r} is not a {tp}")
    if tp is Any:
        return value
    if _is_dc(tp):
        if isinstance(value, tp):
            return value
        if not isinstance(value, dict):
            raise UserError(f"config key {key!r}: expected an object, got {value!r}")
        return from_dict(tp, value, prefix=key + ".")
    if tp is bool:
        if isinstance(value, bool):
            return value
        if isinstance(value, str) and value.lower() in ("true", "false", "1", "0", "yes", "no"):
            return value.lower() in ("true", "1", "yes")
        if isinstance(value, int) and value in (0, 1):
            return bool(value)
        raise UserError(f"config key {key!r}: expected true or false, got {value!r}")
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise UserError(f"config key {key!r}: expected an integer, got {value!r}")
        _finite(value, key)
        if int(value) != value:
            raise UserError(f"config key {key!r}: expected an integer, got {value!r}")
        return int(value)
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise UserError(f"config key {key!r}: expected a number, got {value!r}")
        return _finite(float(value), key, allow_inf)
    if tp is str:
        if not isinstance(value, str):
            raise UserError(f"config key {key!r}: expected a string, got {value!r}")
        return value
    if origin is tuple or tp is tuple:
        if not isinstance(value, (list, tuple)):
            raise UserError(f"config key {key!r}: expected a list, got {value!r}")
        args = typing.get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_coerce(v, args[0], key) for v in value)
        return tuple(check_finite_tree(list(value), key))
    if origin is dict or tp is dict:
        if not isinstance(value, dict):
            raise UserError(f"config key {key!r}: expected an object, got {value!r}")
        return dict(check_finite_tree(value, key))
    return check_finite_tree(value, key)


def from_dict(cls: type[T], data: dict, prefix: str = "") -> T:
    """Build a config from a (possibly partial) dict; unknown keys are errors."""
    if not isinstance(data, dict):
        raise UserError(f"config {prefix.rstrip('.') or 'root'}: expected an object")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    hints = _hints(cls)
    kwargs = {}
    for k, v in data.items():
        if k not in fields:
            raise UserError(f"unknown config key {prefix + k!r}; valid: {', '.join(sorted(fields))}")
        default = fields[k].default
        unbounded = isinstance(default, float) and math.isinf(default)
        kwargs[k] = _coerce(v, hints[k], prefix + k, unbounded)
    try:
        return cls(**kwargs)
    except (TypeError, ValueError) as e:
        raise UserError(f"config {prefix.rstrip('.') or cls.__name__}: {e}") from None


def to_dict(cfg) -> dict:
    return json.loads(json.dumps(dataclasses.asdict(cfg)))


def parse_value(text: str) -> Any:
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text


def apply_overrides(cfg: T, overrides: list[str]) -> T:
    """Apply `a.b=value` strings to a config; returns a new config."""
    data = to_dict(cfg)
    for item in overrides:
        if "=" not in item:
            raise UserError(f"override {item!r} is not of the form key=value")
        key, _, text = item.partition("=")
        parts = key.strip().split(".")
        node, cls = data, type(cfg)
        for i, p in enumerate(parts):
            last = i == len(parts) - 1
            if cls is not None:
                names = {f.name for f in dataclasses.fields(cls)}
                if p not in names:
                    raise UserError(f"unknown config key {'.'.join(parts[:i + 1])!r}; valid: {', '.join(sorted(names))}")
                tp = _hints(cls)[p]
                nxt = tp if _is_dc(tp) else None
            else:
                nxt = None  # inside a free-form dict field
            if last:
                node[p] = parse_value(text)
            else:
                if not isinstance(node.get(p), dict):
                    if cls is None or nxt is not None or typing.get_origin(tp) is dict or tp is dict:
                        node[p] = node.get(p) if isinstance(node.get(p), dict) else {}
                    else:
                        raise UserError(f"config key {'.'.join(parts[:i + 1])!r} has no sub-keys")
                node, cls = node[p], nxt
    return from_dict(type(cfg), data)




def load(cls: type[T], path: str | Path | None = None, overrides: list[str] = (), legacy=None) -> T:
    """Defaults <- JSON file (optional) <- dotted overrides.

    `legacy`, if given, maps an old-style config dict to the new layout; it is
    applied when the file's keys are not this config's.
    """
    data: dict = {}
    if path is not None:
        p = Path(path)
        if not p.exists():
            raise UserError(f"{p}: config file not found")
        if p.is_dir():
            raise UserError(f"{p}: is a directory, not a JSON config file")
        from .generation.dataset import read_json

        data = read_json(p, "config file")
        if legacy is not None:
            data = legacy(data)
    cfg = from_dict(cls, data)
    return apply_overrides(cfg, list(overrides))


def save(cfg, path: str | Path) -> None:
    from .generation.dataset import atomic_write_json

    atomic_write_json(Path(path), to_dict(cfg))


def describe(cls, prefix: str = "", defaults=None) -> list[tuple[str, str, str]]:
    """(key, default, help) for every field, nested ones by dotted key."""
    rows = []
    defaults = defaults if defaults is not None else cls()
    hints = _hints(cls)
    for f in dataclasses.fields(cls):
        value = getattr(defaults, f.name)
        if _is_dc(hints[f.name]):
            rows += describe(hints[f.name], prefix + f.name + ".", value)
        else:
            rows.append((prefix + f.name, json.dumps(value), f.metadata.get("help", "")))
    return rows


def help_text(cls) -> str:
    rows = describe(cls)
    w = max(len(k) for k, _, _ in rows)
    dw = min(24, max(len(d) for _, d, _ in rows))
    return "\n".join(f"  {k:<{w}}  {d:<{dw}}  {h}" for k, d, h in rows)
