"""The Dask side of a study: a cluster to fly on, and the loop that hands each finished task to the store.

``Cluster(None, W)`` starts an embedded ``LocalCluster`` of W worker processes (default: one per core), one
thread each (a task is numpy-bound; Dask's workers start with one BLAS thread), without Dask's statistical
profiler; ``Cluster(ADDRESS)``
connects to a running scheduler (``dask scheduler`` and ``dask worker ADDRESS`` on the hosts), refused
within ``connect_timeout`` seconds if it does not answer. A worker that dies loses its tasks to the others
(the scheduler runs them again: Dask's ``allowed-failures``); a task's own error stops the study. A scheduler
that dies takes every task it held with it (Dask keeps no state outside the scheduler): ``SchedulerLost``,
which the study turns into one line naming the scheduler, the tasks done and the ``--resume`` command
(Dask's own connection errors are not logged: the client's logger is quiet below CRITICAL).
"""

from __future__ import annotations

import logging
import os
import uuid

from .errors import StudyError
from .fly import fly_task


class StudyFailed(RuntimeError):
    """A task failed (its own error, or its workers died too often): the study stops, exit status 1."""


class SchedulerLost(StudyFailed):
    """The client lost the connection to its scheduler: the tasks not yet finished are gone with it."""

    def __init__(self, scheduler: str):
        super().__init__(f"lost the Dask scheduler {scheduler}")
        self.scheduler = scheduler


class Cluster:
    """A Dask client on an embedded LocalCluster or on the scheduler at ``scheduler``; a context manager."""

    def __init__(self, scheduler: str | None = None, workers: int | None = None, connect_timeout: float = 5.0):
        import distributed  # about 0.6 s: only when a study runs

        self.scheduler = scheduler
        self._local = None
        if scheduler is None:
            import dask

            # no statistical profiler in the workers: it samples the task's stack 100 times a second
            with dask.config.set({"distributed.worker.profile.enabled": False}):
                self._local = distributed.LocalCluster(n_workers=workers or os.cpu_count() or 1, threads_per_worker=1,
                                                       processes=True, dashboard_address=None,
                                                       silence_logs=logging.ERROR)
            self.client = distributed.Client(self._local)
            return
        logging.getLogger("distributed.client").setLevel(logging.CRITICAL)   # a lost scheduler: SchedulerLost
        try:
            self.client = distributed.Client(scheduler, timeout=f"{connect_timeout}s")
        except (OSError, TimeoutError, ValueError, TypeError) as exc:
            raise StudyError(f"scheduler {scheduler} does not answer (waited {connect_timeout:g} s): {exc}",
                             scheduler) from exc

    def workers_alive(self) -> int:
        """The workers the scheduler knows now."""
        try:
            return len(self.client.scheduler_info(n_workers=-1).get("workers", {}))
        except (OSError, TimeoutError):
            return 0

    def lost(self, error: BaseException | None = None) -> bool:
        """Whether the client has lost its scheduler (its status, or ``error`` says so)."""
        return self.client.status != "running" or "scheduler-connection-lost" in str(error or "")

    def close(self) -> None:
        """Close the client (and the embedded cluster, whose worker processes end with it)."""
        try:
            self.client.close(timeout=2 if self.lost() else 10)
        except (OSError, TimeoutError):
            if not self.lost():
                raise
        finally:
            if self._local is not None:
                self._local.close(timeout=10)

    def __enter__(self) -> "Cluster":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def run_tasks(cluster: Cluster, tasks: list, on_result, on_tick=None, poll: float = 1.0) -> int:
    """Submit ``tasks`` (longest first: their order) and call ``on_result(task, result)`` in the client as each
    finishes, ``on_tick()`` at least every ``poll`` seconds. Returns the tasks done; ``StudyFailed`` if one
    fails; on an interrupt the pending tasks are cancelled and the interrupt goes on."""
    from distributed import wait

    token = uuid.uuid4().hex[:8]
    futures = {cluster.client.submit(fly_task, task, key=f"uavtrack-study-{token}-{task.key}", pure=False): task
               for task in tasks}
    pending, count = set(futures), 0
    try:
        while pending:
            try:
                done, pending = wait(pending, timeout=poll, return_when="FIRST_COMPLETED")
            except TimeoutError:
                done = ()
            except Exception as exc:
                if cluster.lost(exc):
                    pending = set()
                    raise SchedulerLost(cluster.scheduler or "of the local cluster") from exc
                raise
            for future in done:
                task = futures[future]
                try:
                    result = future.result()
                except Exception as exc:
                    if cluster.lost(exc):
                        pending = set()
                        raise SchedulerLost(cluster.scheduler or "of the local cluster") from exc
                    raise StudyFailed(f"task {task.key} ({'+'.join(task.controllers)}, seeds {task.seeds[0]}.."
                                      f"{task.seeds[-1]}) failed: {type(exc).__name__}: {exc}") from exc
                on_result(task, result)
                future.release()
                count += 1
            if on_tick is not None:
                on_tick()
    finally:
        if pending:
            cluster.client.cancel(list(pending))
    return count


def wait_for_workers(cluster: Cluster, timeout: float) -> int:
    """The workers alive after waiting up to ``timeout`` s for the first (0 if none came)."""
    try:
        cluster.client.wait_for_workers(1, timeout=timeout)
    except (TimeoutError, OSError):
        pass
    return cluster.workers_alive()
