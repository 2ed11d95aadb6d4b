"""`mjxplan solve PROBLEM.xml --out path.json [--taskfile task.xml]`: plan a Kautham problem's query."""
from __future__ import annotations

import json
import sys
from pathlib import Path

ORDER = 30


def register(sub) -> None:
    p = sub.add_parser(
        "solve", help="plan a Kautham problem's own query with its planner; write the path (JSON) and a taskfile",
        description="Plan the query of a Kautham problem file (or a scene JSON with a query) with the file's "
                    "planner and parameters, overridable. Exit 0 with a collision-free path, 1 when no "
                    "solution is found within the time limit, 2 on bad input.")
    p.add_argument("problem", nargs="?", help="Kautham problem XML (or scene JSON with a query)")
    p.add_argument("--out", help="path JSON to write (planning space, DOF names, waypoints); required to solve")
    p.add_argument("--list-planners", action="store_true",
                   help="list every Kautham planner name, what runs for it and which Kautham parameters it honours")
    p.add_argument("--planner", help="planner name overriding the file's (OMPL or Kautham name, e.g. RRTConnect)")
    p.add_argument("--time", type=float, dest="time_limit", help="planning time limit (s) overriding the file's")
    p.add_argument("--iterations", type=int, help="iteration budget (reproducible for optimizing planners)")
    p.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                   help="planner parameter (OMPL name such as range, or Kautham's such as 'Goal Bias'); repeatable")
    p.add_argument("--seed", type=int, default=0, help="OMPL random seed (default 0)")
    p.add_argument("--taskfile", help="also write a Kautham taskfile of the path here")
    p.set_defaults(func=run)


def _params(items) -> dict:
    from ..errors import UserError

    out = {}
    for item in items:
        if "=" not in item:
            raise UserError(f"--param {item!r}: expected NAME=VALUE")
        k, v = item.split("=", 1)
        out[k.strip()] = v.strip()
    return out


def run(args) -> int:
    from ..generation.dataset import atomic_write_bytes
    from ..errors import UserError
    from ..kautham.solve import solve_problem
    from ..outputs import check_file_output

    if args.list_planners:
        from ..kautham.catalog import format_catalog

        print(format_catalog())
        return 0
    if not args.problem or not args.out:
        raise UserError("mjxplan solve needs a PROBLEM file and --out PATH.json (or --list-planners)")
    if args.time_limit is not None and not 0 < args.time_limit < float("inf"):
        raise UserError(f"--time must be positive (a finite number of seconds), got {args.time_limit}")
    if args.seed < 0:
        raise UserError(f"--seed must be zero or more, got {args.seed}")
    if args.iterations is not None and args.iterations < 0:
        raise UserError(f"--iterations must be zero or more, got {args.iterations}")
    check_file_output(args.out, [args.problem], "--out")
    if args.taskfile:
        from ..kautham.taskfile import problem_path_for

        check_file_output(args.taskfile, [args.problem, args.out], "--taskfile")
        # the taskfile's problem XML goes beside it (TASK_problem.xml): never onto the input problem
        check_file_output(problem_path_for(Path(args.taskfile)), [args.problem, args.out], "--taskfile (its problem XML)")
    problem = solve_problem(args.problem, planner=args.planner, time_limit=args.time_limit, seed=args.seed,
                            params=_params(args.param), iterations=args.iterations)
    r = problem.result
    if not r.solved:
        from ..collision.why import unsolved_reason, unsolved_head

        q = getattr(problem, "_query", None) or (None, None)  # the query the planner was given
        name = (getattr(getattr(problem, "control_config", None), "planner", None)
                or getattr(problem, "grid_planner", None) or problem.config.planner)  # the planner that ran
        print(f"mjxplan solve: {unsolved_head(r.status, problem.config.time_limit)} "
              f"({name}, status {r.status}{unsolved_reason(problem.checker, *q, r.status)})",
              file=sys.stderr)
        return 1
    path = r.path
    ccfg = getattr(problem, "control_config", None)
    if ccfg is not None:  # kinodynamic: re-simulate the controls (waypoints are joined by arcs, not lines)
        from ..experts.control import verify_paths

        dense_ok = verify_paths(problem.scene, path[None], r.controls[None], r.durations[None], config=ccfg,
                                states=r.states[None])[0]
    else:
        dense_ok = problem.checker.paths_valid(path[None], [len(path)], problem.config.resolution)[0]
    if not dense_ok:
        print("mjxplan solve: the planner's path fails the dense collision re-check; nothing written",
              file=sys.stderr)
        return 1
    out = Path(args.out)
    if out.parent and not out.parent.exists():
        out.parent.mkdir(parents=True, exist_ok=True)
    record = problem.path_record()
    record["seed"] = args.seed
    if args.taskfile:
        problem.write_taskfile(args.taskfile)
    atomic_write_bytes(out, (json.dumps(record, indent=1) + "\n").encode())
    print(f"{len(path)} waypoints, cost {r.cost:.4g}, planned in {r.plan_time or r.time:.3f} s with {getattr(ccfg, 'planner', None) or getattr(problem, 'grid_planner', None) or problem.config.planner}"
          f" -> {out}" + (f", {args.taskfile}" if args.taskfile else ""))
    return 0
