"""Kautham problems with several robots, or a mobile base carrying an arm: one compound space.

Kautham's controls file maps one control vector onto every robot's DOFs
(`<DOF name="robot/X">`, `robot/joint`); the planner samples that joint
space of all robots at once. Here every robot becomes a part of one
articulated MJCF robot under a fixed root body:

* a fixed-base arm: its model at its Home pose, planned joints as in the
  single-robot case (others frozen at the controls' offsets);
* a rigid robot whose base moves (R2, R3, SE2): a carrier body with slide
  joints along world x, y[, z] and, for SE2, a hinge about world z, holding
  the robot's geoms in its fixed orientation;
* a free-flying (SE3) base: slides along the world axes its controls move,
  then hinges yaw, pitch, roll (world orientation of the robot's frame,
  `se3_base`), holding the robot;
* a mobile manipulator (an R2/SE2/R3/SE3 base whose controls also move
  joints): the carrier with the arm's model on it, base coordinates first,
  then the planned joints.

The planning space is Rn over all parts in Kautham's robot order (per robot:
x, y[, z][, yaw] - or, for SE3, the moved axes of x y z then yaw pitch
roll - then its planned joints; a planar yaw is bounded by what the controls
reach, so it needs no wrapping). Robot-robot contacts are checked with
robot-obstacle ones (the compound robot has self-collision on: links of two
robots are always checked, links of one robot by Kautham's rule, see
`collision.link_rule`).

`scene.meta["kautham"]["robots"]` holds every robot's control mapping and
`["space"] = {"kind": "multi", "parts": [...]}` how each maps into the
configuration; `controls_to_config` / `config_to_controls` / the taskfile
`<Conf>` (per robot: x y z qx qy qz qw when its base moves, then one value per
non-root link, Kautham's order) use it.
"""
from __future__ import annotations

import mujoco
import numpy as np

from ..errors import UserError
from ..rotations import qconj, qmul
from ..scene import Robot
from ..spaces import Space, quat_xyzw_to_wxyz
from . import compound_export, se3_base
from .controls import Mapping
from .reading import _compiled, _fixed_joint_values
from .writing import _cntr_xml, _export_controls, _export_robot, _safe_name
from ..collision import link_rule
from ..formats import models
from ..formats.inventor import axis_angle_quat

_SLIDES = {"R2": "xy", "SE2": "xy", "R3": "xyz"}


def _safe(name: str) -> str:
    import re

    return re.sub(r"[^A-Za-z0-9_]+", "_", name).strip("_") or "robot"


def part_info(m, info: dict, dofs: list[str], source: str) -> dict:
    """How one robot's parameters become configuration coordinates (JSON-ready)."""
    kind = info["kind"]
    base = info.get("base", kind if kind != "joints" else None)
    joints = list(info.get("joints", [])) if kind in ("joints", "mobile") else []
    extra = {}
    if base == "SE3":
        extra["slides"] = se3_base.slides(m)
        names = list(extra["slides"]) + list(se3_base.ROT_NAMES)
    else:
        names = list(_SLIDES.get(base, "")) + (["yaw"] if base == "SE2" else [])
    return {"base": base, "joints": joints, "coords": names, "yaw_sign": info.get("yaw_sign", 1.0),
            "yaw_offset": info.get("yaw_offset", 0.0), "tilt": info.get("tilt", [1.0, 0.0, 0.0, 0.0]),
            "dofs": dofs, **extra}


def _slides(part: dict) -> str:
    """World axes a moving base slides along (an SE3 base: only those its controls move)."""
    return part.get("slides", _SLIDES.get(part["base"], ""))


def build(bodies, maps, infos, roots, cache, source: str, models) -> tuple[Robot, Space, dict]:
    """(compound Robot, Rn space, space info) for robots `bodies` with mappings `maps` / `infos`."""

    spec = mujoco.MjSpec()
    spec.compiler.degree = False
    top = spec.worldbody.add_body(name="robots")
    planned, low, high, names, parts, groups = [], [], [], [], [], []
    J = mujoco.mjtJoint
    for b, d, info in zip(bodies, maps, infos):
        m = Mapping(d)
        part = part_info(m, info, b.dofs, source)
        prefix = _safe(b.name) + "_"
        p = m.o.clip(0, 1)
        pos, quat, _ = m.pose(p)
        lo_p, hi_p = m.param_range()
        link_to_joint = {j.link: j.name for j in b.joints}
        fixed = _fixed_joint_values(b, m, p)
        arm = [link_to_joint[link] for link in part["joints"]]
        if part["base"] is None:  # a fixed-base arm
            rob = models.robot_from_urdf(b.model_path, "fixed", arm, base_pos=pos, base_quat=quat, name=b.name,
                                         scale=b.scale, roots=list(roots),
                                         joint_values={k: v for k, v in fixed.items() if k not in arm})
            holder = top.add_body(name=prefix + "mount", pos=list(pos), quat=list(quat))
        else:
            box_lo, box_hi = m.position_box()
            z0 = box_lo[2] if part["base"] in ("R2", "SE2") else 0.0
            still = [0.0 if a in _slides(part) else float(box_lo[i]) for i, a in enumerate("xyz")]
            carrier = top.add_body(name=prefix + "carrier", pos=still if part["base"] == "SE3" else [0.0, 0.0, float(z0)])
            for a in _slides(part):
                ax = np.eye(3)["xyz".index(a)]
                carrier.add_joint(name=prefix + a, type=J.mjJNT_SLIDE, axis=ax.tolist(), limited=False)
                i = "xyz".index(a)
                planned.append(prefix + a)
                low.append(float(box_lo[i]))
                high.append(float(box_hi[i]))
            bq = part["tilt"] if part["base"] == "SE2" else quat.tolist()
            if part["base"] == "SE2":
                carrier.add_joint(name=prefix + "yaw", type=J.mjJNT_HINGE, axis=[0, 0, 1], limited=False)
                planned.append(prefix + "yaw")
                ylo = part["yaw_offset"] + part["yaw_sign"] * 2 * np.pi * lo_p[5]
                yhi = part["yaw_offset"] + part["yaw_sign"] * 2 * np.pi * hi_p[5]
                low.append(float(min(ylo, yhi)))
                high.append(float(max(ylo, yhi)))
            if part["base"] == "SE3":  # world orientation: hinges about z, then the new y, then the new x
                bq = [1.0, 0.0, 0.0, 0.0]
                for rn, axis, rlo, rhi in zip(se3_base.ROT_NAMES, se3_base.ROT_AXES, se3_base.ROT_LOW,
                                              se3_base.ROT_HIGH):
                    carrier.add_joint(name=prefix + rn, type=J.mjJNT_HINGE, axis=list(axis), limited=False)
                    planned.append(prefix + rn)
                    low.append(float(rlo))
                    high.append(float(rhi))
            holder = carrier.add_body(name=prefix + "mount", quat=list(bq))
            if arm:
                rob = models.robot_from_urdf(b.model_path, "fixed", arm, name=b.name, scale=b.scale,
                                             roots=list(roots),
                                             joint_values={k: v for k, v in fixed.items() if k not in arm})
            else:
                model = _compiled(cache, b.model_path, tuple(roots), b.scale, tuple(sorted(fixed.items())))
                rob = Robot(b.name, geoms=model.geoms)
        names += [f"{b.name}/{c}" for c in part["coords"]]
        if rob.mjcf is not None:
            child = mujoco.MjSpec.from_string(rob.mjcf)
            groups += link_rule.take(child, prefix) or []  # Kautham's link rule holds within each robot
            first = child.worldbody.first_body()
            holder.add_frame().attach_body(first, prefix, "")
            for jn in arm:
                planned.append(prefix + jn)
            idx = [b.dofs.index(link) for link in part["joints"]]
            jl = m.jl[[i - 6 for i in idx]]
            low += list(jl[:, 0] + lo_p[idx] * (jl[:, 1] - jl[:, 0]))
            high += list(jl[:, 0] + hi_p[idx] * (jl[:, 1] - jl[:, 0]))
            names += [f"{b.name}/{jn}" for jn in arm]
        else:
            from ..collision.compile import _add_geom

            for i, g in enumerate(rob.geoms):
                _add_geom(spec, holder, g, 1, 1, 0.0, name=f"{prefix}g{i}")
        parts.append(part)
    for gm in spec.geoms:  # compile_scene sets the collision bits; mass is irrelevant to planning
        gm.contype, gm.conaffinity = 1, 1
    link_rule.record(spec, groups)  # links of two robots are always checked, as in Kautham
    try:
        spec.compile()
        mjcf = spec.to_xml()
    except Exception as e:  # noqa: BLE001  (MuJoCo raises plain Exceptions)
        raise UserError(f"{source}: the robots do not compile together: {str(e).splitlines()[0]}") from None
    lo = np.minimum(low, high)
    robot = Robot("+".join(b.name for b in bodies), mjcf=mjcf, mobile="fixed", joints=tuple(planned),
                  self_collision=True)
    space = Space("Rn", tuple(lo), tuple(np.maximum(low, high)), tuple(names))
    return robot, space, {"kind": "multi", "parts": parts}


# ---------------------------------------------------------------------------
# controls <-> configuration

def _maps(k: dict):

    return [Mapping(d) for d in k["robots"]]


def _yaw_of(quat, part) -> float:
    rz = qmul(quat, qconj(part["tilt"]))
    return float(2 * np.arctan2(rz[3], rz[0]))


def part_config(part: dict, m, p) -> list[float]:
    pos, quat, joints = m.pose(p)
    out = [float(pos["xyz".index(a)]) for a in (_slides(part) if part["base"] else "")]
    if part["base"] == "SE2":
        out.append(float(part["yaw_offset"] + part["yaw_sign"] * 2 * np.pi * p[5]))
    elif part["base"] == "SE3":
        out += [float(v) for v in se3_base.quat_to_euler(quat)]
    out += [float(joints[part["dofs"].index(link) - 6]) for link in part["joints"]]
    return out


def controls_to_config(k: dict, c) -> np.ndarray:
    c = np.asarray(c, dtype=float).reshape(-1)
    ms = _maps(k)
    if len(c) != ms[0].ncontrols:
        raise UserError(f"{len(c)} controls given, the robots have {ms[0].ncontrols}")
    q = []
    for part, m in zip(k["space"]["parts"], ms):
        q += part_config(part, m, m.params(c))
    return np.array(q)


def _split(k: dict, q) -> list[np.ndarray]:
    out, i = [], 0
    for part in k["space"]["parts"]:
        n = len(part["coords"]) + len(part["joints"])
        out.append(np.asarray(q[i:i + n], dtype=float))
        i += n
    return out


def config_to_controls(k: dict, q) -> np.ndarray:
    """Least squares over every robot's driven parameters (one control vector moves them all)."""
    ms = _maps(k)
    rows_K, rhs = [], []
    for part, m, qi in zip(k["space"]["parts"], ms, _split(k, q)):
        target = np.array(m.o, dtype=float)
        rows = np.zeros(len(target), dtype=bool)
        drv = m.driven()
        j = 0
        if part["base"] is not None:
            w = m.position_box()[0].copy()
            for a in _slides(part):
                w["xyz".index(a)] = qi[j]
                j += 1
            local = m.R.T @ (w - m.h)
            ok = m.span != 0
            target[:3][ok] = (local[ok] - m.hl_min[ok]) / m.span[ok]
            rows[:3] = drv[:3]
            if part["base"] == "SE2":
                target[5] = part["yaw_sign"] * (qi[j] - part["yaw_offset"]) / (2 * np.pi)
                rows[5] = drv[5]
                j += 1
            elif part["base"] == "SE3":
                target[3:6] = se3_base.rotation_params(m, qi[j:j + 3])
                rows[3:6] = drv[3:6]
                j += 3
        for link in part["joints"]:
            i = part["dofs"].index(link)
            lo, hi = m.jl[i - 6]
            target[i] = (qi[j] - lo) / (hi - lo)
            rows[i] = True
            j += 1
        rows_K.append(m.K[rows])
        rhs.append(target[rows] - m.o[rows])
    A, b = np.concatenate(rows_K), np.concatenate(rhs)
    if not len(A):
        return np.full(ms[0].ncontrols, 0.5)
    sol, *_ = np.linalg.lstsq(A, b, rcond=None)
    return sol + 0.5


# ---------------------------------------------------------------------------
# taskfile <Conf>: per robot, base pose (x y z qx qy qz qw) when it moves, then every non-root link

def _part_pose(part, m, qi):
    """World pose (pos, quat wxyz) and all joint values of one robot at its coordinates qi."""
    pos, quat, joints = m.pose(m.o.clip(0, 1))
    pos = pos.copy()
    j = 0
    if part["base"] is not None:
        for a in _slides(part):
            pos["xyz".index(a)] = qi[j]
            j += 1
        if part["base"] == "SE2":
            quat = qmul(axis_angle_quat([0, 0, 1], qi[j]), part["tilt"])
            j += 1
        elif part["base"] == "SE3":
            quat = se3_base.euler_to_quat(*qi[j:j + 3])
            j += 3
    joints = joints.copy()
    for link in part["joints"]:
        joints[part["dofs"].index(link) - 6] = qi[j]
        j += 1
    return pos, quat, joints


def conf_length(k: dict) -> int:
    return sum((7 if p["base"] is not None else 0) + len(p["dofs"]) - 6 for p in k["space"]["parts"])


def config_to_conf(k: dict, q) -> np.ndarray:
    out = []
    for part, m, qi in zip(k["space"]["parts"], _maps(k), _split(k, q)):
        pos, quat, joints = _part_pose(part, m, qi)
        if part["base"] is not None:
            out += [*pos, quat[1], quat[2], quat[3], quat[0]]
        out += list(joints)
    return np.array(out, dtype=float)


def conf_to_config(k: dict, c) -> np.ndarray:
    c = np.asarray(c, dtype=float)
    q, i = [], 0
    for part in k["space"]["parts"]:
        nj = len(part["dofs"]) - 6
        if part["base"] is not None:
            pos, xyzw = c[i:i + 3], c[i + 3:i + 7]
            q += [float(pos["xyz".index(a)]) for a in _slides(part)]
            quat = quat_xyzw_to_wxyz(xyzw) / np.linalg.norm(xyzw)
            if part["base"] == "SE2":
                q.append(_yaw_of(quat, part))
            elif part["base"] == "SE3":
                q += [float(v) for v in se3_base.quat_to_euler(quat)]
            i += 7
        joints = c[i:i + nj]
        q += [float(joints[part["dofs"].index(link) - 6]) for link in part["joints"]]
        i += nj
    return np.array(q)


# ---------------------------------------------------------------------------
# export: one <Robot> per part, one controls file moving every coordinate on its own

def export_robots(scene, stem: str, files: dict):
    """(robot element lines, controls file text, q -> controls) for a compound Kautham scene."""
    from dataclasses import replace as _replace

    k = scene.meta["kautham"]
    parts, ms = k["space"]["parts"], _maps(k)
    elems, offsets, ctrls, exporters = [], [], [], []
    sp = scene.space
    lo_all, hi_all = np.asarray(sp.low), np.asarray(sp.high)
    i0 = 0
    for d, part, m in zip(k["robots"], parts, ms):
        rname = _safe_name(d["name"])
        prefix = _safe(d["name"]) + "_"
        n = len(part["coords"]) + len(part["joints"])
        lo, hi = lo_all[i0:i0 + n], hi_all[i0:i0 + n]
        sl = slice(i0, i0 + n)
        i0 += n
        if part["base"] is not None and part["joints"]:  # a mobile manipulator: base pose, then joints
            top = _arm_top(scene.robot.mjcf, prefix + "mount")
            elem, offs, cs, fn = compound_export.export_mobile(scene, part, top, prefix, rname, stem, files, lo, hi,
                                                              scene.robot.joints[sl][len(part["coords"]):])
            elems += elem
            offsets += offs
            ctrls += cs
            exporters.append((sl, fn))
            continue
        conv = None
        if part["base"] is None:
            sub = compound_export.part_spec(scene.robot.mjcf, prefix + "mount")
            pos, quat, _ = m.pose(m.o.clip(0, 1))
            joints = tuple(scene.robot.joints[sl])
            rob = Robot(d["name"], mjcf=sub.to_xml(), mobile="fixed", joints=joints, base_pos=tuple(pos),
                        base_quat=tuple(quat))
            space = Space("Rn", tuple(lo), tuple(hi), joints)
        else:
            cm = mujoco.MjModel.from_xml_string(scene.robot.mjcf)
            bid = cm.body(prefix + "mount").id
            from ..formats.models import model_geoms

            data = mujoco.MjData(cm)
            mujoco.mj_kinematics(cm, data)
            # geoms in the base body's frame at qpos 0 (carrier at the origin + its height)
            R0, p0 = data.xmat[bid].reshape(3, 3), data.xpos[bid]
            gs = [g for gid, g in zip(range(cm.ngeom), model_geoms(cm, data, scene.name)) if cm.geom_bodyid[gid] == bid]
            from ..formats.inventor import geom_from_affine, rigid

            T = np.linalg.inv(rigid(p0, _mat_quat(R0)))
            geoms = [_replace(g, vertices=(np.asarray(g.vertices) - p0) @ R0) if g.kind == "mesh"
                     else geom_from_affine(g.kind, g.size, T @ rigid(g.pos, g.quat), rgba=g.rgba) for g in gs]
            bq = cm.body_quat[bid]
            z0 = float(cm.body_pos[cm.body(prefix + "carrier").id][2])
            rob = Robot(d["name"], geoms=tuple(geoms), mobile=part["base"], base_pos=(0.0, 0.0, z0),
                        base_quat=tuple(bq))
            if part["base"] == "SE3":  # planned as slides + yaw pitch roll, exported as Kautham's SE3
                carrier = cm.body_pos[cm.body(prefix + "carrier").id]
                sl_ax = _slides(part)
                box = [(lo[sl_ax.index(a)], hi[sl_ax.index(a)]) if a in sl_ax else (carrier[i], carrier[i])
                       for i, a in enumerate("xyz")]
                space = Space("SE3", tuple(b[0] for b in box), tuple(b[1] for b in box))

                def conv(qi, sl_ax=sl_ax, box=box):
                    pos = [qi[sl_ax.index(a)] if a in sl_ax else box[i][0] for i, a in enumerate("xyz")]
                    w, x, y, z = se3_base.euler_to_quat(*qi[len(sl_ax):len(sl_ax) + 3])
                    return np.array([*pos, x, y, z, w])
            else:
                npos = len(_SLIDES[part["base"]])
                space = Space("SE2" if part["base"] == "SE2" else "Rn", tuple(lo[:npos]), tuple(hi[:npos]))
        tmp = _replace(scene, robot=rob, space=space, query=None, meta={})
        elem, cntr, how = _export_robot(tmp, rname, stem, files)
        elems += elem
        root = models.safe_parse_xml(text=cntr, what="controls")
        offsets += [(el.get("name"), float(el.get("value"))) for el in root.find("Offset")]
        ctrls += [(c.get("name"), [(el.get("name"), float(el.get("value"))) for el in c]) for c in root.findall("Control")]
        exporters.append((sl, lambda qi, tmp=tmp, how=how, conv=conv: _export_controls(
            tmp, how, conv(qi) if conv is not None else qi)))

    def to_controls(q):
        q = np.asarray(q, dtype=float)
        return [v for sl, fn in exporters for v in fn(q[sl])]

    return elems, _cntr_xml(offsets, ctrls), to_controls


def _arm_top(mjcf: str, mount: str) -> str:
    """The arm's own root body when the holder `mount` only carries it (at identity), else the holder."""
    m = mujoco.MjModel.from_xml_string(mjcf)
    h = m.body(mount).id
    kids = [b for b in range(m.nbody) if m.body_parentid[b] == h and b != h]
    if (len(kids) == 1 and not np.any(m.geom_bodyid == h) and np.allclose(m.body_pos[kids[0]], 0)
            and np.allclose(m.body_quat[kids[0]], [1, 0, 0, 0])):
        return m.body(kids[0]).name
    return mount


def _mat_quat(R):
    from ..formats.inventor import mat_to_quat

    return mat_to_quat(R)
