"""A planning problem driven with Kautham's verbs, so Kautham scripts port line by line.

    import mjxplan
    p = mjxplan.open_problem("OMPL_RRTconnect_boxes_world_R2.xml")   # or a Scene
    p.set_planner_by_name("omplRRTConnect")
    p.set_planner_parameter("_Max Planning Time", 2.0)
    p.set_query([0.6, 0.1], [0.85, 0.85])        # Kautham's normalized controls
    if p.solve():
        path = p.get_path()                      # [T, d] configuration coordinates
    p.close_problem()

Kautham service -> method: OpenProblem -> `open_problem`, CloseProblem ->
`close_problem`, SetPlannerByName, SetPlannerParameter, SetQuery, Solve,
GetPath, CheckCollision, SetRobotsConfig, GetObstaclePos, SetObstaclePos,
AttachObstacle2RobotLink, DetachObstacle, SetRobControls,
GetLastPlanComputationTime -> the snake_case names.

Configurations: every method taking one accepts Kautham's normalized
controls or configuration coordinates (`scene.space`: x, y[, z][, yaw |
qx qy qz qw] or joint values). `controls=None` means the problem's default:
controls for a problem read from a Kautham file (as Kautham's services),
configuration coordinates otherwise; pass `controls=True/False` to choose.

As Kautham's services: `check_collision` answers Kautham's `collisionFree`
(True when the configuration is free); obstacles and robots are named or
indexed (robot 0, obstacle i = the i-th obstacle of the problem, link 0 =
the robot's base); obstacle poses are x y z qx qy qz qw.

Attaching an obstacle to a robot link moves its geoms into that link (posed
in the link frame at the robot's current configuration) for every collision
check and plan, until `detach_obstacle`, which leaves it where the link has
carried it. Attachments are recorded (`attachments`) and written as
`<Transfer>` blocks by `write_taskfile`.
"""
from __future__ import annotations

import logging
import shutil
import tempfile
from dataclasses import dataclass, replace
from pathlib import Path

import mujoco
import numpy as np
from lxml import etree

from ..errors import UserError
from ..formats.safe_xml import safe_parse_xml
from ..rotations import qconj, qmul, rotate
from ..experts import ExpertConfig, PlanResult, make_expert, planner_spec, resolve_planner
from . import problem_file
from .planners import apply_kautham_parameter, kautham_defaults, kautham_parameters
from ..scene import Obstacle, Robot, Scene
from ..collision.checker import Checker

log = logging.getLogger("mjxplan")
# ExpertConfig fields that set_planner_parameter accepts by name
_CONFIG_FIELDS = {"time_limit": float, "iterations": int, "simplify": bool, "resolution": float,
                  "incremental": bool, "objective": str}


def _unit(q) -> np.ndarray:
    q = np.asarray(q, dtype=float)
    n = np.linalg.norm(q)
    if not n > 0 or not np.isfinite(n):
        raise UserError(f"quaternion {q.tolist()} is not a rotation")
    return q / n


@dataclass(frozen=True)
class Attached:
    """An obstacle carried by a robot link: its geoms in the link frame."""

    obstacle: str
    robot: int
    link: int
    link_name: str
    pos: tuple  # the obstacle's frame in the link frame
    quat: tuple  # (w, x, y, z)
    geoms: tuple  # the obstacle's geoms posed in the link frame


def is_kautham_scene(scene: Scene) -> bool:
    k = scene.meta.get("kautham")
    return isinstance(k, dict) and "robot" in k


def open_problem(path_or_scene, *, seed: int = 0, backend: str = "cpu") -> "Problem":
    """Kautham's OpenProblem: a problem file (Kautham XML or scene JSON) or a Scene."""
    if isinstance(path_or_scene, Problem):
        return path_or_scene
    if isinstance(path_or_scene, Scene):
        return Problem(path_or_scene, seed=seed, backend=backend)
    path = Path(path_or_scene)
    if not path.is_file():
        raise UserError(f"{path}: problem file not found")
    if path.suffix.lower() == ".json":
        import json

        try:
            scene = Scene.from_dict(json.loads(path.read_text()))
        except (ValueError, KeyError, TypeError) as e:
            raise UserError(f"{path}: not a scene JSON file ({e})") from None
    else:
        scene = problem_file.load(path)
    return Problem(scene, source=str(path), seed=seed, backend=backend)


class Problem:
    """One scene, its query, planner settings, obstacle poses and attachments."""

    def __init__(self, scene: Scene, source: str | None = None, seed: int = 0, backend: str = "cpu"):
        self.source = source
        self.seed = int(seed)
        self.backend = backend
        self._scene = scene
        self.kautham = is_kautham_scene(scene)
        self.controls = self.kautham  # default coordinates of the verbs' arguments
        self.attached: dict[str, Attached] = {}
        self.attachments: list[dict] = []  # history: attach/detach events (for taskfiles)
        meta = scene.meta.get("planner")
        self._planner_error = None  # the file's planner, when this OMPL wheel cannot run it
        try:
            self.config = self._config_from_meta(meta) if meta else ExpertConfig()
        except UserError as e:  # e.g. a control planner (omplcRRTcar): the problem still opens
            self.config, self._planner_error = ExpertConfig(), f"{source or scene.name}: {e}"
            log.info("%s; set_planner_by_name picks another", self._planner_error)
        if scene.query is not None:
            self._query = (np.asarray(scene.query.start, float), np.asarray(scene.query.goal, float))
            self._config_q = self._query[0].copy()
        else:
            self._query = None
            self._config_q = self._centre()
        self._checker: Checker | None = None
        self._expert = None
        self._result: PlanResult | None = None
        self._solves = 0
        self.closed = False

    # -- internals ------------------------------------------------------------
    def _alive(self):
        if self.closed:
            raise UserError("the problem is closed (close_problem was called)")

    def _config_from_meta(self, meta: dict) -> ExpertConfig:
        cfg, skipped = kautham_parameters(meta)
        return cfg

    def _centre(self) -> np.ndarray:
        s = self._scene.space
        pos = (np.asarray(s.low) + np.asarray(s.high)) / 2
        if s.kind == "SE2":
            return np.concatenate([pos, [0.0]])
        if s.kind == "SE3":
            return np.concatenate([pos, [0.0, 0.0, 0.0, 1.0]])
        return pos

    @property
    def space(self):
        return self._scene.space

    @property
    def scene(self) -> Scene:
        """The scene as planned: attached obstacles are part of the robot."""
        if not self.attached:
            return self._scene
        robot = self._scene.robot
        for a in self.attached.values():
            robot = _add_to_link(robot, a.link_name, a.geoms)
        obstacles = tuple(replace(o, active=False) if o.name in self.attached else o for o in self._scene.obstacles)
        return replace(self._scene, robot=robot, obstacles=obstacles)

    @property
    def base_scene(self) -> Scene:
        """The scene with every obstacle as an obstacle (attached ones where they were attached)."""
        return self._scene

    def _invalidate(self):
        if self._expert is not None:
            self._expert.close()
        self._checker = self._expert = None

    @property
    def checker(self) -> Checker:
        if self._checker is None:
            self._checker = Checker(self.scene, backend=self.backend)
        return self._checker

    def _to_config(self, values, controls, what: str) -> np.ndarray:
        use = self.controls if controls is None else bool(controls)
        try:
            v = np.asarray(values, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            raise UserError(f"{what}: {values!r} is not a list of numbers") from None
        if use:
            if not self.kautham:
                raise UserError(f"{what}: scene {self._scene.name!r} has no Kautham control mapping; "
                                "give configuration coordinates (controls=False)")

            return np.asarray(problem_file.controls_to_config(self._scene, v), dtype=float)
        s = self.space
        if len(v) != s.dim:
            raise UserError(f"{what}: {len(v)} values given, the {s.kind} space needs {s.dim} ({', '.join(s.names)})")
        if not np.all(np.isfinite(v)):
            raise UserError(f"{what}: values must be finite, got {v.tolist()}")
        return s.normalize(v)

    def _from_config(self, q, controls):
        use = self.controls if controls is None else bool(controls)
        if not use:
            return np.asarray(q, dtype=float)
        if not self.kautham:
            raise UserError(f"scene {self._scene.name!r} has no Kautham control mapping; use controls=False")

        return np.asarray(problem_file.config_to_controls(self._scene, q), dtype=float)

    def _obstacle(self, obstacle) -> Obstacle:
        obs = self._scene.obstacles
        if isinstance(obstacle, (int, np.integer)) and not isinstance(obstacle, bool):
            if 0 <= obstacle < len(obs):
                return obs[int(obstacle)]
            raise UserError(f"no obstacle {int(obstacle)}; the problem has obstacles 0..{len(obs) - 1}")
        for o in obs:
            if o.name == obstacle:
                return o
        raise UserError(f"no obstacle {obstacle!r}; valid: {', '.join(o.name for o in obs)}")

    def _replace_obstacle(self, new: Obstacle):
        obs = tuple(new if o.name == new.name else o for o in self._scene.obstacles)
        self._scene = replace(self._scene, obstacles=obs)
        self._invalidate()

    def _robot_index(self, robot) -> int:
        if robot in (0, self._scene.robot.name):
            return 0
        raise UserError(f"no robot {robot!r}; the problem has robot 0 ({self._scene.robot.name!r})")

    def link_names(self) -> list[str]:
        """Link i of the robot (Kautham's link index): 'base' or the model's bodies in order."""
        return [label for label, _ in _links(self._scene.robot)]

    def link_pose(self, link, q=None) -> tuple[np.ndarray, np.ndarray]:
        """World pose (position, quaternion w x y z) of a robot link at configuration q (default: current)."""
        names = _links(self._scene.robot)
        i = self._link_index(link)
        q = self._config_q if q is None else np.asarray(q, float)
        return _body_pose(self.scene, names[i][0], q)

    def _link_index(self, link) -> int:
        names = [n for n, _ in _links(self._scene.robot)]
        if isinstance(link, (int, np.integer)) and not isinstance(link, bool):
            if 0 <= link < len(names):
                return int(link)
        elif link in names:
            return names.index(link)
        raise UserError(f"robot {self._scene.robot.name!r} has no link {link!r}; links: "
                        + ", ".join(f"{i}={n}" for i, n in enumerate(names)))

    # -- Kautham verbs ---------------------------------------------------------
    def close_problem(self) -> bool:
        """Kautham's CloseProblem: free the models and planner; further calls raise."""
        if not self.closed:
            self._invalidate()
            self.closed = True
        return True

    def set_planner_by_name(self, name: str) -> bool:
        """Kautham's SetPlannerByName: an OMPL name (RRTConnect) or Kautham's (omplRRTConnect)."""
        self._alive()
        canonical = resolve_planner(str(name))
        self._planner_error = None
        if self.kautham:  # a new Kautham planner starts from Kautham's defaults
            self.config = kautham_defaults(canonical, self.config)
        else:
            self.config = replace(self.config, planner=canonical, params={})
        self._invalidate()
        return True

    def set_planner_parameter(self, name: str, value) -> bool:
        """Kautham's SetPlannerParameter: Kautham's names (Range, _Max Planning Time, ...),
        OMPL's (range, goal_bias, ...) or ExpertConfig's (time_limit, iterations, simplify, ...)."""
        self._alive()
        cfg = apply_kautham_parameter(self.config, name, value)
        if cfg is not None:
            self.config = cfg
        elif name in _CONFIG_FIELDS:
            kind = _CONFIG_FIELDS[name]
            try:
                v = (float(value) != 0) if kind is bool and not isinstance(value, str) else kind(value)
            except (TypeError, ValueError):
                raise UserError(f"planner parameter {name!r} needs {kind.__name__}, got {value!r}") from None
            self.config = replace(self.config, **{name: v})
        else:
            p = planner_spec(self.config.planner).param(str(name))  # UserError listing the valid names
            self.config = replace(self.config, params={**self.config.params,
                                                       p.name: p.coerce(value, self.config.planner)})
        from ..experts import validate_config

        validate_config(self.config)
        self._invalidate()
        return True

    def set_query(self, init, goal, controls: bool | None = None) -> bool:
        """Kautham's SetQuery. False (and the query unchanged) when init or goal collides."""
        self._alive()
        a = self._to_config(init, controls, "set_query init")
        b = self._to_config(goal, controls, "set_query goal")
        if not (self.checker.valid_one(a) and self.checker.valid_one(b)):
            return False
        self._query = (a, b)
        self._scene = self._scene.with_query(a, b)
        return True

    def solve(self, seed: int | None = None) -> bool:
        """Kautham's Solve: plan the query; True with a path (see get_path)."""
        self._alive()
        if self._query is None:
            raise UserError("no query: call set_query(init, goal) first")
        if self._planner_error:
            raise UserError(self._planner_error)
        if self._expert is None:
            self._expert = make_expert(self.checker, self.config)
        s = self.seed + self._solves if seed is None else int(seed)
        self._solves += 1
        self._result = self._expert.solve(self._query[0], self._query[1], seed=s)
        return self._result.solved

    @property
    def result(self) -> PlanResult | None:
        return self._result

    def get_path(self, controls: bool | None = None):
        """Kautham's GetPath: the last solution [T, d] (configuration coordinates by default), or None."""
        self._alive()
        if self._result is None or not self._result.solved:
            return None
        if controls:
            return np.stack([self._from_config(q, True) for q in self._result.path])
        return self._result.path.copy()

    def check_collision(self, config=None, controls: bool | None = None) -> bool:
        """Kautham's CheckCollision: True when the configuration is collision-free (`collisionFree`).

        Without a configuration: the robot's current one (set_robots_config).
        """
        self._alive()
        q = self._config_q if config is None else self._to_config(config, controls, "check_collision")
        return bool(self.checker.valid_one(q))

    def set_robots_config(self, config, controls: bool | None = None) -> bool:
        """Kautham's SetRobotsConfig: move the robot (attachments follow)."""
        self._alive()
        self._config_q = self._to_config(config, controls, "set_robots_config")
        return True

    def get_robots_config(self, controls: bool | None = None) -> np.ndarray:
        return self._from_config(self._config_q, controls)

    def get_obstacle_pos(self, obstacle) -> np.ndarray:
        """Kautham's GetObstaclePos: x y z qx qy qz qw (an attached obstacle: where its link holds it)."""
        self._alive()
        o = self._obstacle(obstacle)
        if o.name in self.attached:
            pos, quat = self._carried_pose(self.attached[o.name])
        else:
            pos, quat = np.asarray(o.pos), np.asarray(o.quat)
        return np.array([*pos, quat[1], quat[2], quat[3], quat[0]])

    def set_obstacle_pos(self, obstacle, pose) -> bool:
        """Kautham's SetObstaclePos: x y z [qx qy qz qw] (position only keeps the orientation)."""
        self._alive()
        o = self._obstacle(obstacle)
        if o.name in self.attached:
            raise UserError(f"obstacle {o.name!r} is attached to link {self.attached[o.name].link_name!r}; "
                            "detach_obstacle it first")
        try:
            v = np.asarray(pose, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            raise UserError(f"set_obstacle_pos {o.name!r}: {pose!r} is not a list of numbers") from None
        if len(v) not in (3, 7) or not np.all(np.isfinite(v)):
            raise UserError(f"set_obstacle_pos {o.name!r}: need x y z or x y z qx qy qz qw, got {v.tolist()}")
        quat = tuple(_unit([v[6], v[3], v[4], v[5]])) if len(v) == 7 else o.quat
        self._replace_obstacle(replace(o, pos=tuple(v[:3]), quat=quat))
        return True

    def attach_obstacle_2_robot_link(self, robot, link, obstacle) -> bool:
        """Kautham's AttachObstacle2RobotLink: the obstacle moves with the link from now on."""
        self._alive()
        r = self._robot_index(robot)
        o = self._obstacle(obstacle)
        if not o.active:
            raise UserError(f"obstacle {o.name!r} is an unused slot (inactive); it cannot be attached")
        if o.name in self.attached:
            raise UserError(f"obstacle {o.name!r} is already attached to link {self.attached[o.name].link_name!r}")
        i = self._link_index(link)
        label, _ = _links(self._scene.robot)[i]
        lp, lq = _body_pose(self.scene, label, self._config_q)
        li = qconj(lq)
        rel_pos = rotate(li, np.asarray(o.pos) - lp)
        rel_quat = qmul(li, o.quat)
        geoms = []
        for j, g in enumerate(o.geoms):
            gp = rel_pos + rotate(rel_quat, g.pos)
            gq = qmul(rel_quat, g.quat)
            geoms.append(replace(g, pos=tuple(gp), quat=tuple(gq / np.linalg.norm(gq)), name=f"att_{o.name}_{j}"))
        self.attached[o.name] = Attached(o.name, r, i, label, tuple(rel_pos), tuple(rel_quat), tuple(geoms))
        self.attachments.append({"event": "attach", "obstacle": o.name, "robot": r, "link": i, "link_name": label,
                                 "config": self._config_q.tolist()})
        self._invalidate()
        return True

    def detach_obstacle(self, obstacle) -> bool:
        """Kautham's DetachObstacle: the obstacle stays where its link has carried it."""
        self._alive()
        o = self._obstacle(obstacle)
        a = self.attached.get(o.name)
        if a is None:
            raise UserError(f"obstacle {o.name!r} is not attached")
        pos, quat = self._carried_pose(a)
        del self.attached[o.name]
        self.attachments.append({"event": "detach", "obstacle": o.name, "config": self._config_q.tolist()})
        self._replace_obstacle(replace(o, pos=tuple(pos), quat=tuple(quat)))
        return True

    def _carried_pose(self, a: Attached):
        lp, lq = _body_pose(self.scene, a.link_name, self._config_q)
        return lp + rotate(lq, a.pos), _unit(qmul(lq, a.quat))

    def set_rob_controls(self, controls_file, init=None, goal=None) -> bool:
        """Kautham's SetRobControls: read the robot's controls from another .cntr file
        (and set a query in the new controls)."""
        self._alive()
        if not self.kautham:
            raise UserError(f"scene {self._scene.name!r} was not read from a Kautham problem; it has no controls")
        cfile = Path(controls_file)
        if not cfile.is_file():
            raise UserError(f"{cfile}: controls file not found")
        k = self._scene.meta["kautham"]
        original = Path(k["file"])

        with tempfile.TemporaryDirectory(prefix="mjxplan_cntr_") as tmp:
            root = safe_parse_xml(original, what="Kautham problem")
            ctrl = root.find("Controls")
            if ctrl is None:
                ctrl = etree.SubElement(root, "Controls")
            shutil.copy(cfile, Path(tmp) / cfile.name)
            ctrl.set("robot", cfile.name)
            ofile = ctrl.get("obstacle")
            if ofile:
                src = (original.parent / ofile) if not Path(ofile).is_absolute() else Path(ofile)
                shutil.copy(src, Path(tmp) / src.name)
                ctrl.set("obstacle", src.name)
            tmp_problem = Path(tmp) / original.name
            etree.ElementTree(root).write(str(tmp_problem))
            new = problem_file.load(tmp_problem, models_dir=k["models_dir"])
        meta = {**new.meta, "source": str(original),
                "kautham": {**new.meta["kautham"], "file": str(original), "robot_controls_file": str(cfile)}}
        self._scene = replace(new, obstacles=self._scene.obstacles, meta=meta)
        self._query = None if new.query is None else (np.asarray(new.query.start), np.asarray(new.query.goal))
        self._invalidate()
        if init is not None and goal is not None:
            return self.set_query(init, goal, controls=True)
        return True

    def get_last_plan_computation_time(self) -> float:
        """Kautham's GetLastPlanComputationTime: planning seconds of the last solve (no simplification)."""
        self._alive()
        return 0.0 if self._result is None else float(self._result.plan_time)

    # -- output ------------------------------------------------------------------
    def taskfile_attachments(self, n_waypoints: int) -> list:
        """codecs.taskfile Attachment records for the obstacles attached now, over the whole path."""
        from .taskfile import Attachment

        return [Attachment(a.obstacle, 0, n_waypoints - 1, a.robot, a.link) for a in self.attached.values()]

    def write_taskfile(self, out, path=None) -> Path:
        """A Kautham taskfile of the last path (or `path`), with attached obstacles as <Transfer>."""
        from .taskfile import write_taskfile

        q = self.get_path() if path is None else np.asarray(path, dtype=float)
        if q is None:
            raise UserError("no path to write: solve() found none")
        inputs = [self.source] if isinstance(getattr(self, "source", None), (str, Path)) else []
        if self.attached:
            return write_taskfile(self.base_scene, q, Path(out), attachments=self.taskfile_attachments(len(q)),
                                  inputs=inputs)
        return write_taskfile(self.base_scene, q, Path(out), inputs=inputs)

    def path_record(self) -> dict:
        """The last solution as JSON-ready data (planning space, DOF names, waypoints)."""
        r = self._result
        if r is None or not r.solved:
            raise UserError("no path: solve() found none")
        s = self.space
        ccfg = getattr(self, "control_config", None)  # kinodynamic and ODE physics problems
        extra = {} if getattr(r, "controls", None) is None else {
            "controls": np.asarray(r.controls).tolist(), "durations": np.asarray(r.durations).tolist(),
            "waypoint_controls": self.get_path(controls=True).tolist()}  # the waypoints in Kautham's controls
        return {"problem": self.source, "scene": self._scene.name,
                "planner": getattr(self, "grid_planner", None) or getattr(ccfg, "planner", None) or self.config.planner,
                **extra,
                "space": s.to_dict(), "dof_names": list(s.names), "names": list(s.names),
                "waypoints": r.path.tolist(),
                "cost": r.cost, "planning_time": r.plan_time, "time": r.time, "status": r.status,
                "time_limit": self.config.time_limit, "params": dict(self.config.params),
                "attached": [{"obstacle": a.obstacle, "robot": a.robot, "link": a.link, "link_name": a.link_name}
                             for a in self.attached.values()]}

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close_problem()


# -- robot links ------------------------------------------------------------------
def _links(robot: Robot) -> list[tuple[str, str | None]]:
    """(label, MJCF body name or None for the geom base) for each link, Kautham's order."""
    out = []
    if robot.geoms or robot.mjcf is None:
        out.append(("base", None))
    if robot.mjcf is not None:
        spec = mujoco.MjSpec.from_string(robot.mjcf)
        for b in spec.bodies:
            if b.name != "world" and b.name:
                out.append((b.name, b.name))
    return out


def _body_pose(scene: Scene, label: str, q) -> tuple[np.ndarray, np.ndarray]:
    """World pose of robot link `label` at configuration q (MuJoCo kinematics)."""
    from ..collision.compile import compile_scene

    c = compile_scene(replace(scene, obstacles=()), copies=1)
    d = mujoco.MjData(c.model)
    d.qpos[c.qpos_adr[0]] = c.to_qpos(np.asarray(q, dtype=float))
    mujoco.mj_kinematics(c.model, d)
    m = c.model
    try:
        if label == "base":  # the body holding the robot's own geoms (its name differs across versions)
            bid = int(m.geom_bodyid[m.geom("r0_g0").id])
        else:
            bid = m.body(f"r0_{label}").id
    except KeyError:
        raise UserError(f"robot {scene.robot.name!r}: no body for link {label!r}") from None
    return d.xpos[bid].copy(), d.xquat[bid].copy()


def _add_to_link(robot: Robot, label: str, geoms) -> Robot:
    """The robot with `geoms` (posed in the link frame) added to link `label`."""
    if label == "base" and (robot.geoms or robot.mjcf is None):
        return replace(robot, geoms=tuple(robot.geoms) + tuple(geoms))
    spec = mujoco.MjSpec.from_string(robot.mjcf)
    body = spec.body(label)
    if body is None:
        raise UserError(f"robot {robot.name!r} has no link {label!r}")
    from ..collision.compile import _GEOM_TYPE, hull_vertices

    for g in geoms:
        kw = dict(name=g.name, type=_GEOM_TYPE[g.kind], pos=list(g.pos), quat=list(g.quat))
        if g.kind == "mesh":
            mesh_name = f"{g.name}_mesh"
            spec.add_mesh(name=mesh_name, uservert=hull_vertices(g.vertices).ravel().tolist())
            geom = body.add_geom(**kw)
            geom.meshname = mesh_name
        else:
            size = list(g.size) + [0.0] * (3 - len(g.size))
            body.add_geom(size=size[:3], **kw)
    return replace(robot, mjcf=spec.to_xml())


__all__ = ["open_problem", "Problem", "Attached", "is_kautham_scene"]
