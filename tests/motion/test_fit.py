"""Fitting a log to the arm from the command line: --up, --orientation off, --time-scale,
--anchor, --place auto; each end to end on a small log written here."""

from __future__ import annotations

import json
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from conftest import FIXTURES, ROOT

from mirrorkit.cli.main import cli
from mirrorkit.core import quat
from mirrorkit.core.stream import PoseStream, Source
from mirrorkit.motion.placement import place
from mirrorkit.motion.retarget import Calibration
from mirrorkit.robot.model import load_robot

sys.path.insert(0, str(ROOT / "fixtures"))
import writers_optitrack
import writers_vicon

RATE_HZ = 100.0
#: Rx(−90°): z-up coordinates → y-up coordinates (x, y, z) → (x, z, −y).
Z_TO_Y_UP = quat.from_rotvec(np.array([-np.pi / 2, 0.0, 0.0]))


def _figure_eight(duration_s: float = 8.0) -> tuple[np.ndarray, np.ndarray]:
    """A hand tracing a 0.3 m × 0.15 m figure 8 in the horizontal plane at 1.1 m, heading along
    its path (±60° about the vertical); z-up tracker coordinates with the origin on the floor."""
    t = np.arange(int(duration_s * RATE_HZ)) / RATE_HZ
    w = 2 * np.pi / duration_s
    ramp = np.clip(t, 0, 1) * np.clip(duration_s - t, 0, 1)
    p = np.column_stack(
        [0.3 + 0.15 * np.sin(w * t) * ramp, 0.4 + 0.075 * np.sin(2 * w * t) * ramp, np.full(t.size, 1.1)]
    )
    heading = np.radians(60.0) * np.sin(w * t) * ramp
    return p, quat.from_rotvec(np.column_stack([0 * t, 0 * t, heading]))


def _run(*args: str) -> tuple[int, str]:
    result = CliRunner().invoke(cli, ["verify-limits", *args])
    return result.exit_code, result.stderr


def _report(path: Path) -> dict:
    return json.loads(path.read_text())


def test_a_y_up_log_passes_with_up_y_where_the_z_up_reading_fails(tmp_path: Path) -> None:
    p, q = _figure_eight()
    # An OptiTrack Motive export (Y-up), its floor origin in the middle of the room.
    body = (quat.rotate(Z_TO_Y_UP, p), quat.multiply(Z_TO_Y_UP, q), None)
    log = writers_optitrack.write_motive_csv(tmp_path / "motive.csv", {"Hand": body}, rate_hz=RATE_HZ)
    code, err = _run(str(log), "--report", str(tmp_path / "z.json"))
    assert code == 1, err
    z_up = _report(tmp_path / "z.json")
    hint = next(f for f in z_up["findings"] if f["code"] == "vertical_axis")
    assert hint["suggested_up"] == "y" and "--up y" in hint["message"] and "vertical_axis:" in err
    assert any(f["code"] == "y_up" for f in z_up["findings"])  # the reader knows Motive is Y-up
    # The advice tries the suggested axis first.
    first = z_up["advice"]["suggestions"][0]
    assert first["passed"] and first["options"] == ["--up", "y"] and first["command"].endswith(" --up y")
    code, err = _run(str(log), "--up", "y", "--report", str(tmp_path / "y.json"))
    assert code == 0, err
    y_up = _report(tmp_path / "y.json")
    assert y_up["passed"] and y_up["config"]["retarget"]["up"] == "y"
    assert not any(f["code"] == "vertical_axis" for f in y_up["findings"])
    # The same motion written z-up passes with the default reading, with the same worst joint speed.
    zlog = writers_vicon.write_tracker_csv(tmp_path / "vicon.csv", None, p, q, rate_hz=RATE_HZ)
    code, _ = _run(str(zlog), "--report", str(tmp_path / "zz.json"))
    assert code == 0
    speed = [
        next(c for c in r["checks"] if c["id"] == "joint_velocity")
        for r in (y_up, _report(tmp_path / "zz.json"))
    ]
    assert speed[0]["value"] == pytest.approx(speed[1]["value"], rel=1e-4)


def test_orientation_off_runs_a_positions_only_log(tmp_path: Path) -> None:
    p, _ = _figure_eight()
    # VICON Tracker with zero quaternions and real positions (a positions-only export).
    log = writers_vicon.write_tracker_csv(
        tmp_path / "points.csv", None, p * [1, 1, 1], np.zeros((p.shape[0], 4)), rate_hz=RATE_HZ
    )
    code, err = _run(str(log))
    assert code == 3 and "no valid sample" in err and "--orientation off" in err
    code, err = _run(str(log), "--orientation", "off", "--report", str(tmp_path / "r.json"))
    assert code == 0, err
    report = _report(tmp_path / "r.json")
    unused = next(f for f in report["findings"] if f["code"] == "orientation_unused")
    assert unused["count"] == p.shape[0]
    # The tool held its home orientation: no angular velocity at all.
    omega = next(c for c in report["checks"] if c["id"] == "cartesian_angular_velocity")
    assert omega["value"] == pytest.approx(0.0, abs=1e-9)


def test_time_scale_replays_the_log_slower(tmp_path: Path) -> None:
    log = FIXTURES / "hand_nexus.csv"
    args = (str(log), "--subject", "Hand", "--no-advice")
    _run(*args, "--report", str(tmp_path / "1.json"))
    _run(*args, "--time-scale", "2", "--report", str(tmp_path / "2.json"))
    one, two = _report(tmp_path / "1.json"), _report(tmp_path / "2.json")
    assert two["config"]["retarget"]["time_scale"] == 2.0
    # The hand's 8.99 s become 17.98 s; the command ends on its own settling tail after that.
    assert 17.98 <= two["summary"]["command_duration_s"] < 17.98 + 1.0
    assert 8.99 <= one["summary"]["command_duration_s"] < 8.99 + 1.0
    # An up-sampled CSV cannot be slowed down: its rate is the command's.
    csv = tmp_path / "cmd.csv"
    assert CliRunner().invoke(cli, ["upsample", str(log), "--subject", "Hand", "-o", str(csv)]).exit_code == 0
    code, err = _run(str(csv), "--time-scale", "2")
    assert code == 3 and "time_scale applies to a tracker log" in err


def test_max_duration_counts_the_logs_own_seconds_whatever_the_time_scale(tmp_path: Path) -> None:
    """--max-duration 3 checks the first 3 s of the recording, slowed down or not: a slower
    replay is never judged on a shorter stretch of the hand's motion (its advice would pass
    where the failure starts later)."""
    args = (str(FIXTURES / "hand_nexus.csv"), "--subject", "Hand", "--no-advice", "--max-duration", "3")
    _run(*args, "--report", str(tmp_path / "1.json"))
    _run(*args, "--time-scale", "2", "--report", str(tmp_path / "2.json"))
    one, two = _report(tmp_path / "1.json"), _report(tmp_path / "2.json")
    cut = [[f for f in r["findings"] if f["code"] == "truncated"] for r in (one, two)]
    assert len(cut[0]) == len(cut[1]) == 1 and cut[0][0]["count"] == cut[1][0]["count"] > 0
    assert "first 3 s of the log" in cut[1][0]["message"]
    assert 3.0 <= one["summary"]["command_duration_s"] < 4.0
    assert 6.0 <= two["summary"]["command_duration_s"] < 7.0
    # The coverage is that of the stretch checked, not of the whole log.
    coverage = next(c for c in one["checks"] if c["id"] == "input_coverage")
    assert coverage["passed"]


def test_rotation_scale_alone_implies_the_scaled_orientation(tmp_path: Path) -> None:
    args = (str(FIXTURES / "hand_nexus.csv"), "--subject", "Hand", "--no-advice")
    _run(*args, "--rotation-scale", "0.5", "--report", str(tmp_path / "r.json"))
    cal = _report(tmp_path / "r.json")["config"]["retarget"]
    assert cal["orientation"] == "scaled" and cal["rotation_scale"] == 0.5
    code, err = _run(*args, "--orientation", "full", "--rotation-scale", "0.5")
    assert code == 3 and "--rotation-scale 0.5 needs orientation" in err  # named as given


def _reach(distance_m: float) -> PoseStream:
    """A hand reaching ``distance_m`` along +x from where it starts, in 3 s."""
    n = 300
    s = 0.5 * (1 - np.cos(np.linspace(0, np.pi, n)))
    p = np.column_stack([distance_m * s, 0.1 * s, 0 * s])
    return PoseStream.from_arrays(
        np.arange(n) * 10_000_000, p, np.tile([1.0, 0, 0, 0], (n, 1)), Source("reach.csv", "test", "Hand")
    )


def test_place_auto_brings_an_out_of_reach_motion_back_and_its_config_lines_reproduce_it() -> None:
    robot = load_robot("panda")
    given = Calibration(q_base_tracker=tuple(quat.from_rotvec(np.array([0.0, 0.0, 0.3]))))
    placement = place(_reach(0.55), robot, given)
    assert placement.given_bad_samples > 5  # 0.55 m beyond home (0.31 m out) is beyond reach
    assert placement.bad_samples == 0
    assert placement.worst_condition_number < placement.given_condition_number
    assert placement.calibration.place == "none"
    # The turn is composed onto the given q_base_tracker about the vertical: Rz(ψ) R_BT.
    expected = quat.multiply(
        quat.from_rotvec(np.array([0.0, 0.0, np.radians(placement.yaw_deg)])), np.array(given.q_base_tracker)
    )
    assert quat.rotation_angle(np.array(placement.calibration.q_base_tracker), expected) < 1e-9
    assert placement.yaw_deg % 15 == 0 and -180 < placement.yaw_deg <= 180
    assert all(abs(x / 0.0125 - round(x / 0.0125)) < 1e-9 for x in placement.calibration.anchor_offset)
    # The config lines are TOML that rebuild the same calibration.
    table = tomllib.loads("\n".join(placement.config_lines()))["retarget"]
    rebuilt = Calibration(
        q_base_tracker=tuple(table["q_base_tracker"]), anchor_offset=tuple(table["anchor_offset"])
    )
    assert (
        quat.rotation_angle(np.array(rebuilt.q_base_tracker), np.array(placement.calibration.q_base_tracker))
        < 1e-8
    )
    assert rebuilt.anchor_offset == placement.calibration.anchor_offset
    assert place(_reach(0.55), robot, given) == placement  # deterministic
    finding = placement.finding()
    assert finding.code == "placement" and "instead of --place auto" in finding.message


def test_place_auto_from_the_command_line_reports_its_transform(tmp_path: Path) -> None:
    args = (str(FIXTURES / "hand_nexus.csv"), "--subject", "Hand", "--config", str(FIXTURES / "demo.toml"))
    code, err = _run(*args, "--place", "auto", "--report", str(tmp_path / "a.json"))
    assert code == 0, err
    report = _report(tmp_path / "a.json")
    found = next(f for f in report["findings"] if f["code"] == "placement")
    cal = report["config"]["retarget"]
    assert cal["place"] == "none" and cal["anchor_offset"] == found["anchor_offset"]
    assert found["config"][0] == "[retarget]"
    # The same run from the config lines gives the same verdict and checks.
    config = tmp_path / "placed.toml"
    demo = [
        line
        for line in (FIXTURES / "demo.toml").read_text().splitlines()
        if not line.startswith(("q_base_tracker", "anchor_offset"))
    ]
    lines = "\n".join(found["config"][1:])
    config.write_text("\n".join(demo).replace("[retarget]", f"[retarget]\n{lines}") + "\n")
    code2, _ = _run(*args[:3], "--config", str(config), "--report", str(tmp_path / "b.json"))
    again = _report(tmp_path / "b.json")
    assert code2 == code
    for a, b in zip(again["checks"], report["checks"], strict=True):
        assert (a["id"], a["passed"], a["violations"]) == (b["id"], b["passed"], b["violations"])
        assert a["value"] == pytest.approx(b["value"], rel=1e-6, abs=1e-9)


def test_a_verdict_on_the_first_part_of_a_log_says_so_everywhere(tmp_path: Path) -> None:
    """--max-duration asks for the first part: the verdict says which part in its first line, in
    the JSON, the Markdown and a batch summary; the same cut from a config file alone is not what
    the command asked for, so input_coverage counts it against the whole log and fails."""
    log = str(FIXTURES / "hand_nexus.csv")
    demo = (FIXTURES / "demo.toml").read_text()
    (tmp_path / "demo.toml").write_text(demo)
    args = (log, "--subject", "Hand", "--no-advice")
    args = (*args, "--config", str(tmp_path / "demo.toml"))
    outputs = ("--report", str(tmp_path / "asked.json"), "--markdown", str(tmp_path / "asked.md"))
    code, err = _run(*args, "--max-duration", "3", *outputs)
    assert code == 0, err
    assert err.splitlines()[0].startswith("verify-limits: PASSED on the first 3 s of 8.99 s (")
    asked = _report(tmp_path / "asked.json")
    assert asked["passed"] and asked["part"] == {
        "checked_s": 3.0, "log_duration_s": 8.99, "asked": True, "text": "on the first 3 s of 8.99 s"
    }  # fmt: skip
    assert (
        (tmp_path / "asked.md")
        .read_text()
        .startswith("# mirrorkit verify-limits: PASSED on the first 3 s of 8.99 s\n")
    )
    config = tmp_path / "cut.toml"
    config.write_text(demo.replace("[upsample]\n", "[upsample]\nmax_duration_s = 3\n"))
    code, err = _run(*args[:-2], "--config", str(config), "--report", str(tmp_path / "config.json"))
    assert code == 1, err
    assert err.splitlines()[0].startswith("verify-limits: FAILED on the first 3 s of 8.99 s (")
    cut = _report(tmp_path / "config.json")
    coverage = next(c for c in cut["checks"] if c["id"] == "input_coverage")
    assert not coverage["passed"] and cut["part"]["asked"] is False
    assert 32.0 < coverage["value"] < 35.0  # 3 s of 8.99 s
    assert "only the first 3 s of the 8.99 s log were checked" in coverage["details"]["problem"]
    assert "pass --max-duration 3 to check that part on purpose" in coverage["details"]["problem"]
    # The whole log: no part, the verdict as before.
    code, err = _run(*args, "--report", str(tmp_path / "whole.json"))
    assert code == 0 and "part" not in _report(tmp_path / "whole.json")
    assert err.splitlines()[0].startswith("verify-limits: PASSED (")
    # A batch summary says it on the log's row.
    out = tmp_path / "batch"
    code, err = _run(
        *args, "--config", str(tmp_path / "demo.toml"), "--max-duration", "3", "--out-dir", str(out), "-q"
    )
    assert code == 0, err
    assert "| passed on the first 3 s of 8.99 s |" in (out / "summary.md").read_text()
    row = json.loads((out / "summary.json").read_text())["logs"][0]
    assert row["verdict"] == "passed" and row["part"] == "on the first 3 s of 8.99 s"
