"""The `mpnet` encoder: MPNet's own on-disk layout, so its data loaders read ours.

    OUT/obs_cloud/obc{i}.dat   obstacle cloud of environment i: raw float64,
                               N points x workspace dimension (2 or 3),
                               row-major, no header
    OUT/e{i}/path{j}.dat       path j of environment i: raw float64,
                               waypoints x configuration dimension, row-major
    OUT/obs.dat                preset obstacle centres, raw float64 [C, w] (s2d, rigid2d,
                               c3d layout=mpnet; see mpnet_obstacles)
    OUT/obs_perm2.dat          int32 [R, k]: row i = the preset centres of environment i's
                               blocks (s2d: exactly C(20, 7) = 77520 x 7, as MPNet's loader
                               reshapes it); absent, with the reason in README.txt, for
                               families without preset centres
    OUT/obstacles.json         side file: for each environment i, its dataset
                               environment index, its active obstacles (name,
                               pose, geoms) and the full scene (enough to
                               rebuild it exactly)
    OUT/info.json              format, version, space, workspace_dim,
                               cloud_points, envs, paths per environment,
                               source dataset, seed, scene family
    OUT/README.txt             this layout, for whoever finds the folder

Environments are numbered 0..E-1 in dataset order, paths 0..P_i-1 in each.
Read a file back with `np.fromfile(f).reshape(-1, w)` (w = 2 or 3 for clouds,
the configuration dimension for paths). Values are little-endian float64.
The clouds are `clouds.obstacle_cloud` (MPNet's 2D clouds fill the blocks;
1400 points for seven blocks is its simple-2D setting). `side=false` leaves
out obstacles.json: cloud-only data, as MPNet's own datasets; `decode` then
recovers the obstacles by fitting the family's shapes to the cloud.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..generation.dataset import read_json
from ..errors import UserError
from .registry import register
from .clouds import ALLOCATIONS, MODES_2D, obstacle_cloud, workspace_dim
from .mpnet_obstacles import (
    NO_LAYOUT,
    check_envs,
    layout_for,
    readme_lines,
    write_files,
)
from .native import (
    MAX_CLOUD_POINTS,
    as_dataset,
    atomic_dir,
    dataset_files,
    parse_options,
    progress,
)

VERSION = 1
README = """MPNet dataset layout written by mjxplan (format "mpnet", version {version}).

obs_cloud/obc{{i}}.dat  obstacle cloud of environment i: raw float64, {N} points x {w}, row-major, no header
e{{i}}/path{{j}}.dat     path j of environment i: raw float64, waypoints x {d} ({names}), row-major
obstacles.json        obstacle parameters and full scene of every environment (absent for cloud-only data)
info.json             space, sizes, paths per environment, source dataset
{layout}
    import numpy as np
    cloud = np.fromfile("obs_cloud/obc0.dat").reshape(-1, {w})
    path = np.fromfile("e0/path0.dat").reshape(-1, {d})
"""


def _opt(default, help: str):
    return field(default=default, metadata={"help": help})


@dataclass(frozen=True)
class MPNetOptions:
    cloud_points: int = _opt(1400, "points per obstacle cloud, the same for every environment")
    seed: int = _opt(0, "seed of the cloud sampling (per environment: [seed, dataset env index])")
    mode2d: str = _opt("fill", "2D clouds: 'fill' (inside the footprints, as MPNet) or 'outline'")
    allocation: str = _opt("area", "points per obstacle: 'area' (same density) or 'equal' (same count, MPNet's 200 per block)")
    side: bool = _opt(True, "write obstacles.json (false: cloud-only data)")
    centres: bool = _opt(True, "write obs.dat + obs_perm2.dat (MPNet's test loader) for the families with "
                               "preset candidate centres: s2d, rigid2d, c3d layout=mpnet; other families "
                               "(cleaning_robot, Kautham scenes, random c3d) place obstacles freely, so they "
                               "get clouds and paths only, with the reason in README.txt")
    overwrite: bool = _opt(False, "replace an existing output directory")

    def __post_init__(self):
        if not 1 <= self.cloud_points <= MAX_CLOUD_POINTS:  # memory: points x 3 floats per environment
            raise ValueError(f"cloud_points must be in 1..{MAX_CLOUD_POINTS}, got {self.cloud_points}")
        if self.mode2d not in MODES_2D:
            raise ValueError(f"mode2d must be one of {', '.join(MODES_2D)}, got {self.mode2d!r}")
        if self.allocation not in ALLOCATIONS:
            raise ValueError(f"allocation must be one of {', '.join(ALLOCATIONS)}, got {self.allocation!r}")


def write_dat(path: Path, array: np.ndarray) -> None:
    np.ascontiguousarray(array, dtype="<f8").tofile(path)


def read_dat(path: Path, width: int, rows: int | None = None, what: str = "array") -> np.ndarray:
    """A raw float64 file as [-1, width]; a size that does not fit is a UserError naming the file."""
    path = Path(path)
    try:
        a = np.fromfile(path, dtype="<f8")
    except (FileNotFoundError, OSError) as e:
        raise UserError(f"{path}: cannot read {what} ({e.strerror or e})") from None
    if a.size == 0 or a.size % width:
        raise UserError(f"{path}: {a.size} values are not a whole number of {width}-value rows ({what})")
    a = a.reshape(-1, width)
    if rows is not None and len(a) != rows:
        raise UserError(f"{path}: {what} has {len(a)} rows, expected {rows}")
    return a


def _obstacle_summary(scene) -> list[dict]:
    return [{"name": o.name, "pos": list(o.pos), "quat": list(o.quat),
             "geoms": [{"kind": g.kind, "size": list(g.size), "pos": list(g.pos), "quat": list(g.quat)}
                       for g in o.geoms]} for o in scene.active_obstacles]


@register("mpnet")
class MPNetEncoder:
    """MPNet's obs_cloud/obc{i}.dat + e{i}/path{j}.dat layout (see the module docstring)."""

    Options = MPNetOptions

    def encode(self, dataset, out_dir, **options) -> Path:
        opts = parse_options("mpnet", MPNetOptions, options)
        ds = as_dataset(dataset)
        out = Path(out_dir)
        envs = ds.env_indices
        if not envs:
            raise UserError(f"{ds.root}: the dataset has no environments to encode")
        side, counts = [], []
        space = w = family = layout = None
        absent = None if opts.centres else "obs.dat and obs_perm2.dat not asked for (centres=false)"
        with atomic_dir(out, opts.overwrite, dataset_files(ds), "mpnet") as tmp:
            (tmp / "obs_cloud").mkdir()
            for i, k in progress(enumerate(envs), len(envs), "mpnet: encoding"):
                rec = ds.env(k)
                scene = rec.scene
                if space is None:
                    space, w = scene.space, workspace_dim(scene)
                    meta = scene.meta or {}
                    family = {"name": meta["family"], "params": meta.get("params", {})} if "family" in meta else None
                    if absent is None:
                        layout = layout_for(scene)
                        if isinstance(layout, str):
                            absent, layout = NO_LAYOUT.format(why=layout), None
                elif scene.space.to_dict() != space.to_dict():
                    raise UserError(f"{ds.shard_path(k)}: environment {k} has a {scene.space.kind} space unlike "
                                    f"the first environment's {space.kind}")
                cloud = obstacle_cloud(scene, opts.cloud_points, [opts.seed, k], mode2d=opts.mode2d,
                                       allocation=opts.allocation, dim=w)
                write_dat(tmp / "obs_cloud" / f"obc{i}.dat", cloud)
                (tmp / f"e{i}").mkdir()
                for j in range(len(rec.lengths)):
                    write_dat(tmp / f"e{i}" / f"path{j}.dat", rec.path(j))
                counts.append(len(rec.lengths))
                if layout is not None and (why := layout.add(scene)) is not None:
                    absent, layout = NO_LAYOUT.format(why=why), None
                side.append({"env": i, "dataset_env": k, "obstacles": _obstacle_summary(scene),
                             "scene": scene.to_dict()})
            if layout is not None and (why := check_envs(layout)) is not None:
                absent, layout = NO_LAYOUT.format(why=why), None
            table = layout.permutation_table() if layout is not None else None
            if layout is not None:
                write_files(tmp, layout, table)
            if opts.side:
                (tmp / "obstacles.json").write_text(json.dumps({"format": "mpnet-side", "envs": side}) + "\n")
            info = {"format": "mpnet", "version": VERSION, "space": space.to_dict(), "workspace_dim": w,
                    "cloud_points": opts.cloud_points, "envs": len(envs), "paths": counts,
                    "dataset_envs": envs, "dataset": str(ds.root.resolve()), "seed": opts.seed,
                    "family": family, "side": opts.side,
                    "obstacle_layout": layout.describe(table) if layout is not None else {"absent": absent}}
            (tmp / "info.json").write_text(json.dumps(info, indent=2) + "\n")
            (tmp / "README.txt").write_text(README.format(version=VERSION, N=opts.cloud_points, w=w, d=space.dim,
                                                          names=", ".join(space.names),
                                                          layout=readme_lines(layout, table) if layout is not None
                                                          else absent + "\n"))
        return out


def load_side(directory) -> dict[int, dict] | None:
    """{mpnet env i: side entry} from obstacles.json, or None for cloud-only data."""
    f = Path(directory) / "obstacles.json"
    if not f.is_file():
        return None
    data = read_json(f, "side file")
    try:
        return {int(e["env"]): e for e in data.get("envs", [])}
    except (AttributeError, KeyError, TypeError, ValueError):
        raise UserError(f"{f}: not an mpnet side file (expected {{\"envs\": [{{\"env\": i, ...}}, ...]}})") from None
