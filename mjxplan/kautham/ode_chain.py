"""Kautham's `KPIECEChainPlanner` on the physics expert: a fixed-base chain among pushable objects.

Kautham (src/planner/omplOpenDE: PlanarChainEnvironment, KauthamDEGoalRegion,
KPIECEChainPlanner) simulates the chain in ODE and plans with OMPL's control
KPIECE1. What it does, and what runs here (dynamics.chain):

* controls: Kautham's chain has 2 controls, one per hinge of its first two
  joints, applied as ODE hinge motors (target velocity `angle - u`, at most
  100 N m) with hard-coded bounds; `Control Dimensions` and `Max Speed` are
  read but not used by its chain. Here the first `Control Dimensions` planned
  joints carry velocity servos (force-limited to Kautham's 100 N m) whose
  targets are the controls, within +-`Max Speed` rad/s; the file's parameters
  thus say what they name. Further planned joints (the demo's gripper) are
  passive, held by their limits and damping.
* goal: with `only final link position?` = 1, the final link's x, y within
  0.05 (Kautham's threshold, scene units) of where that link is at the goal
  configuration; Kautham's final link is its 4th body (base, two links, the
  gripper), here the chain's 4th link in tree order (its last when it has
  fewer). With 0, Kautham's loop measures its first body only (the fixed
  base, never reached): here every link's x, y near its goal place (summed).
* state distance and KPIECE's projection: the final link's position, as
  Kautham's PlanarChainStateSpace and its projection (cells of 1/20 of the
  workspace instead of Kautham's 1 unit).
* self-collision: none (the links collide with objects and are checked
  against static obstacles); ODE ignores bodies joined by a joint.
* masses: links and objects weigh their URDF masses (Kautham hands ODE the
  URDF mass whatever the scale); inertias follow from the geometry (the
  demo's URDF inertias are placeholders of 1 kg m^2).

The exported path holds the planned joints' values at every waypoint, the
taskfile Kautham's controls of them (service.Problem.write_taskfile).
"""
from __future__ import annotations

import logging
from dataclasses import replace

import mujoco
import numpy as np

from ..errors import UserError

log = logging.getLogger("mjxplan")

GOAL_THRESHOLD = 0.05  # KauthamDEGoalRegion::setThreshold
FINAL_BODY = 3  # Kautham's chain goal and projection read body 3 (its 4th)


def chain_links(robot) -> list[str]:
    """The chain's links (MJCF bodies) in tree order."""
    spec = mujoco.MjSpec.from_string(robot.mjcf)
    return [b.name for b in spec.bodies if b.name and b.name != "world"]


def final_link(robot) -> str:
    links = chain_links(robot)
    if not links:
        raise UserError(f"robot {robot.name!r}: its model has no links")
    return links[FINAL_BODY] if len(links) > FINAL_BODY else links[-1]


def chain_scene(scene, obstacles, link_masses: dict, params: dict):
    """(physics Scene, start joints, goal joints) of a Kautham chain problem.

    `obstacles`: the scene's obstacles as physics bodies (kautham.ode_planners);
    `params`: the expert's chain settings (`driven`, `only_final_link`).
    """
    r = scene.robot
    if scene.query is None:
        raise UserError(f"scene {scene.name!r}: the problem has no query")
    driven = int(params.get("driven", 2))
    if not 1 <= driven <= len(r.joints):
        raise UserError(f"Kautham planner KPIECEChainPlanner: Control Dimensions {driven}: the chain "
                        f"{r.name!r} plans {len(r.joints)} joints ({', '.join(r.joints)})")
    tip = final_link(r)
    links = chain_links(r)
    goal = f"link:{tip}" if params.get("only_final_link", True) else "link:" + ",".join(links)
    k = scene.meta.get("kautham", {}).get("robot", {})
    lim = k.get("limits", {})
    if "X" in lim and "Y" in lim:  # objects stay within the robot's X/Y limits (the problem's workspace)
        workspace = [[float(lim["X"][0]), float(lim["Y"][0])], [float(lim["X"][1]), float(lim["Y"][1])]]
    else:
        workspace = [list(scene.bounds_low[:2]), list(scene.bounds_high[:2])]
    log.info("KPIECEChainPlanner: controls drive %s (velocity servos); goal: %s within %g", ", ".join(r.joints[:driven]),
             "link " + tip if goal == f"link:{tip}" else "every link", params.get("goal_threshold", GOAL_THRESHOLD))
    physics = {"goal": goal, "tip": tip, "driven": driven, "link_masses": dict(link_masses), "workspace": workspace}
    s, g = np.asarray(scene.query.start, dtype=float), np.asarray(scene.query.goal, dtype=float)
    # links do not collide with each other: ODE skips bodies joined by a joint, and MuJoCo's parent filter does
    # not apply to a link whose parent is welded to the world (the demo's base box overlaps its first link)
    robot = replace(r, self_collision=False)
    ps = replace(scene, robot=robot, obstacles=tuple(obstacles), query=None, meta={**scene.meta, "physics": physics})
    return ps.with_query(s, g), s, g


def chain_params(p: dict, num) -> dict:
    """The chain's expert params from Kautham's normalised parameters (`num(key, default)` reads a number)."""
    dims = num("control dimensions", 2)
    if dims != int(dims) or dims < 1:
        raise UserError(f"Kautham planner 'KPIECEChainPlanner': Control Dimensions {dims:g} must be a whole "
                        "number of driven joints, at least 1")
    onlyend = num("only final link position?", 1)
    if onlyend not in (0, 1):
        raise UserError(f"Kautham planner 'KPIECEChainPlanner': 'only final link position?' = {onlyend:g} must be 0 or 1")
    return {"drive": "joints", "driven": int(dims), "only_final_link": bool(onlyend), "goal_threshold": GOAL_THRESHOLD}
