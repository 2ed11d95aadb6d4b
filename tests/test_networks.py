"""MPNet networks, normalization, configs and the native data reader."""
import json
import shutil

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from flax import nnx

from mjxplan import config as cfglib
from mjxplan.errors import UserError
from mjxplan.networks.mpnet.checkpoint import split_model
from mjxplan.networks.mpnet.config import ModelConfig, PlannerConfig, TrainConfig
from mjxplan.networks.mpnet.data import NativeData
from mjxplan.networks.mpnet.models import MPNet, ModelSpec, count_params
from mjxplan.networks.mpnet.normalize import Normalizer
from mjxplan.networks.mpnet.testing import make_native
from mjxplan.spaces import Space


def spec_for(space, w=2, n=10, encoder="end_to_end", model=ModelConfig()):
    return ModelSpec(model, space.to_dict(), w, n, (-1.0,) * w, (1.0,) * w, encoder)


@pytest.fixture(scope="module")
def native(tmp_path_factory):
    return make_native(tmp_path_factory.mktemp("nat"), seen=2, unseen=1, paths=(3, 1, 1, 2), cloud_points=20)


# -- normalization ----------------------------------------------------------------

@pytest.mark.parametrize("kind,yaw", [("Rn", "sincos"), ("SE2", "sincos"), ("SE2", "angle"), ("SE3", "sincos")])
def test_normalizer_round_trip(kind, yaw):
    low, high = {"Rn": ((-20, -5, 0), (20, 5, 1)), "SE2": ((-2, 0), (2, 8)), "SE3": ((-1, -1, 0), (1, 1, 4))}[kind]
    space = Space(kind, low, high)
    q = space.normalize(space.sample(np.random.default_rng(0), 64))
    n = Normalizer(space, yaw)
    r = np.asarray(n.encode(q))
    assert r.shape == (64, n.rep_dim)
    assert np.all(np.abs(r) <= 1 + 1e-6)  # positions to [-1, 1], sin/cos, angle/pi, unit quaternions
    back = np.array(n.decode(jnp.asarray(r)), dtype=np.float64)
    if kind == "SE2":  # compare angles on the circle
        back[:, 2] = q[:, 2] + np.angle(np.exp(1j * (back[:, 2] - q[:, 2])))
    np.testing.assert_allclose(space.normalize(back.astype(np.float64)), q, atol=2e-5)


def test_normalizer_values_and_clipping():
    space = Space("SE2", (0, 0), (10, 20))
    n = Normalizer(space, "sincos")
    assert n.rep_dim == 4
    np.testing.assert_allclose(n.encode(np.array([10.0, 5.0, np.pi / 2])), [1.0, -0.5, 1.0, 0.0], atol=1e-6)
    out = np.asarray(n.decode(jnp.array([3.0, -7.0, 0.0, -2.0])))  # far outside: clipped, yaw = atan2(0, -2)
    np.testing.assert_allclose(out, [10.0, 0.0, np.pi], atol=1e-6)
    se3 = Normalizer(Space("SE3", (-1, -1, -1), (1, 1, 1)))
    r = np.asarray(se3.encode(np.array([0, 0, 0, 0.0, 0.0, 0.0, -1.0])))
    np.testing.assert_allclose(r[3:], [0, 0, 0, 1])  # the quaternion sign with w >= 0


def test_cloud_normalization():
    n = Normalizer(Space("Rn", (-1, -1), (1, 1)), cloud_low=(0, -4), cloud_high=(10, 4))
    c = np.array([[[0, -4], [10, 4], [5, 0]]], np.float32)
    np.testing.assert_allclose(n.cloud(c), [[-1, -1, 1, 1, 0, 0]])


# -- networks ---------------------------------------------------------------------

def abstract_params(spec):
    """Parameter shapes of the full-size network without allocating it."""
    model = nnx.eval_shape(lambda: MPNet(spec, nnx.Rngs(0)))
    return {k: nnx.state(getattr(model, k)) for k in ("enet", "pnet", "decoder") if hasattr(model, k)}


def _mlp_params(sizes, prelu=True):
    return sum(a * b + b for a, b in zip(sizes[:-1], sizes[1:])) + (len(sizes) - 2 if prelu else 0)


def test_mpnet_default_sizes_match_the_paper():
    space = Space("Rn", (-20, -20), (20, 20))
    spec = spec_for(space, w=2, n=1400)
    assert spec.latent == 28 and spec_for(Space("Rn", (0,) * 3, (1,) * 3), w=3).latent == 60
    params = abstract_params(spec)
    enet = _mlp_params([2800, 512, 256, 128, 28])
    pnet = _mlp_params([28 + 4, 1280, 1024, 896, 768, 512, 384, 256, 256, 128, 64, 32, 2])
    assert count_params(params["enet"]) == enet
    assert count_params(params["pnet"]) == pnet
    assert "decoder" not in params
    cae = abstract_params(spec_for(space, w=2, n=1400, encoder="cae"))
    assert count_params(cae["decoder"]) == _mlp_params([28, 128, 256, 512, 2800])


def test_pnet_dropout_on_with_a_key_off_without():
    space = Space("SE2", (-1, -1), (1, 1))
    spec = spec_for(space, model=ModelConfig(enet_layers=(8,), latent=3, pnet_layers=(64, 64, 16)))
    model = MPNet(spec, nnx.Rngs(0))
    assert model.pnet.n_dropout == 2  # after each hidden layer but the last
    x = jnp.ones((5, 3 + 2 * 4))
    det1, det2 = model.pnet(x), model.pnet(x)
    np.testing.assert_array_equal(det1, det2)
    a, b = model.pnet(x, jax.random.key(1)), model.pnet(x, jax.random.key(2))
    assert det1.shape == (5, 4)
    assert not np.allclose(a, b) and not np.allclose(a, det1)
    np.testing.assert_array_equal(a, model.pnet(x, jax.random.key(1)))  # same key, same proposal


@pytest.mark.parametrize("act", ["relu", "tanh", "prelu"])
def test_activation_choice(act):
    spec = spec_for(Space("Rn", (-1,), (1,)), w=1, n=4, model=ModelConfig(enet_layers=(4,), latent=2,
                                                                            pnet_layers=(4,), activation=act))
    params = split_model(spec)[1]
    has_prelu = any("negative_slope" in str(p) for p in jax.tree_util.tree_flatten_with_path(params)[0])
    assert has_prelu == (act == "prelu")


def test_pytorch_initialisation_by_default():
    spec = spec_for(Space("Rn", (-1, -1), (1, 1)), model=ModelConfig(enet_layers=(64,), latent=4, pnet_layers=(256, 32)))
    params = split_model(spec)[1]
    for layer, fan_in in ((params["pnet"]["layers"][0], 4 + 4), (params["pnet"]["layers"][1], 256)):
        k, b = np.asarray(layer["kernel"]), np.asarray(layer["bias"])
        bound = 1 / np.sqrt(fan_in)  # nn.Linear: U(-1/sqrt(fan_in), 1/sqrt(fan_in)) for weights and biases
        assert np.abs(k).max() <= bound and np.abs(k).max() > 0.9 * bound and np.abs(b).max() <= bound
        assert np.std(k) == pytest.approx(bound / np.sqrt(3), rel=0.1)
    assert np.asarray(params["pnet"]["acts"][0]["negative_slope"]) == pytest.approx(0.25)


def test_spec_json_round_trip():
    spec = spec_for(Space("SE3", (0, 0, 0), (1, 2, 3)), w=3, encoder="cae")
    assert ModelSpec.from_dict(json.loads(json.dumps(spec.to_dict()))) == spec


# -- configs ----------------------------------------------------------------------

def test_config_overrides_and_errors():
    cfg = cfglib.apply_overrides(TrainConfig(), ["model.pnet_layers=[64,32]", "epochs=7", "optimizer=adam"])
    assert cfg.model.pnet_layers == (64, 32) and cfg.epochs == 7 and cfg.optimizer == "adam"
    with pytest.raises(UserError, match="optimizer"):
        cfglib.apply_overrides(TrainConfig(), ["optimizer=lbfgs"])
    with pytest.raises(UserError, match="unknown config key 'model.layers'"):
        cfglib.apply_overrides(TrainConfig(), ["model.layers=[1]"])
    p = cfglib.apply_overrides(PlannerConfig(), ["expert.time_limit=0.25", "steps=20"])
    assert p.expert.time_limit == 0.25 and p.nodes == 42
    assert "pnet_layers" in cfglib.help_text(TrainConfig)


# -- native data --------------------------------------------------------------------

def test_native_reader(native):
    data = NativeData.open(native)
    assert data.space.kind == "Rn" and data.cloud_points == 20 and data.workspace_dim == 2
    tr = data.split("train")
    assert tr.clouds.shape == (2, 20, 2) and len(tr.lengths) == 6
    # every pair is (waypoint, last waypoint) -> next waypoint of some path
    for e, c, g, nx in zip(tr.pair_env, tr.pair_current, tr.pair_goal, tr.pair_next):
        rows = [p for p in range(len(tr.lengths)) if tr.path_env[p] == e]
        assert any(np.allclose(tr.path(p)[-1], g, atol=1e-5) and
                   any(np.allclose(tr.path(p)[k], c, atol=1e-5) and np.allclose(tr.path(p)[k + 1], nx, atol=1e-5)
                       for k in range(tr.lengths[p] - 1)) for p in rows)
    env, cur, goal, nxt = tr.reversed_pairs()
    assert len(env) == int(np.sum(tr.lengths - 1))
    np.testing.assert_allclose(goal[0], tr.path(0)[0], atol=1e-6)
    assert data.split("unseen").name == "test_unseen"
    assert data.find_env(2) == ("test_unseen", 0)
    assert len(data.scenes(tr.env_index)) == 2


def test_native_reader_errors(native, tmp_path):
    data = NativeData.open(native)
    with pytest.raises(UserError, match="no split 'nope'"):
        data.split("nope")
    with pytest.raises(UserError, match="no environment 99"):
        data.find_env(99)
    with pytest.raises(UserError, match="not a native training directory"):
        NativeData.open(tmp_path)
    with pytest.raises(UserError, match="no native encoding"):
        NativeData.open(native.parent / "dataset")
    bad = tmp_path / "bad"
    shutil.copytree(native, bad)
    info = json.loads((bad / "info.json").read_text())
    info["cloud_points"] = 21
    (bad / "info.json").write_text(json.dumps(info))
    with pytest.raises(UserError, match="clouds have shape"):
        NativeData.open(bad).split("train")
    (bad / "test_seen.npz").unlink()
    with pytest.raises(UserError, match="no split 'test_seen'"):
        NativeData.open(bad).split("seen")


def test_dataset_dir_with_native_subfolder(native, tmp_path):
    ds = tmp_path / "ds"
    shutil.copytree(native.parent / "dataset", ds)
    shutil.copytree(native, ds / "native")
    assert NativeData.open(ds).root == ds / "native"


def test_native_and_dataset_moved_together(native, tmp_path):
    # info.json names its dataset by an absolute path: a copy of the pair elsewhere still finds its own dataset
    moved = tmp_path / "moved"
    shutil.copytree(native.parent / "dataset", moved / "dataset")
    shutil.copytree(native, moved / native.name)
    info = json.loads((moved / native.name / "info.json").read_text())
    info["dataset"] = str(tmp_path / "gone" / "dataset")
    (moved / native.name / "info.json").write_text(json.dumps(info))
    assert NativeData.open(moved / native.name).dataset.root == moved / "dataset"
    shutil.rmtree(moved / "dataset")
    with pytest.raises(UserError, match="dataset .* not found"):
        NativeData.open(moved / native.name).dataset
