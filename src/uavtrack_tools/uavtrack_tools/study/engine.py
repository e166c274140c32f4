"""``run_study``: a checked spec flown on a Dask cluster into a study directory, resumable, then summarized.

Order, so that bad input leaves nothing behind: the spec is checked (``spec.load_spec``) and the directory
(``store.check_directory``) before the cluster is asked for (a scheduler that does not answer is a
``StudyError``), and only then is the directory written: ``study.json``, a part per finished task, and at
the end ``summary.json``. ``--resume`` flies only the tasks without a part (cut with the stored chunk).
"""

from __future__ import annotations

import errno
import sys
import time
from pathlib import Path

from . import store
from .progress import StudyProgress
from .runner import Cluster, SchedulerLost, StudyFailed, run_tasks, wait_for_workers
from .summary import summarize
from .tasks import auto_chunk, plan_tasks, task_groups


def resolve_chunk(spec, stored: dict | None, workers: int) -> int:
    """The stored chunk of a resumed study, else the spec's, else ``auto_chunk`` for the workers there are."""
    if stored is not None:
        return int(stored["chunk"])
    if spec.chunk is not None:
        return spec.chunk
    return auto_chunk(len(spec.seeds), len(spec.points) * len(task_groups(spec.controllers)), workers)


def run_study(spec, out, scheduler: str | None = None, workers: int | None = None, resume: bool = False,
              progress: bool = True, connect_timeout: float = 5.0, stream=None) -> dict:
    """Fly ``spec`` (a ``spec.Spec``) into ``out``; the summary document (also ``out/summary.json``).

    ``StudyError``: bad input, nothing written; ``runner.StudyFailed``: a task failed (the finished tasks'
    parts stay); ``KeyboardInterrupt``: the finished tasks' parts stay, ``study.json`` records the session."""
    out = Path(out)
    stream = sys.stderr if stream is None else stream
    started = time.perf_counter()
    stored = store.check_directory(out, spec, resume)
    sessions = list(stored.get("sessions", [])) if stored else []
    with Cluster(scheduler, workers, connect_timeout) as cluster:
        alive = cluster.workers_alive() if scheduler is None else wait_for_workers(cluster, connect_timeout)
        chunk = resolve_chunk(spec, stored, alive)
        tasks = plan_tasks(spec, chunk)
        done = store.done_tasks(out) & {t.key for t in tasks}
        todo = [t for t in tasks if t.key not in done]
        store.write_study(out, spec, chunk, sessions)
        if resume:
            print(f"resuming {out}: {len(done)} of {len(tasks)} tasks done already, skipped; {len(todo)} to fly",
                  file=stream)
        rows = {t.key: len(t.seeds) * len(t.controllers) for t in tasks}
        count = {"tasks": len(done), "runs": sum(rows[k] for k in done)}
        bar = StudyProgress(sum(rows.values()), len(tasks), count["runs"], count["tasks"], progress, stream)
        last = [0.0]

        def on_result(task, result) -> None:
            try:
                store.write_part(out, store.task_table(spec, task, result))     # whole or not at all
            except OSError as exc:
                if exc.errno not in (errno.ENOSPC, errno.EDQUOT):
                    raise
                raise StudyFailed(f"results directory {out / store.RESULTS}: no space left on device; "
                                  f"{count['tasks']} of {len(tasks)} tasks written") from exc
            count["tasks"] += 1
            count["runs"] += rows[task.key]
            tick(force=True)

        def tick(force: bool = False) -> None:
            now = time.perf_counter()
            if force or now - last[0] >= 1.0:
                last[0] = now
                bar.report(count["runs"], count["tasks"], cluster.workers_alive())

        tick(force=True)
        finished = False
        try:
            run_tasks(cluster, todo, on_result, tick)
            finished = True
        except SchedulerLost as exc:
            exc.tasks_done, exc.tasks_total = count["tasks"], len(tasks)     # each written as it finished
            raise
        finally:
            bar.close()
            sessions.append({"wall_s": round(time.perf_counter() - started, 3), "tasks": count["tasks"] - len(done),
                             "workers": alive, "scheduler": scheduler or "local", "chunk": chunk,
                             "finished": finished})
            try:
                store.write_study(out, spec, chunk, sessions)
            except OSError:
                if finished:        # a stopped study keeps the study.json it started with
                    raise
    return summarize(out, spec, sum(s["wall_s"] for s in sessions))
