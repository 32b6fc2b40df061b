"""verify-limits end to end: hand-made commands that must pass or fail in known ways, checked with
Pinocchio directly (not through mirrorkit's own kinematics and dynamics)."""

from __future__ import annotations

import json
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pinocchio as pin
import pytest
from click.testing import CliRunner
from conftest import FIXTURES

from mirrorkit.cli.main import cli
from mirrorkit.core import quat
from mirrorkit.io.outputs import write_trajectory
from mirrorkit.robot.model import load_robot

DT = 1e-3


@pytest.fixture(scope="module")
def panda():  # type: ignore[no-untyped-def]
    return load_robot("panda")


def _axis_angle(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    return np.column_stack([np.cos(angle / 2), np.sin(angle / 2)[:, None] * axis[None, :]])


def _command(tmp_path: Path, name: str, p: np.ndarray, q: np.ndarray) -> Path:
    """A mirrorkit CSV of poses at 1 kHz, with v and w as backward differences (w in the world frame)."""
    n = p.shape[0]
    v = np.vstack([np.zeros((1, 3)), np.diff(p, axis=0) / DT])
    rel = quat.multiply(q[1:], quat.conjugate(q[:-1]))
    rel[rel[:, 0] < 0] *= -1
    angle = 2 * np.arctan2(np.linalg.norm(rel[:, 1:], axis=1), rel[:, 0])
    axis = rel[:, 1:] / np.maximum(np.linalg.norm(rel[:, 1:], axis=1), 1e-300)[:, None]
    w = np.vstack([np.zeros((1, 3)), axis * (angle / DT)[:, None]])
    path = tmp_path / name
    traj = SimpleNamespace(t_ns=np.arange(n, dtype=np.int64) * 1_000_000, p=p, q=q, v=v, w=w)
    write_trajectory(path, traj, {})
    return path


def _run(*args: str) -> tuple[int, str]:
    result = CliRunner().invoke(cli, ["verify-limits", *args])
    return result.exit_code, result.stderr


def _report(path: Path) -> dict:
    return json.loads(path.read_text())


def _check(report: dict, check_id: str) -> dict:
    return next(c for c in report["checks"] if c["id"] == check_id)


def test_a_gentle_motion_passes_everything(tmp_path: Path, panda) -> None:  # type: ignore[no-untyped-def]
    p0, q0 = panda.home_pose()
    t = np.arange(3000) * DT
    s = 0.5 * (1 - np.cos(2 * np.pi * 0.5 * t))
    p = p0 + np.column_stack([0.03 * s, 0.02 * s, -0.02 * s])
    q = quat.multiply(_axis_angle(np.array([0.0, 0.0, 1.0]), 0.15 * s), np.tile(q0, (t.size, 1)))
    cmd = _command(tmp_path, "gentle.csv", p, q)
    code, err = _run(str(cmd), "--report", str(tmp_path / "r.json"), "--markdown", str(tmp_path / "r.md"))
    report = _report(tmp_path / "r.json")
    assert code == 0, err
    assert report["passed"] is True
    assert [c["id"] for c in report["checks"] if not c["passed"]] == []
    assert "verify-limits: PASSED" in err
    assert (tmp_path / "r.md").read_text().startswith("# mirrorkit verify-limits: PASSED")
    assert report["schema"] == "mirrorkit.report/1" and report["input"]["upsampled"] is False


def test_too_fast_a_wrist_turn_is_followed_within_the_limits_and_its_demand_named(
    tmp_path: Path,
    panda,  # type: ignore[no-untyped-def]
) -> None:
    p0, q0 = panda.home_pose()
    t = np.arange(1000) * DT
    angle = 1.2 * (1 - np.cos(2 * np.pi * t)) / 2  # ω = 1.2π·sin(2πt), peak 3.77 rad/s
    R0 = quat.normalize(q0)
    tool_z = quat.multiply(quat.multiply(R0, np.array([0.0, 0, 0, 1])), quat.conjugate(R0))[1:]
    q = quat.multiply(_axis_angle(tool_z, angle), np.tile(q0, (t.size, 1)))
    cmd = _command(tmp_path, "fast.csv", np.tile(p0, (t.size, 1)), q)
    code, _ = _run(
        str(cmd),
        "--omega-max",
        "5",
        "--set",
        "upsample.alpha_max_rad_s2=50",
        "--report",
        str(tmp_path / "r.json"),
    )
    assert code == 1
    report = _report(tmp_path / "r.json")
    # The executed joints stay within their velocity limit: the arm falls behind instead.
    c = _check(report, "joint_velocity")
    assert c["passed"] and c["value"] <= c["limit"]
    residual = _check(report, "ik_residual")
    assert not residual["passed"]
    # The demand names joint 7: at home joints 1 and 7 are both vertical and share the turn, and no
    # joint can need more than 2.61 rad/s before the tool turns faster than that
    # (sin(2πt) > 2.61/3.77); the peak demand is at 0.25 s.
    demand = {d["joint"]: d for d in c["details"]["demand"]}
    j7 = demand["panda_joint7"]
    assert j7["ratio"] > 1.0 and j7["ratio"] == max(d["ratio"] for d in demand.values())
    earliest = np.arcsin(2.61 / (1.2 * np.pi)) / (2 * np.pi)
    assert earliest - 0.01 <= j7["over_limit_s"][0][0] < 0.25 <= j7["over_limit_s"][0][1]
    # The residual's failing interval is there, and held by joint 7's velocity limit.
    first = residual["details"]["intervals"][0]
    assert first["start_s"] >= earliest - 0.01
    assert {"cause": "joint_limit", "joint": "panda_joint7", "limit": "velocity"}.items() <= first["causes"][
        0
    ].items()


def test_a_target_beyond_reach_fails_ik_residual(tmp_path: Path, panda) -> None:  # type: ignore[no-untyped-def]
    p0, q0 = panda.home_pose()
    t = np.arange(3000) * DT
    s = np.clip(t / 2.5, 0, 1)
    p = p0 + np.column_stack([1.0 * s * s * (3 - 2 * s), 0 * s, 0 * s])
    cmd = _command(tmp_path, "far.csv", p, np.tile(q0, (t.size, 1)))
    code, err = _run(str(cmd), "--report", str(tmp_path / "r.json"))
    assert code == 1
    assert "FAIL ik_residual" in err
    c = _check(_report(tmp_path / "r.json"), "ik_residual")
    assert c["value"] > 100.0  # mm: a metre beyond the home pose, the Panda reaches 0.855 m


def test_joints_out_match_fk_and_rnea_recomputed_with_pinocchio(tmp_path: Path, panda) -> None:  # type: ignore[no-untyped-def]
    code, _ = _run(
        str(FIXTURES / "hand_nexus.csv"),
        "--subject",
        "Hand",
        "--set",
        "retarget.mirror=true",
        "--scale",
        "0.5",
        "--omega-max",
        "1",
        "--v-max",
        "0.5",
        "--set",
        "upsample.alpha_max_rad_s2=10",
        "--set",
        "upsample.a_max_m_s2=5",
        "--report",
        str(tmp_path / "r.json"),
        "--joints-out",
        str(tmp_path / "j.csv"),
    )
    assert code in (0, 1)
    report = _report(tmp_path / "r.json")
    header = (tmp_path / "j.csv").read_text().splitlines()[0].split(",")
    n = panda.nq
    assert header == ["t_ns"] + [f"q{i}" for i in range(1, n + 1)] + [f"dq{i}" for i in range(1, n + 1)] + [
        f"tau{i}" for i in range(1, n + 1)
    ]
    data = np.loadtxt(tmp_path / "j.csv", delimiter=",", skiprows=1)
    t, q, dq, tau = data[:, 0], data[:, 1 : n + 1], data[:, n + 1 : 2 * n + 1], data[:, 2 * n + 1 :]
    assert np.all(q >= panda.limits.q_min - 1e-12) and np.all(q <= panda.limits.q_max + 1e-12)
    model = panda.model
    pdata = model.createData()
    ddq = np.vstack([np.zeros((1, n)), np.diff(dq, axis=0) / np.diff(t)[:, None] * 1e9])
    worst = 0.0
    for k in range(0, t.size, 7):
        tau_k = pin.rnea(model, pdata, q[k], dq[k], ddq[k])
        np.testing.assert_allclose(tau_k, tau[k], rtol=1e-6, atol=1e-6)
    worst = float(np.max(np.abs(tau) / panda.limits.tau_max))
    c = _check(report, "joint_torque")
    assert c["value"] / c["limit"] == pytest.approx(worst, rel=1e-6)


def test_fk_of_the_joints_reproduces_the_command_within_the_reported_residual(
    tmp_path: Path,
    panda,  # type: ignore[no-untyped-def]
) -> None:
    p0, q0 = panda.home_pose()
    t = np.arange(1500) * DT
    s = np.clip(t / 1.0, 0, 1)
    p = p0 + np.column_stack([0.3 * s, -0.5 * s, 0.2 * s])  # fast and partly out of reach
    cmd = _command(tmp_path, "c.csv", p, np.tile(q0, (t.size, 1)))
    _run(
        str(cmd),
        "--v-max",
        "10",
        "--report",
        str(tmp_path / "r.json"),
        "--joints-out",
        str(tmp_path / "j.csv"),
    )
    report = _report(tmp_path / "r.json")
    n = panda.nq
    q = np.loadtxt(tmp_path / "j.csv", delimiter=",", skiprows=1)[:, 1 : n + 1]
    model, data = panda.model, panda.model.createData()
    frame = model.getFrameId(panda.ee_frame)
    err_mm = np.empty(t.size)
    for k in range(t.size):
        pin.framesForwardKinematics(model, data, q[k])
        err_mm[k] = 1000 * np.linalg.norm(data.oMf[frame].translation - p[k])
    c = _check(report, "ik_residual")
    assert err_mm.max() == pytest.approx(c["details"]["max_mm"], rel=1e-6, abs=1e-6)
    assert not c["passed"] and c["violations"] == int(np.count_nonzero(err_mm > 1.0 + 1e-9))


def test_report_is_deterministic_and_outputs_are_not_overwritten(tmp_path: Path) -> None:
    args = [str(FIXTURES / "hand_ros1.bag"), "--set", "retarget.mirror=true", "--scale", "0.3"]
    _run(*args, "--report", str(tmp_path / "a.json"))
    _run(*args, "--report", str(tmp_path / "b.json"))
    assert (tmp_path / "a.json").read_bytes() == (tmp_path / "b.json").read_bytes()
    code, err = _run(*args, "--report", str(tmp_path / "a.json"))
    assert code == 3 and "a.json: output exists; pass --force" in err


def test_a_wrong_tool_frame_lists_the_frames() -> None:
    code, err = _run(str(FIXTURES / "hand_ros1.bag"), "--set", "robot.ee_frame=gripper")
    assert code == 3
    assert "gripper" in err and "panda_hand_tcp" in err
    assert len(err.strip().splitlines()) == 1


# ------------------------------------------------------------------------------------------------
# input_coverage: no PASS on a log whose samples do not cover it


def _writers():  # type: ignore[no-untyped-def]
    import sys

    sys.path.insert(0, str(FIXTURES))
    import writers_ros
    import writers_vicon

    return writers_ros, writers_vicon


def test_a_log_nearly_all_gated_as_outliers_fails_input_coverage(tmp_path: Path) -> None:
    """150 samples at 100 Hz that jump a metre each (100 m/s, far past the 10 m/s gate): the few
    accepted samples do not cover the log, whatever the rest of the checks say."""
    _, writers_vicon = _writers()
    rng = np.random.default_rng(3)
    n = 150
    p = 0.3 + rng.uniform(-1.0, 1.0, (n, 3))
    p[:5] = 0.3  # a few agreeing samples at the start
    q = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
    log = writers_vicon.write_nexus_segments_csv(tmp_path / "jumpy.csv", None, p, q)
    code, err = _run(str(log), "--report", str(tmp_path / "r.json"))
    assert code == 1, err
    c = _check(_report(tmp_path / "r.json"), "input_coverage")
    assert not c["passed"] and c["value"] < 60.0
    assert "cover" in c["details"]["problem"] and c["details"]["accepted_samples"] < 30
    assert "input_coverage" in err


def test_a_single_static_transform_fails_input_coverage(tmp_path: Path) -> None:
    """A bag whose only pose of the chosen frame is one /tf_static message: nothing to follow."""
    writers_ros, _ = _writers()
    t = 1_700_000_000_000_000_000 + np.arange(50, dtype=np.int64) * 20_000_000
    p = np.tile([0.3, 0.0, 0.5], (50, 1))
    q = np.tile([1.0, 0.0, 0.0, 0.0], (50, 1))
    bag = writers_ros.write_ros1_bag(
        tmp_path / "static.bag", "/tf", "tf2_msgs/msg/TFMessage", t, p, q, tf_static=True
    )
    code, err = _run(str(bag), "--topic", "/tf_static", "--report", str(tmp_path / "r.json"))
    assert code == 1, err
    c = _check(_report(tmp_path / "r.json"), "input_coverage")
    assert not c["passed"] and "only 1 accepted sample" in c["details"]["problem"]


def test_stamps_a_few_milliseconds_apart_fail_input_coverage(tmp_path: Path) -> None:
    """Unset header stamps replaced by the write times: 150 messages within 5.9 ms (25 kHz)."""
    writers_ros, _ = _writers()
    n = 150
    t0 = 1_700_000_000_000_000_000
    log_t = t0 + np.round(np.linspace(0.0, 5.9e6, n)).astype(np.int64)
    p = np.tile([0.3, 0.0, 0.5], (n, 1)) + np.linspace(0.0, 0.05, n)[:, None]
    q = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
    bag = writers_ros.write_ros1_bag(
        tmp_path / "zero.bag",
        "/hand",
        "geometry_msgs/msg/PoseStamped",
        np.zeros(n, dtype=np.int64),
        p,
        q,
        log_t_ns=log_t,
    )
    code, err = _run(str(bag), "--report", str(tmp_path / "r.json"))
    assert code == 1, err
    c = _check(_report(tmp_path / "r.json"), "input_coverage")
    assert not c["passed"] and "Hz" in c["details"]["problem"] and "--time" in c["details"]["problem"]


def test_an_exact_singularity_reads_as_words_not_inf() -> None:
    """The condition number at an exact singularity is infinite: the report and the batch summary
    say so in words instead of printing ``inf`` or ``inf× the limit``."""
    from mirrorkit import batch
    from mirrorkit.reporting import report

    check = {
        "id": "singularity",
        "kind": "max",
        "value": float("inf"),
        "limit": 100.0,
        "unit": "",
        "joint": None,
    }
    assert report._fmt(check["value"]) == "∞ (singular)"
    assert report.margin_text(check) == "beyond any limit (rank lost)"
    assert "inf" not in batch.jobs._margin_text(check)
    assert "exact singularity" in batch.jobs._margin_text(check)
    finite = dict(check, value=250.0)
    assert report.margin_text(finite) == "2.5× the limit"
    assert batch.jobs._margin_text(finite) == "singularity 2.5× the limit 100"  # as the report says it
    # Within the limit, the margin as the report's margin column says it: the share of the limit left.
    within = dict(check, value=97.0, unit="N*m")
    assert report.margin_text(within) == "3.0 %"
    assert batch.jobs._margin_text(within) == "singularity margin 3.0 % (limit 100 N·m)"


def test_limits_the_motion_holds_say_where_the_arm_ran_at_them(tmp_path: Path, panda) -> None:  # type: ignore[no-untyped-def]
    """joint_position/velocity/acceleration/jerk are held by construction: the report says so, with
    the share of the duration and the stretches where the arm ran at the limit (the joints file
    shows it there), not a margin of 0.1 %; the batch's worst margins leave them out."""
    from mirrorkit.batch.jobs import row_from_report

    code, _ = _run(
        str(FIXTURES / "hand_nexus.csv"),
        "--subject",
        "Hand",
        *("--report", str(tmp_path / "r.json"), "--markdown", str(tmp_path / "r.md")),
        *("--joints-out", str(tmp_path / "j.csv")),
    )
    assert code == 1
    report = _report(tmp_path / "r.json")
    held = {c["id"]: c for c in report["checks"] if c.get("held_by_motion")}
    # The torques are in the motion by default ([ik] torque_limits): their checks are held too.
    assert set(held) == {
        *(
            "joint_position",
            "joint_velocity",
            "joint_acceleration",
            "joint_jerk",
            "joint_torque",
            "torque_rate",
        )
    }
    samples = report["summary"]["command_samples"]
    limited = next(f for f in report["findings"] if f["code"] == "joint_limited")
    velocity = held["joint_velocity"]["details"]["at_limit"]
    assert velocity["samples"] > 0 and velocity["share"] == pytest.approx(100 * velocity["samples"] / samples)
    assert 0 < velocity["samples"] <= limited["count"]
    # In each stretch, the joints file shows a joint named there at its velocity limit (or on its
    # way there: with the torques in the motion the velocity brake ramps the acceleration down at
    # the brake's soft jerk, 58 rad/s³ on joints 1-2, so a stretch begins while the joint is still
    # a²/(2J) short of the limit, ~2 % at 3 rad/s²).
    n = panda.nq
    data = np.loadtxt(tmp_path / "j.csv", delimiter=",", skiprows=1)
    t_s = (data[:, 0] - data[0, 0]) * 1e-9
    for iv in velocity["intervals"]:
        inside = (t_s >= iv["start_s"] - 1e-9) & (t_s <= iv["end_s"] + 1e-9)
        j = panda.joint_names.index(iv["joints"][0])
        assert np.abs(data[inside, n + 1 + j]).max() > 0.97 * panda.limits.dq_max[j]
    markdown = (tmp_path / "r.md").read_text()
    assert "## Held by the motion" in markdown
    row = next(line for line in markdown.splitlines() if line.startswith("| `joint_velocity` | pass"))
    assert f"held by the motion: at the limit {velocity['share']:.1f} % of the time" in row
    worst = row_from_report("x", "x", report).worst_margins
    assert worst and not any(w.split()[0] in held for w in worst)
