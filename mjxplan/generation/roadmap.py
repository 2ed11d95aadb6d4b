"""The roadmap expert (PRM*-style): every query of many environments answered on batched roadmaps.

    expert_kind=roadmap roadmap.n=2000 roadmap.envs_per_batch=8

Per batch of environments (fixed groups `envs_per_batch` wide, so a group's
result never depends on which others were still to do on a resumed run):
  1. n valid states per environment (seeded; uniform or scrambled Halton), checked in one call;
  2. each joined to its k nearest (PRM*'s k = e(1 + 1/d) log n by default, or all within a
     radius) under the space's metric; every candidate edge checked in one batched motion
     check at expert.resolution, on the robot inflated by the OMPL experts' clearance rule;
  3. each query's start and goal (drawn exactly as the OMPL experts' queries: same seeds,
     same attempts) attached to their k nearest reachable vertices, plus the direct motion;
     endpoints inside the clearance attach with an exact check at the re-check resolution;
  4. shortest paths (scipy Dijkstra on the CPU backend, batched JAX relaxation sweeps on an
     accelerator); an unanswered query grows the roadmap around its start and goal, and only
     then goes to OMPL (roadmap.fallback_planner, roadmap.fallback_iterations); both counted;
  5. batched random shortcuts (two points on the path joined when the motion is free, one
     pair per path per pass, all paths of the batch in one check), then the dense CPU re-check
     every stored path passes; failed queries get their next attempt, as in `plan_environment`.
Shards, manifest entries and meta fields are those of the OMPL experts.
"""
from __future__ import annotations

import math
import time

import numpy as np

from ..errors import UserError
from ..experts import roadmap_graph as rg
from ..experts.roadmap import CHECKERS, PLANNER, RoadmapConfig, auto_checker, backend, refuse_control, roadmap_config
from .config import ResolvedConfig
from .roadmap_host import host_pool, host_queries, host_recheck, pool_call

ROADMAP, SHORTCUT = 4, 5  # spawn_key roots beside seeds' ENV, QUERY, PLAN, PREFLIGHT


# -- one group of environments --------------------------------------------------------

class _Env:
    """Host state of one environment's roadmap."""

    def __init__(self, env, scene, checker, plan_checker):
        self.env, self.scene, self.checker, self.plan_checker = env, scene, checker, plan_checker
        self.x = np.zeros((0, scene.space.dim))
        self.u = self.v = np.zeros(0, dtype=np.int64)
        self.w = np.zeros(0)
        self.grown = self.fallbacks = self.fallback_solved = 0


class RoadmapBatch:
    """Plans all queries of a group of environments; `run()` returns plan_environment-style results."""

    def __init__(self, rcfg: ResolvedConfig, envs: list[int], cfg: RoadmapConfig | None = None, pool=None):
        from ..collision.checker import Checker
        from ..experts.clearance import auto_clearance
        from .environment import build_scene

        self.rcfg, self.envs, self.pool = rcfg, list(envs), pool
        self.cfg = cfg or roadmap_config(rcfg.roadmap)
        self.res = float(rcfg.expert.resolution)
        self.recheck_res = float(rcfg.recheck_resolution)
        self.margin = float(rcfg.margin)
        scenes = [build_scene(rcfg, e) for e in self.envs]
        for s in scenes:
            refuse_control(s, rcfg.family.family_name)
        self.space = scenes[0].space
        checkers = [Checker(s, margin=self.margin, backend="cpu") for s in scenes]
        clear = float(rcfg.expert.clearance)
        clear = auto_clearance(checkers[0], self.res) if clear < 0 else clear
        plan = [Checker(s, margin=self.margin + clear, backend="cpu") if clear > 0 else c
                for s, c in zip(scenes, checkers)]
        self.E = [_Env(e, s, c, p) for e, s, c, p in zip(self.envs, scenes, checkers, plan)]
        self.exact = rg.CpuValidity(checkers)  # the re-check's own checker (margin only)
        on_cpu = backend() == "cpu"
        kind = self.cfg.checker if self.cfg.checker != "auto" else auto_checker(scenes, on_cpu)
        self.validity = CHECKERS[kind](scenes, self.margin + clear, plan)
        self.graph = self.cfg.graph if self.cfg.graph != "auto" else ("scipy" if on_cpu else "jax")
        self.times: dict[str, float] = {}

    def _host(self, fn, args: list) -> list:
        """fn(rcfg, env, arg) for each environment of the group, on the pool if there is one."""
        if self.pool is None:
            return [fn(self.rcfg, e.env, a, e.checker) for e, a in zip(self.E, args)]
        return list(self.pool.map(pool_call, [(fn, self.rcfg, e.env, a) for e, a in zip(self.E, args)]))

    def _tick(self, key: str, t0: float) -> float:
        t = time.perf_counter()
        self.times[key] = self.times.get(key, 0.0) + t - t0
        return t

    def _k(self, n: int) -> int:
        dim = {"SE2": 3, "SE3": 6}.get(self.space.kind, self.space.dim)
        base = self.cfg.k or rg.prm_star_k(n, dim)
        return 4 * base if self.cfg.radius > 0 else base

    # -- roadmap ------------------------------------------------------------------------
    def build(self) -> None:
        from .seeds import seed_sequence as _seq

        t0 = time.perf_counter()
        n, seed = self.cfg.n, self.rcfg.seed
        rngs = [np.random.default_rng(_seq(seed, ROADMAP, e.env)) for e in self.E]
        got = [[] for _ in self.E]
        for _ in range(64):  # draw until n valid states per environment
            need = [i for i, g in enumerate(got) if sum(len(a) for a in g) < n]
            if not need:
                break
            draws = [rg.sample_states(self.space, rngs[i], max(64, 2 * (n - sum(len(a) for a in got[i]))),
                                      self.cfg.sampler) for i in need]
            ok = self.validity.valid(np.repeat(need, [len(d) for d in draws]), np.concatenate(draws))
            for i, d, o in zip(need, draws, np.split(ok, np.cumsum([len(d) for d in draws])[:-1])):
                got[i].append(d[o])
        for e, g in zip(self.E, got):
            e.x = np.concatenate(g)[:n] if g else np.zeros((0, self.space.dim))
            if len(e.x) < 2:
                raise UserError(f"environment {e.env}: fewer than 2 valid roadmap states found")
        t0 = self._tick("sample", t0)
        self._connect([np.arange(len(e.x)) for e in self.E])
        self._tick("edges", t0)

    def _connect(self, new: list[np.ndarray]) -> None:
        """Join vertices `new[i]` of each environment to their nearest neighbours; check the edges."""
        width = max(len(e.x) for e in self.E)
        k = self._k(width)
        x = np.zeros((len(self.E), width, self.space.dim))
        ok = np.zeros((len(self.E), width), dtype=bool)
        m = max(1, max(len(a) for a in new))
        y = np.zeros((len(self.E), m, self.space.dim))
        for i, e in enumerate(self.E):
            x[i, : len(e.x)], ok[i, : len(e.x)] = e.x, True
            y[i, : len(new[i])] = e.x[new[i]]
            y[i, len(new[i]):] = e.x[0]
        idx, dist = rg.knn(self.space, x, ok, y, k + 1)
        env_l, a_l, b_l, keys = [], [], [], []
        for i, e in enumerate(self.E):
            src = np.repeat(new[i], idx.shape[2])
            dst = idx[i, : len(new[i])].reshape(-1)
            dd = dist[i, : len(new[i])].reshape(-1)
            keep = (dst != src) & np.isfinite(dd)
            if self.cfg.radius > 0:
                keep &= dd <= self.cfg.radius
            lo, hi = np.minimum(src, dst)[keep], np.maximum(src, dst)[keep]
            key = np.unique(lo * width + hi)
            if len(e.u):
                key = key[~np.isin(key, e.u * width + e.v)]
            keys.append(key)
            a_l.append(key // width)
            b_l.append(key % width)
            env_l.append(np.full(len(key), i))
        env_a, a, b = np.concatenate(env_l), np.concatenate(a_l), np.concatenate(b_l)
        qa = np.concatenate([self.E[i].x[aa] for i, aa in enumerate(a_l)])
        qb = np.concatenate([self.E[i].x[bb] for i, bb in enumerate(b_l)])
        free = rg.motions_valid(self.space, self.validity, env_a, qa, qb, self.res)
        w = self.space.distance(qa, qb)
        for i, e in enumerate(self.E):
            s = env_a == i
            f = free[s]
            e.u = np.concatenate([e.u, a[s][f]])
            e.v = np.concatenate([e.v, b[s][f]])
            e.w = np.concatenate([e.w, w[s][f]])

    def _grow(self, e: _Env, points: np.ndarray, rng: np.random.Generator) -> None:
        """More vertices around `points` (unanswered starts and goals), joined to the roadmap."""
        if self.cfg.grow == 0 or not len(points):
            return
        scale = float(np.median(e.w)) if len(e.w) else 0.05 * self.space.max_extent
        c = np.repeat(points, self.cfg.grow, axis=0)
        q = c.copy()
        q[:, : self.space.npos] += rng.normal(scale=scale, size=(len(c), self.space.npos))
        if self.space.kind == "SE2":
            q[:, 2] += rng.normal(scale=scale, size=len(c))
        elif self.space.kind == "SE3":
            q[:, 3:7] += rng.normal(scale=0.5 * scale, size=(len(c), 4))
        q = self.space.normalize(q)
        i = self.E.index(e)
        ok = self.validity.valid(np.full(len(q), i), q)
        if not ok.any():
            return
        start = len(e.x)
        e.x = np.concatenate([e.x, q[ok]])
        e.grown += int(ok.sum())
        new = [np.arange(start, len(e.x)) if f is e else np.zeros(0, dtype=np.int64) for f in self.E]
        self._connect(new)

    # -- queries ------------------------------------------------------------------------
    def _attach(self, starts: list[np.ndarray], goals: list[np.ndarray]):
        """Per environment: (starts' edges, goals' edges, direct ok), edges as (query, vertex, weight)."""
        k = self._k(max(len(e.x) for e in self.E))
        width = max(len(e.x) for e in self.E)
        m = max(1, max(len(s) for s in starts))
        x = np.zeros((len(self.E), width, self.space.dim))
        ok = np.zeros((len(self.E), width), dtype=bool)
        y = np.zeros((len(self.E), 2 * m, self.space.dim))
        for i, e in enumerate(self.E):
            x[i, : len(e.x)], ok[i, : len(e.x)] = e.x, True
            y[i] = e.x[0]
            y[i, : len(starts[i])] = starts[i]
            y[i, m: m + len(goals[i])] = goals[i]
        idx, dist = rg.knn(self.space, x, ok, y, k)
        rows = []  # (env, end 0/1/2 = start/goal/direct, query, vertex, a, b)
        for i, e in enumerate(self.E):
            Q = len(starts[i])
            for end, pts, off in ((0, starts[i], 0), (1, goals[i], m)):
                qi = np.repeat(np.arange(Q), idx.shape[2])
                vi = idx[i, off: off + Q].reshape(-1)
                fin = np.isfinite(dist[i, off: off + Q].reshape(-1))
                rows.append((i, end, qi[fin], vi[fin], pts[qi[fin]], e.x[vi[fin]]))
            rows.append((i, 2, np.arange(Q), np.zeros(Q, dtype=np.int64), starts[i], goals[i]))
        env = np.concatenate([np.full(len(r[2]), r[0]) for r in rows])
        a = np.concatenate([r[4] for r in rows]).reshape(-1, self.space.dim)
        b = np.concatenate([r[5] for r in rows]).reshape(-1, self.space.dim)
        free = np.zeros(len(a), dtype=bool)
        # endpoints inside the planning clearance attach with the re-check's own states and checker
        end_ok = self.validity.valid(env, a)
        free[end_ok] = rg.motions_valid(self.space, self.validity, env[end_ok], a[end_ok], b[end_ok], self.res)
        tight = ~end_ok
        free[tight] = rg.motions_valid(self.space, self.exact, env[tight], a[tight], b[tight], self.recheck_res)
        out = [{"start": [], "goal": [], "direct": None, "tight_start": [], "tight_goal": []} for _ in self.E]
        s = 0
        for r in rows:
            f = free[s: s + len(r[2])]
            s += len(r[2])
            w = self.space.distance(r[4], r[5])
            o = out[r[0]]
            if r[1] == 2:
                o["direct"] = np.where(f, w, np.inf)
            else:
                o["start" if r[1] == 0 else "goal"] = (r[2][f], r[3][f], w[f])
                o["tight_start" if r[1] == 0 else "tight_goal"] = tight[s - len(r[2]): s][f]
        return out

    def _solve_env(self, e: _Env, starts, goals, att) -> list[np.ndarray | None]:
        """Shortest roadmap path for each query (None: unanswered)."""
        Q, N = len(starts), len(e.x)
        sq, sv, sw = att["start"]
        gq, gv, gw = att["goal"]
        paths: list[np.ndarray | None] = [None] * Q
        if self.graph == "scipy":
            # goal edges run vertex -> goal; an endpoint inside the clearance is entered (start) or
            # left (goal) by no other query: its edges were checked for exactly that segment
            u = np.concatenate([e.u, N + sq, gv])
            v = np.concatenate([e.v, sv, N + Q + gq])
            w = np.concatenate([e.w, sw, gw])
            one_way = np.concatenate([np.zeros(len(e.u), dtype=bool), att["tight_start"], att["tight_goal"]])
            dist, pred = rg.shortest_paths_scipy(N + 2 * Q, u, v, w, N + np.arange(Q), one_way=one_way)
            for q in range(Q):
                g = N + Q + q
                best = dist[q, g]
                if att["direct"][q] <= best or not np.isfinite(best):
                    if np.isfinite(att["direct"][q]):
                        paths[q] = np.stack([starts[q], goals[q]])
                    continue
                chain = []
                node = pred[q, g]
                while node >= 0 and node != N + q:
                    chain.append(node)
                    node = pred[q, node]
                # a path may pass through another query's start or goal: valid states, checked edges
                nodes = np.concatenate([e.x, starts, goals])
                paths[q] = np.concatenate([starts[q][None], nodes[chain[::-1]], goals[q][None]])
            return paths
        nbr, wt = rg.in_neighbours(N, e.u, e.v, e.w)
        init = np.full((Q, N), np.inf)
        np.minimum.at(init, (sq, sv), sw)
        dist, pred = rg.shortest_paths_jax(nbr[None], wt[None], init[None])
        dist, pred = dist[0], pred[0]
        for q in range(Q):
            sel = gq == q
            tot = dist[q, gv[sel]] + gw[sel]
            if att["direct"][q] <= (tot.min() if len(tot) else np.inf):
                if np.isfinite(att["direct"][q]):
                    paths[q] = np.stack([starts[q], goals[q]])
                continue
            if not len(tot) or not np.isfinite(tot.min()):
                continue
            node = int(gv[sel][np.argmin(tot)])
            chain = [node]
            while pred[q, node] >= 0:
                node = int(pred[q, node])
                chain.append(node)
            paths[q] = np.concatenate([starts[q][None], e.x[chain[::-1]], goals[q][None]])
        return paths

    def answer(self, queries: list[list[tuple]]) -> list[list[tuple]]:
        """queries[i]: (j, attempt, start, goal) of environment i -> (path or None, status) each."""
        from .seeds import seed_sequence as _seq

        t0 = time.perf_counter()
        starts = [np.array([q[2] for q in qs]).reshape(-1, self.space.dim) for qs in queries]
        goals = [np.array([q[3] for q in qs]).reshape(-1, self.space.dim) for qs in queries]
        att = self._attach(starts, goals)
        t0 = self._tick("attach", t0)
        out = []
        for i, e in enumerate(self.E):
            paths = self._solve_env(e, starts[i], goals[i], att[i])
            status = ["exact" if p is not None else None for p in paths]
            miss = [q for q, p in enumerate(paths) if p is None]
            if miss and self.cfg.grow:
                rng = np.random.default_rng(_seq(self.rcfg.seed, ROADMAP, e.env, 1, queries[i][miss[0]][0],
                                                 queries[i][miss[0]][1]))
                self._grow(e, np.concatenate([starts[i][miss], goals[i][miss]]), rng)
                sub = [[queries[i][q] for q in miss] if f is e else [] for f in self.E]
                sub_att = self._attach([np.array([q[2] for q in s]).reshape(-1, self.space.dim) for s in sub],
                                       [np.array([q[3] for q in s]).reshape(-1, self.space.dim) for s in sub])[i]
                again = self._solve_env(e, starts[i][miss], goals[i][miss], sub_att)
                for q, p in zip(miss, again):
                    if p is not None:
                        paths[q], status[q] = p, "exact_grown"
            out.append([(p, s) for p, s in zip(paths, status)])
        self._tick("graph", t0)
        return out

    def fallback(self, i: int, query: tuple):
        """OMPL's answer to a query the roadmap could not answer (PlanResult)."""
        from ..experts import ExpertConfig, make_expert
        from .seeds import plan_seed

        e = self.E[i]
        if not hasattr(e, "expert"):
            ex = self.rcfg.expert
            cfg = ExpertConfig(planner=self.cfg.fallback_planner, iterations=self.cfg.fallback_iterations,
                               time_limit=max(float(ex.time_limit), 60.0), simplify=bool(ex.simplify),
                               resolution=self.res, clearance=float(ex.clearance))
            e.expert = make_expert(e.checker, cfg)
        e.fallbacks += 1
        return e.expert.solve(query[2], query[3], seed=plan_seed(self.rcfg.seed, e.env, query[0], query[1]))

    # -- the whole group ------------------------------------------------------------------
    def run(self, progress=None) -> list[dict]:
        from .dataset import shard_bytes
        from .environment import path_length as _path_length
        from .seeds import plan_seed
        from .seeds import seed_sequence as _seq

        t_all = time.perf_counter()
        rc = self.rcfg
        seed, P, retries = rc.seed, rc.paths_per_env, rc.retries
        self.build()
        t0 = time.perf_counter()
        stored: list[dict] = [{} for _ in self.E]  # query j -> (path, meta)
        counts = [{"queries": 0, "solved": 0, "planner_failures": 0, "recheck_failures": 0, "missing": 0}
                  for _ in self.E]
        pending = [[(j, 0) for j in range(P)] for _ in self.E]
        rounds = 0
        while any(pending):
            queries = []
            t0 = time.perf_counter()
            queries = self._host(host_queries, pending)
            t0 = self._tick("queries", t0)
            answers = self.answer(queries)
            t0 = time.perf_counter()
            found, owner, status = [], [], []
            for i, e in enumerate(self.E):
                for q, (p, st) in zip(queries[i], answers[i]):
                    if p is None and self.cfg.fallback:
                        r = self.fallback(i, q)
                        if r.solved and r.path is not None and len(r.path):
                            e.fallback_solved += 1
                            p, st = np.asarray(r.path, dtype=np.float64), "fallback"
                    counts[i]["queries"] += 1
                    if p is None:
                        counts[i]["planner_failures"] += 1
                        continue
                    counts[i]["solved"] += 1
                    found.append(p)
                    owner.append((i, q))
                    status.append(st)
            t0 = self._tick("fallback", t0)
            rng = np.random.default_rng(_seq(seed, SHORTCUT, self.envs[0], rounds))
            env_of = np.array([o[0] for o in owner], dtype=np.int64)
            mine = [b for b, st in enumerate(status) if st != "fallback"]  # OMPL simplified its own
            short = list(found)
            done = []
            if mine:
                ends = np.concatenate([[found[b][0] for b in mine], [found[b][-1] for b in mine]])
                free = self.validity.valid(np.concatenate([env_of[mine], env_of[mine]]), ends)
                done = rg.shortcut(self.space, self.validity, env_of[mine], [found[b] for b in mine],
                                   self.cfg.shortcut_passes, rng, self.res, lock_first=~free[: len(mine)],
                                   lock_last=~free[len(mine):])
            for b, p in zip(mine, done):
                short[b] = p
            t0 = self._tick("shortcut", t0)
            nxt = [[] for _ in self.E]
            done_js = [set() for _ in self.E]
            per_env = [[b for b, o in enumerate(owner) if o[0] == i] for i in range(len(self.E))]
            checked = self._host(host_recheck, [[short[b] for b in mine] for mine in per_env])
            for i, e in enumerate(self.E):
                for b, good in zip(per_env[i], checked[i]):
                    j, a = owner[b][1][0], owner[b][1][1]
                    if not good:
                        counts[i]["recheck_failures"] += 1
                        continue
                    path = short[b]
                    cost = float(np.sum(self.space.distance(path[:-1], path[1:])))
                    planner = PLANNER if status[b] != "fallback" else f"{PLANNER}/{self.cfg.fallback_planner}"
                    stored[i][j] = (path, {"query": j, "attempt": a, "planner": planner, "cost": cost,
                                           "length": _path_length(self.space, path), "states": len(path),
                                           "seed": plan_seed(seed, e.env, j, a), "status": status[b]})
                    done_js[i].add(j)
                for j, a in pending[i]:
                    if j in done_js[i]:
                        continue
                    if a < retries:
                        nxt[i].append((j, a + 1))
                    else:
                        counts[i]["missing"] += 1
                if progress is not None:
                    progress(e.env, len(stored[i]), counts[i]["planner_failures"] + counts[i]["recheck_failures"])
            self._tick("recheck", t0)
            pending = nxt
            rounds += 1
        seconds = time.perf_counter() - t_all
        out = []
        for i, e in enumerate(self.E):
            js = sorted(stored[i])
            paths = [stored[i][j][0] for j in js]
            meta = [stored[i][j][1] for j in js]
            data = shard_bytes(e.scene, paths, meta)
            sums = {"cost_sum": math.fsum(m["cost"] for m in meta), "length_sum": math.fsum(m["length"] for m in meta),
                    "states_sum": int(sum(m["states"] for m in meta))}
            timing = {"seconds": seconds / len(self.E), "plan_time_sum": seconds / len(self.E),
                      "plan_calls": counts[i]["queries"], "checks": int(self.validity.checks / len(self.E)),
                      "roadmap": {"vertices": len(e.x), "edges": len(e.u), "grown_vertices": e.grown,
                                  "grown_answers": sum(m["status"] == "exact_grown" for m in meta),
                                  "fallbacks": e.fallbacks, "fallback_solved": e.fallback_solved,
                                  "backend": backend(), "graph": self.graph, "envs_in_batch": len(self.E),
                                  "stage_seconds": dict(self.times)}}
            out.append({"env": e.env, "bytes": data, "paths": len(paths), "planner": PLANNER, **counts[i], **sums,
                        "timing": timing})
        return out


def groups(envs: int, todo: list[int], per_batch: int) -> list[list[int]]:
    """Fixed groups [g*B, (g+1)*B) restricted to `todo` (so a resumed run batches as a fresh one)."""
    out: dict[int, list[int]] = {}
    for e in sorted(todo):
        out.setdefault(e // per_batch, []).append(e)
    return [out[g] for g in sorted(out)]


def plan_group(rcfg: ResolvedConfig, envs: list[int], progress=None, pool=None) -> list[dict]:
    """plan_environment's results for a group of environments, planned on one batch of roadmaps.

    The group is always padded to its full fixed width (repeating its first environment),
    so an environment's arrays have the same batch shapes on a fresh and on a resumed run.
    """
    cfg = roadmap_config(rcfg.roadmap)
    g = envs[0] // cfg.envs_per_batch
    full = [e for e in range(g * cfg.envs_per_batch, min(rcfg.envs, (g + 1) * cfg.envs_per_batch))]
    batch = RoadmapBatch(rcfg, full, cfg, pool)
    results = batch.run(progress)
    return [r for r in results if r["env"] in set(envs)]


class RoadmapExecutor:
    """The local pool's event interface for the roadmap expert: groups planned in this process."""

    name = "roadmap"

    def __init__(self, rcfg: ResolvedConfig):
        self.rcfg = rcfg
        self.workers = 1

    def run(self, envs):
        cfg = roadmap_config(self.rcfg.roadmap)
        pool = host_pool(self.rcfg)
        yield ("ready", None)
        try:
            for group in groups(self.rcfg.envs, list(envs), cfg.envs_per_batch):
                events: list = []
                results = plan_group(self.rcfg, group, pool=pool,
                                     progress=lambda e, n, f, g=set(group), ev=events:
                                     ev.append(("progress", e, n, f)) if e in g else None)
                yield from events
                for r in results:
                    yield ("done", r["env"], r)
        finally:
            if pool is not None:
                pool.shutdown(cancel_futures=True)
