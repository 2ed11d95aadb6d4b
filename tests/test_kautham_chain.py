"""Kautham's KPIECEChainPlanner on the physics expert (kautham.ode_chain, dynamics.chain).

A tiny synthetic chain problem written by each test: a fixed base, two hinged links in the
horizontal plane, a tip link (Kautham's 4th body, whose position is the goal) and one
pushable cube in the second link's sweep.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

LINK = """  <link name="{name}">
    <collision><origin xyz="{ox} 0 0"/><geometry><box size="{sx} 0.1 0.1"/></geometry></collision>
    <inertial><mass value="{mass}"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial>
  </link>
"""
JOINT = """  <joint name="{name}" type="{kind}">
    <parent link="{parent}"/><child link="{child}"/><origin xyz="{x} 0 0"/><axis xyz="0 0 1"/>
    <limit effort="100" velocity="1" lower="{lo}" upper="{hi}"/>
  </joint>
"""
LIMITS = {"joint1": (-2.0, 2.0), "joint2": (-2.5, 2.5)}


def _urdf() -> str:
    links = [LINK.format(name="base_link", ox=0, sx=0.1, mass=5), LINK.format(name="link1", ox=0.5, sx=0.8, mass=0.2),
             LINK.format(name="link2", ox=0.5, sx=0.8, mass=0.2), LINK.format(name="tip", ox=0, sx=0.05, mass=0.01)]
    joints = [JOINT.format(name="joint1", kind="revolute", parent="base_link", child="link1", x=0, lo=-2, hi=2),
              JOINT.format(name="joint2", kind="revolute", parent="link1", child="link2", x=1, lo=-2.5, hi=2.5),
              JOINT.format(name="joint3", kind="fixed", parent="link2", child="tip", x=1, lo=0, hi=0)]
    return '<?xml version="1.0"?>\n<robot name="Arm">\n' + "".join(links) + "".join(joints) + "</robot>\n"


CUBE = """<?xml version="1.0"?>
<robot name="cube"><link name="base">
  <inertial><mass value="0.5"/><inertia ixx="0.003" ixy="0" ixz="0" iyy="0.003" iyz="0" izz="0.003"/></inertial>
  <collision><geometry><box size="0.2 0.2 0.2"/></geometry></collision>
</link></robot>
"""
CONTROLS = """<?xml version="1.0"?>
<ControlSet>
  <Offset><DOF name="Arm/link1" value="0.5"/><DOF name="Arm/link2" value="0.5"/></Offset>
  <Control name="link1" eigValue="1"><DOF name="Arm/link1" value="1"/></Control>
  <Control name="link2" eigValue="1"><DOF name="Arm/link2" value="1"/></Control>
</ControlSet>
"""
GOAL_Q = (0.6, 0.6)


def _c(q, joint):  # a joint value as Kautham's control value in [0, 1]
    lo, hi = LIMITS[joint]
    return (q - lo) / (hi - lo)


def write_problem(root: Path, **params) -> Path:
    models = root / "models"
    (models / "robots").mkdir(parents=True)
    (models / "obstacles").mkdir()
    (models / "robots" / "arm.urdf").write_text(_urdf())
    (models / "obstacles" / "cube.urdf").write_text(CUBE)
    prob = root / "chain"
    (prob / "controls").mkdir(parents=True)
    (prob / "controls" / "arm.cntr").write_text(CONTROLS)
    values = {"_Max Planning Time": 30, "Control Dimensions": 2, "Goal Bias": 0.05, "Max Contacts": 3,
              "Max Control Steps": 30, "Min Control Steps": 1, "Max Speed": 3, "PropagationStepSize": 0.02,
              "only final link position?": 1, "Constraint Force Mixing": 0.3, "Error Reduction Parameter": 0.5}
    values.update(params)
    ps = "\n".join(f'      <Parameter name="{k}">{v}</Parameter>' for k, v in values.items())
    init = f"{_c(0.0, 'joint1')} {_c(0.0, 'joint2')}"
    goal = f"{_c(GOAL_Q[0], 'joint1')} {_c(GOAL_Q[1], 'joint2')}"
    (prob / "arm_chain.xml").write_text(f"""<?xml version="1.0"?>
<Problem name="tiny_chain">
  <Robot robot="robots/arm.urdf" scale="1">
    <Limits name="X" min="-3" max="3"/><Limits name="Y" min="-3" max="3"/><Limits name="Z" min="0" max="1"/>
    <Home X="0" Y="0" Z="0.15" WX="0" WY="0" WZ="1" TH="0"/>
  </Robot>
  <Obstacle obstacle="obstacles/cube.urdf" scale="1"><Home X="1.6" Y="0.9" Z="0.1" WX="0" WY="0" WZ="1" TH="0"/></Obstacle>
  <Controls robot="controls/arm.cntr"/>
  <Planner>
    <Parameters>
      <Name>KPIECEChainPlanner</Name>
{ps}
    </Parameters>
    <Queries><Query><Init>{init}</Init><Goal>{goal}</Goal></Query></Queries>
  </Planner>
</Problem>
""")
    return prob / "arm_chain.xml"


def test_chain_reaches_the_final_link_goal_and_its_path_replays(tmp_path):
    from mjxplan.experts.control import verify_paths
    from mjxplan.kautham.solve import solve_problem

    p = solve_problem(write_problem(tmp_path), seed=3)
    r, cfg = p.result, p.control_config
    assert cfg.planner == "KPIECE1" and cfg.model == "physics" and cfg.params["driven"] == 2
    assert r.solved and r.status == "exact"
    prop = p._expert.prop
    world = prop.world
    assert [o.name for o in world.objects] == ["cube"] and world.model.nu == 2  # pushable cube, two servos
    # the final link (Kautham's 4th body) ends within Kautham's 0.05 of its place at the goal configuration
    assert prop.tip == "tip"
    goal_xy = world.link_xy(np.array(GOAL_Q), ["tip"])[0]
    assert np.linalg.norm(world.link_xy(r.states[-1], ["tip"])[0] - goal_xy) < 0.05
    np.testing.assert_allclose(r.path[0], [0.0, 0.0], atol=1e-9)
    # every state re-checked, controls within Max Speed, durations whole numbers of 0.02 s steps (1..30)
    assert prop.valid(r.states).all()
    assert np.all(np.abs(r.controls) <= 3.0 + 1e-9)
    steps = r.durations / 0.02
    assert np.allclose(steps, np.rint(steps)) and steps.min() >= 1 and steps.max() <= 30
    # re-simulating the controls reproduces every waypoint (and the cube's positions)
    assert verify_paths(p.scene, r.path[None], r.controls[None], r.durations[None], config=cfg, states=r.states[None])[0]
    # a wrong control breaks the replay: the check can fail
    bad = r.controls.copy()
    bad[0] = -bad[0] if np.any(bad[0]) else 1.0
    assert not verify_paths(p.scene, r.path[None], bad[None], r.durations[None], config=cfg, states=r.states[None])[0]


def test_cli_writes_joint_values_and_kautham_controls(tmp_path, capsys):
    from mjxplan.cli import main

    problem = write_problem(tmp_path)
    out, task = tmp_path / "out" / "path.json", tmp_path / "out" / "task.xml"
    assert main(["solve", str(problem), "--out", str(out), "--taskfile", str(task), "--seed", "1"]) == 0
    rec = json.loads(out.read_text())
    assert rec["planner"] == "KPIECE1" and rec["dof_names"] == ["joint1", "joint2"]
    wp, wc = np.array(rec["waypoints"]), np.array(rec["waypoint_controls"])
    assert len(rec["controls"]) == len(wp) - 1 == len(rec["durations"])
    # Kautham's controls of the joint values: q = low + c (high - low)
    for i, j in enumerate(("joint1", "joint2")):
        lo, hi = LIMITS[j]
        np.testing.assert_allclose(lo + wc[:, i] * (hi - lo), wp[:, i], atol=1e-9)
    confs = [c for c in task.read_text().split("<Conf>")[1:]]
    assert len(confs) == len(wp)
    np.testing.assert_allclose([float(v) for v in confs[-1].split("</Conf>")[0].split()][:2], wp[-1], atol=1e-6)


@pytest.mark.parametrize("param, value, words", [
    ("Control Dimensions", 3, "Control Dimensions 3"),
    ("Control Dimensions", 1.5, "whole number"),
    ("only final link position?", 2, "must be 0 or 1"),
    ("Max Control Steps", 0, "whole number of steps"),
    ("Max Speed", "fast", "is not a number"),
    ("Goal Bias", 1.5, "Goal Bias 1.5"),
])
def test_bad_chain_parameter_is_one_line_exit_2(tmp_path, capsys, param, value, words):
    from mjxplan.cli import main

    problem = write_problem(tmp_path, **{param: value})
    out = tmp_path / "path.json"
    assert main(["solve", str(problem), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and words in err, err
    assert not out.exists()


def test_every_link_goal_and_catalogue(tmp_path, capsys):
    from mjxplan.cli import main
    from mjxplan.kautham.ode_planners import ode_config, physics_scene
    from mjxplan.kautham.service import open_problem
    from mjxplan.experts.control import make_control_expert

    p = open_problem(write_problem(tmp_path, **{"only final link position?": 0}))
    cfg = ode_config(p.scene.meta["planner"])
    assert cfg.params["only_final_link"] is False and cfg.speed == 3.0 and cfg.max_duration == 30
    scene, start, goal = physics_scene(p.scene, cfg)
    assert scene.meta["physics"]["goal"] == "link:base_link,link1,link2,tip"
    expert = make_control_expert(scene, cfg)
    g = expert.make_goal(goal)
    xg = expert.prop.state_from_config(goal)
    assert g.distance(xg[None])[0] < 1e-9
    x = xg.copy()
    x[1] += 0.1  # only the second joint moved: link2's frame stays, the tip moves
    assert g.distance(x[None])[0] > 0.05
    assert main(["solve", "--list-planners"]) == 0
    listed = capsys.readouterr().out
    line = next(ln for ln in listed.splitlines() if ln.startswith("KPIECEChainPlanner"))
    assert "physics KPIECE1" in line
    assert "only final link position?" in listed.split(line)[1].split("\n")[1]  # its honours line


SHARED = Path(__file__).resolve().parents[1].parent / "shared"


@pytest.mark.skipif(not (SHARED / "kautham-more").is_dir(), reason="../shared is absent")
def test_chain_planner_on_a_planar_robot_is_one_line_exit_2(tmp_path, capsys):
    import re
    import shutil

    from mjxplan.cli import main

    shutil.copytree(SHARED / "kautham-more" / "demos", tmp_path / "demos")
    problem = tmp_path / "demos" / "OMPL_ode_demos" / "Car" / "k-PMPCar.xml"
    problem.write_text(re.sub(r"<Name>\w+</Name>", "<Name>KPIECEChainPlanner</Name>", problem.read_text(), count=1))
    out = tmp_path / "path.json"
    assert main(["solve", str(problem), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "fixed-base jointed robot" in err
    assert not out.exists()


# -- Kautham's demo (demos/OMPL_ode_demos/Chain/k-PMPChain.xml), rebuilt from its numbers -------------------
def _demo_urdf() -> str:
    """PlanerChain1.urdf's geometry, joints and masses (inertias: Kautham's 1 kg m^2 placeholders)."""
    inertia = '<inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/>'
    links = [("base_link", '<box size="0.05 0.04 0.05"/>', "0 0 0", "0 0 0", 20),
             ("link1", '<cylinder length="0.2" radius="0.02"/>', "0 0 0.09", "0 0 0", 0.1),
             ("link2", '<cylinder length="0.2" radius="0.02"/>', "0 0 0.09", "0 0 0", 0.1),
             ("gripper", '<box size="0.015 0.06 0.015"/>', "0 0 0", "0 0 1.57", 0.005),
             ("finger1", '<box size="0.01 0.01 0.032"/>', "0 0 0", "0 0 0", 0.01),
             ("finger2", '<box size="0.01 0.01 0.032"/>', "0 0 0", "0 0 0", 0.01)]
    joints = [("joint1", "base_link", "link1", "0 0 0.02", 1.55), ("joint2", "link1", "link2", "0 0 0.2", 2.10),
              ("joint3", "link2", "gripper", "0 0 0.2", 0.01), ("joint4", "gripper", "finger1", ".025 0 0.022", 0.0005),
              ("joint5", "gripper", "finger2", "-0.023 0 0.022", 0.0005)]
    out = ['<?xml version="1.0"?>\n<robot name="Chain">']
    for name, geom, xyz, rpy, mass in links:
        out.append(f'<link name="{name}"><collision><origin rpy="{rpy}" xyz="{xyz}"/><geometry>{geom}</geometry>'
                   f'</collision><inertial><mass value="{mass}"/>{inertia}</inertial></link>')
    for name, parent, child, xyz, lim in joints:
        out.append(f'<joint name="{name}" type="revolute"><parent link="{parent}"/><child link="{child}"/>'
                   f'<origin xyz="{xyz}"/><axis xyz="0 1 0"/><limit effort="300" velocity="0.1" lower="{-lim}" '
                   f'upper="{lim}"/><dynamics damping="50" friction="1"/></joint>')
    return "\n".join(out) + "\n</robot>\n"


def write_demo(root: Path) -> Path:
    models = root / "demos" / "models"
    (models / "robots" / "OpenDERobots").mkdir(parents=True)
    (models / "obstacles").mkdir()
    (models / "robots" / "OpenDERobots" / "PlanerChain1.urdf").write_text(_demo_urdf())
    obstacles = [("box1", 0.2, "0.007 0.007 0.015", "-2.3 -3.2 0.7", "0 0 1 0.3"),
                 ("box2", 0.4, "0.007 0.007 0.015", "-1.1 -3.1 0.7", "1 0 0 0"),
                 ("box3", 0.4, "0.007 0.007 0.015", "1.3 -4.1 0.7", "0 0 1 0"),
                 ("redCube1", 0.5, "0.5 0.5 0.47", "2.0 -4.0 0.5", "1 0 0 0"),
                 ("redCube2", 0.5, "0.5 0.5 0.47", "-2.0 -4.0 0.5", "1 0 0 0"),
                 ("redCube3", 0.5, "0.5 0.5 0.5", "-1.5 -0.5 0.5", "1 0 0 0")]
    xml = []
    for name, mass, size, pos, rot in obstacles:
        (models / "obstacles" / f"{name}.urdf").write_text(
            f'<?xml version="1.0"?>\n<robot name="{name.lower()}"><link name="base"><inertial><mass value="{mass}"/>'
            '<inertia ixx="0.000683333" ixy="0" ixz="0" iyy="0.000683333" iyz="0" izz="0.000683333"/></inertial>'
            f'<collision><geometry><box size="{size}"/></geometry></collision></link></robot>\n')
        x, y, z = pos.split()
        wx, wy, wz, th = rot.split()
        xml.append(f'<Obstacle obstacle="obstacles/{name}.urdf" scale="1"><Home X="{x}" Y="{y}" Z="{z}" WX="{wx}" '
                   f'WY="{wy}" WZ="{wz}" TH="{th}"/></Obstacle>')
    prob = root / "demos" / "OMPL_ode_demos" / "Chain"
    (prob / "controls").mkdir(parents=True)
    dofs = ("link1", "link2", "gripper")
    (prob / "controls" / "chain.cntr").write_text(
        '<?xml version="1.0"?>\n<ControlSet><Offset>' + "".join(f'<DOF name="Chain/{d}" value="0.5"/>' for d in dofs)
        + "</Offset>" + "".join(f'<Control name="{d}" eigValue="1"><DOF name="Chain/{d}" value="1"/></Control>'
                                for d in dofs) + "</ControlSet>\n")
    params = {"_Max Planning Time": 90, "_Speed Factor": 4, "Constraint Force Mixing": 0.3000000119,
              "Control Dimensions": 2, "Error Reduction Parameter": 0.5, "Goal Bias": 0.05, "Max Contacts": 3,
              "Max Control Steps": 30, "Max Speed": 10, "Min Control Steps": 1, "PropagationStepSize": 0.02,
              "only final link position?": 1}
    ps = "".join(f'<Parameter name="{k}">{v}</Parameter>' for k, v in params.items())
    (prob / "k-PMPChain.xml").write_text(f"""<?xml version="1.0"?>
<Problem name="k-PMPChain">
<Robot robot="robots/OpenDERobots/PlanerChain1.urdf" scale="11">
<Limits name="X" min="-5.0" max="5.0"/><Limits name="Y" min="-5.0" max="5.0"/><Limits name="Z" min="-0.0" max="5.0"/>
<Home X="0.0" Y="0.0" Z="0.5" WX="1.0" WY="0.0" WZ="0.0" TH="1.5707963268"/>
</Robot>
{"".join(xml)}
<Controls robot="controls/chain.cntr"/>
<Planner><Parameters><Name>KPIECEChainPlanner</Name>{ps}</Parameters>
<Queries><Query><Init>0.5 0.5 0.5</Init><Goal>0.513 0.194 0.134</Goal></Query></Queries></Planner>
</Problem>
""")
    return prob / "k-PMPChain.xml"


@pytest.mark.slow
def test_kautham_chain_demo_solves_within_its_90_s(tmp_path):
    from mjxplan.experts.control import verify_paths
    from mjxplan.kautham.solve import solve_problem

    p = solve_problem(write_demo(tmp_path), seed=0)
    r, cfg = p.result, p.control_config
    assert (cfg.time_limit, cfg.speed, cfg.propagation_step, cfg.max_duration) == (90.0, 10.0, 0.02, 30)
    assert r.solved and r.time < 90.0
    world = p._expert.prop.world
    assert len(world.objects) == 6 and world.model.nu == 2  # every obstacle pushable, joints 1 and 2 driven
    goal_tip = world.link_xy(np.array(p._query[1]), ["gripper"])[0]
    assert np.linalg.norm(world.link_xy(r.states[-1], ["gripper"])[0] - goal_tip) < 0.05
    assert verify_paths(p.scene, r.path[None], r.controls[None], r.durations[None], config=cfg, states=r.states[None])[0]


def test_joint_servos_track_their_commanded_speed(tmp_path):
    """From rest, a driven joint reaches its commanded speed within a few steps and never runs far past it
    (a servo gain far above the link's inertia / timestep would make it overshoot several times over: with
    the SE2 base's fixed kv=200 this test fails)."""
    from mjxplan.experts.control import make_propagator
    from mjxplan.kautham.ode_planners import ode_config, physics_scene
    from mjxplan.kautham.service import open_problem

    p = open_problem(write_problem(tmp_path))
    cfg = ode_config(p.scene.meta["planner"])
    scene, start, _ = physics_scene(p.scene, cfg)
    prop = make_propagator(scene, cfg)
    w = prop.world
    x, u = prop.state_from_config(start), np.array([[2.0, -1.0]])
    speeds, moved = [], []
    for _ in range(15):
        nxt, ok = prop.step(x[None], u)
        assert ok[0]
        moved.append(np.abs(nxt[0, :2] - x[:2]))
        x = nxt[0]
        speeds.append(x[w.nq:w.nq + 2])
    speeds, moved = np.array(speeds), np.array(moved)
    np.testing.assert_allclose(speeds[-1], [2.0, -1.0], rtol=0.1)
    # no step moves the joint much faster than commanded (joint 2 also feels joint 1's acceleration)
    assert np.all(moved[:, 0] <= 1.5 * 2.0 * 0.02) and np.all(moved[:, 1] <= 2.5 * 1.0 * 0.02)
