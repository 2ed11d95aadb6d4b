"""`mjxplan solve`: a Kautham problem's own query planned with its planner and parameters (geometric, grid,
ODE physics or control planners)."""
from __future__ import annotations

from dataclasses import replace

from ..errors import UserError
from ..experts import make_expert, resolve_planner
from .planners import kautham_parameters
from .service import Problem, open_problem


def solve_problem(path_or_scene, planner: str | None = None, time_limit: float | None = None,
                  seed: int = 0, params: dict | None = None, iterations: int | None = None) -> Problem:
    """Plan a problem's own query with its planner and parameters (overridable); returns the Problem.

    `problem.result.solved` says whether a path was found (`problem.get_path()`).
    """
    p = open_problem(path_or_scene, seed=seed)
    if p._query is None:
        raise UserError(f"{p.source or p._scene.name}: the problem has no query (<Queries><Query>)")
    meta = p._scene.meta.get("planner") or {}
    from ..experts.control import control_planner_names
    from ..experts.ompl_planners import PLANNERS
    from .planners import KAUTHAM_PLANNERS

    control_file = meta.get("name") in KAUTHAM_PLANNERS
    # RRT, EST, KPIECE1 name both a control and a geometric planner: the problem's kind decides
    geometric = planner in PLANNERS and not (control_file or p._scene.meta.get("control"))
    if (planner is None and control_file) or (planner in control_planner_names() and not geometric):
        return _solve_control(p, meta, planner, time_limit, iterations, params)
    from ..experts.grid import GRID_PLANNERS
    from .ode_planners import ODE_PLANNERS

    if (planner or meta.get("name")) in GRID_PLANNERS:
        return _solve_grid(p, meta, planner, time_limit, params)
    if (planner or meta.get("name")) in ODE_PLANNERS:
        return _solve_ode(p, meta, planner, time_limit)
    if planner is not None:
        p._planner_error = None
        if meta.get("name"):
            # the file's parameters carry over where the new planner has them
            p.config = kautham_parameters({"name": resolve_planner(planner), "parameters": meta.get("parameters", {}),
                                           "synergy_tree": meta.get("synergy_tree")}, p.config)[0]
        else:
            p.config = replace(p.config, planner=resolve_planner(planner), params={})
    for k, v in (params or {}).items():
        p.set_planner_parameter(k, v)
    if time_limit is not None:
        p.set_planner_parameter("time_limit", time_limit)
    if iterations is not None:
        p.set_planner_parameter("iterations", iterations)
    from ..experts import validate_config

    validate_config(p.config)
    p.solve()
    return p


def _solve_grid(p: "Problem", meta: dict, planner, time_limit, params) -> "Problem":
    """Kautham's NF1Planner / HFPlanner (experts.grid) with the file's `_Discr. Steps`."""
    from ..experts.grid import GridExpert
    from .planners import KAUTHAM_DEFAULT_TIME

    name = planner or meta.get("name")
    merged = {**(meta.get("parameters") or {}), **(params or {})}
    tl = time_limit
    if tl is None:
        raw = next((v for k, v in merged.items() if str(k).lstrip("_").lower() == "max planning time"), None)
        tl = float(raw) if raw is not None else KAUTHAM_DEFAULT_TIME
    p._planner_error = None
    p.config = replace(p.config, time_limit=float(tl))
    p._expert = GridExpert(p.checker, name, merged, time_limit=float(tl), resolution=p.config.resolution)
    p.grid_planner = name
    p.solve()
    return p


def _solve_ode(p: "Problem", meta: dict, planner, time_limit) -> "Problem":
    """Kautham's ODE physics planners on the MuJoCo physics expert (kautham.ode_planners)."""
    from ..experts.control import make_control_expert
    from .ode_planners import ode_config, physics_scene

    ccfg = ode_config({**meta, "name": planner or meta.get("name")}, time_limit)
    scene, start, goal = physics_scene(p.scene, ccfg)
    p._planner_error = None
    p._scene = scene
    p._query = (start, goal)
    p._invalidate()
    p.config = replace(p.config, time_limit=ccfg.time_limit, resolution=ccfg.resolution)
    p._expert = make_control_expert(scene, ccfg)
    p.control_config = ccfg
    p.solve()
    return p


def _solve_control(p: "Problem", meta: dict, planner, time_limit, iterations, params) -> "Problem":
    """A Kautham control problem (omplcRRTcar, ...): the kinodynamic expert with the file's parameters."""
    from dataclasses import fields

    from ..config import parse_value
    from ..experts.control import ControlExpertConfig
    from .planners import control_config_from_kautham

    # --param NAME=VALUE: the expert's fields typed from their text, Kautham's names (Goal Bias, Length, ...)
    # mapped as the file's own parameters
    typed = {f.name for f in fields(ControlExpertConfig)}
    raw = dict(params or {})
    overrides = {k: parse_value(v) if isinstance(v, str) else v for k, v in raw.items() if k in typed}
    extra = {k: v for k, v in raw.items() if k not in typed}
    if extra:
        meta = {**(meta or {"name": "omplcRRTcar"}), "parameters": {**((meta or {}).get("parameters") or {}), **extra}}
    if planner is not None:
        overrides["planner"] = planner
    if time_limit is not None:
        overrides["time_limit"] = time_limit
    if iterations is not None:
        overrides["iterations"] = iterations
    try:
        ccfg = control_config_from_kautham(meta or {"name": "omplcRRTcar", "parameters": {}}, **overrides)
    except TypeError as e:
        raise UserError(f"control planner parameters: {e}") from None
    p._planner_error = None
    p.config = replace(p.config, time_limit=ccfg.time_limit, resolution=ccfg.resolution)
    p._expert = make_expert(p.checker, ccfg)
    p.control_config = ccfg
    p.solve()
    return p


__all__ = ["solve_problem"]
