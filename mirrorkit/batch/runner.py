"""Many logs at once: one log → one job → its own outputs and one summary row (docs/cluster.md).

- :func:`find_logs` turns the LOG arguments (files and folders) into logs, each with a *key*, the
  predictable base name of its outputs in ``--out-dir``.
- :func:`run_job` runs one job in whatever process it lands in (it is a plain, picklable function
  of a picklable :class:`Job`) and always returns a :class:`Row`: a log that cannot be read gives a
  row with its error line, never an exception, so one bad log neither stops nor hides the others.
- :func:`run_batch` runs the jobs here, in worker processes (``--jobs``) that each load the robot
  model and the compiled kernels once, or on a Dask distributed cluster (``--scheduler``); the rows
  come back in the order of the logs, whatever order the jobs finish in.
- :func:`write_summary` writes ``summary.csv``, ``summary.md``, ``summary.json`` and
  ``summary.html``, and for verify-limits ``summary.svg``: the worst margin per check, one row per
  log, failing logs first (:func:`mirrorkit.reporting.summary_figure.summary_figure`).

The exit code of a batch is the worst of its rows (:func:`exit_code`).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence

from mirrorkit.batch.cluster import run_dask
from mirrorkit.batch.job import run_job
from mirrorkit.batch.jobs import Job, Row
from mirrorkit.batch.pool import run_pool

# ---------------------------------------------------------------------------------------------
# Finding the logs


# ---------------------------------------------------------------------------------------------
# One job


# ---------------------------------------------------------------------------------------------
# Many jobs


def default_jobs() -> int:
    """The number of cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def run_batch(
    jobs: Sequence[Job],
    *,
    workers: int = 1,
    scheduler: str | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> list[Row]:
    """Run every job and return their rows in the order of ``jobs``.

    Args:
        workers: Worker processes (1: in this process, one log after the other).
        scheduler: A Dask scheduler's address (``tcp://HOST:PORT``): run the jobs there instead.
        progress: Told ``(logs done, logs in all)`` after each log.

    Raises:
        ConfigError: the Dask scheduler cannot be reached, or dask.distributed is not installed.
    """
    total = len(jobs)
    rows: list[Row | None] = [None] * total
    tell = progress or (lambda done, total: None)
    tell(0, total)

    def finished(i: int, row: Row) -> None:
        rows[i] = row
        tell(sum(r is not None for r in rows), total)

    if scheduler:
        run_dask(jobs, scheduler, finished)
    elif workers <= 1 or total <= 1:
        for i, job in enumerate(jobs):
            finished(i, run_job(job))
    else:
        run_pool(jobs, min(workers, total), finished)
    return [r for r in rows if r is not None]


# ---------------------------------------------------------------------------------------------
# The summary
