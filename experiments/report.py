"""Markdown tables of the experiments' results.json files (pasted into experiments/RESULTS.md).

    python experiments/report.py [--scale cpu]
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

HERE = Path(__file__).resolve().parent


def f(x, fmt="{:.3f}"):
    return "-" if x is None else fmt.format(x)


def pct(x):
    return "-" if x is None else f"{100 * x:.1f}%"


def seed_tables(r: dict) -> str:
    out = []
    t = r.get("timings", {})
    out.append("**Datasets** (generation wall time from each dataset's stats.json runs, "
               f"{r['datasets']['RRT'].get('workers')} worker processes)\n")
    out.append("| expert | settings | envs | paths | planner success | re-check replaced | planner s/path (mean) | "
               "path length mean / median / p90 | states mean | clearance (m) mean / median / p10 | "
               "generation wall s | paths/s |")
    out.append("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for name, d in r["datasets"].items():
        s = next(iter(d["summary"].values()))
        gen_s = sum(x["seconds"] for x in d["generation_runs"])
        exp = r["experts"].get(name, {"planner": "RRT (unicycle control)"})
        settings = ", ".join(f"{k}={v}" for k, v in exp.items())
        pl, cl = d["path_length"], d["clearance"]
        out.append(f"| {name} | {settings} | {d['envs']} | {d['paths']} | {pct(s['success_rate'])} | "
                   f"{s.get('recheck_failures', 0)} | {f(d['planner_seconds_per_path'].get('mean'), '{:.4f}')} | "
                   f"{f(pl.get('mean'), '{:.2f}')} / {f(pl.get('median'), '{:.2f}')} / {f(pl.get('p90'), '{:.2f}')} | "
                   f"{f(d['states'].get('mean'), '{:.2f}')} | {f(cl.get('mean'))} / {f(cl.get('median'))} / "
                   f"{f(cl.get('p10'))} | {gen_s:.0f} | {f(d['paths_per_second'], '{:.1f}')} |")
    e = r["eval"]
    out.append(f"\n**The three MPNets on the same {e['queries']} queries of {e['environments']} unseen environments** "
               f"(split {e['split']} of the RRT dataset; the queries exist in every dataset: matched "
               f"{', '.join(f'{k} {v}' for k, v in e['query_match'].items())})\n")
    names = list(e["models"])
    out.append("| model trained on | neural success | hybrid success | median cost / RRT path | "
               "/ RRT* path | / KPIECE1 path | mean cost / RRT* path | batched s/query | single-query s (median / mean) | "
               "hybrid repair s (mean) | neural failures |")
    out.append("|---|---|---|---|---|---|---|---|---|---|---|")
    for n in names:
        m = e["models"][n]
        v = m["cost_ratio_vs_expert"]
        lat = m["latency_seconds"]
        rep = m.get("hybrid_repair_seconds") or {}
        out.append(f"| {n} | {pct(m['neural_success'])} ({m['neural_successes']}/{m['queries']}) | "
                   f"{pct(m['hybrid_success'])} | {f(v['RRT'].get('median'))} | {f(v['RRTstar'].get('median'))} | "
                   f"{f(v['KPIECE1'].get('median'))} | {f(v['RRTstar'].get('mean'))} | "
                   f"{f(m['batched_seconds_per_query'], '{:.4f}')} | {f(lat.get('median'), '{:.4f}')} / "
                   f"{f(lat.get('mean'), '{:.4f}')} | {f(rep.get('mean'), '{:.3f}')} | "
                   f"{', '.join(f'{k} {c}' for k, c in m['failures'].items()) or 'none'} |")
    ec = e["expert_cost"]
    out.append("\nExpert path cost on these queries (mean / median): " +
               "; ".join(f"{k} {f(v.get('mean'))} / {f(v.get('median'))}" for k, v in ec.items()))
    if "eval_unicycle" in r:
        u = r["eval_unicycle"]
        m = u["models"]["unicycle"]
        lat = m["latency_seconds"]
        out.append(f"\n**Kinodynamic variant** (MPNet trained on the unicycle expert's states, {u['queries']} queries of "
                   f"{u['environments']} unseen environments; geometric MPNet planning, straight-line motions)\n")
        out.append("| model | neural success | hybrid success | median cost / expert | batched s/query | "
                   "single-query s (median) |")
        out.append("|---|---|---|---|---|---|")
        out.append(f"| unicycle | {pct(m['neural_success'])} | {pct(m['hybrid_success'])} | "
                   f"{f(m['cost_ratio_vs_expert']['unicycle'].get('median'))} | "
                   f"{f(m['batched_seconds_per_query'], '{:.4f}')} | {f(lat.get('median'), '{:.4f}')} |")
    if "full_scale_estimate" in r:
        out.append("\n**Full scale (140 environments x 1000 paths per expert), measured at the full-scale settings**\n")
        out.append("| expert | settings | probe paths | s/path | CPU-hours | hours on this machine |")
        out.append("|---|---|---|---|---|---|")
        for n, p in r["full_scale_estimate"].items():
            st = ", ".join(f"{k}={v}" for k, v in p["expert"].items())
            out.append(f"| {n} | {st} | {p['probe_paths']} | {p['seconds_per_path']:.3f} | {p['cpu_hours']:.1f} | "
                       f"{p['hours_on_this_machine']:.1f} ({p['workers']} workers) |")
    out.append("\n**Stage wall times (s)**: " + ", ".join(f"{k} {v:.0f}" for k, v in t.items()))
    return "\n".join(out)


def s2d_tables(r: dict) -> str:
    out = []
    d = r["dataset"]
    s = next(iter(d["summary"].values()))
    out.append(f"Dataset: {d['envs']} environments x {r['settings']['paths']} paths "
               f"(RRT* {r['settings']['iterations']} iterations; planner success {pct(s['success_rate'])}, "
               f"{s['paths']} paths); splits: " +
               ", ".join(f"{k} {v['paths']} paths / {v['envs']} envs" for k, v in d["splits"].items()))
    tr = r["training"]
    out.append(f"\nTraining: {tr['epochs']} epochs, final train loss {f(tr['final'].get('train_loss'), '{:.4g}')}, "
               f"val loss {f(tr['final'].get('val_loss'), '{:.4g}')}\n")
    p = r["published"]
    out.append("| | queries | neural success | hybrid success | median cost / RRT* path | MPNet s/query (single, mean / median) "
               "| MPNet s on the classical queries (mean) | IRRT* first solution s (mean / median) | BIT* first solution s "
               "(mean / median) | IRRT* to within 5% of MPNet s (mean, reached) | BIT* to within 5% (mean, reached) |")
    out.append("|---|---|---|---|---|---|---|---|---|---|---|")
    out.append(f"| MPNet paper (their hardware) | - | {pct(p['neural_success'])} | {pct(p['hybrid_success'])} | - | "
               f"{p['mpnet_seconds']} | - | {p['InformedRRTstar_seconds']} (to MPNet's cost) | - | - | "
               f"{p['BITstar_seconds']} (to MPNet's cost) |")
    for split, e in r["eval"].items():
        c = e["classical"]
        ir, bi = c["InformedRRTstar"], c["BITstar"]
        w = next(k for k in ir if k.startswith("within_") and k.endswith("_seconds"))
        out.append(f"| ours, {split} | {e['queries']} ({e['environments']} envs) | {pct(e['neural_success'])} | "
                   f"{pct(e['hybrid_success'])} | {f(e['cost_ratio_vs_expert'].get('median'))} | "
                   f"{f(e['latency_seconds'].get('mean'), '{:.4f}')} / {f(e['latency_seconds'].get('median'), '{:.4f}')} | "
                   f"{f(e['mpnet_seconds_on_classical_queries'].get('mean'), '{:.4f}')} | "
                   f"{f(ir['first_solution_seconds'].get('mean'), '{:.4f}')} / "
                   f"{f(ir['first_solution_seconds'].get('median'), '{:.4f}')} | "
                   f"{f(bi['first_solution_seconds'].get('mean'), '{:.4f}')} / "
                   f"{f(bi['first_solution_seconds'].get('median'), '{:.4f}')} | "
                   f"{f(ir[w].get('mean'), '{:.3f}')} ({ir['within_reached']}/{ir['within_queries']}) | "
                   f"{f(bi[w].get('mean'), '{:.3f}')} ({bi['within_reached']}/{bi['within_queries']}) |")
    out.append("\nFirst-solution cost / MPNet path cost (median): " + "; ".join(
        f"{split} IRRT* {f(e['classical']['InformedRRTstar']['first_cost_vs_mpnet'].get('median'))}, BIT* "
        f"{f(e['classical']['BITstar']['first_cost_vs_mpnet'].get('median'))}" for split, e in r["eval"].items()))
    out.append("\n**Stage wall times (s)**: " + ", ".join(f"{k} {v:.0f}" for k, v in r.get("timings", {}).items()))
    return "\n".join(out)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--scale", default="cpu")
    a = ap.parse_args()
    for name, fn in (("seed_study", seed_tables), ("mpnet_s2d", s2d_tables)):
        p = HERE / name / a.scale / "results.json"
        if p.exists():
            print(f"### {name} ({a.scale})\n")
            print(fn(json.loads(p.read_text())))
            print()


if __name__ == "__main__":
    main()
