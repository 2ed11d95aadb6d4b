"""The neural planner and MPNet training on one GPU: every figure of issue 13 in one run (JSON lines).

    python benchmarks/gpu_planner.py [--model CKPT --data NATIVE] [--dump DIR] [--small]

Stages, each in its own process with its own time-out (a compile that hangs
is reported, not waited for), printing one JSON object per line as it goes:

  build   without --model/--data: a small s2d dataset (OMPL expert paths on
          the CPU) and an MPNet-sized model trained on it for a few epochs;
  plan    the vmapped planner at --lanes lanes (MPNet's 80 steps, --attempts
          replanning attempts): compile seconds, queries/s over --queries
          random unseen queries, neural-only success; then the same with
          PlannerConfig.refine: compile seconds, queries/s, path cost before
          and after refinement (successful paths, mean and ratio);
  cpu     the CPU planner (JAX_PLATFORMS=cpu, driver=map) on the first
          --cpu-queries of the same queries: success on both, same queries;
  train   training samples/s at batch 100 with flat_optimizer off and on,
          against the eager PyTorch loop (benchmarks/torch_baseline.py) on
          the same device in the same run (bench_mpnet's training bench).

Compile diagnostics: every stage's stderr is scanned for XLA's slow-compile
alarms ("Very slow compile", "slow compile", "Constant folding ... took"),
reported in the stage's `xla_alarms`; `--dump DIR` runs the plan stage with
XLA_FLAGS=--xla_dump_to=DIR/plan --xla_dump_hlo_as_text (the fusions the
alarms name are the `fusion.N` computations of the dumped modules).
--small runs the whole script at toy sizes (minutes on a 2-core CPU).
"""
from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
ALARM = re.compile(r"(very slow compile|slow compile|constant folding.*took|took \d+(\.\d+)?\s*(m|min|s)\b.*fusion)", re.IGNORECASE)


def emit(obj) -> None:
    print(json.dumps(obj), flush=True)


# -- stages (worker mode) --------------------------------------------------------------

def _planner(a, refine: bool, driver: str, lanes: int):
    from mjxplan import config as cfglib
    from mjxplan.networks import load_model
    from mjxplan.networks.mpnet.config import PlannerConfig
    from mjxplan.networks.mpnet.data import NativeData
    from mjxplan.networks.mpnet.planner import NeuralPlanner

    model, data = load_model(a.model), NativeData.open(a.data)
    split = data.split(a.split)
    scenes = data.scenes(split.env_index)
    over = [f"driver={driver}", f"batch={lanes}", f"steps={a.steps}", f"attempts={a.attempts}",
            f"refine={'true' if refine else 'false'}", *a.planner]
    return NeuralPlanner(model, scenes, split.clouds, cfglib.apply_overrides(PlannerConfig(), over)), scenes, over


def _queries(scenes, n):
    from benchmarks.bench_mpnet import random_queries

    return random_queries(scenes, n, seed=0)


def stage_plan(a) -> None:
    import jax
    import numpy as np

    res = {}
    for refine in (False, True):
        planner, scenes, over = _planner(a, refine, "vmap", a.lanes)
        env, starts, goals = _queries(scenes, a.queries)
        out = {"stage": "plan", "refine": refine, "overrides": over, "device": jax.devices()[0].device_kind,
               "lanes": a.lanes, "queries": a.queries}
        out["compile_seconds"] = planner.warmup(a.queries)
        emit({**out, "status": "compiled"})
        runs = [planner.plan(env, starts, goals) for _ in range(a.repeats)]
        r = runs[-1]
        ok = r.success
        out.update(seconds=[x.seconds for x in runs], queries_per_second=a.queries / min(x.seconds for x in runs),
                   neural_success=float(ok.mean()), causes=r.causes(), steps_mean=float(r.steps.mean()),
                   checks_mean=float(r.checks.mean()))
        if refine and ok.any():
            before, after = r.unrefined_cost[ok], r.cost[ok]
            out.update(cost_before=float(before.mean()), cost_after=float(after.mean()),
                       cost_ratio_after_before=float(np.mean(after / before)))
            ver = planner.verify(env, r)  # dense CPU float64 re-check of the refined paths
            out["refined_success_after_dense_check"] = float(ver.mean())
        res[refine] = r
        emit(out)
        if not refine:
            np.savez(Path(a.work) / "gpu_success.npz", success=ok, cost=r.cost)
    if res[False].success.any() and res[True].success.any():
        both = res[False].success & res[True].success
        emit({"stage": "plan", "refinement_cost_ratio_same_queries":
              float(np.mean(res[True].cost[both] / res[False].cost[both]))})


def stage_cpu(a) -> None:
    import jax
    import numpy as np

    planner, scenes, over = _planner(a, False, "map", a.lanes)
    env, starts, goals = _queries(scenes, a.queries)
    n = min(a.cpu_queries, a.queries)
    t0 = time.perf_counter()
    r = planner.plan(env[:n], starts[:n], goals[:n], batch=n)
    emit({"stage": "cpu", "device": jax.devices()[0].device_kind, "queries": n, "overrides": over,
          "seconds_with_compile": time.perf_counter() - t0, "cpu_neural_success": float(r.success.mean())})
    np.savez(Path(a.work) / "cpu_success.npz", success=r.success)


def stage_train(a) -> None:
    from benchmarks import bench_mpnet

    small = dict(hidden=[64, 32], enet=[32], cloud_points=50) if a.small else {}
    for flat in (False, True):
        ns = argparse.Namespace(**{**dict(
            pairs=a.train_pairs, envs=100, batch=100, epochs=2, rng="threefry2x32", unroll=1, flat_optimizer=flat,
            xla_option=[], torch_epochs=1, torch_timeout=120.0, no_torch=False, torch_tf32=False, end_to_end=False,
            dim=2, cloud_points=1400, hidden=[1280, 1024, 896, 768, 512, 384, 256, 256, 128, 64, 32],
            enet=[512, 256, 128]), **small})
        r = bench_mpnet.bench_training(ns)
        emit({"stage": "train", "flat_optimizer": flat, "batch": 100, **{k: r.get(k) for k in (
            "jax_samples_per_second", "torch_samples_per_second", "ratio", "epoch_seconds",
            "first_epoch_seconds_with_compile", "pnet_params", "torch_error")}})


def stage_build(a) -> None:
    from mjxplan.networks import train
    from mjxplan.networks.mpnet.config import ModelConfig, TrainConfig
    from mjxplan.networks.mpnet.testing import make_native

    work = Path(a.work)
    t0 = time.perf_counter()
    if a.small:
        native = make_native(work, family="s2d", seen=2, unseen=2, paths=(8, 1, 1, 4), cloud_points=60, seed=1)
        mc, epochs = ModelConfig(enet_layers=(32,), latent=4, pnet_layers=(32, 16)), 5
    else:
        native = make_native(work, family="s2d", seen=8, unseen=4, paths=(40, 2, 2, 10), cloud_points=1400, seed=1)
        mc, epochs = ModelConfig(), a.train_epochs
    gen = time.perf_counter() - t0
    t0 = time.perf_counter()
    r = train(TrainConfig(data=str(native), model=mc, epochs=epochs, progress=False, checkpoint_every=epochs,
                          learning_rate=0.05 if a.small else 0.01), work / "ckpt")
    emit({"stage": "build", "generate_seconds": gen, "train_seconds": time.perf_counter() - t0, "epochs": epochs,
          "final_train_loss": r.history[-1]["train_loss"], "model": str(work / "ckpt"), "data": str(native)})


STAGES = {"build": stage_build, "plan": stage_plan, "cpu": stage_cpu, "train": stage_train}


# -- the driver -------------------------------------------------------------------------

def run_stage(name, argv, timeout, env=None, tmp=None) -> dict:
    err_path = Path(tmp) / f"{name}.err"
    t0 = time.perf_counter()
    with open(err_path, "w") as err:
        proc = subprocess.Popen([sys.executable, __file__, *argv, "--stage", name], stdout=subprocess.PIPE,
                                stderr=err, text=True, env=env, cwd=ROOT)
        lines = []
        timer = threading.Timer(timeout, proc.kill)  # a compile that prints nothing is still cut off
        timer.start()
        try:
            for line in proc.stdout:  # stream as it goes
                if line.startswith("{"):
                    print(line, end="", flush=True)
                    lines.append(json.loads(line))
            proc.wait()
        finally:
            timer.cancel()
        if proc.returncode == 0:
            status = "ok"
        elif time.perf_counter() - t0 >= timeout:
            status = f"timed out after {timeout:.0f} s"
        else:
            status = f"failed (exit {proc.returncode})"
    text = err_path.read_text(errors="replace")
    alarms = [ln.strip()[:400] for ln in text.splitlines() if ALARM.search(ln)][:20]
    summary = {"stage": name, "status": status, "wall_seconds": round(time.perf_counter() - t0, 1),
               "xla_alarms": alarms}
    if status != "ok":
        summary["stderr_tail"] = text.strip().splitlines()[-5:]
    emit(summary)
    return {"lines": lines, **summary}


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--model", help="trained checkpoint (default: build a small s2d one)")
    p.add_argument("--data", help="native directory of the model's family")
    p.add_argument("--split", default="test_unseen")
    p.add_argument("--lanes", type=int, default=4096)
    p.add_argument("--queries", type=int, default=16384)
    p.add_argument("--steps", type=int, default=80, help="PNet steps of the first plan (MPNet: 80)")
    p.add_argument("--attempts", type=int, default=30, help="replanning attempts (30: chosen on s2d's val split)")
    p.add_argument("--repeats", type=int, default=2)
    p.add_argument("--cpu-queries", type=int, default=512)
    p.add_argument("--train-pairs", type=int, default=100_000)
    p.add_argument("--train-epochs", type=int, default=30, help="epochs of the built model")
    p.add_argument("--planner", nargs="*", default=[], help="more PlannerConfig overrides (KEY=VALUE)")
    p.add_argument("--dump", help="XLA dump folder for the plan stage")
    p.add_argument("--plan-timeout", type=float, default=150.0, help="seconds the plan stage may take (compiles included)")
    p.add_argument("--stages", nargs="+", default=["plan", "cpu", "train"], choices=["plan", "cpu", "train"])
    p.add_argument("--small", action="store_true", help="toy sizes, to prove the script on a CPU")
    p.add_argument("--stage", help=argparse.SUPPRESS)
    p.add_argument("--work", help=argparse.SUPPRESS)
    a = p.parse_args(argv)
    if a.small:
        a.lanes, a.queries, a.steps, a.attempts = min(a.lanes, 32), min(a.queries, 64), min(a.steps, 10), min(a.attempts, 2)
        a.cpu_queries, a.train_pairs, a.repeats = min(a.cpu_queries, 32), min(a.train_pairs, 2000), 1
        if not a.stage:  # the stages get the parent's --planner list
            a.planner = ["max_nodes=32", "refine_nodes=16", *a.planner]
    if a.stage:
        STAGES[a.stage](a)
        return
    t_start = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp) / "work"
        work.mkdir()
        base = ["--split", a.split, "--lanes", str(a.lanes), "--queries", str(a.queries), "--steps", str(a.steps),
                "--attempts", str(a.attempts), "--repeats", str(a.repeats), "--cpu-queries", str(a.cpu_queries),
                "--train-pairs", str(a.train_pairs), "--train-epochs", str(a.train_epochs), "--work", str(work),
                "--planner", *a.planner] + (["--small"] if a.small else [])
        if not (a.model and a.data):
            b = run_stage("build", base, 80 if not a.small else 600, tmp=tmp)
            if b["status"] != "ok" or not b["lines"]:
                return
            a.model, a.data = b["lines"][-1]["model"], b["lines"][-1]["data"]
        base += ["--model", a.model, "--data", a.data]
        env = dict(os.environ)
        cpu_env = dict(env, JAX_PLATFORMS="cpu")
        cpu = None
        if "cpu" in a.stages:  # CPU-only work: runs beside the plan stage's GPU work
            err = open(Path(tmp) / "cpu.err", "w")
            cpu = subprocess.Popen([sys.executable, __file__, *base, "--stage", "cpu"], stdout=subprocess.PIPE,
                                   stderr=err, text=True, env=cpu_env, cwd=ROOT)
        if "plan" in a.stages:
            penv = dict(env)
            if a.dump:
                penv["XLA_FLAGS"] = (env.get("XLA_FLAGS", "") + f" --xla_dump_to={Path(a.dump) / 'plan'}"
                                     " --xla_dump_hlo_as_text").strip()
            run_stage("plan", base, a.plan_timeout if not a.small else 900, env=penv, tmp=tmp)
        if cpu is not None:
            try:
                out, _ = cpu.communicate(timeout=60 if not a.small else 600)
                for line in out.splitlines():
                    if line.startswith("{"):
                        print(line, flush=True)
            except subprocess.TimeoutExpired:
                cpu.kill()
                cpu.communicate()
                emit({"stage": "cpu", "status": "timed out"})
            import numpy as np

            g, c = work / "gpu_success.npz", work / "cpu_success.npz"
            if g.is_file() and c.is_file():
                cs = np.load(c)["success"]
                gs = np.load(g)["success"][: len(cs)]
                emit({"stage": "compare", "queries": len(cs), "vmap_success": float(gs.mean()),
                      "cpu_success": float(cs.mean()), "difference_points": 100 * float(gs.mean() - cs.mean()),
                      "same_outcome": float(np.mean(gs == cs))})
        if "train" in a.stages:
            run_stage("train", base, 70 if not a.small else 600, env=env, tmp=tmp)
    emit({"stage": "done", "total_seconds": round(time.perf_counter() - t_start, 1)})


if __name__ == "__main__":
    main()
