"""Kautham <Planner> settings -> ExpertConfig.

A Kautham problem file names its planner (`<Name>omplRRTStar</Name>`) and
sets `<Parameter name="...">value</Parameter>`s. Kautham's own names map as:

  _Max Planning Time      -> time_limit (s)
  _Simplify Solution      -> simplify (0: off; 1: B-spline smoothing, 2: shorten and smooth -> on)
  _Incremental (0/1)      -> incremental (keep the tree/roadmap between solves)
  Range, Goal Bias        -> params range, goal_bias
  DelayCC (0/1)           -> params delay_collision_checking
  MaxNearestNeighbors     -> params max_nearest_neighbors
  minValidPathFraction    -> params min_valid_path_fraction
  failedExpansionScoreFactor -> params failed_expansion_score_factor
  Cell Size               -> params cell_size (KPIECE: every projection axis; negative: OMPL's extent/20)
  <WeightSE3 rho_t rho_r> -> the KPIECE family's near-state draws move the rotation at most range/rho_r, as
                             Kautham's sampler does (experts.ompl_expert.kautham_rotation_weight)
  Optimize none(0)/dist(1)/clear(2)/PMD(3) = 1 -> objective path_length
  <SynergyTree synergyTree=file> -> params synergy_tree (the FOS planners; path resolved beside the problem)
  PMD Bias, Time Step     -> params pmd_bias, time_step (FOSRRT)
  Exploration, Initial Lambda, Update Frequency, Use Original Extend (0/1), Inefficiency Threshold
                          -> params exploration, initial_lambda, update_frequency, original_extend,
                             inefficiency_threshold (FOSVFRRT)
  Admissible Cost2Come (0/1) -> params use_admissible_heuristic
  Init Temp, Min Temp, Temp Change Factor, Max States Failed, Frontier Threshold, Frontier Node Ratio,
  K Constant              -> the TRRT parameters of the same names (init_temperature, ...)
  _Speed Factor, Cspace Drawn -> ignored (Kautham's GUI animation and drawing)
  Sampler 0(r) 1(h) 2(sdk) 3(g) 4(gl) -> sampler uniform / halton / sdk / gaussian / obstacle_based
                          (experts.samplers: OMPL valid-state samplers, ours where the wheel lacks them)
  DistanceThreshold, BounceDistanceThreshold, BounceSteps, MinGrowTime, MinExpandTime
                          -> params of Kautham's PRM (omplPRM runs ours, experts.own.kautham_prm: the
                             wheel's PRM has no connection filter)

The leading underscore is optional (Kautham's XML files carry it, its C++
drops it). RRT*'s settings under Kautham's names (Use K-Nearest (0/1), K-Neigh
Factor, Pruning (0/1), Informed Sampling (0/1), ...) map onto OMPL's RRT*.
Parameters of Kautham's own planner variants (Path Bias, Node Rejection,
Path Sampling Range Factor, maxNumSteps, ...) and parameters the
chosen planner lacks are skipped with a warning, as Kautham itself does.
Kautham's defaults apply when the file omits them: 10 s, simplification on
(shorten and smooth), and Range 0.05 for its RRT, RRTConnect, RRT*, KPIECE, LazyRRT,
EST, SBL and pRRT. pRRT's Thread Count and TRRT's Max States Failed, T Change
Factor, Frontier Threshold, Frontier Nodes Ratio, Min Temp, Init Temp and K
Constant map to OMPL's names (TRRT's Path Length Weight, an objective
setting, is skipped).
"""
from __future__ import annotations

import logging
import math
from dataclasses import replace

from ..errors import UserError
from ..experts.base import ExpertConfig
from ..experts.ompl_planners import planner_spec, resolve_planner

from ..experts.control import ControlExpertConfig

log = logging.getLogger("mjxplan")

GENERAL = {"max planning time": "time_limit", "simplify solution": "simplify", "incremental (0/1)": "incremental"}
PLANNER = {
    "range": "range", "goal bias": "goal_bias", "delaycc (0/1)": "delay_collision_checking",
    "maxnearestneighbors": "max_nearest_neighbors", "minvalidpathfraction": "min_valid_path_fraction",
    "failedexpansionscorefactor": "failed_expansion_score_factor", "cell size": "cell_size",
    # Kautham's FOS planners (experts/own/fos_planners.py); omplFOSTRRT spells two TRRT names its own way
    "pmd bias": "pmd_bias", "time step": "time_step", "admissible cost2come (0/1)": "use_admissible_heuristic",
    "temp change factor": "temp_change_factor", "frontier node ratio": "frontierNodeRatio",
    "exploration": "exploration", "initial lambda": "initial_lambda", "update frequency": "update_frequency",
    "use original extend (0/1)": "original_extend", "inefficiency threshold": "inefficiency_threshold",
    # Kautham's PRM (experts.own.kautham_prm)
    "distancethreshold": "distance_threshold", "bouncedistancethreshold": "bounce_distance_threshold",
    "bouncesteps": "bounce_steps", "mingrowtime": "min_grow_time", "minexpandtime": "min_expand_time",
    # OMPL RRT*'s own settings under Kautham's names (omplFOSRRTStarplanner.cpp; K-Neigh Factor scales
    # RRT*'s k-nearest count as OMPL's rewire factor does)
    "use k-nearest (0/1)": "use_k_nearest", "k-neigh factor": "rewire_factor",
    "delay cc (0/1)": "delay_collision_checking", "pruning (0/1)": "tree_pruning",
    "prune threshold": "prune_threshold", "pruned measure (0/1)": "pruned_measure",
    "informed sampling (0/1)": "informed_sampling", "sample rejection (0/1)": "sample_rejection",
    "new state rejection (0/1)": "new_state_rejection",
    "focus search (0/1)": "focus_search", "num sampling attempts": "number_sampling_attempts",
}
# our own planners' Kautham parameters (experts/own: omplpRRT, omplTRRT)
PLANNER.update({"thread count": "thread_count", "max states failed": "max_states_failed",
                "t change factor": "temp_change_factor", "frontier threshold": "frontier_threshold",
                "frontier nodes ratio": "frontierNodeRatio", "min temp": "min_temperature",
                "init temp": "init_temperature", "k constant": "k_constant"})
DISPLAY_ONLY = {"speed factor", "cspace drawn"}
OBJECTIVE = "optimize none(0)/dist(1)/clear(2)/pmd(3)"
KAUTHAM_DEFAULT_TIME = 10.0
KAUTHAM_DEFAULT_RANGE = 0.05
_RANGE_DEFAULT_PLANNERS = {"RRT", "RRTConnect", "RRTstar", "KPIECE1", "LazyRRT", "EST", "SBL", "pRRT"}


def _key(name: str) -> str:
    return " ".join(str(name).strip().lstrip("_").split()).lower()


def _number(name: str, value) -> float:
    try:
        return float(value)
    except (TypeError, ValueError):
        raise UserError(f"Kautham planner parameter {name!r}: {value!r} is not a number") from None


def apply_kautham_parameter(config: ExpertConfig, raw: str, value, strict: bool = True) -> ExpertConfig | None:
    """`config` with Kautham parameter `raw` set, or None when `raw` is not a Kautham name.

    A planner parameter the planner lacks raises UserError when `strict`, and
    is returned unchanged (logged by the caller) otherwise.
    """
    k = _key(raw)
    if k in GENERAL:
        v = _number(raw, value)
        field = GENERAL[k]
        if field == "time_limit":
            if not v > 0:
                raise UserError(f"Kautham planner parameter {raw!r} must be positive, got {value!r}")
            return replace(config, time_limit=v)
        return replace(config, **{field: v != 0})
    if k in PLANNER:
        spec = planner_spec(config.planner)
        name = PLANNER[k]
        if name not in spec.params:
            if strict:
                spec.param(name)  # raises, listing the valid names
            return config
        return replace(config, params={**config.params, name: spec.param(name).coerce(_number(raw, value), spec.name)})
    if k == OBJECTIVE:
        v = _number(raw, value)
        if v != 1 and strict:
            raise UserError(f"Kautham planner parameter {raw!r} = {value!r}: only 1 (path length) is supported")
        return replace(config, objective="path_length") if v == 1 else config
    if k.startswith("sampler 0(r)"):  # "Sampler 0(r) 1(h) 2(sdk) 3(g)[ 4(gl)]"
        from ..experts.samplers import kautham_sampler

        return replace(config, sampler=kautham_sampler(value))
    if k in DISPLAY_ONLY:
        return config
    return None


def kautham_defaults(planner: str, base: ExpertConfig | None = None) -> ExpertConfig:
    """Kautham's settings for a freshly made planner (10 s, simplify, Range 0.05 where it has one)."""
    name = resolve_planner(planner)
    base = base or ExpertConfig()
    params = {"range": KAUTHAM_DEFAULT_RANGE} if name in _RANGE_DEFAULT_PLANNERS else {}
    return replace(base, planner=name, params=params, time_limit=KAUTHAM_DEFAULT_TIME, simplify=True)


def kautham_parameters(planner_meta: dict, base: ExpertConfig | None = None) -> tuple[ExpertConfig, list[str]]:
    """(ExpertConfig, names of the parameters that were skipped)."""
    if not isinstance(planner_meta, dict) or not planner_meta.get("name"):
        raise UserError("Kautham problem: <Planner><Parameters> has no <Name>")
    cfg = kautham_defaults(str(planner_meta["name"]).strip(), base)
    skipped: list[str] = []
    tree = planner_meta.get("synergy_tree")  # <SynergyTree synergyTree=...>, resolved by reading._read_planner
    if tree and "synergy_tree" in planner_spec(cfg.planner).params:
        cfg = replace(cfg, params={**cfg.params, "synergy_tree": str(tree)})
    elif tree:
        skipped.append("SynergyTree")
    for raw, value in (planner_meta.get("parameters") or {}).items():
        new = apply_kautham_parameter(cfg, raw, value, strict=False)
        if new is None or (new is cfg and _key(raw) not in DISPLAY_ONLY):
            skipped.append(str(raw))
        else:
            cfg = new
    if skipped:
        log.warning("Kautham planner %s: parameters without a counterpart in OMPL's %s skipped: %s",
                    planner_meta["name"], cfg.planner, ", ".join(skipped))
    return cfg, skipped


def expert_config_from_kautham(planner_meta: dict, base: ExpertConfig | None = None) -> ExpertConfig:
    """ExpertConfig for a Kautham scene's `scene.meta["planner"]` = {"name", "parameters"}.

    `base` supplies the fields Kautham does not set (resolution, iterations).
    """
    return kautham_parameters(planner_meta, base)[0]


# -- Kautham's control planners -------------------------------------------------------
# Kautham's control RRTs are OMPL's control::RRT. They run as RRTB, the same algorithm with batches of
# motions propagated in lock-step (experts.kinobatch: exact batched nearest neighbours, numpy planar
# collision checks): the wheel's RRT calls Python once per propagation step and solves the car demo in
# none of 10 seeds within its 2 s, RRTB in most (BENCHMARKS.md); control.planner=RRT selects OMPL's.
KAUTHAM_PLANNERS = {
    "omplcRRTcar": ("RRTB", "car"),
    "omplcSSTcar": ("SST", "car"),
    "omplcRRTdualdrive": ("RRTB", "diffdrive"),
    "omplcSSTdualdrive": ("SST", "diffdrive"),
    # Kautham's F16 plane on a full SE3 state (dynamics.plane); the wheel cannot construct oc.SST, so
    # omplcSSTf16 runs mjxplan's SST (experts.kinotree), as omplcSSTcar does
    "omplcRRTf16": ("RRTB", "f16"),
    "omplcSSTf16": ("SST", "f16"),
}
_IGNORED = {"Speed Factor", "Incremental (0/1)", "Duration"}
# omplcRRTf16/omplcSSTf16's constructors: ControlBound_Tras 30, ControlBound_Rot 0.3, Length 0.2,
# PropagationStepSize 0.01 (and omplcRRTf16's Duration 1), OMPL's 1..10 steps and goal bias 0.05
F16_DEFAULTS = {"speed": 30.0, "turn": 0.3, "propagation_step": 0.01}
F16_LENGTH = 0.2


def control_config_from_kautham(planner_meta: dict, **overrides) -> ControlExpertConfig:
    """Map a Kautham <Planner> (name + parameters) onto a ControlExpertConfig.

    `planner_meta` = {"name": "omplcRRTcar", "parameters": {"PropagationStepSize": 0.02, ...}}.
    Kautham's MinDuration/MaxDuration count propagation steps, as here; its
    Max Planning Time becomes the time limit; SST radii are absolute, as here.
    """
    name = str(planner_meta.get("name", ""))
    if name not in KAUTHAM_PLANNERS:
        raise UserError(f"Kautham planner {name!r} has no control expert; valid: {', '.join(KAUTHAM_PLANNERS)}")
    planner, model = KAUTHAM_PLANNERS[name]
    raw = planner_meta.get("parameters", {}) or {}
    p = {str(k).lstrip("_").strip(): v for k, v in raw.items()}

    def num(key):
        try:
            return float(p[key])
        except (TypeError, ValueError):
            raise UserError(f"Kautham planner {name!r}: parameter {key!r} is not a number: {p[key]!r}") from None

    kw: dict = {"planner": planner, "model": model}
    params: dict = {}
    if model == "f16":
        kw.update(F16_DEFAULTS)
        params["length"] = F16_LENGTH
    if "Max Planning Time" in p:
        kw["time_limit"] = num("Max Planning Time")
    if "PropagationStepSize" in p:
        kw["propagation_step"] = num("PropagationStepSize")
    f16_keys = _f16_parameters(name, planner, model, p, num, kw, params)
    for key, dst in (("MinDuration", "min_duration"), ("MaxDuration", "max_duration")):
        if key in p:
            v = num(key)
            if v != int(v):
                raise UserError(f"Kautham planner {name!r}: {key} must be a whole number of steps, got {v}")
            kw[dst] = int(v)
    if "ControlBound_Tras" in p:
        kw["speed"] = num("ControlBound_Tras")
    if "ControlBound_Rot" in p:
        kw["turn"] = num("ControlBound_Rot")
    if "OnlyForward (0/1)" in p:
        kw["forward_only"] = num("OnlyForward (0/1)") != 0
    if "CarLength" in p:
        kw["car_length"] = num("CarLength")
    if "Goal Bias" in p:
        kw["goal_bias"] = num("Goal Bias")
    for key, dst in (("SelectionRadius", "selection_radius"), ("PruningRadius", "pruning_radius"),
                     ("DualDriveRadius", "wheel_radius"), ("DualDriveDistance", "wheel_distance"),
                     ("ControlBound", "wheel_speed")):
        if key in p:
            params[dst] = num(key)
    unknown = sorted(set(p) - _IGNORED - {"Max Planning Time", "PropagationStepSize", "MinDuration", "MaxDuration",
                                          "ControlBound_Tras", "ControlBound_Rot", "OnlyForward (0/1)", "CarLength",
                                          "Goal Bias", "SelectionRadius", "PruningRadius", "DualDriveRadius",
                                          "DualDriveDistance", "ControlBound"} - f16_keys)
    if unknown:
        log.info("Kautham planner %s: ignoring parameters %s", name, ", ".join(unknown))
    if "min_duration" in kw and "max_duration" not in kw:
        kw["max_duration"] = max(kw["min_duration"], ControlExpertConfig.max_duration)
    kw["params"] = {**params, **overrides.pop("params", {})}
    kw.update(overrides)
    return ControlExpertConfig(**kw)


def _f16_parameters(name: str, planner: str, model: str, p: dict, num, kw: dict, params: dict) -> set:
    """omplcRRTf16/omplcSSTf16's own parameters into kw/params; returns the Kautham names handled.

    Length -> params length; omplcRRTf16's Duration multiplies the propagation step (its OMPL step is
    PropagationStepSize x Duration, which Kautham integrates in Duration Euler steps and dynamics.plane
    exactly); omplcSSTf16 declares "Selection Radius"/"Pruning Radius" and reads "SelectionRadius"/
    "PruningRadius": both spellings are accepted. omplcRRTf16's MinDuration/MaxDuration (not declared by
    Kautham's omplcRRTf16, whose OMPL default 1..10 its demo repeats) are honoured as for the car.
    Kautham's omplcRRTf16 also sets OMPL's intermediate states; RRTB adds motion ends only unless
    params intermediate_states=1 (exact nearest neighbours over the five-fold tree cost more than the
    extra nodes gain here: BENCHMARKS.md).
    """
    if model != "f16":
        return set()
    handled = {"Length", "Selection Radius", "Pruning Radius"}
    if "Length" in p:
        params["length"] = num("Length")
    for key, dst in (("Selection Radius", "selection_radius"), ("Pruning Radius", "pruning_radius")):
        if key in p:
            params[dst] = num(key)
    if planner == "RRTB":  # omplcSSTf16 has no Duration (ignored, logged)
        handled.add("Duration")
        if "Duration" in p:
            d = num("Duration")
            if not (math.isfinite(d) and d > 0):
                raise UserError(f"Kautham planner {name!r}: Duration must be positive, got {p['Duration']!r}")
            kw["propagation_step"] = kw["propagation_step"] * d
    return handled
