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
    batched states), `motions_valid(A, B)` / `states_valid(Q)` (many motions
    or states together in FastValidity's multi-copy models, bool[m]); set
    `batched = True` on a class that uses them (its models compile up front);
  * geometry: `sample()`, `sample_or_goal(goal, bias)`, `sample_near(q, d)`,
    `valid_sample_near(q, d)`, `distance(a, B)`, `steer(a, b, d)` and `Tree`
    (states, parents, subtree removal, exact nearest neighbours: a KD-tree
    plus a linearly scanned buffer).

`config.incremental` is not honoured: every query grows a fresh tree (kept
as `self.tree` until the next query, for inspection).
"""
from __future__ import annotations

import logging
import math
import time

import numpy as np

from ...collision.checker import Checker
from ...errors import UserError
from ..base import ExpertConfig, PlanResult, validate_config
from ..fastcheck import COPIES, FastValidity
from ..ompl_planners import planner_spec, resolve_planner
from .tree import Tree  # noqa: F401 (part of the base's API)

_ENDPOINT_TOL = 1e-6
RANGE_FRACTION = 0.2  # OMPL's SelfConfig::configurePlannerRange: 0.2 * the maximum extent
COPIES_CAP = COPIES[-1]
_WARNED: set = set()


class OwnPlanner:
    """Base of our planners: the Expert protocol (`solve`, `close`) around a subclass's `plan`."""

    name = ""
    batched = False  # uses motions_valid: its multi-copy models are compiled with the expert
    incremental = False  # honours config.incremental (keeps its tree/roadmap between queries)
    nearest_queries = True  # asks `Tree.nearest`: in R^n its compiled KD-tree (jit_tree) loads with the expert

    def __init__(self, checker: Checker, config: ExpertConfig):
        setters = validate_config(config)
        self.checker, self.config, self.space = checker, config, checker.space
        self.spec = planner_spec(resolve_planner(config.planner))
        self.fast = FastValidity(checker, config.resolution)
        self.dim = self.space.dim
        self.max_extent = float(self.space.max_extent)
        self.rng = np.random.default_rng(0)
        self._samples, self._drawn = np.zeros((0, self.dim)), 0
        if config.incremental and not self.incremental and self.name not in _WARNED:
            _WARNED.add(self.name)
            logging.getLogger("mjxplan").warning("planner %s (ours): incremental is not honoured; every query "
                                                 "grows a fresh tree", self.name)
        self.defaults()
        for setter, value in setters:
            getattr(self, setter)(value)
        self._si, self._copy_of = None, {}
        if self.batched:  # compile the multi-copy models now, not while planning
            for k in COPIES:
                self._geom_copy(self.fast.batch(k))
        self._iters, self._budget, self._t_end, self._extra_checks = 0, 0, 0.0, 0
        if self.nearest_queries and self.space.kind == "Rn":
            from .jit_tree import warm_up

            warm_up()  # numba's import and compile (or cache load), not inside the planning time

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
        """bool[m] for the motions A[i] -> B[i] (A valid by contract), all their states checked
        together: FastValidity's multi-copy models, one mj_collision per model-full of states,
        contacts mapped back to their robot copy (hence to their motion)."""
        A, B = np.atleast_2d(np.asarray(A, dtype=float)), np.atleast_2d(np.asarray(B, dtype=float))
        if not len(A):
            return np.zeros(0, dtype=bool)
        # the states of FastValidity's motion check, k/n for k = 1..n
        n = np.maximum(1, np.ceil(self.space.distance(A, B) / self.fast.step)).astype(np.int64)
        owner = np.repeat(np.arange(len(n)), n)
        first = np.cumsum(n) - n
        t = (np.arange(len(owner)) - first[owner] + 1) / n[owner]
        ok_state = self.states_valid(self.space.interpolate(A[owner], B[owner], t))
        bad = np.zeros(len(n), dtype=bool)
        bad[owner[~ok_state]] = True
        return ~bad

    def states_valid(self, Q) -> np.ndarray:
        """bool[m] for states Q[m, d], a model-full at a time (counted in `checks`)."""
        Q = np.atleast_2d(np.asarray(Q, dtype=float))
        self._extra_checks += len(Q)
        ok = np.asarray(self.space.in_bounds(Q), dtype=bool)
        idx = np.flatnonzero(ok)
        cap = self.fast.batch(COPIES_CAP).copies  # the largest model's (fewer with self-collision)
        for s in range(0, len(idx), cap):
            part = idx[s:s + cap]
            b = self.fast.batch(len(part))
            b.view[:len(part)] = Q[part]
            b.view[len(part):] = Q[part[-1]]  # spare copies repeat a state of the pass
            if b.run():
                continue
            copy = self._geom_copy(b)[b.data.contact.geom[:b.data.ncon]].max(axis=1)
            ok[part[np.unique(copy[(copy >= 0) & (copy < len(part))])]] = False
        return ok

    def _geom_copy(self, b) -> np.ndarray:
        """[ngeom] robot copy of each geom of a FastValidity batch model (-1: obstacles), as compile_scene's."""
        got = self._copy_of.get(id(b))
        if got is None:
            m = b.model
            got = np.full(m.ngeom, -1, dtype=np.int64)
            for g in range(m.ngeom):
                name = m.body(m.geom_bodyid[g]).name
                if name.startswith("r") and "_" in name and name[1:name.index("_")].isdigit():
                    got[g] = int(name[1:name.index("_")])
            self._copy_of[id(b)] = got
        return got

    def sample(self) -> np.ndarray:
        """A uniform state (drawn from the query's Generator 256 at a time: numpy calls cost more than the draw)."""
        if self._drawn >= len(self._samples):
            self._samples, self._drawn = self.space.sample(self.rng, 256), 0
        self._drawn += 1
        return self._samples[self._drawn - 1].copy()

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
        a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
        if self.space.kind == "Rn":  # the hot path: straight lines, no dispatch
            diff = b - a
            d = math.sqrt(float(diff @ diff))
            return b.copy() if d <= max_distance else a + diff * (max_distance / d)
        d = float(self.distance(a, b))
        if d <= max_distance:
            return b.copy()
        return self.space.interpolate(a, b, max_distance / d)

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
        self._samples, self._drawn = np.zeros((0, self.dim)), 0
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
        self._si = self._mv = None
        self._copy_of = {}

    def __del__(self):
        try:
            self.close()
        except Exception:  # interpreter shutdown
            pass
