"""A Y-up capture inside a ROS 2 MCAP (OptiTrack through a ROS driver: y nearly constant at a
hand's height, the motion in x and z, z never below the floor): ``vertical_axis`` says so and the
advice of a failing verify-limits tries ``--up y`` first, which passes (issue 23, item 8)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
from click.testing import CliRunner
from conftest import ROOT
from test_fit import RATE_HZ, Z_TO_Y_UP, _figure_eight

from mirrorkit.cli.main import cli
from mirrorkit.core import quat

sys.path.insert(0, str(ROOT / "fixtures"))
import writers_ros


def test_a_y_up_bag_gets_up_y_from_the_advice(tmp_path: Path) -> None:
    p, q = _figure_eight()
    # Y-up: (x, y, z) → (x, z, −y); the room's origin 1.2 m behind the hand, so z stays positive.
    p_yup = quat.rotate(Z_TO_Y_UP, p) + np.array([0.0, 0.0, 1.2])
    assert p_yup[:, 2].min() > 0.6 and np.ptp(p_yup[:, 1]) < 1e-12
    t = 1_700_000_000_000_000_000 + (np.arange(len(p)) * 1e9 / RATE_HZ).astype(np.int64)
    log = writers_ros.write_mcap_ros2(
        tmp_path / "optitrack.mcap",
        "/natnet/hand/pose",
        "geometry_msgs/msg/PoseStamped",
        t,
        p_yup,
        quat.multiply(Z_TO_Y_UP, q),
        tf_distractor=False,
    )
    report = tmp_path / "z.json"
    result = CliRunner().invoke(cli, ["verify-limits", str(log), "--report", str(report)])
    assert result.exit_code == 1, result.stderr
    z_up = json.loads(report.read_text())
    hint = next(f for f in z_up["findings"] if f["code"] == "vertical_axis")
    assert hint["suggested_up"] == "y" and "in a horizontal plane" in hint["message"]
    first = z_up["advice"]["suggestions"][0]
    assert first["options"] == ["--up", "y"] and first["passed"], first
    result = CliRunner().invoke(
        cli, ["verify-limits", str(log), "--up", "y", "--report", str(report), "--force"]
    )
    assert result.exit_code == 0, result.stderr
