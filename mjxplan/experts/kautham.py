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
  Optimize none(0)/dist(1)/clear(2)/PMD(3) = 1 -> objective path_length
  _Speed Factor, Cspace Drawn -> ignored (Kautham's GUI animation and drawing)

The leading underscore is optional (Kautham's XML files carry it, its C++
drops it). Parameters of Kautham's own planner variants (Path Bias, Node
Rejection, K-Neigh Factor, Cell Size, MinGrowTime, ...) and parameters the
chosen planner lacks are skipped with a warning, as Kautham itself does.
Kautham's defaults apply when the file omits them: 10 s, simplification on
(shorten and smooth), and Range 0.05 for its RRT, RRTConnect, RRT* and KPIECE.
"""
from __future__ import annotations

import logging
from dataclasses import replace

from ..errors import UserError
from .base import ExpertConfig
from .registry import planner_spec, resolve_planner

log = logging.getLogger("mjxplan")

GENERAL = {"max planning time": "time_limit", "simplify solution": "simplify", "incremental (0/1)": "incremental"}
PLANNER = {
    "range": "range", "goal bias": "goal_bias", "delaycc (0/1)": "delay_collision_checking",
    "maxnearestneighbors": "max_nearest_neighbors", "minvalidpathfraction": "min_valid_path_fraction",
    "failedexpansionscorefactor": "failed_expansion_score_factor",
}
DISPLAY_ONLY = {"speed factor", "cspace drawn"}
OBJECTIVE = "optimize none(0)/dist(1)/clear(2)/pmd(3)"
KAUTHAM_DEFAULT_TIME = 10.0
KAUTHAM_DEFAULT_RANGE = 0.05
_RANGE_DEFAULT_PLANNERS = {"RRT", "RRTConnect", "RRTstar", "KPIECE1"}


def _key(name: str) -> str:
    return " ".join(str(name).strip().lstrip("_").split()).lower()


def _number(name: str, value) -> float:
    try:
        return float(value)
    except (TypeError, ValueError):
        raise UserError(f"Kautham planner parameter {name!r}: {value!r} is not a number") from None


def kautham_parameters(planner_meta: dict, base: ExpertConfig | None = None) -> tuple[ExpertConfig, list[str]]:
    """(ExpertConfig, names of the parameters that were skipped)."""
    if not isinstance(planner_meta, dict) or not planner_meta.get("name"):
        raise UserError("Kautham problem: <Planner><Parameters> has no <Name>")
    name = resolve_planner(str(planner_meta["name"]).strip())
    spec = planner_spec(name)
    base = base or ExpertConfig()
    fields: dict = {"planner": name, "time_limit": KAUTHAM_DEFAULT_TIME, "simplify": True}
    params: dict = {}
    if name in _RANGE_DEFAULT_PLANNERS:
        params["range"] = KAUTHAM_DEFAULT_RANGE
    skipped: list[str] = []
    for raw, value in (planner_meta.get("parameters") or {}).items():
        k = _key(raw)
        if k in GENERAL:
            v = _number(raw, value)
            field = GENERAL[k]
            if field == "time_limit":
                if not v > 0:
                    raise UserError(f"Kautham planner parameter {raw!r} must be positive, got {value!r}")
                fields[field] = v
            else:
                fields[field] = v != 0
        elif k in PLANNER and PLANNER[k] in spec.params:
            params[PLANNER[k]] = spec.param(PLANNER[k]).coerce(_number(raw, value), name)
        elif k == OBJECTIVE and _number(raw, value) == 1:
            fields["objective"] = "path_length"
        elif k in DISPLAY_ONLY:
            continue
        else:
            skipped.append(str(raw))
    if skipped:
        log.warning("Kautham planner %s: parameters without a counterpart in OMPL's %s skipped: %s",
                    planner_meta["name"], name, ", ".join(skipped))
    return replace(base, params={**base.params, **params}, **fields), skipped


def expert_config_from_kautham(planner_meta: dict, base: ExpertConfig | None = None) -> ExpertConfig:
    """ExpertConfig for a Kautham scene's `scene.meta["planner"]` = {"name", "parameters"}.

    `base` supplies the fields Kautham does not set (resolution, iterations).
    """
    return kautham_parameters(planner_meta, base)[0]
