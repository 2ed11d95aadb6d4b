"""A fixed-base jointed robot (a chain) on the physics model: joint velocity servos among pushable objects.

    world = ChainWorld(scene, drive="joints", speed=10.0)      # scene.robot: fixed base, MJCF, planned joints
    prop = ChainPropagator(world, settings, backend="cpu")     # or make_physics_propagator(scene, settings, ...)
    goal = prop.link_goal(["gripper"], q_goal, tolerance=0.05)  # the link's x, y near its place at q_goal

The physics world of `physics_world` with its robot hooks overridden: the
robot's MJCF is attached at its base pose (welded to the world) and its first
`driven` planned joints carry force-limited velocity servos whose targets are
the controls (rad/s or m/s, within +-speed); the other planned joints are
passive (their own damping and limits). Objects, static obstacles, the floor,
validity and the state layout are the physics world's: x = (qpos, qvel), the
robot's planned joints first (its configuration), then each object's free
joint, then the velocities. Servo gains follow each joint's inertia (`_servo_gains`). The robot collides with objects only; against
static obstacles it is checked geometrically (the static scene's checker on
its joint configuration, clipped to the joint limits: MuJoCo's soft limits let
a joint pressed against its stop overshoot by a hair).

The scene's `meta["physics"]` carries the chain's settings (kautham.ode_chain
writes them): `driven` (how many planned joints the controls drive),
`link_masses` ({link: kg}; links without one weigh `robot_mass` / links), `workspace`
(where objects' x, y must stay; default the scene's bounds), `tip` (the link KPIECE projects).
"""
from __future__ import annotations

import mujoco
import numpy as np

from ..errors import UserError
from ..scene import Scene
from .physics import PhysicsPropagator
from .physics_world import OBJECT, ROBOT, PhysicsWorld, add_velocity_servo

PREFIX = "robot_"
MOUNT = PREFIX + "_mount"  # the body welded at the base pose that carries the model (no link's name clashes)


class ChainWorld(PhysicsWorld):
    """A physics world whose robot is a fixed-base chain driven by joint velocity servos."""

    DRIVES = ("joints",)

    SERVO_STEPS = 2.0  # servo time constant, in physics timesteps, when kv is not given

    def __init__(self, scene: Scene, margin: float = 0.0, *, drive: str = "joints", force: float = 100.0,
                 kv: float | None = None, **kw):
        self._check_robot(scene)
        meta = scene.meta.get("physics", {})
        self.robot_dims = len(scene.robot.joints)
        driven = int(meta.get("driven", self.robot_dims))
        if not 1 <= driven <= self.robot_dims:
            raise UserError(f"physics scene {scene.name!r}: the controls drive {driven} joints; the chain plans "
                            f"{self.robot_dims} ({', '.join(scene.robot.joints)})")
        self.driven = tuple(scene.robot.joints[:driven])
        self.link_masses = {str(k): float(v) for k, v in (meta.get("link_masses") or {}).items()}
        super().__init__(scene, margin, drive=drive, force=force, kv=kv or 1.0, **kw)
        m = self.model
        robot_joints = [m.joint(j).name for j in range(m.njnt) if m.joint(j).name.startswith(PREFIX)]
        want = [PREFIX + j for j in scene.robot.joints]
        if robot_joints != want or any(m.jnt_qposadr[m.joint(n).id] != i for i, n in enumerate(want)):
            raise UserError(f"physics scene {scene.name!r}: the chain's model joints ({', '.join(robot_joints)}) are "
                            f"not its planned joints ({', '.join(scene.robot.joints)}) in order")
        self.link_ids = {m.body(b).name[len(PREFIX):]: b for b in range(m.nbody)
                         if m.body(b).name.startswith(PREFIX) and m.body(b).name != MOUNT}
        self._fk = mujoco.MjData(m)
        self._servo_gains(kv)
        sp = scene.space
        self.clip_low, self.clip_high = np.asarray(sp.low, dtype=float), np.asarray(sp.high, dtype=float)

    def _servo_gains(self, kv: float | None) -> None:
        """Each servo's gain: `kv`, or the joint's inertia at the start over SERVO_STEPS timesteps.

        A gain far above inertia / timestep (a light gripper link) makes implicitfast's treatment of a
        force-limited servo overshoot (the joint moving several times its commanded speed); one far
        below makes the servo sluggish. The chain's inertias span orders of magnitude, so one fixed
        gain does not fit every joint."""
        m, d = self.model, mujoco.MjData(self.model)
        d.qpos[:] = self.x_init[: self.nq]
        mujoco.mj_forward(m, d)
        M = np.zeros((m.nv, m.nv))
        mujoco.mj_fullM(m, d, M)
        for i in range(m.nu):
            dof = m.jnt_dofadr[m.actuator_trnid[i, 0]]
            gain = float(kv) if kv else float(M[dof, dof]) / (self.SERVO_STEPS * self.timestep)
            m.actuator_gainprm[i, 0], m.actuator_biasprm[i, 2] = gain, -gain

    # -- robot hooks ----------------------------------------------------------------------
    def _check_robot(self, scene: Scene) -> None:
        r = scene.robot
        if r.mobile != "fixed" or r.mjcf is None or not r.joints:
            raise UserError(f"physics scene {scene.name!r}: a chain must be a fixed-base model with planned joints")

    def _control_box(self, speed, turn, forward_only):
        n = len(self.driven)
        return tuple(f"{j}_velocity" for j in self.driven), (-speed,) * n, (speed,) * n

    def _add_robot(self, spec, kv, kv_turn, force, torque, robot_mass) -> None:
        from ..collision.compile import _convert_model_geoms
        from ..formats.mjcf_guard import check_self_contained

        r = self.scene.robot
        check_self_contained(r.mjcf, f"robot {r.name!r}")
        child = mujoco.MjSpec.from_string(r.mjcf)
        _convert_model_geoms(child, self.margin)  # as the checker sees it (MJX lacks cylinder-box)
        bodies = [b for b in child.bodies if b.name and b.name != "world"]
        for b in bodies:
            geoms = list(b.geoms)
            mass = self.link_masses.get(b.name, robot_mass / max(1, len(bodies)))
            for g in geoms:
                g.contype, g.conaffinity, g.margin, g.gap = ROBOT, OBJECT, 0.0, 0.0
                g.mass = max(mass, 1e-6) / len(geoms)
            if not geoms:  # a frame-only link: a small explicit inertia, so a joint on it stays simulable
                b.explicitinertial, b.mass, b.inertia = True, max(mass, 1e-6), [1e-6] * 3
        for j in child.joints:
            if j.name in self.driven:  # the servo is the joint's motion (Kautham's ODE hinges have no damping)
                j.damping, j.frictionloss, j.armature = np.zeros_like(np.asarray(j.damping)), 0.0, 0.01
        top = child.worldbody.first_body()
        if top is None:
            raise UserError(f"robot {r.name!r}: its model has no body")
        base = spec.worldbody.add_body(name=MOUNT, pos=list(r.base_pos), quat=list(r.base_quat))
        base.add_frame().attach_body(top, PREFIX, "")
        for j in self.driven:
            add_velocity_servo(spec, f"drive_{j}", mujoco.mjtTrn.mjTRN_JOINT, PREFIX + j, [1, 0, 0, 0, 0, 0], kv, force)

    def robot_bodies(self) -> set:
        m = self.model
        return {b for b in range(m.nbody) if m.body(b).name.startswith(PREFIX)}

    def ctrl(self, u: np.ndarray) -> np.ndarray:
        return np.asarray(u, dtype=float)

    def object_bounds(self):
        """meta["physics"]["workspace"] ([[x, y] low, [x, y] high]) or the scene's x, y bounds."""
        ws = self.scene.meta.get("physics", {}).get("workspace")
        if ws is not None:
            return np.asarray(ws[0], dtype=float), np.asarray(ws[1], dtype=float)
        return np.asarray(self.scene.bounds_low[:2]), np.asarray(self.scene.bounds_high[:2])

    # -- kinematics -----------------------------------------------------------------------
    def link_xy(self, x: np.ndarray, links) -> np.ndarray:
        """[..., len(links), 2] world x, y of the links' frames at states (or joint configurations) x."""
        x = np.asarray(x, dtype=float)
        flat = x.reshape(-1, x.shape[-1])
        ids = [self.link_id(n) for n in links]
        out = np.full((len(flat), len(ids), 2), np.nan)
        d, n = self._fk, self.robot_dims
        for k, row in enumerate(flat):
            if not np.all(np.isfinite(row[:n])):
                continue
            d.qpos[:n] = row[:n]
            mujoco.mj_kinematics(self.model, d)
            out[k] = d.xpos[ids, :2]
        return out.reshape(x.shape[:-1] + (len(ids), 2))

    def link_id(self, name: str) -> int:
        if name not in self.link_ids:
            raise UserError(f"physics scene {self.scene.name!r}: the chain has no link {name!r}; "
                            f"valid: {', '.join(self.link_ids)}")
        return self.link_ids[name]


class LinkGoal:
    """Bring links' frames (x, y) within `tolerance` of where they are at a goal configuration
    (summed over the links, as Kautham's ODE goal region sums its bodies' distances)."""

    def __init__(self, prop: "ChainPropagator", links, goal_config, tolerance: float):
        self.prop, self.links = prop, tuple(links)
        self.q = np.asarray(goal_config, dtype=float)[: prop.world.robot_dims]
        self.xy = prop.world.link_xy(self.q, self.links)
        self.tolerance = float(tolerance)

    def distance(self, X: np.ndarray) -> np.ndarray:
        d = np.linalg.norm(self.prop.world.link_xy(np.atleast_2d(X), self.links) - self.xy, axis=-1).sum(axis=-1)
        return np.where(np.isfinite(d), d, np.inf)

    def sample(self, rng) -> np.ndarray:
        return self.prop.state_from_config(self.q)


class ChainPropagator(PhysicsPropagator):
    """PhysicsPropagator of a ChainWorld: joint-space sampling, the final link's x, y as distance and projection.

    OMPL sees the whole state as one real vector (`ompl_vector`, `state_bounds`, `project`).
    """

    ompl_vector = True
    velocity_bound = 100.0  # |qvel| entries' bounds in OMPL's state space (rad/s, m/s)

    def __init__(self, world: ChainWorld, settings, backend: str = "cpu", tip: str | None = None):
        if backend == "mjx":
            raise UserError("the chain's physics runs on the CPU backends (cpu, rollout), not mjx")
        super().__init__(world, settings, "cpu" if backend == "auto" else backend)
        self.tip = tip or world.scene.meta.get("physics", {}).get("tip") or next(reversed(world.link_ids))
        world.link_id(self.tip)

    def checked_config(self, x):
        w = self.world
        return np.clip(x[:, : w.robot_dims], w.clip_low, w.clip_high)

    def pose_bounds(self):
        return self.world.object_bounds()

    def state_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        w = self.world
        lo, hi = np.full(self.state_dim, -self.velocity_bound), np.full(self.state_dim, self.velocity_bound)
        slack = 0.05 * (w.clip_high - w.clip_low) + 1e-3  # soft joint limits
        lo[: w.robot_dims], hi[: w.robot_dims] = w.clip_low - slack, w.clip_high + slack
        olo, ohi = w.object_bounds()
        blo, bhi = [*(olo - 1.0), -1.0], [*(ohi + 1.0), float(self.scene.bounds_high[2]) + 10.0]
        for o in w.objects:
            a = w.object_qpos_adr(o.name)
            lo[a:a + 3], hi[a:a + 3] = blo, bhi
            lo[a + 3:a + 7], hi[a + 3:a + 7] = -1.0, 1.0
        return lo, hi

    def project(self, x) -> np.ndarray:
        """The tip link's x, y (Kautham's chain projects its final link's position)."""
        return self.world.link_xy(x, (self.tip,))[..., 0, :]

    def projection_cell(self) -> float:
        lo, hi = self.pose_bounds()
        return float(np.max(np.subtract(hi, lo))) / 20.0

    def sample_states(self, rng, n):
        w = self.world
        x = np.repeat(w.x_init[None], n, axis=0)
        x[:, : w.robot_dims] = rng.uniform(w.clip_low, w.clip_high, (n, w.robot_dims))
        return x

    def sample_goal_state(self, rng, name, xy):
        raise UserError("a chain's goal is a link position (link:NAME), not an object's")

    def distance(self, a, b):
        """The tip's x, y distance plus the objects' x, y distances (velocities ignored)."""
        tip = np.linalg.norm(self.project(a) - self.project(b), axis=-1)
        for o in self.world.objects:
            i = self.world.object_qpos_adr(o.name)
            tip = tip + np.linalg.norm(a[..., i:i + 2] - b[..., i:i + 2], axis=-1)
        return tip

    def link_goal(self, links, goal_config, tolerance: float) -> LinkGoal:
        return LinkGoal(self, links, goal_config, tolerance)


def is_chain(scene: Scene) -> bool:
    return scene.robot.mobile == "fixed" and scene.robot.mjcf is not None and bool(scene.robot.joints)


def make_physics_propagator(scene: Scene, settings, backend: str = "auto", margin: float = 0.0, **world_kw):
    """The physics propagator of a scene: a chain's for a fixed-base jointed robot, else the SE2 base's."""
    if is_chain(scene):
        return ChainPropagator(ChainWorld(scene, margin, **world_kw), settings, backend=backend)
    return PhysicsPropagator(PhysicsWorld(scene, margin, **world_kw), settings, backend=backend)
