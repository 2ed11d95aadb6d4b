"""Host work of the roadmap expert: query sampling and the dense re-check, in-process or on a pool.

Both are CPU work per environment (MuJoCo's C checker), the same calls `plan_environment`
makes, so their results do not depend on where they run. Off the CPU JAX backend a pool of
spawned CPU processes does them while the main process holds the accelerator.
"""
from __future__ import annotations

import json

import numpy as np

from ..caching import LRU
from ..experts.roadmap import backend
from .config import ResolvedConfig


# -- host work (query sampling, dense re-check): in this process or a pool of CPU processes --------

_HOST = LRU(64)  # (run, env) -> the CPU checker of this process (the pool's workers keep theirs)


def _host_checker(rcfg: ResolvedConfig, env: int):
    from ..collision.checker import Checker
    from .environment import build_scene

    key = (json.dumps(rcfg.identity(), sort_keys=True), env)
    return _HOST.get(key, lambda: Checker(build_scene(rcfg, env), margin=rcfg.margin, backend="cpu"))


def host_queries(rcfg: ResolvedConfig, env: int, pending: list[tuple[int, int]], checker=None) -> list[tuple]:
    """(j, attempt, start, goal) of each pending query, drawn as plan_environment draws them."""
    from .queries import sample_query
    from .seeds import query_rng

    c = checker or _host_checker(rcfg, env)
    return [(j, a, *sample_query(c, query_rng(rcfg.seed, env, j, a), rcfg.min_distance)) for j, a in pending]


def host_recheck(rcfg: ResolvedConfig, env: int, paths: list[np.ndarray], checker=None) -> np.ndarray:
    """The dense re-check of plan_environment, for a batch of paths of one environment."""
    if not paths:
        return np.zeros(0, dtype=bool)
    c = checker or _host_checker(rcfg, env)
    L = np.array([len(p) for p in paths])
    pad = np.zeros((len(paths), L.max(), paths[0].shape[1]))
    for r, p in enumerate(paths):
        pad[r, : L[r]] = p
    return c.paths_valid(pad, L, resolution=rcfg.recheck_resolution)


def _pool_init():
    import os

    os.environ["JAX_PLATFORMS"] = "cpu"


def pool_call(args):
    fn, rcfg, env, arg = args
    return fn(rcfg, env, arg)


def host_pool(rcfg: ResolvedConfig):
    """A process pool for the host work, or None (on the CPU backend the main process does it;
    MJXPLAN_ROADMAP_POOL=1 forces the pool there, for tests)."""
    import multiprocessing as mp
    import os
    from concurrent.futures import ProcessPoolExecutor

    forced = os.environ.get("MJXPLAN_ROADMAP_POOL") == "1"
    if (backend() == "cpu" and not forced) or rcfg.workers <= 1:
        return None
    return ProcessPoolExecutor(rcfg.workers, mp_context=mp.get_context("spawn"), initializer=_pool_init)
