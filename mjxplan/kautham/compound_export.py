"""Exporting one moving-base part of a compound Kautham scene: a mobile manipulator (base then joints).

The part's arm (the compound robot's `<prefix>mount` subtree) becomes a URDF
whose planned joints carry the space's bounds; the `<Robot>` gets `<Limits>`
X, Y, Z (a fixed axis as min = max) and a `<Home>` at the origin (SE2: the
base's tilt as its rotation, which leaves world positions axis-aligned); the
controls move, in Kautham's order, the base (x, y[, z], then X3 for a planar
yaw or X1..X3 for a free-flyer; a fixed orientation sits in the X1..X3
offsets) and then each planned joint. Reading the files back gives the same
space (names, bounds), the same poses and so the same collision answers.
"""
from __future__ import annotations

import mujoco
import numpy as np

from ..errors import UserError
from ..formats import urdf_writer
from . import se3_base
from .controls import quat_to_params
from .writing import _home_attrs, _limits_xml, _mjcf_joint_links

_PLANAR = {"R2": "xy", "SE2": "xy", "R3": "xyz"}


def _strip(spec: mujoco.MjSpec, prefix: str) -> None:
    """Drop the compound robot's per-part prefix so the exported names are the robot's own."""
    for el in [*spec.bodies, *spec.joints]:
        if el.name.startswith(prefix):
            el.name = el.name[len(prefix):]
    top = spec.worldbody.first_body()
    if top.name == "mount":  # the holder itself: its name would clash with the holder made on reading back
        top.name = "mount_frame"


_COPY = "mjxplan_copy_"  # attaching with an empty prefix makes MuJoCo warn (and write MUJOCO_LOG.TXT)


def part_spec(mjcf: str, body: str) -> mujoco.MjSpec:
    """A spec holding a copy of the compound robot's subtree `body` (its frame at the world origin), names kept."""
    b = mujoco.MjSpec.from_string(mjcf).body(body)
    b.pos, b.quat = [0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0]
    new = mujoco.MjSpec()
    new.compiler.degree = False
    new.worldbody.add_frame().attach_body(b, _COPY, "")
    _strip(new, _COPY)
    return new


def _subtree(mjcf: str, body: str, prefix: str) -> str:
    """MJCF of the compound robot's subtree `body` at the world origin, the part's prefix dropped from its names."""
    new = part_spec(mjcf, body)
    _strip(new, prefix)
    return new.to_xml()


def export_mobile(scene, part: dict, body: str, prefix: str, rname: str, stem: str, files: dict,
                  lo, hi, joints) -> tuple[list[str], list, list, callable]:
    """(robot element lines, offsets, controls, part coordinates -> control values) of a mobile manipulator
    whose arm is the compound robot's body `body` and below."""
    base = part["base"]
    slides = part.get("slides", _PLANAR.get(base, ""))
    nb = len(part["coords"])
    names = [j[len(prefix):] if j.startswith(prefix) else j for j in joints]
    mjcf = _subtree(scene.robot.mjcf, body, prefix)
    limits = {j: (float(a), float(b)) for j, a, b in zip(names, lo[nb:], hi[nb:])}
    urdf, extra = urdf_writer.urdf_from_mjcf(mjcf, rname, limits, set(names))
    for k, v in extra.items():
        files[f"models/{stem}/{k}"] = v
    files[f"models/{stem}/{rname}.urdf"] = urdf
    link_of = _mjcf_joint_links(mjcf)

    cm = mujoco.MjModel.from_xml_string(scene.robot.mjcf)
    carrier = np.asarray(cm.body_pos[cm.body(prefix + "carrier").id], dtype=float)
    bq = np.asarray(cm.body_quat[cm.body(prefix + "mount").id], dtype=float)
    box = {a: (float(lo[i]), float(hi[i])) for i, a in enumerate(slides)}
    lim = {a.upper(): list(box.get(a, (carrier[k], carrier[k]))) for k, a in enumerate("xyz")}
    home = [v[0] if v[0] == v[1] else 0.0 for v in lim.values()]
    offsets = [(f"{rname}/{a}", 0.5) for a in "XYZ"]
    ctrls = [(f"{rname}/{a}", [(f"{rname}/{a.upper()}", 1.0)]) for a in slides]
    home_rot = [1.0, 0.0, 0.0, 0.0]
    yaw_map = None
    if base in ("R2", "R3"):  # a fixed orientation: the rotation parameters' offsets, no control moves them
        offsets += [(f"{rname}/X{i + 1}", float(v)) for i, v in enumerate(quat_to_params(bq))]
    elif base == "SE2":
        home_rot = bq.tolist()  # identity or a flip about x: positions stay axis-aligned
        sign = 1.0 if abs(bq[0]) > 0.5 else -1.0
        ylo, yhi = float(lo[len(slides)]), float(hi[len(slides)])
        p_lo, p_hi = sorted((sign * ylo / (2 * np.pi), sign * yhi / (2 * np.pi)))
        if p_lo < -1e-12 or p_hi > 1 + 1e-12:
            raise UserError(f"scene {scene.name!r}: the base yaw range [{ylo:g}, {yhi:g}] of {rname!r} is not "
                            "expressible from a Home at yaw 0 (Kautham's X3 in [0, 1]); cannot export it")
        width, mid = p_hi - p_lo, 0.5 * (p_lo + p_hi)
        offsets += [(f"{rname}/X1", 0.0), (f"{rname}/X2", 0.0), (f"{rname}/X3", mid)]
        ctrls.append((f"{rname}/yaw", [(f"{rname}/X3", width)]))
        yaw_map = (sign, mid, width)
    else:  # SE3: every rotation, Kautham's X1..X3 each driven by one control
        offsets += [(f"{rname}/X{i}", 0.5) for i in (1, 2, 3)]
        ctrls += [(f"{rname}/x{i}", [(f"{rname}/X{i}", 1.0)]) for i in (1, 2, 3)]
    ctrls += [(f"{rname}/{j}", [(f"{rname}/{link_of[j]}", 1.0)]) for j in names]
    elem = [f'  <Robot robot="{stem}/{rname}.urdf" scale="1.0">', *_limits_xml(lim, "    "),
            f"    <Home {_home_attrs(home, home_rot)} />", "  </Robot>"]

    def to_controls(qi) -> list[float]:
        qi = np.asarray(qi, dtype=float)
        out = [(v - box[a][0]) / (box[a][1] - box[a][0]) if box[a][1] > box[a][0] else 0.5
               for a, v in zip(slides, qi)]
        j = len(slides)
        if base == "SE2":
            sign, mid, width = yaw_map
            out.append((sign * qi[j] / (2 * np.pi) - mid) / width + 0.5 if width > 0 else 0.5)
        elif base == "SE3":
            out += [float(v) for v in quat_to_params(se3_base.euler_to_quat(*qi[j:j + 3]))]
        for name, v in zip(names, qi[nb:]):
            a, b = limits[name]
            out.append((v - a) / (b - a) if b > a else 0.5)
        return out

    return elem, offsets, ctrls, to_controls
