"""The Ray executor: same shards as the local pool, retries of killed workers, resume after a killed driver.

The Ray tests share one local cluster started here (`ray.init(num_cpus=2)`);
they skip, with the reason, only when Ray is not installed. The config and
missing-Ray tests run without a cluster.
"""
import json
import os
import signal
import subprocess
import sys
import threading
import time
from importlib.util import find_spec
from pathlib import Path

import pytest

import mjxplan
from mjxplan import cli
from mjxplan.errors import UserError
from mjxplan.generation.config import identity, load_config, resolve
from mjxplan.generation.verify import verify

from tests.test_generate import TINY, _alive, shard_bytes  # the same tiny work as the local pool's tests

ROOT = Path(__file__).resolve().parents[1]
needs_ray = pytest.mark.skipif(find_spec("ray") is None, reason='Ray is not installed (pip install -e ".[ray]")')


def data_part(root: Path) -> dict:
    """The manifest without the keys that say how the run went (workers, executor, ray)."""
    m = json.loads((root / "manifest.json").read_text())
    m["config"] = identity(m["config"])
    return m


@pytest.fixture(scope="module")
def cluster():
    """One local Ray cluster for the module's Ray tests; yields its address (HOST:PORT) for other drivers."""
    import ray

    ray.init(num_cpus=2, include_dashboard=False, logging_level="warning")
    try:
        yield ray.get_runtime_context().gcs_address
    finally:
        ray.shutdown()


@pytest.fixture(scope="module")
def ref(tmp_path_factory):
    """The local pool's dataset, the reference every Ray run must reproduce."""
    out = tmp_path_factory.mktemp("ref") / "ds"
    mjxplan.generate(load_config(None, TINY + ["workers=2"]), out=out, progress=False)
    return out


def _ray_run(out, *extra):
    return mjxplan.generate(load_config(None, TINY + ["executor=ray", *extra]), out=out, progress=False)


# -- no cluster needed -------------------------------------------------------------

def test_executor_and_ray_settings_are_not_part_of_the_data():
    local = resolve(load_config(None, TINY))
    on_ray = resolve(load_config(None, TINY + ["executor=ray", "ray.num_cpus=2", "ray.address=10.0.0.1:6379"]))
    assert local.identity() == on_ray.identity()
    assert on_ray.to_json()["executor"] == "ray" and on_ray.to_json()["ray"]["num_cpus"] == 2.0
    assert local.workers >= 1 and on_ray.workers == 0  # 0 on Ray: the cluster's size decides
    assert resolve(load_config(None, TINY + ["seed=12"])).identity() != local.identity()


@pytest.mark.parametrize("args, key", [
    (["ray.num_cpus=-1"], "'ray.num_cpus'"), (["ray.num_gpus=-0.5"], "'ray.num_gpus'"),
    (["ray.max_retries=-1"], "'ray.max_retries'"), (["ray.num_cpus=0"], "'ray.num_cpus'"),
    (["ray.address="], "'ray.address'"), (["executor=nope"], "'executor'"), (["ray.nope=1"], "'ray.nope'"),
])
def test_bad_ray_settings_are_one_line_exit_2_and_write_nothing(tmp_path, capsys, args, key):
    out = tmp_path / "never"
    assert cli.main(["generate", "-q", "--out", str(out), "envs=1", "paths_per_env=1", "executor=ray", *args]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("mjxplan generate: error:") and "\n" not in err and key in err
    assert not out.exists()


def test_missing_ray_is_one_line_saying_how_to_install(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` now raises ImportError, as without the package
    out = tmp_path / "never"
    assert cli.main(["generate", "-q", "--out", str(out), "envs=1", "paths_per_env=1", "executor=ray"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "Ray" in err and 'pip install -e ".[ray]"' in err
    assert not out.exists()


@needs_ray
def test_no_cluster_at_auto_is_one_line(tmp_path, monkeypatch):
    import ray

    if ray.is_initialized() or Path("/tmp/ray/ray_current_cluster").exists():
        pytest.skip("a Ray cluster is running here (auto would find it)")
    from mjxplan.generation.ray_executor import connect

    monkeypatch.delenv("RAY_ADDRESS", raising=False)  # auto: no `ray start` cluster here
    cfg = resolve(load_config(None, ["executor=ray", "ray.address=auto"]))
    with pytest.raises(UserError) as e:
        connect(cfg.ray)
    assert "\n" not in str(e.value) and "ray start --head" in str(e.value)


# -- on the module's cluster -----------------------------------------------------------

@needs_ray
@pytest.mark.slow
def test_tasks_import_this_checkout(cluster):
    import ray

    @ray.remote(num_cpus=1)
    def where():
        import mjxplan as m

        return m.__file__

    assert ray.get(where.remote()) == mjxplan.__file__


@needs_ray
@pytest.mark.slow
@pytest.mark.parametrize("workers", [1, 2])
def test_ray_shards_are_byte_identical_to_the_local_pool(cluster, ref, tmp_path, workers):
    out = tmp_path / "ray"
    ds = _ray_run(out, f"workers={workers}")
    assert ds.complete and shard_bytes(out) == shard_bytes(ref) and len(shard_bytes(out)) == 3
    assert data_part(out) == data_part(ref)
    m = json.loads((out / "manifest.json").read_text())
    assert m["config"]["executor"] == "ray" and m["config"]["workers"] == workers
    run = ds.stats["runs"][-1]
    assert run["executor"] == "ray" and run["workers"] == workers and run["paths"] == m["counts"]["paths"]
    assert json.loads((ref / "manifest.json").read_text())["config"]["executor"] == "local"


@needs_ray
@pytest.mark.slow
def test_the_event_stream_is_the_local_pools(cluster):
    from mjxplan.generation.executors import make_executor

    # environments of about a second each, one at a time: the reports actor is up before the last one ends
    rcfg = resolve(load_config(None, TINY + ["paths_per_env=200", "executor=ray"]))
    pool = make_executor("ray", rcfg, 1)
    pool.progress_every = 0.0  # a report per query: some arrive while their environment runs
    events = list(pool.run([0, 1, 2]))
    assert events[0] == ("ready", None) and [e[0] for e in events].count("ready") == 1
    done = [e[1] for e in events if e[0] == "done"]
    assert sorted(done) == [0, 1, 2] and not [e for e in events if e[0] == "lost"]
    progress = [e for e in events if e[0] == "progress"]
    assert progress, "no progress event reached the driver"
    assert all(0 <= stored <= 200 and failures >= 0 for _, _, stored, failures in progress)
    for env in range(3):
        idx = [i for i, e in enumerate(events) if e[:2] in (("progress", env), ("done", env))]
        assert events[idx[-1]][0] == "done"  # no report after the result
        seen = [events[i][2] for i in idx[:-1]]
        assert seen == sorted(seen)
    quiet = list(make_executor("ray", resolve(load_config(None, TINY + ["ray.progress=false"])), 2).run([0, 1]))
    assert quiet[0] == ("ready", None) and sorted(e[1] for e in quiet if e[0] == "done") == [0, 1]
    assert not [e for e in quiet if e[0] == "progress"]


@needs_ray
@pytest.mark.slow
def test_progress_survives_an_actor_slow_to_start_or_lost(cluster):
    import ray

    from mjxplan.generation.executors import make_executor
    from mjxplan.generation.ray_progress import Reporter

    class SlowReporter(Reporter):
        def __init__(self):
            time.sleep(4.0)  # a loaded machine: every environment (about a second) ends before the actor is up
            super().__init__()

    pool = make_executor("ray", resolve(load_config(None, TINY + ["paths_per_env=200", "executor=ray"])), 1)
    ray.kill(pool.reporter)
    pool.reporter = ray.remote(SlowReporter).options(num_cpus=0).remote()
    pool.progress_every = 0.0
    events = list(pool.run([0, 1, 2]))
    for env in range(3):  # each environment's reports reach the driver, all before its result
        kinds = [e[0] for e in events if e[0] in ("progress", "done") and e[1] == env]
        assert kinds[-1] == "done" and kinds.count("done") == 1 and len(kinds) > 1, (env, kinds)
    events = list(pool.run([0]))  # the first run killed its actor at the end: lost, the run goes on without it
    assert [e[0] for e in events] == ["ready", "done"] and events[1][1] == 0


@needs_ray
@pytest.mark.slow
def test_a_local_run_resumes_on_ray_and_the_manifest_says_so(cluster, ref, tmp_path, monkeypatch):
    out = tmp_path / "mixed"
    monkeypatch.setenv("MJXPLAN_FAULT_CRASH_ENV", "1")  # the local pool loses environment 1
    ds = mjxplan.generate(load_config(None, TINY + ["workers=2"]), out=out, progress=False)
    assert not ds.complete and sorted(ds.manifest["shards"]) == ["0", "2"]
    monkeypatch.delenv("MJXPLAN_FAULT_CRASH_ENV")
    kept = {n: (out / "shards" / n).stat().st_mtime_ns for n in shard_bytes(out)}
    ds = _ray_run(out, "workers=2")
    assert ds.complete and shard_bytes(out) == shard_bytes(ref) and data_part(out) == data_part(ref)
    assert all((out / "shards" / n).stat().st_mtime_ns == t for n, t in kept.items())  # only env 1 was planned
    assert ds.manifest["config"]["executor"] == "ray"
    assert [r["executor"] for r in ds.stats["runs"]] == ["local", "ray"] and ds.stats["runs"][-1]["envs"] == 1


@needs_ray
@pytest.mark.slow
def test_a_worker_killed_mid_task_is_retried_and_the_data_matches(cluster, ref, tmp_path, monkeypatch):
    hold = tmp_path / "hold"
    hold.mkdir()
    monkeypatch.setenv("MJXPLAN_FAULT_HOLD", f"1:{hold}")  # env 1's task writes its pid, then waits for us
    pid_file = hold / "env_1.pid"
    killed, seen = [], []

    def killer():
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            try:
                pid = int(pid_file.read_text())
            except (OSError, ValueError):
                time.sleep(0.02)
                continue
            if pid not in seen:
                seen.append(pid)
            if not killed:
                os.kill(pid, signal.SIGKILL)  # the first attempt dies mid-task
                killed.append(pid)
            elif pid != killed[0]:  # the retry, in another worker process: let it run
                pid_file.unlink()
                return
            time.sleep(0.02)

    t = threading.Thread(target=killer, daemon=True)
    t.start()
    out = tmp_path / "retried"
    ds = _ray_run(out, "workers=2", "ray.max_retries=2")
    t.join(5)
    assert len(killed) == 1 and len(seen) == 2 and seen[1] != seen[0], seen
    assert ds.complete and shard_bytes(out) == shard_bytes(ref) and data_part(out) == data_part(ref)
    assert verify(out, backend="cpu", quiet=True).ok


@needs_ray
@pytest.mark.slow
def test_a_worker_that_always_dies_loses_only_its_environment(cluster, ref, tmp_path, monkeypatch):
    monkeypatch.setenv("MJXPLAN_FAULT_CRASH_ENV", "1")
    out = tmp_path / "lost"
    ds = _ray_run(out, "workers=2", "ray.max_retries=1")
    assert not ds.complete and sorted(ds.manifest["shards"]) == ["0", "2"]
    monkeypatch.delenv("MJXPLAN_FAULT_CRASH_ENV")
    ds = _ray_run(out, "workers=2")
    assert ds.complete and shard_bytes(out) == shard_bytes(ref)


def _cli(out, *args):
    return [sys.executable, "-m", "mjxplan.cli", "generate", "-q", "--out", str(out), *args]


def _env(**extra):
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    env.pop("MJXPLAN_FAULT_HOLD", None)
    env.pop("MJXPLAN_FAULT_CRASH_ENV", None)
    env.update(extra)
    return env


@needs_ray
@pytest.mark.slow
def test_killing_the_driver_and_rerunning_resumes(cluster, ref, tmp_path):
    d, hold = tmp_path / "killed", tmp_path / "hold"
    hold.mkdir()
    args = (*TINY, "workers=1", "executor=ray", f"ray.address={cluster}")
    # environment 2's task holds (after 0 and 1 are written): the driver is killed mid-run, its task running
    proc = subprocess.Popen(_cli(d, *args), env=_env(MJXPLAN_FAULT_HOLD=f"2:{hold}"), stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE)
    deadline = time.monotonic() + 120
    while not (hold / "env_2.pid").is_file():
        assert proc.poll() is None, proc.stderr.read().decode()
        assert time.monotonic() < deadline
        time.sleep(0.01)
    task_pid = int((hold / "env_2.pid").read_text())
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    deadline = time.monotonic() + 30
    while _alive(task_pid) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not _alive(task_pid), "the killed driver's task outlived it"
    m = json.loads((d / "manifest.json").read_text())
    assert not m["complete"] and sorted(m["shards"]) == ["0", "1"]  # it really was interrupted
    kept = {k: v["sha256"] for k, v in m["shards"].items()}
    before = {n: (d / "shards" / n).stat().st_mtime_ns for n in shard_bytes(d)}
    r = subprocess.run(_cli(d, *args), env=_env(), capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    after = json.loads((d / "manifest.json").read_text())
    assert after["complete"] and all(after["shards"][k]["sha256"] == h for k, h in kept.items())
    assert all((d / "shards" / n).stat().st_mtime_ns == t for n, t in before.items())  # not rewritten
    assert shard_bytes(d) == shard_bytes(ref) and data_part(d) == data_part(ref)
    assert not list(d.rglob(".*.tmp*"))


@needs_ray
@pytest.mark.slow
def test_an_evaluation_sweep_on_ray_matches_evaluate(cluster, tmp_path):
    from mjxplan.networks import EvalConfig, evaluate, train
    from mjxplan.networks.mpnet.sweep import evaluate_sweep
    from mjxplan.networks.mpnet.testing import make_native, tiny_planner_config, tiny_train_config

    native = make_native(tmp_path, seen=2, unseen=2, paths=(8, 1, 2, 4), cloud_points=30)
    a = train(tiny_train_config(native, epochs=4, learning_rate=0.05), tmp_path / "a").workdir
    b = train(tiny_train_config(native, epochs=1, seed=1), tmp_path / "b").workdir
    cfg = EvalConfig(planner=tiny_planner_config(hybrid=False), latency_queries=0, examples=0, max_queries=4)
    out = tmp_path / "sweep.json"
    sweep = evaluate_sweep([a, b], native, ["seen", "unseen"], cfg, out=out, executor="ray", progress=False)
    assert json.loads(out.read_text()) == json.loads(json.dumps(sweep)) and sweep["executor"] == "ray"
    assert set(sweep["splits"]) == {"test_seen", "test_unseen"}
    assert all(len(s["models"]) == 2 and s["queries"] == 4 for s in sweep["splits"].values())
    direct = evaluate([a, b], native, "unseen", cfg, progress=False)  # both models in one call, in this process
    got = sweep["splits"]["test_unseen"]
    assert {k: v for k, v in got.items() if k != "models"} == {k: v for k, v in direct.items() if k != "models"}
    for name in ("a", "b"):
        mine, theirs = got["models"][name]["neural"], direct["models"][name]["neural"]
        for key in ("per_query_success", "per_query_cost_ratio", "checks", "steps", "failures"):
            assert mine[key] == theirs[key], (name, key)
