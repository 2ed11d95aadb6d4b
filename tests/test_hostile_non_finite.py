"""Non-finite input: NaN/inf in any config key, option or file is one line naming it (exit 2),
never a traceback, a NaN in manifest.json, or a NaN model."""
import dataclasses
import json
import math

import numpy as np
import pytest
from _hostile import one_line_error

from mjxplan import cli
from mjxplan import config as cfglib
from mjxplan.generation.dataset import atomic_write_json
from mjxplan.errors import UserError
from mjxplan.generation.config import GenerateConfig, legacy_config, load_config
from mjxplan.networks.mpnet.config import TrainConfig


@pytest.mark.parametrize("item", ["envs=Infinity", "envs=NaN", "envs=-Infinity", "seed=-Infinity", "seed=NaN",
                                  "paths_per_env=1e400", "expert.clearance=NaN", "expert.clearance=Infinity",
                                  "expert.time_limit=NaN", "expert.resolution=Infinity", "margin=NaN",
                                  "min_distance=Infinity", "recheck_resolution=NaN", "retries=Infinity"])
def test_generate_keys_refuse_non_finite_values(item, tmp_path, capsys):
    out = tmp_path / "d"
    assert cli.main(["generate", "-q", "--out", str(out), item]) == 2
    one_line_error(capsys, item.split("=")[0])
    assert not out.exists()


@pytest.mark.parametrize("text", ['{"envs": NaN}', '{"expert": {"clearance": Infinity}}', '{"seed": -Infinity}',
                                  '{"Number_Of_Env": NaN}', '{"Dimension": 2, "Size_of_Obstacles": Infinity}'])
def test_config_files_refuse_non_finite_values(text, tmp_path):
    f = tmp_path / "c.json"
    f.write_text(text)
    with pytest.raises(UserError) as e:
        load_config(f)
    assert "\n" not in str(e.value)


def test_nested_free_form_values_are_checked_too():
    with pytest.raises(UserError, match="encoder_options.cloud_points"):
        cfglib.from_dict(GenerateConfig, {"encoder_options": {"cloud_points": float("nan")}})
    with pytest.raises(UserError, match=r"expert.params.range"):
        cfglib.apply_overrides(GenerateConfig(), ["expert.params.range=NaN"])
    assert legacy_config({"Number_Of_Env": 3})["envs"] == 3


@dataclasses.dataclass(frozen=True)
class _Unbounded:
    limit: float = math.inf  # infinity is this field's own "no limit"
    step: float = 0.5


def test_an_infinite_default_stays_an_unbounded_value():
    assert math.isinf(cfglib.apply_overrides(_Unbounded(), ["limit=Infinity"]).limit)
    with pytest.raises(UserError, match="limit"):
        cfglib.apply_overrides(_Unbounded(), ["limit=NaN"])
    with pytest.raises(UserError, match="step"):
        cfglib.apply_overrides(_Unbounded(), ["step=Infinity"])


@pytest.mark.parametrize("item", ["learning_rate=NaN", "learning_rate=Infinity", "learning_rate=0",
                                  "cae_learning_rate=NaN", "grad_clip=NaN", "weight_decay=Infinity"])
def test_train_refuses_non_finite_rates(item, tmp_path, capsys):
    assert cli.main(["train", "--data", str(tmp_path), "--out", str(tmp_path / "ck"), item]) == 2
    one_line_error(capsys, item.split("=")[0])
    assert not (tmp_path / "ck").exists()
    with pytest.raises(UserError):
        cfglib.apply_overrides(TrainConfig(), [item])


def test_manifest_json_never_holds_nan(tmp_path):
    with pytest.raises(UserError, match="not a finite number"):
        atomic_write_json(tmp_path / "m.json", {"x": float("nan")})
    assert not (tmp_path / "m.json").exists() and not list(tmp_path.iterdir())
    atomic_write_json(tmp_path / "m.json", {"x": 1.5})
    assert json.loads((tmp_path / "m.json").read_text()) == {"x": 1.5}


@pytest.mark.parametrize("start", ["nan,0.5", "inf,0.5", "0.5,-inf"])
def test_plan_waypoints_must_be_finite(start, tmp_path, capsys):
    assert cli.main(["plan", "--model", str(tmp_path), "--data", str(tmp_path), "--env", "0",
                     f"--start={start}", "--goal", "1,1"]) == 2
    one_line_error(capsys, "--start")


@pytest.mark.parametrize("waypoints", ['[[0.1, NaN], [0.2, 0.2]]', '[[0.1, Infinity], [0.2, 0.2]]',
                                       '[["a", "b"], [0.2, 0.2]]', '[[true, 0.1], [0.2, 0.2]]'])
def test_path_files_with_non_finite_or_non_numbers(tiny_dataset, waypoints, tmp_path, capsys):
    pf = tmp_path / "p.json"
    pf.write_text(f'{{"waypoints": {waypoints}}}')
    out = tmp_path / "t.xml"
    assert cli.main(["decode", str(tiny_dataset), "--env", "0", "--path-file", str(pf), "--out", str(out)]) == 2
    one_line_error(capsys, str(pf))
    assert not out.exists() and not list(tmp_path.glob("t_*"))


@pytest.mark.parametrize("kind", ["nan", "inf"])
def test_cloud_files_with_non_finite_values(tiny_dataset, kind, tmp_path, capsys):
    c = np.random.default_rng(0).uniform(0, 1, (50, 2))
    c[3, 1] = float(kind)
    npy = tmp_path / "c.npy"
    np.save(npy, c)
    dat = tmp_path / "c.dat"
    c.astype("<f8").tofile(dat)
    for f in (npy, dat):
        out = tmp_path / "t.xml"
        assert cli.main(["decode", str(tiny_dataset), "--env", "0", "--path", "0", "--cloud", str(f),
                         "--template", "s2d", "--out", str(out)]) == 2
        one_line_error(capsys, "cloud")
        assert not out.exists()


def test_planner_parameters_must_be_finite():
    from mjxplan.experts import ExpertConfig
    from mjxplan.experts.base import validate_config

    with pytest.raises(UserError, match="range"):
        validate_config(ExpertConfig(params={"range": float("nan")}))
    with pytest.raises(UserError, match="range"):
        validate_config(ExpertConfig(params={"range": "inf"}))


@pytest.mark.parametrize("name, text", [
    ("nan.stl", "solid x\nfacet normal 0 0 0\nouter loop\nvertex 0 0 0\nvertex nan 0 0\nvertex 0 1 0\nendloop\n"
                "endfacet\nendsolid x\n"),
    ("inf.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1e400\nf 1 2 3\nf 1 2 4\nf 1 3 4\nf 2 3 4\n"),
    ("inf.wrl", "#VRML V2.0 utf8\nShape { geometry Sphere { radius 1e400 } }\n"),
    ("rpy.urdf", '<?xml version="1.0"?><robot name="r"><link name="b"><collision><origin rpy="0 inf 0"/>'
                 '<geometry><box size="1 1 1"/></geometry></collision></link></robot>'),
    ("joint.urdf", '<?xml version="1.0"?><robot name="r"><link name="a"/><link name="b"><collision><geometry>'
                   '<box size="1 1 1"/></geometry></collision></link><joint name="j" type="revolute"><parent link="a"/>'
                   '<child link="b"/><origin xyz="0 nan 0"/><axis xyz="0 0 1"/><limit lower="-1" upper="1"/></joint></robot>'),
])
def test_model_files_with_non_finite_numbers(name, text, tmp_path, capsys):
    f = tmp_path / name
    f.write_text(text)
    assert cli.main(["render", str(f), "--out", str(tmp_path / "m.png")]) == 2
    one_line_error(capsys, name, "not finite")
    assert not (tmp_path / "m.png").exists()
