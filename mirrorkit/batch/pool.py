"""A batch in local worker processes (``--jobs``): each loads the robot model and the kernels once;
a stop signal stops every worker and leaves no temporary file; a lost worker costs only its log.

multiprocessing and its process pool (~10 ms) are imported when a pool starts: a batch run here (and
``verify-limits`` of one log, which imports this package) does without them."""

from __future__ import annotations

import contextlib
import dataclasses
import glob
import os
import signal
import time
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

import mirrorkit.io.csv_format  # noqa: F401  (a worker loads it once, with the pool module)
from mirrorkit.batch.job import bug_row, run_job
from mirrorkit.batch.jobs import EXIT_INTERNAL, Job, Row
from mirrorkit.core.errors import Interrupted
from mirrorkit.core.signals import _on_signal, held
from mirrorkit.upsampling.upsampler import _kernel


def _init_worker() -> None:
    """Load, once per worker process, what every job needs: the robot model's libraries and the
    compiled kernels (the up-sampler's built ahead of time, or from numba's cache). Stop signals:
    a terminal's Ctrl-C reaches the whole process group, but only the batch decides (it stops its
    workers with SIGTERM); SIGTERM and SIGHUP stop the job as they stop a single command, its
    temporary files removed (:func:`_worker_job`)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    # Blocked since its spawn (_spawned_deaf_to_ctrl_c): a Ctrl-C meanwhile is dropped now.
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
    for signum in (signal.SIGTERM, signal.SIGHUP):
        signal.signal(signum, _worker_signal)
    import mirrorkit.robot.model  # noqa: F401  (pinocchio, numba: ~0.3 s in each worker, not in the batch)

    _kernel()


_in_job = False  # in a worker process: a job is running


_stopping = False  # … and a stop signal came


def _worker_signal(signum: int, frame: object) -> None:
    """A worker's SIGTERM and SIGHUP: within a job, as in a single command (raise Interrupted, or
    wait for the end of a commit), once: a second signal (a hang-up reaches the whole process group,
    then the batch's SIGTERM follows) must not cut the clean-up short; between jobs, exit at once."""
    global _stopping

    if not _in_job:
        os._exit(128 + signum)
    if not _stopping:
        _stopping = True
        _on_signal(signum, frame)


def _worker_job(job: Job) -> Row:
    """:func:`run_job` in a worker process: a stop signal ends the job (every ``finally`` on the
    way out runs, so no temporary output is left) and then the worker, quietly."""
    global _in_job
    _in_job = True
    try:
        return run_job(job)
    except Interrupted as exc:
        os._exit(128 + exc.signum)
    finally:
        _in_job = False


#: A batch gives its workers this long [s] to stop (and remove their temporary files) after a stop
#: signal before it kills them.
STOP_TIMEOUT_S = 10.0


def run_pool(jobs: Sequence[Job], workers: int, finished: Callable[[int, Row], None]) -> None:
    """The jobs in worker processes. A worker that dies (killed, out of memory) breaks the pool:
    the logs it took down are run again, each alone in a fresh worker, and a log whose worker
    dies again gets an error row; the other logs go on. A stop signal stops the workers first."""
    lost = _pool_round(jobs, list(range(len(jobs))), workers, finished)
    retry = list(jobs)
    for i in lost:
        remove_orphans(jobs[i])
        # A lost log's outputs that exist now are this batch's own (it refused existing ones before
        # it began, or was given --force): a worker placed them before the pool broke (a log in
        # flight beside the one that died is lost with it). The run again replaces them.
        retry[i] = dataclasses.replace(jobs[i], force=True)
        again = _pool_round(retry, [i], 1, finished)
        if again:
            remove_orphans(jobs[i])
            finished(i, lost_row(jobs[i]))


def remove_orphans(job: Job) -> None:
    """Remove the temporary files that a killed worker left beside the job's outputs: the hidden
    ``.<name>.<pid>.<n>.<tag>`` of :class:`mirrorkit.io.outputs.Outputs`, where no process ``pid``
    lives any more (a file of a live process, another batch's, is left alone)."""
    from mirrorkit.reporting.plots import FIGURES  # numba (~0.2 s): only once a worker was lost

    figures = job.outputs.get("figures")
    inside = [str(Path(figures) / name) for name, _ in FIGURES] if figures else []
    for output in [*job.outputs.values(), *inside]:
        target = Path(output)
        with contextlib.suppress(OSError):
            for leftover in target.parent.glob(f".{glob.escape(target.name)}.*"):
                pid = leftover.name[len(target.name) + 2 :].split(".")[0]
                if pid.isdigit() and not _alive(int(pid)):
                    leftover.unlink(missing_ok=True)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:  # another user's process
        return True
    return True


def _pool_round(
    jobs: Sequence[Job], todo: list[int], workers: int, finished: Callable[[int, Row], None]
) -> list[int]:
    """Run ``jobs[i]`` for i in ``todo``; the indices whose worker died (their rows not given)."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed
    from concurrent.futures.process import BrokenProcessPool

    # Fresh worker processes (spawn), like Dask's: nothing of this process is inherited.
    context = multiprocessing.get_context("spawn")
    _resource_tracker_ignoring_hangups()
    pool = ProcessPoolExecutor(workers, mp_context=context, initializer=_init_worker)
    broken: list[int] = []
    try:
        futures = {}
        with _spawned_deaf_to_ctrl_c():
            for i in todo:
                try:
                    futures[pool.submit(_worker_job, jobs[i])] = i
                except BrokenProcessPool:  # a worker died already
                    broken.append(i)
        for future in as_completed(futures):
            i = futures[future]
            try:
                row = future.result()
            except BrokenProcessPool:
                broken.append(i)
                continue
            except Exception as exc:  # noqa: BLE001 - a bug in one log: its row says so
                row = bug_row(jobs[i], exc)
            finished(i, row)
    except BaseException:  # a stop signal (Interrupted), or anything else: stop the workers first
        _stop(pool)
        raise
    pool.shutdown(wait=True)
    return sorted(broken)


@contextlib.contextmanager
def _spawned_deaf_to_ctrl_c() -> Iterator[None]:
    """SIGINT blocked while the pool spawns its workers (they start on submit): a worker inherits
    the mask, so a Ctrl-C to the process group before its initializer ignores SIGINT waits, and is
    then dropped, instead of a KeyboardInterrupt traceback from its start-up. The batch's own stop
    signals are held meanwhile (another thread may take the signal for the process), and raised
    when the block ends: a worker half spawned would otherwise wait for its start-up data and
    print an EOFError traceback."""
    blocked = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        with held():
            yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, blocked)


def _stop(pool: Any) -> None:
    """Cancel what has not started and stop the workers: SIGTERM (each job removes its temporary
    files and its worker exits), then, after :data:`STOP_TIMEOUT_S`, SIGKILL. A second signal does
    not cut this short (it is raised once the workers are gone)."""
    with held():
        processes = list((getattr(pool, "_processes", None) or {}).values())
        pool.shutdown(wait=False, cancel_futures=True)
        for process in processes:
            if process.is_alive():
                process.terminate()
        deadline = time.monotonic() + STOP_TIMEOUT_S
        for process in processes:
            process.join(max(0.0, deadline - time.monotonic()))
        for process in processes:
            if process.is_alive():
                process.kill()
                process.join()


def _resource_tracker_ignoring_hangups() -> None:
    """Start multiprocessing's resource tracker (one process for the whole batch) with SIGHUP
    ignored: it ignores SIGINT and SIGTERM itself, but a hang-up of the terminal would kill it, and
    the batch would then print its tracebacks on the way out."""
    from multiprocessing import resource_tracker

    if not hasattr(signal, "SIGHUP"):
        return
    previous = signal.signal(signal.SIGHUP, signal.SIG_IGN)
    try:
        resource_tracker.ensure_running()
    finally:
        signal.signal(signal.SIGHUP, previous)


def lost_row(job: Job) -> Row:
    return Row(
        job.log,
        job.key,
        "error",
        EXIT_INTERNAL,
        error=f"{job.log}: the worker process running this log died twice (killed, or out of memory?); "
        "run the log alone to see why",
    )
