"""Datasets on disk: a manifest and one shard per environment.

    DIR/manifest.json      config, versions, counts, per-shard checksums, summary
    DIR/stats.json         timings (kept out of shards so shards are reproducible)
    DIR/shards/env_00000.npz
        scene       JSON text of the Scene (enough to rebuild it exactly)
        paths       float64 [P, T, d], padded by repeating the last waypoint
        lengths     int64 [P], waypoints per path
        meta        JSON text: list of per-path dicts (planner, cost, states, seeds)
        [controls, durations] for kinodynamic/physics paths (optional)

Shards are written to a temporary name and renamed, so a reader never sees
half a shard. Arrays load without pickle. A shard's bytes depend only on its
contents (zip entries carry a fixed date, see `npz_bytes`), so the same
config and seed give byte-identical shards, whatever the number of workers.
"""
from __future__ import annotations

import hashlib
import io
import json
import os
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

import numpy as np

from ..errors import UserError
from ..scene import Scene
from .integrity import _space_dim, load_npz, record_problems, shard_entry_problems

MANIFEST = "manifest.json"
STATS = "stats.json"
SHARDS = "shards"


def shard_name(env: int) -> str:
    return f"env_{env:05d}.npz"


def pad_paths(paths: list[np.ndarray], dim: int) -> tuple[np.ndarray, np.ndarray]:
    """Stack variable-length paths into [P, T, d] (last waypoint repeated) and lengths [P]."""
    lengths = np.array([len(p) for p in paths], dtype=np.int64)
    T = int(lengths.max()) if len(paths) else 1
    out = np.zeros((len(paths), T, dim), dtype=np.float64)
    for i, p in enumerate(paths):
        out[i, : len(p)] = p
        out[i, len(p):] = p[-1]
    return out, lengths


def sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def atomic_write_bytes(path: Path, data: bytes) -> None:
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    try:
        with open(tmp, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:  # a failed write leaves nothing behind (no .NAME.tmpPID)
        try:
            tmp.unlink()
        except OSError:
            pass
        raise


def read_json(path, what: str):
    """The parsed JSON of the file `path` (a `what`: "config file", "manifest", ...), or a one-line UserError."""
    p = Path(path)
    try:
        return json.loads(p.read_text())
    except json.JSONDecodeError as e:
        raise UserError(f"{p}: invalid JSON ({e.msg} at line {e.lineno})") from None
    except UnicodeDecodeError:
        raise UserError(f"{p}: not a text file (a JSON {what} is expected)") from None
    except OSError as e:
        raise UserError(f"{p}: cannot read the {what} ({e.strerror or e})") from None


def atomic_write_json(path: Path, obj) -> None:
    """Strict JSON (no NaN/Infinity, which other readers reject); a non-finite value is a UserError."""
    try:
        text = json.dumps(obj, indent=2, sort_keys=True, allow_nan=False)
    except ValueError:
        raise UserError(f"{path}: a value to record is not a finite number (NaN or infinity)") from None
    atomic_write_bytes(path, (text + "\n").encode())


ZIP_DATE = (1980, 1, 1, 0, 0, 0)  # zip's epoch: entries never carry the time of writing


def npz_bytes(arrays: dict[str, np.ndarray]) -> bytes:
    """An .npz archive (readable by np.load) whose bytes depend only on the arrays.

    np.savez stamps every zip entry with the current time, so two runs of the
    same generation would differ; here entries are stored uncompressed, in
    the given order, with a fixed date and mode.
    """
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_STORED) as zf:
        for name, a in arrays.items():
            info = zipfile.ZipInfo(f"{name}.npy", date_time=ZIP_DATE)
            info.external_attr = 0o644 << 16
            body = io.BytesIO()
            np.lib.format.write_array(body, np.asanyarray(a), allow_pickle=False)
            zf.writestr(info, body.getvalue())
    return buf.getvalue()


def shard_bytes(scene: Scene, paths: list[np.ndarray], meta: list[dict], **extra: np.ndarray) -> bytes:
    """The bytes of one environment's shard (see the module docstring for its arrays)."""
    arr, lengths = pad_paths([np.asarray(p, dtype=np.float64) for p in paths], scene.space.dim)
    return npz_bytes({"scene": np.array(json.dumps(scene.to_dict(), sort_keys=True)), "paths": arr,
                      "lengths": lengths, "meta": np.array(json.dumps(meta, sort_keys=True)), **extra})


def write_shard(path: Path, scene: Scene, paths: list[np.ndarray], meta: list[dict], **extra: np.ndarray) -> str:
    """Write one environment's shard atomically; returns its sha256."""
    data = shard_bytes(scene, paths, meta, **extra)
    atomic_write_bytes(path, data)
    return hashlib.sha256(data).hexdigest()


@dataclass
class EnvRecord:
    """One environment of a dataset: its scene and its expert paths."""

    index: int
    scene: Scene
    paths: np.ndarray  # [P, T, d] padded
    lengths: np.ndarray  # [P]
    meta: list[dict]
    extra: dict

    def path(self, j: int) -> np.ndarray:
        return self.paths[j, : self.lengths[j]]

    def __iter__(self) -> Iterator[np.ndarray]:
        return (self.path(j) for j in range(len(self.lengths)))


def read_shard(path: Path, index: int = -1) -> EnvRecord:
    try:
        z = load_npz(path)  # headers checked against the file before anything is allocated
        scene = Scene.from_dict(json.loads(str(z["scene"])))
        meta = json.loads(str(z["meta"]))
        if not isinstance(meta, list):
            raise TypeError("meta is not a list")
        extra = {k: v for k, v in z.items() if k not in ("scene", "paths", "lengths", "meta")}
        paths, lengths = z["paths"], z["lengths"]
        if paths.dtype.kind != "f" or lengths.dtype.kind not in "iu":
            raise TypeError(f"paths of type {paths.dtype} / lengths of type {lengths.dtype}")
        return EnvRecord(index, scene, paths, lengths, meta, extra)
    except UserError as e:
        raise UserError(f"{path}: not a readable shard ({str(e).removeprefix(f'{path}: ')})") from None
    except (OSError, ValueError, KeyError, TypeError, AttributeError, EOFError, zipfile.BadZipFile,
            json.JSONDecodeError) as e:
        raise UserError(f"{path}: not a readable shard ({type(e).__name__}: {e})") from None


def manifest_problem(m) -> str | None:
    """Why a manifest is unusable as a whole (wrong JSON types), or None."""
    if not isinstance(m, dict):
        return "not a JSON object"
    for key, tp in (("config", dict), ("shards", dict), ("space", dict)):
        if key in m and not isinstance(m[key], tp):
            return f"{key!r} is a {type(m[key]).__name__}, expected an object"
    return None  # a bad shard entry is one damaged item (verify reports it, readers refuse it)


class Dataset:
    """A generated dataset: `Dataset.open(dir)`, then index or iterate environments."""

    def __init__(self, root: Path, manifest: dict):
        self.root, self.manifest = Path(root), manifest

    @classmethod
    def open(cls, root) -> "Dataset":
        root = Path(root)
        mpath = root / MANIFEST
        if not mpath.is_file():
            raise UserError(f"{root}: not a dataset (no {MANIFEST})")
        manifest = read_json(mpath, "manifest")
        problem = manifest_problem(manifest)
        if problem:
            raise UserError(f"{mpath}: {problem}")
        return cls(root, manifest)

    @property
    def config(self) -> dict:
        return self.manifest.get("config", {})

    @property
    def env_indices(self) -> list[int]:
        return sorted(int(k) for k in self.manifest.get("shards", {}) if k.isdigit())

    def shard_path(self, env: int) -> Path:
        return self.root / SHARDS / shard_name(env)

    def __len__(self) -> int:
        return len(self.env_indices)

    def env(self, i: int) -> EnvRecord:
        """Environment i, checked against the manifest (checksum, shapes, NaN): damage is a UserError."""
        if str(i) not in self.manifest.get("shards", {}):
            raise UserError(f"{self.root}: no environment {i} (has {len(self)})")
        return checked_env(self, i)

    def __getitem__(self, i: int) -> EnvRecord:
        return self.env(i)

    def __iter__(self) -> Iterator[EnvRecord]:
        return (self.env(i) for i in self.env_indices)

    def iter_paths(self) -> Iterator[tuple[int, int, np.ndarray]]:
        """(environment index, path index, path [T, d]) over the whole dataset."""
        for rec in self:
            for j in range(len(rec.lengths)):
                yield rec.index, j, rec.path(j)

    @property
    def complete(self) -> bool:
        """True when every environment of the config has its shard."""
        return bool(self.manifest.get("complete", False))

    @property
    def num_paths(self) -> int:
        return int(sum(s.get("paths", 0) for s in self.manifest.get("shards", {}).values()
                       if isinstance(s, dict) and isinstance(s.get("paths", 0), int)))

    @property
    def stats(self) -> dict:
        """Timings (stats.json beside the manifest); {} when absent."""
        p = self.root / STATS
        return json.loads(p.read_text()) if p.is_file() else {}

    def __repr__(self) -> str:
        state = "complete" if self.complete else "incomplete"
        return f"Dataset({str(self.root)!r}, {len(self)} environments, {self.num_paths} paths, {state})"


def checked_env(ds, env: int):
    """Environment `env` of a Dataset, refusing any damage (one-line UserError)."""
    shards = ds.manifest.get("shards", {})
    entry = shards.get(str(env)) if isinstance(shards, dict) else None
    if not isinstance(entry, dict):
        raise UserError(f"{ds.root}: no environment {env} in the manifest")
    path = ds.shard_path(env)
    dim = _space_dim(ds.manifest)
    problems, _ = shard_entry_problems(path, entry, dim)
    if problems:
        raise UserError(f"{path}: damaged ({problems[0]}); regenerate it or run `mjxplan verify`")
    rec = read_shard(path, env)
    problems = record_problems(rec, f"shard {path.name}")
    if problems:
        raise UserError(f"{path}: damaged ({problems[0]})")
    return rec
