"""Which Kautham planners run here, as what, and which of their parameters are honoured.

`mjxplan solve --list-planners` prints `format_catalog()`: one row per
Kautham `<Name>`; "honours" lists the Kautham parameter names that change
what is run, "ignores" those read and skipped (Kautham's GUI settings, or
settings the OMPL wheel offers no route to).
"""
from __future__ import annotations

from .planners import DISPLAY_ONLY, GENERAL, PLANNER, _key
from ..experts.ompl_planners import KAUTHAM_ALIASES, SUBSTITUTES, planner_spec

# Kautham's spelling of each PLANNER key (planners.py keys are normalised: lower case, no leading underscore)
_SPELLED = ("Range", "Goal Bias", "DelayCC (0/1)", "MaxNearestNeighbors", "minValidPathFraction",
            "failedExpansionScoreFactor", "Cell Size", "DistanceThreshold", "BounceDistanceThreshold", "BounceSteps", "MinGrowTime",
            "MinExpandTime", "Use K-Nearest (0/1)", "K-Neigh Factor", "Delay CC (0/1)", "Pruning (0/1)",
            "Prune Threshold", "Pruned Measure (0/1)", "Informed Sampling (0/1)", "Sample Rejection (0/1)",
            "New State Rejection (0/1)", "Admissible Cost2Come (0/1)", "Focus Search (0/1)", "Num Sampling Attempts",
            "Thread Count", "Max States Failed", "T Change Factor", "Frontier Threshold", "Frontier Nodes Ratio",
            "Min Temp", "Init Temp", "K Constant", "PMD Bias", "Time Step", "Temp Change Factor",
            "Frontier Node Ratio", "Exploration", "Initial Lambda", "Update Frequency", "Use Original Extend (0/1)",
            "Inefficiency Threshold")
_KAUTHAM_NAMES = {_key(n): n for n in _SPELLED}
_GENERAL = ["_Max Planning Time", "_Simplify Solution", "_Incremental (0/1)"]
_SAMPLER = "Sampler 0(r) 1(h) 2(sdk) 3(g) 4(gl)"
_ROADMAP = {"PRM", "PRMstar", "KauthamPRM"}  # planners that draw from the valid-state sampler
# Kautham's F16 planners (dynamics.plane, kautham.planners._f16_parameters)
_F16 = ("Kautham's F16 on an SE3 state: speed along the nose, rates v tan(angle)/Length composed on the left as "
        "Kautham's update; the held control's exact flow (Kautham: Euler steps of PropagationStepSize); ")
_F16_NOTES = {"omplcRRTf16": _F16 + "OMPL step = PropagationStepSize x Duration; OMPL's control RRT in batches "
                             "(experts.kinobatch) with exact SE3 nearest neighbours (experts.kinose3); motion ends "
                             "only (Kautham's intermediate states: control.params.intermediate_states=1)",
              "omplcSSTf16": _F16 + "the wheel cannot construct oc.SST: mjxplan's SST (experts.kinotree), as for "
                             "omplcSSTcar; Selection Radius / Pruning Radius either spelling"}
_OWN_VARIANTS = {"RRTstar": ["Path Bias", "Node Rejection", "Path Sampling Range Factor"],  # Kautham's myRRTstar
                 "KPIECE1": ["maxNumSteps"]}


def _ompl_row(kname: str, target: str, note: str) -> dict:
    spec = planner_spec(target)
    honours = list(_GENERAL) + [_KAUTHAM_NAMES.get(k, k) for k, v in PLANNER.items() if v in spec.params]
    if "synergy_tree" in spec.params:  # the FOS planners' objective is the tree's, not a choice
        honours.append("<SynergyTree synergyTree=...>")
    else:
        honours.append("Optimize none(0)/dist(1)/clear(2)/PMD(3) = 1")
    ignores = _OWN_VARIANTS.get(target, []) + ["_Speed Factor", "Cspace Drawn"]
    if target in _ROADMAP:
        honours.append(_SAMPLER)
    if spec.info.samples_near:  # the rotation of a near-state draw, as Kautham's sampler bounds it
        honours.append("<WeightSE3 rho_t rho_r>")
    runs = f"mjxplan {target}" if spec.info.impl else f"OMPL {target}"
    if spec.info.impl and not spec.info.planner_class().incremental:  # these grow a fresh tree for every query
        honours.remove("_Incremental (0/1)")
        ignores = ["_Incremental (0/1)"] + ignores
    if target == "TRRT":
        ignores = ["Path Length Weight"] + ignores  # an objective setting: the cost map is constant here
    return {"kautham": kname, "runs": runs, "note": note, "honours": honours, "ignores": ignores}


def catalog() -> list[dict]:
    rows = [_ompl_row(k, t, (planner_spec(t).info.note or "ours: our implementation of OMPL's algorithm (experts/own)")
                      if planner_spec(t).info.impl else "") for k, t in KAUTHAM_ALIASES.items()]
    rows += [_ompl_row(k, t, f"substitute: {how}") for k, (t, how) in SUBSTITUTES.items()]
    from ..experts.grid import GRID_PLANNERS

    for g in GRID_PLANNERS:
        rows.append({"kautham": g, "runs": "mjxplan grid (experts.grid)",
                     "note": "NF1 wavefront" if g.startswith("NF1") else "harmonic function (Jacobi)",
                     "honours": ["_Max Planning Time", "_Discr. Steps i"], "ignores": ["_Speed Factor"]})
    from .planners import KAUTHAM_PLANNERS

    ctrl = ["_Max Planning Time", "PropagationStepSize", "MinDuration", "MaxDuration", "Goal Bias"]
    for k, (planner, model) in KAUTHAM_PLANNERS.items():
        extra = {"car": ["ControlBound_Tras", "ControlBound_Rot", "OnlyForward (0/1)", "CarLength"],
                 "diffdrive": ["DualDriveRadius", "DualDriveDistance", "ControlBound"],
                 "f16": ["ControlBound_Tras", "ControlBound_Rot", "Length"]}[model]
        ignores = ["_Speed Factor", "_Incremental (0/1)", "Duration"]
        if model == "f16" and planner == "RRTB":
            extra, ignores = extra + ["Duration"], ignores[:-1]
        if planner == "SST":
            extra += ["SelectionRadius", "PruningRadius"]
        rows.append({"kautham": k, "runs": f"control {planner} ({model} model)", "note": _F16_NOTES.get(k, ""),
                     "honours": ctrl + extra, "ignores": ignores})
    from .ode_planners import ODE_PLANNERS

    for k, (planner, drive) in ODE_PLANNERS.items():
        chain = drive == "joints"
        rows.append({"kautham": k, "runs": f"physics {planner} (MuJoCo, kautham.{'ode_chain' if chain else 'ode_planners'})",
                     "note": ("a fixed-base chain: joint velocity servos, goal on the final link's x, y" if chain
                              else f"a planar robot, {drive} drive"),
                     "honours": ["_Max Planning Time", "Control Dimensions", "Min Control Steps", "Max Control Steps",
                                 "PropagationStepSize", "Max Speed"] + (["only final link position?"] if chain else []),
                     "ignores": ["Goal Bias (the wheel's KPIECE1 keeps OMPL's 0.05)", "Error Reduction Parameter",
                                 "Constraint Force Mixing", "Max Contacts", "_Speed Factor"]
                     + ([] if chain else ["only final link position?"])})
    return rows


def format_catalog() -> str:
    lines = []
    for r in catalog():
        head = f"{r['kautham']:<16} -> {r['runs']}" + (f"  [{r['note']}]" if r["note"] else "")
        lines.append(head)
        if r["honours"]:
            lines.append(f"{'':<16}    honours: {', '.join(r['honours'])}")
        if r["ignores"]:
            lines.append(f"{'':<16}    ignores: {', '.join(r['ignores'])}")
    return "\n".join(lines)


__all__ = ["DISPLAY_ONLY", "GENERAL", "catalog", "format_catalog"]
