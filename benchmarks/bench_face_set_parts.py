"""Collision checks of a Kautham problem whose Inventor meshes hold several parts in one face set, three ways,
measured in the same run: one hull per face set (the baseline: mjxplan before 2026-12-22), every connected
part its own hull, and the parts less those inside a larger part's hull (what mjxplan does now).

    python benchmarks/bench_face_set_parts.py PROBLEM.xml [--states 20000] [--repeats 3]

Prints one JSON line per way (robot geoms, free fraction of the same uniform states, best µs per check on the
CPU checker), then the ratios against the baseline. Kautham's F16 demo is the case that made it: its
`f16-a.wrl` draws 28 parts (fuselage, wings, tail, details) in one IndexedFaceSet.
"""
from __future__ import annotations

import argparse
import json
import logging
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def measure(problem: str, way: str, states: int, repeats: int) -> dict:
    from mjxplan.formats import meshes

    keep = meshes._face_set_parts, meshes._outside_hulls
    try:
        if way == "one hull per face set":
            meshes._face_set_parts = lambda g, path: [g]
        elif way == "every part":
            meshes._outside_hulls = lambda geoms: geoms
        from mjxplan.collision.checker import Checker
        from mjxplan.kautham import problem_file

        scene = problem_file.load(problem)
    finally:
        meshes._face_set_parts, meshes._outside_hulls = keep
    checker = Checker(scene, backend="cpu")
    q = scene.space.sample(np.random.default_rng(0), states)
    checker.valid(q[:100])  # warm-up
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        free = checker.valid(q)
        best = min(best, time.perf_counter() - t0)
    return {"way": way, "robot_geoms": len(scene.robot.geoms), "free": float(free.mean()),
            "us_per_check": round(1e6 * best / states, 2)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("problem")
    ap.add_argument("--states", type=int, default=20000)
    ap.add_argument("--repeats", type=int, default=3)
    a = ap.parse_args()
    logging.basicConfig(level=logging.WARNING)
    rows = [measure(a.problem, w, a.states, a.repeats)
            for w in ("one hull per face set", "every part", "parts outside larger hulls")]
    for r in rows:
        print(json.dumps(r), flush=True)
    base = rows[0]["us_per_check"]
    print(json.dumps({"cost_ratio_vs_one_hull": {r["way"]: round(r["us_per_check"] / base, 2) for r in rows[1:]}}))


if __name__ == "__main__":
    main()
