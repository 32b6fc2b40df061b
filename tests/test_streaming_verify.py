"""verify-limits piece by piece: the report and --joints-out of a log run in pieces (1 s of input,
997 samples, the default) are byte for byte those of the whole log in memory, on a log that passes
and on one that fails with failing intervals, and on a command that is already up-sampled."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from conftest import FIXTURES

from mirrorkit import pipeline
from mirrorkit.config import CheckParams, RobotSpec, VerifyConfig, build, load_config
from mirrorkit.core.stream import Selection
from mirrorkit.io.joints_out import open_joints
from mirrorkit.motion.ik import IKParams
from mirrorkit.motion.retarget import Calibration
from mirrorkit.robot.dynamics import ImpedanceParams
from mirrorkit.upsampling.params import UpsampleParams

LOG = FIXTURES / "hand_nexus.csv"
SELECT = Selection(subject="Hand")


def _config(scale: float) -> VerifyConfig:
    cfg = load_config(FIXTURES / "demo.toml")
    return VerifyConfig(
        upsample=build(UpsampleParams, "upsample", cfg, {}),
        calibration=build(Calibration, "retarget", cfg, {"scale": scale}),
        robot=build(RobotSpec, "robot", cfg, {}),
        limit_overrides={},
        ik=IKParams(),
        impedance=ImpedanceParams(),
        checks=CheckParams(),
    )


def _whole(log: Path, select: Selection | None, config: VerifyConfig, joints: Path) -> str:
    from mirrorkit.reporting.report import build_report, report_json

    run = pipeline.verify(log, select, config)
    with open_joints(joints, run.robot.joint_names) as out:
        out.write(run.joints.t_ns, run.joints.q, run.joints.dq, run.tau)
    return report_json(build_report(run))


def _streamed(
    log: Path, select: Selection | None, config: VerifyConfig, joints: Path, chunk: int | None
) -> str:
    from mirrorkit.reporting.report import build_report, report_json

    names = pipeline.load_arm(config).joint_names
    with open_joints(joints, names) as out:
        summary = pipeline.verify_streamed(log, select, config, joints_out=out, chunk_samples=chunk)
    return report_json(build_report(summary))


@pytest.mark.parametrize("scale", [0.4, 1.0], ids=["passes", "fails"])
@pytest.mark.parametrize("suffix", [".csv", ".mcap"])
def test_pieces_give_the_whole_log_bytes(scale: float, suffix: str, tmp_path: Path) -> None:
    config = _config(scale)
    expected = _whole(LOG, SELECT, config, tmp_path / f"whole{suffix}")
    assert json.loads(expected)["passed"] is (scale == 0.4)
    if scale == 1.0:
        assert '"intervals"' in expected
    for chunk in (100, 997, None):  # 1 s of this 100 Hz log, 997 samples, the default
        out = tmp_path / f"part-{chunk}{suffix}"
        assert _streamed(LOG, SELECT, config, out, chunk) == expected, chunk
        assert out.read_bytes() == (tmp_path / f"whole{suffix}").read_bytes(), chunk


def test_an_upsampled_command_in_pieces_gives_the_whole_bytes(tmp_path: Path) -> None:
    from mirrorkit.io.outputs import write_trajectory

    run = pipeline.upsample_log(LOG, SELECT, _config(0.4).upsample)
    command = tmp_path / "command.csv"
    write_trajectory(command, run.result.trajectory, run.meta(_config(0.4).upsample))
    config = _config(0.4)
    expected = _whole(command, None, config, tmp_path / "whole.csv")
    assert _streamed(command, None, config, tmp_path / "part.csv", None) == expected
    assert (tmp_path / "part.csv").read_bytes() == (tmp_path / "whole.csv").read_bytes()


def test_the_streamed_run_lets_the_poses_go_and_the_advice_reads_them_again(tmp_path: Path) -> None:
    """verify_streamed keeps the log's times and validity, not its poses (40 MB for 2 hours): its
    placeholders are NaN and read-only, the advice refuses them, and with_poses reads the log again
    to the same inspection as before."""
    from mirrorkit.advice import advise

    config = _config(1.0)  # fails: the advice would run
    names = pipeline.load_arm(config).joint_names
    with open_joints(tmp_path / "j.csv", names) as out:
        summary = pipeline.verify_streamed(LOG, SELECT, config, joints_out=out)
    assert not summary.passed and not summary.inspection.poses
    light = summary.inspection.stream
    assert light.p.shape == (len(light), 3) and light.q.shape == (len(light), 4)
    assert not light.p.flags.writeable and bool(np.isnan(light.q).all())
    with pytest.raises(ValueError, match="with_poses"):
        advise(summary, config, ["mirrorkit", "verify-limits", str(LOG)])
    again = pipeline.with_poses(summary, LOG, SELECT)
    whole = pipeline.inspect(LOG, SELECT)
    assert again.inspection.poses and again.inspection.to_json() == summary.inspection.to_json()
    for name in ("t_ns", "p", "q", "valid"):
        assert getattr(again.inspection.stream, name).tobytes() == getattr(whole.stream, name).tobytes()
    assert again.inspection.findings == whole.findings
