"""OMPL's control planners over one of our propagators: a SimpleSetup per query, goals, projections, Syclop grids."""
from __future__ import annotations


import numpy as np

from ..scene import Scene

class OmplControlSetup:
    """An OMPL control SimpleSetup over a propagator (pose SE2 [+ R^k for extra entries]; a chain: R^n)."""

    def __init__(self, prop, scene: Scene, cfg):
        from ompl import base as ob
        from ompl import control as oc

        self.prop, self.cfg = prop, cfg
        n, m = prop.state_dim, prop.control_dim
        self.vector = bool(getattr(prop, "ompl_vector", False))
        self.extra = 0 if self.vector else n - 3
        if self.vector:  # a chain (dynamics.chain): the whole state as one real vector
            self.space = _vector_space(prop)
            self._proj = _PropagatorProjection(self.space, prop)
            self.space.registerDefaultProjection(self._proj)
        else:
            se2 = ob.SE2StateSpace()
            b = ob.RealVectorBounds(2)
            lo, hi = prop.pose_bounds()
            for i in range(2):
                b.setLow(i, float(lo[i]))
                b.setHigh(i, float(hi[i]))
            se2.setBounds(b)
            self.space = se2
        if self.extra:
            rv = ob.RealVectorStateSpace(self.extra)
            eb = ob.RealVectorBounds(self.extra)
            elo, ehi = prop.extra_bounds()
            for i in range(self.extra):
                eb.setLow(i, float(elo[i]))
                eb.setHigh(i, float(max(ehi[i], elo[i] + 1e-9)))
            rv.setBounds(eb)
            self.space = ob.CompoundStateSpace([se2, rv], [1.0, float(cfg.params.get("extra_weight", 0.1))])
            self._proj = _XYProjection(self.space, prop, cfg)
            self.space.registerDefaultProjection(self._proj)
        cspace = oc.RealVectorControlSpace(self.space, m)
        cb = ob.RealVectorBounds(m)
        for i in range(m):
            cb.setLow(i, float(prop.low[i]))
            cb.setHigh(i, float(prop.high[i]))
        cspace.setBounds(cb)
        self.cspace = cspace
        self.ss = oc.SimpleSetup(cspace)
        self.si = self.ss.getSpaceInformation()
        self.ss.setStateValidityChecker(lambda s: bool(prop.valid(self.to_array(s)[None])[0]))
        self.ss.setStatePropagator(self._propagate)
        self.si.setPropagationStepSize(prop.settings.step)
        self.si.setMinMaxControlDuration(prop.settings.min_duration, prop.settings.max_duration)

    # state conversion (pose first, then extra entries)
    def to_array(self, s) -> np.ndarray:
        if self.vector:
            return np.array([s[i] for i in range(self.prop.state_dim)])
        if self.extra:
            p, e = s[0], s[1]
            return np.array([p.getX(), p.getY(), p.getYaw()] + [e[i] for i in range(self.extra)])
        return np.array([s.getX(), s.getY(), s.getYaw()])

    def from_array(self, x, s) -> None:
        if self.vector:
            for i in range(self.prop.state_dim):
                s[i] = float(x[i])
            return
        p = s[0] if self.extra else s
        p.setX(float(x[0]))
        p.setY(float(x[1]))
        p.setYaw(float(x[2]))
        if self.extra:
            e = s[1]
            for i in range(self.extra):
                e[i] = float(x[3 + i])

    def _propagate(self, start, control, duration, result):
        x = self.to_array(start)
        u = np.array([control[i] for i in range(self.prop.control_dim)])
        nxt, _ = self.prop.step(x[None], u[None], check_end=False)
        self.from_array(nxt[0], result)

    def solve(self, x0, goal, time_limit: float, seed: int = 0):
        from ompl import control as oc

        cfg = self.cfg
        st = self.space.allocState()
        self.from_array(x0, st)
        self.ss.setStartState(st)
        rng = np.random.default_rng(seed)  # goal samples
        g = _make_ompl_goal(self, goal, rng)
        self.ss.setGoal(g)
        if cfg.planner.startswith("Syclop"):
            self._decomp = _grid_decomposition(self, int(cfg.params.get("grid", 8)))
            planner = getattr(oc, cfg.planner)(self.si, self._decomp)
        else:
            planner = getattr(oc, cfg.planner)(self.si)
        if cfg.planner == "RRT":
            planner.setGoalBias(cfg.goal_bias)
        self.ss.setPlanner(planner)
        del planner
        try:
            self.ss.solve(time_limit)
            if not self.ss.haveSolutionPath():
                return None
            path = self.ss.getSolutionPath()
            states = np.array([self.to_array(s) for s in path.getStates()])
            nc = path.getControlCount()
            controls = np.array([[path.getControl(i)[j] for j in range(self.prop.control_dim)] for i in range(nc)])
            steps = np.rint(np.array([path.getControlDuration(i) for i in range(nc)]) / self.prop.settings.step)
            del path
            return states, controls.reshape(nc, self.prop.control_dim), steps.astype(np.int64), 0
        finally:
            self.close()

    def close(self) -> None:
        """Drop the SimpleSetup: OMPL holds our Python callbacks, which hold this object, a cycle
        Python's collector cannot see; without this every query's tree would stay in memory."""
        for name in ("ss", "si", "_goal", "_proj", "_decomp", "space", "cspace"):
            if hasattr(self, name):
                setattr(self, name, None)


def _make_ompl_goal(setup: OmplControlSetup, goal, rng):
    from ompl import base as ob

    class Goal(ob.GoalSampleableRegion):
        def __init__(self, si):
            super().__init__(si)
            self.setThreshold(goal.tolerance)

        def distanceGoal(self, s):
            return float(goal.distance(setup.to_array(s)[None])[0])

        def sampleGoal(self, s):
            setup.from_array(goal.sample(rng), s)

        def maxSampleCount(self):
            return 1 << 30

    g = Goal(setup.si)
    setup._goal = g  # keep the Python object alive as long as OMPL holds it
    return g


def _XYProjection(space, prop, cfg):
    """Projection of a compound state onto the robot's x, y (KPIECE1, EST)."""
    lo, hi = prop.pose_bounds()

    def xy(s, out):
        out[0], out[1] = s[0].getX(), s[0].getY()

    return _projection_2d(space, float(np.max(np.subtract(hi, lo))) / 20.0, xy)


def _projection_2d(space, cell: float, project):
    from ompl import base as ob

    class Projection(ob.ProjectionEvaluator):
        def __init__(self, sp):
            super().__init__(sp)
            self.setCellSizes(0, cell)
            self.setCellSizes(1, cell)

        def getDimension(self):
            return 2

        def defaultCellSizes(self):
            pass

        def project(self, s, out):
            project(s, out)

    return Projection(space)


def _vector_space(prop):
    from ompl import base as ob

    lo, hi = prop.state_bounds()
    space = ob.RealVectorStateSpace(len(lo))
    b = ob.RealVectorBounds(len(lo))
    for i in range(len(lo)):
        b.setLow(i, float(lo[i]))
        b.setHigh(i, float(max(hi[i], lo[i] + 1e-9)))
    space.setBounds(b)
    return space


def _PropagatorProjection(space, prop):
    """The propagator's own 2-D projection (a chain: its tip's x, y) for KPIECE1 and EST."""
    n = prop.world.robot_dims

    def own(s, out):
        p = prop.project(np.array([s[i] for i in range(n)]))
        out[0], out[1] = float(p[0]), float(p[1])

    return _projection_2d(space, prop.projection_cell(), own)


def _grid_decomposition(setup: OmplControlSetup, cells: int):
    from ompl import base as ob
    from ompl import control as oc

    lo, hi = setup.prop.pose_bounds()
    b = ob.RealVectorBounds(2)
    for i in range(2):
        b.setLow(i, float(lo[i]))
        b.setHigh(i, float(hi[i]))

    class Grid(oc.GridDecomposition):
        def __init__(self):
            super().__init__(cells, 2, b)

        def project(self, s, coord):
            p = s[0] if setup.extra else s
            coord[0] = p.getX()
            coord[1] = p.getY()

        def sampleFullState(self, sampler, coord, s):
            sampler.sampleUniform(s)
            p = s[0] if setup.extra else s
            p.setX(coord[0])
            p.setY(coord[1])

    return Grid()
