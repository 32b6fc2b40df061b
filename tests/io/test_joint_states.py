"""``--joints-out OUT.mcap``: ROS 2 sensor_msgs/msg/JointState on /joint_states, read back with
rosbags and compared with the CSV of the same run."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from click.testing import CliRunner
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore

from mirrorkit.cli.main import cli
from mirrorkit.core.errors import OutputError
from mirrorkit.io.joint_states import TOPIC, joint_state_cdr, write_joint_states
from mirrorkit.io.outputs import write_trajectory

TYPESTORE = get_typestore(Stores.ROS2_HUMBLE)


def _read_back(path: Path) -> tuple[list[int], list[list[str]], np.ndarray, np.ndarray, np.ndarray]:
    stamps, names, q, dq, tau = [], [], [], [], []
    with Reader(path) as reader:
        (conn,) = reader.connections
        assert (conn.topic, conn.msgtype) == (TOPIC, "sensor_msgs/msg/JointState")
        for _, log_ns, raw in reader.messages():
            msg = TYPESTORE.deserialize_cdr(raw, conn.msgtype)
            stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
            assert stamp == log_ns
            stamps.append(stamp)
            names.append(list(msg.name))
            q.append(msg.position)
            dq.append(msg.velocity)
            tau.append(msg.effort)
    return stamps, names, np.array(q), np.array(dq), np.array(tau)


@pytest.mark.parametrize("names", [["j1", "joint_2", "a"], ["panda_joint1"], ["x" * 13, "y" * 2]])
def test_payloads_are_what_rosbags_deserialises(names: list[str]) -> None:
    rng = np.random.default_rng(len(names))
    m, n = 5, len(names)
    t = np.array([0, 1, 999_999_999, 1_000_000_000, 1_765_000_000_123_456_789], dtype=np.int64)
    q, dq, tau = (rng.normal(size=(m, n)) for _ in range(3))
    payloads = joint_state_cdr(t, names, q, dq, tau)
    for i in range(m):
        msg = TYPESTORE.deserialize_cdr(payloads[i].tobytes(), "sensor_msgs/msg/JointState")
        assert msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec == t[i]
        assert msg.header.frame_id == "" and list(msg.name) == names
        np.testing.assert_array_equal(msg.position, q[i])
        np.testing.assert_array_equal(msg.velocity, dq[i])
        np.testing.assert_array_equal(msg.effort, tau[i])
    # The fast layout is the library's own serialisation, byte for byte.
    Header, Time, JointState = (
        TYPESTORE.types[k]
        for k in ("std_msgs/msg/Header", "builtin_interfaces/msg/Time", "sensor_msgs/msg/JointState")
    )
    ref = JointState(
        header=Header(stamp=Time(sec=1_765_000_000, nanosec=123_456_789), frame_id=""),
        name=names,
        position=q[4],
        velocity=dq[4],
        effort=tau[4],
    )
    assert TYPESTORE.serialize_cdr(ref, "sensor_msgs/msg/JointState") == payloads[4].tobytes()


def test_shapes_are_checked_and_an_existing_file_is_kept(tmp_path: Path) -> None:
    t = np.arange(3, dtype=np.int64)
    with pytest.raises(ValueError, match=r"dq has shape \(3, 1\), expected \(3, 2\)"):
        joint_state_cdr(t, ["a", "b"], np.zeros((3, 2)), np.zeros((3, 1)), np.zeros((3, 2)))
    out = tmp_path / "j.mcap"
    out.write_bytes(b"keep")
    with pytest.raises(OutputError, match="output exists"):
        write_joint_states(out, t, ["a"], np.zeros((3, 1)), np.zeros((3, 1)), np.zeros((3, 1)))
    assert out.read_bytes() == b"keep"


def _command(tmp_path: Path) -> Path:
    """A short 1 kHz command (0.3 s of a slow reach) as a mirrorkit CSV: cheap to verify."""
    n = 300
    t = np.arange(n, dtype=np.int64) * 1_000_000
    s = 0.05 * (1 - np.cos(np.linspace(0, np.pi, n))) / 2
    p = np.column_stack([s, 0.5 * s, 0 * s])
    q = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
    v = np.vstack([np.zeros((1, 3)), np.diff(p, axis=0) / 1e-3])
    path = tmp_path / "command.csv"
    write_trajectory(path, SimpleNamespace(t_ns=t, p=p, q=q, v=v, w=0 * v), {})
    return path


def test_verify_limits_writes_joint_states_that_match_the_csv(tmp_path: Path) -> None:
    command = _command(tmp_path)
    runner = CliRunner()
    for out in ("joints.csv", "joints.mcap"):
        result = runner.invoke(
            cli, ["verify-limits", str(command), "--quiet", "--joints-out", str(tmp_path / out)]
        )
        assert result.exit_code in (0, 1), result.stderr
    lines = (tmp_path / "joints.csv").read_text().splitlines()
    header = lines[0].split(",")
    table = np.array([[float(x) for x in line.split(",")] for line in lines[1:]])
    n = (len(header) - 1) // 3
    stamps, names, q, dq, tau = _read_back(tmp_path / "joints.mcap")
    assert stamps == [int(line.split(",", 1)[0]) for line in lines[1:]]
    assert names[0] == [f"panda_joint{i}" for i in range(1, 8)] and all(x == names[0] for x in names)
    np.testing.assert_allclose(q, table[:, 1 : 1 + n], rtol=1e-11, atol=1e-12)
    np.testing.assert_allclose(dq, table[:, 1 + n : 1 + 2 * n], rtol=1e-11, atol=1e-12)
    np.testing.assert_allclose(tau, table[:, 1 + 2 * n :], rtol=1e-11, atol=1e-12)


def test_an_unknown_joints_suffix_is_a_usage_error(tmp_path: Path) -> None:
    result = CliRunner().invoke(
        cli, ["verify-limits", str(_command(tmp_path)), "--joints-out", str(tmp_path / "j.bag")]
    )
    assert result.exit_code == 2
    assert "unknown suffix .bag; use OUT.csv or OUT.mcap" in result.stderr
    assert not (tmp_path / "j.bag").exists()
