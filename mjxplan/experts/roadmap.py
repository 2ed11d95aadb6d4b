"""The roadmap expert's settings, its batched validity checkers, and its registration as an expert kind.

The planning itself (many environments per batch, all their queries) runs in generation as an
executor (`mjxplan.generation.roadmap`); the array core is `roadmap_graph`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

from ..errors import UserError
from . import roadmap_graph as rg

PLANNER = "RoadmapPRMstar"


def _h(default, help: str):
    return field(default=default, metadata={"help": help})


@dataclass(frozen=True)
class RoadmapConfig:
    """Settings of the roadmap expert (roadmap.*)."""

    n: int = _h(1000, "roadmap vertices per environment (valid states)")
    k: int = _h(0, "neighbours per vertex (0: PRM*'s e(1 + 1/d) log n)")
    radius: float = _h(0.0, "connect all vertices within this distance instead (0: off; at most 4k neighbours)")
    sampler: str = _h("uniform", "vertex sampler: uniform | halton")
    shortcut_passes: int = _h(60, "random-pair shortcut passes over every answer (0: off)")
    grow: int = _h(64, "extra states sampled around the start and the goal of an unanswered query")
    envs_per_batch: int = _h(1, "environments planned together (one vmapped batch)")
    fallback: bool = _h(True, "plan queries the roadmap cannot answer with OMPL")
    fallback_planner: str = _h("RRTstar", "OMPL planner of the fallback")
    fallback_iterations: int = _h(1000, "iteration budget of the fallback planner")
    graph: str = _h("auto", "shortest paths: scipy | jax | auto (scipy on the CPU backend)")
    checker: str = _h("auto", "batched validity: cpu (MuJoCo C) | mjx | primitive (analytic boxes/spheres/capsules) | "
                              "auto (cpu on the CPU backend; primitive, else mjx, on an accelerator)")


def validate_roadmap(cfg: RoadmapConfig) -> None:
    """One-line UserErrors naming the key."""
    for key in ("n", "envs_per_batch"):
        if getattr(cfg, key) <= 0:
            raise UserError(f"config key 'roadmap.{key}': must be positive, got {getattr(cfg, key)}")
    if cfg.k < 0 or (cfg.k == 0 and cfg.radius == 0 and cfg.n < 2):
        raise UserError(f"config key 'roadmap.k': must be positive (0: PRM*'s rule), got {cfg.k}")
    for key in ("shortcut_passes", "grow", "fallback_iterations"):
        if getattr(cfg, key) < 0:
            raise UserError(f"config key 'roadmap.{key}': must be zero or more, got {getattr(cfg, key)}")
    if not math.isfinite(cfg.radius) or cfg.radius < 0:
        raise UserError(f"config key 'roadmap.radius': must be zero or more, got {cfg.radius}")
    if cfg.sampler not in rg.SAMPLERS:
        raise UserError(f"config key 'roadmap.sampler': {cfg.sampler!r} is not one of {', '.join(rg.SAMPLERS)}")
    if cfg.fallback:
        from ..experts.ompl_planners import resolve_planner

        try:
            resolve_planner(cfg.fallback_planner)
        except (UserError, ValueError, KeyError) as e:
            raise UserError(f"config key 'roadmap.fallback_planner': {e}") from None
    if cfg.graph not in ("auto", "scipy", "jax"):
        raise UserError(f"config key 'roadmap.graph': {cfg.graph!r} is not one of auto, scipy, jax")
    if cfg.checker != "auto" and cfg.checker not in CHECKERS:
        raise UserError(f"config key 'roadmap.checker': {cfg.checker!r} is not one of auto, {', '.join(CHECKERS)}")


def roadmap_config(settings: dict | None) -> RoadmapConfig:
    """The typed settings of a config's `roadmap` section (checked)."""
    from .. import config as cfglib

    settings = {k: v for k, v in (settings or {}).items() if k != "backend"}  # backend: resolve's record
    cfg = cfglib.from_dict(RoadmapConfig, settings, prefix="roadmap.")
    validate_roadmap(cfg)
    return cfg


def backend() -> str:
    """The JAX backend that makes a roadmap run's bytes (recorded in the manifest)."""
    import jax

    return jax.default_backend()


def plans(scene) -> bool:
    """Straight-motion (geometric) scenes only: a control or physics family needs a robot model."""
    return not (scene.meta.get("control") or scene.meta.get("physics"))


def batch_only(checker, config):
    raise UserError("the roadmap expert plans whole datasets (mjxplan generate expert_kind=roadmap); for one "
                    "query use a geometric planner (e.g. PRMstar)")


def refuse_control(scene, family: str) -> None:
    if scene.meta.get("control") or scene.meta.get("physics"):
        raise UserError(f"scene family {family!r} is a control/physics family: expert_kind=roadmap plans straight "
                        f"motions only; use expert_kind=control or auto")


# -- batched validity of a group: name -> factory(scenes, margin, cpu_checkers) -> rg.Validity -------

def _cpu_validity(scenes, margin, checkers):
    return rg.CpuValidity(checkers)


def _mjx_validity(scenes, margin, checkers):
    from ..collision.mjx_checker import BatchChecker

    return rg.JaxValidity(BatchChecker(scenes, margin=margin).valid_jax, jit=False)


# another batched checker plugs in here (e.g. an analytic primitive checker: wrap its jittable
# `fn(env[B], q[B, d]) -> bool[B]` in rg.JaxValidity) and becomes `roadmap.checker=NAME`
def _primitive_validity(scenes, margin, checkers):
    from ..collision.primitive import PrimitiveBatchChecker

    return rg.JaxValidity(PrimitiveBatchChecker(scenes, margin=margin).valid_jax, jit=False)


CHECKERS = {"cpu": _cpu_validity, "mjx": _mjx_validity, "primitive": _primitive_validity}


def auto_checker(scenes, on_cpu: bool) -> str:
    """MuJoCo's C checker on the CPU backend; on an accelerator the analytic one where every scene is made of
    boxes, spheres and capsules, else MJX."""
    if on_cpu:
        return "cpu"
    from ..collision.primitive import supports

    return "primitive" if all(supports(s) for s in scenes) else "mjx"
