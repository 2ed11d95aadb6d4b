"""OMPL geometric planners by name, their parameters, and Kautham's names for them.

The `ompl` 2.0 wheel cannot convert `Planner.params()` (a `ParamSet`) to
Python, so parameters are reached through the planners' typed setters
(`setRange`, `setGoalBias`, ...). Each setter is exposed under the name OMPL's
own `params()` would give it (`range`, `goal_bias`, `rewire_factor`,
`delay_collision_checking`, ...) and, as an alias, under the snake_case form
of the setter (`delay_cc`); the value type comes from the setter's signature.

    spec = planner_spec("omplRRTStar")    # -> the RRTstar spec (Kautham alias)
    spec.params                           # {'range': Param(...), 'goal_bias': ...}
"""
from __future__ import annotations

import inspect
import math
import re
from dataclasses import dataclass, field
from functools import lru_cache

from ..errors import UserError


@dataclass(frozen=True)
class PlannerInfo:
    """What the expert needs to know about a planner beyond its class."""

    name: str
    optimizing: bool = False  # keeps improving until the budget is spent
    last_valid: bool = False  # uses checkMotion(s1, s2, lastValid): keep OMPL's discrete validator
    samples_near: bool = False  # extends by states drawn near tree states (OMPL's sampleUniformNear): a Kautham
    # robot's <WeightSE3> bounds the draw's rotation (OmplExpert: kautham_rotation_weight)
    reproducible: bool = True  # same seed -> same path (with an iteration budget when optimizing)
    exclude: tuple[str, ...] = ()  # setters that exist but refuse to work
    note: str = ""
    impl: str = ""  # "module:Class" of our own implementation (experts.own.base.OwnPlanner); empty: the wheel's

    def planner_class(self):
        """The wheel's class (built with a SpaceInformation), or ours for planners it lacks (an Expert
        built with (checker, config), see experts.own.base)."""
        if not self.impl:
            from ompl import geometric as og

            return getattr(og, self.name)
        import importlib

        module, _, cls = self.impl.partition(":")
        return getattr(importlib.import_module(module), cls)


# Every geometric planner the ompl 2.0.1 wheel exposes (checked: each constructs and solves), then ours.
PLANNERS: dict[str, PlannerInfo] = {p.name: p for p in (
    PlannerInfo("RRT"),
    PlannerInfo("RRTConnect"),
    PlannerInfo("RRTstar", optimizing=True),
    PlannerInfo("InformedRRTstar", optimizing=True),
    PlannerInfo("SORRTstar", optimizing=True),
    PlannerInfo("BITstar", optimizing=True),
    PlannerInfo("AORRTC", optimizing=True,
                note="the wheel's AORRTC may return a zero-length path on trivial queries; the expert rejects it"),
    PlannerInfo("PRM", optimizing=True, reproducible=False,
                note="a helper thread looks for solutions while the roadmap grows: not reproducible"),
    PlannerInfo("PRMstar", optimizing=True, reproducible=False, exclude=("max_nearest_neighbors",),
                note="a helper thread looks for solutions while the roadmap grows: not reproducible"),
    PlannerInfo("KauthamPRM", reproducible=False, impl="mjxplan.experts.own.kautham_prm:KauthamPRM",
                note="ours: Kautham's PRM (connection filter, near bounce walks, timed phases; experts.own.kautham_prm)"),
    PlannerInfo("KPIECE1", last_valid=True, samples_near=True),
    PlannerInfo("BKPIECE1", last_valid=True, samples_near=True),
    PlannerInfo("LBKPIECE1", last_valid=True, samples_near=True),
    PlannerInfo("FMT"),
    PlannerInfo("BFMT"),
    # ours (experts/own): OMPL's algorithms that the wheel does not construct
    PlannerInfo("LazyRRT", impl="mjxplan.experts.own.lazy_rrt:LazyRRT",
                note="ours: OMPL's LazyRRT algorithm (experts/own/lazy_rrt.py)"),
    PlannerInfo("TRRT", impl="mjxplan.experts.own.trrt:TRRT",
                note="ours: OMPL's TRRT (experts/own/trrt.py); constant cost map unless state_cost is set"),
    PlannerInfo("EST", impl="mjxplan.experts.own.est:EST",
                note="ours: OMPL's projection EST (experts/own/est.py); projection: the first position axes"),
    PlannerInfo("SBL", impl="mjxplan.experts.own.sbl:SBL",
                note="ours: OMPL's SBL (experts/own/sbl.py); projection: the first position axes"),
    PlannerInfo("pRRT", impl="mjxplan.experts.own.prrt:pRRT",
                note="ours: OMPL's pRRT (experts/own/prrt.py); thread_count samples per batch, one batched check"),
    # ours: Kautham's synergy-guided planners (experts/own/fos_planners.py); they need a synergy tree
    PlannerInfo("FOSRRTstar", optimizing=True, impl="mjxplan.experts.own.fos_planners:FOSRRTstar",
                note="ours: Kautham's omplFOSRRTStar, RRT* on the synergy tree's upstream cost"),
    PlannerInfo("FOSRRT", impl="mjxplan.experts.own.fos_planners:FOSRRT",
                note="ours: Kautham's omplFOSRRT, RRT with synergy-shaped extensions"),
    PlannerInfo("FOSTRRT", impl="mjxplan.experts.own.fos_planners:FOSTRRT",
                note="ours: Kautham's omplFOSTRRT, its TRRT on the synergy alignment cost"),
    PlannerInfo("FOSVFRRT", impl="mjxplan.experts.own.fos_planners:FOSVFRRT",
                note="ours: Kautham's omplFOSVFRRT, VF-RRT on the synergy tree's vector field"),
)}

# Kautham's <Name> values (src/problem/problem.cpp, Problem::createPlanner) for geometric
# OMPL planners. omplBKPIECE builds Kautham's omplKPIECEPlanner, i.e. KPIECE1, so it maps
# there; omplDefault is Kautham's base omplPlanner, whose SimpleSetup picks RRTConnect
# for a start/goal-state problem.
KAUTHAM_ALIASES: dict[str, str] = {
    "omplDefault": "RRTConnect",
    "omplRRT": "RRT",
    "omplRRTConnect": "RRTConnect",
    "omplRRTStar": "RRTstar",
    "omplPRM": "KauthamPRM",  # Kautham's myPRM: its connection filter and bounce walks need our own PRM
    "omplKPIECE": "KPIECE1",
    "omplBKPIECE": "KPIECE1",
    "omplLazyRRT": "LazyRRT",
    "omplTRRT": "TRRT",
    "omplEST": "EST",
    "omplSBL": "SBL",
    "omplpRRT": "pRRT",
    "omplFOSRRTStar": "FOSRRTstar",
    "omplFOSRRT": "FOSRRT",
    "omplFOSTRRT": "FOSTRRT",
    "omplFOSVFRRT": "FOSVFRRT",
}
# Kautham planners the wheel does not construct, run as the nearest planner it has, with a
# logged warning naming the difference (the run is the substitute's, not the named algorithm).
# (omplLazyRRT, omplTRRT, omplEST, omplSBL, omplpRRT and the synergy-guided omplFOSRRTStar, omplFOSRRT,
# omplFOSTRRT, omplFOSVFRRT: our own implementations, experts/own.)
#   omplRRTStarPMD-> RRTstar    Kautham's PMD-weighted cost is not available: path length
SUBSTITUTES: dict[str, tuple[str, str]] = {
    "omplRRTStarPMD": ("RRTstar", "RRT* with path length (Kautham's PMD cost is not available)"),
}
# Kautham planners without a counterpart: named in the error message.
KAUTHAM_UNSUPPORTED = ("omplcRRT", "omplODERRTPlanner", "omplODEKPIECEPlanner",
                       "KPIECECarPlanner", "KnowledgeOrientedKPIECE2DPlanner")
# Kautham's F16 control planners: they run on the control expert (kautham.planners.KAUTHAM_PLANNERS)
KAUTHAM_CONTROL_F16 = ("omplcRRTf16", "omplcSSTf16")
_ODE_PLANNERS = ("KPIECECarPlanner", "KPIECEChainPlanner", "KnowledgeOrientedKPIECE2DPlanner", "omplODERRTPlanner",
                 "omplODEKPIECEPlanner")
# Kautham's ODE planners that run on the MuJoCo physics expert (kautham.ode_planners), as (control planner, drive);
# "joints": a fixed-base chain's joint velocity servos (kautham.ode_chain, dynamics.chain)
ODE_ON_PHYSICS = {"KPIECECarPlanner": ("KPIECE1", "unicycle"), "KnowledgeOrientedKPIECE2DPlanner": ("KPIECE1", "holonomic"),
                  "KPIECEChainPlanner": ("KPIECE1", "joints")}
_WARNED: set = set()

# OMPL's declared parameter names (Planner::declareParam in each planner's source) for
# setters whose snake_case form differs from them.
OMPL_NAMES: dict[str, str] = {
    "DelayCC": "delay_collision_checking",
    "KNearest": "use_k_nearest",
    "UseKNearest": "use_k_nearest",
    "AdmissibleCostToCome": "use_admissible_heuristic",
    "NumSamplingAttempts": "number_sampling_attempts",
    "BatchSize": "ordering_batch_size",
    "Pruning": "use_graph_pruning",
    "PruneThresholdFraction": "prune_threshold_as_fractional_cost_change",
    "DelayRewiringUntilInitialSolution": "delay_rewiring_to_first_solution",
    "JustInTimeSampling": "use_just_in_time_sampling",
    "DropSamplesOnPrune": "drop_unconnected_samples_on_prune",
    "StopOnSolnImprovement": "stop_on_each_solution_improvement",
    "StrictQueueOrdering": "use_strict_queue_ordering",
    "ConsiderApproximateSolutions": "find_approximate_solutions",
    "FailedExpansionCellScoreFactor": "failed_expansion_score_factor",
    "FrontierNodeRatio": "frontierNodeRatio",  # TRRT's declared name
}
# Kautham's omplKPIECEPlanner "Cell Size": every axis of the planner's projection gets this cell size (a negative
# value keeps the projection's default, extent/20 per axis); the expert applies it (OmplExpert._new_planner)
CELL_SIZE = "_cell_size"
_NOT_PARAMS = {"Name", "ProblemDefinition", "ProjectionEvaluator", "DefaultConnectionStrategy"}
_TYPES = {"bool": bool, "int": int, "float": float, "str": str}  # str: our planners' file paths


@dataclass(frozen=True)
class Param:
    name: str
    setter: str  # method name on the planner
    type: type

    def coerce(self, value, planner: str):
        """A Python value of the setter's type, from a number, bool or string."""
        if self.type is str:
            if not isinstance(value, str) or not value.strip():
                raise UserError(f"planner {planner}: parameter {self.name!r} needs a file path, got {value!r}")
            return value
        try:
            if self.type is bool:
                if isinstance(value, str):
                    v = value.strip().lower()
                    if v in ("1", "true", "yes", "on"):
                        return True
                    if v in ("0", "false", "no", "off"):
                        return False
                    raise ValueError
                if isinstance(value, (bool, int, float)) and float(value) in (0.0, 1.0):
                    return bool(value)
                raise ValueError
            f = float(value)
            if not math.isfinite(f):  # NaN/inf: a planner's range or bias of nothing
                raise ValueError
            if self.type is int:
                if f != int(f) or f < 0:
                    raise ValueError
                return int(f)
            return f
        except (TypeError, ValueError, OverflowError):
            kind = {bool: "0/1 or true/false", int: "a non-negative integer", float: "a number"}[self.type]
            raise UserError(f"planner {planner}: parameter {self.name!r} needs {kind}, got {value!r}") from None


@dataclass(frozen=True)
class PlannerSpec:
    info: PlannerInfo
    params: dict = field(default_factory=dict)  # primary name -> Param
    aliases: dict = field(default_factory=dict)  # any accepted name -> primary name

    @property
    def name(self) -> str:
        return self.info.name

    def param(self, name: str) -> Param:
        key = self.aliases.get(name) or self.aliases.get(_snake(name))
        if key is None:
            valid = ", ".join(sorted(self.params)) or "(none)"
            raise UserError(f"planner {self.name} has no parameter {name!r}; valid: {valid}")
        return self.params[key]


def _snake(camel: str) -> str:
    s = re.sub(r"(?<=[a-z0-9])([A-Z])", r"_\1", camel)
    s = re.sub(r"(?<=[A-Z])([A-Z][a-z])", r"_\1", s)
    return s.lower().replace(" ", "_")


def planner_names(aliases: bool = False) -> tuple[str, ...]:
    """The registered planner names (and, with `aliases`, Kautham's names too)."""
    names = tuple(PLANNERS)
    return names + tuple(KAUTHAM_ALIASES) if aliases else names


def resolve_planner(name: str) -> str:
    """Canonical OMPL planner name for an OMPL or Kautham name (case-insensitive)."""
    if name in PLANNERS:
        return name
    if name in KAUTHAM_ALIASES:
        return KAUTHAM_ALIASES[name]
    if name in SUBSTITUTES:
        target, how = SUBSTITUTES[name]
        if name not in _WARNED:
            _WARNED.add(name)
            import logging

            logging.getLogger("mjxplan").warning("planner %s: this OMPL wheel lacks it; running %s", name, how)
        return target
    folded = {n.lower(): n for n in PLANNERS} | {a.lower(): t for a, t in KAUTHAM_ALIASES.items()}
    if isinstance(name, str) and name.lower() in folded:
        return folded[name.lower()]
    if name in _ODE_PLANNERS:
        if name in ODE_ON_PHYSICS:
            raise UserError(f"planner {name!r} is one of Kautham's ODE physics planners: it runs on the MuJoCo "
                            "physics expert (mjxplan solve / solve_problem), not as a geometric planner")
        raise UserError(f"planner {name!r} is one of Kautham's ODE physics planners; mapping it onto mjxplan's "
                        f"MuJoCo physics expert is not supported (supported: {', '.join(ODE_ON_PHYSICS)})")
    hint = " (a Kautham planner this OMPL wheel lacks)" if name in KAUTHAM_UNSUPPORTED else ""
    if name in KAUTHAM_CONTROL_F16:
        hint = (" (Kautham's F16 control planner: it runs on mjxplan's control expert for a problem file that "
                "names it, not as a geometric planner)")
    raise UserError(f"unknown planner {name!r}{hint}; valid: {', '.join(PLANNERS)}; "
                    f"Kautham names: {', '.join(KAUTHAM_ALIASES)}")


@lru_cache(maxsize=None)
def planner_spec(name: str) -> PlannerSpec:
    """Planner info and parameters, discovered from the wheel's setters."""
    info = PLANNERS[resolve_planner(name)]
    cls = info.planner_class()
    params, aliases = {}, {}
    for attr in sorted(dir(cls)):
        if not attr.startswith("set") or attr[3:] in _NOT_PARAMS:
            continue
        kind = _setter_type(getattr(cls, attr))
        if kind is None:
            continue
        suffix = attr[3:]
        primary = OMPL_NAMES.get(suffix, _snake(suffix))
        if primary in info.exclude:
            continue
        params[primary] = Param(primary, attr, _TYPES[kind])
        aliases[primary] = primary
        aliases[_snake(suffix)] = primary
    if not info.impl and hasattr(cls, "setProjectionEvaluator"):  # the KPIECE family: Kautham's "Cell Size"
        params["cell_size"] = Param("cell_size", CELL_SIZE, float)
        aliases["cell_size"] = "cell_size"
    return PlannerSpec(info, params, aliases)


def _setter_type(method) -> str | None:
    """"bool", "int" or "float" for a one-argument setter: from the wheel's nanobind signature, or from the
    annotation of one of our own planners' Python setters."""
    m = re.search(r"\(self, \w+: (bool|int|float)\) -> None", getattr(method, "__doc__", None) or "")
    if m is not None:
        return m.group(1)
    if inspect.isfunction(method):
        args = list(inspect.signature(method).parameters.values())[1:]
        if len(args) == 1:
            ann = args[0].annotation
            ann = getattr(ann, "__name__", ann)
            return ann if ann in _TYPES else None
    return None


def planner_params(name: str) -> tuple[str, ...]:
    """Parameter names a planner accepts (OMPL's names)."""
    return tuple(sorted(planner_spec(name).params))
