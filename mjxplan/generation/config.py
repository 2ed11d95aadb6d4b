"""Dataset generation: the config of a run and the `generate` entry point.

    import mjxplan
    ds = mjxplan.generate({"envs": 4, "expert": {"planner": "RRTConnect"}}, out="data/demo")
    for env in ds:                      # EnvRecord: scene, paths, lengths, meta
        for path in env: ...

The same run from the shell:

    mjxplan generate --out data/demo envs=4 expert.planner=RRTConnect scene.seats_max=12

`GenerateConfig` is a frozen dataclass; every field has a default, so an
empty config makes a small dataset on the default family. `resolve` checks a
config against the scene family, the planner registry and the codec
registry and fills in what the defaults leave open (the family's full
parameter set, the number of workers); the resolved config is what the
manifest records and what a resumed run must match.

The seed tool's JSON config (`Dimension`, `Number_Of_Env`, ...) is mapped
by `legacy_config`, so an old config file still runs.
"""
from __future__ import annotations

import dataclasses
import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .. import config as cfglib
from ..errors import UserError
from ..experts import ExpertConfig, kind_names

DEFAULT_FAMILY = "cleaning_robot"
DEFAULT_OUT = "dataset"
MAX_WORKERS = 64


def _h(default, help: str, **kw):
    if callable(default):  # a factory (dataclass type, dict, lambda)
        return field(default_factory=default, metadata={"help": help}, **kw)
    return field(default=default, metadata={"help": help}, **kw)


@dataclass(frozen=True)
class RayConfig:
    """Where and how environments run with executor=ray (never part of the data)."""

    address: str = _h("auto", "auto: the running cluster (RAY_ADDRESS, or one `ray start` made here); HOST:PORT "
                              "or ray://HOST:PORT: that cluster; local: start one on this machine for the run")
    num_cpus: float = _h(1.0, "CPUs each environment's task holds (OMPL experts plan on one core)")
    num_gpus: float = _h(0.0, "GPUs each environment's task holds (for GPU experts; 0: the task sees no GPU)")
    max_retries: int = _h(3, "reruns of a task whose worker process or node died, before it is reported lost")
    progress: bool = _h(True, "tasks report per-query progress to the driver (through one small actor)")


@dataclass(frozen=True)
class GenerateConfig:
    """One generation run: scenes, queries, expert, output."""

    scene: dict = _h(lambda: {"family": DEFAULT_FAMILY},
                     "scene family and its parameters: scene.family=NAME, scene.<parameter>=VALUE (listed below)")
    envs: int = _h(4, "number of environments (one shard each)")
    paths_per_env: int = _h(8, "expert paths per environment")
    expert: ExpertConfig = _h(ExpertConfig, "expert planner")
    expert_kind: str = _h("auto", "geometric: OMPL geometric planners on straight motions (expert.*); control: "
                                  "kinodynamic/physics planners on a robot model (control.*); auto: control for "
                                  "families that carry a robot model (cleaning_robot_unicycle, car, push); roadmap: "
                                  "batched PRM* roadmaps answering all queries of many environments at once "
                                  "(roadmap.*, JAX; geometric families)")
    control: dict = _h(dict, "control expert settings over the family's suggestion, e.g. control.planner=SST "
                             "control.time_limit=5 (fields of mjxplan.experts.control.ControlExpertConfig)")
    roadmap: dict = _h(dict, "roadmap expert settings, e.g. roadmap.n=2000 roadmap.envs_per_batch=8 (fields of "
                             "mjxplan.experts.roadmap.RoadmapConfig)")
    seed: int = _h(0, "run seed; environment, query and planner seeds derive from it")
    workers: int = _h(0, "worker processes (0: one per core; with executor=ray: tasks at once, 0: twice what "
                         "the cluster's resources run at once); does not change the data")
    executor: str = _h("local", "what runs the environments: local (a process pool on this machine) or ray "
                                "(Ray tasks on a cluster, see ray.*; pip install -e '.[ray]'); does not change the data")
    ray: RayConfig = _h(RayConfig, "Ray executor settings (executor=ray)")
    min_distance: float = _h(0.0, "minimum start-goal distance, in the planning space's metric")
    margin: float = _h(0.0, "clearance: states closer than this to an obstacle are invalid")
    retries: int = _h(10, "new start/goal pairs tried when the planner fails on a query, before the path is skipped")
    recheck_resolution: float = _h(0.0, "resolution of the dense re-check of every stored path "
                                        "(fraction of the space extent; 0: half of expert.resolution)")
    encoder: str = _h("none", "encode the dataset at the end with this codec into OUT/encoded/NAME ('none': skip)")
    encoder_options: dict = _h(dict, "keyword options of the encoder")
    save_taskfiles: bool = _h(False, "also write a Kautham taskfile per path into OUT/taskfiles")


# -- the seed tool's config -------------------------------------------------

LEGACY_KEYS = {
    "dimension": "Dimension", "number_of_env": "Number_Of_Env", "number_of_paths": "Number_of_Paths",
    "number_of_obstacles": "Number_of_Obstacles", "size_of_obstacles": "Size_of_Obstacles",
    "format_dataset_file": "Format_Dataset_File", "should_save_taskfile": "Should_Save_Taskfile",
    "should_save_dataset": "Should_Save_DataSet",
    "should_visualize_path_and_obstaclecloud": "Should_Visualize_Path_and_ObstacleCloud",
}
# Dimension -> (family, obstacle-count parameter, obstacle-size mapping). The seed ran Kautham's
# boxes_world_R2 / _R3 problems (a point among boxes); its paper's study is the SE2 cleaning robot.
_LEGACY_DIMENSION = {
    "2": ("s2d", "blocks", lambda s: {"block_size": s}),
    "r2": ("s2d", "blocks", lambda s: {"block_size": s}),
    "3": ("c3d", "boxes", lambda s: {"half_min": s / 2, "half_max": s / 2}),
    "r3": ("c3d", "boxes", lambda s: {"half_min": s / 2, "half_max": s / 2}),
    "se2": ("cleaning_robot", None, lambda s: {"seat_size": s}),
}
_LEGACY_FORMATS = (".txt", ".npy", ".dat", "txt", "npy", "dat")


def _yes(value, key: str) -> bool:
    if isinstance(value, bool):
        return value
    if isinstance(value, str) and value.strip().lower() in ("y", "yes", "true", "n", "no", "false"):
        return value.strip().lower() in ("y", "yes", "true")
    raise UserError(f"legacy config key {key!r}: expected \"y\" or \"n\", got {value!r}")


def _count(value, key: str) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or int(value) != value:
        raise UserError(f"legacy config key {key!r}: expected an integer, got {value!r}")
    return int(value)


def legacy_config(data: dict) -> dict:
    """Map the seed tool's config keys onto GenerateConfig's; other dicts pass unchanged.

    Dimension 2 -> s2d (the seed's boxes_world_R2: a point among boxes), 3 -> c3d
    (boxes_world_R3), "SE2" -> cleaning_robot (the paper's study). Number_of_Obstacles
    and Size_of_Obstacles (side length) set the family's obstacle count and size;
    Should_Save_DataSet/Format_Dataset_File select the MPNet encoder (MPNet's own
    layout, raw float64 .dat files, whatever extension the seed used);
    Should_Save_Taskfile writes a taskfile per path; visualisation is ignored.
    """
    if not isinstance(data, dict):
        return data
    legacy = {k: v for k, v in data.items() if k.lower() in LEGACY_KEYS}
    if not legacy:
        return data
    out = {k: v for k, v in data.items() if k.lower() not in LEGACY_KEYS}
    get = {k.lower(): (k, v) for k, v in legacy.items()}

    def put(target: str, value, source: str):
        node = out
        *parents, last = target.split(".")
        for p in parents:
            node = node.setdefault(p, {})
            if not isinstance(node, dict):
                raise UserError(f"config key {p!r}: expected an object")
        if last in node:
            raise UserError(f"config: legacy key {source!r} and {target!r} both given")
        node[last] = value

    family = None
    if "dimension" in get:
        key, dim = get["dimension"]
        spec = _LEGACY_DIMENSION.get(str(dim).strip().lower())
        if spec is None:
            raise UserError(f"legacy config key {key!r}: {dim!r} is not supported (2, 3 or \"SE2\"; the seed's 1 "
                            f"ran 2 and 3 in turn: write one config per dimension)")
        family = spec
        put("scene.family", spec[0], key)
    if "number_of_env" in get:
        key, v = get["number_of_env"]
        put("envs", _count(v, key), key)
    if "number_of_paths" in get:
        key, v = get["number_of_paths"]
        put("paths_per_env", _count(v, key), key)
    if "number_of_obstacles" in get or "size_of_obstacles" in get:
        if family is None:
            fam = (out.get("scene") or {}).get("family", DEFAULT_FAMILY)
            family = next((s for s in _LEGACY_DIMENSION.values() if s[0] == fam), None)
            if family is None:
                raise UserError(f"legacy config: Number_of_Obstacles/Size_of_Obstacles need a Dimension "
                                f"(scene family {fam!r} has no legacy mapping)")
        if "number_of_obstacles" in get:
            key, v = get["number_of_obstacles"]
            n = _count(v, key)
            if family[1] is None:  # cleaning_robot: a fixed number of seats
                put("scene.seats_min", n, key)
                put("scene.seats_max", n, key)
            else:
                put(f"scene.{family[1]}", n, key)
        if "size_of_obstacles" in get:
            key, v = get["size_of_obstacles"]
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0 < v < math.inf:
                raise UserError(f"legacy config key {key!r}: expected a positive number, got {v!r}")
            for k, val in family[2](float(v)).items():
                put(f"scene.{k}", val, key)
    save_data = True
    if "should_save_dataset" in get:
        save_data = _yes(get["should_save_dataset"][1], get["should_save_dataset"][0])
    if "format_dataset_file" in get:
        key, v = get["format_dataset_file"]
        if not isinstance(v, str) or v.strip().lower() not in _LEGACY_FORMATS:
            raise UserError(f"legacy config key {key!r}: expected one of .txt, .npy, .dat, got {v!r}")
    if save_data and ("format_dataset_file" in get or "should_save_dataset" in get):
        put("encoder", "mpnet", get.get("format_dataset_file", get.get("should_save_dataset"))[0])
    if "should_save_taskfile" in get:
        key, v = get["should_save_taskfile"]
        put("save_taskfiles", _yes(v, key), key)
    return out


# -- resolution and validation ---------------------------------------------

def cpu_count() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def _positive(value, key: str, strict: bool = True) -> None:
    bad = not math.isfinite(value) or (value <= 0 if strict else value < 0)
    if bad:
        raise UserError(f"config key {key!r}: must be {'positive' if strict else 'zero or more'}, got {value!r}")


def family_of(cfg: GenerateConfig):
    """The scene family instance the config describes (parameters checked and typed)."""
    from ..scenes import get_family

    scene = dict(cfg.scene)
    name = scene.pop("family", DEFAULT_FAMILY)
    if not isinstance(name, str):
        raise UserError(f"config key 'scene.family': expected a string, got {name!r}")
    try:
        cls = get_family(name)
    except ValueError as e:
        raise UserError(f"config key 'scene.family': {e}") from None
    valid = {f.name for f in dataclasses.fields(cls) if not f.name.startswith("_")}
    for k in scene:
        if k not in valid:
            raise UserError(f"unknown config key 'scene.{k}': scene family {name!r} has no parameter {k!r}; "
                            f"valid: {', '.join(sorted(valid))}")
    return cfglib.from_dict(cls, scene, prefix="scene.")


def validate(cfg: GenerateConfig) -> None:
    """Counts, limits and names: one-line UserErrors naming the key."""
    for key in ("envs", "paths_per_env"):
        if getattr(cfg, key) < 1:
            raise UserError(f"config key {key!r}: must be at least 1, got {getattr(cfg, key)}")
    for key in ("workers", "retries", "seed"):
        if getattr(cfg, key) < 0:
            raise UserError(f"config key {key!r}: must be zero or more, got {getattr(cfg, key)}")
    if cfg.workers > max(MAX_WORKERS, 4 * cpu_count()):  # each is a process with its own compiled scene
        raise UserError(f"config key 'workers': {cfg.workers} worker processes on {cpu_count()} cores; "
                        f"use at most {max(MAX_WORKERS, 4 * cpu_count())} (0: one per core)")
    _positive(cfg.min_distance, "min_distance", strict=False)
    _positive(cfg.margin, "margin", strict=False)
    _positive(cfg.recheck_resolution, "recheck_resolution", strict=False)
    if cfg.recheck_resolution > 1:
        raise UserError(f"config key 'recheck_resolution': must be at most 1 (a fraction of the space extent), "
                        f"got {cfg.recheck_resolution!r}")
    if not cfg.executor or not isinstance(cfg.executor, str):
        raise UserError(f"config key 'executor': expected a name (local, ray), got {cfg.executor!r}")
    r = cfg.ray
    if not r.address.strip():
        raise UserError("config key 'ray.address': expected auto, local or HOST:PORT, got ''")
    _positive(r.num_cpus, "ray.num_cpus", strict=False)
    _positive(r.num_gpus, "ray.num_gpus", strict=False)
    if r.num_cpus == 0 and r.num_gpus == 0:
        raise UserError("config keys 'ray.num_cpus' and 'ray.num_gpus': a task must hold some CPU or GPU")
    if r.max_retries < 0:
        raise UserError(f"config key 'ray.max_retries': must be zero or more, got {r.max_retries}")
    e = cfg.expert
    if not math.isfinite(e.clearance) or (e.clearance < 0 and e.clearance != -1):
        raise UserError(f"config key 'expert.clearance': must be -1 (automatic), 0 (off) or a positive finite "
                        f"distance, got {e.clearance!r}")
    _positive(e.time_limit, "expert.time_limit")
    _positive(e.resolution, "expert.resolution")
    if getattr(e, "iterations", 0) < 0:
        raise UserError(f"config key 'expert.iterations': must be zero or more, got {e.iterations}")
    if cfg.expert_kind != "auto" and cfg.expert_kind not in kind_names():
        raise UserError(f"config key 'expert_kind': {cfg.expert_kind!r} is not one of auto, {', '.join(kind_names())}")
    if not isinstance(cfg.control, dict):
        raise UserError(f"config key 'control': expected an object, got {cfg.control!r}")
    if cfg.expert_kind == "roadmap" or cfg.roadmap:
        from ..experts.roadmap import roadmap_config

        roadmap_config(cfg.roadmap)
    # the planner's name and parameters are checked by make_expert in the pre-flight (run.preflight)
    if cfg.encoder != "none":
        from ..codecs import get_encoder

        get_encoder(cfg.encoder)  # unknown names list the registered codecs


@dataclass(frozen=True)
class ResolvedConfig:
    """A validated run, as the workers receive it (frozen, picklable); `to_json()` is what the manifest records."""

    family: Any
    """The scene family instance, its parameters typed and checked."""
    envs: int
    paths_per_env: int
    expert: ExpertConfig
    """The geometric expert's settings."""
    expert_kind: str
    """auto | a registered expert kind (`mjxplan.experts.kind_names()`)."""
    control: dict
    """Overrides of the control expert's settings over the family's suggestion."""
    roadmap: dict
    """The roadmap expert's settings (resolved in full, with the JAX backend, for expert_kind=roadmap)."""
    seed: int
    workers: int
    """Worker processes (resolved: never 0 for the local pool; with Ray 0 means as many as the cluster holds)."""
    min_distance: float
    margin: float
    retries: int
    recheck_resolution: float
    """Resolution of the dense re-check (resolved: never 0)."""
    encoder: str
    encoder_options: dict
    save_taskfiles: bool
    executor: str
    """local | ray | a registered executor (`mjxplan.generation.executors.EXECUTORS`)."""
    ray: RayConfig

    def to_json(self) -> dict:
        """The JSON form, in GenerateConfig's key order (`scene` holds the family name and parameters)."""
        data = {"scene": {"family": self.family.family_name, **cfglib.to_dict(self.family)}}
        for f in dataclasses.fields(GenerateConfig):
            if f.name != "scene" and not (f.name == "roadmap" and not self.roadmap):  # other experts' manifests
                data[f.name] = getattr(self, f.name)                                 # stay as they were
        return json.loads(json.dumps(data, default=cfglib.to_dict))

    def identity(self) -> dict:
        """The part of the JSON form that determines the data (workers, executor and ray do not)."""
        return identity(self.to_json())

    @classmethod
    def from_json(cls, data: dict) -> "ResolvedConfig":
        """A resolved config back from a manifest's `config`."""
        data = dict(data)
        workers = data.pop("workers", None)
        return resolve(cfglib.from_dict(GenerateConfig, data), workers=workers)


def resolve(cfg: GenerateConfig, workers: int | None = None) -> ResolvedConfig:
    """Validate a config against the family, planner and codec registries and fill in what defaults leave open."""
    validate(cfg)
    values = {f.name: getattr(cfg, f.name) for f in dataclasses.fields(GenerateConfig) if f.name != "scene"}
    # on Ray, 0 workers leaves the concurrency to the cluster's size (the executor reads it)
    values["workers"] = workers or cfg.workers or (cpu_count() if cfg.executor == "local" else 0)
    values["recheck_resolution"] = cfg.recheck_resolution or cfg.expert.resolution / 2
    if cfg.expert_kind == "roadmap":  # typed settings in full, and the backend that makes the bytes
        from ..experts.roadmap import backend, roadmap_config

        values["roadmap"] = {**cfglib.to_dict(roadmap_config(cfg.roadmap)), "backend": backend()}
    return ResolvedConfig(family=family_of(cfg), **values)


RUN_ONLY = ("workers", "executor", "ray")
"""Keys of a resolved config that say how a run goes, not what it makes: runs differing only there resume each other."""


def identity(resolved: dict) -> dict:
    """The part of a resolved config's JSON form that determines the data (RUN_ONLY keys do not)."""
    return {k: v for k, v in resolved.items() if k not in RUN_ONLY}


def as_config(config: Any) -> GenerateConfig:
    """GenerateConfig from a config, a dict (new or legacy keys) or a JSON file path."""
    if isinstance(config, GenerateConfig):
        return config
    if config is None:
        return GenerateConfig()
    if isinstance(config, (str, Path)):
        return load_config(config)
    if isinstance(config, dict):
        return cfglib.from_dict(GenerateConfig, legacy_config(config))
    raise UserError(f"generate: config must be a GenerateConfig, a dict or a JSON file path, "
                    f"got {type(config).__name__}")


def load_config(path=None, overrides=()) -> GenerateConfig:
    """Defaults <- JSON file (new or legacy keys) <- dotted overrides."""
    return cfglib.load(GenerateConfig, path, list(overrides), legacy=legacy_config)


def help_text(family: str | None = None) -> str:
    """Every key with its default and meaning, then the scene parameters of `family` (default: the default
    family) and the other families' parameter names."""
    from ..scenes import FAMILIES, family_params

    family = family or DEFAULT_FAMILY
    rows = [(f"scene.{f.name}", repr(f.default), f"({_type_name(f.type)}) " + f.metadata.get("help", ""))
            for f in family_params(family)]
    from ..experts.roadmap import RoadmapConfig

    lines = [cfglib.help_text(GenerateConfig), "", "roadmap expert settings (expert_kind=roadmap roadmap.<field>=VALUE):",
             *(f"  {line.strip()}" for line in cfglib.help_text(RoadmapConfig).splitlines()), "",
             f"scene parameters (scene.<parameter>=VALUE) of {family}:"]
    w = max((len(r[0]) for r in rows), default=0)
    lines += [f"  {k:<{w}}  {d:<8}  {h}" for k, d, h in rows]
    others = [n for n in sorted(FAMILIES) if n != family]
    if others:
        lines += ["", "other families (scene.family=NAME; --help scene.family=NAME for details) and their parameters:"]
        lines += [f"  {n}: {', '.join(f.name for f in family_params(n))}" for n in others]
    return "\n".join(lines)


def _type_name(tp) -> str:
    return tp if isinstance(tp, str) else getattr(tp, "__name__", str(tp))
