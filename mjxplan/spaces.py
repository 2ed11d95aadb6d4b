"""Planning spaces: R^n, SE2 and SE3, with OMPL's conventions.

A configuration is a flat float vector:
  Rn   q = (q_1 .. q_n)
  SE2  q = (x, y, yaw), yaw wrapped to [-pi, pi)
  SE3  q = (x, y, z, qx, qy, qz, qw), a unit quaternion in OMPL's (x, y, z, w) order

Distances follow OMPL's compound spaces: SE2 = |dxy| + 0.5 * |dyaw|,
SE3 = |dxyz| + arc(q1, q2) with arc = acos(|<q1, q2>|).

Every function works on numpy arrays (returning numpy) and on jax arrays
(returning jax), so OMPL callbacks stay in numpy and jitted code in jax.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

try:  # jax is a dependency, but keep numpy paths importable without it
    import jax.numpy as jnp
except ImportError:  # pragma: no cover
    jnp = None

KINDS = ("Rn", "SE2", "SE3")


def _xp(*arrays):
    if jnp is not None and any(not isinstance(a, (np.ndarray, float, int, np.generic)) for a in arrays):
        return jnp
    return np


def wrap_angle(a):
    xp = _xp(a)
    return xp.mod(a + np.pi, 2 * np.pi) - np.pi


@dataclass(frozen=True)
class Space:
    """A planning space.

    `low`/`high` bound the position part: all n coordinates for Rn, (x, y) for
    SE2, (x, y, z) for SE3. `names` label each configuration coordinate.
    """

    kind: str
    low: tuple[float, ...]
    high: tuple[float, ...]
    names: tuple[str, ...] = field(default=())

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ValueError(f"unknown planning space {self.kind!r}; valid: {', '.join(KINDS)}")
        npos = {"SE2": 2, "SE3": 3}.get(self.kind, len(self.low))
        if len(self.low) != npos or len(self.high) != npos:
            raise ValueError(f"{self.kind} space needs {npos} bounds, got low={self.low} high={self.high}")
        for i, (lo, hi) in enumerate(zip(self.low, self.high)):
            if not lo <= hi:
                raise ValueError(f"space bound {i}: min {lo} > max {hi}")
        if not self.names:
            object.__setattr__(self, "names", default_names(self.kind, self.dim))
        elif len(self.names) != self.dim:
            raise ValueError(f"{self.kind} space of dimension {self.dim} got {len(self.names)} names")
        object.__setattr__(self, "low", tuple(float(v) for v in self.low))
        object.__setattr__(self, "high", tuple(float(v) for v in self.high))

    # -- shape ------------------------------------------------------------
    @property
    def dim(self) -> int:
        return {"SE2": 3, "SE3": 7}.get(self.kind, len(self.low))

    @property
    def npos(self) -> int:
        """Number of leading position coordinates (bounded by low/high)."""
        return len(self.low)

    @property
    def workspace_dim(self) -> int:
        return {"SE2": 2, "SE3": 3}.get(self.kind, len(self.low))

    @property
    def max_extent(self) -> float:
        """OMPL's getMaximumExtent: the largest distance between two states."""
        span = float(np.linalg.norm(np.subtract(self.high, self.low)))
        if self.kind == "SE2":
            return span + 0.5 * np.pi
        if self.kind == "SE3":
            return span + 0.5 * np.pi
        return span

    # -- operations -------------------------------------------------------
    def sample(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """n uniform states, shape [n, dim]."""
        pos = rng.uniform(self.low, self.high, size=(n, self.npos))
        if self.kind == "Rn":
            return pos
        if self.kind == "SE2":
            return np.concatenate([pos, rng.uniform(-np.pi, np.pi, size=(n, 1))], axis=1)
        quat = rng.normal(size=(n, 4))
        quat /= np.linalg.norm(quat, axis=1, keepdims=True)
        return np.concatenate([pos, quat], axis=1)

    def normalize(self, q):
        """Canonical form: wrapped yaw, unit quaternion with w >= 0."""
        xp = _xp(q)
        if self.kind == "SE2":
            return xp.concatenate([q[..., :2], wrap_angle(q[..., 2:3])], axis=-1)
        if self.kind == "SE3":
            quat = q[..., 3:7] / xp.linalg.norm(q[..., 3:7], axis=-1, keepdims=True)
            quat = xp.where(quat[..., 3:4] < 0, -quat, quat)
            return xp.concatenate([q[..., :3], quat], axis=-1)
        return q

    def in_bounds(self, q):
        xp = _xp(q)
        pos = q[..., : self.npos]
        ok = xp.all((pos >= xp.asarray(self.low)) & (pos <= xp.asarray(self.high)), axis=-1)
        return ok & xp.all(xp.isfinite(q), axis=-1)

    def distance(self, a, b):
        xp = _xp(a, b)
        n = self.npos
        d = xp.linalg.norm(a[..., :n] - b[..., :n], axis=-1)
        if self.kind == "SE2":
            d = d + 0.5 * xp.abs(wrap_angle(a[..., 2] - b[..., 2]))
        elif self.kind == "SE3":
            dot = xp.abs(xp.sum(a[..., 3:7] * b[..., 3:7], axis=-1))
            d = d + xp.arccos(xp.clip(dot, 0.0, 1.0))
        return d

    def interpolate(self, a, b, t):
        """State at fraction t of the way from a to b (t broadcasts on the batch)."""
        xp = _xp(a, b, t)
        t = xp.asarray(t)[..., None]
        n = self.npos
        pos = a[..., :n] + t * (b[..., :n] - a[..., :n])
        if self.kind == "Rn":
            return pos
        if self.kind == "SE2":
            yaw = wrap_angle(a[..., 2:3] + t * wrap_angle(b[..., 2:3] - a[..., 2:3]))
            return xp.concatenate([pos, yaw], axis=-1)
        return xp.concatenate([pos, slerp(a[..., 3:7], b[..., 3:7], t)], axis=-1)

    def to_dict(self) -> dict:
        return {"kind": self.kind, "low": list(self.low), "high": list(self.high), "names": list(self.names)}

    @classmethod
    def from_dict(cls, d: dict) -> "Space":
        return cls(d["kind"], tuple(d["low"]), tuple(d["high"]), tuple(d.get("names", ())))


def slerp(q0, q1, t):
    """Spherical interpolation of unit quaternions along the shorter arc."""
    xp = _xp(q0, q1, t)
    dot = xp.sum(q0 * q1, axis=-1, keepdims=True)
    q1 = xp.where(dot < 0, -q1, q1)
    dot = xp.clip(xp.abs(dot), 0.0, 1.0)
    theta = xp.arccos(dot)
    s = xp.sin(theta)
    small = s < 1e-6
    safe = xp.where(small, 1.0, s)
    w0 = xp.where(small, 1 - t, xp.sin((1 - t) * theta) / safe)
    w1 = xp.where(small, t, xp.sin(t * theta) / safe)
    out = w0 * q0 + w1 * q1
    return out / xp.linalg.norm(out, axis=-1, keepdims=True)


def default_names(kind: str, dim: int) -> tuple[str, ...]:
    if kind == "SE2":
        return ("x", "y", "yaw")
    if kind == "SE3":
        return ("x", "y", "z", "qx", "qy", "qz", "qw")
    return tuple(("x", "y", "z")[i] if dim <= 3 else f"q{i}" for i in range(dim))


def quat_xyzw_to_wxyz(q):
    xp = _xp(q)
    return xp.concatenate([q[..., 3:4], q[..., 0:3]], axis=-1)


def quat_wxyz_to_xyzw(q):
    xp = _xp(q)
    return xp.concatenate([q[..., 1:4], q[..., 0:1]], axis=-1)
