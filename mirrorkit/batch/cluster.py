"""A batch on a Dask distributed cluster (``--scheduler``): the scheduler checked first, each job
watched for the batch's stop, its temporary files removed on the worker that made them.

dask.distributed (the ``cluster`` extra) is imported inside the functions that talk to the cluster
or run on it: a batch without ``--scheduler`` needs neither the package nor its import."""

from __future__ import annotations

import contextlib
import ctypes
import os
import socket
import struct
import threading
import time
from collections.abc import Callable, Sequence
from typing import Any

from mirrorkit.batch.job import bug_row, run_job
from mirrorkit.batch.jobs import Job, Row
from mirrorkit.batch.pool import STOP_TIMEOUT_S, lost_row, remove_orphans
from mirrorkit.core.errors import ConfigError
from mirrorkit.core.signals import held

#: How long to wait for a Dask scheduler to answer [s].
SCHEDULER_TIMEOUT_S = 10.0


def run_dask(jobs: Sequence[Job], address: str, finished: Callable[[int, Row], None]) -> None:
    """The jobs on a Dask cluster, one task a log. A stop signal stops them as the local pool does
    (:func:`_stop_dask`); a log whose workers all died gets an error row, and what they left is
    removed (on the cluster: :func:`_dask_job` removes it before each attempt)."""
    try:
        from distributed import Client, as_completed
    except ImportError:
        raise ConfigError(
            "--scheduler needs dask.distributed, which is not installed",
            hint="pip install 'mirrorkit[cluster]' (docs/cluster.md)",
        ) from None
    check_scheduler(address, SCHEDULER_TIMEOUT_S)
    try:
        client = Client(address, timeout=SCHEDULER_TIMEOUT_S)
    except (OSError, TimeoutError) as exc:
        raise _unreachable(address, str(exc)) from None
    with client:
        # One log = one task, named after the log's key; the stop event is this batch's own.
        stop = f"mirrorkit-stop-{os.getpid()}-{time.time_ns()}"
        keys = [f"mirrorkit-{job.command}-{i}-{job.key}" for i, job in enumerate(jobs)]
        futures = client.map(_dask_job, list(jobs), stop=stop, key=keys, pure=False)
        index = {future.key: i for i, future in enumerate(futures)}
        try:
            for future in as_completed(futures):
                i = index[future.key]
                try:
                    row = future.result()
                except Exception as exc:  # noqa: BLE001 - a bug or lost workers in one log: its row says so
                    _remove_orphans_on_cluster(client, jobs[i])
                    row = bug_row(jobs[i], exc)
                finished(i, row if row is not None else lost_row(jobs[i]))
        except BaseException:  # a stop signal (Interrupted), or anything else: stop the tasks first
            _stop_dask(client, futures, stop)
            raise


def _remove_orphans_on_cluster(client: Any, job: Job) -> None:
    """:func:`remove_orphans` where the job ran (the processes of its temporary files are the
    workers', on their machines), once every attempt of the log failed."""
    from distributed import KilledWorker

    with contextlib.suppress(TimeoutError, OSError, KilledWorker):
        client.submit(remove_orphans, job, pure=False).result(timeout=STOP_TIMEOUT_S)


def _unreachable(address: str, why: str) -> ConfigError:
    return ConfigError(
        f"cannot reach the Dask scheduler at {address}: {why}",
        where="--scheduler",
        hint="start it (docs/cluster.md) or check --scheduler / MIRRORKIT_SCHEDULER",
    )


#: The most bytes a Dask scheduler's first message (its handshake, about 100) may have.
_HANDSHAKE_MAX_BYTES = 1 << 16


def check_scheduler(address: str, timeout_s: float = 10.0) -> None:
    """Refuse, within ``timeout_s`` [s], a ``tcp://`` address where no Dask scheduler answers:
    nothing listens, the peer accepts and stays silent, or what it sends first is not a Dask
    handshake (an HTTP server, garbage, a length of 10¹⁸ bytes, which Dask's client would try to
    allocate). A Dask server sends its handshake first: a frame of an 8-byte little-endian length,
    then the msgpack'd settings (``compression``, ``python``, ``pickle-protocol``). Other
    transports (``tls://``, ``ws://``, ``ucx://``) are left to Dask's client and its timeout.

    Raises:
        ConfigError: naming the address and what answered (exit 3).
    """
    scheme, _, rest = address.rpartition("://")
    if scheme not in ("", "tcp"):
        return
    host, _, port = rest.rpartition(":")
    host = host.strip("[]")
    deadline = time.monotonic() + timeout_s

    def read(sock: socket.socket, n: int) -> bytes:
        data = b""
        while len(data) < n:
            sock.settimeout(max(deadline - time.monotonic(), 0.001))
            piece = sock.recv(n - len(data))
            if not piece:
                raise _unreachable(
                    address,
                    "what answers is not a Dask scheduler (it closed the connection, no Dask handshake)",
                )
            data += piece
        return data

    try:
        with socket.create_connection((host, int(port)), timeout=timeout_s) as sock:
            (length,) = struct.unpack("<Q", read(sock, 8))
            if not 0 < length <= _HANDSHAKE_MAX_BYTES:
                raise _unreachable(
                    address, f"what answers is not a Dask scheduler (a first frame of {length} bytes)"
                )
            if b"pickle-protocol" not in read(sock, length):
                raise _unreachable(address, "what answers is not a Dask scheduler (no Dask handshake)")
    except TimeoutError:
        raise _unreachable(address, f"no answer in {timeout_s:g} s") from None
    except OSError as exc:
        raise _unreachable(address, exc.strerror or str(exc)) from None


class _BatchStopped(BaseException):
    """Raised in a Dask task's thread when its batch stops (:func:`_dask_job`): like a stop signal
    in a single command, every ``finally`` on the way out runs, so no temporary output is left."""


def _dask_job(job: Job, stop: str) -> Row | None:
    """:func:`run_job` on a Dask worker, stopped when the batch sets the Dask event ``stop``
    (None then, or when it was set before the log began). First, what a killed worker left of this
    job's outputs is removed (an earlier attempt's temporary files, their process gone).

    A worker runs its tasks in threads, which nothing can signal: a watcher thread waits for the
    event and raises :class:`_BatchStopped` in the task's thread
    (``PyThreadState_SetAsyncExc``, taken at the next Python instruction: between the pieces of
    a log, after a compiled kernel returns)."""
    from distributed import Event

    event = Event(stop)
    if event.is_set():
        return None
    remove_orphans(job)
    task = threading.get_ident()
    lock = threading.Lock()
    running = [True]

    def watch() -> None:
        while running[0]:
            with contextlib.suppress(TimeoutError, OSError):
                if event.wait(timeout=2.0):
                    break
        with lock:
            if running[0]:
                ctypes.pythonapi.PyThreadState_SetAsyncExc(
                    ctypes.c_ulong(task), ctypes.py_object(_BatchStopped)
                )

    threading.Thread(target=watch, name=f"mirrorkit-stop-{job.key}", daemon=True).start()
    try:
        return run_job(job)
    except _BatchStopped:
        return None
    finally:
        with lock:
            running[0] = False


def _stop_dask(client: Any, futures: Sequence[Any], stop: str) -> None:
    """Stop a batch's tasks: set its stop event (each running task stops and removes its temporary
    files; a task not yet begun returns at once), wait up to :data:`STOP_TIMEOUT_S` for them, cancel
    what is left. A second signal does not cut this short."""
    from distributed import Event, wait

    with held():
        with contextlib.suppress(OSError, TimeoutError):
            Event(stop, client=client).set()
            wait(list(futures), timeout=STOP_TIMEOUT_S)
        client.cancel(list(futures))
