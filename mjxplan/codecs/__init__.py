"""Codecs: encoders from datasets to training formats, decoders back to Kautham.

    register("name", MyEncoder)          # a class with encode(dataset, out_dir, **options)
    get_encoder("mpnet")                 # by name, dotted path "pkg.mod:Class", or entry point
    encode(dataset, "mpnet", out, **options)       # run an encoder
    decode(dataset, env, path, out)      # a Kautham taskfile (+ problem XML) for a path
"""
from __future__ import annotations

import importlib
from importlib.metadata import entry_points

from ..errors import UserError

ENCODERS: dict[str, type] = {}
ENTRY_POINT_GROUP = "mjxplan.codecs"


def register(name: str, encoder: type | None = None):
    """Register an encoder class under `name` (usable as a decorator)."""
    if encoder is None:
        return lambda cls: register(name, cls)
    ENCODERS[name] = encoder
    return encoder


def _load_builtin() -> None:
    for mod in ("mpnet", "native"):
        try:
            importlib.import_module(f"{__name__}.{mod}")
        except ModuleNotFoundError as e:
            if e.name != f"{__name__}.{mod}":
                raise


def encoder_names() -> list[str]:
    _load_builtin()
    names = set(ENCODERS)
    names.update(ep.name for ep in entry_points(group=ENTRY_POINT_GROUP))
    return sorted(names)


def get_encoder(name: str) -> type:
    """An encoder class by registered name, entry point, or "module:Class" path."""
    _load_builtin()
    if name in ENCODERS:
        return ENCODERS[name]
    for ep in entry_points(group=ENTRY_POINT_GROUP):
        if ep.name == name:
            return ep.load()
    if ":" in name:
        mod, _, attr = name.partition(":")
        try:
            return getattr(importlib.import_module(mod), attr)
        except (ImportError, AttributeError) as e:
            raise UserError(f"cannot load codec {name!r}: {e}") from None
    raise UserError(f"unknown codec {name!r}; valid: {', '.join(encoder_names())}")


def encode(dataset, fmt: str, out, **options):
    """Encode a dataset (directory or Dataset) with the encoder `fmt`; returns its output."""
    from ..dataset import Dataset

    ds = dataset if isinstance(dataset, Dataset) else Dataset.open(dataset)
    return get_encoder(fmt)().encode(ds, out, **options)


def decode(dataset, env, path, out, **options):
    """A Kautham taskfile for a stored or planned path of an environment (see codecs.taskfile.decode)."""
    from .taskfile import decode as _decode

    return _decode(dataset, env, path, out, **options)
