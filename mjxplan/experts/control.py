"""Kinodynamic and physics-based experts: control planners over state propagators.

    cfg = ControlExpertConfig(planner="RRT", model="car", time_limit=2.0, propagation_step=0.1)
    expert = make_control_expert(scene, cfg)      # or a validity.Checker
    res = expert.solve(start, goal, seed=3)       # ControlPlanResult
    res.path [T, d]     configurations in the scene's space (the robot's waypoints)
    res.states [T, n]   full model states (pose + velocity; physics: all bodies' qpos + qvel)
    res.controls [T-1, m], res.durations [T-1] (seconds)

Planners (`control_planner_names()`):
  * OMPL's control module through the ompl 2.0.1 wheel: RRT, KPIECE1, EST,
    SyclopRRT, SyclopEST (Syclop over an x-y grid decomposition). OMPL
    calls back into Python once per propagation step. Syclop first samples
    100,000 states to estimate each region's free volume (not settable
    through the wheel: its ParamSet is unbound), about 4 s of the time limit
    on a 2-core CPU.
  * mjxplan's own (experts/kinotree.py): RRTK, a kinodynamic RRT whose
    directed control sampler propagates K candidates in one batched call and
    keeps the best (numpy, one vmapped MJX call, or one threaded
    mujoco.rollout), and SST (Stable Sparse RRT, anytime); and
    (experts/kinobatch.py) RRTB, OMPL's control RRT with batches of
    motions propagated in lock-step (Kautham's control RRTs run on it).
  * Not available: OMPL's control SST and PDST have no Python constructor in
    the 2.0.1 wheel (the classes are exported without `__init__`; a planner
    allocator would still have to construct them, and the wheel binds no
    planner-by-name factory). `SST` here is mjxplan's own implementation.
    Kautham's `omplcSSTcar` maps onto it.

Models: unicycle, diffdrive, car, car2 (dynamics/kinematic.py), f16 (dynamics/plane.py:
Kautham's plane on a full SE3 state; RRTB, RRTK, SST) and physics (physics.py:
MuJoCo stepping with movable objects). `goal_bias` applies to RRT, RRTK and
SST (the wheel exposes no setter for KPIECE1/EST, which keep OMPL's 0.05).
"""
from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field, replace

import numpy as np

from ..config import from_dict
from ..errors import UserError
from ..scene import Scene
from ..collision.checker import Checker
from .base import PlanResult
from . import kinotree
from .ompl_control import OmplControlSetup

log = logging.getLogger("mjxplan")

# Control planners by name: "ompl" (the wheel's oc.<name>) or "own" (kinotree, solved in _solve_own)
CONTROL_PLANNERS = {"RRT": "ompl", "KPIECE1": "ompl", "EST": "ompl", "SyclopRRT": "ompl", "SyclopEST": "ompl",
                    "RRTK": "own", "SST": "own", "RRTB": "own"}  # RRTB: OMPL control RRT in batches (experts.kinobatch)
UNAVAILABLE = {
    "PDST": "OMPL's control PDST has no Python constructor in the ompl 2.0.1 wheel",
}
MODEL_NAMES = ("unicycle", "diffdrive", "car", "car2", "f16", "physics")


def control_planner_names() -> tuple[str, ...]:
    return tuple(CONTROL_PLANNERS)


def _p(default, help: str):
    return field(default=default, metadata={"help": help})


@dataclass(frozen=True)
class ControlExpertConfig:
    """A control (kinodynamic or physics) expert: planner, robot model, propagation."""

    planner: str = _p("RRT", "control planner: RRT, KPIECE1, EST, SyclopRRT, SyclopEST (OMPL), RRTK, SST, RRTB (mjxplan)")
    model: str = _p("unicycle", "robot model: unicycle, diffdrive, car, car2, f16 (Kautham's plane, SE3) or physics")
    time_limit: float = _p(2.0, "planning time limit per query (s)")
    iterations: int = _p(0, "iteration budget for RRTK/SST/RRTB instead of the time limit (0: off); reproducible")
    propagation_step: float = _p(0.1, "propagation step (s); controls last whole numbers of steps")
    min_duration: int = _p(1, "shortest control duration (propagation steps)")
    max_duration: int = _p(10, "longest control duration (propagation steps)")
    control_low: tuple[float, ...] = _p((), "lower control bounds per control (empty: from speed/turn)")
    control_high: tuple[float, ...] = _p((), "upper control bounds per control (empty: from speed/turn)")
    speed: float = _p(1.0, "largest translational speed (m/s); Kautham ControlBound_Tras")
    turn: float = _p(1.0, "largest yaw rate (unicycle, rad/s) or steering angle (car, car2, rad); "
                          "Kautham ControlBound_Rot")
    forward_only: bool = _p(False, "no driving backwards; Kautham OnlyForward (0/1)")
    car_length: float = _p(0.5, "wheelbase of car/car2; Kautham CarLength")
    accel: float = _p(1.0, "largest acceleration of car2 (m/s^2)")
    goal_tolerance: float = _p(0.02, "goal region radius, fraction of the space extent (pose distance; "
                                     "for object goals, of the object's position)")
    goal_bias: float = _p(0.05, "probability of sampling the goal (RRT, RRTK, SST)")
    goal: str = _p("", "goal kind: robot (a robot pose) or object:NAME (push NAME to the goal's x, y); "
                       "empty: the scene's physics goal, else robot")
    candidates: int = _p(8, "controls propagated per extension by RRTK's directed sampler (K)")
    resolution: float = _p(0.005, "validity checking resolution along propagated segments, fraction of the extent")
    margin: float = _p(0.0, "robot inflation for validity checks (m)")
    backend: str = _p("auto", "propagation backend for physics: cpu, rollout (mujoco.rollout), mjx or auto")
    params: dict = field(default_factory=dict, metadata={"help": "extra parameters: SST selection_radius/pruning_radius "
                                                             "(absolute; default 0.2/0.1 of one control's reach), "
                          "Syclop grid, diffdrive wheel_radius/wheel_distance/wheel_speed, f16 length/frame, "
                          "physics settings"})

    def __post_init__(self):
        if self.model not in MODEL_NAMES:
            raise UserError(f"unknown robot model {self.model!r}; valid: {', '.join(MODEL_NAMES)}")
        if self.planner in UNAVAILABLE:
            raise UserError(f"planner {self.planner!r} is unavailable ({UNAVAILABLE[self.planner]}); "
                            f"valid: {', '.join(control_planner_names())}")
        if self.planner not in control_planner_names():
            raise UserError(f"unknown control planner {self.planner!r}; valid: {', '.join(control_planner_names())}")
        if self.model == "f16" and CONTROL_PLANNERS[self.planner] == "ompl":  # our OMPL setup is planar
            raise UserError(f"control planner {self.planner!r} cannot plan the f16 model (an SE3 state); "
                            "valid: RRTB, RRTK, SST")
        for name in ("time_limit", "propagation_step", "goal_tolerance", "resolution"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise UserError(f"control expert: {name} must be positive, got {v}")
        if not 0 <= self.goal_bias <= 1:
            raise UserError(f"control expert: goal_bias must be in [0, 1], got {self.goal_bias}")
        if self.candidates < 1:
            raise UserError(f"control expert: candidates must be at least 1, got {self.candidates}")
        if self.backend not in ("auto", "cpu", "rollout", "mjx"):
            raise UserError(f"control expert: unknown backend {self.backend!r}; valid: auto, cpu, rollout, mjx")


@dataclass
class ControlPlanResult(PlanResult):
    """A PlanResult whose path carries the controls that produce it."""

    states: np.ndarray | None = None  # [T, n] model states
    controls: np.ndarray | None = None  # [T-1, m]
    durations: np.ndarray | None = None  # [T-1] seconds
    goal_distance: float = math.inf
    iterations: int = 0


# -- models and propagators ------------------------------------------------------------
def model_from_config(cfg: ControlExpertConfig):
    from ..dynamics.kinematic import make_model

    kw: dict = {"control_low": tuple(cfg.control_low), "control_high": tuple(cfg.control_high)}
    if cfg.model == "f16":  # Kautham's plane on a full SE3 state (dynamics.plane)
        from ..dynamics.plane import F16Plane

        extra = {k: cfg.params[k] for k in ("length", "frame") if k in cfg.params}
        if "length" in extra:
            try:
                extra["length"] = float(extra["length"])
            except (TypeError, ValueError):
                raise UserError(f"model 'f16': length must be a number, got {cfg.params['length']!r}") from None
        return F16Plane(speed=cfg.speed, steer=cfg.turn, **kw, **extra)
    if cfg.model == "unicycle":
        kw.update(speed=cfg.speed, turn=cfg.turn, forward_only=cfg.forward_only)
    elif cfg.model == "car":
        kw.update(length=cfg.car_length, speed=cfg.speed, steer=cfg.turn, forward_only=cfg.forward_only)
    elif cfg.model == "car2":
        kw.update(length=cfg.car_length, speed=cfg.speed, steer=cfg.turn, accel=cfg.accel,
                  forward_only=cfg.forward_only)
    elif cfg.model == "diffdrive":
        kw.update(forward_only=cfg.forward_only,
                  **{k: float(cfg.params[k]) for k in ("wheel_radius", "wheel_distance", "wheel_speed")
                     if k in cfg.params})
    return make_model(cfg.model, **kw)


def settings_from_config(cfg: ControlExpertConfig):
    from ..dynamics.kinematic import PropagationSettings

    return PropagationSettings(cfg.propagation_step, cfg.min_duration, cfg.max_duration, cfg.resolution)


def _small_batch_validity(checker: Checker):
    """Checker validity for a propagator: per-state C calls or the multi-copy batch, whichever is faster.

    OMPL callbacks check 1-2 states; batched candidates check hundreds. The
    multi-copy batch wins on scenes of few simple shapes, the per-state loop on
    mesh-heavy ones (a Kautham table among walls), so the first large batch
    times both once and keeps the faster.
    """
    choice = {}

    def loop(q):
        return np.array([checker.valid_one(x) for x in q], dtype=bool)

    def valid(q):
        q = np.atleast_2d(q)
        if len(q) <= 4:
            return loop(q)
        if "fn" not in choice:
            t0 = time.perf_counter()
            out = loop(q)
            t1 = time.perf_counter()
            checker.valid(q[:1])  # compile the multi-copy model outside the timing
            t2 = time.perf_counter()
            checker.valid(q)
            t3 = time.perf_counter()
            choice["fn"] = loop if (t1 - t0) <= (t3 - t2) else checker.valid
            return out
        return choice["fn"](q)
    return valid


def make_propagator(scene: Scene, cfg: ControlExpertConfig, checker: Checker | None = None, start_config=None):
    """The propagator of `cfg.model` in `scene` (analytic or physics)."""
    settings = settings_from_config(cfg)
    if cfg.model == "physics":
        from ..dynamics.chain import make_physics_propagator  # an SE2 base, or a fixed-base chain

        return make_physics_propagator(scene, settings, cfg.backend, cfg.margin, **physics_params(cfg))
    from ..dynamics.kinematic import Propagator
    from ..dynamics.plane import PlanePropagator

    model = model_from_config(cfg)
    checker = checker or Checker(scene, margin=cfg.margin, backend="cpu")
    cls = PlanePropagator if cfg.model == "f16" else Propagator
    return cls(model, scene, _small_batch_validity(checker), settings, start_config=start_config)


def physics_params(cfg: ControlExpertConfig) -> dict:
    from ..dynamics.physics import PHYSICS_KEYS

    out = {"speed": cfg.speed, "turn": cfg.turn, "forward_only": cfg.forward_only}
    out.update({k: v for k, v in cfg.params.items() if k in PHYSICS_KEYS})
    if cfg.control_low or cfg.control_high:
        out["control_low"], out["control_high"] = tuple(cfg.control_low), tuple(cfg.control_high)
    return out


# -- goals ----------------------------------------------------------------------------
class PoseGoal:
    """Reach a robot pose: the propagator's distance on the pose (and extra) entries."""

    def __init__(self, prop, goal_state: np.ndarray, tolerance: float):
        self.prop, self.x, self.tolerance = prop, np.asarray(goal_state, dtype=float), float(tolerance)

    def distance(self, X: np.ndarray) -> np.ndarray:
        X = np.atleast_2d(X)
        if hasattr(self.prop, "pose_distance"):  # full SE3 states (the f16 plane): the propagator's metric
            d = self.prop.pose_distance(X, self.x)
            return np.where(np.isfinite(d), d, np.inf)
        from ..spaces import wrap_angle

        d = np.linalg.norm(X[:, :2] - self.x[:2], axis=-1) + 0.5 * np.abs(wrap_angle(X[:, 2] - self.x[2]))
        return np.where(np.all(np.isfinite(X[:, :3]), axis=-1), d, np.inf)

    def sample(self, rng) -> np.ndarray:
        x = self.prop.sample_states(rng, 1)[0]
        n = getattr(self.prop, "pose_dim", 3)
        x[:n] = self.x[:n]
        return x


class ObjectGoal:
    """Bring a movable object's x, y within `tolerance` of a target (push)."""

    def __init__(self, prop, name: str, target_xy, tolerance: float):
        self.prop, self.name = prop, name
        self.xy, self.tolerance = np.asarray(target_xy, dtype=float)[:2], float(tolerance)
        self.adr = prop.world.object_xy_index(name)

    def distance(self, X: np.ndarray) -> np.ndarray:
        X = np.atleast_2d(X)
        d = np.linalg.norm(X[:, self.adr] - self.xy, axis=-1)
        return np.where(np.isfinite(d), d, np.inf)

    def sample(self, rng) -> np.ndarray:
        return self.prop.sample_goal_state(rng, self.name, self.xy)


# -- the expert -----------------------------------------------------------------------
class ControlExpert:
    """A control expert for one environment, reused across queries."""

    def __init__(self, scene: Scene, config: ControlExpertConfig, checker: Checker | None = None):
        from ompl import util as ou

        ou.setLogLevel(ou.LogLevel.LOG_NONE)
        self.scene, self.config = scene, config
        self.checker = checker
        self.prop = make_propagator(scene, config, checker)
        # setup, not planning time: the first large validity batch picks the faster checking route
        # (compiling the multi-copy model to time it, seconds for a mesh-heavy Kautham scene)
        # (256 states: batched RRTs check hundreds at once, where the multi-copy batch wins on simple scenes)
        self.prop.valid(self.prop.sample_states(np.random.default_rng(0), 64 if config.model == "physics" else 256))
        if config.planner == "RRTB":  # setup too: RRTB's batches go to the numpy planar checker where it applies
            from .kinobatch import fast_propagator

            self._fast_prop = fast_propagator(self.prop, scene, config.margin)
        self.extent = scene.space.max_extent
        self.tolerance = config.goal_tolerance * self.extent

    def goal_kind(self) -> str:
        kind = self.config.goal or self.scene.meta.get("physics", {}).get("goal", "") or "robot"
        if kind != "robot" and not kind.startswith(("object:", "link:")):
            raise UserError(f"control expert: goal must be 'robot', 'object:NAME' or 'link:NAME[,NAME]', got {kind!r}")
        if kind.startswith(("object:", "link:")) and self.config.model != "physics":
            raise UserError(f"control expert: {kind.split(':')[0]} goals need the physics model, "
                            f"not {self.config.model!r}")
        if kind.startswith("link:") and not hasattr(self.prop, "link_goal"):
            raise UserError("control expert: link goals need a jointed robot (dynamics.chain)")
        return kind

    def make_goal(self, goal):
        kind = self.goal_kind()
        g = np.asarray(goal, dtype=float)
        if kind == "robot":
            gs = g if len(g) == self.prop.state_dim and len(g) != self.scene.space.dim else self.prop.state_from_config(g)
            return PoseGoal(self.prop, gs, self.tolerance)
        if kind.startswith("link:"):  # a chain's links near their places at the goal configuration (dynamics.chain)
            tol = float(self.config.params.get("goal_threshold", self.tolerance))  # absolute, as Kautham's
            return self.prop.link_goal(kind.split(":", 1)[1].split(","), g, tol)
        return ObjectGoal(self.prop, kind.split(":", 1)[1], g[:2], self.tolerance)

    def start_state(self, start) -> np.ndarray:
        s = np.asarray(start, dtype=float)
        if len(s) == self.prop.state_dim and len(s) != self.scene.space.dim:
            return s.copy()
        if len(s) != self.scene.space.dim:
            raise UserError(f"start has {len(s)} values; the {self.scene.space.kind} space needs {self.scene.space.dim}")
        if self.scene.space.kind == "SE3" and not getattr(self.prop, "full_se3", False):
            if np.linalg.norm(s[3:5]) > 1e-6:
                raise UserError("control expert: an SE3 start must be rotated about z only for planar models")
            if hasattr(self.prop, "poses"):
                self.prop.poses.z = float(s[2])  # planar motion at the start's height
        return self.prop.state_from_config(s)

    def solve(self, start, goal, seed: int) -> ControlPlanResult:
        cfg = self.config
        x0 = self.start_state(start)
        goal_obj = self.make_goal(goal)
        c0 = self._checks()
        t0 = time.perf_counter()
        if not self.prop.valid(x0[None])[0] or not getattr(self.prop, "start_ok", lambda x: True)(x0):
            return ControlPlanResult(None, False, math.inf, time.perf_counter() - t0, "invalid_start",
                                     self._checks() - c0)
        solve = self._solve_own if CONTROL_PLANNERS[cfg.planner] == "own" else self._solve_ompl
        sol = solve(x0, goal_obj, seed)
        dt = time.perf_counter() - t0
        checks = self._checks() - c0
        if sol is None:
            return ControlPlanResult(None, False, math.inf, dt, "no_solution", checks)
        states, controls, steps, iters = sol
        gd = float(goal_obj.distance(states[-1:])[0])
        exact = gd <= goal_obj.tolerance
        if not np.all(np.isfinite(states)):  # never hand out NaN states
            return ControlPlanResult(None, False, math.inf, dt, "invalid_path", checks)
        durations = steps.astype(float) * cfg.propagation_step
        res = ControlPlanResult(self.prop.config(states), exact, float(durations.sum()) if exact else math.inf, dt,
                                "exact" if exact else "approximate", checks, states=states,
                                controls=np.asarray(controls, dtype=float).reshape(-1, self.prop.control_dim),
                                durations=durations, goal_distance=gd, iterations=iters)
        return res

    def _checks(self) -> int:
        return int(getattr(self.prop, "checks", 0))

    def close(self) -> None:  # each OMPL query builds and closes its own setup
        pass

    # -- mjxplan planners --------------------------------------------------------------
    def _solve_own(self, x0, goal, seed):
        cfg, rng = self.config, np.random.default_rng(seed)
        if cfg.planner == "RRTB":
            from .kinobatch import DEFAULT_BATCH, rrt_batched

            fast, c0 = self._fast_prop, self._fast_prop.checks

            def confirm(X, U, S):  # the path re-checked by the MuJoCo checker that verify_paths uses
                return fast is self.prop or bool(self.prop.rollout(X[:1], U[None], S[None])[1][0])

            sol = rrt_batched(fast, x0, goal, rng, time_limit=cfg.time_limit, iterations=cfg.iterations,
                              goal_bias=cfg.goal_bias, batch=int(cfg.params.get("batch", DEFAULT_BATCH)),
                              confirm=confirm, intermediate_states=bool(cfg.params.get("intermediate_states", False)))
            if fast is not self.prop:
                self.prop.checks += fast.checks - c0
            return sol.states, sol.controls, sol.steps, sol.iterations
        if cfg.planner == "RRTK":
            sol = kinotree.rrt_best_of_k(self.prop, x0, goal, rng, time_limit=cfg.time_limit,
                                         iterations=cfg.iterations, goal_bias=cfg.goal_bias,
                                         candidates=cfg.candidates)
        else:
            reach = self.prop.reach()  # the longest motion of one control
            sel = float(cfg.params.get("selection_radius", 0.2 * reach))
            prn = float(cfg.params.get("pruning_radius", 0.1 * reach))
            sol = kinotree.sst(self.prop, x0, goal, rng, time_limit=cfg.time_limit, iterations=cfg.iterations,
                               goal_bias=cfg.goal_bias, selection_radius=sel, pruning_radius=prn,
                               stop_on_first=bool(cfg.params.get("stop_on_first", False)))
        return sol.states, sol.controls, sol.steps, sol.iterations

    # -- OMPL planners -----------------------------------------------------------------
    def _solve_ompl(self, x0, goal, seed):
        from ompl import util as ou

        ou.RNG.setSeed(int(seed) % (2**31 - 1) + 1)
        setup = OmplControlSetup(self.prop, self.scene, self.config)  # ompl_control
        return setup.solve(x0, goal, self.config.time_limit, seed)


def make_control_expert(scene_or_checker, config: ControlExpertConfig) -> ControlExpert:
    """A control expert on a Scene or on a validity.Checker (whose scene and margin it uses)."""
    if isinstance(scene_or_checker, Checker):
        checker = scene_or_checker
        if config.margin != checker.margin:
            config = replace(config, margin=checker.margin)
        return ControlExpert(checker.scene, config, checker if config.model != "physics" else None)
    if not isinstance(scene_or_checker, Scene):
        raise TypeError("make_control_expert needs a Scene or a Checker")
    return ControlExpert(scene_or_checker, config)


def control_config_for_scene(scene: Scene, **overrides) -> ControlExpertConfig:
    """The config a scene's family suggests (`scene.meta["control"]`), with overrides (`control.*` keys) on top.

    Both are checked against ControlExpertConfig's typed fields: an unknown key or a wrong type is a UserError
    naming the key. The config keeps the values as given (an integer time limit stays one), so the
    `control_config` stored with every shard is the same as it always was.
    """
    suggested = dict(scene.meta.get("control") or {})
    params = {**suggested.pop("params", {}), **overrides.pop("params", {})}
    kw = {**suggested, **overrides}
    from_dict(ControlExpertConfig, {**kw, "params": params}, prefix="control.")  # names a bad key or value
    for k in ("control_low", "control_high"):
        if k in kw:
            kw[k] = tuple(kw[k])
    return ControlExpertConfig(**kw, params=params)


# -- verification ---------------------------------------------------------------------
def _as_config(config) -> ControlExpertConfig:
    if isinstance(config, ControlExpertConfig):
        return config
    if isinstance(config, dict):
        return from_dict(ControlExpertConfig, config)
    raise TypeError("verify_paths needs a ControlExpertConfig or its dict")


def default_tolerance(scene: Scene, cfg: ControlExpertConfig, backend: str) -> float:
    """Replays on the planner's own backend reproduce to rounding; MJX vs CPU contacts differ by cm."""
    ext = scene.space.max_extent
    return (0.02 if cfg.model == "physics" and backend == "mjx" else 1e-6) * ext


def verify_paths(scene: Scene, paths, controls, durations, lengths=None, *, config, states=None,
                 tolerance: float | None = None, backend: str | None = None, _rollout=None) -> np.ndarray:
    """Re-simulate stored controls and check each path reproduces: bool[P].

    paths [P, T, d] configurations (padded), controls [P, T-1, m], durations [P, T-1]
    seconds (0 for padding), lengths [P] waypoints (default T), states [P, T, n]
    optional full states (physics: objects and velocities; compared when given).
    Every path is replayed from its first state in one batched rollout (numpy for
    analytic models; mj_step/mujoco.rollout or one vmapped MJX call for physics). A
    path passes when each segment's duration is a whole number of propagation
    steps, its controls are within bounds, every propagated state is valid, and
    every waypoint is reproduced within `tolerance` (pose distance; with states,
    also the objects' positions).
    """
    cfg = _as_config(config)
    if backend is not None:
        cfg = replace(cfg, backend=backend)
    paths = np.asarray(paths, dtype=float)
    P = len(paths)
    if P == 0:
        return np.zeros(0, dtype=bool)
    T = paths.shape[1]
    lengths = np.full(P, T, dtype=np.int64) if lengths is None else np.asarray(lengths, dtype=np.int64)
    durations = np.asarray(durations, dtype=float).reshape(P, max(T - 1, 0))
    prop = make_propagator(scene, cfg, start_config=paths[0, 0])
    controls = np.asarray(controls, dtype=float)
    if controls.size != P * max(T - 1, 0) * prop.control_dim:  # also a path of one state: no controls
        return np.zeros(P, dtype=bool)
    controls = controls.reshape(P, max(T - 1, 0), prop.control_dim)
    be = getattr(prop, "backend", "cpu")
    tol = default_tolerance(scene, cfg, be) if tolerance is None else float(tolerance)
    step = cfg.propagation_step
    seg = np.arange(T - 1)[None, :] < (lengths[:, None] - 1)
    steps = np.where(seg, np.rint(durations / step), 0).astype(np.int64)
    ok = (lengths >= 1) & (lengths <= T)
    ok &= np.all(~seg | (np.abs(durations - steps * step) <= 1e-6 * step + 1e-9), axis=1)
    ok &= np.all(~seg | (steps >= 1), axis=1)
    ok &= np.all(np.isfinite(paths), axis=(1, 2))
    lo, hi = prop.low, prop.high
    slack = 1e-9 * (1 + np.abs(hi - lo))
    inside = np.all((controls >= lo - slack) & (controls <= hi + slack), axis=-1)
    ok &= np.all(~seg | inside, axis=1)
    ctrl = np.where(seg[..., None] & np.isfinite(controls), controls, 0.0)
    ctrl = np.clip(ctrl, lo, hi)
    if states is not None:
        states = np.asarray(states, dtype=float)
        x0 = states[:, 0]
    else:
        x0 = prop.state_from_config(paths[:, 0])
    out, good = (_rollout or prop.rollout)(x0, ctrl, steps)
    ok &= good
    # compare every waypoint
    wp = np.arange(T)[None, :] < lengths[:, None]
    with np.errstate(invalid="ignore"):
        cfg_err = np.asarray(scene.space.distance(prop.config(out), paths))
        err_ok = np.where(wp, cfg_err <= tol, True)
        if states is not None and cfg.model == "physics":
            obj = prop.world.object_positions(out) - prop.world.object_positions(states)
            err_ok &= np.where(wp, np.all(np.linalg.norm(obj, axis=-1) <= tol, axis=-1), True)
    ok &= np.all(err_ok, axis=1)
    return ok


def verify_records(records, config, *, tolerance: float | None = None, backend: str | None = None):
    """verify_record over many environments -> list of bool[P_i].

    For physics on the MJX backend, the paths of all environments (one family)
    are replayed in ONE batched rollout (physics.replay_family); otherwise each
    environment replays its own paths in one batched call.
    """
    records = list(records)
    cfg = _as_config(config)
    be = backend or cfg.backend
    if cfg.model != "physics" or not records:
        return [verify_record(r, cfg, tolerance=tolerance, backend=backend) for r in records]
    if be == "auto":
        import jax

        be = "rollout" if jax.default_backend() == "cpu" else "mjx"
    if be != "mjx":
        return [verify_record(r, cfg, tolerance=tolerance, backend=be) for r in records]
    from ..dynamics.physics import replay_family

    S = max(r.paths.shape[1] for r in records) - 1
    x0, ctrl, steps, env = [], [], [], []
    settings = settings_from_config(cfg)
    for i, r in enumerate(records):
        ex = r.extra
        P, T = r.paths.shape[:2]
        c = np.zeros((P, S, ex["controls"].shape[-1]))
        c[:, : T - 1] = ex["controls"]
        st = np.zeros((P, S), dtype=np.int64)
        seg = np.arange(T - 1)[None, :] < (r.lengths[:, None] - 1)
        st[:, : T - 1] = np.where(seg, np.rint(ex["durations"] / cfg.propagation_step), 0)
        x0.append(ex["states"][:, 0])
        ctrl.append(c)
        steps.append(st)
        env += [i] * P
    lo_hi = make_propagator(records[0].scene, replace(cfg, backend="cpu"))
    ctrl = np.clip(np.concatenate(ctrl), lo_hi.low, lo_hi.high)
    states, ok = replay_family([r.scene for r in records], np.array(env), np.concatenate(x0), ctrl,
                               np.concatenate(steps), settings, margin=cfg.margin, **physics_params(cfg))
    out, start = [], 0
    for i, r in enumerate(records):
        P, T = r.paths.shape[:2]
        sl = slice(start, start + P)
        start += P

        def replayed(_x0, _c, _s, sl=sl, T=T):
            return states[sl, :T], ok[sl]

        out.append(verify_paths(r.scene, r.paths, r.extra["controls"], r.extra["durations"], r.lengths, config=cfg,
                                states=r.extra["states"], tolerance=tolerance, backend="mjx", _rollout=replayed))
    return out


def verify_record(record, config, **kw) -> np.ndarray:
    """verify_paths on a dataset.EnvRecord (uses its extra `controls`, `durations`, `states`)."""
    ex = record.extra
    if "controls" not in ex or "durations" not in ex:
        raise UserError(f"environment {record.index}: the shard holds no controls/durations to re-simulate")
    return verify_paths(record.scene, record.paths, ex["controls"], ex["durations"], record.lengths,
                        config=config, states=ex.get("states"), **kw)


def control_extras(results: list[ControlPlanResult]) -> dict[str, np.ndarray]:
    """Shard arrays for solved control paths, aligned with dataset.pad_paths of their `path`s.

    Returns {"controls": [P, T-1, m] (zero padded), "durations": [P, T-1] (0 = padding),
    "states": [P, T, n] (last state repeated)}: pass them to
    `dataset.write_shard(path, scene, [r.path for r in results], meta, **control_extras(results))`.
    """
    if not results:
        return {}
    T = max(len(r.path) for r in results)
    m = results[0].controls.shape[1]
    n = results[0].states.shape[1]
    controls = np.zeros((len(results), max(T - 1, 0), m))
    durations = np.zeros((len(results), max(T - 1, 0)))
    states = np.zeros((len(results), T, n))
    for i, r in enumerate(results):
        k = len(r.durations)
        controls[i, :k], durations[i, :k] = r.controls, r.durations
        states[i, : k + 1] = r.states
        states[i, k + 1:] = r.states[-1]
    return {"controls": controls, "durations": durations, "states": states}
