"""Valid-state samplers for OMPL planners, as Kautham's PRM chooses them (`Sampler 0(r) 1(h) 2(sdk) 3(g) 4(gl)`).

    uniform         0 (r)   OMPL's UniformValidStateSampler (the default)
    halton          1 (h)   ours: the Halton sequence (bases 2, 3, 5, ...) over the space's unit cube
    sdk             2 (sdk) ours: a deterministic Sukharev-grid sequence, cell centres of ever finer
                            grids (2^k cells per axis at level k, each level in bit-reversed order),
                            after Kautham's SDK sampler (Rosell et al.)
    gaussian        3 (g)   ours, OMPL's algorithm (the wheel lacks the class): a uniform state and a
                            Gaussian neighbour of it (std 0.1 of each axis' extent); kept when exactly
                            one of the two is free, so samples gather along obstacle surfaces and in
                            narrow passages
    obstacle_based  4 (gl)  OMPL's ObstacleBasedValidStateSampler (Kautham's Gaussian-like sampler
                            also concentrates samples next to obstacles)

Samples live in the unit cube of the space (Rn: each coordinate; SE2: x, y,
yaw; SE3: x, y, z, then a uniform rotation by Shoemake's method from three
cube coordinates), so Halton and SDK cover the space evenly.
"""
from __future__ import annotations

import numpy as np

from ..errors import UserError

SAMPLERS = ("uniform", "halton", "sdk", "gaussian", "obstacle_based")
KAUTHAM_CODES = {0: "uniform", 1: "halton", 2: "sdk", 3: "gaussian", 4: "obstacle_based"}
GAUSSIAN_STD = 0.1  # fraction of each axis, OMPL's magic::STD_DEV_AS_SPACE_EXTENT_FRACTION
ATTEMPTS = 100
_PRIMES = (2, 3, 5, 7, 11, 13, 17, 19, 23, 29, 31, 37, 41, 43, 47, 53, 59, 61, 67, 71, 73, 79, 83, 89, 97)


def kautham_sampler(value) -> str:
    try:
        code = int(float(value))
    except (TypeError, ValueError):
        code = -1
    if code not in KAUTHAM_CODES:
        raise UserError(f"Kautham planner parameter 'Sampler 0(r) 1(h) 2(sdk) 3(g) 4(gl)' = {value!r}: "
                        "must be 0, 1, 2, 3 or 4")
    return KAUTHAM_CODES[code]


def cube_dim(space) -> int:
    return {"SE2": 3, "SE3": 6}.get(space.kind, space.dim)


def from_cube(space, u: np.ndarray) -> np.ndarray:
    """Unit-cube points [n, cube_dim] -> configurations [n, dim]."""
    u = np.atleast_2d(u)
    lo, hi = np.asarray(space.low), np.asarray(space.high)
    n = space.npos
    pos = lo + u[:, :n] * (hi - lo)
    if space.kind == "SE2":
        return np.concatenate([pos, (-np.pi + 2 * np.pi * u[:, 2])[:, None]], 1)
    if space.kind == "SE3":
        a, b, c = u[:, 3], 2 * np.pi * u[:, 4], 2 * np.pi * u[:, 5]
        q = np.stack([np.sqrt(1 - a) * np.sin(b), np.sqrt(1 - a) * np.cos(b), np.sqrt(a) * np.sin(c),
                      np.sqrt(a) * np.cos(c)], 1)  # x y z w
        return np.concatenate([pos, q], 1)
    return pos


def halton(index: int, dim: int) -> np.ndarray:
    out = np.zeros(dim)
    for d in range(dim):
        b, f, i, r = _PRIMES[d], 1.0, index, 0.0
        while i > 0:
            f /= b
            r += f * (i % b)
            i //= b
        out[d] = r
    return out


def sdk(index: int, dim: int) -> np.ndarray:
    """The index-th point of the Sukharev-grid sequence: level k has 2^(k dim) cell centres."""
    k, base = 1, 0
    while index >= base + 2 ** (k * dim):
        base += 2 ** (k * dim)
        k += 1
    j = index - base
    bits = k * dim
    rev = int(format(j, f"0{bits}b")[::-1], 2)  # bit reversal spreads consecutive points apart
    cell = np.zeros(dim, dtype=np.int64)
    for b in range(bits):  # de-interleave: bit b goes to axis b % dim
        cell[b % dim] |= ((rev >> b) & 1) << (b // dim)
    return (cell + 0.5) / 2 ** k


def valid_sampler(name: str, space, valid_q, seed: int = 0, rng=None):
    """A function () -> a valid configuration (np.ndarray) or None after ATTEMPTS candidates.

    The same sequences as `allocator`'s OMPL samplers, for our own planners
    (experts.own.kautham_prm) that work on configuration arrays. "obstacle_based"
    is OMPL's algorithm here: a free and a blocked uniform state, then the
    last free state on the straight motion from the first toward the second.
    """
    if name not in SAMPLERS:
        raise UserError(f"unknown valid-state sampler {name!r}; valid: {', '.join(SAMPLERS)}")
    dim = cube_dim(space)
    rng = np.random.default_rng(seed) if rng is None else rng
    counter = [0]

    def candidates() -> np.ndarray:
        if name == "halton":
            counter[0] += 1
            return from_cube(space, halton(counter[0], dim))
        if name == "sdk":
            counter[0] += 1
            return from_cube(space, sdk(counter[0] - 1, dim))
        if name == "gaussian":
            u1 = rng.random(dim)
            u2 = np.clip(u1 + rng.normal(0.0, GAUSSIAN_STD, dim), 0.0, 1.0)
            return from_cube(space, np.stack([u1, u2]))
        return from_cube(space, rng.random((2 if name == "obstacle_based" else 1, dim)))

    def sample():
        for _ in range(ATTEMPTS):
            qs = candidates()
            ok = [bool(valid_q(q.tolist())) for q in qs]
            if name == "gaussian":
                if ok[0] != ok[1]:
                    return qs[0] if ok[0] else qs[1]
            elif name == "obstacle_based":
                if ok[0] != ok[1]:
                    free, blocked = (qs[0], qs[1]) if ok[0] else (qs[1], qs[0])
                    last = free
                    for t in np.linspace(0.0, 1.0, 33)[1:]:
                        q = space.interpolate(free, blocked, t)
                        if not valid_q(q.tolist()):
                            return last
                        last = q
            elif ok[0]:
                return qs[0]
        return None

    return sample


def allocator(name: str, space, valid_q, seed: int = 0):
    """A function SpaceInformation -> ValidStateSampler for `name` (None for OMPL's uniform default)."""
    from ompl import base as ob

    from .ompl_states import array_to_state

    if name not in SAMPLERS:
        raise UserError(f"unknown valid-state sampler {name!r}; valid: {', '.join(SAMPLERS)}")
    if name == "uniform":
        return None
    if name == "obstacle_based":
        return lambda si: ob.ObstacleBasedValidStateSampler(si)
    rng = np.random.default_rng(seed)
    draw = valid_sampler(name, space, valid_q, rng=rng)

    class _Sampler(ob.ValidStateSampler):
        def __init__(self, si):
            super().__init__(si)
            self.setName(name)

        def sample(self, state) -> bool:
            q = draw()
            if q is None:
                return False
            array_to_state(space, q, state)
            return True

        def sampleNear(self, state, near, distance) -> bool:  # OMPL's name
            if space.kind != "Rn":  # near-sampling on rotations: a global sample instead
                return self.sample(state)
            from .ompl_states import state_to_array

            c = state_to_array(space, near)
            lo, hi = np.asarray(space.low), np.asarray(space.high)
            for _ in range(ATTEMPTS):
                q = np.clip(c + rng.uniform(-distance, distance, space.dim), lo, hi)
                if valid_q(q.tolist()):
                    array_to_state(space, q, state)
                    return True
            return False

    return lambda si: _Sampler(si)
