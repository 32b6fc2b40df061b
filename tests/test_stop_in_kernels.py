"""A stop signal honoured promptly inside the long compiled work of a run held in memory
(``verify-limits --html``, issues 24 and 25): the IK, the dynamics and the checks run a bounded piece
at a time, so SIGTERM waits for one piece, not for the whole log's kernels; and the pieces give the
bits of one.

The signal test runs the real command line in its own process with its stderr on a pseudo-terminal,
so that its progress bar says when the kernels are running (on a loaded machine a fixed delay would
land anywhere); the signal is sent in that phase."""

from __future__ import annotations

import dataclasses
import json
import os
import pty
import select
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import FIXTURES, ROOT

from mirrorkit import dynamics, pipeline
from mirrorkit.config import CheckParams, RobotSpec, VerifyConfig, build, load_config
from mirrorkit.dynamics import ImpedanceParams
from mirrorkit.ik import IKParams
from mirrorkit.retarget import Calibration
from mirrorkit.stream import Selection
from mirrorkit.upsampling import UpsampleParams

sys.path.insert(0, str(FIXTURES))
import motion
import writers_vicon

MIRRORKIT = str(Path(sys.executable).parent / "mirrorkit")
LOG_S = 300  # seconds of log: its IK and rollout in one piece each took 5 s on an idle machine


def _config(scale: float, **impedance: object) -> VerifyConfig:
    cfg = load_config(FIXTURES / "demo.toml")
    return VerifyConfig(
        upsample=build(UpsampleParams, "upsample", cfg, {}),
        calibration=build(Calibration, "retarget", cfg, {"scale": scale}),
        robot=build(RobotSpec, "robot", cfg, {}),
        limit_overrides={},
        ik=IKParams(),
        impedance=ImpedanceParams(**impedance),  # type: ignore[arg-type]
        checks=CheckParams(),
    )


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
    from mirrorkit.report import build_report, report_json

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


def test_the_rollout_kernel_in_calls_of_few_steps_gives_the_bits_of_one(monkeypatch: pytest.MonkeyPatch) -> None:
    """With many substeps a call of the kernel covers few samples; the state carries across calls."""
    run = pipeline.verify(FIXTURES / "hand_nexus.csv", Selection(subject="Hand"), _config(1.0, substeps=7))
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
        # The bar shows the IK's stage once the run is in its compiled work (its first redraw
        # there comes after the up-sampling, 20 %).
        deadline = time.monotonic() + 300
        while "%  ik" not in term.text:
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
    assert stage.split()[-1] == "ik", stage  # stopped inside the kernels, not after them
    # One piece of compiled work is tens of milliseconds; the whole log's would be seconds.
    assert said < 1.5, said
    assert term.lines() == ["mirrorkit: error: interrupted by SIGTERM; no partial output is left"]
    assert list(out.iterdir()) == []  # nothing partial, no temporary file
    assert json.dumps(term.text).count("Traceback") == 0
