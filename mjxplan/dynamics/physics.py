"""Physics scenes: MuJoCo stepping as the state propagator, batched with MJX.

    world = PhysicsWorld(scene)                          # movable obstacles become free bodies
    prop = PhysicsPropagator(world, settings, backend="mjx")
    ends, nvalid = prop.propagate(x0, U[K, 2], steps[K])     # K candidates, one vmapped call
    states, ok = prop.rollout(x0[P], controls[P, S], steps[P, S])  # replay a dataset

Model. Static obstacles are bodies welded to the world; movable obstacles
(`Obstacle.movable`) are free bodies with their `mass` and `friction` on a
floor plane under gravity; the robot is a body on x/y slides and a yaw hinge
at its base height, driven by velocity actuators: `drive="unicycle"` (the
cleaning robot's differential drive: forward speed along the robot's heading
through a site transmission, a lateral velocity servo held at zero for
no-slip, and a yaw-rate servo; controls (v, omega)) or `drive="holonomic"`
(world-frame vx, vy and yaw rate; controls (vx, vy, omega)). Actuator forces
are limited, so a heavy object slows the robot down; the default limits sit
above what free motion within the control bounds needs, because MJX and
MuJoCo's C integrator (implicitfast) treat a saturated velocity servo
differently (1 cm in a second of turning when saturated, 1e-7 when not).

CPU vs MJX: without contact the two agree to float32 rounding; with the
robot pushing a box they drift apart by about a centimetre per second, in
float64 too, because MJX's box-box collider yields other contact points than
MuJoCo's C collider. Replays on the planner's own backend are exact;
`verify` on MJX therefore uses a looser default tolerance.

Collision bits: robot 1, objects 2, static 4, floor 8. Objects collide with
everything; the robot collides with objects only (pushing is allowed). Robot
vs static obstacles is a validity question, not a physical one: a state is
valid when the robot's pose is collision-free against the static obstacles
(the geometric checker of the static scene, inflated by `margin`), every
object's x, y lies within the space's bounds and above the floor, and the
state is finite. It is checked after every MuJoCo step, so along segments.

State. x = (qpos, qvel) of the whole model: robot x, y, yaw first, then each
object's free-joint pose (x, y, z, qw, qx, qy, qz), then the velocities. A
propagation step sets qpos/qvel, clears the solver's warm start and runs
`propagation_step / timestep` MuJoCo steps under the control, so a step is a
pure function of (state, control) on every backend (CPU `mj_step`,
`mujoco.rollout`, MJX).
"""
from __future__ import annotations

import math

import mujoco
import numpy as np

from ..caching import LRU
from ..errors import UserError
from ..scene import Scene
from ..spaces import wrap_angle
from .kinematic import Propagator, PropagationSettings
from .physics_world import OBJECT, PENETRATION, PHYSICS_KEYS, ROBOT, STATIC, FLOOR, PhysicsWorld  # noqa: F401


def _mjx():
    from ..collision.mjx_checker import _quiet_mjx

    return _quiet_mjx()


class PhysicsPropagator(Propagator):
    """Propagation by MuJoCo stepping (same interface as dynamics.Propagator).

    backend: "cpu" (a `mj_step` loop), "rollout" (`mujoco.rollout`, threaded over
    candidates), "mjx" (one jitted, vmapped call for all candidates or paths), or
    "auto" (mjx on an accelerator, rollout on the CPU).
    """

    def __init__(self, world: PhysicsWorld, settings: PropagationSettings, backend: str = "auto"):
        self.world, self.settings, self.scene = world, settings, world.scene
        self.space = world.scene.space
        n_sub = settings.step / world.timestep
        if abs(n_sub - round(n_sub)) > 1e-6 or round(n_sub) < 1:
            raise UserError(f"propagation_step {settings.step} must be a whole multiple of the physics timestep "
                            f"{world.timestep}")
        self.substeps, self.dt = int(round(n_sub)), world.timestep
        self.state_dim, self.control_dim = world.state_dim, len(world.control_names)
        self.low, self.high = world.low, world.high
        self.nan_states, self.checks = 0, 0
        if backend == "auto":
            import jax

            backend = "rollout" if jax.default_backend() == "cpu" else "mjx"
        if backend not in ("cpu", "rollout", "mjx"):
            raise UserError(f"unknown physics backend {backend!r}; valid: cpu, rollout, mjx, auto")
        self.backend = backend
        self._data = mujoco.MjData(world.model)
        self._rollout_data = None
        self._mjx_fn = None
        self.model = world  # what `Propagator` calls `model` (for names in errors)
        geoms = world.scene.robot.geoms
        self.reach = 1.0 + max((np.linalg.norm(g.pos[:2]) + np.linalg.norm(g.size[:2]) for g in geoms), default=0.0)

    # -- states ------------------------------------------------------------------------
    def config(self, x):
        return np.asarray(x)[..., :self.world.robot_dims]

    def state_from_config(self, q, extra=None):
        q, n = np.asarray(q, dtype=float), self.world.robot_dims
        x = np.broadcast_to(self.world.x_init, q.shape[:-1] + (self.state_dim,)).copy()
        x[..., :n] = q[..., :n]
        return x

    def pose_bounds(self):
        return np.asarray(self.space.low[:2]), np.asarray(self.space.high[:2])

    def reach(self):
        lo, hi = self.low, self.high
        lin = np.max(np.abs([lo[:-1], hi[:-1]]), axis=0)
        rate = float(np.linalg.norm(lin)) + 0.5 * float(max(abs(lo[-1]), abs(hi[-1])))
        return rate * self.settings.step * self.settings.max_duration

    def extra_bounds(self):
        n = self.state_dim - 3
        lo, hi = np.full(n, -10.0), np.full(n, 10.0)
        w = self.world
        for o in w.objects:  # object positions within the workspace, quaternions in [-1, 1]
            a = w.object_qpos_adr(o.name) - 3
            lo[a:a + 3], hi[a:a + 3] = np.asarray(self.scene.bounds_low) - 1, np.asarray(self.scene.bounds_high) + 1
            lo[a + 3:a + 7], hi[a + 3:a + 7] = -1.0, 1.0
        return lo, hi

    def finite_and_limited(self, x):
        return np.all(np.isfinite(x), axis=-1)

    def valid(self, x):
        x = np.atleast_2d(np.asarray(x, dtype=float))
        fin = np.all(np.isfinite(x), axis=-1)
        self.nan_states += int(np.sum(~fin))
        ok = fin & self.world.objects_ok(np.where(fin[:, None], x, 0.0))
        idx = np.flatnonzero(ok)
        if idx.size:
            self.checks += idx.size
            q = self.checked_config(x[idx])
            c = self.world.checker
            ok[idx] = [c.valid_one(v) for v in q] if len(q) <= 4 else c.valid(q)
        return ok

    def checked_config(self, x):
        """The robot configuration the static-obstacle checker sees for states x[K, n]."""
        return x[:, :self.world.robot_dims]

    def start_ok(self, x) -> bool:
        return not self.world.penetrating(np.asarray(x, dtype=float))

    near_object = 0.5  # fraction of samples with the robot next to an object (pushing needs contact)

    def sample_states(self, rng, n):
        """Random robot poses and object positions (initial heights and orientations), at rest.

        A fraction `near_object` of the samples puts the robot within reach of one
        object, which keeps a tree's pushing branches in contact with what they push.
        """
        x = np.repeat(self.world.x_init[None], n, axis=0)
        lo, hi = self.pose_bounds()
        x[:, :2] = rng.uniform(lo, hi, (n, 2))
        x[:, 2] = rng.uniform(-np.pi, np.pi, n)
        objs = self.world.objects
        for o in objs:
            a = self.world.object_qpos_adr(o.name)
            x[:, a:a + 2] = rng.uniform(lo, hi, (n, 2))
        if objs:
            near = rng.random(n) < self.near_object
            which = rng.integers(0, len(objs), n)
            for i in np.flatnonzero(near):
                a = self.world.object_qpos_adr(objs[which[i]].name)
                ang = rng.uniform(-np.pi, np.pi)
                r = rng.uniform(0.0, self.reach)
                x[i, :2] = np.clip(x[i, a:a + 2] + r * np.array([np.cos(ang), np.sin(ang)]), lo, hi)
                x[i, 2] = wrap_angle(ang + np.pi + rng.normal(0.0, 0.3))  # facing the object
        return x

    def sample_goal_state(self, rng, name, xy):
        x = self.sample_states(rng, 1)[0]
        a = self.world.object_qpos_adr(name)
        x[a:a + 2] = xy
        return x

    def distance(self, a, b):
        """Robot SE2 distance plus the objects' x, y distances (velocities are ignored)."""
        d = np.linalg.norm(a[..., :2] - b[..., :2], axis=-1) + 0.5 * np.abs(wrap_angle(a[..., 2] - b[..., 2]))
        for o in self.world.objects:
            i = self.world.object_qpos_adr(o.name)
            d = d + np.linalg.norm(a[..., i:i + 2] - b[..., i:i + 2], axis=-1)
        return d

    def check_controls(self, u):
        Propagator.check_controls(self, u)

    # -- CPU stepping -----------------------------------------------------------------------
    def _set(self, d, x, ctrl):
        w = self.world
        d.qpos[:] = x[: w.nq]
        d.qvel[:] = x[w.nq:]
        d.qacc_warmstart[:] = 0.0
        d.ctrl[:] = ctrl
        d.time = 0.0

    def step(self, x, u, check_end=True):
        """One propagation step for states x[K, n] under controls u[K, m]; sub-steps checked."""
        x = np.array(x, dtype=float, ndmin=2)
        u = np.broadcast_to(np.asarray(u, dtype=float), (len(x), self.control_dim))
        ctrl = self.world.ctrl(u)
        subs = self._substeps_rollout(x, ctrl) if self.backend == "rollout" else self._substeps_cpu(x, ctrl)
        K = len(x)
        check = subs if check_end else subs[:, :-1]
        ok = np.all(np.isfinite(subs[:, -1]), axis=-1)
        if check.shape[1]:
            ok &= np.all(self.valid(check.reshape(K * check.shape[1], -1)).reshape(K, -1), axis=1)
        nxt = np.where(ok[:, None], subs[:, -1], np.nan)
        return nxt, ok

    def _substeps_cpu(self, x, ctrl):
        m, d, w = self.world.model, self._data, self.world
        out = np.empty((len(x), self.substeps, self.state_dim))
        for k in range(len(x)):
            if not np.all(np.isfinite(x[k])):
                out[k] = np.nan
                continue
            self._set(d, x[k], ctrl[k])
            for s in range(self.substeps):
                mujoco.mj_step(m, d)
                out[k, s, : w.nq], out[k, s, w.nq:] = d.qpos, d.qvel
        return out

    def _substeps_rollout(self, x, ctrl):
        from mujoco import rollout

        m, w = self.world.model, self.world
        if self._rollout_data is None:
            import os

            self._rollout_data = [mujoco.MjData(m) for _ in range(max(1, min(8, os.cpu_count() or 1)))]
            self._spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
            self._nstate = mujoco.mj_stateSize(m, self._spec)
        K = len(x)
        finite = np.all(np.isfinite(x), axis=-1)
        init = np.zeros((K, self._nstate))
        d = self._data
        for k in range(K):
            self._set(d, np.where(finite[k], x[k], 0.0), ctrl[k])
            mujoco.mj_getState(m, d, init[k], self._spec)
        controls = np.repeat(ctrl[:, None, :], self.substeps, axis=1)
        state, _ = rollout.rollout(m, self._rollout_data, init, controls, initial_warmstart=np.zeros((K, w.nv)))
        # FULLPHYSICS = time, qpos, qvel, act, ...: take qpos and qvel
        out = state[:, :, 1:1 + w.nq + w.nv].copy()
        out[~finite] = np.nan
        return out

    # -- MJX ----------------------------------------------------------------------------
    def _mjx_core(self):
        self._mjx_fn = self._mjx_fn or mjx_core(self.world, self.substeps)
        return self._mjx_fn

    def _mjx_run(self, x0, ctrl, active, env=None, batch=None):
        """Run the MJX core on P paths of N propagation steps (padded to powers of two)."""
        import jax.numpy as jnp

        P, N = active.shape
        fn, fields = self._mjx_core() if batch is None else batch
        if batch is None:
            env = np.zeros(P, dtype=np.int32)
            mpos = np.broadcast_to(self.world.mocap_pos, (P,) + self.world.mocap_pos.shape)
            mquat = np.broadcast_to(self.world.mocap_quat, (P,) + self.world.mocap_quat.shape)
        else:
            env, mpos, mquat = env
        Pp = 1 << max(0, int(math.ceil(math.log2(max(P, 1)))))
        Np = 1 << max(0, int(math.ceil(math.log2(max(N, 1)))))

        def pad(a, shape, dtype):
            out = np.zeros(shape, dtype=dtype)
            out[: len(a)] = a
            if len(a) < shape[0]:
                out[len(a):] = a[:1]
            return out

        x0p = pad(x0, (Pp, self.state_dim), np.float32)
        cp = np.zeros((Pp, Np, self.world.nu), dtype=np.float32)
        cp[:P, :N] = ctrl
        ap = np.zeros((Pp, Np), dtype=bool)
        ap[:P, :N] = active
        args = (fields, jnp.asarray(pad(env, (Pp,), np.int32)), jnp.asarray(pad(mpos, (Pp,) + mpos.shape[1:], np.float32)),
                jnp.asarray(pad(mquat, (Pp,) + mquat.shape[1:], np.float32)), jnp.asarray(x0p), jnp.asarray(cp),
                jnp.asarray(ap))
        xs, oks = fn(*args)
        self.checks += int(active.sum()) * self.substeps
        return np.asarray(xs, dtype=float)[:P, :N], np.asarray(oks)[:P, :N]

    def propagate(self, x0, u, steps):
        if self.backend != "mjx":
            return Propagator.propagate(self, x0, u, steps)
        u = np.atleast_2d(np.asarray(u, dtype=float))
        steps = np.asarray(steps, dtype=np.int64).reshape(-1)
        K, N = len(u), max(1, int(steps.max(initial=1)))
        x0 = np.broadcast_to(np.asarray(x0, dtype=float), (K, self.state_dim))
        ctrl = np.repeat(self.world.ctrl(u)[:, None, :], N, axis=1)
        active = np.arange(N)[None, :] < steps[:, None]
        xs, oks = self._mjx_run(x0, ctrl, active)
        good = oks & active
        nvalid = good.sum(axis=1)
        ends = np.array(x0, dtype=float)
        has = nvalid > 0
        ends[has] = xs[has, nvalid[has] - 1]
        return ends, nvalid

    def rollout(self, x0, controls, steps, _batch=None):
        if self.backend != "mjx":
            return Propagator.rollout(self, x0, controls, steps)
        x0 = np.atleast_2d(np.asarray(x0, dtype=float))
        controls, steps = np.asarray(controls, dtype=float), np.asarray(steps, dtype=np.int64)
        P, S = steps.shape
        total = steps.sum(axis=1)
        N = max(1, int(total.max(initial=1)))
        ctrl = np.zeros((P, N, self.world.nu))
        active = np.arange(N)[None, :] < total[:, None]
        seg_end = np.cumsum(steps, axis=1) - 1  # index of each segment's last step
        for p in range(P):
            seg = np.repeat(np.arange(S), steps[p])
            ctrl[p, : len(seg)] = self.world.ctrl(controls[p, seg])
        if _batch is None:
            xs, oks = self._mjx_run(x0, ctrl, active)
        else:
            xs, oks = self._mjx_run(x0, ctrl, active, *_batch)
        out = np.full((P, S + 1, self.state_dim), np.nan)
        out[:, 0] = x0
        ok = oks[np.arange(P), np.maximum(total - 1, 0)] | (total == 0)
        if _batch is None:
            ok &= self.valid(x0)
        for s in range(S):
            has = steps[:, s] > 0
            out[has, s + 1] = xs[has, seg_end[has, s]]
            out[~has, s + 1] = out[~has, s]
        return out, ok


_CORES = LRU(8)  # (physics structure, static structure, substeps) -> jitted core, shared by a family


def mjx_core(world: PhysicsWorld, substeps: int):
    """(jit(f), static checker fields) with
    f(fields, env[P], mocap_pos[P], mocap_quat[P], x0[P, n], ctrl[P, N, nu], active[P, N])
      -> (states[P, N, n] after each propagation step, ok[P, N]).

    Inactive steps keep the state; ok[p, t] says whether every active step up to t
    was valid (robot clear of the static obstacles of environment env[p] at every
    MuJoCo step, objects within bounds, finite). One compilation serves every
    scene of a family: per-path mocap poses and checker fields are arguments.
    """
    from ..collision.compile import compile_scene
    from ..collision.mjx_checker import checker_fields

    static = compile_scene(world.static_scene, copies=1, margin=world.margin)
    key = (world.structure, static.structure, world.margin, substeps)
    fields = _stack_fields([checker_fields(static)])
    return _CORES.get(key, lambda: _build_core(world, static, substeps)), fields


def _build_core(world: PhysicsWorld, static, substeps: int):
    import jax
    import jax.numpy as jnp

    from ..collision.mjx_checker import _mjx_function

    mjx = _mjx()
    _, static_fn = _mjx_function(static, world.margin)
    mx = mjx.put_model(world.model)
    d0 = mjx.make_data(mx)
    nq, S = world.nq, substeps
    lo, hi = (jnp.asarray(b) for b in world.object_bounds())
    nr = world.robot_dims
    obj_adr = [world.object_qpos_adr(o.name) for o in world.objects]

    def objects_ok(qpos):
        ok = jnp.ones(qpos.shape[:-1], dtype=bool)
        for a in obj_adr:
            p = qpos[..., a:a + 3]
            ok = ok & jnp.all((p[..., :2] >= lo) & (p[..., :2] <= hi), axis=-1) & (p[..., 2] > -0.05)
        return ok

    def path(fields, env, mpos, mquat, x0, ctrl, active):
        def one_step(x, c):
            d = d0.replace(qpos=x[:nq], qvel=x[nq:], ctrl=c, mocap_pos=mpos, mocap_quat=mquat,
                           qacc_warmstart=jnp.zeros_like(d0.qacc_warmstart))

            def body(d, _):
                d = mjx.step(mx, d)
                return d, d.qpos

            d, qs = jax.lax.scan(body, d, None, length=S)
            xn = jnp.concatenate([d.qpos, d.qvel])
            robot_ok = static_fn(fields, jnp.full(S, env, dtype=jnp.int32), qs[:, :nr])
            return xn, jnp.all(robot_ok) & jnp.all(objects_ok(qs)) & jnp.all(jnp.isfinite(xn))

        def body(carry, inp):
            x, ok = carry
            c, a = inp
            xn, good = one_step(x, c)
            x = jnp.where(a & ok & good, xn, x)
            ok = ok & (good | ~a)
            return (x, ok), (x, ok)

        _, (xs, oks) = jax.lax.scan(body, (x0, jnp.bool_(True)), (ctrl, active))
        return xs, oks

    return jax.jit(jax.vmap(path, in_axes=(None, 0, 0, 0, 0, 0, 0)))


def _stack_fields(fields):
    """Stack per-environment checker fields, padded to a power of two (at least 2) environments,
    so one scene and a family's scenes share the compiled function's shapes."""
    import jax
    import jax.numpy as jnp

    n = max(2, 1 << max(0, int(math.ceil(math.log2(len(fields))))))
    fields = list(fields) + [fields[-1]] * (n - len(fields))
    return jax.tree.map(lambda *a: jnp.asarray(np.stack(a)), *fields)


def replay_family(scenes: list[Scene], env, x0, controls, steps, settings: PropagationSettings, **world_kw):
    """Replay paths of many environments of one family in ONE batched MJX rollout.

    scenes: the environments; env[P]: which scene each path belongs to; x0[P, n],
    controls[P, S, m], steps[P, S]: as PhysicsPropagator.rollout. Returns
    (states[P, S + 1, n], ok[P]).
    """
    from ..collision.compile import compile_scene
    from ..collision.mjx_checker import checker_fields

    env = np.asarray(env, dtype=np.int64)
    worlds = [PhysicsWorld(sc, **world_kw) for sc in scenes]
    if len({w.structure for w in worlds}) != 1:
        raise UserError("replay_family: the scenes do not share one physics structure (not one family)")
    prop = PhysicsPropagator(worlds[0], settings, backend="mjx")
    fn, _ = prop._mjx_core()
    fields = _stack_fields([checker_fields(compile_scene(w.static_scene, copies=1, margin=w.margin))
                            for w in worlds])
    mpos = np.stack([w.mocap_pos for w in worlds])[env]
    mquat = np.stack([w.mocap_quat for w in worlds])[env]
    states, ok = prop.rollout(x0, controls, steps, _batch=((env.astype(np.int32), mpos, mquat), (fn, fields)))
    x0 = np.atleast_2d(np.asarray(x0, dtype=float))
    for i, w in enumerate(worlds):  # start states, each in its own environment
        sel = np.flatnonzero(env == i)
        if sel.size:
            ok[sel] &= PhysicsPropagator(w, settings, backend="cpu").valid(x0[sel])
    return states, ok
