"""MPNet's neural planner, written for one query and vectorized over many.

One query (`Core.plan_one`), all in JAX with fixed-size buffers:

  1. bidirectional planning: the start-side and goal-side ends take turns
     to step with PNet towards the other end (dropout on: stochastic
     proposals); after each step a straight motion between the two ends is
     checked; at most `steps` steps;
  2. lazy vertex contraction (LVC): from each kept waypoint, jump to the
     farthest later waypoint that a collision-free straight motion reaches;
     the motions found are the path's segments, so LVC is also the
     feasibility check (a segment with no valid motion is marked bad);
  3. replanning, up to `attempts` times: drop waypoints in collision,
     re-plan every bad segment with a bidirectional planning of
     `replan_steps` steps whose PNet steps shrink by `step_shrink` per
     attempt, then LVC again.

Every check goes through the MJX validity core (`BatchChecker._fn`), so the
whole thing jits, and `jax.vmap` plans thousands of queries in one call.
Loops are `lax.while_loop`s with masks; under vmap they run until the
slowest query of the batch is done. A motion is checked at the same states
as `Checker.motions_valid` (n = ceil(distance / (resolution * extent))),
visited in a strided order (every R-th state first) so that a collision
anywhere on a long motion is usually found in the first chunk.

`NeuralPlanner` is the numpy boundary: it encodes the clouds once, pads the
queries into fixed-size batches, and returns paths; `plan()` is the
single-query API behind `mjxplan plan`.
"""
from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ..errors import UserError
from .config import PlannerConfig

CAUSES = ("success", "invalid_query", "no_connection", "collision", "overflow")


class Ctx(NamedTuple):
    """What one query plans with: network, environment, checker fields."""

    pnet: dict
    z: jax.Array
    fields: tuple
    env: jax.Array


class Core:
    """The pieces of the single-query planner, closed over static settings."""

    def __init__(self, model, check_fn, cfg: PlannerConfig):
        self.model, self.cfg, self.check_fn = model, cfg, check_fn
        self.space, self.norm = model.space, model.normalizer
        self.d = self.space.dim
        self.K = cfg.nodes
        self.half = (max(cfg.steps, cfg.replan_steps) + 1) // 2 + 1  # nodes per tree
        self.step_len = cfg.resolution * self.space.max_extent

    # -- primitives -------------------------------------------------------------
    def valid(self, ctx: Ctx, q):
        return self.check_fn(ctx.fields, jnp.full(q.shape[0], ctx.env, jnp.int32), q)

    def motion(self, ctx: Ctx, a, b, enabled=True):
        """(valid, states checked) of the straight motion a -> b; (False, 0) when not enabled."""
        C = self.cfg.chunk
        n = jnp.maximum(1, jnp.ceil(self.space.distance(a, b) / self.step_len)).astype(jnp.int32)
        rounds = (n + C) // C  # ceil((n + 1) / C)
        ar = jnp.arange(C, dtype=jnp.int32)

        def cond(c):
            r, ok, _ = c
            return ok & (r < rounds)

        def body(c):
            r, ok, cnt = c
            k = r + rounds * ar  # strided: round r checks states r, r + R, r + 2R, ...
            inside = k <= n
            t = jnp.minimum(k, n).astype(jnp.float32) / n.astype(jnp.float32)
            s = self.space.interpolate(jnp.broadcast_to(a, (C, self.d)), jnp.broadcast_to(b, (C, self.d)), t)
            ok = ok & jnp.all(self.valid(ctx, s) | ~inside)
            return r + 1, ok, cnt + jnp.sum(inside, dtype=jnp.int32)

        _, ok, cnt = jax.lax.while_loop(cond, body, (jnp.int32(0), jnp.asarray(enabled), jnp.int32(0)))
        return ok & enabled, cnt

    def propose(self, ctx: Ctx, x, target, key, scale):
        """PNet's next state from x towards target, the step scaled by `scale`."""
        inp = jnp.concatenate([ctx.z, self.norm.encode(x), self.norm.encode(target)], -1)
        r = self.model.apply("pnet", ctx.pnet, inp, key if self.cfg.dropout else None)
        y = self.norm.decode(r)
        return self.space.interpolate(x, y, scale)

    # -- bidirectional planning ----------------------------------------------------
    def bidir(self, ctx: Ctx, a, b, steps, scale, key, enabled):
        """Plan a -> b; returns (interior nodes [2H, d] in order, count, connected, checks).

        Each round first tests the straight motion between the two ends (the
        first round: a -> b itself), then, if they do not connect, moves one
        end with PNet: one motion check per round, in one place of the code.
        """
        H = self.half
        fwd = jnp.zeros((H, self.d), jnp.float32).at[0].set(a)
        bwd = jnp.zeros((H, self.d), jnp.float32).at[0].set(b)

        def cond(c):
            _, _, _, nf, _, nb, step, conn, _, done = c
            return enabled & ~conn & ~done

        def body(c):
            fa, fb, fwd, nf, bwd, nb, step, _, checks, _ = c
            conn, cnt = self.motion(ctx, fa, fb)
            done = (step >= steps) | (nf >= H) | (nb >= H)
            grow = ~conn & ~done
            front = step % 2 == 0  # the start side moves on even steps
            x, t = jnp.where(front, fa, fb), jnp.where(front, fb, fa)
            new = self.propose(ctx, x, t, jax.random.fold_in(key, step), scale)
            gf, gb = grow & front, grow & ~front
            fwd = fwd.at[jnp.minimum(nf, H - 1)].set(jnp.where(gf, new, fwd[jnp.minimum(nf, H - 1)]))
            bwd = bwd.at[jnp.minimum(nb, H - 1)].set(jnp.where(gb, new, bwd[jnp.minimum(nb, H - 1)]))
            fa, fb = jnp.where(gf, new, fa), jnp.where(gb, new, fb)
            return fa, fb, fwd, nf + gf, bwd, nb + gb, step + grow, conn, checks + cnt, done

        init = (a, b, fwd, jnp.int32(1), bwd, jnp.int32(1), jnp.int32(0), jnp.bool_(False), jnp.int32(0),
                jnp.bool_(False))
        _, _, fwd, nf, bwd, nb, _, conn, checks, _ = jax.lax.while_loop(cond, body, init)
        m = jnp.arange(2 * H, dtype=jnp.int32)
        fi = jnp.clip(1 + m, 0, H - 1)
        bi = jnp.clip(nb - 1 - (m - (nf - 1)), 0, H - 1)
        nodes = jnp.where((m < nf - 1)[:, None], fwd[fi], bwd[bi])
        return nodes, nf + nb - 2, conn & enabled, checks

    # -- path operations -------------------------------------------------------------
    def _pad(self, path, L):
        i = jnp.arange(self.K)
        return jnp.where((i < L)[:, None], path, path[jnp.maximum(L - 1, 0)])

    def drop_invalid(self, ctx: Ctx, path, L, seg_ok, enabled):
        """Remove waypoints in collision (never the start or the goal); also returns the validity of the ends."""
        K = self.K
        i = jnp.arange(K)
        v = self.valid(ctx, path)
        keep = (v | (i == 0) | (i == L - 1) | ~enabled) & (i < L)
        pos = jnp.cumsum(keep) - 1
        newL = jnp.sum(keep, dtype=jnp.int32)
        tgt = jnp.where(keep, pos, K)
        out = jnp.zeros_like(path).at[tgt].set(path, mode="drop")
        orig = jnp.zeros(K, jnp.int32).at[tgt].set(i.astype(jnp.int32), mode="drop")
        nxt = jnp.roll(orig, -1)
        ok = seg_ok[orig] & (nxt == orig + 1) & (i < newL - 1)
        ends = v[0] & v[L - 1]
        return self._pad(out, newL), newL, ok, L.astype(jnp.int32), ends

    def repair(self, ctx: Ctx, path, L, seg_ok, steps, scale, key, active):
        """Re-plan every bad segment with bidirectional planning; insert the nodes."""
        K, H2 = self.K, 2 * self.half
        ar = jnp.arange(H2, dtype=jnp.int32)

        def cond(c):
            return active & (c[0] < L - 1)

        def body(c):
            i, out, w, overflow, joined, checks = c
            out = out.at[w].set(path[i])
            w = w + 1
            need = ~seg_ok[i]
            nodes, cnt, conn, cc = self.bidir(ctx, path[i], path[i + 1], steps, scale, jax.random.fold_in(key, i),
                                              need)
            cnt = jnp.where(need, cnt, 0)
            fits = w + cnt + (L - 1 - i) <= K
            cnt = jnp.where(fits, cnt, 0)
            out = out.at[jnp.where(ar < cnt, w + ar, K)].set(nodes, mode="drop")
            return (i + 1, out, w + cnt, overflow | (need & ~fits), joined & (conn | ~need),
                    checks + cc)

        init = (jnp.int32(0), jnp.zeros_like(path), jnp.int32(0), jnp.bool_(False), jnp.bool_(True), jnp.int32(0))
        i, out, w, overflow, joined, checks = jax.lax.while_loop(cond, body, init)
        out = out.at[w].set(path[L - 1])
        out, L = jnp.where(active, out, path), jnp.where(active, w + 1, L)  # inactive: unchanged
        return self._pad(out, L), L, overflow, joined, checks

    def lvc(self, ctx: Ctx, path, L, active=True):
        """Lazy vertex contraction; returns (path, L, segment ok flags [K], checks)."""

        def outer_cond(c):
            return active & (c[0] < L - 1)

        def outer(c):
            i, out, seg_ok, w, checks = c

            def icond(s):
                j, found, _ = s
                return ~found & (j > i)

            def ibody(s):
                j, _, cnt = s
                ok, cc = self.motion(ctx, path[i], path[j])
                return jnp.where(ok, j, j - 1), ok, cnt + cc

            j, found, cnt = jax.lax.while_loop(icond, ibody, (L - 1, jnp.bool_(False), jnp.int32(0)))
            j = jnp.where(found, j, i + 1)
            return j, out.at[w].set(path[j]), seg_ok.at[w - 1].set(found), w + 1, checks + cnt

        init = (jnp.int32(0), jnp.zeros_like(path).at[0].set(path[0]), jnp.zeros(self.K, bool), jnp.int32(1),
                jnp.int32(0))
        _, out, seg_ok, w, checks = jax.lax.while_loop(outer_cond, outer, init)
        out, w = jnp.where(active, out, path), jnp.where(active, w, L)
        return self._pad(out, w), w, seg_ok, checks

    # -- one query ----------------------------------------------------------------------
    def plan_one(self, pnet, fields, latents, env, start, goal, seed):
        """Plan one query. Returns a dict of arrays: path [K, d], length, success, cause, ..."""
        cfg, K = self.cfg, self.K
        start, goal = jnp.asarray(start, jnp.float32), jnp.asarray(goal, jnp.float32)
        ctx = Ctx(pnet, latents[env], fields, env)
        key = jax.random.fold_in(jax.random.key(cfg.seed), seed)
        path = jnp.broadcast_to(goal, (K, self.d)).at[0].set(start)
        i = jnp.arange(K)

        def cond(c):
            attempt, feasible, query_ok = c[0], c[4], c[9]
            return query_ok & ~feasible & (attempt <= cfg.attempts)

        def body(c):
            attempt, path, L, seg_ok, _, overflow, _, checks, first, _ = c
            k = jax.random.fold_in(key, attempt)
            steps = jnp.where(attempt == 0, cfg.steps, cfg.replan_steps)
            scale = jnp.float32(cfg.step_shrink) ** attempt.astype(jnp.float32)
            # attempt 0: [start, goal] only, which checks the query's endpoints
            path, L, seg_ok, c1, ends = self.drop_invalid(ctx, path, L, seg_ok, attempt > 0)
            path, L, ovf, joined, c2 = self.repair(ctx, path, L, seg_ok, steps, scale, k, ends)
            path, L, seg_ok, c3 = self.lvc(ctx, path, L, ends)
            feasible = ends & jnp.all(seg_ok | (i >= L - 1))
            first = jnp.where(attempt == 0, joined, first)
            return (attempt + 1, path, L, seg_ok, feasible, overflow | ovf, joined, checks + c1 + c2 + c3, first,
                    ends)

        init = (jnp.int32(0), path, jnp.int32(2), jnp.zeros(K, bool), jnp.bool_(False), jnp.bool_(False),
                jnp.bool_(False), jnp.int32(0), jnp.bool_(False), jnp.bool_(True))
        attempt, path, L, _, feasible, overflow, joined, checks, first, query_ok = jax.lax.while_loop(cond, body, init)
        success = query_ok & feasible
        cause = jnp.select([success, ~query_ok, overflow, ~joined], [0, 1, 4, 2], 3)
        seg = self.space.distance(path[:-1], path[1:])
        cost = jnp.sum(jnp.where(i[:-1] < L - 1, seg, 0.0))
        return {"path": path, "length": L, "success": success, "cause": cause.astype(jnp.int32), "checks": checks,
                "attempts": jnp.maximum(attempt - 1, 0), "first_connected": first, "cost": cost}


# -- numpy boundary -----------------------------------------------------------------------

HOST_ONLY = ("batch", "hybrid", "expert", "verify")  # settings the jitted planner does not see
_PLANNERS: dict = {}  # (spec, checker function, config) -> (Core, batched jit, single jit)


def _compiled(model, check_fn, config: PlannerConfig):
    """The jitted planners, shared by every NeuralPlanner of the same model spec, family and settings.

    Parameters, encodings and checker fields are arguments, so models of one
    spec (and evaluations of several checkpoints) reuse one compilation.
    """
    from .. import config as cfglib

    traced = {k: v for k, v in cfglib.to_dict(config).items() if k not in HOST_ONLY}
    key = (json.dumps(model.spec.to_dict(), sort_keys=True), id(check_fn), json.dumps(traced, sort_keys=True))
    if key not in _PLANNERS:
        core = Core(model, check_fn, config)
        batched = jax.jit(jax.vmap(core.plan_one, in_axes=(None, None, None, 0, 0, 0, 0)))
        _PLANNERS[key] = (core, batched, jax.jit(core.plan_one))
    return _PLANNERS[key]


@dataclass
class PlanBatch:
    """Results of planning a batch of queries (numpy)."""

    paths: list  # [L_i, d] float64 arrays (the nodes actually planned, success or not)
    success: np.ndarray
    cause: np.ndarray  # index into CAUSES
    checks: np.ndarray
    attempts: np.ndarray
    cost: np.ndarray
    seconds: float  # wall time of the jitted planning (after compilation)

    def causes(self) -> dict[str, int]:
        return {CAUSES[c]: int(np.sum(self.cause == c)) for c in range(len(CAUSES)) if np.any(self.cause == c)}


class NeuralPlanner:
    """The neural planner over the environments of one family (one compiled checker).

        planner = NeuralPlanner(model, scenes, clouds, PlannerConfig())
        result = planner.plan(env_rows, starts, goals, seeds)
    """

    def __init__(self, model, scenes, clouds, config: PlannerConfig = PlannerConfig()):
        from ..validity import BatchChecker

        if len(scenes) != len(clouds):
            raise ValueError(f"{len(scenes)} scenes but {len(clouds)} clouds")
        for s in scenes:
            if s.space.kind != model.space.kind or s.space.dim != model.space.dim:
                raise UserError(f"{model.path} plans in a {model.space.kind} space of dimension {model.space.dim}; "
                                f"scene {s.name!r} has a {s.space.kind} space of dimension {s.space.dim}")
        self.model, self.scenes, self.config = model, list(scenes), config
        self.checker = BatchChecker(self.scenes, margin=config.margin)
        self.latents = model.encode(clouds)
        self.core, self._batched, self._single = _compiled(model, self.checker._fn, config)
        self._cpu: dict[int, object] = {}

    @property
    def space(self):
        return self.model.space

    def cpu_checker(self, env: int):
        from ..validity import Checker

        if env not in self._cpu:
            self._cpu[env] = Checker(self.scenes[env], margin=self.config.margin, backend="cpu")
        return self._cpu[env]

    def _args(self):
        return self.model.params["pnet"], self.checker.fields, self.latents

    def plan(self, env, starts, goals, seeds=None, batch: int | None = None) -> PlanBatch:
        """Plan queries (env row, start, goal) in fixed-size jitted batches."""
        env = np.asarray(env, np.int32).reshape(-1)
        starts = np.asarray(starts, np.float32).reshape(len(env), -1)
        goals = np.asarray(goals, np.float32).reshape(len(env), -1)
        seeds = np.arange(len(env), dtype=np.int32) if seeds is None else np.asarray(seeds, np.int32)
        # fixed batch shapes: a power of two (at least 8) up to the configured batch, so that
        # few distinct shapes are ever compiled
        B = min(batch or self.config.batch, max(8, 1 << int(np.ceil(np.log2(max(1, len(env)))))))
        outs, secs = [], 0.0
        for s in range(0, len(env), B):
            sl = slice(s, s + B)
            m = len(env[sl])
            pad = lambda a: np.concatenate([a, np.repeat(a[:1], B - m, 0)]) if m < B else a  # noqa: E731
            args = [jnp.asarray(pad(a[sl])) for a in (env, starts, goals, seeds)]
            t0 = time.perf_counter()
            r = jax.block_until_ready(self._batched(*self._args(), *args))
            secs += time.perf_counter() - t0
            outs.append({k: np.asarray(v)[:m] for k, v in r.items()})
        r = {k: np.concatenate([o[k] for o in outs]) for k in outs[0]} if outs else None
        return self._result(r, secs)

    def plan_single(self, env: int, start, goal, seed: int = 0) -> PlanBatch:
        """One query through the un-vmapped jitted planner (for latency and cross-checks)."""
        args = (jnp.int32(env), jnp.asarray(start, jnp.float32), jnp.asarray(goal, jnp.float32), jnp.int32(seed))
        t0 = time.perf_counter()
        r = jax.block_until_ready(self._single(*self._args(), *args))
        secs = time.perf_counter() - t0
        return self._result({k: np.asarray(v)[None] for k, v in r.items()}, secs)

    def _result(self, r, secs) -> PlanBatch:
        if r is None:
            z = np.zeros(0)
            return PlanBatch([], z.astype(bool), z.astype(int), z.astype(int), z.astype(int), z, secs)
        paths = [r["path"][b, : r["length"][b]].astype(np.float64) for b in range(len(r["length"]))]
        return PlanBatch(paths, r["success"].astype(bool), r["cause"].astype(int), r["checks"].astype(np.int64),
                         r["attempts"].astype(int), r["cost"].astype(np.float64), secs)

    def verify(self, env, result: PlanBatch) -> np.ndarray:
        """Dense re-check (CPU, float64) of the successful paths; failures get cause 'collision'."""
        env = np.asarray(env).reshape(-1)
        ok = result.success.copy()
        for e in np.unique(env[ok]):
            idx = np.flatnonzero(ok & (env == e))
            from ..dataset import pad_paths

            arr, lengths = pad_paths([result.paths[i] for i in idx], self.space.dim)
            good = self.cpu_checker(int(e)).paths_valid(arr, lengths, self.config.resolution)
            bad = idx[~good]
            result.success[bad] = False
            result.cause[bad] = CAUSES.index("collision")
        return result.success


# -- the single-query API (mjxplan plan) ------------------------------------------------------

def _as_state(name: str, q, space) -> np.ndarray:
    q = np.asarray(q, dtype=np.float64).reshape(-1)
    if len(q) != space.dim:
        raise UserError(f"{name} has {len(q)} values; the {space.kind} space needs {space.dim} "
                        f"({', '.join(space.names)})")
    return space.normalize(q)


def check_query(checker, start, goal, env) -> None:
    """UserError naming the endpoint that is out of bounds or in collision."""
    space = checker.space
    for name, q in (("start", start), ("goal", goal)):
        if not bool(space.in_bounds(q)):
            raise UserError(f"{name} {np.round(q, 4).tolist()} is outside the bounds "
                            f"{list(space.low)}..{list(space.high)} of environment {env}")
        if not checker.valid_one(q):
            raise UserError(f"{name} {np.round(q, 4).tolist()} is in collision in environment {env}")


def plan(model, data, env: int, start, goal, out=None, taskfile=None, config: PlannerConfig = PlannerConfig(),
         seed: int = 0) -> dict:
    """Plan one query in dataset environment `env`; write path JSON (and a Kautham taskfile).

    `model`: checkpoint path or LoadedModel; `data`: native directory (or
    dataset with a native encoding) or NativeData.
    """
    from .checkpoint import LoadedModel, load_model, write_json
    from .data import NativeData
    from .hybrid import Hybrid

    model = model if isinstance(model, LoadedModel) else load_model(model)
    data = data if isinstance(data, NativeData) else NativeData.open(data)
    model.check_data(data)
    split_name, row = data.find_env(int(env))
    split = data.split(split_name)
    scene = data.scenes([int(env)])[0]
    space = model.space
    start, goal = _as_state("start", start, space), _as_state("goal", goal, space)
    planner = NeuralPlanner(model, [scene], split.clouds[row:row + 1], config)
    check_query(planner.cpu_checker(0), start, goal, env)
    r = planner.plan_single(0, start, goal, seed)
    if config.verify:
        planner.verify([0], r)
    record = {"env": int(env), "start": start.tolist(), "goal": goal.tolist(), "neural_success": bool(r.success[0]),
              "cause": CAUSES[int(r.cause[0])], "checks": int(r.checks[0]), "attempts": int(r.attempts[0]),
              "neural_seconds": r.seconds, "model": str(model.path), "data": str(data.root), "seed": int(seed)}
    path, mode = (r.paths[0] if r.success[0] else None), "neural"
    if not r.success[0] and config.hybrid:
        h = Hybrid(planner, config).repair(0, r.paths[0], seed)
        record.update(hybrid_status=h.status, expert_calls=h.expert_calls, hybrid_seconds=h.seconds)
        if h.path is not None:
            path, mode = h.path, "hybrid"
    record["success"] = path is not None
    record["mode"] = mode if path is not None else "failed"
    record["path"] = None if path is None else np.asarray(path).tolist()
    record["cost"] = None if path is None else float(np.sum(space.distance(path[:-1], path[1:])))
    if taskfile is not None:
        if path is None:
            raise UserError(f"no path found from {start.tolist()} to {goal.tolist()} in environment {env}; "
                            f"no taskfile written")
        write_task(scene, path, taskfile)
        record["taskfile"] = str(taskfile)
    if out is not None:
        write_json(Path(out), record)
    return record


def write_task(scene, path, out) -> None:
    try:
        from ..codecs.taskfile import write_taskfile
    except ImportError as e:
        raise UserError(f"cannot write a taskfile: the taskfile codec is not available ({e})") from None
    write_taskfile(scene, np.asarray(path), Path(out))


def dumps(record: dict) -> str:
    return json.dumps(record, indent=2)
