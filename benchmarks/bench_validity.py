"""States checked per second: the batched checker vs a per-state mj_collision loop.

    python benchmarks/bench_validity.py [--states N] [--gpu-states N]

The baseline is what a researcher writes by hand: set qpos, mj_kinematics,
mj_collision, `ncon == 0`, one state per Python call, measured in the same run
on the same host. Scenes: the default cleaning_robot family (4 walls + up to
10 seats) and a 40-obstacle variant (4 walls + 36 seats). Prints one JSON line
per (scene, backend) with checks/s and the ratio to the loop.
"""
from __future__ import annotations

import argparse
import json
import platform
import time

import mujoco
import numpy as np

from mjxplan.scenes import make_family
from mjxplan.validity import BatchChecker, Checker


def loop_rate(checker: Checker, q: np.ndarray) -> float:
    """The per-state loop a user writes by hand (no bounds check, no wrapper)."""
    c = checker.single
    m, d, adr = c.model, mujoco.MjData(c.model), c.qpos_adr[0]
    t0 = time.perf_counter()
    free = 0
    for x in q:
        d.qpos[adr] = x
        mujoco.mj_kinematics(m, d)
        mujoco.mj_collision(m, d)
        free += d.ncon == 0
    return len(q) / (time.perf_counter() - t0)


def best_of(fn, repeats=3) -> float:
    return max(fn() for _ in range(repeats))


def main() -> None:
    import jax

    ap = argparse.ArgumentParser()
    ap.add_argument("--states", type=int, default=20000, help="states for the CPU measurements")
    ap.add_argument("--gpu-states", type=int, default=1 << 20, help="states per batch on an accelerator")
    ap.add_argument("--envs", type=int, default=64, help="environments in the MJX batch")
    args = ap.parse_args()
    backend = jax.default_backend()
    device = jax.devices()[0].device_kind if backend != "cpu" else platform.processor() or platform.machine()
    rng = np.random.default_rng(0)
    for label, params in (("cleaning_robot", {}), ("cleaning_robot_40", {"seats_min": 36, "seats_max": 36})):
        family = make_family("cleaning_robot", **params)
        scenes = [family.sample(s) for s in range(args.envs)]
        checker = Checker(scenes[0], backend="cpu")
        q = scenes[0].space.sample(rng, args.states)
        base = best_of(lambda: loop_rate(checker, q))
        checker.valid(q[:1000])  # compile the multi-copy model outside the timing

        def cpu_rate():
            t0 = time.perf_counter()
            checker.valid(q)
            return len(q) / (time.perf_counter() - t0)

        rows = [("cpu_batched", best_of(cpu_rate))]
        bc = BatchChecker(scenes)
        n = args.gpu_states if backend != "cpu" else args.states
        env = jax.numpy.asarray(rng.integers(0, args.envs, n).astype(np.int32))
        qq = jax.numpy.asarray(scenes[0].space.sample(rng, n).astype(np.float32))
        bc.valid_jax(env, qq).block_until_ready()  # compile

        def mjx_rate():
            t0 = time.perf_counter()
            bc.valid_jax(env, qq).block_until_ready()
            return n / (time.perf_counter() - t0)

        rows.append(("mjx_" + backend, best_of(mjx_rate)))
        nobs = len(scenes[0].obstacles)
        for name, rate in rows:
            print(json.dumps({"scene": label, "obstacles": nobs, "backend": name, "device": device,
                              "checks_per_s": round(rate), "loop_checks_per_s": round(base),
                              "ratio_vs_loop": round(rate / base, 2)}), flush=True)


if __name__ == "__main__":
    main()
