"""The Ray executor: one Ray task per environment, on a cluster or on this machine.

    mjxplan generate --out data/big executor=ray ray.address=auto envs=100000 workers=0

Each environment is one task running `plan_environment` (the same function the
local pool's workers run, on the same frozen config), so a Ray run writes the
same shards, byte for byte, as the local pool. Tasks hold `ray.num_cpus` CPUs
(and `ray.num_gpus` GPUs, for GPU experts); a task whose worker process or node
dies is rerun up to `ray.max_retries` times, then reported lost. Exceptions a
task raises are never retried (planning is deterministic: it would fail
again). The driver (the process that called `generate`) receives each
environment's shard bytes and alone writes shards and the manifest, so killing
it and rerunning resumes like the local pool; tasks it leaves behind die with it
(Ray cancels the tasks of a dead driver).

At most `workers` tasks are submitted at once (0: twice the number the cluster's
resources run at once, so no slot waits on the driver); the results in flight
bound the object store's use.

Fault injection for tests (read by the driver, passed to the tasks):
MJXPLAN_FAULT_CRASH_ENV=i makes every attempt at environment i exit abruptly;
MJXPLAN_FAULT_HOLD=i:DIR makes a task of environment i write its process id to
DIR/env_i.pid and wait while that file exists (so a test can kill it mid-task).
"""
from __future__ import annotations

import logging
import os
import time
from collections import deque

from ..errors import UserError
from .config import RayConfig, ResolvedConfig
from .environment import plan_environment
from .ray_progress import Reporter

log = logging.getLogger("mjxplan")
INSTALL = 'pip install -e ".[ray]" (or pip install "ray>=2.9")'
PROGRESS_EVERY = 0.5  # seconds between a task's progress reports: the bar stays live, the actor idle
SYNC_TIMEOUT = 60.0  # seconds a task or the driver waits on the reports actor (it may still be starting)


def require_ray():
    """The `ray` module, or a one-line UserError saying how to install it."""
    try:
        import ray
    except ImportError:
        raise UserError(f"executor=ray needs Ray, which is not installed: {INSTALL}") from None
    return ray


def connect(settings: RayConfig):
    """Connect to (or start) the Ray cluster `settings.address` names; returns (ray, whether this call
    connected: then the caller disconnects when done, which stops a `local` cluster).

    A process already connected (it called `ray.init` itself) keeps its connection.
    """
    ray = require_ray()
    if ray.is_initialized():
        return ray, False
    address = settings.address.strip()
    kwargs = dict(logging_level=logging.WARNING, configure_logging=True, log_to_driver=True)
    try:
        if address == "local":
            ray.init(address="local", include_dashboard=False, **kwargs)
        else:
            ray.init(address=address, **kwargs)
    except ConnectionError as e:
        first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise UserError(f"config key 'ray.address': no Ray cluster at {address!r} ({first}); start one with "
                        f"`ray start --head`, or use ray.address=local to start one for this run") from None
    except (ValueError, RuntimeError) as e:
        first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise UserError(f"config key 'ray.address': cannot connect to {address!r}: {first}") from None
    return ray, True


def task_options(settings: RayConfig, name: str) -> dict:
    """Ray task options from the settings: resources, retries of dead workers, never of exceptions."""
    return dict(num_cpus=settings.num_cpus, num_gpus=settings.num_gpus, max_retries=settings.max_retries,
                retry_exceptions=False, name=name)


def task_environment(num_gpus: float) -> None:
    """In a task, before JAX starts: no accelerator without a GPU share; a fractional share caps JAX's memory."""
    if num_gpus == 0:
        os.environ.setdefault("JAX_PLATFORMS", "cpu")  # generation's validity is MuJoCo's C collision
    elif num_gpus < 1:  # JAX preallocates 75% of the card: tasks sharing one would not fit
        os.environ.setdefault("XLA_PYTHON_CLIENT_MEM_FRACTION", f"{0.9 * num_gpus:.2f}")


def user_error(err) -> UserError | None:
    """The UserError a task raised (Ray wraps it in a RayTaskError), if that is what it raised."""
    cause = getattr(err, "cause", None)
    return cause if isinstance(cause, UserError) else None


def _faults() -> dict:
    """The test hooks, read from the driver's environment (workers on other nodes do not see it)."""
    out = {}
    if os.environ.get("MJXPLAN_FAULT_CRASH_ENV"):
        out["crash_env"] = int(os.environ["MJXPLAN_FAULT_CRASH_ENV"])
    if os.environ.get("MJXPLAN_FAULT_HOLD"):
        env, _, folder = os.environ["MJXPLAN_FAULT_HOLD"].partition(":")
        out["hold"] = (int(env), folder)
    return out


def _hold(folder: str, env: int) -> None:
    path = os.path.join(folder, f"env_{env}.pid")
    tmp = f"{path}.{os.getpid()}.tmp"
    with open(tmp, "w") as f:
        f.write(str(os.getpid()))
    os.replace(tmp, path)
    deadline = time.monotonic() + 120
    while os.path.exists(path) and time.monotonic() < deadline:
        time.sleep(0.02)


def plan_task(rcfg: ResolvedConfig, env: int, reporter, faults: dict, every: float = PROGRESS_EVERY) -> dict:
    """One environment in a Ray worker: `plan_environment`, reporting progress to the driver's actor."""
    task_environment(rcfg.ray.num_gpus)
    if reporter is not None:
        reporter.report.remote(env, -1, 0)  # started: the driver's "ready"
    if faults.get("crash_env") == env:
        os._exit(13)
    if "hold" in faults and faults["hold"][0] == env:
        _hold(faults["hold"][1], env)
    last = [0.0]

    def progress(stored: int, failures: int) -> None:
        now = time.monotonic()
        if reporter is not None and now - last[0] >= every:
            last[0] = now
            reporter.report.remote(env, stored, failures)

    result = plan_environment(rcfg, env, progress=progress)
    if reporter is not None:  # the driver drains after the result: every report is in, never one after it
        import ray

        try:
            ray.get(reporter.sync.remote(), timeout=SYNC_TIMEOUT)
        except ray.exceptions.RayError as e:  # a lost actor or timeout loses progress lines, never the result
            log.info("environment %d: progress reports not confirmed (%s)", env, type(e).__name__)
    return result


class RayExecutor:
    """Environments as Ray tasks (see the module docstring); yields the local pool's events."""

    name = "ray"

    def __init__(self, rcfg: ResolvedConfig, workers: int):
        self.rcfg, self.settings = rcfg, rcfg.ray
        self.ray, self.started = connect(self.settings)
        self.workers = workers if workers > 0 else 2 * self._slots()
        self.progress_every = PROGRESS_EVERY
        # started now, so its process is up by the time tasks report (run() kills it)
        self.reporter = self.ray.remote(Reporter).options(num_cpus=0).remote() if self.settings.progress else None

    def _slots(self) -> int:
        """How many tasks the cluster's resources run at once (at least 1: an autoscaler may add nodes)."""
        res = self.ray.cluster_resources()
        s = self.settings
        fits = []
        if s.num_cpus:
            fits.append(int(res.get("CPU", 0) // s.num_cpus))
        if s.num_gpus:
            fits.append(int(res.get("GPU", 0) // s.num_gpus))
        return max(1, min(fits))

    def _reports(self, drain, after_result: bool):
        """(reports, the drain still unanswered). Between results: what the actor holds if it has answered, never
        waiting on it (it may still be starting). After a result: the ended task waited until the actor took its
        reports, so a drain asked now holds them all; it is waited for, so they come before the "done"."""
        ray = self.ray
        drain = drain or self.reporter.drain.remote()
        try:
            if not after_result:
                return (ray.get(drain), None) if ray.wait([drain], timeout=0)[0] else ([], drain)
            events = ray.get(drain, timeout=SYNC_TIMEOUT)
            return events + ray.get(self.reporter.drain.remote(), timeout=SYNC_TIMEOUT), None
        except ray.exceptions.RayError as e:  # a lost or silent actor costs progress lines, never the run
            log.info("progress reports lost (%s)", type(e).__name__)
            return [], None

    def run(self, envs):
        """Plan `envs`; yields ("ready", None), ("progress", env, stored, failures), ("done", env, result)
        and ("lost", env, reason)."""
        ray, s = self.ray, self.settings
        from ray.exceptions import RayTaskError, TaskCancelledError

        task = ray.remote(plan_task).options(**task_options(s, "mjxplan-env"))
        reporter = self.reporter
        rcfg_ref, faults = ray.put(self.rcfg), _faults()
        pending, inflight = deque(envs), {}  # ObjectRef -> env
        ready_sent, drain = False, None
        try:
            while pending or inflight:
                while pending and len(inflight) < self.workers:
                    env = pending.popleft()
                    inflight[task.remote(rcfg_ref, env, reporter, faults, self.progress_every)] = env
                finished, _ = ray.wait(list(inflight), num_returns=1, timeout=PROGRESS_EVERY)
                if reporter is not None:
                    events, drain = self._reports(drain, after_result=bool(finished))
                    running = set(inflight.values())
                    for env, stored, failures in events:
                        if not ready_sent:
                            ready_sent = True
                            yield ("ready", None)
                        if stored >= 0 and env in running:  # drop reports after the result (a task whose sync timed out)
                            yield ("progress", env, stored, failures)
                for ref in finished:
                    env = inflight.pop(ref)
                    try:
                        result = ray.get(ref)
                    except RayTaskError as e:
                        if user_error(e) is not None:
                            raise UserError(f"environment {env}: {user_error(e)}") from None
                        cause = getattr(e, "cause", None)
                        text = str(cause if cause is not None else e).strip().splitlines()
                        log.info("environment %d failed:\n%s", env, e)
                        yield ("lost", env, text[-1] if text else type(e).__name__)
                        continue
                    except TaskCancelledError:  # pragma: no cover - only when we cancel
                        continue
                    except ray.exceptions.RayError as e:  # worker or node died max_retries + 1 times, object lost
                        log.info("environment %d lost:\n%s", env, e)
                        yield ("lost", env, f"Ray task failed {s.max_retries + 1} times ({type(e).__name__})")
                        continue
                    if not ready_sent:
                        ready_sent = True
                        yield ("ready", None)
                    yield ("done", env, result)
        finally:
            for ref in inflight:  # Ctrl-C, a user error or an abandoned generator: stop what still runs
                ray.cancel(ref, force=True)
            if reporter is not None:
                ray.kill(reporter)
            if self.started:
                ray.shutdown()
                self.started = False
