"""The `native` encoder: fixed-size arrays for our own MPNet, one file per split.

    OUT/info.json
        {"format": "native", "version": 1, "space": Space.to_dict(),
         "workspace_dim": w, "cloud_points": N,
         "splits": {name: {"envs": [dataset env indices], "paths": count}},
         "dataset": "path of the source dataset", "seed": s}
    OUT/{train,val,test_seen,test_unseen}.npz   (np.load(..., allow_pickle=False))
        clouds        float32 [E_s, N, w]   obstacle cloud of each environment of the split
        env_index     int64   [E_s]         dataset environment index of each cloud row
        paths         float64 [P, T, d]     padded by repeating the last waypoint
        lengths       int64   [P]           waypoints of each path
        path_env      int64   [P]           row in `clouds` of each path
        path_index    int64   [P]           path number within its dataset environment
        pair_env      int64   [M]           row in `clouds` of each training pair
        pair_current  float32 [M, d]        q_i
        pair_goal     float32 [M, d]        q_n
        pair_next     float32 [M, d]        q_{i+1}

Pairs are MPNet's planning-network samples: for a path q_0..q_n and each
i < n, (q_i, q_n) -> q_{i+1}; with `reverse` also the same for the reversed
path (MPNet's planner grows paths from both ends).

Splits by environment, as MPNet's seen / unseen tests: the last
`unseen_envs` environments (in dataset order) form `test_unseen` with all
their paths; every other (seen) environment gives `val_fraction` and
`test_fraction` of its paths (rounded, chosen by a seeded permutation) to
`val` and `test_seen` and the rest to `train`. A seen split lists the
environments that have at least one of its paths; `test_unseen` lists all
unseen environments. A split that is empty is still written, with
zero-size arrays ([0, 0, d] paths).

The helpers at the bottom (`atomic_dir`, `parse_options`, `as_dataset`) are
shared by the built-in encoders.
"""
from __future__ import annotations

import contextlib
import json
import os
import re
import shutil
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import UserError
from ..generation.dataset import MANIFEST, SHARDS, STATS, Dataset, read_json
from ..outputs import check_dir_output, owned_by_us, write_marker
from .registry import register
from .clouds import ALLOCATIONS, MODES_2D, obstacle_cloud, workspace_dim

SPLITS = ("train", "val", "test_seen", "test_unseen")
MAX_CLOUD_POINTS = 1_000_000
VERSION = 1


def _opt(default, help: str):
    return field(default=default, metadata={"help": help})


@dataclass(frozen=True)
class NativeOptions:
    cloud_points: int = _opt(1400, "points per obstacle cloud (the encoder network's input size)")
    unseen_envs: int = _opt(0, "last K environments kept out for the unseen test, with all their paths")
    val_fraction: float = _opt(0.1, "fraction of each seen environment's paths for validation")
    test_fraction: float = _opt(0.1, "fraction of each seen environment's paths for the seen test")
    reverse: bool = _opt(True, "also train on the reversed paths (bidirectional planning)")
    seed: int = _opt(0, "seed of the path split and of the cloud sampling")
    mode2d: str = _opt("fill", "2D clouds: 'fill' (inside the footprints, as MPNet) or 'outline'")
    allocation: str = _opt("area", "points per obstacle: 'area' (same density) or 'equal' (same count)")
    overwrite: bool = _opt(False, "replace an existing output directory")

    def __post_init__(self):
        if not 1 <= self.cloud_points <= MAX_CLOUD_POINTS:  # memory: points x 3 floats per environment
            raise ValueError(f"cloud_points must be in 1..{MAX_CLOUD_POINTS}, got {self.cloud_points}")
        if self.unseen_envs < 0:
            raise ValueError(f"unseen_envs must be >= 0, got {self.unseen_envs}")
        for k in ("val_fraction", "test_fraction"):
            if not 0.0 <= getattr(self, k) <= 1.0:
                raise ValueError(f"{k} must be in [0, 1], got {getattr(self, k)}")
        if self.val_fraction + self.test_fraction > 1.0:
            raise ValueError("val_fraction + test_fraction must be <= 1")
        if self.mode2d not in MODES_2D:
            raise ValueError(f"mode2d must be one of {', '.join(MODES_2D)}, got {self.mode2d!r}")
        if self.allocation not in ALLOCATIONS:
            raise ValueError(f"allocation must be one of {', '.join(ALLOCATIONS)}, got {self.allocation!r}")


def split_paths(env_indices: list[int], path_counts: dict[int, int], opts: NativeOptions) -> dict[str, list]:
    """{split: [(dataset env, path number), ...]} (deterministic in opts.seed)."""
    envs = sorted(env_indices)
    if opts.unseen_envs > len(envs):
        raise UserError(f"unseen_envs={opts.unseen_envs} but the dataset has {len(envs)} environments")
    cut = len(envs) - opts.unseen_envs
    out: dict[str, list] = {s: [] for s in SPLITS}
    for e in envs[cut:]:
        out["test_unseen"] += [(e, j) for j in range(path_counts[e])]
    for e in envs[:cut]:
        n = path_counts[e]
        perm = np.random.default_rng([opts.seed, e]).permutation(n)
        n_val = int(round(opts.val_fraction * n))
        n_test = min(int(round(opts.test_fraction * n)), n - n_val)
        for name, part in (("val", perm[:n_val]), ("test_seen", perm[n_val:n_val + n_test]),
                           ("train", perm[n_val + n_test:])):
            out[name] += [(e, int(j)) for j in np.sort(part)]
    return out


def make_pairs(paths: np.ndarray, lengths: np.ndarray, path_env: np.ndarray, reverse: bool):
    """(pair_env, current, goal, next) of MPNet's planning-network training set."""
    envs, cur, goal, nxt = [], [], [], []
    for p, n, e in zip(paths, lengths, path_env):
        q = p[:n]
        for seq in ((q, q[::-1]) if reverse else (q,)):
            if len(seq) < 2:
                continue
            envs.append(np.full(len(seq) - 1, e, dtype=np.int64))
            cur.append(seq[:-1])
            goal.append(np.repeat(seq[-1:], len(seq) - 1, axis=0))
            nxt.append(seq[1:])
    d = paths.shape[-1]
    if not envs:
        z = np.zeros((0, d), dtype=np.float32)
        return np.zeros(0, dtype=np.int64), z, z.copy(), z.copy()
    f32 = lambda xs: np.concatenate(xs).astype(np.float32)  # noqa: E731
    return np.concatenate(envs), f32(cur), f32(goal), f32(nxt)


def _split_arrays(items, records: dict, clouds: dict, cloud_envs: list[int], dim: int, N: int, w: int,
                  reverse: bool) -> dict:
    rows = {e: r for r, e in enumerate(cloud_envs)}
    P = len(items)
    T = max((int(records[e].lengths[j]) for e, j in items), default=0)
    paths = np.zeros((P, T, dim))
    lengths = np.zeros(P, dtype=np.int64)
    for k, (e, j) in enumerate(items):
        q = records[e].path(j)
        paths[k, : len(q)] = q
        paths[k, len(q):] = q[-1]
        lengths[k] = len(q)
    path_env = np.array([rows[e] for e, _ in items], dtype=np.int64)
    path_index = np.array([j for _, j in items], dtype=np.int64)
    pe, cur, goal, nxt = make_pairs(paths, lengths, path_env, reverse=reverse)
    cl = np.stack([clouds[e] for e in cloud_envs]).astype(np.float32) if cloud_envs else \
        np.zeros((0, N, w), dtype=np.float32)
    return {"clouds": cl, "env_index": np.array(cloud_envs, dtype=np.int64), "paths": paths, "lengths": lengths,
            "path_env": path_env, "path_index": path_index, "pair_env": pe, "pair_current": cur,
            "pair_goal": goal, "pair_next": nxt}


@register("native")
class NativeEncoder:
    """Fixed-size arrays per split for mjxplan's MPNet (see the module docstring)."""

    Options = NativeOptions

    def encode(self, dataset, out_dir, **options) -> Path:
        opts = parse_options("native", NativeOptions, options)
        ds = as_dataset(dataset)
        out = Path(out_dir)
        records = {rec.index: rec for rec in progress(ds, len(ds), "native: reading")}
        if not records:
            raise UserError(f"{ds.root}: the dataset has no environments to encode")
        first = next(iter(records.values())).scene
        space, w, N = first.space, workspace_dim(first), opts.cloud_points
        for rec in records.values():
            if rec.scene.space.to_dict() != space.to_dict():
                raise UserError(f"{ds.shard_path(rec.index)}: environment {rec.index} has a "
                                f"{rec.scene.space.kind} space unlike environment {first.name!r}'s")
        splits = split_paths(list(records), {e: len(r.lengths) for e, r in records.items()}, opts)
        unseen = sorted(records)[len(records) - opts.unseen_envs:] if opts.unseen_envs else []
        clouds = {e: obstacle_cloud(r.scene, N, [opts.seed, e], mode2d=opts.mode2d, allocation=opts.allocation,
                                    dim=w) for e, r in progress(records.items(), len(records), "native: clouds")}
        info = {"format": "native", "version": VERSION, "space": space.to_dict(), "workspace_dim": w,
                "cloud_points": N, "splits": {}, "dataset": str(ds.root.resolve()), "seed": opts.seed}
        with atomic_dir(out, opts.overwrite, dataset_files(ds), "native") as tmp:
            for name in SPLITS:
                items = splits[name]
                envs = unseen if name == "test_unseen" else sorted({e for e, _ in items})
                arrays = _split_arrays(items, records, clouds, envs, space.dim, N, w, opts.reverse)
                np.savez(tmp / f"{name}.npz", **arrays)
                info["splits"][name] = {"envs": [int(e) for e in envs], "paths": len(items)}
            (tmp / "info.json").write_text(json.dumps(info, indent=2) + "\n")
        return out


def load_native(directory, split: str) -> dict[str, np.ndarray]:
    """The arrays of one split of a native-encoded directory."""
    d = Path(directory)
    if split not in SPLITS:
        raise UserError(f"unknown split {split!r}; valid: {', '.join(SPLITS)}")
    f = d / f"{split}.npz"
    if not f.is_file():
        raise UserError(f"{d}: no {split}.npz (not a native-encoded directory?)")
    from ..generation.integrity import load_npz

    return load_npz(f)  # header sizes checked against the file before any array is allocated


def load_native_info(directory) -> dict:
    f = Path(directory) / "info.json"
    if not f.exists():
        raise UserError(f"{directory}: no info.json (not an encoded directory?)")
    info = read_json(f, "info.json")
    if not isinstance(info, dict):
        raise UserError(f"{f}: not an encoding's info.json (expected a JSON object)")
    need = {"space": dict, "workspace_dim": int, "cloud_points": int}
    if info.get("format") == "native":
        need["splits"] = dict
    elif info.get("format") == "mpnet":
        need.update(envs=int, paths=list)
    for key, tp in need.items():  # wrong types would be tracebacks deep inside the readers
        v = info.get(key)
        if not isinstance(v, tp) or isinstance(v, bool):
            raise UserError(f"{f}: field {key!r} is missing or not a{'n' if tp is int else ''} "
                            f"{ {dict: 'object', int: 'integer', list: 'list'}[tp] }")
    from ..spaces import Space

    try:
        Space.from_dict(info["space"])
    except (KeyError, TypeError, ValueError) as e:
        raise UserError(f"{f}: field 'space' is not a planning space ({e})") from None
    if info.get("format") == "native" and not all(isinstance(s, dict) for s in info["splits"].values()):
        raise UserError(f"{f}: field 'splits' must map split names to objects")
    return info


# -- helpers shared by the built-in encoders -------------------------------------
def parse_options(fmt: str, cls, options: dict):
    """Options dataclass from keyword options; unknown or bad ones are UserErrors."""
    from ..config import from_dict

    try:
        return from_dict(cls, dict(options))
    except UserError as e:
        msg = str(e).replace("config key", "option").replace(f"config {cls.__name__}: ", "")
        raise UserError(f"{fmt} encoder: {msg}") from None


def progress(items, total: int, description: str):
    """rich's progress bar over long encodings (on a terminal only)."""
    import sys

    from rich.progress import track

    return track(items, total=total, description=description, transient=True,
                 disable=total < 20 or not sys.stderr.isatty())


def dataset_files(ds) -> list[Path]:
    """What an encoder reads of a dataset (its manifest, stats and shards): never an output."""
    return [ds.root / MANIFEST, ds.root / STATS, ds.root / SHARDS]


_LAYOUT = {"native": re.compile(r"info\.json|(train|val|test_seen|test_unseen)\.npz"),
           "mpnet": re.compile(r"info\.json|obstacles\.json|README\.txt|obs_cloud|e\d+|obs\.dat|obs_perm2\.dat")}


def legacy_encoding(folder: Path, entries: set) -> bool:
    """An encoding written before markers: info.json of a built-in format and only its layout's names."""
    try:
        fmt = json.loads((Path(folder) / "info.json").read_text()).get("format")
    except (OSError, ValueError, AttributeError):
        return False
    pat = _LAYOUT.get(fmt) if isinstance(fmt, str) else None
    return pat is not None and all(pat.fullmatch(e) for e in entries)


def encoding_owned(folder) -> bool:
    return owned_by_us(folder, legacy=legacy_encoding)


def as_dataset(dataset):
    """A Dataset from a Dataset or its directory."""
    return dataset if isinstance(dataset, Dataset) else Dataset.open(dataset)


@contextlib.contextmanager
def atomic_dir(out: Path, overwrite: bool = False, inputs=(), fmt: str | None = None):
    """Yield a temporary directory beside `out`; on success it becomes `out`.

    On any error the temporary directory is removed and `out` is untouched,
    so an encoding is either complete or absent. An existing `out` is
    replaced only with `overwrite` and only when mjxplan wrote all of it
    (outputs.check_dir_output); the new folder gets a marker listing its files.
    """
    out = Path(out)
    check_dir_output(out, inputs, "--out", overwrite=overwrite, owned=encoding_owned)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.parent / f".{out.name}.tmp{os.getpid()}"
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir()
    try:
        yield tmp
        write_marker(tmp, "encode", format=fmt)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    old = None
    if out.exists():
        old = out.parent / f".{out.name}.old{os.getpid()}"
        os.replace(out, old)
    os.replace(tmp, out)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True) if old.is_dir() else old.unlink()
