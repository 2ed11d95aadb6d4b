"""Kautham's KPIECEChainPlanner demo on the physics expert: solve rate and planning time over seeds.

    python benchmarks/bench_kautham_chain.py PATH/demos/OMPL_ode_demos/Chain/k-PMPChain.xml --seeds 10

Each seed plans the file's query with its own planner and parameters (90 s limit), then re-simulates
the controls (`verify_paths`). No baseline: before this the planner was refused (exit 2).
"""
from __future__ import annotations

import argparse
import logging

import numpy as np


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("problem")
    ap.add_argument("--seeds", type=int, default=10)
    args = ap.parse_args()
    logging.disable(logging.WARNING)
    from mjxplan.experts.control import verify_paths
    from mjxplan.kautham.solve import solve_problem

    times, solved = [], 0
    for seed in range(args.seeds):
        p = solve_problem(args.problem, seed=seed)
        r = p.result
        ok = bool(r.solved) and bool(verify_paths(p.scene, r.path[None], r.controls[None], r.durations[None],
                                                  config=p.control_config, states=r.states[None])[0])
        solved += ok
        times.append(r.time)
        print(f"seed {seed}: {'solved' if ok else 'failed'} in {r.time:.2f} s of {p.control_config.time_limit:g} s, "
              f"{len(r.path) if r.solved else 0} waypoints, final link {r.goal_distance:.3f} from the goal")
    print(f"solved {solved}/{args.seeds}; planning time median {np.median(times):.2f} s, max {max(times):.2f} s")


if __name__ == "__main__":
    main()
