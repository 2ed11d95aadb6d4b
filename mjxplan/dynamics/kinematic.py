"""Analytic robot models as state propagators with control bounds.

    model = make_model("car", length=0.5, speed=1.0, steer=0.6, forward_only=True)
    prop = Propagator(model, scene, checker, step=0.1)
    ends, nvalid = prop.propagate(x0, controls[K, m], steps[K])   # K candidates at once

A model is an ODE x' = f(x, u) over a planar state whose first three entries
are the pose (x, y, yaw); extra entries (a velocity) follow. Controls are
boxes [low, high] per dimension. Everything is numpy and batched over the
leading axis, so K candidate controls (a directed control sampler), many
paths (a dataset replay) or one OMPL callback share the same code.

Propagation follows OMPL's control conventions: a control is held for an
integer number of *propagation steps* of `step` seconds (`min_duration` ..
`max_duration` steps); each step is integrated with RK4 in `substeps`
sub-steps, chosen so that one sub-step moves the robot by at most
`resolution` x the space's extent (OMPL's validity checking resolution).
Every sub-step state is checked, so validity holds along the propagated
segment, not only at its end. A state that is not finite is invalid: the
propagator returns NaN for it and planners never store it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

import numpy as np

from ..errors import UserError
from ..scene import Scene
from ..spaces import wrap_angle


def _p(default, help: str):
    return field(default=default, metadata={"help": help})


def check_bounds(low, high, what: str = "control bounds") -> tuple[np.ndarray, np.ndarray]:
    low, high = np.asarray(low, dtype=float).reshape(-1), np.asarray(high, dtype=float).reshape(-1)
    if low.shape != high.shape:
        raise UserError(f"{what}: low has {low.size} values, high has {high.size}")
    if not (np.all(np.isfinite(low)) and np.all(np.isfinite(high))):
        raise UserError(f"{what}: bounds must be finite, got low={low.tolist()} high={high.tolist()}")
    bad = np.flatnonzero(low > high)
    if bad.size:
        i = int(bad[0])
        raise UserError(f"{what}: dimension {i} has min {low[i]} > max {high[i]}")
    return low, high


def _positive(model, *names):
    for n in names:
        v = getattr(model, n)
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise UserError(f"model {model.name!r}: {n} must be a positive number, got {v!r}")


@dataclass(frozen=True)
class Model:
    """Base: a planar pose (x, y, yaw) plus `extra` state entries, m controls."""

    name = "model"
    state_names: tuple[str, ...] = ("x", "y", "yaw")
    control_names: tuple[str, ...] = ()
    control_low: tuple[float, ...] = ()
    control_high: tuple[float, ...] = ()

    @property
    def state_dim(self) -> int:
        return len(self.state_names)

    @property
    def control_dim(self) -> int:
        return len(self.control_names)

    @property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        return np.asarray(self.control_low, dtype=float), np.asarray(self.control_high, dtype=float)

    # bounds of the non-pose state entries (velocities), for sampling and OMPL
    extra_low: tuple[float, ...] = ()
    extra_high: tuple[float, ...] = ()

    def deriv(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    def clamp(self, x: np.ndarray) -> np.ndarray:
        """Saturate state entries that have physical limits (velocities); default: none."""
        return x

    def max_rate(self) -> float:
        """An upper bound on d/dt of the SE2 distance |dxy| + 0.5 |dyaw| (for sub-step choice)."""
        raise NotImplementedError  # pragma: no cover

    def to_dict(self) -> dict:
        return {"name": self.name, **{f.name: getattr(self, f.name) for f in fields(self)
                                      if f.name not in ("state_names", "control_names")}}


def _control_box(model, default_low, default_high):
    """Apply a model's default box unless explicit bounds were given; validate."""
    low = model.control_low if len(model.control_low) else default_low
    high = model.control_high if len(model.control_high) else default_high
    low, high = check_bounds(low, high, f"model {model.name!r}: control bounds")
    if low.size != len(model.control_names):
        raise UserError(f"model {model.name!r}: control bounds need {len(model.control_names)} values "
                        f"({', '.join(model.control_names)}), got {low.size}")
    object.__setattr__(model, "control_low", tuple(low.tolist()))
    object.__setattr__(model, "control_high", tuple(high.tolist()))


@dataclass(frozen=True)
class Unicycle(Model):
    """Differential-drive base: u = (v, omega); x' = v cos(yaw), y' = v sin(yaw), yaw' = omega."""

    name = "unicycle"
    control_names: tuple[str, ...] = ("v", "omega")
    speed: float = _p(1.0, "largest forward speed (m/s)")
    turn: float = _p(1.0, "largest yaw rate (rad/s)")
    forward_only: bool = _p(False, "no driving backwards (v >= 0)")

    def __post_init__(self):
        _positive(self, "speed", "turn")
        _control_box(self, (0.0 if self.forward_only else -self.speed, -self.turn), (self.speed, self.turn))

    def deriv(self, x, u):
        c, s = np.cos(x[..., 2]), np.sin(x[..., 2])
        return np.stack([u[..., 0] * c, u[..., 0] * s, u[..., 1]], axis=-1)

    def max_rate(self):
        lo, hi = self.bounds
        return float(np.max(np.abs([lo[0], hi[0]])) + 0.5 * np.max(np.abs([lo[1], hi[1]])))


@dataclass(frozen=True)
class DiffDrive(Model):
    """Kautham's dual drive: wheel speeds u = (wl, wr); v = R (wl + wr) / 2, omega = R (wl - wr) / (2 D)."""

    name = "diffdrive"
    control_names: tuple[str, ...] = ("w_left", "w_right")
    wheel_radius: float = _p(0.2, "wheel radius R")
    wheel_distance: float = _p(0.2, "half the distance between the wheels D")
    wheel_speed: float = _p(10.0, "largest wheel speed (rad/s)")
    forward_only: bool = _p(False, "no negative wheel speeds")

    def __post_init__(self):
        _positive(self, "wheel_radius", "wheel_distance", "wheel_speed")
        lo = 0.0 if self.forward_only else -self.wheel_speed
        _control_box(self, (lo, lo), (self.wheel_speed, self.wheel_speed))

    def deriv(self, x, u):
        R, D = self.wheel_radius, self.wheel_distance
        v = R * (u[..., 0] + u[..., 1]) / 2
        w = R * (u[..., 0] - u[..., 1]) / (2 * D)
        return np.stack([v * np.cos(x[..., 2]), v * np.sin(x[..., 2]), w], axis=-1)

    def max_rate(self):
        lo, hi = self.bounds
        wmax = float(np.max(np.abs(np.concatenate([lo, hi]))))
        return self.wheel_radius * wmax * (1 + 0.5 / self.wheel_distance)


@dataclass(frozen=True)
class KinematicCar(Model):
    """Kinematic car (Kautham's omplcRRTcar): u = (v, steer); yaw' = v tan(steer) / length."""

    name = "car"
    control_names: tuple[str, ...] = ("v", "steer")
    length: float = _p(0.5, "wheelbase (m)")
    speed: float = _p(1.0, "largest speed (m/s)")
    steer: float = _p(0.6, "largest steering angle (rad), below pi/2")
    forward_only: bool = _p(False, "no driving backwards (v >= 0)")

    def __post_init__(self):
        _positive(self, "length", "speed", "steer")
        _control_box(self, (0.0 if self.forward_only else -self.speed, -self.steer), (self.speed, self.steer))
        if max(abs(self.control_low[1]), abs(self.control_high[1])) >= math.pi / 2:
            raise UserError(f"model 'car': steering bound must be below pi/2 (tan is singular), "
                            f"got {max(abs(self.control_low[1]), abs(self.control_high[1]))}")

    def deriv(self, x, u):
        v = u[..., 0]
        return np.stack([v * np.cos(x[..., 2]), v * np.sin(x[..., 2]), v * np.tan(u[..., 1]) / self.length], axis=-1)

    def max_rate(self):
        lo, hi = self.bounds
        v = float(np.max(np.abs([lo[0], hi[0]])))
        s = float(np.max(np.abs([lo[1], hi[1]])))
        return v * (1 + 0.5 * math.tan(s) / self.length)


@dataclass(frozen=True)
class SecondOrderCar(Model):
    """Car with its speed in the state: x = (x, y, yaw, v), u = (acceleration, steer).

    v' = a, saturated to [v_min, speed] (v_min = 0 when forward_only, else -speed);
    the pose evolves as the kinematic car's.
    """

    name = "car2"
    state_names: tuple[str, ...] = ("x", "y", "yaw", "v")
    control_names: tuple[str, ...] = ("accel", "steer")
    length: float = _p(0.5, "wheelbase (m)")
    speed: float = _p(1.0, "largest speed (m/s)")
    accel: float = _p(1.0, "largest acceleration (m/s^2)")
    steer: float = _p(0.6, "largest steering angle (rad), below pi/2")
    forward_only: bool = _p(False, "speed stays >= 0")

    def __post_init__(self):
        _positive(self, "length", "speed", "accel", "steer")
        _control_box(self, (-self.accel, -self.steer), (self.accel, self.steer))
        if max(abs(self.control_low[1]), abs(self.control_high[1])) >= math.pi / 2:
            raise UserError("model 'car2': steering bound must be below pi/2 (tan is singular)")
        object.__setattr__(self, "extra_low", (0.0 if self.forward_only else -self.speed,))
        object.__setattr__(self, "extra_high", (self.speed,))

    def deriv(self, x, u):
        v = x[..., 3]
        return np.stack([v * np.cos(x[..., 2]), v * np.sin(x[..., 2]), v * np.tan(u[..., 1]) / self.length,
                         u[..., 0]], axis=-1)

    def clamp(self, x):
        x = x.copy()
        x[..., 3] = np.clip(x[..., 3], self.extra_low[0], self.extra_high[0])
        return x

    def max_rate(self):
        s = float(np.max(np.abs(self.bounds[0][1:].tolist() + self.bounds[1][1:].tolist())))
        return self.speed * (1 + 0.5 * math.tan(s) / self.length)


MODELS = {"unicycle": Unicycle, "diffdrive": DiffDrive, "car": KinematicCar, "car2": SecondOrderCar}


def model_params(name: str) -> list[str]:
    cls = MODELS[name]
    return [f.name for f in fields(cls) if f.name not in ("state_names", "control_names", "extra_low", "extra_high")]


def make_model(name: str, **params) -> Model:
    """A model by name; unknown names or parameters are one-line UserErrors."""
    if name not in MODELS:
        raise UserError(f"unknown robot model {name!r}; valid: {', '.join(MODELS)}, physics")
    valid = model_params(name)
    for k in params:
        if k not in valid:
            raise UserError(f"model {name!r} has no parameter {k!r}; valid: {', '.join(valid)}")
    return MODELS[name](**params)


# -- integration ----------------------------------------------------------------
def rk4(model: Model, x: np.ndarray, u: np.ndarray, dt: float) -> np.ndarray:
    """One RK4 step of x' = f(x, u) (batched), yaw wrapped, limits saturated."""
    with np.errstate(all="ignore"):  # a diverging model yields inf/NaN; callers treat it as invalid
        k1 = model.deriv(x, u)
        k2 = model.deriv(x + 0.5 * dt * k1, u)
        k3 = model.deriv(x + 0.5 * dt * k2, u)
        k4 = model.deriv(x + dt * k3, u)
        y = x + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    y[..., 2] = wrap_angle(y[..., 2])
    return model.clamp(y)


def valid_prefix(valid, xs: np.ndarray, x0: np.ndarray, steps: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """OMPL's propagateWhileValid over precomputed sub-step states xs[S, sub, K, n] of K motions from x0[K, n]
    lasting steps[K]: all their states checked in one `valid` call; (end states, valid steps taken)."""
    S, sub, K, n = xs.shape
    live = np.arange(S)[:, None] < steps[None, :]  # [S, K] steps each motion takes
    ok = np.zeros((S, sub, K), dtype=bool)
    si, ki = np.nonzero(live)
    ok[si, :, ki] = valid(xs[si, :, ki].reshape(-1, n)).reshape(len(si), sub)
    good = ok.all(axis=1) & live  # [S, K]
    nvalid = np.where(good.all(axis=0), steps, np.argmin(good, axis=0))
    ends = np.array(x0, dtype=float)
    done = np.flatnonzero(nvalid > 0)
    ends[done] = xs[nvalid[done] - 1, sub - 1, done]
    return ends, nvalid.astype(np.int64)


# -- scene coupling ---------------------------------------------------------------
class PoseMap:
    """Map a model's planar pose to the scene's configuration (SE2, planar SE3, or R2).

    SE3 scenes (Kautham problems with the Z limits pinned) keep z and the tilt of
    the start; yaw turns about the world z axis. R2 scenes drop the heading.
    """

    def __init__(self, scene: Scene, start_config=None):
        self.kind, self.dim = scene.space.kind, scene.space.dim
        if self.kind == "Rn" and self.dim != 2:
            raise UserError(f"scene {scene.name!r}: planar robot models need an SE2, planar SE3 or R2 space, "
                            f"got {self.kind} of dimension {self.dim}")
        self.z = 0.0
        if self.kind == "SE3":  # the start's height, else the middle of the z bounds
            if start_config is not None or scene.query is not None:
                self.z = float(np.asarray(start_config if start_config is not None else scene.query.start)[2])
            else:
                self.z = 0.5 * (scene.space.low[2] + scene.space.high[2])

    def to_config(self, x: np.ndarray) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        if self.kind == "SE2":
            return x[..., :3]
        if self.kind == "Rn":
            return x[..., :2]
        h = 0.5 * x[..., 2]
        z = np.full(x.shape[:-1], self.z)
        zero = np.zeros(x.shape[:-1])
        return np.stack([x[..., 0], x[..., 1], z, zero, zero, np.sin(h), np.cos(h)], axis=-1)

    def from_config(self, q: np.ndarray) -> np.ndarray:
        """Planar pose (x, y, yaw) of configurations [..., d]."""
        q = np.asarray(q, dtype=float)
        if self.kind == "SE2":
            return q[..., :3]
        if self.kind == "Rn":
            return np.concatenate([q[..., :2], np.zeros(q.shape[:-1] + (1,))], axis=-1)
        qx, qy, qz, qw = q[..., 3], q[..., 4], q[..., 5], q[..., 6]
        yaw = np.arctan2(2 * (qw * qz + qx * qy), 1 - 2 * (qy * qy + qz * qz))
        return np.stack([q[..., 0], q[..., 1], yaw], axis=-1)


@dataclass
class PropagationSettings:
    """How controls are applied: OMPL's propagation step and duration range (in steps)."""

    step: float = 0.1
    min_duration: int = 1
    max_duration: int = 10
    resolution: float = 0.005

    def __post_init__(self):
        if not (math.isfinite(self.step) and self.step > 0):
            raise UserError(f"propagation_step must be positive, got {self.step}")
        if int(self.min_duration) != self.min_duration or int(self.max_duration) != self.max_duration:
            raise UserError(f"control durations are whole numbers of propagation steps, got "
                            f"{self.min_duration}..{self.max_duration}")
        if self.min_duration < 1:
            raise UserError(f"min_duration must be at least 1 propagation step, got {self.min_duration}")
        if self.max_duration < self.min_duration:
            raise UserError(f"max_duration {self.max_duration} < min_duration {self.min_duration}")
        if not self.resolution > 0:
            raise UserError(f"resolution must be positive, got {self.resolution}")
        self.min_duration, self.max_duration = int(self.min_duration), int(self.max_duration)


class Propagator:
    """Batched propagation of an analytic model in one scene, with validity along segments.

    `valid_configs(q[B, d]) -> bool[B]` is the scene's checker (collision + bounds);
    states beyond the model's own limits or not finite are invalid too.
    """

    def __init__(self, model: Model, scene: Scene, valid_configs, settings: PropagationSettings,
                 start_config=None):
        self.model, self.scene, self.settings = model, scene, settings
        self.valid_configs = valid_configs
        self.poses = PoseMap(scene, start_config)
        self.space = scene.space
        ext = scene.space.max_extent if scene.space.kind != "Rn" else scene.space.max_extent + 0.5 * np.pi
        self.substeps = max(1, int(math.ceil(model.max_rate() * settings.step / (settings.resolution * ext))))
        self.dt = settings.step / self.substeps
        self.state_dim, self.control_dim = model.state_dim, model.control_dim
        self.low, self.high = model.bounds
        self.nan_states = 0  # non-finite states produced (and discarded)
        self.checks = 0

    # -- states -------------------------------------------------------------------
    def config(self, x: np.ndarray) -> np.ndarray:
        return self.poses.to_config(x)

    def state_from_config(self, q, extra=None) -> np.ndarray:
        """A model state at configuration q (extra entries zero unless given)."""
        pose = self.poses.from_config(np.asarray(q, dtype=float))
        n_extra = self.state_dim - 3
        shape = pose.shape[:-1] + (n_extra,)
        ex = np.zeros(shape) if extra is None else np.broadcast_to(extra, shape)
        return np.concatenate([pose, ex], axis=-1)

    def finite_and_limited(self, x: np.ndarray) -> np.ndarray:
        ok = np.all(np.isfinite(x), axis=-1)
        if self.state_dim > 3:
            lo, hi = np.asarray(self.model.extra_low), np.asarray(self.model.extra_high)
            with np.errstate(invalid="ignore"):
                ok &= np.all((x[..., 3:] >= lo - 1e-9) & (x[..., 3:] <= hi + 1e-9), axis=-1)
        return ok

    def valid(self, x: np.ndarray) -> np.ndarray:
        """bool[B] for model states x[B, n]."""
        x = np.atleast_2d(np.asarray(x, dtype=float))
        ok = self.finite_and_limited(x)
        self.nan_states += int(np.sum(~np.all(np.isfinite(x), axis=-1)))
        idx = np.flatnonzero(ok)
        if idx.size:
            self.checks += idx.size
            ok[idx] = self.valid_configs(self.config(x[idx]))
        return ok

    def reach(self) -> float:
        """Upper bound on the pose distance one control (max_duration steps) moves the robot."""
        return self.model.max_rate() * self.settings.step * self.settings.max_duration

    def pose_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Bounds of (x, y)."""
        return np.asarray(self.space.low[:2]), np.asarray(self.space.high[:2])

    def extra_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        return np.asarray(self.model.extra_low, dtype=float), np.asarray(self.model.extra_high, dtype=float)

    def sample_states(self, rng: np.random.Generator, n: int) -> np.ndarray:
        sp = self.space
        lo, hi = np.asarray(sp.low[:2]), np.asarray(sp.high[:2])
        pose = np.concatenate([rng.uniform(lo, hi, (n, 2)), rng.uniform(-np.pi, np.pi, (n, 1))], axis=1)
        if self.state_dim == 3:
            return pose
        extra = rng.uniform(self.model.extra_low, self.model.extra_high, (n, self.state_dim - 3))
        return np.concatenate([pose, extra], axis=1)

    def distance(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """SE2 distance of the poses (OMPL's weights) plus |extra| differences weighted by 0.5."""
        d = np.linalg.norm(a[..., :2] - b[..., :2], axis=-1) + 0.5 * np.abs(wrap_angle(a[..., 2] - b[..., 2]))
        if self.state_dim > 3:
            d = d + 0.5 * np.sum(np.abs(a[..., 3:] - b[..., 3:]), axis=-1)
        return d

    def sample_controls(self, rng: np.random.Generator, k: int) -> np.ndarray:
        return rng.uniform(self.low, self.high, (k, self.control_dim))

    def sample_steps(self, rng: np.random.Generator, k: int) -> np.ndarray:
        s = self.settings
        return rng.integers(s.min_duration, s.max_duration + 1, k)

    # -- propagation ---------------------------------------------------------------
    def check_controls(self, u: np.ndarray) -> None:
        u = np.asarray(u, dtype=float)
        if u.shape[-1] != self.control_dim:
            raise UserError(f"controls have {u.shape[-1]} values, model {self.model.name!r} takes {self.control_dim}")
        tol = 1e-9 * (1 + np.abs(self.high - self.low))
        if np.any(u < self.low - tol) or np.any(u > self.high + tol) or not np.all(np.isfinite(u)):
            raise UserError(f"controls outside the bounds [{self.low.tolist()}, {self.high.tolist()}]")

    def step(self, x: np.ndarray, u: np.ndarray, check_end: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """One propagation step for states x[K, n] under controls u[K, m].

        Returns (x_next[K, n], ok[K]); every sub-step state is checked (the end state
        too unless `check_end` is False, for OMPL which checks it itself); x_next is
        NaN where the step is invalid.
        """
        x = np.array(x, dtype=float, ndmin=2)
        u = np.broadcast_to(np.asarray(u, dtype=float), (len(x), self.control_dim))
        subs = []
        for _ in range(self.substeps):
            x = rk4(self.model, x, u, self.dt)
            subs.append(x)
        check = subs if check_end else subs[:-1]
        ok = np.all(np.isfinite(x), axis=-1)
        self.nan_states += int(np.sum(~ok))
        if check:
            k = len(x)
            flat = np.concatenate(check, axis=0)
            ok_all = self.valid(flat).reshape(len(check), k)
            ok &= np.all(ok_all, axis=0)
        x = np.where(ok[:, None], x, np.nan)
        return x, ok

    def propagate(self, x0: np.ndarray, u: np.ndarray, steps: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Propagate while valid: K controls u[K, m] for steps[K] propagation steps from x0[n] or x0[K, n].

        Returns (end[K, n], nvalid[K]): the state after the last valid step and the
        number of valid steps taken (OMPL's propagateWhileValid).
        """
        u = np.atleast_2d(np.asarray(u, dtype=float))
        steps = np.asarray(steps, dtype=np.int64).reshape(-1)
        x = np.array(np.broadcast_to(np.asarray(x0, dtype=float), (len(u), self.state_dim)))
        nvalid = np.zeros(len(u), dtype=np.int64)
        alive = steps > 0
        for s in range(int(steps.max(initial=0))):
            idx = np.flatnonzero(alive)
            if not idx.size:
                break
            nxt, ok = self.step(x[idx], u[idx])
            good = idx[ok]
            x[good] = nxt[ok]
            nvalid[good] += 1
            alive[idx[~ok]] = False
            alive &= nvalid < steps
        return x, nvalid

    def rollout(self, x0: np.ndarray, controls: np.ndarray, steps: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Replay P paths at once: x0[P, n], controls[P, S, m], steps[P, S] (0 = padding).

        Returns (states[P, S + 1, n] at each segment end, ok[P]); a path is ok when
        every step of every segment is valid.
        """
        x = np.array(np.atleast_2d(x0), dtype=float)
        controls = np.asarray(controls, dtype=float)
        steps = np.asarray(steps, dtype=np.int64)
        P, S = steps.shape
        out = np.full((P, S + 1, self.state_dim), np.nan)
        out[:, 0] = x
        ok = self.valid(x)
        for s in range(S):
            left = steps[:, s].copy()
            while True:
                idx = np.flatnonzero((left > 0) & ok)
                if not idx.size:
                    break
                nxt, good = self.step(x[idx], controls[idx, s])
                x[idx] = nxt
                ok[idx[~good]] = False
                left[idx] -= 1
            out[:, s + 1] = np.where(ok[:, None], x, np.nan)
        return out, ok
