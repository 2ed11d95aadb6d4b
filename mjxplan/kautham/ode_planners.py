"""Kautham's ODE physics planners on mjxplan's MuJoCo physics expert.

Kautham's `KPIECECarPlanner` and `KnowledgeOrientedKPIECE2DPlanner`
(src/planner/omplOpenDE) plan a planar robot among bodies simulated by ODE:
OMPL's control KPIECE over the simulator's state, controls of `Control
Dimensions`, `Min/Max Control Steps` of `PropagationStepSize` seconds,
`Max Speed`, `Goal Bias`. Here the same problem runs on the physics expert
(physics.py: MuJoCo stepping, OMPL's control KPIECE1):

* the robot becomes an SE2 mobile base at its start height (yaw 0 = its Home
  orientation), driven as a unicycle (2 controls: forward speed, turn rate)
  or holonomically (3), bounded by `Max Speed`;
* obstacles become pushable free bodies with their URDF mass (read as
  physics, `formats.urdf_inertials`: invalid ones named), except those whose
  names say they are fixed structure (wall, floor, ground, table, kitchen,
  shelf), which stay static, as Kautham's demos pin them;
* ODE's solver settings (`Error Reduction Parameter`, `Constraint Force
  Mixing`, `Max Contacts`) have no MuJoCo counterpart and are ignored (logged).

The query's start and goal are the robot's x, y (the goal region is the
pose distance, as for every control expert).

`KPIECEChainPlanner` (a fixed-base chain: joint velocity servos, the goal on
its final link's position) is kautham.ode_chain on dynamics.chain.
"""
from __future__ import annotations

import logging
import math
from dataclasses import replace

import numpy as np

from ..errors import UserError
from ..experts.ompl_planners import ODE_ON_PHYSICS

log = logging.getLogger("mjxplan")

ODE_PLANNERS = ODE_ON_PHYSICS
STATIC_WORDS = ("wall", "floor", "ground", "table", "kitchen", "shelf")
_HONOURED = ("max planning time", "control dimensions", "min control steps", "max control steps",
             "propagationstepsize", "max speed", "goal bias")
_IGNORED = ("error reduction parameter", "constraint force mixing", "max contacts", "speed factor",
            "only final link position?")


def _link_masses(body_meta: dict, models_dir: str) -> dict:
    """{link: URDF mass} of a body's model (links whose inertial is invalid are named and left out)."""
    from pathlib import Path

    from ..formats import urdf_inertials
    from ..formats.models import safe_parse_xml

    p = Path(models_dir) / str(body_meta.get("model", ""))
    if p.suffix.lower() != ".urdf" or not p.is_file():
        return {}
    root = safe_parse_xml(p, what="URDF")
    out = {}
    for link in root.findall("link"):
        for el in link.findall("inertial"):
            why, clean = urdf_inertials.check_inertial(el)
            if why is None:  # as Kautham hands ODE the URDF mass, whatever the model's scale
                out[str(link.get("name"))] = out.get(str(link.get("name")), 0.0) + clean["mass"]
            else:
                log.warning("%s: link %s: %s; its mass is left out", p, link.get("name"), why)
    return out


def _mass(body_meta: dict, models_dir: str) -> float | None:
    return sum(_link_masses(body_meta, models_dir).values()) or None


def _physics_obstacles(scene) -> list:
    """The obstacles as pushable free bodies with their URDF mass, fixed structure (STATIC_WORDS) static."""
    k = scene.meta.get("kautham", {})
    obstacles = []
    for ob, d in zip(scene.obstacles, k.get("obstacles", [{}] * len(scene.obstacles))):
        fixed = any(w in ob.name.lower() for w in STATIC_WORDS)
        if fixed or not ob.active:
            obstacles.append(replace(ob, movable=False))
            continue
        m = _mass(d, k.get("models_dir", ""))
        obstacles.append(replace(ob, movable=True, mass=m or ob.mass))
    return obstacles


def physics_scene(scene, config=None):
    """(physics Scene, start, goal) for a Kautham ODE problem's scene: a planar robot's (x, y, yaw), or a
    fixed-base chain's joint values (kautham.ode_chain). `config`: the expert's (ode_config), which says
    which robot its planner drives."""
    from ..dynamics.chain import is_chain
    from ..scene import Robot
    from .writing import _bake
    from ..spaces import Space

    r = scene.robot
    drive = (config.params.get("drive") if config is not None else None) or ("joints" if is_chain(scene) else None)
    if drive == "joints" or is_chain(scene):
        if not is_chain(scene):
            raise UserError(f"scene {scene.name!r}: KPIECEChainPlanner needs a fixed-base jointed robot "
                            f"(its controls move a {r.mobile} base)")
        if drive != "joints":
            raise UserError(f"scene {scene.name!r}: the robot is a fixed-base chain: Kautham's KPIECEChainPlanner "
                            "plans it, not a planar robot's ODE planner")
        from .ode_chain import chain_scene

        k = scene.meta.get("kautham", {})
        masses = _link_masses(k.get("robot", {}), k.get("models_dir", ""))
        return chain_scene(scene, _physics_obstacles(scene), masses, config.params if config is not None else {})
    if r.mjcf is not None or r.mobile not in ("R2", "R3", "SE2"):
        raise UserError(f"scene {scene.name!r}: Kautham's ODE planners here need a rigid planar robot "
                        f"(its controls move {r.mobile} {'joints' if r.mjcf else 'base'})")
    if scene.query is None:
        raise UserError(f"scene {scene.name!r}: the problem has no query")
    s, g = np.asarray(scene.query.start), np.asarray(scene.query.goal)
    z0 = float(s[2]) if r.mobile == "R3" else float(r.base_pos[2])
    yaw0 = (float(s[2]), float(g[2])) if r.mobile == "SE2" else (0.0, 0.0)
    robot = Robot(r.name, geoms=tuple(_bake(r.geoms, r.base_quat)), mobile="SE2", base_pos=(0.0, 0.0, z0))
    obstacles = _physics_obstacles(scene)
    space = Space("SE2", tuple(scene.space.low[:2]), tuple(scene.space.high[:2]))
    start, goal = np.array([s[0], s[1], yaw0[0]]), np.array([g[0], g[1], yaw0[1]])
    ps = replace(scene, robot=robot, obstacles=tuple(obstacles), space=space, query=None,
                 meta={**scene.meta, "physics": {"goal": "robot"}})
    return ps.with_query(start, goal), start, goal


def ode_config(planner_meta: dict, time_limit=None):
    """ControlExpertConfig of the physics expert for a Kautham ODE planner's parameters (a bad value: one-line
    UserError)."""
    from ..experts.control import ControlExpertConfig

    name = str(planner_meta.get("name", ""))
    if name not in ODE_PLANNERS:
        raise UserError(f"planner {name!r} is not one of Kautham's ODE planners ({', '.join(ODE_PLANNERS)})")
    planner, drive = ODE_PLANNERS[name]
    p = {" ".join(str(k).lstrip("_").split()).lower(): v for k, v in (planner_meta.get("parameters") or {}).items()}

    def num(key, default):
        try:
            return float(p[key]) if key in p else default
        except (TypeError, ValueError):
            raise UserError(f"Kautham planner {name!r}: parameter {key!r} = {p[key]!r} is not a number") from None

    if drive == "joints":  # KPIECEChainPlanner (kautham.ode_chain)
        from .ode_chain import chain_params

        params = chain_params(p, num)
    else:
        dims = int(num("control dimensions", 2 if drive == "unicycle" else 3))
        if dims not in (2, 3):
            raise UserError(f"Kautham planner {name!r}: Control Dimensions {dims}: the physics expert drives 2 "
                            "(unicycle) or 3 (holonomic) controls")
        params = {"drive": "unicycle" if dims == 2 else "holonomic"}
    honoured = set(_HONOURED) | ({"only final link position?"} if drive == "joints" else set())
    ignored = [k for k in p if k in _IGNORED and k not in honoured]
    if ignored:
        log.info("Kautham planner %s: ODE settings without a MuJoCo counterpart ignored: %s", name, ", ".join(ignored))
    unknown = [k for k in p if k not in honoured and k not in _IGNORED]
    if unknown:
        log.info("Kautham planner %s: parameters it does not have, ignored: %s", name, ", ".join(unknown))
    for key in ("min control steps", "max control steps"):
        if key in p and (num(key, 1) != int(num(key, 1)) or num(key, 1) < 1):
            raise UserError(f"Kautham planner {name!r}: {key!r} = {p[key]!r} must be a whole number of steps, "
                            "at least 1")
    lo, hi = int(num("min control steps", 1)), int(num("max control steps", 10))
    if hi < lo:
        raise UserError(f"Kautham planner {name!r}: Max Control Steps {hi} is below Min Control Steps {lo}")
    for key in ("propagationstepsize", "max speed", "max planning time"):
        if key in p and not (math.isfinite(num(key, 1.0)) and num(key, 1.0) > 0):
            raise UserError(f"Kautham planner {name!r}: parameter {key!r} = {p[key]!r} must be positive")
    bias = num("goal bias", 0.05)
    if not 0 <= bias <= 1:
        raise UserError(f"Kautham planner {name!r}: Goal Bias {bias:g} must be in [0, 1]")
    if abs(bias - 0.05) > 1e-12:
        log.warning("Kautham planner %s: Goal Bias %g: the ompl wheel's control KPIECE1 has no setter and keeps "
                    "OMPL's 0.05", name, bias)
    return ControlExpertConfig(planner=planner, model="physics",
                               time_limit=float(time_limit or num("max planning time", 10.0)),
                               propagation_step=num("propagationstepsize", 0.05), min_duration=lo,
                               max_duration=hi, speed=num("max speed", 1.0), turn=1.0,
                               goal_bias=bias, params=params)
