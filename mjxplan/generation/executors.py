"""Executors: what runs environments, and where.

An executor plans a list of environments and yields events as they happen:
("ready", None) once a worker has started, ("progress", env, stored,
failures), ("done", env, result) with the shard's bytes and counts, and
("lost", env, reason) for an environment whose worker died or failed. A user
error in any environment stops the run and raises it; leaving the generator
(normally, by an exception or by Ctrl-C) stops every worker. The driver
writes shards and the manifest, so an executor never touches the output and
a killed run (SIGKILL included) resumes from the manifest.

The local pool starts workers with the "spawn" method (never fork: the
parent may hold JAX/XLA threads), and a worker asks the kernel to kill it
when the parent dies (PR_SET_PDEATHSIG) and also polls its parent's pid, so
it never outlives a killed main process.

Fault injection for tests: MJXPLAN_FAULT_CRASH_ENV=i makes the worker that
starts environment i exit abruptly.
"""
from __future__ import annotations

import logging
import os
import pickle
import signal
import sys
import threading
import time
from typing import Callable, Iterable, Iterator, Protocol

from ..errors import UserError
from .config import ResolvedConfig
from .environment import plan_environment

log = logging.getLogger("mjxplan")


class Executor(Protocol):
    name: str
    workers: int
    """Environments planned at once (what the run's stats record)."""

    def run(self, envs: Iterable[int]) -> Iterator[tuple]:
        """Plan the environments; yields ("ready", None), ("progress", env, stored, failures),
        ("done", env, result) and ("lost", env, reason) events."""


def _die_with_parent(parent_pid: int) -> None:
    """Never outlive the main process: kernel signal on its death, plus a pid watch."""
    if sys.platform.startswith("linux"):
        try:
            import ctypes

            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(1, signal.SIGKILL, 0, 0, 0)  # PR_SET_PDEATHSIG = 1
        except (OSError, AttributeError):  # pragma: no cover
            pass
    if os.getppid() != parent_pid:  # the parent died before prctl took effect
        os._exit(1)

    def watch():
        while True:
            time.sleep(0.5)
            if os.getppid() != parent_pid:
                os._exit(1)

    threading.Thread(target=watch, daemon=True).start()


def _worker_main(conn, parent_pid: int, rcfg: ResolvedConfig) -> None:
    os.environ["JAX_PLATFORMS"] = "cpu"  # validity in workers is MuJoCo's C collision; keep off accelerators
    _die_with_parent(parent_pid)
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C reaches the whole group: the main process decides
    if "jax" in sys.modules:  # pragma: no cover
        sys.modules["jax"].config.update("jax_platforms", "cpu")
    crash = os.environ.get("MJXPLAN_FAULT_CRASH_ENV")
    conn.send(("ready",))
    while True:
        try:
            env = conn.recv()
        except (EOFError, OSError):
            return
        if env is None:
            return
        if crash is not None and int(crash) == env:
            os._exit(13)
        try:
            result = plan_environment(rcfg, env, progress=lambda n, f, e=env: conn.send(("progress", e, n, f)))
            conn.send(("done", env, result))
        except UserError as e:
            conn.send(("user_error", env, str(e)))
        except Exception:  # noqa: BLE001 - reported to the main process, which loses only this env
            import traceback

            conn.send(("error", env, traceback.format_exc()))


class _Pending:
    """A lazy queue over an iterable of environments: popleft(), and truth while any remain."""

    def __init__(self, items):
        self._it, self._next, self._has = iter(items), None, None

    def __bool__(self) -> bool:
        if self._has is None:
            try:
                self._next, self._has = next(self._it), True
            except StopIteration:
                self._has = False
        return self._has

    def popleft(self):
        if not self:
            raise IndexError("no environments left")
        self._has = None
        return self._next


class LocalPool:
    """The local executor: worker processes on this machine.

    A worker plans one environment at a time and sends back the finished
    shard's bytes; only the main process writes. A crashing worker loses its
    one environment (reported as "lost"; rerunning completes it).
    """

    name = "local"

    def __init__(self, rcfg: ResolvedConfig, workers: int, context: str = "spawn"):
        import multiprocessing as mp

        self.rcfg, self.workers, self.ctx = rcfg, max(1, workers), mp.get_context(context)
        self.max_crashes = 2 * self.workers + 2

    def _start(self):
        parent, child = self.ctx.Pipe()
        p = self.ctx.Process(target=_worker_main, args=(child, os.getpid(), self.rcfg), daemon=True,
                             name="mjxplan-worker")
        p.start()
        child.close()
        return parent, p

    def run(self, envs):
        """Plan `envs`; yields events (see Executor)."""
        from multiprocessing.connection import wait

        pending = _Pending(envs)  # an iterator: memory independent of the number of environments
        live: dict = {}  # conn -> [process, env or None, started]
        crashes = failed_starts = 0
        try:
            for _ in range(self.workers):
                if not pending:
                    break
                conn, p = self._start()
                live[conn] = [p, None, False]
            while live and (pending or any(v[1] is not None for v in live.values())):
                sentinels = {v[0].sentinel: c for c, v in live.items()}
                ready = wait(list(live) + list(sentinels), timeout=0.5)
                for obj in ready:
                    conn = sentinels.get(obj, obj)
                    if conn not in live:
                        continue
                    proc, env, _ = live[conn]
                    dead = False
                    try:
                        while conn.poll():
                            msg = conn.recv()
                            kind = msg[0]
                            if kind == "progress":
                                yield msg
                            elif kind in ("ready", "done", "error"):
                                if kind == "ready":
                                    live[conn][2] = True
                                    yield ("ready", None)
                                elif kind == "done":
                                    yield msg
                                elif kind == "error":
                                    yield ("lost", msg[1], msg[2].strip().splitlines()[-1])
                                    log.info("environment %d failed:\n%s", msg[1], msg[2])
                                nxt = pending.popleft() if pending else None
                                live[conn][1] = nxt
                                conn.send(nxt)
                                env = nxt
                            elif kind == "user_error":
                                raise UserError(f"environment {msg[1]}: {msg[2]}")
                    except (EOFError, OSError, pickle.UnpicklingError, ValueError):  # gone, or died mid-message
                        dead = True
                        proc.kill()
                    if dead or not proc.is_alive():
                        proc.join(1)
                        started = live[conn][2]
                        del live[conn]
                        conn.close()
                        if not started:  # died before "ready": it cannot import or start at all
                            failed_starts += 1
                            if failed_starts >= self.workers + 1 or (not live and failed_starts >= 2):
                                raise UserError(
                                    f"worker processes failed to start (exit code {proc.exitcode}; their error is "
                                    f"printed above); a script that calls generate() must guard it with "
                                    f"`if __name__ == '__main__':`")
                        elif env is not None:
                            crashes += 1
                            yield ("lost", env, f"worker process exited with code {proc.exitcode}")
                            if crashes > self.max_crashes:
                                raise RuntimeError(f"{crashes} worker crashes; giving up (see the log)")
                        if pending and len(live) < self.workers:
                            c, p = self._start()
                            live[c] = [p, None, False]
        finally:
            self._stop(live)

    @staticmethod
    def _stop(live: dict) -> None:
        for conn, (proc, *_) in live.items():
            try:
                conn.send(None)
            except (OSError, BrokenPipeError):
                pass
        deadline = time.monotonic() + 2.0
        for conn, (proc, env, _) in live.items():
            if env is not None:  # busy: do not wait for it
                proc.kill()
            proc.join(max(0.0, deadline - time.monotonic()))
            if proc.is_alive():
                proc.kill()
                proc.join(1)
            conn.close()
        live.clear()


def _roadmap(rcfg: ResolvedConfig, workers: int):
    from .roadmap import RoadmapExecutor  # JAX: only for roadmap runs

    return RoadmapExecutor(rcfg)


EXECUTORS: dict[str, Callable[[ResolvedConfig, int], Executor]] = {"local": LocalPool, "roadmap": _roadmap}


def register_executor(name: str, cls: Callable[[ResolvedConfig, int], Executor]) -> None:
    """A class (or factory) taking (rcfg, workers) whose `run(envs)` generates events."""
    EXECUTORS[name] = cls


def _ray(rcfg: ResolvedConfig, workers: int) -> Executor:
    from .ray_executor import RayExecutor  # lazily: Ray is an optional extra

    return RayExecutor(rcfg, workers)


register_executor("ray", _ray)


def make_executor(name: str, rcfg: ResolvedConfig, workers: int) -> Executor:
    """The executor `name`, ready to run (a user error, before anything is written, if it cannot be)."""
    if name not in EXECUTORS:
        raise UserError(f"config key 'executor': unknown executor {name!r}; valid: {', '.join(EXECUTORS)}")
    return EXECUTORS[name](rcfg, workers)
