"""The shared base of our own geometric planners (OMPL's algorithms the ompl 2.0 wheel does not construct).

A planner here is a plain Python class behind the `registry.Expert` protocol,
not an `ompl.base.Planner` subclass (a Python Planner subclass crashes this
wheel once a second planner or ProblemDefinition is made). It works on numpy
configuration vectors with `mjxplan.spaces.Space` and `FastValidity`:

    class MyRRT(OwnPlanner):
        name = "MyRRT"
        def defaults(self):                     # parameter defaults, reset for every expert
            self.range = 0.0                    # 0: OMPL's default, 0.2 * the space's maximum extent
        def setRange(self, value: float) -> None:   # typed one-argument setters are the planner's
            self.range = self.positive("range", value, zero_ok=True)   # parameters ("range")
        def plan(self, start, goal):            # -> list of states start..goal, or None
            while not self.stop():              # one call per main-loop iteration (the budget's unit)
                q = self.sample_or_goal(goal, 0.05)
                ...

    PlannerInfo("MyRRT", impl="mjxplan.experts.own.my_rrt:MyRRT")   # in ompl_planners.PLANNERS

What the base does (so subclasses do not):
  * validates the config (`validate_config`) and calls the setters it names;
  * `solve(start, goal, seed)`: normalises and checks the endpoints
    (invalid_start / invalid_goal), seeds `self.rng` (numpy Generator) from the
    seed, so the same seed gives the same path, runs `plan`, simplifies the
    path with OMPL's PathSimplifier (when `config.simplify`; the same
    simplification as `OmplExpert`), and fills the `PlanResult` as OmplExpert
    does (status exact/timeout, checks, iterations, cost, exact endpoints,
    and `checker.checks += result.checks`);
  * `stop()`: True once `config.iterations` main-loop iterations are spent
    (when set) or `config.time_limit` has passed;
  * checks: `valid(q)`, `motion_valid(a, b)` (one motion, FastValidity's
    batched states), `motions_valid(A, B)` (many motions in one batched
    Checker call, bool[m]);
  * geometry: `sample()`, `sample_or_goal(goal, bias)`, `sample_near(q, d)`,
    `valid_sample_near(q, d)`, `distance(a, B)`, `steer(a, b, d)` and `Tree`
    (states, parents, subtree removal, linear-scan nearest neighbours in numpy).

`config.incremental` is not honoured: every query grows a fresh tree (kept
as `self.tree` until the next query, for inspection).
"""
from __future__ import annotations

import math
import time

import numpy as np

from ...collision.checker import Checker
from ...errors import UserError
from ..base import ExpertConfig, PlanResult, validate_config
from ..fastcheck import FastValidity
from ..ompl_planners import planner_spec, resolve_planner

_ENDPOINT_TOL = 1e-6
RANGE_FRACTION = 0.2  # OMPL's SelfConfig::configurePlannerRange: 0.2 * the maximum extent
BATCH_COPIES = 16  # robot copies of the batched checker's model (motions_valid)


class Tree:
    """A growing tree of states: `add(q, parent) -> index`, `nearest(q)`, `path_to(i)`, `remove(i)`.

    A parent is always added before its children (parent index < child index).
    Removed nodes (`remove`: a node and its subtree) stay in the arrays, marked
    dead, and are never nearest.
    """

    def __init__(self, space, dim: int, capacity: int = 1024):
        self.space = space
        self.q = np.empty((capacity, dim))
        self.parent = np.empty(capacity, dtype=np.int64)
        self.alive = np.zeros(capacity, dtype=bool)
        self.n = 0
        self.removed = 0
        self._kd, self._kd_idx, self._kd_m = None, np.zeros(0, dtype=np.int64), 0

    def add(self, q, parent: int = -1) -> int:
        if self.n == len(self.q):
            self.q = np.concatenate([self.q, np.empty_like(self.q)])
            self.parent = np.concatenate([self.parent, np.empty_like(self.parent)])
            self.alive = np.concatenate([self.alive, np.zeros_like(self.alive)])
        i = self.n
        self.q[i], self.parent[i], self.alive[i] = q, parent, True
        self.n += 1
        return i

    def remove(self, i: int) -> int:
        """Remove node i and its subtree; returns how many nodes were removed."""
        n = self.n
        dead = np.zeros(n, dtype=bool)
        dead[i] = True
        par = self.parent[:n]
        has = par >= 0
        while True:  # one vectorised pass per tree level below i
            grow = self.alive[:n] & ~dead & has & dead[np.where(has, par, 0)]
            if not grow.any():
                break
            dead |= grow
        dead &= self.alive[:n]
        self.alive[:n] &= ~dead
        k = int(dead.sum())
        self.removed += k
        return k

    @property
    def states(self) -> np.ndarray:
        return self.q[:self.n]

    def distances(self, q, lo: int = 0) -> np.ndarray:
        """Distance of nodes lo.. to q (inf for removed nodes)."""
        d = self.space.distance(self.q[lo:self.n], np.asarray(q))
        if self.removed:
            d = np.where(self.alive[lo:self.n], d, np.inf)
        return d

    def nearest(self, q) -> int:
        """The nearest live node (exact). Nodes 0..m-1 sit in a KD-tree over their position
        coordinates (all of R^n; x, y(, z) of SE2/SE3), newer ones in a buffer scanned linearly;
        the KD-tree is rebuilt when the buffer outgrows ~4 sqrt(m). For SE2/SE3 the position
        distance is a lower bound of the space's distance: the nearest by position gives a
        radius, and every node within it by position is a candidate."""
        q = np.asarray(q, dtype=float)
        m = self._kd_m
        if self.n - m > max(256, 4 * int(math.sqrt(m))):
            self._rebuild()
            m = self._kd_m
        best, arg = math.inf, -1
        if self.n > m:
            d = self.distances(q, m)
            j = int(np.argmin(d))
            best, arg = float(d[j]), m + j
        if m:
            arg2, d2 = self._kd_nearest(q, best)
            if d2 < best:
                arg, best = arg2, d2
        return arg

    def _rebuild(self) -> None:
        from scipy.spatial import cKDTree

        live = np.flatnonzero(self.alive[:self.n])
        self._kd_idx, self._kd_m = live, self.n
        self._kd = cKDTree(self.q[live, :self.space.npos])

    def _kd_nearest(self, q, bound: float) -> tuple[int, float]:
        """(index, distance) of the nearest live node among the KD-tree's, if nearer than bound."""
        if not len(self._kd_idx):
            return -1, math.inf
        pos = q[:self.space.npos]
        if self.space.kind == "Rn":
            k = 1 if not self.removed else 4
            while True:  # nodes removed since the build are skipped
                k = min(k, len(self._kd_idx))
                dd, jj = self._kd.query(pos, k=k)
                if k == 1:
                    if self.alive[self._kd_idx[jj]]:
                        return int(self._kd_idx[jj]), float(dd)
                else:
                    live = self.alive[self._kd_idx[jj]]
                    if live.any():
                        j = int(np.argmax(live))
                        return int(self._kd_idx[jj[j]]), float(dd[j])
                if k == len(self._kd_idx):
                    return -1, math.inf
                k *= 8
        _, jj = self._kd.query(pos, k=min(8, len(self._kd_idx)))
        cand = self._kd_idx[np.atleast_1d(jj)]
        d = self.space.distance(self.q[cand], q)
        d = np.where(self.alive[cand], d, np.inf)
        radius = min(float(d.min()), bound)
        if not math.isfinite(radius):
            radius = bound if math.isfinite(bound) else np.inf
        cand = self._kd_idx[self._kd.query_ball_point(pos, radius)] if math.isfinite(radius) else self._kd_idx
        if not len(cand):
            return -1, math.inf
        d = np.where(self.alive[cand], self.space.distance(self.q[cand], q), np.inf)
        j = int(np.argmin(d))
        return int(cand[j]), float(d[j])

    def path_to(self, i: int) -> list[int]:
        """Indices root .. i."""
        out = []
        while i >= 0:
            out.append(i)
            i = int(self.parent[i])
        return out[::-1]


class OwnPlanner:
    """Base of our planners: the Expert protocol (`solve`, `close`) around a subclass's `plan`."""

    name = ""
    batched = False  # uses motions_valid: its batch checker is compiled with the expert

    def __init__(self, checker: Checker, config: ExpertConfig):
        setters = validate_config(config)
        self.checker, self.config, self.space = checker, config, checker.space
        self.spec = planner_spec(resolve_planner(config.planner))
        self.fast = FastValidity(checker, config.resolution)
        self.dim = self.space.dim
        self.max_extent = float(self.space.max_extent)
        self.rng = np.random.default_rng(0)
        self.defaults()
        for setter, value in setters:
            getattr(self, setter)(value)
        self._si = self._batch = None
        if self.batched:
            self._make_batch_checker()
        self._iters, self._budget, self._t_end, self._extra_checks = 0, 0, 0.0, 0

    # -- for subclasses --------------------------------------------------------
    def defaults(self) -> None:
        """Set parameter defaults (attributes)."""

    def plan(self, start: np.ndarray, goal: np.ndarray) -> list | None:
        """States start .. goal of a valid path, or None when `stop()` ended the search."""
        raise NotImplementedError

    def positive(self, name: str, value: float, zero_ok: bool = False, most: float = math.inf) -> float:
        """`value` if in (0, most] ([0, most] with zero_ok), else a one-line UserError."""
        v = float(value)
        if not (v >= 0 if zero_ok else v > 0) or v > most:
            lo = "[0" if zero_ok else "(0"
            raise UserError(f"planner {self.name}: parameter {name!r} must be in {lo}, {most:g}], got {value!r}")
        return v

    def range_or_default(self, value: float) -> float:
        return value if value > 0 else RANGE_FRACTION * self.max_extent

    def stop(self, count: int = 1) -> bool:
        """Count `count` main-loop iterations (pRRT: one per sample of its batch); True when the
        iteration budget or the time limit is spent."""
        self._iters += count
        return (self._budget > 0 and self._iters > self._budget) or time.perf_counter() >= self._t_end

    def valid(self, q) -> bool:
        return self.fast.valid_q(np.asarray(q, dtype=float).tolist())

    def motion_valid(self, a, b) -> bool:
        """Is the straight motion a -> b valid (a assumed valid), at the expert's resolution."""
        return self.fast.motion_valid_q(np.asarray(a, dtype=float).tolist(), np.asarray(b, dtype=float).tolist())

    def motions_valid(self, A, B) -> np.ndarray:
        """bool[m] for the motions A[i] -> B[i], all their states checked in one batched call
        (a CPU Checker twin of the expert's: many robot copies per mj_collision, whatever the
        expert's own backend, so batch sizes never trigger an MJX compilation)."""
        A, B = np.atleast_2d(np.asarray(A, dtype=float)), np.atleast_2d(np.asarray(B, dtype=float))
        if not len(A):
            return np.zeros(0, dtype=bool)
        if self._batch is None:
            self._make_batch_checker()
        # the states of FastValidity's motion check, k/n for k = 1..n (A is valid by contract)
        n = np.maximum(1, np.ceil(self.space.distance(A, B) / self.fast.step)).astype(np.int64)
        owner = np.repeat(np.arange(len(n)), n)
        first = np.cumsum(n) - n
        t = (np.arange(len(owner)) - first[owner] + 1) / n[owner]
        ok_state = self._batch.valid(self.space.interpolate(A[owner], B[owner], t))
        self._extra_checks += len(owner)
        bad = np.zeros(len(n), dtype=bool)
        bad[owner[~ok_state]] = True
        return ~bad

    def _make_batch_checker(self) -> None:
        self._batch = Checker(self.checker.scene, margin=self.checker.margin, backend="cpu", copies=BATCH_COPIES)
        self._batch.valid(np.zeros((0, self.dim)))  # compiles its multi-copy model now, not while planning

    def sample(self) -> np.ndarray:
        return self.space.sample(self.rng, 1)[0]

    def sample_near(self, q, d: float) -> np.ndarray:
        """A uniform state near q (OMPL's sampleUniformNear): each position coordinate within d
        (clamped to the bounds), yaw within d, an SE3 rotation by at most 2d (quaternion distance d)."""
        q = np.asarray(q, dtype=float)
        n, rng = self.space.npos, self.rng
        lo, hi = np.asarray(self.space.low), np.asarray(self.space.high)
        out = q.copy()
        out[:n] = rng.uniform(np.maximum(lo, q[:n] - d), np.minimum(hi, q[:n] + d))
        if self.space.kind == "SE2":
            out[2] = q[2] + rng.uniform(-d, d)
        elif self.space.kind == "SE3":
            axis = rng.normal(size=3)
            axis /= np.linalg.norm(axis) or 1.0
            half = rng.uniform(0.0, min(d, np.pi / 2))
            x, y, z, w = q[3:7]
            a, b, c = np.sin(half) * axis
            r = np.cos(half)  # (a, b, c, r) * (x, y, z, w), xyzw order
            out[3:7] = (r * x + a * w + b * z - c * y, r * y - a * z + b * w + c * x,
                        r * z + a * y - b * x + c * w, r * w - a * x - b * y - c * z)
        return self.space.normalize(out)

    def valid_sample_near(self, q, d: float, attempts: int = 100):
        """A valid state near q, or None after `attempts` tries (OMPL's UniformValidStateSampler::sampleNear)."""
        for _ in range(attempts):
            s = self.sample_near(q, d)
            if self.valid(s):
                return s
        return None

    def sample_or_goal(self, goal, goal_bias: float) -> np.ndarray:
        """The goal with probability goal_bias, else a uniform state (OMPL's goal-biased sampling)."""
        return np.array(goal, dtype=float) if self.rng.random() < goal_bias else self.sample()

    def distance(self, a, b):
        return self.space.distance(np.asarray(a), np.asarray(b))

    def steer(self, a, b, max_distance: float) -> np.ndarray:
        """b, or the state max_distance from a towards b when b is farther."""
        d = float(self.distance(a, b))
        if d <= max_distance:
            return np.array(b, dtype=float)
        return self.space.interpolate(np.asarray(a, dtype=float), np.asarray(b, dtype=float), max_distance / d)

    @staticmethod
    def reached(d: float) -> bool:
        """Whether a distance to the goal counts as at the goal (OMPL's GoalState threshold, ~0)."""
        return d <= 1e-9

    # -- the Expert protocol ---------------------------------------------------
    @property
    def checks(self) -> int:
        return self.fast.checks + self._extra_checks

    def solve(self, start, goal, seed: int = 0) -> PlanResult:
        start = np.asarray(start, dtype=float).reshape(-1)
        goal = np.asarray(goal, dtype=float).reshape(-1)
        d = self.dim
        if start.shape != (d,) or goal.shape != (d,):
            raise UserError(f"query start/goal need {d} values for the {self.space.kind} space, "
                            f"got {start.size} and {goal.size}")
        start, goal = self.space.normalize(start), self.space.normalize(goal)
        result = self._solve(start, goal, int(seed))
        self.checker.checks += result.checks
        return result

    def _solve(self, start, goal, seed: int) -> PlanResult:
        c0 = self.checks
        if not self.valid(start):
            return PlanResult(None, False, math.inf, 0.0, "invalid_start", self.checks - c0)
        if not self.valid(goal):
            return PlanResult(None, False, math.inf, 0.0, "invalid_goal", self.checks - c0)
        self.rng = np.random.default_rng([seed % 2**63, 0x6D6A78])
        self._iters, self._budget = 0, int(self.config.iterations)
        t0 = time.perf_counter()
        self._t_end = t0 + float(self.config.time_limit)
        states = self.plan(start, goal)
        t_plan = time.perf_counter() - t0
        if states is None:
            return PlanResult(None, False, math.inf, t_plan, "timeout", self.checks - c0, self._iters, t_plan)
        d = self.dim
        q = np.asarray(states, dtype=float).reshape(-1, d)
        t1 = time.perf_counter()
        if self.config.simplify and len(q) > 2:
            q = self._simplify(q, seed)
        t_simp = time.perf_counter() - t1
        dt = time.perf_counter() - t0
        checks = self.checks - c0
        if self.space.distance(q[0], start) > _ENDPOINT_TOL or self.space.distance(q[-1], goal) > _ENDPOINT_TOL:
            return PlanResult(None, False, math.inf, dt, "planner_error", checks, self._iters, t_plan, t_simp)
        if len(q) < 2:
            q = np.stack([start, goal]).reshape(2, d)
        q = self.space.normalize(q)
        q[0], q[-1] = start, goal
        cost = float(np.sum(self.space.distance(q[:-1], q[1:])))
        return PlanResult(q, True, cost, dt, "exact", checks, self._iters, t_plan, t_simp)

    def _simplify(self, q: np.ndarray, seed: int) -> np.ndarray:
        """OMPL's PathSimplifier (as OmplExpert) on the path, through our validity callbacks."""
        from ompl import base as ob
        from ompl import geometric as og
        from ompl import util as ou

        from ..ompl_expert import ompl_seed
        from ..ompl_states import array_to_state, ompl_space

        if self._si is None:
            from ..fastcheck import make_motion_validator

            ou.setLogLevel(ou.LogLevel.LOG_NONE)
            self._ospace = ompl_space(self.space)
            si = ob.SpaceInformation(self._ospace)
            si.setStateValidityChecker(self.fast.state_valid)
            si.setStateValidityCheckingResolution(self.config.resolution)
            self._mv = make_motion_validator(si, self.fast)
            si.setMotionValidator(self._mv)
            si.setup()
            self._si, self._state = si, self._ospace.allocState()
        ou.RNG.setSeed(ompl_seed(seed))
        path = og.PathGeometric(self._si)
        for s in q:
            array_to_state(self.space, s, self._state)
            path.append(self._state)
        # no time cap: a bounded number of passes, independent of the machine's load
        og.PathSimplifier(self._si).simplify(path, ob.plannerNonTerminatingCondition())
        read = self.fast.read
        return np.array([read(s) for s in path.getStates()], dtype=float).reshape(-1, self.dim)

    def close(self) -> None:
        """Drop the compiled models and OMPL objects (the motion validator and si keep each other alive)."""
        fast = self.__dict__.get("fast")
        if fast is not None:
            fast.release()
        self._si = self._mv = self._batch = None

    def __del__(self):
        try:
            self.close()
        except Exception:  # interpreter shutdown
            pass
