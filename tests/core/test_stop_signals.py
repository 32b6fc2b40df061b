"""Stop signals honoured promptly, where they used to wait or print a traceback (issues 24 and 25):

- inside the long compiled work of a run held in memory (``verify-limits --html``): the IK, the
  dynamics and the checks run a bounded piece at a time, so SIGTERM waits for one piece, not for the
  whole log's kernels; and the pieces give the bits of one. The signal test runs the real command
  line with its stderr on a pseudo-terminal, so that its progress bar says when the kernels are
  running (on a loaded machine a fixed delay would land anywhere); the signal is sent in that phase.
- in the first few tenths of a second of any command, while click and the command line load: a
  Ctrl-C is exit 130 and one line, never a KeyboardInterrupt traceback.
"""

from __future__ import annotations

import dataclasses
import json
import os
import pty
import re
import select
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import FIXTURES, ROOT
from test_streaming_verify import _config

from mirrorkit import pipeline
from mirrorkit.core.stream import Selection
from mirrorkit.robot import dynamics
from mirrorkit.robot.dynamics import ImpedanceParams

sys.path.insert(0, str(FIXTURES))
import motion
import writers_vicon

MIRRORKIT = str(Path(sys.executable).parent / "mirrorkit")
LOG_S = 300  # seconds of log: its IK and rollout in one piece each took 5 s on an idle machine


def _arrays(run: pipeline.VerifyRun) -> dict[str, bytes]:
    """Every per-sample array of a run, as bytes."""
    out = {"tau": run.tau.tobytes()}
    for part, obj in (("joints", run.joints), ("rollout", run.rollout)):
        for f in dataclasses.fields(obj):
            value = getattr(obj, f.name)
            if isinstance(value, np.ndarray):
                out[f"{part}.{f.name}"] = value.tobytes()
    return out


@pytest.mark.parametrize("scale", [0.4, 1.0], ids=["passes", "fails"])
def test_the_run_in_memory_in_pieces_gives_the_bits_of_one_piece(
    scale: float, monkeypatch: pytest.MonkeyPatch
) -> None:
    from mirrorkit.reporting.report import build_report, report_json

    log, select, config = FIXTURES / "hand_nexus.csv", Selection(subject="Hand"), _config(scale)
    default = pipeline.FOLLOW_PIECE
    runs = {}
    for piece in (10**9, 333, 4000, default):  # one piece, odd pieces, a few, the default
        monkeypatch.setattr(pipeline, "FOLLOW_PIECE", piece)
        runs[piece] = pipeline.verify(log, select, config)
    one = runs.pop(10**9)
    assert len(one.joints) > default  # the default makes several pieces too
    for piece, run in runs.items():
        assert report_json(build_report(run)) == report_json(build_report(one)), piece
        assert _arrays(run) == _arrays(one), piece
        assert run.findings == one.findings and run.lag_s == one.lag_s
        assert run.rollout.saturated_samples == one.rollout.saturated_samples
    if scale == 1.0:
        assert not one.passed and '"intervals"' in report_json(build_report(one))


def test_the_rollout_kernel_in_calls_of_few_steps_gives_the_bits_of_one(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """With many substeps a call of the kernel covers few samples; the state carries across calls."""
    run = pipeline.verify(
        FIXTURES / "hand_nexus.csv",
        Selection(subject="Hand"),
        dataclasses.replace(_config(1.0), impedance=ImpedanceParams(substeps=7)),
    )
    j = run.joints
    args = (run.robot, j.t_ns, j.q, j.dq, j.ddq)
    whole = dynamics.rollout(*args, params=ImpedanceParams(substeps=7), lag=False)
    monkeypatch.setattr(dynamics, "KERNEL_STEPS", 7 * 50 + 3)  # 50 samples a call
    calls = dynamics.rollout(*args, params=ImpedanceParams(substeps=7), lag=False)
    for name in ("q", "dq", "tau", "tracking_error_rad", "tracking_error_mm"):
        assert getattr(calls, name).tobytes() == getattr(whole, name).tobytes(), name
    assert calls.saturated_samples == whole.saturated_samples
    assert calls.state is not None and whole.state is not None
    assert calls.state.values.tobytes() == whole.state.values.tobytes()


@pytest.fixture(scope="module")
def long_log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 300-second 100 Hz Nexus log: 300,000 command samples."""
    n = LOG_S * 100
    parts = [motion.reach_and_grasp(100, duration_s=9.0, seed=200 + j)[1:] for j in range(n // 800 + 1)]
    p, q = np.vstack([a for a, _ in parts])[:n], np.vstack([b for _, b in parts])[:n]
    path = tmp_path_factory.mktemp("long") / "long.csv"
    writers_vicon.write_nexus_segments_csv(path, None, p, q, with_devices_block=False)
    return path


class Terminal:
    """A process's stderr on a pseudo-terminal, read as it comes (the progress bar draws there)."""

    def __init__(self) -> None:
        self.master, self.slave = pty.openpty()
        self.text = ""

    def read(self, timeout: float) -> str:
        """What arrived within ``timeout`` seconds ('' if nothing)."""
        ready, _, _ = select.select([self.master], [], [], timeout)
        if not ready:
            return ""
        try:
            chunk = os.read(self.master, 65536).decode(errors="replace")
        except OSError:  # the process is gone and the terminal closed
            return ""
        self.text += chunk
        return chunk

    def lines(self) -> list[str]:
        """The lines written, without the bar's redraws."""
        parts = self.text.replace("\r", "\n").split("\n")
        return [p.strip() for p in parts if p.strip() and not p.strip().startswith("[")]


@pytest.mark.slow
@pytest.mark.skipif(not hasattr(os, "openpty"), reason="needs a pseudo-terminal")
def test_sigterm_inside_the_kernels_of_a_long_log_stops_the_run_within_a_second(
    long_log: Path, tmp_path: Path
) -> None:
    out = tmp_path / "out"
    out.mkdir()
    args = [MIRRORKIT, "verify-limits", str(long_log), "--subject", "Hand", "--no-advice"]
    args += ["--config", str(ROOT / "fixtures" / "demo.toml"), "--report", str(out / "r.json")]
    args += ["--html", str(out / "r.html")]
    term = Terminal()
    proc = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=term.slave, stdin=subprocess.DEVNULL)
    os.close(term.slave)
    try:
        # The bar shows the stream's stage once the run is in its compiled work (the IK, the
        # dynamics and the checks of each piece; its first redraw comes after the up-sampler's
        # counting run, 5 %). With --html too, the run streams (issue 20).
        deadline = time.monotonic() + 300
        while "%  verify" not in term.text:
            assert proc.poll() is None, term.text[-2000:]
            assert time.monotonic() < deadline, "the run did not reach its IK within 300 s"
            term.read(0.05)
        time.sleep(0.5)  # inside the kernels: a whole log's IK and rollout take seconds
        sent = time.monotonic()
        proc.send_signal(signal.SIGTERM)
        while not any("interrupted" in line for line in term.lines()) and proc.poll() is None:
            assert time.monotonic() - sent < 120
            term.read(0.01)
        said = time.monotonic() - sent
        proc.wait(timeout=120)
        while term.read(0.05):
            pass
    finally:
        if proc.poll() is None:
            proc.kill()
        os.close(term.master)
    assert proc.returncode == 143, term.text[-3000:]
    stage = [line for line in term.text.replace("\r", "\n").split("\n") if "%" in line][-1]
    assert stage.split()[-1] == "verify", stage  # stopped inside the kernels, not after them
    # One piece of compiled work is tens of milliseconds; the whole log's would be seconds.
    assert said < 1.5, said
    assert term.lines() == ["mirrorkit: error: interrupted by SIGTERM; no partial output is left"]
    assert list(out.iterdir()) == []  # nothing partial, no temporary file
    assert json.dumps(term.text).count("Traceback") == 0


# --- a Ctrl-C while the command line loads ------------------------------------------------------

INTERRUPTED = "mirrorkit: error: interrupted by SIGINT; no partial output is left"


def _finding_the_entry_point(err: str) -> bool:
    """A KeyboardInterrupt raised in the script setuptools wrote before it calls mirrorkit (its
    lines 0-3, up to ``from mirrorkit.cli import main``): while Python finds and runs the two light
    packages it imports first, ``mirrorkit`` and ``mirrorkit.cli`` (a few milliseconds in Python's
    import system, pip's finder of an editable install and their few lines), never in what they
    import after (click, the command line)."""
    frames = re.findall(r'^  File "([^"]+)", line (\d+)', err, flags=re.M)
    package = ROOT / "mirrorkit"  # and the two light modules mirrorkit's __init__ imports
    first = {
        str(package / name)
        for name in ("__init__.py", "cli/__init__.py", "core/__init__.py", "core/version.py")
    }
    return (
        err.rstrip().endswith("KeyboardInterrupt")
        and bool(frames)
        and frames[0][0] == MIRRORKIT
        and int(frames[0][1]) <= 3
        and all(f.startswith("<frozen ") or "__editable__" in f or f in first for f, _ in frames[1:])
    )


def _ctrl_c_after(delay_s: float, *, ignored: bool = False) -> tuple[int, str]:
    """``mirrorkit info`` of a small log given SIGINT ``delay_s`` after it started: exit code, stderr."""
    args = [MIRRORKIT, "info", str(FIXTURES / "hand_nexus.csv")]

    def ignore() -> None:
        signal.signal(signal.SIGINT, signal.SIG_IGN)

    proc = subprocess.Popen(
        args,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=ignore if ignored else None,
    )
    time.sleep(delay_s)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    return proc.returncode, err


def test_ctrl_c_while_the_command_line_loads_is_exit_130_and_one_line() -> None:
    """SIGINT every 5 ms over the first 0.4 s, then every 50 ms until the command has been reached
    five times (on a loaded machine its start takes longer): before, the imports of click and the
    command line (0.05-0.2 s on an idle machine) printed a KeyboardInterrupt traceback and died by
    the signal."""
    seen: dict[str, int] = {}
    delays = [0.005 * k for k in range(80)] + [0.4 + 0.05 * k for k in range(1, 60)]
    for delay_s in delays:
        if delay_s > 0.4 and (seen.get("interrupted", 0) >= 5 or "done" in seen):
            break
        code, err = _ctrl_c_after(delay_s)
        if code == -signal.SIGINT and not err:
            kind = "before Python took SIGINT"  # the interpreter's first milliseconds: silent
        elif "init_import_site" in err:
            # Python's own start-up (the site module; in an editable install, pip's finder of the
            # project), before the console script runs: no program can take the signal there.
            kind = "site"
        elif _finding_the_entry_point(err):
            kind = "finding the entry point"
        elif code == 0:
            kind = "done"
        else:
            assert code == 130, (delay_s, code, err)
            assert err.strip() == INTERRUPTED, (delay_s, err)
            kind = "interrupted"
        seen[kind] = seen.get(kind, 0) + 1
    assert seen.get("interrupted", 0) >= 5, seen  # the loading and the run were reached


def test_ctrl_c_ignored_by_the_caller_stays_ignored() -> None:
    """A command started with SIGINT ignored (``nohup``, a background job) runs to its end."""
    for delay_s in (0.1, 0.3):
        code, err = _ctrl_c_after(delay_s, ignored=True)
        assert code == 0, err


def test_an_error_that_carries_a_stop_out_of_a_library_is_the_stop() -> None:
    """Interrupted raised inside a library can come out as the library's error (a Ctrl-C while
    numpy was imported was numpy's ImportError, and exit 4): after a stop signal, it is the stop."""
    from mirrorkit.core.errors import InputError, Interrupted
    from mirrorkit.core.signals import stop_on_signals

    with pytest.raises(Interrupted) as stopped, stop_on_signals():
        try:
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(10)  # the handler raises Interrupted here
        except Interrupted as exc:  # as numpy's import does with whatever its init raised
            raise ImportError("numpy.core.multiarray failed to import") from exc
    assert stopped.value.signum == signal.SIGTERM
    assert isinstance(stopped.value.__cause__, ImportError)
    # Without a stop signal an error is itself, in the next block too.
    with pytest.raises(InputError), stop_on_signals():
        raise InputError("a damaged file")
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL
