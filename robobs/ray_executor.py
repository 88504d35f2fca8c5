"""Sweeps beyond one machine: the batches of a sweep as Ray tasks (``--executor ray``).

The same contract as ``sweep.run_jobs``, the local process pool: the jobs are cut into the
same batches (``sweep._batches``), each batch is one task running ``sweep.run_batch_jobs`` in a
Ray worker, and each batch's rows reach ``on_row`` as soon as its task finishes (the sweep
sorts them by run at the end, so the CSV does not depend on the executor). Every run is a
scenario of its own, seeded by its own fields: the rows equal the local pool's.

- A task that fails is never run again: Ray retries tasks by default, which would run a batch
  twice and hide a crash, so tasks are made with ``max_retries=0``; a worker that dies gives
  its batch's rows the outcome ``error``, and the other batches go on.
- On an exception here (Ctrl-C, or rows that cannot be written) the tasks still pending end
  with the sweep's Ray job (``ray.shutdown``: a job's tasks and workers end with it), and the
  exception goes on up: ``run_sweep`` keeps the rows delivered so far. (Not by
  ``ray.cancel(force=True)``: racing a task that completes, it crashed the driver inside Ray
  2.61, "Tried to complete task that was not pending". In a process whose own ``ray.init``
  came first, the pending tasks are cancelled without force instead.)
- ``address`` names a running cluster (``ray start --head``; ``auto``: the one this machine
  knows); without it a local Ray with ``workers`` CPUs is started for the sweep and stopped
  after. A process that has already called ``ray.init`` keeps its Ray as it is.

Ray is an optional dependency: ``pip install 'robobs[ray]'``.
"""

from __future__ import annotations

import contextlib
import os
import socket
from typing import Callable

from .readback import RecordingError
from . import sweep as sw

#: what each task runs on a batch of jobs (tests replace it to make a worker fail on purpose)
TASK: Callable[[list], list[dict]] = sw.run_batch_jobs


def require():
    """The ``ray`` module; ``RecordingError`` saying how to install it if it is missing (the
    CLI asks before it writes anything)."""
    try:
        import ray
    except ImportError:
        raise RecordingError("--executor ray needs Ray: pip install 'robobs[ray]'") from None
    return ray


@contextlib.contextmanager
def session(workers: int, address: str | None = None):
    """Ray for one sweep, entered before anything is written: joins the cluster at
    ``address``, or starts a local Ray with ``workers`` CPUs (stopped on exit, ending the
    sweep's job and its tasks and workers with it); a process that has already called
    ``ray.init`` keeps its Ray as it is. Yields whether this sweep started Ray.
    ``RecordingError`` (one line) if Ray cannot be reached or started."""
    ray = require()
    started = not ray.is_initialized()
    if started:
        if address:
            _reachable(address)
        os.environ.setdefault("RAY_DEDUP_LOGS", "0")
        try:
            ray.init(address=address, num_cpus=None if address else workers,
                     include_dashboard=False, log_to_driver=False,
                     configure_logging=False)
        except (ConnectionError, RuntimeError, ValueError) as exc:
            raise RecordingError(f"--executor ray: cannot start or reach Ray"
                                 f"{f' at {address}' if address else ''} ({exc})") from None
    try:
        yield started
    finally:
        if started:
            ray.shutdown()


#: s, how long ``_reachable`` waits for a cluster's port to answer
CONNECT_TIMEOUT = 5.0


def _reachable(address: str) -> None:
    """``RecordingError`` (one line) if nothing listens at ``address`` (``host:port`` or
    ``ray://host:port``; ``auto`` and other forms are left to Ray): without this check
    ``ray.init`` retries a dead address for minutes, and Ctrl-C takes tens of seconds."""
    host, sep, port = address.removeprefix("ray://").rpartition(":")
    if not sep or not port.isdigit() or not host:
        return
    try:
        socket.create_connection((host, int(port)), timeout=CONNECT_TIMEOUT).close()
    except OSError as exc:
        raise RecordingError(f"--executor ray: no Ray cluster answers at {address} "
                             f"({exc.strerror or exc}); start one with ray start --head, "
                             f"or leave out --address for a local Ray") from None


def run_jobs(jobs: list, workers: int, on_row: Callable[[dict], None],
             started: bool = True) -> None:
    """Run ``jobs`` as Ray tasks, ``workers`` batches wide, calling ``on_row`` for every row
    as each batch finishes; within a ``session`` (``started``: whether it started Ray)."""
    import ray

    task = ray.remote(max_retries=0, num_cpus=1)(TASK)
    batches = sw._batches(jobs, workers)
    pending = {task.remote(batch): batch for batch in batches}
    try:
        while pending:
            done, _ = ray.wait(list(pending), num_returns=1)
            for ref in done:
                batch = pending.pop(ref)
                try:
                    rows = ray.get(ref)
                except ray.exceptions.WorkerCrashedError:
                    rows = sw._failed(batch, "a worker process died during the run")
                except ray.exceptions.RayError as exc:
                    rows = sw._failed(batch, f"{type(exc).__name__}: "
                                             f"{str(exc).splitlines()[0][:200]}")
                for row in rows:
                    on_row(row)
    except BaseException:
        if not started:                  # the caller's own Ray: end just this sweep's tasks
            for ref in pending:          # (a Ray the sweep started ends with its session)
                ray.cancel(ref)
        raise
