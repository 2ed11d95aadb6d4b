"""Kautham's F16 plane (omplcRRTf16 / omplcSSTf16) as a batched SE3 state propagator.

    model = F16Plane(length=5.0, speed=10.0, steer=0.6)
    prop = PlanePropagator(model, scene, checker.valid, PropagationSettings(0.04, 1, 10))
    ends, nvalid = prop.propagate(x0, controls[K, 4], steps[K])

The state is the robot's SE3 configuration as the scene's space holds it,
x = (x, y, z, qx, qy, qz, qw) (OMPL's quaternion order), so a state *is* a
configuration. Controls u = (v, a_x, a_y, a_z): v in [0, ControlBound_Tras]
is the speed along the plane's body x axis, the a_i in [-ControlBound_Rot,
ControlBound_Rot] are steering angles. Kautham's KinematicF16Model
(src/planner/omplc/omplcRRTf16planner.cpp) with KinematicRobotModel::update
(omplcplanner.cpp):

    p'    = R(q) (v, 0, 0)
    rot   = Rx(v tan a_x / L) Ry(v tan a_y / L) Rz(v tan a_z / L)   (each rate as a rotation of 1 s)
    (n, theta) = axis-angle of rot, theta in [0, pi];  omega = theta n
    update: q <- Rot(n, theta dt) q                                  (composed on the left)

so a held control turns the plane at a constant angular velocity omega
about axes fixed in the world frame, as Kautham composes it, while it
advances along its own nose. `frame="body"` composes on the right instead
(q <- q Rot(n, theta dt): the rates turn the plane about its own axes).

Integration: a held control is a constant twist, whose flow has a closed form
(J is SO(3)'s left Jacobian, phi = omega t, theta = |phi|):

    world: q(t) = exp(phi) q0,  p(t) = p0 + v t J(phi) R0 e_x
    body:  q(t) = q0 exp(phi),  p(t) = p0 + v t R0 J(phi) e_x
    J(phi) b = b + (1 - cos theta) / theta^2 (phi x b) + (theta - sin theta) / theta^3 (phi x (phi x b))

We evaluate it exactly, so states do not depend on the number of sub-steps.
Kautham integrates the same ODE with Euler steps of PropagationStepSize
(EulerIntegrator in omplcplanner.h), which converges to this flow; the extra
Euler step its integrator takes at the end of every call (its loop leaves
t - duration = dt) is not reproduced: a propagation step moves the plane for
exactly its duration.

Validity follows `kinematic.Propagator`: each propagation step is split into
`substeps` so that one sub-step moves the pose distance by at most
`resolution` x the space's extent, and every sub-step state is checked.
`substates` integrates many motions at once for the batched RRT
(experts.kinobatch) and `propagate` (SST, RRTK), to rounding the states `step`
gives one step at a time (the flow composes exactly).

Metric (`distance`, nearest neighbours and the goal region): OMPL's SE3
distance with unit weights, |dp| + acos(|<q1, q2>|) (half the rotation angle
between the two orientations, in [0, pi/2]): the scene space's own distance.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import UserError
from ..scene import Scene
from .kinematic import Model, PropagationSettings, Propagator, _control_box, _p, _positive, valid_prefix

FRAMES = ("world", "body")


# -- batched quaternions (x, y, z, w) ------------------------------------------
def qmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton products a b of quaternions [..., 4] in (x, y, z, w) order (broadcast)."""
    ax, ay, az, aw = np.moveaxis(a, -1, 0)
    bx, by, bz, bw = np.moveaxis(b, -1, 0)
    return np.stack([aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw,
                     aw * bw - ax * bx - ay * by - az * bz], axis=-1)


def rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """v [..., 3] rotated by unit quaternions q [..., 4] (x, y, z, w)."""
    u, w = q[..., :3], q[..., 3:4]
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def normalized(q: np.ndarray) -> np.ndarray:
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def _axis_quat(axis: int, angle: np.ndarray) -> np.ndarray:
    q = np.zeros(angle.shape + (4,))
    q[..., axis], q[..., 3] = np.sin(angle / 2), np.cos(angle / 2)
    return q


@dataclass(frozen=True)
class F16Plane(Model):
    """Kautham's F16: u = (v, a_x, a_y, a_z); nose speed v, rotation rates v tan(a_i) / length."""

    name = "f16"
    state_names: tuple[str, ...] = ("x", "y", "z", "qx", "qy", "qz", "qw")
    control_names: tuple[str, ...] = ("v", "steer_x", "steer_y", "steer_z")
    length: float = _p(0.2, "plane length L (Kautham's Length): rates are v tan(angle) / L")
    speed: float = _p(30.0, "largest speed along the body x axis (Kautham's ControlBound_Tras)")
    steer: float = _p(0.3, "largest steering angle (rad), below pi/2 (Kautham's ControlBound_Rot)")
    frame: str = _p("world", "world: rates about world axes, composed on the left as Kautham's update; "
                             "body: about the plane's own axes")

    def __post_init__(self):
        _positive(self, "length", "speed", "steer")
        if self.frame not in FRAMES:
            raise UserError(f"model 'f16': frame must be one of {', '.join(FRAMES)}, got {self.frame!r}")
        s = self.steer
        _control_box(self, (0.0, -s, -s, -s), (self.speed, s, s, s))
        lo, hi = self.bounds
        if np.max(np.abs(np.concatenate([lo[1:], hi[1:]]))) >= math.pi / 2:
            raise UserError(f"model 'f16': steering bound must be below pi/2 (tan is singular), got "
                            f"{float(np.max(np.abs(np.concatenate([lo[1:], hi[1:]]))))}")
        if lo[0] < 0:
            raise UserError(f"model 'f16': the speed control is at least 0 (Kautham's plane flies forwards), "
                            f"got {lo[0]}")

    def omega(self, u: np.ndarray) -> np.ndarray:
        """Angular velocities [..., 3] of controls u [..., 4]: the log of Rx Ry Rz of one second's rates."""
        rates = u[..., :1] * np.tan(u[..., 1:4]) / self.length
        rot = qmul(qmul(_axis_quat(0, rates[..., 0]), _axis_quat(1, rates[..., 1])), _axis_quat(2, rates[..., 2]))
        rot = np.where(rot[..., 3:4] < 0, -rot, rot)  # Kautham's angle in [0, pi]
        s = np.linalg.norm(rot[..., :3], axis=-1, keepdims=True)
        theta = 2.0 * np.arctan2(s, rot[..., 3:4])
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(s > 0, rot[..., :3] * (theta / s), 0.0)

    def max_rate(self) -> float:
        """Bound on d/dt of |dp| + acos|<q1, q2>|: the speed plus half the largest |omega|."""
        lo, hi = self.bounds
        v = float(hi[0])
        s = float(np.max(np.abs(np.concatenate([lo[1:], hi[1:]]))))
        return v * (1.0 + 1.5 * math.tan(s) / self.length)  # |omega| <= sum of the three rates

    def flow(self, x0: np.ndarray, u: np.ndarray, t: np.ndarray) -> np.ndarray:
        """States [T, K, 7] after holding controls u [K, 4] for times t [T] from states x0 [K, 7]."""
        t = np.asarray(t, dtype=float).reshape(-1, 1, 1)
        p0, q0 = x0[None, :, :3], x0[None, :, 3:7]
        v = u[None, :, :1]
        phi = self.omega(u)[None] * t  # [T, K, 3]
        th = np.linalg.norm(phi, axis=-1, keepdims=True)
        th2 = th * th
        small = th < 1e-4
        with np.errstate(invalid="ignore", divide="ignore"):
            c1 = np.where(small, 0.5 - th2 / 24.0, (1.0 - np.cos(th)) / np.where(small, 1.0, th2))
            c2 = np.where(small, 1.0 / 6.0 - th2 / 120.0, (th - np.sin(th)) / np.where(small, 1.0, th2 * th))
        half = 0.5 * np.sinc(th / (2.0 * np.pi))  # sin(theta / 2) / theta
        e = np.concatenate([phi * half, np.cos(th / 2)], axis=-1)  # exp(phi)
        x_axis = np.broadcast_to([1.0, 0.0, 0.0], phi.shape)
        if self.frame == "world":
            b = rotate(q0, x_axis)
            jb = b + c1 * np.cross(phi, b) + c2 * np.cross(phi, np.cross(phi, b))
            p, q = p0 + v * t * jb, qmul(e, q0)
        else:
            jb = x_axis + c1 * np.cross(phi, x_axis) + c2 * np.cross(phi, np.cross(phi, x_axis))
            p, q = p0 + v * t * rotate(q0, jb), qmul(q0, e)
        return np.concatenate([p, normalized(q)], axis=-1)


def se3_distance(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """|dp| + acos(|<qa, qb>|) for states [..., 7] (broadcast): the SE3 space's distance."""
    dp = a[..., :3] - b[..., :3]  # einsum: a third of norm's time on the nearest-neighbour candidates
    dot = np.abs(np.einsum("...i,...i->...", a[..., 3:7], b[..., 3:7]))
    return np.sqrt(np.einsum("...i,...i->...", dp, dp)) + np.arccos(np.minimum(dot, 1.0))


class PlanePropagator(Propagator):
    """`kinematic.Propagator` for the F16 plane on a full SE3 state (the configuration itself)."""

    full_se3 = True  # control.ControlExpert: the start keeps its tilt
    pose_dim = 7  # control.PoseGoal: the goal is the whole state
    metric = "se3"  # experts.kinobatch: an SE3 nearest-neighbour index

    def __init__(self, model: F16Plane, scene: Scene, valid_configs, settings: PropagationSettings,
                 start_config=None):
        if scene.space.kind != "SE3":
            raise UserError(f"scene {scene.name!r}: the f16 plane model needs an SE3 space (a free-flying robot "
                            f"with X, Y, Z and X1-X3 controls), got {scene.space.kind}")
        super().__init__(model, scene, valid_configs, settings, start_config)
        self._times = self.dt * np.arange(1, self.substeps + 1)

    def config(self, x: np.ndarray) -> np.ndarray:
        return np.asarray(x, dtype=float)[..., :7]

    def state_from_config(self, q, extra=None) -> np.ndarray:
        q = np.array(q, dtype=float)
        q[..., 3:7] = normalized(q[..., 3:7])
        return q

    def finite_and_limited(self, x: np.ndarray) -> np.ndarray:
        return np.all(np.isfinite(x), axis=-1)

    def pose_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        return np.asarray(self.space.low[:3]), np.asarray(self.space.high[:3])

    def sample_states(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """Uniform positions in the bounds, uniform rotations (OMPL's SE3 sampler)."""
        lo, hi = self.pose_bounds()
        return np.concatenate([rng.uniform(lo, hi, (n, 3)), normalized(rng.normal(size=(n, 4)))], axis=1)

    def distance(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        return se3_distance(a, b)

    pose_distance = distance

    def substates(self, x0: np.ndarray, U: np.ndarray, S: int) -> np.ndarray:
        """Sub-step states [S, substeps, K, 7] of K motions held for S propagation steps.

        One evaluation of the flow at every sub-step time from x0 (`step` composes step by step:
        the same states to rounding, ~1e-15 relative).
        """
        times = (np.arange(S)[:, None] * self.settings.step + self._times[None, :]).ravel()
        return self.model.flow(np.asarray(x0, dtype=float), U, times).reshape(S, self.substeps, len(U), 7)

    def propagate(self, x0: np.ndarray, u: np.ndarray, steps: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """`Propagator.propagate` with every motion's sub-step states in one flow call and one validity batch
        (SST and RRTK propagate one or a few controls at a time: one call instead of one per step)."""
        u = np.atleast_2d(np.asarray(u, dtype=float))
        steps = np.asarray(steps, dtype=np.int64).reshape(-1)
        x = np.array(np.broadcast_to(np.asarray(x0, dtype=float), (len(u), 7)))
        with np.errstate(all="ignore"):
            xs = self.substates(x, u, int(steps.max(initial=0)))
        return valid_prefix(self.valid, xs, x, steps)

    def step(self, x: np.ndarray, u: np.ndarray, check_end: bool = True) -> tuple[np.ndarray, np.ndarray]:
        x = np.array(x, dtype=float, ndmin=2)
        u = np.broadcast_to(np.asarray(u, dtype=float), (len(x), self.control_dim))
        with np.errstate(all="ignore"):
            subs = self.model.flow(x, u, self._times)  # [sub, K, 7]
        end = subs[-1]
        ok = np.all(np.isfinite(end), axis=-1)
        self.nan_states += int(np.sum(~ok))
        check = subs if check_end else subs[:-1]
        if len(check):
            ok &= np.all(self.valid(check.reshape(-1, 7)).reshape(len(check), len(x)), axis=0)
        return np.where(ok[:, None], end, np.nan), ok


__all__ = ["F16Plane", "PlanePropagator", "se3_distance"]
