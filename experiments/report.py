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
    out.append("**Datasets** (generation times from each dataset's stats.json: its last run, which completed "
               "a dataset interrupted before, and the whole dataset at that run's rate; "
               f"{r['datasets']['RRT'].get('workers')} worker processes)\n")
    out.append("| expert | settings | envs | paths | planner success | re-check replaced | planner s/path (mean) | "
               "path length mean / median / p90 | states mean | clearance (m) mean / median / p10 | "
               "generation: last run (envs, wall s, paths/s) | whole dataset at that rate (s) |")
    out.append("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for name, d in r["datasets"].items():
        s = next(iter(d["summary"].values()))
        last = d["generation_runs"][-1]
        exp = r["experts"].get(name, {"planner": "RRT (unicycle control)"})
        settings = ", ".join(f"{k}={v}" for k, v in exp.items())
        pl, cl = d["path_length"], d["clearance"]
        out.append(f"| {name} | {settings} | {d['envs']} | {d['paths']} | {pct(s['success_rate'])} | "
                   f"{s.get('recheck_failures', 0)} | {f(d['planner_seconds_per_path'].get('mean'), '{:.4f}')} | "
                   f"{f(pl.get('mean'), '{:.2f}')} / {f(pl.get('median'), '{:.2f}')} / {f(pl.get('p90'), '{:.2f}')} | "
                   f"{f(d['states'].get('mean'), '{:.2f}')} | {f(cl.get('mean'))} / {f(cl.get('median'))} / "
                   f"{f(cl.get('p10'))} | {last['envs']}, {last['seconds']:.0f}, {last['paths_per_s']:.1f} | "
                   f"{d['paths'] / last['paths_per_s']:.0f} |")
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
    if "trivial_queries" in e:
        triv = ", ".join(f"{n} {pct(e['models'][n]['neural_by_kind']['trivial']['success'])}" for n in names)
        out.append(f"\n**Detour queries only** ({e['queries'] - e['trivial_queries']} of {e['queries']}: the straight "
                   f"start-goal motion collides; neural success on the other {e['trivial_queries']}, trivial, "
                   f"queries: {triv})\n")
        out.append("| model trained on | neural success on detour | hybrid on detour | cost / RRT path (median / mean) | "
                   "/ RRT* path (median / mean) | / KPIECE1 path (median / mean) |")
        out.append("|---|---|---|---|---|---|")
        for n in names:
            m = e["models"][n]
            nk, hk, dc = m["neural_by_kind"]["detour"], m["hybrid_by_kind"]["detour"], m["detour_cost_ratio_vs_expert"]
            out.append(f"| {n} | {pct(nk['success'])} ({nk['successes']}/{nk['queries']}) | {pct(hk['success'])} | " +
                       " | ".join(f"{f(dc[x].get('median'))} / {f(dc[x].get('mean'))}" for x in ("RRT", "RRTstar", "KPIECE1"))
                       + " |")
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
        dk = m.get("neural_by_kind", {}).get("detour", {})
        out.append(f"| unicycle | {pct(m['neural_success'])} (detour queries: {pct(dk.get('success'))} of "
                   f"{dk.get('queries')}) | {pct(m['hybrid_success'])} | "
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
    g = d.get("generation_runs") or [{}]
    gl = g[-1]
    out.append(f"Dataset: {d['envs']} environments x {r['settings']['paths']} paths "
               f"(RRT* {r['settings']['iterations']} iterations; planner success {pct(s['success_rate'])}, "
               f"{s['paths']} paths); splits: " +
               ", ".join(f"{k} {v['paths']} paths / {v['envs']} envs" for k, v in d["splits"].items()) +
               (f". Generation: the last (resuming) run made {gl['paths']} paths of {gl['envs']} environments in "
                f"{gl['seconds']:.0f} s ({gl['paths_per_s']:.1f} paths/s, {gl['workers']} workers); the whole dataset "
                f"at that rate: {s['paths'] / gl['paths_per_s']:.0f} s" if gl else ""))
    tr = r["training"]
    out.append(f"\nTraining: {tr['epochs']} epochs, final train loss {f(tr['final'].get('train_loss'), '{:.4g}')}, "
               f"val loss {f(tr['final'].get('val_loss'), '{:.4g}')}\n")
    p = r["published"]
    out.append("| | queries | neural success | hybrid success | median cost / RRT* path | MPNet single-query s "
               "(mean / median) | MPNet batched s/query | hybrid repair s (mean) | Informed-RRT* s | BIT* s |")
    out.append("|---|---|---|---|---|---|---|---|---|---|")
    out.append(f"| MPNet paper (their hardware) | - | {pct(p['neural_success'])} | {pct(p['hybrid_success'])} | - | "
               f"{p['mpnet_seconds']} (mean) | - | - | {p['InformedRRTstar_seconds']} | {p['BITstar_seconds']} |")
    for split, e in r["eval"].items():
        c = e["classical"]
        ir, bi = c["InformedRRTstar"]["first_solution_seconds"], c["BITstar"]["first_solution_seconds"]
        rep = e.get("hybrid_repair_seconds") or {}
        out.append(f"| ours, {split} | {e['queries']} ({e['environments']} envs) | {pct(e['neural_success'])} | "
                   f"{pct(e['hybrid_success'])} | {f(e['cost_ratio_vs_expert'].get('median'))} | "
                   f"{f(e['latency_seconds'].get('mean'), '{:.4f}')} / {f(e['latency_seconds'].get('median'), '{:.4f}')} | "
                   f"{f(e['batched_seconds_per_query'], '{:.4f}')} | {f(rep.get('mean'), '{:.3f}')} | "
                   f"first solution {f(ir.get('mean'), '{:.4f}')} (mean, detour queries) | "
                   f"first solution {f(bi.get('mean'), '{:.4f}')} |")
    out.append("\n**By query kind** (trivial: the straight start-goal motion is free; detour: it is not)\n")
    out.append("| split | trivial queries | neural on trivial | neural on detour | hybrid on detour | "
               "MPNet cost / RRT* on detour (median / mean / p90) |")
    out.append("|---|---|---|---|---|---|")
    for split, e in r["eval"].items():
        nk, hk, dc = e["neural_by_kind"], e["hybrid_by_kind"], e["detour_cost_ratio_vs_expert"]
        out.append(f"| {split} | {e['trivial_queries']} / {e['queries']} | {pct(nk['trivial']['success'])} | "
                   f"{pct(nk['detour']['success'])} ({nk['detour']['successes']}/{nk['detour']['queries']}) | "
                   f"{pct(hk['detour']['success'])} | {f(dc.get('median'))} / {f(dc.get('mean'))} / {f(dc.get('p90'))} |")
    out.append("\n**Classical planners on detour queries MPNet solved** (seconds; our machine)\n")
    out.append("| split | planner | queries | first solution mean / median | first cost / MPNet cost (median) | "
               "to within 5% of MPNet's cost: mean (reached) | to within 5% of the RRT* path's cost: mean / median "
               "(reached, cap) | MPNet single-query on the same queries: mean / median |")
    out.append("|---|---|---|---|---|---|---|---|")
    for split, e in r["eval"].items():
        for pl, c in e["classical"].items():
            w = next(k for k in c if k.startswith("within_") and k.endswith("_of_mpnet_seconds"))
            we = next((k for k in c if k.startswith("within_") and k.endswith("_of_expert_seconds")), None)
            ms = e["mpnet_seconds_on_classical_queries"]
            exp_part = "-" if we is None else (f"{f(c[we].get('mean'), '{:.3f}')} / {f(c[we].get('median'), '{:.4f}')} "
                                               f"({c['expert_target_reached']}/{c['expert_target_queries']}, "
                                               f"{c['expert_target_time_limit']} s)")
            out.append(f"| {split} | {pl} | {c['queries']} | {f(c['first_solution_seconds'].get('mean'), '{:.4f}')} / "
                       f"{f(c['first_solution_seconds'].get('median'), '{:.4f}')} | "
                       f"{f(c['first_cost_vs_mpnet'].get('median'))} | {f(c[w].get('mean'), '{:.4f}')} "
                       f"({c['within_reached']}/{c['within_queries']}) | {exp_part} | "
                       f"{f(ms.get('mean'), '{:.4f}')} / {f(ms.get('median'), '{:.4f}')} |")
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
