"""`mjxplan solve`: a problem's own query, its planner, a path JSON and a taskfile."""
import json
from pathlib import Path

import numpy as np
import pytest

from mjxplan.cli import main
from mjxplan.scene import Obstacle, Robot, Scene, box
from mjxplan.spaces import Space
from mjxplan.collision.checker import Checker

SHARED = Path(__file__).resolve().parents[1].parent / "shared"
MAZE = SHARED / "kautham/demos/OMPL_geo_demos/Cube_Maze_R2/OMPL_RRTStar_bigcube-maze2D_R2.xml"
BOXES = SHARED / "kautham/demos/OMPL_geo_demos/boxes_world_R2/OMPL_RRTconnect_boxes_world_R2.xml"


def scene_file(tmp_path, closed=False, query=True, planner=None) -> Path:
    robot = Robot("bar", geoms=(box((0.2, 0.1, 0.1)),), mobile="SE2", base_pos=(0, 0, 0.1))
    h = 2.0 if closed else 1.4  # a closed wall splits the room: no solution
    wall = Obstacle("wall", (box((0.1, h, 0.3)),), pos=(2.0, h, 0.3))
    scene = Scene("tiny", robot, (wall,), Space("SE2", (0, 0), (4, 4)), (0, 0, 0), (4, 4, 1),
                  meta={"planner": planner} if planner else {})
    if query:
        scene = scene.with_query([1.0, 0.5, 0.0], [3.0, 0.5, 1.0])
    f = tmp_path / "tiny.json"
    f.write_text(json.dumps(scene.to_dict()))
    return f


def test_solve_writes_a_collision_free_path(tmp_path, capsys):
    out = tmp_path / "out" / "path.json"
    assert main(["solve", str(scene_file(tmp_path)), "--out", str(out), "--time", "2"]) == 0
    rec = json.loads(out.read_text())
    assert rec["dof_names"] == ["x", "y", "yaw"] and rec["space"]["kind"] == "SE2"
    assert rec["planner"] == "RRTConnect"
    q = np.array(rec["waypoints"])
    assert np.allclose(q[0], [1.0, 0.5, 0.0]) and np.allclose(q[-1], [3.0, 0.5, 1.0])
    scene = Scene.from_dict(json.loads((tmp_path / "tiny.json").read_text()))
    assert Checker(scene).paths_valid(q[None], [len(q)], 0.005)[0]
    assert "waypoints" in capsys.readouterr().out


def test_planner_and_parameters_from_the_file_and_overrides(tmp_path):
    f = scene_file(tmp_path, planner={"name": "omplRRT", "parameters": {"_Max Planning Time": "3",
                                                                         "_Simplify Solution": "0", "Range": "0.25"}})
    out = tmp_path / "p.json"
    assert main(["solve", str(f), "--out", str(out)]) == 0
    rec = json.loads(out.read_text())
    assert rec["planner"] == "RRT" and rec["time_limit"] == 3.0 and rec["params"]["range"] == 0.25
    q = np.array(rec["waypoints"])
    seg = np.linalg.norm(np.diff(q[:, :2], axis=0), axis=1) + 0.5 * np.abs(
        (np.diff(q[:, 2]) + np.pi) % (2 * np.pi) - np.pi)
    assert seg.max() <= 0.25 + 1e-9  # the file's Range, unsimplified
    assert main(["solve", str(f), "--out", str(out), "--planner", "RRTstar", "--time", "0.2",
                 "--param", "rewire_factor=1.5"]) == 0
    rec = json.loads(out.read_text())
    assert rec["planner"] == "RRTstar" and rec["time_limit"] == 0.2
    assert rec["params"] == {"range": 0.25, "rewire_factor": 1.5}  # the file's Range carries over


def test_no_solution_exits_1_and_writes_nothing(tmp_path, capsys):
    out = tmp_path / "path.json"
    assert main(["solve", str(scene_file(tmp_path, closed=True)), "--out", str(out), "--time", "0.3"]) == 1
    err = capsys.readouterr().err
    assert "no solution within 0.3 s" in err and "Kautham" not in err  # a scene JSON: no Kautham note
    assert not out.exists()


def test_approximate_status_says_kautham_counts_it_as_solved():
    from types import SimpleNamespace as NS

    from mjxplan.collision.why import unsolved_reason

    kautham = NS(scene=NS(meta={"kautham": {"robot": {}}}))
    assert "Kautham's trySolve reports as a solution" in unsolved_reason(kautham, None, None, "approximate")
    assert unsolved_reason(kautham, None, None, "timeout") == ""
    assert unsolved_reason(NS(scene=NS(meta={})), None, None, "approximate") == ""


@pytest.mark.parametrize("extra, msg", [
    (["--planner", "RRTsharp"], "unknown planner 'RRTsharp'"),
    (["--time", "0"], "--time must be positive"),
    (["--param", "warp=9"], "has no parameter 'warp'"),
    (["--param", "range"], "expected NAME=VALUE"),
])
def test_bad_input_exits_2(tmp_path, capsys, extra, msg):
    out = tmp_path / "path.json"
    assert main(["solve", str(scene_file(tmp_path)), "--out", str(out), *extra]) == 2
    assert msg in capsys.readouterr().err
    assert not out.exists()


def test_missing_file_or_query_exits_2(tmp_path, capsys):
    assert main(["solve", str(tmp_path / "nope.xml"), "--out", str(tmp_path / "p.json")]) == 2
    assert "problem file not found" in capsys.readouterr().err
    assert main(["solve", str(scene_file(tmp_path, query=False)), "--out", str(tmp_path / "p.json")]) == 2
    assert "has no query" in capsys.readouterr().err


@pytest.fixture
def kautham_files():
    if not MAZE.is_file():
        pytest.skip("../shared/kautham is absent")


def test_kautham_problem(tmp_path, kautham_files):
    out = tmp_path / "maze.json"
    assert main(["solve", str(MAZE), "--out", str(out)]) == 0  # the file says RRT*, 1 s, Range 0.02
    rec = json.loads(out.read_text())
    assert rec["planner"] == "RRTstar" and rec["params"]["range"] == 0.02
    from mjxplan.kautham import problem_file as kautham

    scene = kautham.load(MAZE)
    q = np.array(rec["waypoints"])
    assert np.allclose(q[0], scene.query.start) and np.allclose(q[-1], scene.query.goal)
    assert Checker(scene).paths_valid(q[None], [len(q)], 0.005)[0]


def test_kautham_problem_with_taskfile(tmp_path, kautham_files):
    out, task = tmp_path / "boxes.json", tmp_path / "task.xml"
    assert main(["solve", str(BOXES), "--out", str(out), "--taskfile", str(task)]) == 0
    from mjxplan.kautham.taskfile import read_taskfile

    t = read_taskfile(task)
    assert len(t.confs) == len(json.loads(out.read_text())["waypoints"])


@pytest.mark.slow
def test_kautham_control_problem_is_solved_by_the_kinodynamic_expert(tmp_path, kautham_files):
    """omplcRRTcar: the car model with the file's control bounds; controls re-simulated before writing."""
    car = MAZE.parents[2] / "OMPL_ctrl_demos" / "Table_Rooms_SE2" / "OMPL_cRRTcar_table_rooms_SE2_easy.xml"
    out = tmp_path / "car.json"
    assert main(["solve", str(car), "--time", "60", "--seed", "1", "--out", str(out)]) == 0
    q = np.array(json.loads(out.read_text())["waypoints"])
    from mjxplan.kautham import problem_file as kautham

    scene = kautham.load(car)
    assert np.allclose(q[0], scene.query.start)
    # the car stops inside the goal region, not exactly on the goal
    assert scene.space.distance(q[-1], np.array(scene.query.goal)) < 0.1 * scene.space.max_extent
    assert Checker(scene).valid(q).all()
