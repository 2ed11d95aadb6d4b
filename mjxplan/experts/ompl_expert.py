"""The OMPL geometric expert: one SimpleSetup per environment, one planner per query.

A fresh planner and path simplifier are made for every query right after
seeding OMPL's RNG, so a query's result depends only on (start, goal, seed),
not on the queries solved before it in this process: a dataset is then the
same whatever the number of workers or how queries are split among them.
"""
from __future__ import annotations

import math
import time

import numpy as np

from ..errors import UserError
from ..collision.checker import Checker
from .base import ExpertConfig, PlanResult, validate_config
from .ompl_states import array_to_state, ompl_space
from .fastcheck import FastValidity, make_motion_validator
from .ompl_planners import CELL_SIZE, planner_spec, resolve_planner

_ENDPOINT_TOL = 1e-6


def ompl_seed(seed: int) -> int:
    """OMPL seeds must be positive 32-bit values."""
    return int(seed) % (2**31 - 2) + 1


def kautham_rotation_weight(scene) -> float | None:
    """OMPL's SO3 subspace weight that makes its near-state draws match Kautham's, from the robot's
    `<WeightSE3 rho_t rho_r>` (None: the file sets none, or no SE3 robot).

    Kautham (`KauthamStateSampler::sampleUniformNear`) draws a state near another within its weighted
    metric's ball, so the rotation moves at most range/rho_r and the position range/rho_t. OMPL's compound
    sampler instead gives each subspace the range times its weight's share, and SO3 a uniform rotation
    once that share passes pi/4. Weights 1 and w = rho_t/rho_r give the rotation w/(1+w) of the range and
    the position 1/(1+w): Kautham's ratio, and about its bounds for the demos' rho_t 1 and rho_r >> 1.
    """
    w = ((scene.meta.get("kautham") or {}).get("robot") or {}).get("weight_se3")
    if scene.space.kind != "SE3" or not w:
        return None
    rho_t, rho_r = float(w.get("rho_t", 1.0)), float(w.get("rho_r", 1.0))
    if not (rho_t > 0 and rho_r > 0) or rho_t == rho_r:
        return None
    return rho_t / rho_r


class OmplExpert:
    """Plans queries in one environment with one OMPL geometric planner."""

    def __init__(self, checker: Checker, config: ExpertConfig):
        from ompl import base as ob
        from ompl import geometric as og
        from ompl import util as ou

        self._setters = validate_config(config)
        ou.setLogLevel(ou.LogLevel.LOG_NONE)
        self.checker, self.config, self.space = checker, config, checker.space
        self.spec = planner_spec(resolve_planner(config.planner))
        self._og, self._ob = og, ob
        self.fast = FastValidity(checker, config.resolution)
        self.ospace = ompl_space(self.space)
        self.ss = og.SimpleSetup(self.ospace)
        self.ss.setStateValidityChecker(self.fast.state_valid)
        self.si = self.ss.getSpaceInformation()
        self.si.setStateValidityCheckingResolution(config.resolution)
        # planners that draw near states honour a Kautham robot's SE3 weights; OMPL's discrete validator
        # then spaces its states by the weighted metric, so found paths are re-checked with ours (_solve)
        w = kautham_rotation_weight(checker.scene) if self.spec.info.samples_near else None
        self._recheck = w is not None
        if self._recheck:
            self.ospace.setSubspaceWeight(1, w)
        if not self.spec.info.last_valid:
            # KPIECE-type planners call checkMotion(s1, s2, lastValid), which the wheel's
            # Python trampoline answers without filling lastValid: they keep OMPL's own
            # discrete validator (one Python state callback per state).
            self._mv = make_motion_validator(self.si, self.fast)
            self.si.setMotionValidator(self._mv)
        if config.sampler != "uniform":  # Kautham's PRM samplers (experts.samplers)
            from .samplers import allocator

            self._sampler_alloc = allocator(config.sampler, self.space, self.fast.valid_q)
            self.si.setValidStateSamplerAllocator(self._sampler_alloc)
        self.si.setup()
        self.objective = ob.PathLengthOptimizationObjective(self.si)
        self.ss.setOptimizationObjective(self.objective)
        self.planner = None
        self._start, self._goal = self.ospace.allocState(), self.ospace.allocState()

    @property
    def name(self) -> str:
        return self.spec.name

    def close(self) -> None:
        """Free the models and the planner's data now.

        The wheel keeps a Python motion validator and its SpaceInformation alive
        through each other (a reference cycle through C++ that Python's
        collector cannot see), so what they reach is dropped by hand here;
        `__del__` does it when the expert goes away.
        """
        fast = self.__dict__.get("fast")
        if fast is not None:
            fast.release()
        self.planner = None
        ss = self.__dict__.pop("ss", None)
        if ss is not None and self.__dict__.get("_planned"):
            ss.clear()  # frees the planner's tree/roadmap (only once set up: AORRTC crashes otherwise)

    def __del__(self):
        try:
            self.close()
        except Exception:  # interpreter shutdown
            pass

    def _new_planner(self):
        p = getattr(self._og, self.spec.name)(self.si)
        for setter, value in self._setters:
            if setter == CELL_SIZE:
                self._set_cell_size(p, value)
                continue
            try:
                getattr(p, setter)(value)
            except (RuntimeError, ValueError) as e:
                raise UserError(f"planner {self.spec.name}: {setter}({value!r}) failed: {e}") from None
        return p

    def _set_cell_size(self, planner, size: float) -> None:
        """Kautham's KPIECE "Cell Size" (omplKPIECEplanner.cpp, setParameters): every axis of the space's default
        projection, which the planner then uses; negative keeps OMPL's default (extent/20 per axis)."""
        if size == 0:
            raise UserError(f"planner {self.spec.name}: cell_size must be positive (negative: the projection's default)")
        pe = self.ospace.getDefaultProjection()
        if size > 0:
            for i in range(pe.getDimension()):
                pe.setCellSizes(i, float(size))
        planner.setProjectionEvaluator(pe)

    def _termination(self, counter: list):
        ob = self._ob
        budget = self.config.iterations
        if budget <= 0:  # OMPL's own timer: no Python call per iteration
            return ob.timedPlannerTerminationCondition(self.config.time_limit)
        t_end = time.perf_counter() + self.config.time_limit
        perf = time.perf_counter

        def fn():
            counter[0] += 1
            return counter[0] > budget or perf() >= t_end
        return ob.PlannerTerminationCondition(fn)

    def solve(self, start, goal, seed: int = 0) -> PlanResult:
        """Plan start -> goal (configuration coordinates); seed OMPL's RNG with `seed`."""
        start = np.asarray(start, dtype=float).reshape(-1)
        goal = np.asarray(goal, dtype=float).reshape(-1)
        d = self.space.dim
        if start.shape != (d,) or goal.shape != (d,):
            raise UserError(f"query start/goal need {d} values for the {self.space.kind} space, "
                            f"got {start.size} and {goal.size}")
        start, goal = self.space.normalize(start), self.space.normalize(goal)
        result = self._solve(start, goal, seed)
        self.checker.checks += result.checks  # the checker's statistics include the planner's checks
        return result

    def _solve(self, start, goal, seed) -> PlanResult:
        from ompl import util as ou

        c0 = self.fast.checks
        if not self.fast.valid_q(start.tolist()):
            return PlanResult(None, False, math.inf, 0.0, "invalid_start", self.fast.checks - c0)
        if not self.fast.valid_q(goal.tolist()):
            return PlanResult(None, False, math.inf, 0.0, "invalid_goal", self.fast.checks - c0)

        ou.RNG.setSeed(ompl_seed(seed))
        if self.planner is None or not self.config.incremental:
            self.planner = self._new_planner()
            self.ss.setPlanner(self.planner)
        else:
            self.planner.clearQuery()
        array_to_state(self.space, start, self._start)
        array_to_state(self.space, goal, self._goal)
        self.ss.setStartAndGoalStates(self._start, self._goal)
        self.ss.getProblemDefinition().clearSolutionPaths()

        counter = [0]
        self._planned = True
        t0 = time.perf_counter()
        status = self.ss.solve(self._termination(counter))
        t_plan = time.perf_counter() - t0
        kind = status.getStatus()
        S = type(status).PlannerStatusType
        name = {S.EXACT_SOLUTION: "exact", S.APPROXIMATE_SOLUTION: "approximate", S.TIMEOUT: "timeout",
                S.INVALID_START: "invalid_start", S.INVALID_GOAL: "invalid_goal"}.get(kind, "planner_error")
        if name != "exact" or not self.ss.haveExactSolutionPath():
            return PlanResult(None, False, math.inf, t_plan, "timeout" if name == "exact" else name,
                              self.fast.checks - c0, counter[0], t_plan)

        path = self.ss.getSolutionPath()
        raw = self._path_array(path) if self._recheck else None
        if raw is not None and not self._dense_valid(raw):
            return PlanResult(None, False, math.inf, time.perf_counter() - t0, "recheck_failed",
                              self.fast.checks - c0, counter[0], t_plan)
        t1 = time.perf_counter()
        if self.config.simplify:
            simplifier = self._og.PathSimplifier(self.si)
            # no time cap: simplification is a bounded number of passes, and a
            # time-capped one would make results depend on the machine's load
            simplifier.simplify(path, self._ob.plannerNonTerminatingCondition())
        t_simp = time.perf_counter() - t1
        q = self._path_array(path)
        if raw is not None and not self._dense_valid(q):
            q = raw  # a shortcut the weighted validator passed and ours does not: keep the checked path
        dt = time.perf_counter() - t0
        checks = self.fast.checks - c0
        if (len(q) < 2 and self.space.distance(start, goal) > _ENDPOINT_TOL) or \
                self.space.distance(q[0], start) > _ENDPOINT_TOL or self.space.distance(q[-1], goal) > _ENDPOINT_TOL:
            # e.g. the wheel's AORRTC can report a zero-length "solution" on trivial queries
            return PlanResult(None, False, math.inf, dt, "planner_error", checks, counter[0], t_plan, t_simp)
        q[0], q[-1] = start, goal
        cost = float(np.sum(self.space.distance(q[:-1], q[1:]))) if len(q) > 1 else 0.0
        return PlanResult(q, True, cost, dt, "exact", checks, counter[0], t_plan, t_simp)

    def _dense_valid(self, q: np.ndarray) -> bool:
        """Every motion of the path valid at the expert's resolution (the dense re-check)."""
        return len(q) < 2 or bool(self.checker.motions_valid(q[:-1], q[1:], resolution=self.config.resolution).all())

    def _path_array(self, path) -> np.ndarray:
        read = self.fast.read
        q = np.array([read(s) for s in path.getStates()], dtype=np.float64).reshape(-1, self.space.dim)
        return self.space.normalize(q)


def geometric_expert(checker: Checker, config: ExpertConfig):
    """The geometric kind's factory: our own planner class where `PlannerInfo.impl` names one
    (experts.own: LazyRRT, TRRT, EST, SBL, pRRT), else the wheel's planner in an OmplExpert."""
    info = planner_spec(resolve_planner(config.planner)).info
    if info.impl:
        return info.planner_class()(checker, config)
    return OmplExpert(checker, config)

