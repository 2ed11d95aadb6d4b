"""Kautham taskfiles: write a scene and a path, read them back, decode datasets.

A taskfile (the seed tool's Fig. 2, and what Kautham's planner GUI saves and
loads, `PlannerWidget::saveDataOMPL` / `taskmotionPathLoad`):

    <Task name="PROBLEM.xml">
      <Initialstate>
        <Object object="NAME"> x y z wx wy wz theta </Object>    one per active obstacle
      </Initialstate>
      <Transit>
        <Conf> x y z qx qy qz qw </Conf>                          one per waypoint
      </Transit>
      <Transfer object="I" robot="0" link="0"> <Conf>...</Conf> </Transfer>   (optional)
    </Task>

A `<Conf>` holds, for each robot, x y z qx qy qz qw when its base moves
(Kautham's SE3 coordinates: the pose of the robot's frame, the quaternion
normalised on reading) and then one value per non-root link of its model
(Kautham's Robot::getNumJoints() = links - 1). The robot's frame is the one
`mjxplan.kautham.problem_file.save` gives it: R2 / R3 robots keep `base_quat` as a
fixed orientation (their quaternion is base_quat) and R2 / SE2 robots stand
at the base height; SE2 / SE3 robots have base_quat folded into their model,
so their quaternion is the planning rotation alone. A fixed-base MJCF robot
gets one value per non-root body, in body order (the URDF export's links):
its planned joint's value, 0 for a body without one (a fixed link).

Obstacle poses come in two styles:
* ``style="seed"`` (default): object = the obstacle's name, pose = position
  plus axis-angle (wx wy wz theta), the convention of Kautham problem files'
  `<Home>` and of the seed tool's taskfiles;
* ``style="kautham"``: object = the obstacle's index in the problem file
  (the scene's obstacles in order: kautham.save writes them all, padding
  slots with collisions off), pose = position plus quaternion qx qy qz qw:
  Kautham's GUI reads the object attribute with `stoi` and the four numbers
  as a quaternion (`SbRotation(float[4])`).
A `<Transfer>`'s object is always an index (Kautham reads it with `stoi`).
Kautham's GUI saves taskfiles without `<Initialstate>`; read those with
`require_initialstate=False`. Numbers may be separated by spaces or commas.

A problem XML for the same scene is written beside the taskfile (by
`mjxplan.kautham.problem_file.save`, when that importer is installed), so that
Kautham can open the pair. Nothing is half-written: everything is checked
first, and the taskfile is written to a temporary name and renamed.
"""
from __future__ import annotations

import logging
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np

from ..errors import UserError
from ..formats.safe_xml import safe_parse_xml
from ..outputs import IMAGE_SUFFIXES, check_file_output
from ..rotations import axis_angle_quat, quat_axis_angle, unit
from ..scene import Scene, yaw_quat
from . import problem_file

log = logging.getLogger("mjxplan")
STYLES = ("seed", "kautham")


# -- rotations (quaternions are (w, x, y, z)) ---------------------------------
def quat_to_axis_angle(q) -> np.ndarray:
    """(wx, wy, wz, theta) of a unit quaternion; theta in [0, pi]; axis +z for a zero angle (Kautham's dummy)."""
    axis, theta = quat_axis_angle(q)
    return np.concatenate([axis, [theta]])


def axis_angle_to_quat(a) -> np.ndarray:
    axis, theta = np.asarray(a[:3], dtype=float), float(a[3])
    if np.linalg.norm(axis) < 1e-12 and abs(np.sin(theta / 2)) > 1e-12:
        raise ValueError("zero rotation axis with a non-zero angle")
    return axis_angle_quat(axis, theta)


# -- robot configurations <-> <Conf> values -------------------------------------
_LAYOUTS: dict[tuple, list | None] = {}


def _joint_layout(robot) -> list | None:
    """For a fixed MJCF robot: per non-root body (body order), the index of its planned joint or None.

    None (no layout) for robots without a model, or whose top body carries a
    planned joint (the URDF export has no link for it): then joint values are
    written in planning order.
    """
    if robot.mobile != "fixed" or robot.mjcf is None:
        return None
    key = (robot.mjcf, robot.joints)
    if key not in _LAYOUTS:
        import mujoco

        m = mujoco.MjSpec.from_string(robot.mjcf).compile()
        planned = {name: i for i, name in enumerate(robot.joints)}
        top = [b for b in range(1, m.nbody) if m.body_parentid[b] == 0]
        layout, seen = [], set()
        for b in range(1, m.nbody):
            joints = [planned[m.joint(j).name] for j in range(m.njnt)
                      if m.jnt_bodyid[j] == b and m.joint(j).name in planned]
            if b in top:
                if joints:
                    layout = None
                    break
                continue
            layout.append(joints[0] if joints else None)
            seen.update(joints[:1])
        if layout is not None and len(seen) != len(robot.joints):
            layout = None  # a body with several planned joints
        _LAYOUTS[key] = layout
    return _LAYOUTS[key]


def _multi(scene: Scene):
    """The Kautham meta of a multi-robot / mobile-manipulator scene (kautham.multi_robot), else None."""
    k = scene.meta.get("kautham") if isinstance(scene.meta, dict) else None
    return k if isinstance(k, dict) and (k.get("space") or {}).get("kind") == "multi" else None


def conf_length(scene: Scene) -> int:
    if _multi(scene):
        from . import multi_robot as kautham_multi

        return kautham_multi.conf_length(_multi(scene))
    r = scene.robot
    if r.mobile != "fixed":
        return 7
    layout = _joint_layout(r)
    return len(layout) if layout is not None else scene.space.dim


def _check_space(scene: Scene) -> None:
    r, s = scene.robot, scene.space
    if _multi(scene):
        return
    want = {"R2": ("Rn", 2), "R3": ("Rn", 3), "SE2": ("SE2", 3), "SE3": ("SE3", 7)}.get(r.mobile)
    if want is not None and (s.kind, s.dim) != want:
        raise UserError(f"scene {scene.name!r}: a {r.mobile} robot base needs a {want[0]} space of dimension "
                        f"{want[1]}, the scene has {s.kind} of dimension {s.dim}")
    if r.mobile == "fixed" and r.joints and len(r.joints) != s.dim:
        raise UserError(f"scene {scene.name!r}: {len(r.joints)} planned joints for a space of dimension {s.dim}")


def config_to_conf(scene: Scene, q: np.ndarray) -> np.ndarray:
    """A planning configuration -> the numbers of its `<Conf>`."""
    r = scene.robot
    q = np.asarray(q, dtype=float)
    if _multi(scene):
        from . import multi_robot as kautham_multi

        return kautham_multi.config_to_conf(_multi(scene), q)
    if r.mobile == "fixed":
        layout = _joint_layout(r)
        return q.copy() if layout is None else np.array([0.0 if i is None else q[i] for i in layout])
    if r.mobile == "R2":
        pos, rot = [q[0], q[1], r.base_pos[2]], np.asarray(r.base_quat, dtype=float)
    elif r.mobile == "SE2":
        pos, rot = [q[0], q[1], r.base_pos[2]], np.array(yaw_quat(q[2]))
    elif r.mobile == "R3":
        pos, rot = q[:3], np.asarray(r.base_quat, dtype=float)
    else:  # SE3, q = (x, y, z, qx, qy, qz, qw)
        pos, rot = q[:3], unit([q[6], q[3], q[4], q[5]])
    return np.array([*pos, rot[1], rot[2], rot[3], rot[0]], dtype=float)


def conf_to_config(scene: Scene, c: np.ndarray) -> np.ndarray:
    """The numbers of a `<Conf>` -> a planning configuration."""
    r = scene.robot
    c = np.asarray(c, dtype=float)
    if _multi(scene):
        from . import multi_robot as kautham_multi

        q = kautham_multi.conf_to_config(_multi(scene), c)
        lo, hi = np.asarray(scene.space.low), np.asarray(scene.space.high)
        for i, name in enumerate(scene.space.names):  # a yaw read as an angle: the turn inside the bounds
            if name.endswith("/yaw"):
                if q[i] < lo[i]:
                    q[i] += 2 * np.pi * np.ceil((lo[i] - q[i]) / (2 * np.pi) - 1e-9)
                elif q[i] > hi[i]:
                    q[i] -= 2 * np.pi * np.ceil((q[i] - hi[i]) / (2 * np.pi) - 1e-9)
        return q
    if r.mobile == "fixed":
        layout = _joint_layout(r)
        if layout is None:
            return c.copy()
        q = np.zeros(scene.space.dim)
        for k, i in enumerate(layout):
            if i is not None:
                q[i] = c[k]
        return q
    if r.mobile == "R2":
        return c[:2].copy()
    if r.mobile == "R3":
        return c[:3].copy()
    w, x, y, z = unit([c[6], c[3], c[4], c[5]])
    if r.mobile == "SE2":
        return np.array([c[0], c[1], np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))])
    return np.array([c[0], c[1], c[2], x, y, z, w])


# -- writing ------------------------------------------------------------------
@dataclass(frozen=True)
class Attachment:
    """An obstacle carried by a robot link over waypoints start..end (inclusive): a `<Transfer>`."""

    object: str | int  # obstacle name, or its index in the problem file (the scene's obstacles)
    start: int
    end: int
    robot: int = 0
    link: int = 0


def _num(v: float) -> str:
    return repr(float(v))


def _obstacle_index(scene: Scene, obj, where: str) -> int:
    """Index of an active obstacle in the problem file (the scene's obstacles, in order)."""
    names = [o.name for o in scene.obstacles]
    active = [o.name for o in scene.active_obstacles]
    if isinstance(obj, (int, np.integer)) and 0 <= obj < len(names) and names[obj] in active:
        return int(obj)
    if obj in active:
        return names.index(obj)
    raise UserError(f"{where}: no active obstacle {obj!r}; valid: {', '.join(active)}")


def check_path(scene: Scene, path, where: str, element: str = "path") -> np.ndarray:
    try:
        q = np.asarray(path, dtype=float)
    except (TypeError, ValueError):
        raise UserError(f"{where}: {element} is not an array of numbers") from None
    s = scene.space
    if q.ndim != 2 or q.shape[1] != s.dim:
        got = q.shape[1] if q.ndim == 2 else f"shape {q.shape}"
        raise UserError(f"{where}: {element} has dimension {got}, the scene's {s.kind} space needs {s.dim} "
                        f"({', '.join(s.names)})")
    if not np.all(np.isfinite(q)):
        raise UserError(f"{where}: {element} has non-finite values")
    return q


def taskfile_text(scene: Scene, path, problem_name: str, attachments=(), style: str = "seed",
                  where: str = "taskfile") -> str:
    """The XML text of a taskfile (validates everything; writes nothing)."""
    if style not in STYLES:
        raise UserError(f"unknown taskfile style {style!r}; valid: {', '.join(STYLES)}")
    _check_space(scene)
    q = check_path(scene, path, where)
    confs = [config_to_conf(scene, x) for x in q]
    lines = [f"<Task name={quoteattr(problem_name)}>", "  <Initialstate>"]
    for i, ob in enumerate(scene.obstacles):
        if not ob.active:
            continue
        rot = unit(ob.quat)
        if style == "seed":
            obj, r = ob.name, quat_to_axis_angle(rot)
        else:
            obj, r = str(i), np.array([rot[1], rot[2], rot[3], rot[0]])
        vals = " ".join(_num(v) for v in [*ob.pos, *r])
        lines.append(f"    <Object object={quoteattr(obj)}> {vals} </Object>")
    lines.append("  </Initialstate>")
    spans = sorted(((int(a.start), int(a.end), a) for a in attachments), key=lambda t: t[:2])
    k = 0
    for start, end, a in spans:
        if not (k <= start <= end < len(q)):
            raise UserError(f"{where}: attachment of {a.object!r} over waypoints {start}..{end} overlaps another "
                            f"or leaves the path's {len(q)} waypoints")
        idx = _obstacle_index(scene, a.object, where)
        if start > k:
            lines += _block("Transit", "", confs[k:start])
        attrs = f' object="{idx}" robot="{int(a.robot)}" link="{int(a.link)}"'
        lines += _block("Transfer", attrs, confs[start:end + 1])
        k = end + 1
    if k < len(q) or not spans:
        lines += _block("Transit", "", confs[k:])
    lines.append("</Task>")
    return "\n".join(lines) + "\n"


def _block(tag: str, attrs: str, confs) -> list[str]:
    return [f"  <{tag}{attrs}>", *(f"    <Conf> {' '.join(_num(v) for v in c)} </Conf>" for c in confs), f"  </{tag}>"]


def problem_path_for(out: Path) -> Path:
    return out.with_name(f"{out.stem}_problem.xml")


def write_taskfile(scene: Scene, path, out, attachments=(), *, problem: bool | str | Path = True,
                   problem_name: str | None = None, style: str = "seed", inputs=()) -> Path:
    """Write a Kautham taskfile for a scene and a path [T, d]; returns its path.

    `problem`: True writes the problem XML beside it as OUT_problem.xml, a path writes it there, False
    writes none. The task names the problem file relative to the taskfile's
    folder; `problem_name` names it instead (e.g. one problem file shared by
    the taskfiles of all paths of an environment, written once).
    """
    files = taskfile_files(scene, path, out, attachments, problem=problem, problem_name=problem_name, style=style)
    check_taskfile_outputs(files, named_outputs(out, problem), None, inputs)
    problem_file.write_all(files)
    return Path(out)


def named_outputs(out, problem) -> set:
    """The files the caller named: the taskfile, and the problem XML when given as a path."""
    return {Path(out)} | ({Path(problem)} if isinstance(problem, (str, Path)) and problem is not True else set())


def taskfile_files(scene: Scene, path, out, attachments=(), *, problem: bool | str | Path = True,
                   problem_name: str | None = None, style: str = "seed") -> dict[Path, str]:
    """{file: text} of everything `write_taskfile` writes: the taskfile, then the problem XML and its
    models/ and controls/ (nothing is written)."""
    out = Path(out)
    ppath = problem_path_for(out) if problem is True or problem is False else Path(problem)
    name = problem_name or os.path.relpath(ppath, out.parent)
    files = {out: taskfile_text(scene, path, name, attachments, style, where=str(out))}
    if problem is not False:
        # the problem carries the path's start and goal as its <Query>: it opens ready to re-plan
        q = check_path(scene, path, str(out))
        files.update(problem_file.problem_files(scene.with_query(q[0], q[-1]), ppath))
    return files


def check_taskfile_outputs(files: dict, named: set, plot, inputs) -> None:
    """Before anything is written: no output is an input; every file written is listed, and one the
    user did not name (the problem XML, models/, controls/) must not replace a different existing file."""
    named = {Path(p).resolve() for p in named}
    for p, text in files.items():
        p = Path(p)
        check_file_output(p, inputs, "--out" if p.resolve() in named else f"--out (writes {p})")
        if p.resolve() not in named and p.is_file():
            data = text.encode() if isinstance(text, str) else text
            if p.read_bytes() != data:
                raise UserError(f"--out: decode would replace {p}, which it was not asked to write (and which "
                                f"differs); move it away or choose another --out")
    if plot is not None:
        check_file_output(plot, [*inputs, *files], "--plot", IMAGE_SUFFIXES)


# -- reading ------------------------------------------------------------------
@dataclass
class Taskfile:
    """A taskfile read back. Obstacle quaternions are (w, x, y, z), as in Scene."""

    file: Path
    name: str  # the Task's name attribute: the problem file
    obstacles: dict[str, tuple[np.ndarray, np.ndarray]]  # name (or raw object attribute) -> (pos, quat)
    confs: list[np.ndarray]  # the raw numbers of every <Conf>, in order
    attachments: list[Attachment] = field(default_factory=list)
    path: np.ndarray | None = None  # [T, d] planning configurations, when read with a scene


_SEP = re.compile(r"[\s,]+")


def _numbers(text: str | None, where: str) -> np.ndarray:
    parts = [p for p in _SEP.split(text or "") if p]
    try:
        out = np.array([float(p) for p in parts])
    except ValueError:
        raise UserError(f"{where}: not a list of numbers: {(text or '').strip()[:60]!r}") from None
    if not np.all(np.isfinite(out)):
        raise UserError(f"{where}: NaN or infinite values in {(text or '').strip()[:60]!r}")
    return out


def read_taskfile(file, scene: Scene | None = None, *, style: str = "seed",
                  require_initialstate: bool = True) -> Taskfile:
    """Read a taskfile; with a scene, also check it and decode the path [T, d]."""
    file = Path(file)
    if style not in STYLES:
        raise UserError(f"unknown taskfile style {style!r}; valid: {', '.join(STYLES)}")
    if not file.is_file():
        raise UserError(f"{file}: no such taskfile")
    root = safe_parse_xml(file, what="taskfile")
    if root.tag != "Task":
        raise UserError(f"{file}: the root element is <{root.tag}>, a taskfile's is <Task>")
    if scene is not None:
        _check_space(scene)
    names = [o.name for o in scene.obstacles] if scene is not None else None
    init = root.find("Initialstate")
    obstacles: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    if init is None:
        if require_initialstate:
            raise UserError(f"{file}: no <Initialstate> element (Kautham's GUI saves taskfiles without one: "
                            f"read those with require_initialstate=False)")
    else:
        for el in init.findall("Object"):
            obj = el.get("object")
            where = f"{file}: <Object object={quoteattr(obj or '')}>"
            if obj is None:
                raise UserError(f"{file}: an <Object> of <Initialstate> has no object attribute")
            v = _numbers(el.text, where)
            if len(v) != 7:
                raise UserError(f"{where} has {len(v)} values, expected 7 (x y z and "
                                f"{'wx wy wz theta' if style == 'seed' else 'qx qy qz qw'})")
            name = _resolve_object(obj, names, where)
            try:
                quat = axis_angle_to_quat(v[3:]) if style == "seed" else unit([v[6], v[3], v[4], v[5]])
            except ValueError as e:
                raise UserError(f"{where}: bad orientation ({e})") from None
            obstacles[name] = (v[:3].copy(), quat)
    confs: list[np.ndarray] = []
    attachments: list[Attachment] = []
    for block in root:
        if block.tag not in ("Transit", "Transfer"):
            continue
        start = len(confs)
        for k, el in enumerate(block.findall("Conf")):
            where = f"{file}: <{block.tag}> <Conf> #{k}"
            c = _numbers(el.text, where)
            want = conf_length(scene) if scene is not None else (len(confs[0]) if confs else len(c))
            if len(c) != want:
                why = f"the scene's robot needs {want}" if scene is not None else f"the first <Conf> has {want}"
                raise UserError(f"{where} has {len(c)} values, {why}")
            confs.append(c)
        if block.tag == "Transfer":
            where = f"{file}: <Transfer>"
            try:
                obj_idx, robot, link = (int(block.get(k, "0")) for k in ("object", "robot", "link"))
            except ValueError:
                raise UserError(f"{where}: object, robot and link must be integers (Kautham's indices)") from None
            obj = obj_idx
            if names is not None:
                if not 0 <= obj_idx < len(names):
                    raise UserError(f"{where}: object {obj_idx} out of range (the scene has {len(names)} obstacles)")
                obj = names[obj_idx]
            if len(confs) > start:
                attachments.append(Attachment(obj, start, len(confs) - 1, robot, link))
    path = None
    if scene is not None:
        path = np.array([conf_to_config(scene, c) for c in confs]).reshape(len(confs), scene.space.dim)
    return Taskfile(file, root.get("name", ""), obstacles, confs, attachments, path)


def _resolve_object(obj: str, names: list[str] | None, where: str) -> str:
    """An <Object>'s attribute -> obstacle name: a name, or an index in the problem file."""
    if names is None or obj in names:
        return obj
    if obj.strip().lstrip("-").isdigit():
        i = int(obj)
        if 0 <= i < len(names):
            return names[i]
    raise UserError(f"{where}: no such obstacle in the scene; valid: {', '.join(names)}")


# -- decoding a dataset environment -------------------------------------------
def load_path_file(file, scene: Scene) -> np.ndarray:
    """Waypoints [T, d] of a path JSON ({"waypoints", "space", "names"}, as `mjxplan solve` writes)."""
    from ..generation.dataset import read_json

    file = Path(file)
    data = read_json(file, "path file")
    if not isinstance(data, dict) or "waypoints" not in data:
        raise UserError(f"{file}: no \"waypoints\" field")
    s = scene.space
    sp = data.get("space")
    if sp is not None:
        kind = sp.get("kind") if isinstance(sp, dict) else None
        dim = {"SE2": 3, "SE3": 7}.get(kind, len(sp.get("low", ()))) if isinstance(sp, dict) else None
        if kind != s.kind or dim != s.dim:
            raise UserError(f"{file}: \"space\" is {kind} of dimension {dim}, the environment's is {s.kind} of "
                            f"dimension {s.dim}")
    names = data.get("names")
    if names is not None and list(names) != list(s.names):
        raise UserError(f"{file}: \"names\" {list(names)} differ from the environment's {list(s.names)}")
    wp = data["waypoints"]
    if not isinstance(wp, list) or any(not isinstance(w, list) for w in wp) or len({len(w) for w in wp}) > 1 or any(
            isinstance(v, bool) or not isinstance(v, (int, float)) for w in wp for v in w):
        raise UserError(f"{file}: \"waypoints\" must be a list of equally long lists of numbers")
    return check_path(scene, np.array(wp, dtype=float).reshape(len(wp), -1) if wp else np.zeros((0, s.dim)),
                      str(file), "\"waypoints\"")
