"""Why a configuration is invalid, in words: the pairs of bodies that collide there.

`mjxplan solve` says it when a query's start or goal is invalid, so a user sees
*which* link touches *what* (a gripper finger in the torso, a base in the kitchen)
instead of a bare status.
"""
from __future__ import annotations

import numpy as np


def _label(model, geom: int) -> str:
    name = model.body(int(model.geom_bodyid[geom])).name
    if name.startswith("obs_"):
        return f"obstacle {name[4:]}"
    head, _, rest = name.partition("_")
    if head[:1] == "r" and head[1:].isdigit() and rest:
        rest = rest.lstrip("_")
        return "the robot's base" if rest in ("base", "carrier") else f"link {rest}"
    return name or f"geom {geom}"


def collisions(checker, q, limit: int = 3) -> list[str]:
    """Up to `limit` colliding pairs ('link a with obstacle b') at configuration q; [] when q is valid."""
    q = np.asarray(q, dtype=float)
    if not bool(checker.space.in_bounds(q[None])[0]):
        return ["outside the planning space's bounds"]
    if checker.valid_one(q):
        return []
    m, d = checker.single.model, checker._single_data  # left posed at q by valid_one
    seen: list[str] = []
    for i in range(d.ncon):
        a, b = sorted(_label(m, g) for g in d.contact[i].geom)
        pair = f"{a} with {b}"
        if pair not in seen:
            seen.append(pair)
        if len(seen) == limit:
            break
    return seen


def unsolved_head(status: str, time_limit: float) -> str:
    """How an unsolved query starts its one line: an invalid start or goal is not a time-out."""
    if status in ("invalid_start", "invalid_goal"):
        return f"the {status.split('_')[1]} is invalid, nothing was planned"
    return f"no solution within {time_limit:g} s"


def unsolved_reason(checker, start, goal, status: str) -> str:
    """'; start collides: link a with obstacle b' for an invalid_start / invalid_goal status, what an
    approximate status means to a Kautham user, else ''."""
    if status == "approximate":  # OMPL's PlannerStatus is true for approximate solutions too
        meta = getattr(getattr(checker, "scene", None), "meta", None) or {}
        return "; OMPL found only an approximate path, which Kautham's trySolve reports as a solution" \
            if meta.get("kautham") else ""
    which = {"invalid_start": ("start", start), "invalid_goal": ("goal", goal)}.get(status)
    if which is None or which[1] is None:
        return ""
    try:
        pairs = collisions(checker, which[1])
    except (ValueError, TypeError, IndexError):  # a diagnostic never turns exit 1 into a traceback
        return ""
    return f"; the {which[0]} collides: {', '.join(pairs)}" if pairs else ""
