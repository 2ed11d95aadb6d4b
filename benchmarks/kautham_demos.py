"""Load and solve every Kautham problem file under the demo folders, each with its own planner
within its own time limit; print one table row per file (loaded / compiled / solved / reason).

    python benchmarks/kautham_demos.py [FOLDER ...] [--max-time S] [--json]

Default folders: ../shared/kautham and ../shared/kautham-more (beside the repository).
`--max-time` caps a file's own limit (for quick checks; the default honours the file).
Files that are not <Problem>s (Benchmark, ROS Config, controls, models) are listed as skipped.
"""
from __future__ import annotations

import argparse
import json
import logging
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # this checkout's mjxplan
DEFAULT = [ROOT.parent / "shared" / "kautham", ROOT.parent / "shared" / "kautham-more"]


def problem_files(folders) -> list[Path]:
    out = []
    for d in folders:
        for p in sorted(Path(d).rglob("*.xml")):
            parts = set(p.relative_to(d).parts)
            if "models" in parts or "controls" in parts or p.name.startswith("."):
                continue
            out.append(p)
    return out


def _root_tag(p: Path) -> str:
    from mjxplan.formats.models import safe_parse_xml

    try:
        return safe_parse_xml(p).tag
    except Exception:  # noqa: BLE001  (any unreadable file is reported, not raised)
        return "?"


def run_one(p: Path, max_time: float | None) -> dict:
    from mjxplan.errors import UserError

    row = {"file": str(p), "loaded": False, "compiled": False, "solved": False, "reason": "", "time": None}
    tag = _root_tag(p)
    if tag != "Problem":
        row["reason"] = f"not a problem (<{tag}>)"
        row["skipped"] = True
        row["time"] = 0.0
        return row
    t0 = time.perf_counter()
    try:
        from mjxplan.kautham.service import open_problem
        from mjxplan.kautham.solve import solve_problem

        prob = open_problem(p)
        row["loaded"] = True
        prob.checker  # noqa: B018  (compiles the scene)
        row["compiled"] = True
        limit = prob.config.time_limit
        cfg_meta = prob.scene.meta.get("planner") or {}
        row["planner"] = cfg_meta.get("name", "")
        row["limit"] = limit
        tl = min(limit, max_time) if max_time else None
        prob.close_problem()
        solved = solve_problem(p, time_limit=tl)
        r = solved.result
        row["solved"] = bool(r.solved)
        row["time"] = round(time.perf_counter() - t0, 2)
        row["limit"] = solved.config.time_limit
        if not r.solved:
            from mjxplan.collision.why import unsolved_reason, unsolved_head

            why = unsolved_reason(solved.checker, *(getattr(solved, "_query", None) or (None, None)), r.status)
            row["reason"] = f"{unsolved_head(r.status, solved.config.time_limit)} (status {r.status}{why})"
    except UserError as e:
        row["reason"] = str(e).splitlines()[0][:200]
    except Exception as e:  # noqa: BLE001  (a traceback is a bug: reported as such)
        row["reason"] = f"BUG {type(e).__name__}: {str(e).splitlines()[0][:160] if str(e) else ''}"
    row["time"] = row["time"] or round(time.perf_counter() - t0, 2)
    return row


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folders", nargs="*", type=Path, default=[d for d in DEFAULT if d.is_dir()])
    ap.add_argument("--max-time", type=float, default=None)
    ap.add_argument("--json", action="store_true", help="one JSON object per file instead of the table")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.ERROR)
    rows = []
    for p in problem_files(args.folders):
        r = run_one(p, args.max_time)
        rows.append(r)
        if args.json:
            print(json.dumps(r), flush=True)
        else:
            rel = str(p).split("demos/", 1)[-1]
            print(f"{rel[:72]:72s} {'L' if r['loaded'] else '-'}{'C' if r['compiled'] else '-'}"
                  f"{'S' if r['solved'] else '-'} {r['time']:7.2f}s  {r['reason']}", flush=True)
    probs = [r for r in rows if not r.get("skipped")]
    summary = {"problems": len(probs), "loaded": sum(r["loaded"] for r in probs),
               "compiled": sum(r["compiled"] for r in probs), "solved": sum(r["solved"] for r in probs),
               "skipped": len(rows) - len(probs)}
    print(json.dumps({"summary": summary}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
