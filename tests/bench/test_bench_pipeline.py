"""Whole commands, wall clock with start-up (a fresh process each run, warm numba cache):

- ``mirrorkit upsample`` of a 20-minute 100 Hz log to NPZ: ≥ 400× faster than real time;
- ``mirrorkit verify-limits`` of a 60 s log (read → upsample → IK → dynamics → checks) at 1 kHz:
  ≥ 50× faster than real time, measured in one warm process (``pipeline.verify``); the command's
  wall clock with its start-up (imports of numpy, numba's cached kernels and pinocchio, ~1 s) is
  reported beside it.
"""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import motion
import numpy as np
import pytest
import writers_vicon
from benchutil import report

MIRRORKIT = str(Path(sys.executable).parent / "mirrorkit")


def _long_log(path: Path, minutes: float) -> Path:
    """The fixture motion repeated (with fresh noise) for ``minutes`` at 100 Hz, as Nexus CSV."""
    parts_p, parts_q = [], []
    for k in range(int(np.ceil(minutes * 60 / 9.0))):
        _, p, q = motion.reach_and_grasp(100, duration_s=9.0, seed=100 + k)
        parts_p.append(p)
        parts_q.append(q)
    n = int(minutes * 60 * 100)
    p, q = np.vstack(parts_p)[:n], np.vstack(parts_q)[:n]
    return writers_vicon.write_nexus_segments_csv(path, None, p, q, with_devices_block=False)


def _wall(args: list[str], repeat: int = 3) -> float:
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        subprocess.run(args, check=False, capture_output=True)
        best = min(best, time.perf_counter() - t0)
    return float(best)


@pytest.fixture(scope="module")
def logs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("pipeline")
    return {"20min": _long_log(d / "twenty.csv", 20.0), "60s": _long_log(d / "minute.csv", 1.0), "dir": d}


def test_upsample_twenty_minutes_to_npz(logs: dict[str, Path]) -> None:
    out = logs["dir"] / "out.npz"
    args = [MIRRORKIT, "upsample", str(logs["20min"]), "-o", str(out), "--force", "--quiet"]
    subprocess.run(args, check=True)  # warm the numba cache
    wall = _wall(args)
    startup = _wall([MIRRORKIT, "--help"])
    report("upsample 20 min 100 Hz -> npz", wall_s=wall, cli_startup_s=startup, realtime_factor=1200.0 / wall)
    assert 1200.0 / wall >= 400


def test_verify_limits_one_minute(logs: dict[str, Path]) -> None:
    from benchutil import best_of

    from mirrorkit import pipeline
    from mirrorkit.config import CheckParams, RobotSpec, VerifyConfig, build, load_config
    from mirrorkit.core.stream import Selection
    from mirrorkit.motion.ik import IKParams
    from mirrorkit.motion.retarget import Calibration
    from mirrorkit.robot.dynamics import ImpedanceParams
    from mirrorkit.upsampling.params import UpsampleParams

    config_path = Path(__file__).resolve().parents[2] / "fixtures" / "demo.toml"
    cfg = load_config(config_path)
    config = VerifyConfig(
        build(UpsampleParams, "upsample", cfg, {}),
        build(Calibration, "retarget", cfg, {}),
        build(RobotSpec, "robot", cfg, {}),
        {},
        IKParams(),
        ImpedanceParams(),
        CheckParams(),
    )
    pipeline.verify(logs["60s"], Selection(), config)  # warm
    in_process = best_of(lambda: pipeline.verify(logs["60s"], Selection(), config))
    args = [
        MIRRORKIT,
        "verify-limits",
        str(logs["60s"]),
        "--config",
        str(config_path),
        "--quiet",
        "--force",
        "--report",
        str(logs["dir"] / "r.json"),
    ]
    wall = _wall(args)
    report(
        "verify-limits 60 s",
        in_process_s=in_process,
        realtime_factor=60.0 / in_process,
        cli_wall_s=wall,
        cli_realtime_factor=60.0 / wall,
    )
    assert 60.0 / in_process >= 50
