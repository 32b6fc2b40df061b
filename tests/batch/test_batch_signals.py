"""A batch in worker processes (``--jobs 2``) stopped by a signal or losing a worker, with real
processes and real signals: it stops at once, leaves no temporary file and starts no queued log;
a killed worker costs no log (its logs run again, alone)."""

from __future__ import annotations

import dataclasses
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import FIXTURES, ROOT

sys.path.insert(0, str(FIXTURES))
import motion
import writers_vicon

MIRRORKIT = str(Path(sys.executable).parent / "mirrorkit")
LOGS = 8


@pytest.fixture(scope="module")
def logs(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Eight 40-second 100 Hz Nexus logs (about a second each through verify-limits)."""
    d = tmp_path_factory.mktemp("logs")
    for k in range(LOGS):
        parts = [motion.reach_and_grasp(100, duration_s=9.0, seed=100 + k + j)[1:] for j in range(5)]
        p, q = np.vstack([a for a, _ in parts])[:4000], np.vstack([b for _, b in parts])[:4000]
        writers_vicon.write_nexus_segments_csv(d / f"take{k}.csv", None, p, q, with_devices_block=False)
    return d


def _start(logs: Path, out: Path) -> subprocess.Popen[str]:
    args = [MIRRORKIT, "verify-limits", str(logs), "--out-dir", str(out), "--jobs", "2", "--quiet"]
    args += ["--config", str(ROOT / "fixtures" / "demo.toml"), "--no-advice"]
    # A session of its own: a process group as a terminal's foreground job has.
    return subprocess.Popen(args, start_new_session=True, stderr=subprocess.PIPE, text=True)


def _rows(out: Path) -> int:
    return len(list(out.glob("*.summary.json"))) if out.exists() else 0


def _wait_for_a_row(proc: subprocess.Popen[str], out: Path) -> int:
    deadline = time.monotonic() + 120
    while _rows(out) == 0:
        assert proc.poll() is None, "the batch ended before its first log"
        assert time.monotonic() < deadline, "no log done in 120 s"
        time.sleep(0.05)
    return _rows(out)


def _workers(pid: int) -> list[int]:
    """The batch's worker processes (spawned: ``… -c 'from multiprocessing.spawn import spawn_main …'``)."""
    found = []
    for task in Path(f"/proc/{pid}/task").iterdir():
        for child in (task / "children").read_text().split():
            cmdline = Path(f"/proc/{child}/cmdline").read_bytes()
            if b"spawn_main" in cmdline:
                found.append(int(child))
    return found


@pytest.mark.skipif(not Path("/proc/self/task").exists(), reason="needs Linux's /proc")
@pytest.mark.parametrize(
    ("name", "to_group", "twice"),
    [("SIGINT", True, True), ("SIGTERM", False, False), ("SIGHUP", True, False)],
    ids=["ctrl-c-twice", "sigterm-to-the-batch", "hang-up"],
)
def test_a_stop_signal_stops_the_workers_at_once(
    logs: Path, tmp_path: Path, name: str, to_group: bool, twice: bool
) -> None:
    out = tmp_path / "out"
    proc = _start(logs, out)
    try:
        done = _wait_for_a_row(proc, out)
        workers = _workers(proc.pid)
        assert workers
        signum = getattr(signal, name)
        send = os.killpg if to_group else os.kill
        began = time.monotonic()
        send(proc.pid, signum)
        if twice:  # a second Ctrl-C while the workers stop
            time.sleep(0.2)
            send(proc.pid, signum)
        _, err = proc.communicate(timeout=30)
        took = time.monotonic() - began
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode in (128 + signum, -signum), err
    assert took < 15
    assert f"interrupted by {name}; no partial output is left" in err
    assert "Traceback" not in err and "resource_tracker" not in err
    assert [p.name for p in out.glob(".*")] == []  # no temporary file left
    assert _rows(out) <= done + 2  # the two logs in flight at most; no queued log started
    assert not (out / "summary.csv").exists()
    for pid in workers:  # every worker is gone
        assert not Path(f"/proc/{pid}").exists() or "Z" in Path(f"/proc/{pid}/stat").read_text().split()[2]


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc/self/task").exists(), reason="needs Linux's /proc")
def test_a_killed_worker_costs_no_log(logs: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    proc = _start(logs, out)
    try:
        _wait_for_a_row(proc, out)
        os.kill(_workers(proc.pid)[0], signal.SIGKILL)  # as the out-of-memory killer would
        _, err = proc.communicate(timeout=300)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode in (0, 1), err
    summary = (out / "summary.csv").read_text()
    assert summary.count("\n") == LOGS + 1
    assert ",error," not in summary
    assert [p.name for p in out.glob(".*")] == []  # what the killed worker left is removed


def test_a_log_lost_with_a_dead_worker_after_its_outputs_were_placed_is_run_over_them(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A worker killed while another is done with its log breaks the pool, and that log is lost
    too, though its outputs are in place (found by CI: `take1.report.json: output exists; pass
    --force` in test_a_killed_worker_costs_no_log). The batch refused existing outputs before it
    began, so the run again replaces them: no error row."""
    from mirrorkit.batch import pool
    from mirrorkit.batch.jobs import Job
    from mirrorkit.core.stream import Selection

    info = tmp_path / "hand_nexus.info.json"
    job = Job("info", str(FIXTURES / "hand_nexus.csv"), "hand_nexus", Selection(subject="Hand"), None)
    job = dataclasses.replace(job, outputs={"info": str(info)})
    real, rounds = pool._pool_round, []

    def first_round_lost_after_placing(jobs, todo, workers, finished):  # type: ignore[no-untyped-def]
        rounds.append(list(todo))
        if len(rounds) == 1:  # the log's outputs placed, then the pool broke under it
            for i in todo:
                pool.run_job(jobs[i])
            return list(todo)
        return real(jobs, todo, workers, finished)

    monkeypatch.setattr(pool, "_pool_round", first_round_lost_after_placing)
    rows: dict[int, object] = {}
    pool.run_pool([job], 2, lambda i, row: rows.__setitem__(i, row))
    assert rounds == [[0], [0]] and info.exists()
    row = rows[0]
    assert row.verdict == "ok" and row.exit_code == 0, row.error  # type: ignore[attr-defined]
