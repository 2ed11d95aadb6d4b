"""Kautham's F16 plane (omplcRRTf16 / omplcSSTf16): the SE3 model (dynamics/plane.py), RRTB and SST over
it (experts/kinobatch.py, experts/kinose3.py, experts/kinotree.py) and the Kautham mapping (kautham/planners.py)."""
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from mjxplan.collision.checker import Checker
from mjxplan.dynamics.kinematic import PropagationSettings, Propagator
from mjxplan.dynamics.plane import F16Plane, PlanePropagator, se3_distance
from mjxplan.errors import UserError
from mjxplan.experts import kinobatch
from mjxplan.experts.control import ControlExpertConfig, make_control_expert, verify_paths
from mjxplan.experts.kinose3 import SE3NearestIndex
from mjxplan.scene import Obstacle, Robot, Scene, box
from mjxplan.spaces import Space


def quats(rng, n):
    q = rng.normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def states(rng, n, lo=-3.0, hi=3.0):
    return np.column_stack([rng.uniform(lo, hi, (n, 3)), quats(rng, n)])


# -- the model ----------------------------------------------------------------------------
def test_straight_flight_advances_along_the_nose():
    m = F16Plane(length=5.0, speed=10.0, steer=0.6)
    rng = np.random.default_rng(0)
    x0 = states(rng, 6)
    out = m.flow(x0, np.tile([4.0, 0.0, 0.0, 0.0], (6, 1)), [0.5, 2.0])
    nose = Rotation.from_quat(x0[:, 3:]).apply([1.0, 0.0, 0.0])  # scipy: (x, y, z, w), as the state
    assert np.allclose(out[1, :, :3], x0[:, :3] + 8.0 * nose, atol=1e-12)
    assert np.allclose(out[0, :, :3], x0[:, :3] + 2.0 * nose, atol=1e-12)
    assert np.allclose(np.abs(np.sum(out[:, :, 3:] * x0[:, 3:], axis=-1)), 1.0, atol=1e-12)  # no turn


def test_a_constant_rate_turn_returns_the_expected_pose():
    m = F16Plane(length=5.0, speed=10.0, steer=0.6)
    x0 = np.array([[1.0, 2.0, 3.0, 0.0, 0.0, 0.0, 1.0]])
    u = np.array([[10.0, 0.0, 0.0, 0.3]])  # yaw: rate v tan(0.3) / L about z
    w = 10.0 * np.tan(0.3) / 5.0
    period, r = 2 * np.pi / w, 10.0 / w
    half, full, quarter = m.flow(x0, u, [period / 2, period, period / 4])[:, 0]
    assert np.allclose(half[:3], [1.0, 2.0 + 2 * r, 3.0], atol=1e-9)  # the far side of the circle
    assert np.allclose(np.abs(half[3:]), [0, 0, 1, 0], atol=1e-12)  # nose reversed
    assert se3_distance(full, x0[0]) < 1e-7  # the whole circle (q or -q)
    assert np.allclose(quarter[:3], [1.0 + r, 2.0 + r, 3.0], atol=1e-9)
    pitch = m.flow(x0, np.array([[10.0, 0.0, 0.3, 0.0]]), [period / 4])[0, 0]  # about y: the nose goes down
    assert np.allclose(pitch[:3], [1.0 + r, 2.0, 3.0 - r], atol=1e-9)


def test_rates_compose_as_kautham_and_the_flow_is_its_euler_limit():
    m = F16Plane(length=2.0, speed=3.0, steer=0.5)
    rng = np.random.default_rng(1)
    u = np.column_stack([rng.uniform(0, 3, 5), rng.uniform(-0.5, 0.5, (5, 3))])
    rates = u[:, :1] * np.tan(u[:, 1:]) / 2.0
    rot = Rotation.from_rotvec(rates * [1, 0, 0]) * Rotation.from_rotvec(rates * [0, 1, 0]) * \
        Rotation.from_rotvec(rates * [0, 0, 1])  # Rx Ry Rz of one second's rates
    assert np.allclose(m.omega(u), rot.as_rotvec(), atol=1e-12)
    # Kautham's EulerIntegrator with KinematicRobotModel::update: p += dt R e_x v, q <- Rot(omega dt) q
    x0 = states(rng, 5)
    for frame in ("world", "body"):
        mf = F16Plane(length=2.0, speed=3.0, steer=0.5, frame=frame)
        p, q, dt = x0[:, :3].copy(), Rotation.from_quat(x0[:, 3:]), 1e-4
        step = Rotation.from_rotvec(mf.omega(u) * dt)
        for _ in range(int(round(0.8 / dt))):
            p += dt * u[:, :1] * q.apply([1.0, 0.0, 0.0])
            q = step * q if frame == "world" else q * step
        exact = mf.flow(x0, u, [0.8])[0]
        assert np.allclose(exact[:, :3], p, atol=2e-3)
        assert np.allclose(se3_distance(exact, np.column_stack([p, q.as_quat()])), 0.0, atol=2e-3)
    kw = {"length": 2.0, "speed": 3.0, "steer": 0.5}
    world, body = F16Plane(**kw).flow(x0, u, [0.8]), F16Plane(**kw, frame="body").flow(x0, u, [0.8])
    assert not np.allclose(world, body, atol=1e-3)  # the frames differ once the plane is tilted


def test_the_quaternion_stays_unit_and_steps_compose():
    m = F16Plane(length=0.2, speed=30.0, steer=0.3)
    rng = np.random.default_rng(2)
    x0 = states(rng, 64)
    u = np.column_stack([rng.uniform(0, 30, 64), rng.uniform(-0.3, 0.3, (64, 3))])
    out = m.flow(x0, u, np.linspace(0.01, 50.0, 40))
    assert np.allclose(np.linalg.norm(out[..., 3:], axis=-1), 1.0, atol=1e-12)
    twice, once = m.flow(m.flow(x0, u, [0.3])[0], u, [0.3])[0], m.flow(x0, u, [0.6])[0]
    assert np.allclose(twice[:, :3], once[:, :3], atol=1e-9)
    assert np.allclose(np.abs(np.sum(twice[:, 3:] * once[:, 3:], axis=1)), 1.0, atol=1e-12)


def test_bad_model_parameters_are_one_line_user_errors():
    with pytest.raises(UserError, match="below pi/2"):
        F16Plane(steer=1.6)
    with pytest.raises(UserError, match="length must be a positive number"):
        F16Plane(length=0.0)
    with pytest.raises(UserError, match="frame must be one of world, body"):
        F16Plane(frame="tail")


# -- an open SE3 scene --------------------------------------------------------------------
def open_scene(obstacles=()) -> Scene:
    plane = Robot("plane", geoms=(box((0.3, 0.08, 0.05)), box((0.06, 0.35, 0.01))), mobile="SE3")
    return Scene("sky", plane, tuple(obstacles), Space("SE3", (-3, -3, -3), (3, 3, 3)), (-3, -3, -3), (3, 3, 3))


def f16_config(**kw) -> ControlExpertConfig:
    return ControlExpertConfig(**{"planner": "RRTB", "model": "f16", "speed": 2.0, "turn": 0.5,
                                  "propagation_step": 0.1, "goal_tolerance": 0.06, "goal_bias": 0.2,
                                  "time_limit": 60.0, "params": {"length": 1.0}, **kw})


START = np.array([-2.0, -2.0, -2.0, 0.0, 0.0, 0.0, 1.0])
GOAL = np.array([1.0, -1.0, -1.5, 0.0, 0.0, np.sin(0.4), np.cos(0.4)])
WALL = Obstacle("wall", (box((0.1, 1.5, 1.5)),), pos=(0.0, 0.5, 0.5))


def test_the_batched_propagation_matches_step_by_step_and_stops_at_the_wall():
    sc = open_scene([WALL])
    checker = Checker(sc, backend="cpu")
    prop = PlanePropagator(F16Plane(length=1.0, speed=2.0, steer=0.5), sc, checker.valid,
                           PropagationSettings(0.1, 1, 30))
    rng = np.random.default_rng(3)
    x0 = prop.sample_states(rng, 400)
    x0 = x0[prop.valid(x0)]
    U, steps = prop.sample_controls(rng, len(x0)), prop.sample_steps(rng, len(x0))
    ends, nvalid = kinobatch.propagate_while_valid(prop, x0, U, steps)
    ref_ends, ref_n = Propagator.propagate(prop, x0, U, steps)  # one step at a time (PlanePropagator.step)
    assert np.array_equal(nvalid, ref_n) and np.allclose(ends, ref_ends, rtol=0, atol=1e-9)
    own_ends, own_n = prop.propagate(x0, U, steps)  # SST's and RRTK's batched route
    assert np.array_equal(own_n, ref_n) and np.allclose(own_ends, ref_ends, rtol=0, atol=1e-9)
    cut = np.flatnonzero(nvalid < steps)
    assert cut.size  # some motions left the box or hit the wall: the next step from their end is invalid
    assert not prop.step(ends[cut], U[cut])[1].any()


def test_se3_nearest_index_is_exact():
    rng = np.random.default_rng(4)
    X = np.empty((9000, 7))
    idx = SE3NearestIndex(se3_distance, X, min_rebuild=64)
    n = 0
    for size in (1, 5, 60, 300, 2000, 90, 3000, 200):  # brute-forced, then levelled KD-trees
        X[n:n + size] = np.column_stack([rng.normal(1.0, 1.5, (size, 3)), quats(rng, size)])
        n += size
        T = states(rng, 200, -8.0, 10.0)  # far targets too
        got = idx.nearest(T, n)
        ref = np.argmin(se3_distance(X[None, :n], T[:, None]), axis=1)
        assert np.allclose(se3_distance(X[got], T), se3_distance(X[ref], T), rtol=0, atol=1e-12)
    assert len(idx.levels) > 1 and idx.built > 0


@pytest.mark.parametrize("planner, extra", [("RRTB", {}), ("RRTB", {"intermediate_states": True}), ("SST", {})])
def test_the_planners_reach_the_goal_and_every_state_is_valid(planner, extra):
    sc = open_scene()
    cfg = f16_config(planner=planner, iterations=30000 if planner == "RRTB" else 4000,
                     params={"length": 1.0, **extra, **({"stop_on_first": True} if planner == "SST" else {})})
    checker = Checker(sc, backend="cpu")
    ex = make_control_expert(checker, cfg)
    seed = 2 if planner == "SST" else 3
    res = ex.solve(START, GOAL, seed=seed)
    assert res.solved and res.goal_distance <= ex.tolerance
    assert np.allclose(res.path[0], START) and res.path.shape[1] == 7
    assert checker.valid(res.path).all()
    assert np.allclose(np.linalg.norm(res.path[:, 3:], axis=1), 1.0)
    assert verify_paths(sc, res.path[None], res.controls[None], res.durations[None], config=cfg).all()
    if extra:  # intermediate states: one-step segments
        assert (res.durations == cfg.propagation_step).all()
    again = ex.solve(START, GOAL, seed=seed)
    assert np.array_equal(again.states, res.states)  # reproducible under an iteration budget


# -- the Kautham problem file --------------------------------------------------------------
PLANE_URDF = """<?xml version="1.0"?>
<robot name="plane">
  <link name="body">
    <collision><origin xyz="0 0 0" rpy="0 0 0"/><geometry><box size="0.6 0.16 0.1"/></geometry></collision>
    <collision><origin xyz="-0.05 0 0" rpy="0 0 0"/><geometry><box size="0.12 0.7 0.02"/></geometry></collision>
  </link>
</robot>
"""
BOX_URDF = """<?xml version="1.0"?>
<robot name="box"><link name="base">
  <collision><origin xyz="0 0 0" rpy="0 0 0"/><geometry><box size="1 1 1"/></geometry></collision>
</link></robot>
"""
CONTROLS = """<?xml version="1.0"?>
<ControlSet>
  <Offset>
    <DOF name="plane/X" value="0.5"/><DOF name="plane/Y" value="0.5"/><DOF name="plane/Z" value="0.5"/>
    <DOF name="plane/X1" value="0.5"/><DOF name="plane/X2" value="0.5"/><DOF name="plane/X3" value="0.5"/>
  </Offset>
""" + "".join(f'  <Control name="plane/{c.lower()}" eigValue="1.0"><DOF name="plane/{c}" value="1.0"/></Control>\n'
              for c in ("X", "Y", "Z", "X1", "X2", "X3")) + "</ControlSet>\n"


def write_problem(d, params: dict, planner="omplcRRTf16", init="0.1 0.1 0.1 0 0 0", goal="0.6 0.2 0.2 0 0 0"):
    (d / "robots").mkdir(exist_ok=True)
    (d / "obstacles").mkdir(exist_ok=True)
    (d / "controls").mkdir(exist_ok=True)
    (d / "robots" / "plane.urdf").write_text(PLANE_URDF)
    (d / "obstacles" / "box.urdf").write_text(BOX_URDF)
    (d / "controls" / "plane_SE3.cntr").write_text(CONTROLS)
    ps = "".join(f'<Parameter name="{k}">{v}</Parameter>' for k, v in params.items())
    xml = d / "f16.xml"
    xml.write_text(f"""<?xml version="1.0"?>
<Problem name="f16_boxes">
  <Robot robot="robots/plane.urdf" scale="1.0">
    <Limits name="X" min="-3" max="3"/><Limits name="Y" min="-3" max="3"/><Limits name="Z" min="-3" max="3"/>
  </Robot>
  <Obstacle obstacle="obstacles/box.urdf" scale="1.2"><Home X="0" Y="1.5" Z="1" WX="0" WY="0" WZ="1" TH="0"/></Obstacle>
  <Controls robot="controls/plane_SE3.cntr"/>
  <Planner><Parameters><Name>{planner}</Name>{ps}</Parameters>
    <Queries><Query><Init dim="6">{init}</Init><Goal dim="6">{goal}</Goal></Query></Queries>
  </Planner>
</Problem>
""")
    return xml


F16_PARAMS = {"Max Planning Time": 1.0, "Speed Factor": 5, "PropagationStepSize": 0.05, "Duration": 2,
              "MinDuration": 1, "MaxDuration": 10, "ControlBound_Tras": 2, "ControlBound_Rot": 0.5, "Length": 0.5}


def test_kautham_parameters_map_onto_the_f16_expert():
    from mjxplan.kautham.planners import control_config_from_kautham

    cfg = control_config_from_kautham({"name": "omplcRRTf16", "parameters": F16_PARAMS})
    assert (cfg.planner, cfg.model, cfg.time_limit, cfg.speed, cfg.turn) == ("RRTB", "f16", 1.0, 2.0, 0.5)
    assert cfg.propagation_step == pytest.approx(0.1)  # PropagationStepSize x Duration
    assert (cfg.min_duration, cfg.max_duration, cfg.params["length"]) == (1, 10, 0.5)
    sst = control_config_from_kautham({"name": "omplcSSTf16", "parameters": {
        "PropagationStepSize": 0.05, "Duration": 2, "Selection Radius": 0.4, "PruningRadius": 0.2}})
    assert sst.planner == "SST" and sst.propagation_step == 0.05  # no Duration in Kautham's SST f16
    assert (sst.params["selection_radius"], sst.params["pruning_radius"]) == (0.4, 0.2)
    bare = control_config_from_kautham({"name": "omplcRRTf16", "parameters": {}})  # Kautham's constructor
    assert (bare.speed, bare.turn, bare.propagation_step, bare.params["length"]) == (30.0, 0.3, 0.01, 0.2)
    from mjxplan.kautham.solve import solve_problem

    import tempfile
    from pathlib import Path

    with tempfile.TemporaryDirectory() as d:  # --param / params: Kautham's names as the file's, fields typed
        p = solve_problem(write_problem(Path(d), F16_PARAMS), iterations=5,
                          params={"Goal Bias": "0.3", "Length": "0.7", "goal_tolerance": "0.04"})
        c = p.control_config
        assert (c.goal_bias, c.params["length"], c.goal_tolerance) == (0.3, 0.7, 0.04)
    from mjxplan.kautham.catalog import catalog

    row = next(r for r in catalog() if r["kautham"] == "omplcRRTf16")
    assert {"Length", "Duration", "ControlBound_Rot", "Goal Bias"} <= set(row["honours"])
    assert next(r for r in catalog() if r["kautham"] == "omplcSSTf16")["runs"] == "control SST (f16 model)"


def test_the_kautham_file_loads_solves_and_exports_controls(tmp_path):
    import json

    from mjxplan.kautham.solve import solve_problem
    from mjxplan.kautham.taskfile import read_taskfile

    xml = write_problem(tmp_path, F16_PARAMS)
    # a budget, not the file's 1 s (the machine is shared); a goal region of 5% of the extent
    p = solve_problem(xml, seed=1, iterations=20000, time_limit=60.0, params={"goal_tolerance": 0.05})
    assert p.control_config.model == "f16" and p.control_config.planner == "RRTB" and p.result.solved
    assert p.scene.space.kind == "SE3" and p.checker.valid(p.result.path).all()
    cfg, r = p.control_config, p.result
    assert verify_paths(p.scene, r.path[None], r.controls[None], r.durations[None], config=cfg).all()
    ctrl = p.get_path(controls=True)  # Kautham's controls of every waypoint
    assert ctrl.shape == (len(r.path), 6) and ((ctrl >= 0) & (ctrl <= 1)).all()
    assert np.allclose(ctrl[0], [0.1, 0.1, 0.1, 0, 0, 0], atol=1e-6)
    task = p.write_taskfile(tmp_path / "task.xml")
    back = read_taskfile(task, p.base_scene)
    assert np.allclose(back.path[:, :3], r.path[:, :3], atol=1e-5)  # the taskfile decodes to the path
    assert np.allclose(np.abs(np.sum(back.path[:, 3:] * r.path[:, 3:], axis=1)), 1.0, atol=1e-5)
    rec = p.path_record()
    assert rec["space"]["kind"] == "SE3" and len(rec["waypoints"][0]) == 7
    json.dumps(rec)
    from mjxplan.cli import main  # --param: an expert field from text, a Kautham name as the file's

    out = tmp_path / "path.json"
    assert main(["solve", str(xml), "--out", str(out), "--seed", "1", "--iterations", "20000", "--time", "60",
                 "--param", "goal_tolerance=0.05", "--param", "Goal Bias=0.05"]) == 0
    assert json.loads(out.read_text())["space"]["kind"] == "SE3"


@pytest.mark.parametrize("name, value, words", [("Length", "-1", "length must be a positive number"),
                                                 ("ControlBound_Rot", "1.7", "below pi/2"),
                                                 ("Duration", "0", "Duration must be positive"),
                                                 ("PropagationStepSize", "fast", "is not a number")])
def test_a_bad_parameter_exits_2_with_one_line(tmp_path, capsys, name, value, words):
    from mjxplan.cli import main

    xml = write_problem(tmp_path, {**F16_PARAMS, name: value})
    out = tmp_path / "path.json"
    assert main(["solve", str(xml), "--out", str(out), "--iterations", "10"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and words in err[0] and not out.exists()


def test_an_f16_planner_on_a_planar_space_is_refused(tmp_path):
    from mjxplan.experts.control import make_propagator

    sc = Scene("flat", Robot("r", geoms=(box((0.1, 0.1, 0.1)),), mobile="SE2"), (), Space("SE2", (0, 0), (1, 1)),
               (0, 0, 0), (1, 1, 1))
    with pytest.raises(UserError, match="needs an SE3 space"):
        make_propagator(sc, f16_config())
    with pytest.raises(UserError, match="cannot plan the f16 model"):
        ControlExpertConfig(planner="RRT", model="f16")
    from mjxplan.experts.ompl_planners import resolve_planner

    with pytest.raises(UserError, match="F16 control planner: it runs on mjxplan's control expert"):
        resolve_planner("omplcRRTf16")
