"""Kautham's synergy demo: our FOSRRTstar (the file's planner) against plain RRT* (the baseline), same run.

    python benchmarks/bench_synergy.py [--seeds 5] [--time-limit S]

Both plan the file's query within the file's own limit (2 s), seed by seed. Printed per planner:
solved runs, mean path length, and the mean upstream cost of the path under the file's synergy tree
(experts.own.fos.upstream_cost: 0 when moving with the synergies' vector field), with FOS / RRT*
ratios. RRT* minimises length, FOSRRTstar the upstream cost.
"""
from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # this checkout's mjxplan
DEMO = ROOT.parent / "shared" / "kautham-more" / "demos" / "OMPL_geo_demos" / "Synergies" / "artificialRRTStar.xml"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--time-limit", type=float, default=None, help="default: the file's own")
    args = ap.parse_args()
    logging.getLogger("mjxplan").setLevel(logging.ERROR)
    from mjxplan.experts.own.fos import upstream_cost
    from mjxplan.kautham.solve import solve_problem
    from mjxplan.kautham.synergy import read_synergy_tree

    rows = {}
    for planner in (None, "RRTstar"):  # None: the file's own, omplFOSRRTStar
        solved, length, upstream, name, limit = 0, [], [], "", 0.0
        for seed in range(args.seeds):
            p = solve_problem(DEMO, planner=planner, time_limit=args.time_limit, seed=seed)
            name, limit, r = p.config.planner, p.config.time_limit, p.result
            tree = read_synergy_tree(p._scene.meta["planner"]["synergy_tree"])
            seg = p.config.resolution * p._scene.space.max_extent
            if r.solved:
                solved += 1
                length.append(r.cost)
                upstream.append(float(upstream_cost(tree, r.path[:-1], r.path[1:], seg).sum()))
        rows[name] = (solved, float(np.mean(length)) if length else float("nan"),
                      float(np.mean(upstream)) if upstream else float("nan"))
        print(f"{name:<11} solved {solved}/{args.seeds} in {limit:g} s   path length {rows[name][1]:.3f}   "
              f"upstream cost {rows[name][2]:.3f}")
    fos, base = rows["FOSRRTstar"], rows["RRTstar"]
    print(f"FOSRRTstar / RRTstar: upstream cost x{fos[2] / base[2]:.2f}, path length x{fos[1] / base[1]:.2f}")


if __name__ == "__main__":
    main()
