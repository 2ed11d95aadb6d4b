"""Kautham's F16 (omplcRRTf16) on an SE3 test problem: propagation rate of the batched plane model against a
one-state-at-a-time loop, and RRTB's solve times against the file's 1 s, measured in the same run.

    python benchmarks/bench_kautham_f16.py [--motions 512] [--seeds 10] [--cap 20]

The problem (written to a temporary folder) is Kautham's F16 universe demo with a URDF box plane among box
obstacles in place of its .dh robot and .iv universe (which Kautham no longer reads): limits +-20 m, the demo's
parameters (PropagationStepSize 0.04, MinDuration 1, MaxDuration 10, ControlBound_Tras 10, ControlBound_Rot 0.6,
Length 5, 1 s) and its query (Init 0.5 0.4 0.8 0 0 0, Goal 0.2 0.2 0.2 0 0 0.75).

Rates: `motions` random valid states, controls and durations; "batched" is
kinobatch.propagate_while_valid (every motion's sub-step states by the closed-form flow in one call, all
checked in one MuJoCo multi-copy batch); "loop" propagates each motion step by step, one state per call
(PlanePropagator.step: OMPL's one callback per propagation step). States/s count checked sub-step states.
Solves: RRTB with the file's parameters, seeds 0..N-1, each up to `cap` s; "within 1 s" counts exact
solutions inside the file's limit. Prints JSON lines, then the ratio.
"""
from __future__ import annotations

import argparse
import json
import logging
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

PLANE = """<?xml version="1.0"?>
<robot name="plane"><link name="body">
  <collision><origin xyz="0 0 0" rpy="0 0 0"/><geometry><box size="1.2 0.3 0.2"/></geometry></collision>
  <collision><origin xyz="-0.1 0 0" rpy="0 0 0"/><geometry><box size="0.3 1.4 0.05"/></geometry></collision>
</link></robot>
"""
BOX = """<?xml version="1.0"?>
<robot name="box"><link name="base"><collision><geometry><box size="1 1 1"/></geometry></collision></link></robot>
"""
DOFS = ("X", "Y", "Z", "X1", "X2", "X3")
CNTR = ("<?xml version=\"1.0\"?>\n<ControlSet><Offset>"
        + "".join(f'<DOF name="plane/{d}" value="0.5"/>' for d in DOFS) + "</Offset>"
        + "".join(f'<Control name="plane/{d.lower()}" eigValue="1.0"><DOF name="plane/{d}" value="1.0"/></Control>'
                  for d in DOFS) + "</ControlSet>\n")
BOXES = ((8.0, (-6, -8, 0)), (8.0, (6, 6, -6)), (6.0, (-10, 6, 8)), (5.0, (-6, -14, -12)))
PARAMS = {"Max Planning Time": 1.0, "Speed Factor": 5, "PropagationStepSize": 0.04, "MinDuration": 1,
          "MaxDuration": 10, "ControlBound_Tras": 10, "ControlBound_Rot": 0.6, "Length": 5}


def write_problem(d: Path) -> Path:
    for sub, name, text in (("robots", "plane.urdf", PLANE), ("obstacles", "box.urdf", BOX),
                            ("controls", "plane_SE3.cntr", CNTR)):
        (d / sub).mkdir(parents=True, exist_ok=True)
        (d / sub / name).write_text(text)
    obst = "".join(f'<Obstacle obstacle="obstacles/box.urdf" scale="{s}"><Home X="{x}" Y="{y}" Z="{z}" WX="0" '
                   f'WY="0" WZ="1" TH="0"/></Obstacle>' for s, (x, y, z) in BOXES)
    params = "".join(f'<Parameter name="{k}">{v}</Parameter>' for k, v in PARAMS.items())
    xml = d / "OMPL_RRT_f16_boxes.xml"
    xml.write_text(f"""<?xml version="1.0"?>
<Problem name="OMPL_RRT_f16_boxes"><Robot robot="robots/plane.urdf" scale="1.0">
<Limits name="X" min="-20" max="20"/><Limits name="Y" min="-20" max="20"/><Limits name="Z" min="-20" max="20"/>
</Robot>{obst}<Controls robot="controls/plane_SE3.cntr"/>
<Planner><Parameters><Name>omplcRRTf16</Name>{params}</Parameters>
<Queries><Query><Init dim="6">0.5 0.4 0.8 0.0 0.0 0.0</Init><Goal dim="6">0.2 0.2 0.2 0.0 0.0 0.75</Goal></Query>
</Queries></Planner></Problem>
""")
    return xml


def rates(prop, motions: int, seed: int = 0) -> dict:
    from mjxplan.experts.kinobatch import propagate_while_valid

    rng = np.random.default_rng(seed)
    x0 = prop.sample_states(rng, 4 * motions)
    x0 = x0[prop.valid(x0)][:motions]
    U, steps = prop.sample_controls(rng, len(x0)), prop.sample_steps(rng, len(x0))
    c0, t0 = prop.checks, time.perf_counter()
    ends, nvalid = propagate_while_valid(prop, x0, U, steps)
    batched_t, batched_n = time.perf_counter() - t0, prop.checks - c0
    c0, t0 = prop.checks, time.perf_counter()
    loop_n = np.zeros(len(x0), dtype=np.int64)
    for i in range(len(x0)):  # one state per call, step by step, as OMPL's propagator callback
        x = x0[i:i + 1]
        while loop_n[i] < steps[i]:
            x, ok = prop.step(x, U[i:i + 1])
            if not ok[0]:
                break
            loop_n[i] += 1
    loop_t, loop_n_states = time.perf_counter() - t0, prop.checks - c0
    assert np.array_equal(loop_n, nvalid), "the loop and the batch disagree"
    return {"motions": len(x0), "batched_states_per_s": round(batched_n / batched_t),
            "loop_states_per_s": round(loop_n_states / loop_t), "ratio": round((batched_n / batched_t) /
                                                                              (loop_n_states / loop_t), 1)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--motions", type=int, default=512)
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--cap", type=float, default=20.0, help="longest solve per seed (s)")
    a = ap.parse_args(argv)
    logging.basicConfig(level=logging.ERROR)
    from mjxplan.experts.control import make_control_expert, verify_paths
    from mjxplan.kautham.planners import control_config_from_kautham
    from mjxplan.kautham.service import open_problem

    with tempfile.TemporaryDirectory() as tmp:
        p = open_problem(write_problem(Path(tmp)))
        q = p.scene.query
        base = control_config_from_kautham(p.scene.meta["planner"])
        ex = make_control_expert(p.checker, replace(base, time_limit=a.cap))
        r = rates(ex.prop, a.motions)
        print(json.dumps({"rates": r, "substeps": ex.prop.substeps}), flush=True)
        for inter in (False, True):
            cfg = replace(base, time_limit=a.cap, params={**base.params, "intermediate_states": inter})
            ex.config = cfg
            rows = []
            for s in range(a.seeds):
                res = ex.solve(q.start, q.goal, seed=s)
                ok = bool(res.solved and verify_paths(p.scene, res.path[None], res.controls[None],
                                                      res.durations[None], config=cfg)[0])
                rows.append({"intermediate_states": inter, "seed": s, "solved": ok, "time": round(res.time, 2),
                             "iterations": res.iterations, "goal_distance": round(res.goal_distance, 2)})
                print(json.dumps(rows[-1]), flush=True)
            times = sorted(x["time"] if x["solved"] else np.inf for x in rows)
            print(json.dumps({"intermediate_states": inter, "solved_within_1s": int(sum(t <= 1.0 for t in times)),
                              f"solved_within_{a.cap:g}s": int(np.isfinite(times).sum()), "seeds": len(rows),
                              "median_time": float(times[len(times) // 2])}), flush=True)
    print(f"batched propagation: {r['ratio']}x the one-state loop's states/s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
