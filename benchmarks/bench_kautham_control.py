"""Kautham's car demo under its own 2 s: OMPL's control RRT (one Python callback per propagation
step) vs RRTB (the same RRT, batches of motions propagated in lock-step, exact batched nearest
neighbours, numpy planar collision checks; experts/kinobatch.py), measured in the same run.

    python benchmarks/bench_kautham_control.py [--time 2] [--seeds 10] [--planners RRT,RRTB]

Prints one JSON line per (planner, seed): wall time, solved (exactly, within the limit), checked states/s (every propagated
state is checked once), iterations; then one summary line per planner (solved within the limit,
mean states/s) and the ratio of RRTB's rate to OMPL's. Needs ../shared/kautham.
"""
from __future__ import annotations

import argparse
import json
import logging
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
CAR = ROOT.parent / "shared" / "kautham" / "demos" / "OMPL_ctrl_demos" / "Table_Rooms_SE2" / \
    "OMPL_cRRTcar_table_rooms_SE2_easy.xml"


def measure(ex, problem, seed: int, limit: float) -> dict:
    q = problem.scene.query
    c0, p0 = ex.prop.checks, time.process_time()
    r = ex.solve(q.start, q.goal, seed)
    cpu = time.process_time() - p0
    states = ex.prop.checks - c0
    return {"planner": ex.config.planner, "seed": seed, "time": round(r.time, 3), "cpu": round(cpu, 3),
            "solved": bool(r.solved and r.time <= limit), "states_per_s": round(states / r.time), "iterations": r.iterations,
            "goal_distance": round(float(r.goal_distance), 2)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--time", type=float, default=2.0)
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--planners", default="RRT,RRTB")
    a = ap.parse_args(argv)
    logging.basicConfig(level=logging.ERROR)
    if not CAR.is_file():
        print(json.dumps({"skipped": f"{CAR} absent"}))
        return 0
    from mjxplan.experts.control import make_control_expert
    from mjxplan.kautham.planners import control_config_from_kautham
    from mjxplan.kautham.service import open_problem

    p = open_problem(CAR)
    summary = {}
    for planner in a.planners.split(","):
        cfg = control_config_from_kautham(p.scene.meta["planner"], planner=planner, time_limit=a.time)
        ex = make_control_expert(p.checker, cfg)
        rows = []
        for s in range(a.seeds):
            rows.append(measure(ex, p, s, a.time))
            print(json.dumps(rows[-1]), flush=True)
        summary[planner] = {"solved": sum(r["solved"] for r in rows), "seeds": len(rows),
                            "states_per_s": round(sum(r["states_per_s"] for r in rows) / len(rows))}
        print(json.dumps({"planner": planner, **summary[planner]}), flush=True)
    if "RRT" in summary and "RRTB" in summary:
        print(json.dumps({"ratio_states_per_s": round(summary["RRTB"]["states_per_s"] / summary["RRT"]["states_per_s"], 1),
                          "solved_within_limit": {k: f"{v['solved']}/{v['seeds']}" for k, v in summary.items()}}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
