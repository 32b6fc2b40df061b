"""A batch on a real Dask LocalCluster stopped by Ctrl-C or losing a worker, and ``--scheduler``
addresses where something other than a Dask scheduler answers (servers on 127.0.0.1 only, each
bounded in time)."""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import subprocess
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
from conftest import FIXTURES, ROOT
from test_batch_signals import MIRRORKIT, _rows, logs  # noqa: F401 - logs: the fixture
from test_cli import assert_one_line_error, run

from mirrorkit import batch

distributed = pytest.importorskip(
    "distributed", reason="the cluster extra (dask[distributed]) is not installed"
)


# ---------------------------------------------------------------------------------------------
# Servers that are not a Dask scheduler


def _http(conn: socket.socket) -> None:
    # An HTTP server waits for a request that a Dask client never sends (the scheduler speaks
    # first); this one times the idle connection out after 0.5 s with a 400, well within the
    # client's 2 s, so that what the client reads is the server's answer, not its own timeout.
    conn.settimeout(0.5)
    with contextlib.suppress(TimeoutError):
        conn.recv(1024)
    conn.sendall(b"HTTP/1.1 400 Bad Request\r\nContent-Length: 0\r\n\r\n")


def _garbage(conn: socket.socket) -> None:
    conn.sendall(os.urandom(64))


def _huge_frame(conn: socket.socket) -> None:
    conn.sendall((10**18).to_bytes(8, "little") + b"\0" * 16)  # Dask's client allocated it: MemoryError


def _silent(conn: socket.socket) -> None:
    time.sleep(4.0)  # accepts and never answers (within the test's bound)


@pytest.fixture
def server(request: pytest.FixtureRequest) -> Iterator[str]:
    """A server on 127.0.0.1 that answers each connection with ``request.param``, for 10 s at most."""
    answer: Callable[[socket.socket], None] = request.param
    listener = socket.socket()
    listener.bind(("127.0.0.1", 0))
    listener.listen()
    listener.settimeout(0.2)
    stop = threading.Event()

    def serve() -> None:
        deadline = time.monotonic() + 10.0
        while not stop.is_set() and time.monotonic() < deadline:
            try:
                conn, _ = listener.accept()
            except TimeoutError:
                continue
            with conn:
                conn.settimeout(2.0)
                with contextlib.suppress(OSError):
                    answer(conn)

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    try:
        yield f"tcp://127.0.0.1:{listener.getsockname()[1]}"
    finally:
        stop.set()
        thread.join(15.0)
        listener.close()


@pytest.mark.parametrize(
    ("server", "why"),
    [
        (_http, "not a Dask scheduler"),
        (_garbage, "not a Dask scheduler"),
        (_huge_frame, "a first frame of 1000000000000000000 bytes"),
        (_silent, "no answer in 2 s"),
    ],
    indirect=["server"],
    ids=["http", "garbage", "huge-length", "silent"],
)
def test_what_is_not_a_dask_scheduler_is_refused_in_bounded_time(
    server: str, why: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(batch.cluster, "SCHEDULER_TIMEOUT_S", 2.0)
    began = time.monotonic()
    code, _, err = run("info", str(FIXTURES / "hand_tracker.csv"), "--scheduler", server)
    assert time.monotonic() - began < 8.0
    assert_one_line_error(code, err, 3, f"cannot reach the Dask scheduler at {server}", why)


def test_a_real_scheduler_passes_the_check() -> None:
    with distributed.LocalCluster(n_workers=0, processes=False, dashboard_address=None) as cluster:
        batch.check_scheduler(cluster.scheduler_address, 5.0)


# ---------------------------------------------------------------------------------------------
# Ctrl-C and a killed worker, on a real LocalCluster


def _start(logs: Path, out: Path, scheduler: str) -> subprocess.Popen[str]:  # noqa: F811
    args = [MIRRORKIT, "verify-limits", str(logs), "--out-dir", str(out), "--scheduler", scheduler, "--quiet"]
    args += ["--config", str(ROOT / "fixtures" / "demo.toml"), "--no-advice"]
    return subprocess.Popen(args, start_new_session=True, stderr=subprocess.PIPE, text=True)


def _listing(out: Path) -> list[str]:
    return sorted(p.name for p in out.iterdir()) if out.exists() else []


def _wait(
    condition: Callable[[], bool], proc: subprocess.Popen[str], what: str, timeout_s: float = 180
) -> None:
    deadline = time.monotonic() + timeout_s
    while not condition():
        assert proc.poll() is None, f"the batch ended before {what}"
        assert time.monotonic() < deadline, f"no {what} in {timeout_s} s"
        time.sleep(0.02)


@pytest.mark.slow
def test_ctrl_c_stops_the_tasks_on_the_cluster(logs: Path, tmp_path: Path) -> None:  # noqa: F811
    """The client said "no partial output is left" while its tasks went on and placed their
    outputs 10–25 s later: now the running tasks stop, the queued ones never begin."""
    out = tmp_path / "out"
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster:
        proc = _start(logs, out, cluster.scheduler_address)
        try:
            _wait(lambda: _rows(out) > 0, proc, "first log")
            done = _rows(out)
            os.killpg(proc.pid, signal.SIGINT)
            _, err = proc.communicate(timeout=30)
        finally:
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGKILL)
        assert proc.returncode == 130, err
        assert "no partial output is left" in err and "Traceback" not in err
        after = _listing(out)
        time.sleep(8.0)  # the remaining logs take about 4 s on the two workers
        assert _listing(out) == after, "a task went on after the batch stopped"
        assert [name for name in after if name.startswith(".")] == []
        assert _rows(out) <= done + 2  # the two logs in flight at most
        assert not (out / "summary.csv").exists()


@pytest.mark.slow
def test_a_killed_dask_worker_leaves_no_temporary_file(logs: Path, tmp_path: Path) -> None:  # noqa: F811
    out = tmp_path / "out"
    with (
        distributed.LocalCluster(
            n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None
        ) as cluster,
        distributed.Client(cluster) as client,
    ):
        (pid,) = client.run(os.getpid).values()
        proc = _start(logs, out, cluster.scheduler_address)
        try:
            # A log's outputs being written: its temporary files are there.
            _wait(lambda: any(n.startswith(".") for n in _listing(out)), proc, "temporary file")
            os.kill(pid, signal.SIGKILL)  # as the out-of-memory killer would
            _, err = proc.communicate(timeout=300)
        finally:
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode in (0, 1), err
    assert (out / "summary.csv").read_text().count("\n") == len(list(logs.iterdir())) + 1
    assert [name for name in _listing(out) if name.startswith(".")] == []
