"""One map over interchangeable backends: in-process, a local process pool, a Ray cluster.

``imap_unordered(fn, items)`` yields ``(item, value, error)`` as tasks finish, whichever backend runs
them (the pattern of nuplan-devkit's worker pool); the runner above never knows which one it has.
Each backend keeps one task per worker in flight, so an interrupted run loses at most those, and
it kills a task still running ``kill_after`` seconds after it started (the backstop for native code
that ignores the job's own time limit), yielding a :class:`TaskKilled` error for it. ``kill_after``
is a number of seconds, None (never), or a function of the task's item giving its seconds (a task
that runs several jobs gets the sum of their limits).
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Iterable, Iterator
from typing import Any, Protocol

Result = tuple[Any, Any, BaseException | None]
KillAfter = float | Callable[[Any], float | None] | None
"""A task's kill limit [s]: a number, None (never), or a function of the task's item."""


class TaskKilled(TimeoutError):
    """A task that ran past the pool's ``kill_after`` limit and was killed."""


def _overdue(kill_after: KillAfter, item, elapsed: float) -> bool:
    """True when a task of ``item`` running for ``elapsed`` [s] is past its ``kill_after`` limit."""
    limit = kill_after(item) if callable(kill_after) else kill_after
    return bool(limit) and elapsed > limit


class WorkerPool(Protocol):
    """Backends of :func:`make_pool`."""

    name: str
    workers: int

    def imap_unordered(self, fn: Callable[[Any], Any], items: Iterable[Any]) -> Iterator[Result]: ...

    def close(self) -> None: ...


class SequentialPool:
    """Runs tasks one after the other in this process (``--workers 0``; debugging; no kill backstop)."""

    name = "sequential"
    workers = 1

    def __init__(self, kill_after: KillAfter = None) -> None:
        self.kill_after = kill_after

    def imap_unordered(self, fn, items):
        for item in items:
            try:
                yield item, fn(item), None
            except Exception as exc:
                yield item, None, exc

    def close(self) -> None:
        pass


class ProcessPool:
    """A local ``concurrent.futures`` process pool (the benchmark runs one task per scenario).

    Workers are started with ``spawn`` by default: forked workers deadlocked in the route
    planner's multi-threaded C++ (commonroad-clcs) whose thread pool does not survive a fork.
    ``fork`` remains available (tests use it for planners registered only in the test process).

    Each worker exits within about a second when this process dies, even by ``kill -9``
    (:func:`riskplan.runtime.die_with_parent`). A worker that dies (a crash in native code) breaks
    the pool: it is rebuilt and the tasks that were in flight run again one at a time; a task whose
    worker dies while it runs alone fails with ``BrokenProcessPool`` (its row says so) and the batch
    goes on. A task past ``kill_after`` is failed with :class:`TaskKilled` and the workers are killed
    (the others in flight run again).
    """

    name = "process"

    def __init__(self, workers: int, kill_after: KillAfter = None, start_method: str = "spawn") -> None:
        self.workers = max(int(workers), 1)
        self.kill_after = kill_after
        self.start_method = start_method
        self._executor = None

    def _new(self):
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        from riskplan.runtime import die_with_parent

        # every worker exits when this process dies (kill -9 included): no orphans holding memory
        return ProcessPoolExecutor(max_workers=self.workers, mp_context=multiprocessing.get_context(self.start_method),
                                   initializer=die_with_parent, initargs=(os.getpid(),))

    def _kill_workers(self) -> None:
        for proc in list(getattr(self._executor, "_processes", {}).values()):
            if proc.is_alive():
                proc.kill()

    def imap_unordered(self, fn, items):
        from concurrent.futures import FIRST_COMPLETED, wait
        from concurrent.futures.process import BrokenProcessPool

        queue = list(items)[::-1]
        suspects: list = []  # in flight when a worker died: run again, one at a time
        in_flight: dict = {}  # future -> (item, ran alone, start time)
        self._executor = self._new()
        while queue or suspects or in_flight:
            if suspects:
                if not in_flight:
                    item = suspects.pop()
                    in_flight[self._executor.submit(fn, item)] = (item, True, time.monotonic())
            else:
                while queue and len(in_flight) < self.workers:
                    item = queue.pop()
                    in_flight[self._executor.submit(fn, item)] = (item, False, time.monotonic())
            done, _ = wait(list(in_flight), timeout=1.0 if self.kill_after else None, return_when=FIRST_COMPLETED)
            broken = False
            for fut in done:
                item, alone, _ = in_flight.pop(fut)
                try:
                    yield item, fut.result(), None
                except BrokenProcessPool as exc:
                    broken = True
                    if alone:
                        yield item, None, BrokenProcessPool(f"its worker process died ({exc})")
                    else:
                        suspects.append(item)
                except Exception as exc:
                    yield item, None, exc
            now = time.monotonic()
            overdue = [f for f, (it, _, t0) in in_flight.items() if _overdue(self.kill_after, it, now - t0)]
            if overdue:
                for fut in overdue:
                    item, _, t0 = in_flight.pop(fut)
                    yield item, None, TaskKilled(f"killed after {now - t0:.0f} s")
                self._kill_workers()
                broken = True
            if broken:
                for fut, (item, _, _) in list(in_flight.items()):
                    in_flight.pop(fut)
                    suspects.append(item)
                self._kill_workers()
                self._executor.shutdown(wait=False, cancel_futures=True)
                self._executor = self._new()
        self.close()

    def close(self) -> None:
        if self._executor is None:
            return
        procs = list(getattr(self._executor, "_processes", {}).values())
        self._executor.shutdown(wait=False, cancel_futures=True)
        for proc in procs:  # on an interrupt: stop the jobs in flight now
            if proc.is_alive():
                proc.terminate()
        for proc in procs:
            proc.join(timeout=5)
        self._executor = None


class RayPool:
    """Tasks on a Ray cluster: ``ray.init(address=...)``; address ``local`` starts a local Ray.

    A Ray already initialised by the caller (e.g. a test's ``ray.init(num_cpus=2)``) is used as is
    and left running. Scenario paths must be readable on the Ray nodes (a shared file system) and
    riskplan installed there.
    """

    name = "ray"

    def __init__(self, address: str, workers: int | None = None, kill_after: KillAfter = None) -> None:
        import ray

        self._ray = ray
        self._own = False
        self.kill_after = kill_after
        if not ray.is_initialized():
            kwargs = dict(include_dashboard=False, log_to_driver=False, configure_logging=False)
            if address in ("local", ""):
                ray.init(num_cpus=workers or os.cpu_count(), **kwargs)
            else:
                ray.init(address=address, **kwargs)
            self._own = True
        self.workers = max(int(ray.cluster_resources().get("CPU", 1)), 1)

    def imap_unordered(self, fn, items):
        ray = self._ray
        remote = ray.remote(num_cpus=1, max_retries=0)(fn)
        queue = list(items)[::-1]
        in_flight: dict = {}  # ref -> (item, submit time)
        while queue or in_flight:
            while queue and len(in_flight) < self.workers:
                item = queue.pop()
                in_flight[remote.remote(item)] = (item, time.monotonic())
            done, _ = ray.wait(list(in_flight), num_returns=1, timeout=1.0 if self.kill_after else None)
            for ref in done:
                item, _ = in_flight.pop(ref)
                try:
                    yield item, ray.get(ref), None
                except Exception as exc:  # RayTaskError, WorkerCrashedError, ...
                    yield item, None, exc
            now = time.monotonic()
            for ref, (item, t0) in list(in_flight.items()):
                if _overdue(self.kill_after, item, now - t0):
                    in_flight.pop(ref)
                    ray.cancel(ref, force=True)
                    yield item, None, TaskKilled(f"killed after {now - t0:.0f} s")

    def close(self) -> None:
        if self._own and self._ray.is_initialized():
            self._ray.shutdown()
            self._own = False


def make_pool(workers: int | None = None, ray_address: str | None = None,
              kill_after: KillAfter = None, start_method: str = "spawn") -> WorkerPool:
    """The backend for ``--workers N`` (0: in-process) or ``--ray ADDRESS``; ``kill_after``: :data:`KillAfter`."""
    if ray_address is not None:
        return RayPool(ray_address, workers, kill_after)
    if workers is None:
        workers = os.cpu_count() or 1
    if workers <= 0:
        return SequentialPool(kill_after)
    return ProcessPool(workers, kill_after, start_method)
