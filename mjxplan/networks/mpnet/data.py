"""Reading the `native` training format (written by `mjxplan encode --format native`).

    DIR/info.json   {"format": "native", "version": 1, "space": {...}, "workspace_dim": w,
                     "cloud_points": N, "splits": {name: {"envs": [...], "paths": P}},
                     "dataset": path of the source dataset, "seed": s}
    DIR/<split>.npz clouds [E, N, w] f32, env_index [E] (dataset env ids),
                    paths [P, T, d] f64 padded, lengths [P], path_env [P] (row in clouds),
                    path_index [P], pair_env [M] (row in clouds), pair_current / pair_goal /
                    pair_next [M, d] f32
Splits: train, val, test_seen (held-out paths of the training environments),
test_unseen (new environments). `seen` and `unseen` name the two test splits.
The scenes (for collision checking) come from the source dataset.
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np

from ...errors import UserError
from ...spaces import Space

ALIASES = {"seen": "test_seen", "unseen": "test_unseen"}
ARRAYS = ("clouds", "env_index", "paths", "lengths", "path_env", "path_index", "pair_env", "pair_current",
          "pair_goal", "pair_next")


@dataclass
class Split:
    name: str
    clouds: np.ndarray
    env_index: np.ndarray
    paths: np.ndarray
    lengths: np.ndarray
    path_env: np.ndarray
    path_index: np.ndarray
    pair_env: np.ndarray
    pair_current: np.ndarray
    pair_goal: np.ndarray
    pair_next: np.ndarray

    @property
    def num_pairs(self) -> int:
        return len(self.pair_env)

    def path(self, p: int) -> np.ndarray:
        return self.paths[p, : self.lengths[p]]

    def reversed_pairs(self):
        """(env, current, goal, next) pairs of every path walked from its end to its start."""
        env, cur, goal, nxt = [], [], [], []
        for p in range(len(self.lengths)):
            w = self.path(p)[::-1]
            if len(w) < 2:
                continue
            env.append(np.full(len(w) - 1, self.path_env[p]))
            cur.append(w[:-1])
            goal.append(np.repeat(w[-1:], len(w) - 1, 0))
            nxt.append(w[1:])
        if not env:
            d = self.paths.shape[-1]
            return np.zeros(0, np.int64), *(np.zeros((0, d), np.float32),) * 3
        return (np.concatenate(env), *(np.concatenate(a).astype(np.float32) for a in (cur, goal, nxt)))


class NativeData:
    """A native training directory: `NativeData.open(dir)`, then `split(name)`."""

    def __init__(self, root: Path, info: dict):
        self.root, self.info = Path(root), info

    @classmethod
    def open(cls, root) -> "NativeData":
        root = Path(root)
        ipath = root / "info.json"
        if not ipath.is_file():
            if (root / "manifest.json").is_file():
                return cls._from_dataset(root)
            raise UserError(f"{root}: not a native training directory (no info.json) nor a dataset")
        from ...codecs.native import load_native_info

        info = load_native_info(root)  # JSON and field types checked
        if info.get("format") != "native":
            raise UserError(f"{ipath}: format is {info.get('format')!r}, expected 'native'")
        for key in ("space", "workspace_dim", "cloud_points", "splits"):
            if key not in info:
                raise UserError(f"{ipath}: missing field {key!r}")
        return cls(root, info)

    @classmethod
    def _from_dataset(cls, root: Path) -> "NativeData":
        """A dataset directory: its native encoding, from generation's DATASET/encoded/ or beside it (DATASET_native)."""
        beside = root.parent / f"{root.name}_native"
        for sub in [*sorted(root.iterdir()), *sorted((root / "encoded").glob("*")), beside]:
            info = sub / "info.json"
            if sub.is_dir() and info.is_file():
                try:
                    if json.loads(info.read_text()).get("format") == "native":
                        return cls.open(sub)
                except (json.JSONDecodeError, UnicodeDecodeError, AttributeError):
                    continue
        raise UserError(f"{root}: dataset has no native encoding; run "
                        f"`mjxplan encode {root} --format native --out {beside}` first")

    # -- description --------------------------------------------------------
    @cached_property
    def space(self) -> Space:
        try:
            return Space.from_dict(self.info["space"])
        except (KeyError, TypeError, ValueError) as e:
            raise UserError(f"{self.root / 'info.json'}: bad field 'space' ({e})") from None

    @property
    def workspace_dim(self) -> int:
        return int(self.info["workspace_dim"])

    @property
    def cloud_points(self) -> int:
        return int(self.info["cloud_points"])

    @property
    def split_names(self) -> list[str]:
        return sorted(self.info["splits"])

    def resolve(self, name: str) -> str:
        name = ALIASES.get(name, name)
        if name not in self.info["splits"] or not (self.root / f"{name}.npz").is_file():
            have = ", ".join(self.split_names) or "none"
            raise UserError(f"{self.root}: no split {name!r} (has {have})")
        return name

    # -- arrays ---------------------------------------------------------------
    def split(self, name: str) -> Split:
        name = self.resolve(name)
        path = self.root / f"{name}.npz"
        from ...generation.integrity import load_npz

        arrays = load_npz(path)  # forged headers are refused before anything is allocated
        missing = [k for k in ARRAYS if k not in arrays]
        if missing:
            raise UserError(f"{path}: missing array(s) {', '.join(missing)}")
        arrays = {k: arrays[k] for k in ARRAYS}
        s = Split(name, **arrays)
        self._validate(path, s)
        s.clouds = s.clouds.astype(np.float32)
        for k in ("pair_current", "pair_goal", "pair_next"):
            setattr(s, k, getattr(s, k).astype(np.float32))
        return s

    def _validate(self, path: Path, s: Split) -> None:
        d, n, w = self.space.dim, self.cloud_points, self.workspace_dim
        if s.clouds.ndim != 3 or s.clouds.shape[1:] != (n, w):
            raise UserError(f"{path}: clouds have shape {s.clouds.shape}, info.json says [E, {n}, {w}]")
        if s.paths.ndim != 3 or s.paths.shape[-1] != d:
            raise UserError(f"{path}: paths have shape {s.paths.shape}, the {self.space.kind} space has dimension {d}")
        for k in ("pair_current", "pair_goal", "pair_next"):
            a = getattr(s, k)
            if a.ndim != 2 or a.shape != (len(s.pair_env), d):
                raise UserError(f"{path}: {k} has shape {a.shape}, expected [{len(s.pair_env)}, {d}]")
        for k in ("clouds", "paths", "pair_current", "pair_goal", "pair_next"):
            if not np.all(np.isfinite(getattr(s, k))):  # a NaN would train (or plan) a NaN model silently
                raise UserError(f"{path}: {k} hold NaN or infinite values")
        if len(s.lengths) != len(s.paths) or (len(s.lengths) and (
                s.lengths.min() < 1 or s.lengths.max() > s.paths.shape[1])):
            raise UserError(f"{path}: path lengths do not fit the paths array of shape {list(s.paths.shape)}")
        E = len(s.clouds)
        for k in ("pair_env", "path_env"):
            a = getattr(s, k)
            if len(a) and (a.min() < 0 or a.max() >= E):
                raise UserError(f"{path}: {k} refers to cloud rows outside 0..{E - 1}")

    # -- scenes ---------------------------------------------------------------
    @cached_property
    def dataset(self):
        from ...generation.dataset import Dataset

        ref = self.info.get("dataset")
        if not ref:
            raise UserError(f"{self.root / 'info.json'}: no 'dataset' field; the scenes are needed for collision checks")
        p = Path(ref)
        # an absolute path first, then beside this folder (the pair was moved or copied together)
        for cand in ([p, self.root.parent / p.name] if p.is_absolute() else [self.root / p, p, self.root.parent / p]):
            if (cand / "manifest.json").is_file():
                return Dataset.open(cand)
        raise UserError(f"{self.root / 'info.json'}: dataset {ref!r} not found")

    def scenes(self, env_index) -> list:
        """Scenes of dataset environments (in the given order)."""
        ds = self.dataset
        return [ds.env(int(i)).scene for i in env_index]

    def find_env(self, env: int) -> tuple[str, int]:
        """(split, cloud row) of a dataset environment id, preferring the test splits."""
        order = [s for s in ("test_unseen", "test_seen", "val", "train") if s in self.info["splits"]]
        order += [s for s in self.split_names if s not in order]
        for name in order:
            envs = [int(e) for e in self.info["splits"][name].get("envs", [])]
            if int(env) in envs and (self.root / f"{name}.npz").is_file():
                from ...generation.integrity import load_npz

                rows = np.flatnonzero(load_npz(self.root / f"{name}.npz", ["env_index"])["env_index"] == int(env))
                if len(rows):
                    return name, int(rows[0])
        every = sorted({int(e) for s in self.info["splits"].values() for e in s.get("envs", [])})
        raise UserError(f"{self.root}: no environment {env} (has {_ranges(every)})")


def _ranges(ids: list[int]) -> str:
    if not ids:
        return "none"
    out, start, prev = [], ids[0], ids[0]
    for i in ids[1:] + [None]:
        if i is not None and i == prev + 1:
            prev = i
            continue
        out.append(f"{start}" if start == prev else f"{start}-{prev}")
        if i is not None:
            start = prev = i
    return ", ".join(out)
