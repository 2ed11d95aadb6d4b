"""The MuJoCo model of a physics scene: a velocity-driven robot, free movable objects, static obstacles.

See `physics` for the model, the state layout and the validity rules; this module builds the model and
answers questions about states (object positions, bounds, initial overlap).
"""
from __future__ import annotations

import math
from dataclasses import replace

import mujoco
import numpy as np

from ..collision.compile import PARK, _add_geom, structure_key
from ..errors import UserError
from ..scene import Scene
from ..collision.checker import Checker
from .kinematic import check_bounds

ROBOT, OBJECT, STATIC, FLOOR = 1, 2, 4, 8
PHYSICS_KEYS = ("drive", "timestep", "kv", "kv_turn", "force", "torque", "robot_mass", "solver_iterations",
                "penetration_tolerance")
PENETRATION = 1e-3  # deeper initial contacts than this are an error


class PhysicsWorld:
    """A scene compiled for physics: the MjModel, state layout and validity pieces.

    The robot is an SE2 base here; `dynamics.chain.ChainWorld` overrides the robot hooks
    (`_check_robot`, `_control_box`, `_add_robot`, `ctrl`, `robot_bodies`) for a fixed-base chain.
    """

    DRIVES = ("unicycle", "holonomic")
    robot_dims = 3  # leading qpos entries that are the robot's configuration (x, y, yaw)

    def __init__(self, scene: Scene, margin: float = 0.0, *, drive: str = "unicycle", timestep: float = 0.01,
                 speed: float = 1.0, turn: float = 1.0, forward_only: bool = False, control_low=(), control_high=(),
                 kv: float = 200.0, kv_turn: float = 50.0, force: float = 400.0, torque: float = 100.0,
                 robot_mass: float = 10.0, solver_iterations: int = 20, penetration_tolerance: float = PENETRATION):
        self._check_robot(scene)
        if drive not in self.DRIVES:
            raise UserError(f"physics scene {scene.name!r}: drive must be {' or '.join(map(repr, self.DRIVES))}, "
                            f"got {drive!r}")
        for name, v in (("timestep", timestep), ("speed", speed), ("turn", turn), ("kv", kv), ("kv_turn", kv_turn),
                        ("force", force), ("torque", torque), ("robot_mass", robot_mass)):
            if not (math.isfinite(v) and v > 0):
                raise UserError(f"physics scene {scene.name!r}: {name} must be positive, got {v}")
        self.scene, self.margin, self.drive, self.timestep = scene, float(margin), drive, float(timestep)
        self.objects = [o for o in scene.active_obstacles if o.movable]
        for o in self.objects:
            if not (o.mass > 0 and o.friction >= 0):
                raise UserError(f"physics scene {scene.name!r}: object {o.name!r} needs mass > 0 and friction >= 0")
        self.control_names, lo, hi = self._control_box(speed, turn, forward_only)
        lo = control_low if len(control_low) else lo
        hi = control_high if len(control_high) else hi
        self.low, self.high = check_bounds(lo, hi, f"physics scene {scene.name!r}: control bounds")
        if self.low.size != len(self.control_names):
            raise UserError(f"physics scene {scene.name!r}: {drive} drive takes {len(self.control_names)} controls "
                            f"({', '.join(self.control_names)}), bounds have {self.low.size}")
        self.speed = float(np.max(np.abs(np.concatenate([self.low, self.high]))))
        self.model = self._build(kv, kv_turn, force, torque, robot_mass, solver_iterations)
        self.nq, self.nv, self.nu = self.model.nq, self.model.nv, self.model.nu
        self.state_dim = self.nq + self.nv
        self.static_scene = replace(scene, obstacles=tuple(o for o in scene.obstacles if not o.movable))
        self.checker = Checker(self.static_scene, margin=margin, backend="cpu")
        self.penetration_tolerance = float(penetration_tolerance)
        self.x_init = self.initial_state()
        mocap = np.flatnonzero(self.model.body_mocapid >= 0)
        mocap = mocap[np.argsort(self.model.body_mocapid[mocap])]
        self.mocap_pos = self.model.body_pos[mocap].copy()
        self.mocap_quat = self.model.body_quat[mocap].copy()
        self.structure = structure_key(self.model)
        self._check_initial_overlap()

    # -- model ------------------------------------------------------------------------
    def _build(self, kv, kv_turn, force, torque, robot_mass, iterations) -> mujoco.MjModel:
        sc = self.scene
        spec = mujoco.MjSpec()
        spec.option.timestep = self.timestep
        spec.option.gravity = [0.0, 0.0, -9.81]
        spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
        spec.option.iterations = int(iterations)
        spec.option.ls_iterations = int(iterations)
        spec.compiler.degree = False
        self._add_robot(spec, kv, kv_turn, force, torque, robot_mass)  # first: its qpos/qvel lead the state
        for o in self.objects:
            body = spec.worldbody.add_body(name=f"obj_{o.name}", pos=list(o.pos), quat=list(o.quat))
            body.add_freejoint(name=f"obj_{o.name}_free")
            for j, g in enumerate(o.geoms):
                geom = _add_geom(spec, body, g, OBJECT, ROBOT | OBJECT | STATIC | FLOOR, 0.0, name=f"obj_{o.name}_g{j}")
                geom.mass = o.mass / len(o.geoms)
                geom.friction = [o.friction, 0.005, 0.0001]
        # static obstacles are mocap bodies, inactive slots parked far away (as compile.py does), so
        # every scene of a family has one structure and one MJX function replays all of them
        for i, o in enumerate(sc.obstacles):
            if o.movable:
                continue
            pos = list(o.pos) if o.active else list(PARK + [0.0, 10.0 * i, 0.0])
            body = spec.worldbody.add_body(name=f"static_{o.name}", pos=pos, quat=list(o.quat), mocap=True)
            for j, g in enumerate(o.geoms):
                _add_geom(spec, body, g, STATIC, OBJECT, 0.0, name=f"static_{o.name}_g{j}")
        lo, hi = np.asarray(sc.bounds_low), np.asarray(sc.bounds_high)
        half = np.maximum(1.0, 0.75 * (hi[:2] - lo[:2]))
        spec.worldbody.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, pos=[*(0.5 * (lo[:2] + hi[:2])), 0.0],
                                size=[half[0], half[1], 0.1], contype=FLOOR, conaffinity=OBJECT)
        try:
            return spec.compile()
        except ValueError as e:
            raise UserError(f"physics scene {sc.name!r} does not compile: {e}") from None

    # -- the robot (SE2 base; overridden by dynamics.chain.ChainWorld) -------------------------
    def _check_robot(self, scene: Scene) -> None:
        if scene.robot.mobile != "SE2" or scene.robot.mjcf is not None or not scene.robot.geoms:
            raise UserError(f"physics scene {scene.name!r}: the robot must be an SE2 mobile base made of geoms")

    def _control_box(self, speed, turn, forward_only):
        if self.drive == "unicycle":
            return ("v", "omega"), (0.0 if forward_only else -speed, -turn), (speed, turn)
        return ("vx", "vy", "omega"), (-speed, -speed, -turn), (speed, speed, turn)

    def _add_robot(self, spec, kv, kv_turn, force, torque, robot_mass) -> None:
        sc, J = self.scene, mujoco.mjtJoint
        carrier = spec.worldbody.add_body(name="robot", pos=[0.0, 0.0, sc.robot.base_pos[2]])
        for a, axis in (("x", [1, 0, 0]), ("y", [0, 1, 0])):
            carrier.add_joint(name="robot_" + a, type=J.mjJNT_SLIDE, axis=axis, armature=0.01)
        carrier.add_joint(name="robot_yaw", type=J.mjJNT_HINGE, axis=[0, 0, 1], armature=0.01)
        base = carrier.add_body(name="robot_base", quat=list(sc.robot.base_quat))
        for i, g in enumerate(sc.robot.geoms):
            geom = _add_geom(spec, base, g, ROBOT, OBJECT, self.margin, name=f"robot_g{i}")
            geom.mass = robot_mass / len(sc.robot.geoms)
        carrier.add_site(name="robot_site")
        T = mujoco.mjtTrn
        if self.drive == "unicycle":
            acts = (("fwd", T.mjTRN_SITE, "robot_site", kv, force), ("lat", T.mjTRN_SITE, "robot_site", kv, force),
                    ("turn", T.mjTRN_JOINT, "robot_yaw", kv_turn, torque))
        else:
            acts = (("vx", T.mjTRN_JOINT, "robot_x", kv, force), ("vy", T.mjTRN_JOINT, "robot_y", kv, force),
                    ("turn", T.mjTRN_JOINT, "robot_yaw", kv_turn, torque))
        for name, trn, target, gain, limit in acts:
            gear = [0, 1, 0, 0, 0, 0] if name == "lat" else [1, 0, 0, 0, 0, 0]
            add_velocity_servo(spec, name, trn, target, gear, gain, limit)

    def robot_bodies(self) -> set:
        return {self.model.body("robot").id, self.model.body("robot_base").id}

    def ctrl(self, u: np.ndarray) -> np.ndarray:
        """Planning controls [..., m] -> actuator controls [..., nu] (lateral servo at 0)."""
        u = np.asarray(u, dtype=float)
        if self.drive == "unicycle":
            return np.stack([u[..., 0], np.zeros_like(u[..., 0]), u[..., 1]], axis=-1)
        return u

    # -- state layout ----------------------------------------------------------------------
    def object_qpos_adr(self, name: str) -> int:
        try:
            jid = self.model.joint(f"obj_{name}_free").id
        except KeyError:
            raise UserError(f"physics scene {self.scene.name!r} has no movable object {name!r}; "
                            f"valid: {', '.join(o.name for o in self.objects) or 'none'}") from None
        return int(self.model.jnt_qposadr[jid])

    def object_xy_index(self, name: str) -> np.ndarray:
        a = self.object_qpos_adr(name)
        return np.array([a, a + 1])

    def initial_state(self, robot_config=None) -> np.ndarray:
        """Objects at their scene poses at rest, the robot at `robot_config` (x, y, yaw; a chain: its joints)."""
        x = np.zeros(self.state_dim)
        x[: self.nq] = self.model.qpos0
        if robot_config is not None:
            n = self.robot_dims
            x[:n] = np.asarray(robot_config, dtype=float)[:n]
        return x

    def object_positions(self, x: np.ndarray) -> np.ndarray:
        """[..., n_objects, 3] object positions."""
        adr = [self.object_qpos_adr(o.name) for o in self.objects]
        return np.stack([x[..., a:a + 3] for a in adr], axis=-2) if adr else np.zeros(x.shape[:-1] + (0, 3))

    def object_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Where objects' x, y must stay: the SE2 space's x, y bounds (a chain: the scene's bounds)."""
        return np.asarray(self.scene.space.low[:2]), np.asarray(self.scene.space.high[:2])

    def objects_ok(self, x: np.ndarray) -> np.ndarray:
        if not self.objects:
            return np.ones(x.shape[:-1], dtype=bool)
        p = self.object_positions(x)
        lo, hi = self.object_bounds()
        with np.errstate(invalid="ignore"):
            ok = np.all((p[..., :2] >= lo) & (p[..., :2] <= hi), axis=-1) & (p[..., 2] > -0.05)
        return np.all(ok, axis=-1)

    def _check_initial_overlap(self) -> None:
        m, d = self.model, mujoco.MjData(self.model)
        d.qpos[:] = self.x_init[: self.nq]
        mujoco.mj_forward(m, d)
        obj_body = {m.body(f"obj_{o.name}").id: o.name for o in self.objects}
        robot = self.robot_bodies()
        for c in d.contact[: d.ncon]:
            bodies = [int(m.geom_bodyid[g]) for g in c.geom]
            if robot & set(bodies):
                continue  # the robot's start is checked per query
            names = [obj_body.get(b) for b in bodies]
            if all(n is None for n in names) or c.dist >= -self.penetration_tolerance:
                continue
            other = [m.body(b).name for b, n in zip(bodies, names) if n is None] or [f"obj_{names[1]}"]
            which = next(n for n in names if n is not None)
            raise UserError(f"physics scene {self.scene.name!r}: object {which!r} starts interpenetrating "
                            f"{other[0]!r} (depth {-c.dist:.4f} m)")

    def penetrating(self, x: np.ndarray) -> bool:
        """Does the robot start inside an object (deeper than the tolerance)?"""
        m, d = self.model, mujoco.MjData(self.model)
        d.qpos[:] = x[: self.nq]
        mujoco.mj_forward(m, d)
        robot = np.isin(m.geom_bodyid, sorted(self.robot_bodies()))
        for c in d.contact[: d.ncon]:
            if robot[c.geom].any() and c.dist < -self.penetration_tolerance:
                return True
        return False


def add_velocity_servo(spec, name, trntype, target, gear, gain, limit):
    """A force-limited velocity servo (MuJoCo's velocity actuator), as the robots' drives."""
    a = spec.add_actuator(name=name, trntype=trntype, target=target, gear=gear)
    a.set_to_velocity(kv=gain)
    a.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
    a.forcerange = [-limit, limit]
    return a
