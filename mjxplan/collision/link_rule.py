"""Robot self-collision as Kautham decides it: which pairs of a robot's links are checked.

Kautham (`Robot::autocollision`) numbers a robot's links in its URDF's file
order (0 = base) and checks links i < j only when j >= i + 2 and link j does
not hang from link i; links of two robots are always checked
(`WorkSpace::collisionCheck`). MuJoCo's own filters differ: it never checks
two bodies welded together (fixed or frozen joints; every link welded to the
world), nor a body against its parent's weld group (filterparent, except for
bodies welded to the world), and checks everything else the collision bits
allow, consecutive links included.

The URDF reader records the file order in the MJCF: a `<custom><text>` named
`LINKS_TEXT` holding a JSON list of groups (one per robot, its link names in
file order). `apply` turns the difference between the two rules into
MuJoCo's own means, for the bodies under one robot copy:

* `<exclude>` for body pairs Kautham skips but MuJoCo would check;
* `<contact><pair>` for every geom pair of two bodies that Kautham checks but
  MuJoCo would skip (explicit pairs bypass every filter, on the CPU and in MJX).

Both only join bodies of one copy, so copies still never collide with each
other (their collision bits keep them apart as before). A robot without the
text (MJCF files, generated scenes) keeps MuJoCo's filters unchanged.
"""
from __future__ import annotations

import json

import mujoco

LINKS_TEXT = "mjxplan_kautham_links"


def record(spec: mujoco.MjSpec, groups: list[list[str]]) -> None:
    """Store the robots' link names in file order (one list per robot) in the spec."""
    old = spec.text(LINKS_TEXT)
    if old is not None:
        spec.delete(old)
    spec.add_text(name=LINKS_TEXT, data=json.dumps([list(g) for g in groups]))


def take(spec: mujoco.MjSpec, prefix: str = "") -> list[list[str]] | None:
    """The recorded groups with `prefix` on every name, removed from the spec (None: no record).

    Removed so that attaching the spec's bodies elsewhere does not copy the record under a new name."""
    text = spec.text(LINKS_TEXT)
    if text is None:
        return None
    groups = json.loads(text.data)
    spec.delete(text)
    return [[prefix + n for n in g] for g in groups]


def kautham_checks(order: list[str], parent: dict[str, str | None], a: str, b: str) -> bool:
    """Does Kautham check links a and b of one robot (`order`: its links in file order)?"""
    i, j = sorted((order.index(a), order.index(b)))
    # parents come first in a Kautham URDF (a link is attached to a loaded one), so
    # "j's parent is not i" is "not parent and child"; both directions are skipped here
    return j >= i + 2 and parent.get(order[j]) != order[i] and parent.get(order[i]) != order[j]


def _welds(spec: mujoco.MjSpec):
    """(weld group of a body, weld group of a weld body's parent), by name, as MuJoCo sets `body_weldid`."""
    weld: dict[str, str] = {}

    def weld_of(body) -> str:
        if body.parent is None:
            return "<world>"
        if body.name in weld:
            return weld[body.name]
        w = body.name if (len(body.joints) or body.mocap) else weld_of(body.parent)
        weld[body.name] = w
        return w

    def parent_weld(w: str) -> str:
        return w if w == "<world>" else weld_of(spec.body(w).parent)

    return weld_of, parent_weld


def apply(spec: mujoco.MjSpec, top, groups: list[list[str]], prefix: str,
          skip: frozenset = frozenset()) -> tuple[int, int]:
    """Make MuJoCo check exactly Kautham's pairs among the bodies at and under `top`.

    Bodies outside every group (a rigid robot's holder) count as robots of their own. `skip`:
    pairs of (prefixed) body names left unchecked, those that never touch (`surface_pairs`).
    Returns (excludes added, explicit geom pairs added)."""
    every = [top, *top.find_all(mujoco.mjtObj.mjOBJ_BODY)]
    for n, b in enumerate(every):  # pairs, excludes and weld groups go by name
        if not b.name:
            b.name = f"{prefix}_body{n}"
    bodies = [b for b in every if any(g.contype or g.conaffinity for g in b.geoms)]
    for b in bodies:
        for m, g in enumerate(b.geoms):
            if not g.name:
                g.name = f"{b.name}_geom{m}"
    member = {name: gi for gi, g in enumerate(groups) for name in g}
    parent = {b.name: (b.parent.name if b.parent is not None else None) for b in bodies}
    filterparent = not (spec.option.disableflags & int(mujoco.mjtDisableBit.mjDSBL_FILTERPARENT))
    weld_of, parent_weld = _welds(spec)
    n_ex = n_pair = 0
    for i, b1 in enumerate(bodies):
        for b2 in bodies[i + 1:]:
            g1, g2 = member.get(b1.name), member.get(b2.name)
            if g1 is not None and g1 == g2:
                wanted = (kautham_checks(groups[g1], parent, b1.name, b2.name)
                          and frozenset((b1.name, b2.name)) not in skip)
            else:  # two robots (or a robot and a rigid one): always checked
                wanted = True
            w1, w2 = weld_of(b1), weld_of(b2)
            p1, p2 = parent_weld(w1), parent_weld(w2)
            skipped = w1 == w2 or (filterparent and "<world>" not in (w1, w2) and (w1 == p2 or w2 == p1))
            if wanted and skipped:
                for ga in b1.geoms:
                    for gb in b2.geoms:
                        if (ga.contype or ga.conaffinity) and (gb.contype or gb.conaffinity):
                            spec.add_pair(geomname1=ga.name, geomname2=gb.name, margin=0.0, gap=0.0)
                            n_pair += 1
            elif not wanted and not skipped:
                spec.add_exclude(bodyname1=b1.name, bodyname2=b2.name)
                n_ex += 1
    return n_ex, n_pair

