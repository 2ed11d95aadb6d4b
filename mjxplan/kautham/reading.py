"""Reading a Kautham problem file's parts: numbers, limits, homes, robot/obstacle bodies, .cntr files, queries, planner."""
from __future__ import annotations

import logging
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import UserError
from ..formats import models
from ..scene import Obstacle, Robot
from ..spaces import Space

from .controls import HOME_KEYS, Mapping, SE3_DOFS, home_quat
from .synergy import read_synergy_tree

log = logging.getLogger("mjxplan")


# ---------------------------------------------------------------------------
# XML reading helpers

def _num(el, attr: str, source: str, default=None) -> float:
    raw = el.get(attr)
    if raw is None:
        if default is None:
            raise UserError(f"{source}: line {el.sourceline}: <{el.tag}> needs a {attr}= attribute")
        return float(default)
    try:
        v = float(raw)
    except ValueError:
        raise UserError(f"{source}: line {el.sourceline}: <{el.tag} {attr}={raw!r}> is not a number") from None
    if not np.isfinite(v):
        raise UserError(f"{source}: line {el.sourceline}: <{el.tag} {attr}={raw!r}> is not finite")
    return v


def _numbers(text: str | None, source: str, where: str) -> list[float]:
    toks = [t for t in re.split(r"[\s|,]+", (text or "").strip()) if t]
    try:
        vals = [float(t) for t in toks]
    except ValueError:
        raise UserError(f"{source}: {where}: {text.strip()!r} is not a list of numbers") from None
    if not all(np.isfinite(vals)):
        raise UserError(f"{source}: {where}: values must be finite")
    return vals


def _value(text: str):
    t = (text or "").strip()
    try:
        return int(t)
    except ValueError:
        pass
    try:
        return float(t)
    except ValueError:
        return t


def find_models_dir(problem: Path) -> Path:
    """The nearest ancestor of the problem's folder that holds a `models/` folder."""
    for d in [problem.parent, *problem.parent.parents]:
        if (d / "models").is_dir():
            return d / "models"
    return problem.parent


def _read_limits(el, source: str) -> dict:
    out = {}
    for lim in el.findall("Limits"):
        name = lim.get("name")
        if name not in ("X", "Y", "Z"):
            raise UserError(f"{source}: line {lim.sourceline}: <Limits name={name!r}>: name must be X, Y or Z")
        lo, hi = _num(lim, "min", source), _num(lim, "max", source)
        if lo > hi:
            raise UserError(f"{source}: line {lim.sourceline}: <Limits name={name!r}>: min {lo} > max {hi}")
        out[name] = [lo, hi]
    return out


def _read_home(el, source: str) -> list[float]:
    home = el.find("Home")
    if home is None:
        return [0.0] * 7
    return [_num(home, k, source, 0.0) for k in HOME_KEYS]


@dataclass
class _Body:
    """A robot or obstacle element of a problem."""

    element: str  # "Robot" | "Obstacle"
    name: str
    model_ref: str
    model_path: Path
    scale: float
    home: list
    limits: dict
    joints: tuple  # models.JointInfo of every non-root link
    active: bool = True
    line: int = 0
    extra: dict = field(default_factory=dict)

    @property
    def dofs(self) -> list[str]:
        return list(SE3_DOFS) + [j.link for j in self.joints]


def _read_body(el, kind: str, models_dir: Path, roots, source: str, cache: dict) -> _Body:
    attr = "robot" if kind == "Robot" else "obstacle"
    ref = el.get(attr)
    where = f"line {el.sourceline}: <{kind} {attr}={ref!r}>"
    if not ref:
        raise UserError(f"{source}: line {el.sourceline}: <{kind}> needs a {attr}= model file")
    p = Path(ref)
    cands = [p] if p.is_absolute() else [models_dir / p, Path(source).parent / p]
    path = next((c for c in cands if c.is_file()), None)
    if path is None:
        raise UserError(f"{source}: {where}: model file not found (looked in {', '.join(str(c.parent) for c in cands)})")
    models.check_inside(path, roots, source, where)
    if path.suffix.lower() == ".dh":  # Kautham's robot.cpp refuses these too
        raise UserError(f"{source}: {where}: Kautham's .dh robot format is not supported (Kautham itself no longer "
                        "reads it: convert the robot to URDF)")
    scale = _num(el, "scale", source, 1.0)
    if scale <= 0:
        raise UserError(f"{source}: {where}: scale must be positive, got {scale}")
    if not 1e-6 <= scale <= 1e6:  # beyond, shapes fall outside what the collision checker handles correctly
        raise UserError(f"{source}: {where}: scale must be between 1e-06 and 1e+06, got {scale:g}")
    kname = el.find("KauthamName")
    extra = {}
    w = el.find("WeightSE3")
    if w is not None:
        extra["weight_se3"] = {"rho_t": _num(w, "rho_t", source, 1.0), "rho_r": _num(w, "rho_r", source, 1.0)}
    coll = el.find("Collision")
    active = True
    if coll is not None and coll.get("enabled") is not None:
        v = coll.get("enabled").strip().lower()
        if v not in ("true", "false", "1", "0"):
            raise UserError(f"{source}: line {coll.sourceline}: <Collision enabled={v!r}> must be true or false")
        active = v in ("true", "1")
    joints = _compiled(cache, path, tuple(roots), scale).joints
    name = kname.get("name") if kname is not None and kname.get("name") else _model_name(path)
    return _Body(kind, name, ref, path, scale, _read_home(el, source), _read_limits(el, source), joints, active,
                 el.sourceline, extra)


def _compiled(cache: dict, path: Path, roots: tuple, scale: float, values: tuple = ()) -> models.Model:
    """A model compiled once per load (obstacles often share one file)."""
    key = (path, roots, scale, values)
    if key not in cache:
        cache[key] = models.load_model(path, list(roots), scale, dict(values))
    return cache[key]


def _model_name(path: Path) -> str:
    kind = models.sniff(path)
    if kind == "urdf":
        root = models.safe_parse_xml(path, what="URDF")
        return root.get("name") or path.stem
    return path.stem


def _read_cntr(path: Path, bodies: list[_Body], source: str, what: str) -> tuple[list[str], dict]:
    """Control names and, per body name, (K [6+J, n], o [6+J]) from a .cntr file."""
    root = models.safe_parse_xml(path, what="controls")
    src = str(path)
    if root.tag != "ControlSet":
        raise UserError(f"{src}: expected a <ControlSet> root element, found <{root.tag}>")
    controls = root.findall("Control")
    names = [c.get("name") or f"control{i}" for i, c in enumerate(controls)]
    by_name = {b.name: b for b in bodies}
    mats = {b.name: (np.zeros((6 + len(b.joints), len(controls))), np.full(6 + len(b.joints), 0.5)) for b in bodies}
    touched: set[str] = set()
    se3: set[str] = set()

    def locate(dof_el):
        full = dof_el.get("name") or ""
        if "/" not in full:
            raise UserError(f"{src}: line {dof_el.sourceline}: DOF name {full!r} must be <{what} name>/<dof>")
        bname, dof = full.rsplit("/", 1)
        if bname not in by_name:
            raise UserError(f"{src}: line {dof_el.sourceline}: DOF {full!r}: no {what} named {bname!r} "
                            f"(known: {', '.join(by_name) or 'none'})")
        dofs = by_name[bname].dofs
        if dof not in dofs:
            raise UserError(f"{src}: line {dof_el.sourceline}: DOF {full!r}: {bname!r} has no DOF {dof!r} "
                            f"(its DOFs: {', '.join(dofs)})")
        touched.add(bname)
        if dof in SE3_DOFS:
            se3.add(bname)
        return bname, dofs.index(dof)

    off = root.find("Offset")
    for dof_el in (off.findall("DOF") if off is not None else []):
        b, i = locate(dof_el)
        mats[b][1][i] = _num(dof_el, "value", src)
    for j, c in enumerate(controls):
        eig = _num(c, "eigValue", src, 1.0)
        for dof_el in c.findall("DOF"):
            b, i = locate(dof_el)
            mats[b][0][i, j] = eig * _num(dof_el, "value", src)
    return names, {b: (*mats[b], b in se3) for b in touched}


def _default_controls(body: _Body) -> tuple[list[str], np.ndarray, np.ndarray]:
    """Kautham's default robot controls: X/Y/Z whose limits differ, X1..X3, every movable joint."""
    rows = [i for i, k in enumerate("XYZ") if body.limits.get(k, [0, 0])[0] != body.limits.get(k, [0, 0])[1]]
    rows += [3, 4, 5] + [6 + i for i, j in enumerate(body.joints) if j.movable]
    K = np.zeros((6 + len(body.joints), len(rows)))
    for c, r in enumerate(rows):
        K[r, c] = 1.0
    return [f"{body.name}/{body.dofs[r]}" for r in rows], K, np.full(6 + len(body.joints), 0.5)


def _mapping_dict(body: _Body, K, o, se3: bool, controls_file: str | None, names) -> dict:
    return {"name": body.name, "se3": bool(se3), "model": body.model_ref, "scale": body.scale, "home": list(map(float, body.home)),
            "limits": body.limits, "dofs": body.dofs,
            "joint_limits": [[j.lower, j.upper] for j in body.joints], "movable": [j.movable for j in body.joints],
            "joint_kinds": [j.kind for j in body.joints], "joint_names": [j.name for j in body.joints],
            "matrix": np.asarray(K).tolist(), "offset": np.asarray(o).tolist(), "controls_file": controls_file,
            "control_names": list(names), "active": body.active, **body.extra}




def _control_path(ref: str, problem: Path, roots, source: str, which: str) -> Path:
    p = Path(ref)
    cand = p if p.is_absolute() else problem.parent / p
    where = f"<Controls {which}={ref!r}>"
    models.check_inside(cand, roots, source, where)
    if not cand.is_file():
        raise UserError(f"{source}: {where}: controls file not found (looked for {cand})")
    return cand


def _read_queries(root, source: str, rnames: list[str], onames: list[str]) -> list[dict]:
    out = []
    qs = root.find("Planner/Queries")
    if qs is None:
        return out
    for k, q in enumerate(qs.findall("Query"), 1):
        where = f"line {q.sourceline}: <Query> {k}"
        entry = {}
        for tag, n, names in (("Init", len(rnames), rnames), ("Goal", len(rnames), rnames),
                              ("InitObs", len(onames), onames)):
            el = q.find(tag)
            if el is None:
                continue
            vals = _numbers(el.text, source, f"{where} <{tag}>")
            if len(vals) != n:
                raise UserError(f"{source}: {where} <{tag}> has {len(vals)} values, the problem has {n} "
                                f"{'obstacle' if tag == 'InitObs' else 'robot'} controls ({', '.join(names) or 'none'})")
            entry[tag] = vals
        rc = q.findall("RobotControl")
        if rc:
            init, goal = [None] * len(rnames), [None] * len(rnames)
            for el in rc:
                name = el.get("name")
                if name not in rnames:
                    raise UserError(f"{source}: line {el.sourceline}: <RobotControl name={name!r}>: no such robot "
                                    f"control (known: {', '.join(rnames)})")
                i = rnames.index(name)
                init[i], goal[i] = _num(el, "init", source), _num(el, "goal", source)
            missing = [n for n, v in zip(rnames, init) if v is None]
            if missing and "Init" not in entry:
                raise UserError(f"{source}: {where}: <RobotControl> missing for {', '.join(missing)}")
            entry.setdefault("Init", init)
            entry.setdefault("Goal", goal)
        oc = q.findall("ObstacleControl")
        if oc and "InitObs" not in entry:
            vals = [0.5] * len(onames)
            for el in oc:
                name = el.get("name")
                if name not in onames:
                    raise UserError(f"{source}: line {el.sourceline}: <ObstacleControl name={name!r}>: no such "
                                    f"obstacle control (known: {', '.join(onames) or 'none'})")
                vals[onames.index(name)] = _num(el, "default", source)
            entry["InitObs"] = vals
        if "Init" not in entry or "Goal" not in entry:
            raise UserError(f"{source}: {where} needs both <Init> and <Goal>")
        out.append({"init": entry["Init"], "goal": entry["Goal"],
                    "init_obs": entry.get("InitObs", [0.5] * len(onames))})
    return out


def _read_planner(root, source: str, problem: Path | None = None, roots=()) -> dict:
    params = root.find("Planner/Parameters")
    if params is None:
        return {}
    name_el = params.find("Name")
    out = {"name": (name_el.text or "").strip() if name_el is not None else "", "parameters": {}}
    tree_el = params.find("SynergyTree")  # Kautham's FOS planners: <SynergyTree synergyTree="controls/x.xml"/>
    if tree_el is not None and (tree_el.get("synergyTree") or "").strip() and problem is not None:
        ref = tree_el.get("synergyTree").strip()
        cand = Path(ref) if Path(ref).is_absolute() else problem.parent / ref  # beside the problem, as <Controls>
        where = f"line {tree_el.sourceline}: <SynergyTree synergyTree={ref!r}>"
        models.check_inside(cand, roots, source, where)
        if not cand.is_file():
            raise UserError(f"{source}: {where}: synergy tree file not found (looked for {cand})")
        read_synergy_tree(cand)  # a bad tree fails the load, as in Kautham
        out["synergy_tree"] = str(cand.resolve())
    for p in params.findall("Parameter"):
        pname = p.get("name")
        if not pname:
            raise UserError(f"{source}: line {p.sourceline}: <Parameter> needs a name= attribute")
        out["parameters"][pname] = _value(p.text)
    return out


def _fixed_joint_values(body: _Body, m: Mapping, p) -> dict:
    _, _, joints = m.pose(p)
    return {j.name: float(v) for j, v in zip(body.joints, joints) if j.movable}


def _make_obstacle(body: _Body, d: dict, init_obs, roots, cache: dict) -> Obstacle:
    m = Mapping(d)
    if d.get("static"):
        pos, quat = np.asarray(body.home[:3], dtype=float), home_quat(*body.home[3:7])
        values = ()
    else:
        p = m.params(init_obs)
        pos, quat, _ = m.pose(p)
        values = tuple(sorted(_fixed_joint_values(body, m, p).items()))
    model = _compiled(cache, body.model_path, tuple(roots), body.scale, values)
    return Obstacle(body.name, model.geoms, pos=pos, quat=quat, movable=not d.get("static"), active=body.active)


def _make_robot(body: _Body, m: Mapping, info: dict, roots, cache: dict) -> Robot:
    p = m.o.clip(0, 1)  # parameters not driven by any control sit at their offsets
    pos, quat, _ = m.pose(p)
    kind = info["kind"]
    extra = dict(name=body.name, scale=body.scale, roots=list(roots))
    if kind == "joints":
        fixed = _fixed_joint_values(body, m, p)
        link_to_joint = {j.link: j.name for j in body.joints}
        planned = [link_to_joint[link] for link in info["joints"]]
        # Kautham checks a robot's own links whatever the number of planned joints (Robot::autocollision)
        return models.robot_from_urdf(body.model_path, "fixed", planned, base_pos=pos, base_quat=quat,
                                      joint_values={k: v for k, v in fixed.items() if k not in planned},
                                      self_collision=True, **extra)
    values = _fixed_joint_values(body, m, p)
    model = _compiled(cache, body.model_path, tuple(roots), body.scale, tuple(sorted(values.items())))
    lo, hi = m.position_box()
    if kind in ("R2", "R3"):
        return Robot(body.name, geoms=model.geoms, mobile=kind, base_pos=(0.0, 0.0, lo[2] if kind == "R2" else 0.0),
                     base_quat=tuple(quat))
    if kind == "SE2":
        return Robot(body.name, geoms=model.geoms, mobile="SE2", base_pos=(0.0, 0.0, lo[2]),
                     base_quat=tuple(info["tilt"]))
    return Robot(body.name, geoms=model.geoms, mobile="SE3")


def _make_space(m: Mapping, info: dict, body: _Body) -> Space:
    kind = info["kind"]
    if kind == "joints":
        lo, hi = m.param_range()
        idx = [body.dofs.index(j) for j in info["joints"]]
        jl = m.jl[[i - 6 for i in idx]]
        low = jl[:, 0] + lo[idx] * (jl[:, 1] - jl[:, 0])
        high = jl[:, 0] + hi[idx] * (jl[:, 1] - jl[:, 0])
        link_to_joint = {j.link: j.name for j in body.joints}
        return Space("Rn", tuple(low), tuple(high), tuple(link_to_joint[j] for j in info["joints"]))
    lo, hi = m.position_box()
    if kind == "R2":
        return Space("Rn", tuple(lo[:2]), tuple(hi[:2]), ("x", "y"))
    if kind == "R3":
        return Space("Rn", tuple(lo), tuple(hi), ("x", "y", "z"))
    if kind == "SE2":
        return Space("SE2", tuple(lo[:2]), tuple(hi[:2]))
    return Space("SE3", tuple(lo), tuple(hi))


