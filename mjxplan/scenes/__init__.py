"""Scene families: seeded generators of random environments, by name.

    family = make_family("cleaning_robot", n_seats_max=10)
    scene = family.sample(seed=3)

A family is a frozen dataclass whose fields are its parameters (each with a
`help` in its metadata); `sample(seed)` is deterministic per seed and every
scene of one family compiles to one structure (padded obstacle slots), so a
single jitted checker serves all of them.
"""
from __future__ import annotations

import dataclasses
from typing import Callable

from ..errors import UserError

FAMILIES: dict[str, type] = {}


def register_family(name: str) -> Callable[[type], type]:
    def deco(cls: type) -> type:
        FAMILIES[name] = cls
        cls.family_name = name
        return cls

    return deco


def family_params(name: str) -> list[dataclasses.Field]:
    return [f for f in dataclasses.fields(get_family(name)) if not f.name.startswith("_")]


def get_family(name: str) -> type:
    _load_builtin()
    if name not in FAMILIES:
        raise UserError(f"unknown scene family {name!r}; valid: {', '.join(sorted(FAMILIES))}")
    return FAMILIES[name]


def make_family(name: str, **params):
    cls = get_family(name)
    valid = {f.name for f in dataclasses.fields(cls)}
    for k in params:
        if k not in valid:
            raise UserError(f"scene family {name!r} has no parameter {k!r}; valid: {', '.join(sorted(valid))}")
    try:
        return cls(**params)
    except (TypeError, ValueError) as e:
        raise UserError(f"scene family {name!r}: {e}") from None


def _load_builtin() -> None:
    from . import dynamic_families, families  # noqa: F401  (registers the built-in families)

    try:
        from . import kautham  # noqa: F401
    except ImportError:  # pragma: no cover - kautham importer is optional at import time
        pass
