"""The roadmap expert: answers, dense validity, reproducible bytes, settings, refusals, fallback."""
import json
from pathlib import Path

import numpy as np
import pytest

import mjxplan
from mjxplan import cli
from mjxplan.generation.dataset import sha256
from mjxplan.errors import UserError
from mjxplan.experts import roadmap_graph as rg
from mjxplan.generation.config import ResolvedConfig, load_config, resolve
from mjxplan.generation.environment import build_scene
from mjxplan.generation.seeds import query_rng
from mjxplan.generation.queries import sample_query
from mjxplan.spaces import Space
from mjxplan.collision.checker import Checker

TINY = ["scene.family=s2d", "envs=3", "paths_per_env=6", "expert_kind=roadmap", "roadmap.n=150", "seed=3",
        "roadmap.shortcut_passes=10", "roadmap.envs_per_batch=2"]


def run(out: Path, extra=()):
    return mjxplan.generate(None, out=out, overwrite=True, progress=False, overrides=[*TINY, *extra])


@pytest.fixture(scope="module")
def ref(tmp_path_factory):
    out = tmp_path_factory.mktemp("rm") / "ds"
    return out, run(out)


def test_solves_queries_with_dense_valid_paths(ref):
    out, ds = ref
    rcfg = ds.manifest["config"]
    assert ds.manifest["complete"] and ds.manifest["counts"]["paths"] == 3 * 6
    assert rcfg["roadmap"]["backend"] == "cpu"
    resolved = ResolvedConfig.from_json(rcfg)
    for rec in ds:
        scene = build_scene(resolved, rec.index)
        checker = Checker(scene, margin=rcfg["margin"], backend="cpu")
        assert checker.paths_valid(rec.paths, rec.lengths, resolution=rcfg["recheck_resolution"] / 2).all()
        for j, m in enumerate(rec.meta):
            assert m["planner"].startswith("RoadmapPRMstar")
            start, goal = sample_query(checker, query_rng(rcfg["seed"], rec.index, m["query"], m["attempt"]),
                                       rcfg["min_distance"])
            path = rec.path(j)
            assert np.allclose(path[0], start) and np.allclose(path[-1], goal)
            assert m["cost"] == pytest.approx(float(np.sum(scene.space.distance(path[:-1], path[1:]))))
            assert m["cost"] >= float(scene.space.distance(start, goal)) - 1e-9
    stats = json.loads((out / "stats.json").read_text())
    assert all(s["roadmap"]["vertices"] == 150 for s in stats["envs"].values())
    assert cli.main(["verify", str(out)]) == 0


def test_same_bytes_again_and_after_resume(ref, tmp_path):
    out, _ = ref
    before = {p.name: sha256(p) for p in (out / "shards").glob("*.npz")}
    other = tmp_path / "again"
    run(other)
    assert {p.name: sha256(p) for p in (other / "shards").glob("*.npz")} == before
    # resume: env 1 lost (shard and manifest entry); its group (0, 1) is replanned as a whole
    m = json.loads((other / "manifest.json").read_text())
    del m["shards"]["1"]
    (other / "manifest.json").write_text(json.dumps(m))
    (other / "shards" / "env_00001.npz").unlink()
    mjxplan.generate(None, out=other, progress=False, overrides=TINY)
    assert {p.name: sha256(p) for p in (other / "shards").glob("*.npz")} == before


@pytest.mark.slow
def test_host_pool_gives_the_same_bytes(ref, tmp_path, monkeypatch):
    """Query sampling and the re-check on a pool of spawned processes (as off the CPU backend): the run's
    typed config travels to them and the shards are those of the in-process run."""
    out, _ = ref
    monkeypatch.setenv("MJXPLAN_ROADMAP_POOL", "1")
    other = tmp_path / "pool"
    run(other, ["workers=2"])
    assert {p.name: sha256(p) for p in (other / "shards").glob("*.npz")} == \
        {p.name: sha256(p) for p in (out / "shards").glob("*.npz")}


@pytest.mark.parametrize("key,value,words", [("roadmap.n", 0, "roadmap.n"), ("roadmap.k", -1, "roadmap.k"),
                                             ("roadmap.sampler", "sobol", "roadmap.sampler"),
                                             ("roadmap.envs_per_batch", 0, "roadmap.envs_per_batch")])
def test_bad_settings_one_line_exit_2(tmp_path, capsys, key, value, words):
    with pytest.raises(UserError, match=words):
        resolve(load_config(None, [*TINY, f"{key}={value}"]))
    out = tmp_path / "bad"
    assert cli.main(["generate", "-q", "--out", str(out), *TINY, f"{key}={value}"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and words in err
    assert not out.exists()


def test_control_family_refused(tmp_path, capsys):
    out = tmp_path / "car"
    assert cli.main(["generate", "-q", "--out", str(out), "scene.family=car", "envs=1", "paths_per_env=1",
                     "expert_kind=roadmap"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "expert_kind=control" in err and "roadmap" in err
    assert not (out / "manifest.json").exists()


def test_fallback_counted(tmp_path):
    # 3 roadmap vertices, no growth: most queries need the OMPL fallback
    extra = ["roadmap.n=3", "roadmap.grow=0", "roadmap.fallback_iterations=300", "envs=1", "paths_per_env=4",
             "roadmap.envs_per_batch=1", "scene.blocks=14", "scene.block_size=8", "min_distance=30"]
    ds = run(tmp_path / "fb", extra)
    st = json.loads((tmp_path / "fb" / "stats.json").read_text())["envs"]["0"]["roadmap"]
    planners = [m["planner"] for m in ds.env(0).meta]
    assert st["fallbacks"] > 0 and st["fallback_solved"] == sum(p.endswith("/RRTstar") for p in planners)
    off = run(tmp_path / "off", [*extra, "roadmap.fallback=false"])
    c = off.manifest["counts"]
    assert c["planner_failures"] >= st["fallbacks"] - st["fallback_solved"] and c["planner_failures"] > 0
    assert all(m["planner"] == "RoadmapPRMstar" for m in off.env(0).meta)


def test_jax_core_matches_reference():
    rng = np.random.default_rng(0)
    space = Space("SE2", (0.0, 0.0), (4.0, 4.0))
    x = space.sample(rng, 60)[None]
    ok = np.ones((1, 60), dtype=bool)
    ok[0, 5] = False
    idx, dist = rg.knn(space, x, ok, x, 5)
    full = space.distance(x[0][:, None], x[0][None])
    full[:, 5] = np.inf
    assert np.allclose(np.sort(full, axis=1)[:, :5], dist[0], atol=1e-5)
    assert 5 not in idx[0]
    # Bellman-Ford sweeps against Dijkstra on a kNN graph
    u = np.repeat(np.arange(60), 5)
    v = idx[0].reshape(-1)
    keep = u != v
    key = np.unique(np.minimum(u, v)[keep] * 60 + np.maximum(u, v)[keep])
    u, v = key // 60, key % 60
    w = space.distance(x[0][u], x[0][v])
    d_ref, _ = rg.shortest_paths_scipy(60, u, v, w, np.array([0, 7]))
    nbr, wt = rg.in_neighbours(60, u, v, w)
    init = np.full((2, 60), np.inf)
    init[0, 0] = init[1, 7] = 0.0
    d_jax, pred = rg.shortest_paths_jax(nbr[None], wt[None], init[None])
    fin = np.isfinite(d_ref)
    assert np.array_equal(fin, np.isfinite(d_jax[0]))
    assert np.allclose(d_ref[fin], d_jax[0][fin], rtol=1e-5)
    assert pred[0, 0, 0] == -1


def test_halton_sampler_in_bounds_and_seeded():
    space = Space("SE3", (0.0, 0.0, 0.0), (1.0, 2.0, 3.0))
    a = rg.sample_states(space, np.random.default_rng(1), 64, "halton")
    b = rg.sample_states(space, np.random.default_rng(1), 64, "halton")
    assert np.array_equal(a, b) and space.in_bounds(a).all()
    assert np.allclose(np.linalg.norm(a[:, 3:], axis=1), 1.0)
    assert prm_k_grows()


def prm_k_grows() -> bool:
    return rg.prm_star_k(100, 3) < rg.prm_star_k(10_000, 3)


def test_jax_validity_adapter_pads_and_slices():
    import jax.numpy as jnp

    def free(env, q):  # a disc of radius 1 + env around the origin is blocked
        return jnp.linalg.norm(q, axis=-1) > 1.0 + env

    v = rg.JaxValidity(free, chunk=64)
    q = np.random.default_rng(0).uniform(-3, 3, size=(150, 2))
    env = np.arange(150) % 2
    assert np.array_equal(v.valid(env, q), np.linalg.norm(q, axis=1) > 1.0 + env)
    space = Space("Rn", (-3.0, -3.0), (3.0, 3.0))
    a, b = np.array([[-2.5, 0.0], [-2.5, 2.5]]), np.array([[2.5, 0.0], [2.5, 2.5]])
    assert rg.motions_valid(space, v, np.zeros(2, dtype=np.int64), a, b, 0.01).tolist() == [False, True]


@pytest.mark.parametrize("family", ["c3d", "rigid2d", "cleaning_robot"])
def test_other_geometric_families(tmp_path, family):
    out = tmp_path / family
    ds = mjxplan.generate(None, out=out, progress=False,
                          overrides=[f"scene.family={family}", "envs=1", "paths_per_env=3", "expert_kind=roadmap",
                                     "roadmap.n=120", "roadmap.shortcut_passes=5", "roadmap.fallback_iterations=200"])
    assert ds.manifest["counts"]["paths"] == 3
    assert cli.main(["verify", str(out)]) == 0


def test_kautham_problem(tmp_path):
    problem = Path(__file__).resolve().parent / "fixtures" / "kautham" / "problems" / "r2" / "r2.xml"
    out = tmp_path / "k"
    ds = mjxplan.generate(None, out=out, progress=False,
                          overrides=["scene.family=kautham", f"scene.problem={problem}", "envs=1", "paths_per_env=3",
                                     "expert_kind=roadmap", "roadmap.n=150", "roadmap.fallback_iterations=200"])
    assert ds.manifest["counts"]["paths"] == 3
    assert cli.main(["verify", str(out)]) == 0
