"""Kautham problem files (XML) to scenes and back.

    scene = load("demos/OMPL_geo_demos/Cube_Maze_R2/OMPL_RRTStar_bigcube-maze2D_R2.xml")
    save(scene, "out/maze.xml")          # problem XML + models/ + controls/ beside it

A problem names one robot and its obstacles (URDF files resolved against the
nearest ancestor folder holding `models/`), their `<Limits>`, `<Home>` pose
(position + axis-angle) and `scale`, the `.cntr` control files, the planner
and its parameters, and queries of normalized controls.

Conventions, as in Kautham's source (problem.cpp, robot.cpp, se3conf.cpp):

* every robot or obstacle has 6 + J parameters in [0, 1]: X, Y, Z, X1, X2,
  X3, then one per non-root link (joint); p = K (c - 0.5) + o, with the
  control matrix K and offset o of the `.cntr` (offsets default to 0.5),
  clamped to [0, 1];
* position: limits are transformed into the Home frame (an axis whose min
  equals its max there stays at Home), x_home = min_h + p (max_h - min_h),
  and the pose is Home * local;
* rotation: X1..X3 map to the unit quaternion (Kuffner's uniform
  parameterisation) qx = sin(2 pi X2) sqrt(X1), qy = cos(2 pi X2) sqrt(X1),
  qz = sin(pi X3) sqrt(1 - X1), qw = cos(pi X3) sqrt(1 - X1); with X1 = 0
  this is a yaw of 2 pi X3, which is how planar (SE2) problems turn;
* joints: value = lower + p (upper - lower), limits from the URDF
  (continuous joints get +-2 pi).

The planning space follows from which parameters the controls move: a
translating rigid robot is R2 (planar) or R3, one that also yaws is SE2, a
free-flyer is SE3, a fixed-base arm is R^n of its controlled joints.
Configurations are world coordinates (x, y[, z][, yaw | qx qy qz qw]) or
joint values, in the problem's own units; `controls_to_config` /
`config_to_controls` convert (the latter by least squares when controls
are coupled). The space's bounds are the bounding box of what the controls
reach, which is larger than the reachable set when Home is rotated or the
controls mix axes. Everything the conversions need (control matrices,
offsets, limits, Home, all queries) is kept, JSON-ready, in
`scene.meta["kautham"]`; the planner in `scene.meta["planner"]`.

Kautham collides triangle surfaces; MuJoCo collides convex solids. An
obstacle shape that fully encloses the robot at the query's start (a
"transparent box" around the workspace) is therefore turned into a shell of
thin walls, recorded in `scene.meta["kautham"]["hollow"]`.
"""
from __future__ import annotations

import functools
import logging
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np

from ..errors import UserError
from ..formats import inventor, models, urdf_writer
from ..scene import IDENTITY, Query, Scene
from ..scenes.registry import register_family
from . import multi_robot
from .controls import (Mapping, _robot_meta, _space_info, home_quat, params_to_quat, quat_to_params,
                       robot_config_to_controls, robot_controls_to_config, robot_pose)
from .geometry import _hollow_containers, _scene_bounds, robot_points
from .reading import (_control_path, _default_controls, _make_obstacle, _make_robot, _make_space, _mapping_dict,
                      _read_body, _read_cntr, _read_planner, _read_queries, find_models_dir)
from .writing import (_cntr_xml, _export_controls, _export_robot, _fmt, _home_attrs, _limits_xml, _safe_name,
                      write_all, _xml_attr, _xml_text)

log = logging.getLogger("mjxplan")


def controls_to_config(scene: Scene, controls) -> np.ndarray:
    """Normalized robot controls (a Kautham Init/Goal) -> configuration in `scene.space`."""
    k = _robot_meta(scene)
    if k["space"]["kind"] == "multi":
        return multi_robot.controls_to_config(k, controls)
    return robot_controls_to_config(k, controls, scene.name)


def config_to_controls(scene: Scene, q) -> np.ndarray:
    """Configuration in `scene.space` -> normalized robot controls (least squares when K is not square)."""
    k = _robot_meta(scene)
    q = np.asarray(q, dtype=float).reshape(-1)
    if len(q) != scene.space.dim:
        raise UserError(f"scene {scene.name!r}: configuration has {len(q)} values, the space needs {scene.space.dim}")
    if k["space"]["kind"] == "multi":
        return multi_robot.config_to_controls(k, q)
    return robot_config_to_controls(k, q)


# ---------------------------------------------------------------------------
# loading

def load(path, models_dir=None) -> Scene:
    """Read a Kautham problem file into a Scene (see the module docstring for the conventions)."""
    path = Path(path)
    source = str(path)
    if not path.is_file():
        raise UserError(f"{source}: problem file not found")
    root = models.safe_parse_xml(path, what="problem XML")
    if root.tag == "Benchmark":
        raise UserError(f"{source}: a Kautham <Benchmark> file, not a problem; run it with `mjxplan benchmark`")
    if root.tag == "Config":
        raise UserError(f"{source}: a Kautham ROS <Config> file (settings of Kautham's ROS node), not a problem; "
                        "mjxplan does not run ROS configurations")
    if root.tag == "Task":
        raise UserError(f"{source}: a Kautham taskfile (a planned path, <Task>), not a problem; open the problem "
                        "it was planned in (`mjxplan decode` writes the two side by side)")
    if root.tag != "Problem":
        raise UserError(f"{source}: expected a <Problem> root element, found <{root.tag}>")
    mdir = Path(models_dir) if models_dir else find_models_dir(path)
    if models_dir and not mdir.is_dir():
        raise UserError(f"{source}: models folder {mdir} not found")
    roots = (mdir.resolve(), path.parent.resolve())

    robots = root.findall("Robot")
    if not robots:
        raise UserError(f"{source}: the problem has no <Robot>")
    cache: dict = {}
    rbodies = [_read_body(el, "Robot", mdir, roots, source, cache) for el in robots]
    rbody = rbodies[0]
    rseen: dict[str, int] = {}
    for b in rbodies:  # the controls name robots by name: same-named robots get a suffix, as obstacles do
        rseen[b.name] = rseen.get(b.name, 0) + 1
        if rseen[b.name] > 1:
            b.name = f"{b.name}_{rseen[b.name]}"
    obodies = [_read_body(el, "Obstacle", mdir, roots, source, cache) for el in root.findall("Obstacle")]
    seen: dict[str, int] = {}
    for b in obodies:  # Kautham would confuse same-named obstacles; keep scene names unique
        if b.name in seen:
            seen[b.name] += 1
            b.name = f"{b.name}_{seen[b.name]}"
        else:
            seen[b.name] = 1

    ctrl = root.find("Controls")
    rfile, ofile = (ctrl.get("robot"), ctrl.get("obstacle")) if ctrl is not None else (None, None)
    if rfile:
        rpath = _control_path(rfile, path, roots, source, "robot")
        rnames, rmats = _read_cntr(rpath, rbodies, source, "robot")
        rmaps = [_mapping_dict(b, *rmats.get(b.name, (np.zeros((6 + len(b.joints), len(rnames))),
                                                     np.full(6 + len(b.joints), 0.5), False)), rfile, rnames)
                 for b in rbodies]
    else:  # Kautham's default controls, robot after robot (block diagonal)
        per = [_default_controls(b) for b in rbodies]
        rnames = [n for names, _, _ in per for n in names]
        rmaps, c0 = [], 0
        for b, (names, Kb, ob) in zip(rbodies, per):
            Kfull = np.zeros((Kb.shape[0], len(rnames)))
            Kfull[:, c0:c0 + Kb.shape[1]] = Kb
            c0 += Kb.shape[1]
            rmaps.append(_mapping_dict(b, Kfull, ob, True, None, rnames))
    rmap = rmaps[0]
    m = Mapping(rmap)
    infos = [_space_info(Mapping(d), b.dofs, source) for b, d in zip(rbodies, rmaps)]
    info = infos[0]
    multi = len(rbodies) > 1 or info["kind"] == "mobile"

    onames, omats = [], {}
    if ofile:
        opath = _control_path(ofile, path, roots, source, "obstacle")
        onames, omats = _read_cntr(opath, obodies, source, "obstacle")
    omaps = []
    for b in obodies:
        if b.name in omats:
            omaps.append(_mapping_dict(b, *omats[b.name], ofile, onames))
        else:
            omaps.append(_mapping_dict(b, np.zeros((6 + len(b.joints), len(onames))),
                                       np.full(6 + len(b.joints), 0.5), False, None, onames))
            omaps[-1]["static"] = True

    queries = _read_queries(root, source, rnames, onames)
    planner = _read_planner(root, source, path, roots)

    # obstacles at the first query's InitObs
    init_obs = queries[0]["init_obs"] if queries else [0.5] * len(onames)
    obstacles = [_make_obstacle(b, d, init_obs, roots, cache) for b, d in zip(obodies, omaps)]

    if multi:
        robot, space, info = multi_robot.build(rbodies, rmaps, infos, roots, cache, source, models)
    else:
        robot = _make_robot(rbody, m, info, roots, cache)
        space = _make_space(m, info, rbody)
    meta_k = {"problem": root.get("name") or path.stem, "file": source, "models_dir": str(mdir),
              "robot": rmap, "space": info, **({"robots": rmaps} if multi else {}), "obstacles": omaps, "obstacle_controls": list(onames),
              "obstacle_controls_file": ofile, "queries": queries, "hollow": []}
    query = None
    scene = Scene(root.get("name") or path.stem, robot, obstacles, space, (0, 0, 0), (0, 0, 0), None,
                  {"source": source, "planner": planner, "kautham": meta_k})
    if queries:
        start = controls_to_config(scene, queries[0]["init"])
        goal = controls_to_config(scene, queries[0]["goal"])
        query = Query(tuple(start), tuple(goal))
        scene = replace(scene, query=query)
        scene = _hollow_containers(scene, start)
    lo, hi = _scene_bounds(scene)
    return replace(scene, bounds_low=tuple(lo), bounds_high=tuple(hi))




# ---------------------------------------------------------------------------
# the family

@functools.lru_cache(maxsize=16)
def _load_cached(path: str, mtime: float, models_dir: str) -> Scene:
    return load(path, models_dir or None)


@register_family("kautham")
@dataclass(frozen=True)
class KauthamProblem:
    """A scene read from a Kautham problem file (every seed gives the same scene).

    The scene is read once per process and problem-file modification time.
    """

    problem: str = field(default="", metadata={"help": "path of the Kautham problem XML file"})
    models_dir: str = field(default="", metadata={"help": "folder the robot=/obstacle= paths resolve against "
                                                          "(default: the nearest ancestor holding models/)"})

    def sample(self, seed: int) -> Scene:
        if not self.problem:
            raise UserError("scene family 'kautham': set problem=<path of a Kautham problem XML>")
        p = Path(self.problem)
        if not p.is_file():
            raise UserError(f"{p}: problem file not found")
        scene = _load_cached(str(p.resolve()), p.stat().st_mtime, self.models_dir)
        meta = {**scene.meta, "family": "kautham", "params": asdict(self), "seed": int(seed)}
        return replace(scene, meta=meta)




def save(scene: Scene, path) -> Path:
    """Write `scene` as a Kautham problem file, with its models and controls beside it.

    Files: `path` (the problem), `models/<stem>/*.urdf|*.iv` and
    `controls/<stem>_*.cntr` in the problem's folder. `load(path)` reads
    back the same robot, obstacles (poses and shapes), space and query.
    Nothing is left behind if writing fails.
    """
    write_all(problem_files(scene, path))
    return Path(path)


def problem_files(scene: Scene, path) -> dict[Path, str]:
    """{file: text} of every file `save(scene, path)` writes (nothing is written)."""
    path = Path(path)
    stem = _safe_name(path.stem)
    rname = _safe_name(scene.robot.name)
    files: dict[str, str] = {}
    if (scene.meta.get("kautham") or {}).get("space", {}).get("kind") == "multi":
        robot_elem, robot_cntr, to_controls = multi_robot.export_robots(scene, stem, files)
    else:
        robot_elem, robot_cntr, how = _export_robot(scene, rname, stem, files)

        def to_controls(q):
            return _export_controls(scene, how, q)
    files[f"controls/{stem}_robot.cntr"] = robot_cntr

    obs_lines, obs_offsets, obs_ctrls, init_obs = [], [], [], []
    used = {rname}
    lo, hi = np.asarray(scene.bounds_low), np.asarray(scene.bounds_high)
    for ob in scene.obstacles:
        oname = _safe_name(ob.name)
        while oname in used:
            oname += "_"
        used.add(oname)
        files[f"models/{stem}/{oname}.iv"] = inventor.dumps(ob.geoms)
        files[f"models/{stem}/{oname}.urdf"] = urdf_writer.urdf_rigid(oname, f"{oname}.iv")
        lines = [f'  <Obstacle obstacle="{stem}/{oname}.urdf" scale="1.0">', f'    <KauthamName name="{ob.name}" />']
        if ob.movable:
            x, y, z = ob.pos
            lim = {"X": [min(lo[0], x), max(hi[0], x)], "Y": [min(lo[1], y), max(hi[1], y)], "Z": [z, z]}
            lines += _limits_xml(lim, "    ")
            lines.append(f"    <Home {_home_attrs([0.0, 0.0, z], IDENTITY)} />")
            x123 = quat_to_params(ob.quat)
            obs_offsets += [(f"{oname}/X", 0.5), (f"{oname}/Y", 0.5)]
            obs_offsets += [(f"{oname}/X{i + 1}", v) for i, v in enumerate(x123)]
            obs_ctrls += [(f"{oname}/x", [(f"{oname}/X", 1.0)]), (f"{oname}/y", [(f"{oname}/Y", 1.0)])]
            for v, (a, b) in ((x, lim["X"]), (y, lim["Y"])):
                init_obs.append((v - a) / (b - a) if b > a else 0.5)
        else:
            lines.append(f"    <Home {_home_attrs(ob.pos, ob.quat)} />")
        if not ob.active:
            lines.append('    <Collision enabled="false" />')
        lines.append("  </Obstacle>")
        obs_lines += lines
    if obs_ctrls:
        files[f"controls/{stem}_obstacles.cntr"] = _cntr_xml(obs_offsets, obs_ctrls)

    planner = scene.meta.get("planner") or {}
    pname = planner.get("name") or "omplRRTConnect"
    out = ['<?xml version="1.0"?>', f'<Problem name="{_xml_attr(scene.name)}">', *robot_elem, *obs_lines]
    ctrl_attrs = f'robot="controls/{stem}_robot.cntr"'
    if obs_ctrls:
        ctrl_attrs += f' obstacle="controls/{stem}_obstacles.cntr"'
    out.append(f"  <Controls {ctrl_attrs} />")
    out += ["  <Planner>", "    <Parameters>", f"      <Name>{_xml_text(pname)}</Name>"]
    if planner.get("synergy_tree"):  # the FOS planners' tree travels with the problem, beside its controls
        rel = f"controls/{stem}_synergy_tree.xml"
        try:
            files[rel] = Path(planner["synergy_tree"]).read_text()
        except (OSError, UnicodeDecodeError) as e:
            raise UserError(f"synergy tree {planner['synergy_tree']}: cannot be read: {e}") from None
        out.append(f'      <SynergyTree synergyTree="{rel}"/>')
    for k, v in (planner.get("parameters") or {}).items():
        out.append(f'      <Parameter name="{_xml_attr(k)}">{_xml_text(str(v))}</Parameter>')
    out.append("    </Parameters>")
    if scene.query is not None:
        out.append("    <Queries>")
        out.append("      <Query>")
        if init_obs:
            out.append(f"        <InitObs>{_fmt(init_obs)}</InitObs>")
        out.append(f"        <Init>{_fmt(to_controls(scene.query.start))}</Init>")
        out.append(f"        <Goal>{_fmt(to_controls(scene.query.goal))}</Goal>")
        out += ["      </Query>", "    </Queries>"]
    out += ["  </Planner>", "</Problem>"]
    files_abs = {path: "\n".join(out) + "\n"}
    for rel, text in files.items():
        files_abs[path.parent / rel] = text
    return files_abs


__all__ = ["KauthamProblem", "Mapping", "config_to_controls", "controls_to_config", "find_models_dir", "home_quat",
           "load", "params_to_quat", "problem_files", "quat_to_params", "robot_points", "robot_pose", "save", "write_all"]
