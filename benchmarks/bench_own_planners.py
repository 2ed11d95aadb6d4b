"""Our own planners (experts/own: LazyRRT, TRRT, EST, SBL, pRRT) against OMPL's RRT, same problem, same run.

    python benchmarks/bench_own_planners.py [FILE] [--runs N] [--time-limit S] [--planners A,B] [--param NAME=V]

FILE: a Kautham problem (default: ../shared/kautham-more's Cube_Maze_R2 LazyRRT demo). Each
planner runs the file's query with the file's parameters where the planner has them (Range,
Goal Bias, ...; Kautham's defaults otherwise; --param overrides one of the file's Kautham
parameters, e.g. --param Range=0.02), seeds 0..N-1, under one time limit. Prints the
solve rate, median planning+simplification time, mean states checked and the median time
as a ratio of OMPL RRT's (the baseline, measured in the same run).
"""
from __future__ import annotations

import argparse
import logging
import statistics
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # this checkout's mjxplan
DEFAULT = ROOT.parent / "shared" / "kautham-more" / "demos" / "OMPL_geo_demos" / "Cube_Maze_R2" / \
    "OMPL_LazyRRT_bigcube-maze2D_R2.xml"
PLANNERS = ("RRT", "LazyRRT", "TRRT", "EST", "SBL", "pRRT")


def run(file: Path, runs: int, time_limit: float, planners=PLANNERS, overrides=None) -> list[dict]:
    from mjxplan.kautham.planners import kautham_parameters
    from mjxplan.kautham.service import open_problem

    p = open_problem(file)
    meta = p.scene.meta.get("planner") or {}
    params = {**meta.get("parameters", {}), **(overrides or {})}
    rows = []
    for name in ("RRT",) + tuple(n for n in planners if n != "RRT"):  # the baseline first
        p.config = kautham_parameters({"name": name, "parameters": params}, p.config)[0]
        p.set_planner_parameter("time_limit", time_limit)
        times, checks, solved = [], [], 0
        for seed in range(runs):
            p.solve(seed=seed)
            r = p.result
            solved += r.solved
            times.append(r.time)
            checks.append(r.checks)
        rows.append({"planner": name, "params": dict(p.config.params), "solved": solved, "runs": runs,
                     "median_s": statistics.median(times), "checks": statistics.mean(checks)})
    base = rows[0]["median_s"]
    for r in rows:
        r["ratio"] = r["median_s"] / base if base > 0 else float("nan")
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("file", nargs="?", type=Path, default=DEFAULT)
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--time-limit", type=float, default=20.0)
    ap.add_argument("--planners", default=",".join(PLANNERS), help="comma-separated (OMPL RRT always runs)")
    ap.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                    help="override one of the file's Kautham parameters (repeatable), e.g. Range=0.02")
    a = ap.parse_args()
    overrides = dict(kv.split("=", 1) for kv in a.param)
    logging.getLogger("mjxplan").setLevel(logging.ERROR)  # skipped-parameter notes, once per planner
    rows = run(a.file, a.runs, a.time_limit, tuple(a.planners.split(",")), overrides)
    extra = "".join(f", {k}={v}" for k, v in overrides.items())
    print(f"{a.file.name}{extra}: {a.runs} seeds, time limit {a.time_limit:g} s; ratio = median time / OMPL RRT's")
    print("| planner | params | solved | median s | mean checks | x RRT time |\n| --- | --- | ---: | ---: | ---: | ---: |")
    for r in rows:
        params = ", ".join(f"{k}={v:g}" for k, v in r["params"].items())
        print(f"| {r['planner']} | {params} | {r['solved']}/{r['runs']} | {r['median_s']:.3f} | "
              f"{r['checks']:,.0f} | {r['ratio']:.2f} |")


if __name__ == "__main__":
    main()
