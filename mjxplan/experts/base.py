"""Expert interface and the OMPL geometric expert."""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from ..errors import UserError
from ..spaces import Space
from ..validity import Checker

GEOMETRIC = ("RRT", "RRTConnect", "RRTstar", "PRM", "KPIECE1")


@dataclass(frozen=True)
class ExpertConfig:
    planner: str = field(default="RRTConnect", metadata={"help": "OMPL planner name (or a Kautham alias)"})
    params: dict = field(default_factory=dict, metadata={"help": "planner parameters by name, e.g. range, goal_bias"})
    time_limit: float = field(default=1.0, metadata={"help": "planning time limit per query (s)"})
    iterations: int = field(default=0, metadata={"help": "iteration budget instead of a time limit (0: off); reproducible for optimizing planners"})
    simplify: bool = field(default=True, metadata={"help": "simplify the solution path (shortcutting + smoothing)"})
    resolution: float = field(default=0.005, metadata={"help": "validity checking resolution, fraction of the space extent"})
    objective: str = field(default="path_length", metadata={"help": "optimization objective"})


@dataclass
class PlanResult:
    path: np.ndarray | None  # [T, d] float64, None when unsolved
    solved: bool
    cost: float
    time: float
    status: str
    checks: int = 0


def planner_names() -> tuple[str, ...]:
    return GEOMETRIC


def make_expert(checker: Checker, config: ExpertConfig):
    if config.planner not in GEOMETRIC:
        raise UserError(f"unknown planner {config.planner!r}; valid: {', '.join(planner_names())}")
    return OmplExpert(checker, config)


def ompl_space(space: Space):
    from ompl import base as ob

    if space.kind == "SE2":
        s = ob.SE2StateSpace()
    elif space.kind == "SE3":
        s = ob.SE3StateSpace()
    else:
        s = ob.RealVectorStateSpace(space.dim)
    b = ob.RealVectorBounds(space.npos)
    for i, (lo, hi) in enumerate(zip(space.low, space.high)):
        b.setLow(i, lo)
        b.setHigh(i, hi)
    s.setBounds(b)
    return s


def state_to_array(space: Space, s) -> np.ndarray:
    if space.kind == "SE2":
        return np.array([s.getX(), s.getY(), s.getYaw()])
    if space.kind == "SE3":
        r = s.rotation()
        return np.array([s.getX(), s.getY(), s.getZ(), r.x, r.y, r.z, r.w])
    return np.array([s[i] for i in range(space.dim)])


def array_to_state(space: Space, q, s) -> None:
    if space.kind == "SE2":
        s.setX(float(q[0])); s.setY(float(q[1])); s.setYaw(float(q[2]))
    elif space.kind == "SE3":
        s.setXYZ(float(q[0]), float(q[1]), float(q[2]))
        r = s.rotation()
        r.x, r.y, r.z, r.w = (float(v) for v in q[3:7])
    else:
        for i in range(space.dim):
            s[i] = float(q[i])


class OmplExpert:
    """An OMPL SimpleSetup kept between queries of one environment."""

    def __init__(self, checker: Checker, config: ExpertConfig):
        from ompl import geometric as og
        from ompl import util as ou

        ou.setLogLevel(ou.LogLevel.LOG_NONE)
        self.checker, self.config, self.space = checker, config, checker.space
        self.ospace = ompl_space(self.space)
        self.ss = og.SimpleSetup(self.ospace)
        self.ss.setStateValidityChecker(lambda s: checker.valid_one(state_to_array(self.space, s)))
        si = self.ss.getSpaceInformation()
        si.setStateValidityCheckingResolution(config.resolution)
        self.planner = getattr(og, config.planner)(si)
        self.ss.setPlanner(self.planner)

    def solve(self, start, goal, seed: int) -> PlanResult:
        from ompl import util as ou

        ou.RNG.setSeed(int(seed) % (2**31 - 1) + 1)
        st, gl = self.ospace.allocState(), self.ospace.allocState()
        array_to_state(self.space, start, st)
        array_to_state(self.space, goal, gl)
        self.ss.clear()
        self.ss.setStartAndGoalStates(st, gl)
        c0 = self.checker.checks
        t0 = time.perf_counter()
        self.ss.solve(self.config.time_limit)
        dt = time.perf_counter() - t0
        if not self.ss.haveExactSolutionPath():
            return PlanResult(None, False, math.inf, dt, "no_solution", self.checker.checks - c0)
        if self.config.simplify:
            self.ss.simplifySolution(0.2)
        p = self.ss.getSolutionPath()
        path = np.array([state_to_array(self.space, s) for s in p.getStates()])
        return PlanResult(path, True, float(p.length()), time.perf_counter() - t0, "exact", self.checker.checks - c0)
