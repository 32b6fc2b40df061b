"""``mirrorkit info`` on the real recordings of ../shared/realdata: counts, rates, selection."""

from __future__ import annotations

import json

import pytest
from click.testing import CliRunner
from conftest import realdata

from mirrorkit.cli.main import cli


def _info(name: str, *select: str) -> dict:
    result = CliRunner().invoke(cli, ["info", str(realdata(name)), *select, "--json"])
    assert result.exit_code == 0, result.stderr
    return json.loads(result.stdout)


@pytest.mark.parametrize(
    ("name", "select", "selected", "samples", "rate_hz", "duration_s"),
    [
        (
            "pyomeca_markers.csv",
            ("--markers", "STYLr,INDEX,LATH"),
            "Daphnee:STYLr,Daphnee:INDEX,Daphnee:LATH",
            580,
            100.0,
            5.79,
        ),
        ("ROS_example.bag", ("--topic", "groundtruth"), "groundtruth", 12765, 16.67, 889.0),
        ("tf_example.bag", ("--frame", "base_footprint"), "odom->base_footprint", 517, 10.0, 51.6),
        ("tf_example_ros2", ("--frame", "base_footprint"), "odom->base_footprint", 517, 10.0, 51.6),
        ("nav2_turtlebot.mcap", ("--topic", "/odom"), "/odom", 2639, 27.8, 96.7),
        ("nav2_turtlebot.mcap", ("--topic", "amcl_pose"), "/amcl_pose", 135, 1.67, 99.2),
    ],
)
def test_real_recordings(
    name: str, select: tuple[str, ...], selected: str, samples: int, rate_hz: float, duration_s: float
) -> None:
    info = _info(name, *select)
    assert info["selected"] == selected
    assert info["samples"] == samples
    assert info["rate_hz"] == pytest.approx(rate_hz, rel=0.01)
    assert info["duration_s"] == pytest.approx(duration_s, rel=0.01)


def test_pyomeca_declares_100hz_and_stays_in_metres() -> None:
    info = _info("pyomeca_markers.csv", "--markers", "STYLr,INDEX,LATH")
    assert info["declared_rate_hz"] == 100
    assert info["valid_samples"] == 580
    assert [s["type"] for s in info["streams"]].count("vicon/marker") == 51


def test_turtlebot_without_selection_lists_every_stream() -> None:
    result = CliRunner().invoke(cli, ["info", str(realdata("nav2_turtlebot.mcap"))])
    assert result.exit_code == 3
    for name in ("/odom", "/amcl_pose", "odom->base_link", "map->odom"):
        assert name in result.stderr


def test_muscle_synergies_asks_for_markers_and_names_them() -> None:
    result = CliRunner().invoke(cli, ["info", str(realdata("muscle_synergies_abridged_data.csv"))])
    assert result.exit_code == 3
    # Two of its four markers are never seen: no three make a body, and the error says so (issue 23).
    assert "only 2 markers have any (Angelica:HV, Angelica:CL_E)" in result.stderr
    assert "never seen: Angelica:CM_E, Angelica:ELAST_DP" in result.stderr
