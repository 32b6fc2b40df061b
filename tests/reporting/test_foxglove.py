"""``verify-limits --foxglove OUT.mcap``: one MCAP file for Foxglove's 3D panel, read back with the
mcap library (mcap_ros2's decoder) and with rosbags, its /tf checked against Pinocchio's forward
kinematics of the real example-robot-data Panda."""

from __future__ import annotations

import collections
import io
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pinocchio as pin
import pytest
from click.testing import CliRunner
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from mirrorkit.cli.main import cli
from mirrorkit.reporting.foxglove import TF_RATE_HZ, TOPICS, FoxgloveWriter, string_cdr, tf_message_cdr
from mirrorkit.robot.model import load_robot

FIXTURES = Path(__file__).resolve().parents[2] / "fixtures"
TYPESTORE = get_typestore(Stores.ROS2_HUMBLE)


def _stamp(header: Any) -> int:
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


def _decoded(path: Path) -> tuple[dict[str, list[tuple[int, Any]]], Any, Any]:
    """Every message by topic, (log time, decoded), with the mcap reader and mcap_ros2's decoder."""
    by_topic: dict[str, list[tuple[int, Any]]] = collections.defaultdict(list)
    with path.open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary, header = reader.get_summary(), reader.get_header()
        for _, channel, message, decoded in reader.iter_decoded_messages(log_time_order=True):
            by_topic[channel.topic].append((message.log_time, decoded))
    return by_topic, summary, header


def _full_panda() -> tuple[Any, Any, np.ndarray]:
    """The example-robot-data Panda as Pinocchio reads its URDF, not reduced, with the SRDF's
    ``default`` state (the fingers where the arm locks them)."""
    robot = load_robot("panda")
    full = pin.buildModelFromUrdf(str(robot.urdf_path))
    pin.loadReferenceConfigurations(full, str(robot.srdf_path), False)
    return full, full.createData(), np.array(full.referenceConfigurations["default"])


def _check_tf_against_pinocchio(
    tf: list[tuple[int, Any]], static: Any, q_at: dict[int, np.ndarray], picks: np.ndarray
) -> int:
    """Compose the tf tree (static + moving) at the picked /tf messages and compare every link's
    pose in the root frame with Pinocchio's frame placements at the joint positions of that time.

    Returns:
        How many link poses were compared.
    """
    full, data, q_default = _full_panda()
    names = [f"panda_joint{i}" for i in range(1, 8)]
    compared = 0

    def se3(t: Any) -> Any:
        tr, r = t.transform.translation, t.transform.rotation
        return pin.XYZQUATToSE3(np.array([tr.x, tr.y, tr.z, r.x, r.y, r.z, r.w]))

    for k in picks:
        stamp, message = tf[k]
        assert all(_stamp(t.header) == stamp for t in message.transforms)
        edges = [
            (t.header.frame_id, t.child_frame_id, se3(t)) for t in [*static.transforms, *message.transforms]
        ]
        poses = {"panda_link0": pin.SE3.Identity()}
        while len(poses) < len(edges) + 1:
            grown = False
            for parent, child, m in edges:
                if parent in poses and child not in poses:
                    poses[child], grown = poses[parent] * m, True
            assert grown, "the tf tree is not connected to panda_link0"
        q = q_default.copy()
        for name, value in zip(names, q_at[stamp], strict=True):
            q[full.joints[full.getJointId(name)].idx_q] = value
        pin.framesForwardKinematics(full, data, q)
        for i, frame in enumerate(full.frames):
            if frame.type == pin.FrameType.BODY:
                np.testing.assert_allclose(poses[frame.name].homogeneous, data.oMf[i].homogeneous, atol=1e-9)
                compared += 1
    return compared


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_tf_payloads_are_what_rosbags_serialises(seed: int) -> None:
    rng = np.random.default_rng(seed)
    k = int(rng.integers(1, 6))
    parents = ["p" * int(rng.integers(1, 9)) for _ in range(k)]
    children = ["child_" + "c" * int(rng.integers(0, 7)) for _ in range(k)]
    t = np.array([0, 999_999_999, 1_765_000_000_123_456_789], dtype=np.int64)
    p = rng.normal(size=(3, k, 3))
    q = rng.normal(size=(3, k, 4))
    payloads = tf_message_cdr(t, parents, children, p, q)
    T = TYPESTORE.types
    for m in range(3):
        ref = T["tf2_msgs/msg/TFMessage"](
            transforms=[
                T["geometry_msgs/msg/TransformStamped"](
                    header=T["std_msgs/msg/Header"](
                        stamp=T["builtin_interfaces/msg/Time"](
                            sec=int(t[m] // 10**9), nanosec=int(t[m] % 10**9)
                        ),
                        frame_id=parents[i],
                    ),
                    child_frame_id=children[i],
                    transform=T["geometry_msgs/msg/Transform"](
                        translation=T["geometry_msgs/msg/Vector3"](x=p[m, i, 0], y=p[m, i, 1], z=p[m, i, 2]),
                        rotation=T["geometry_msgs/msg/Quaternion"](
                            x=q[m, i, 1], y=q[m, i, 2], z=q[m, i, 3], w=q[m, i, 0]
                        ),
                    ),
                )
                for i in range(k)
            ]
        )
        assert TYPESTORE.serialize_cdr(ref, "tf2_msgs/msg/TFMessage") == payloads[m].tobytes()
    text = "<robot name='é'/>\n"
    assert TYPESTORE.deserialize_cdr(string_cdr(text), "std_msgs/msg/String").data == text


def _write(robot: Any, t: np.ndarray, q: np.ndarray, pieces: list[int], targets: Any = None) -> bytes:
    """The writer's file for joint positions q, the command handed over in ``pieces``."""
    f = io.BytesIO()
    writer = FoxgloveWriter(f)
    writer.open(robot, targets)
    p, w = np.zeros((t.size, 3)), np.tile([1.0, 0, 0, 0], (t.size, 1))
    for a, b in zip([0, *pieces], [*pieces, t.size], strict=True):
        sl = slice(a, b)
        command = SimpleNamespace(t_ns=t[sl], p=p[sl], q=w[sl])
        joints = SimpleNamespace(t_ns=t[sl], q=q[sl], dq=0 * q[sl])
        writer.add(command, joints, 0 * q[sl])
    writer.finish()
    return f.getvalue()


def test_tf_of_random_configurations_is_pinocchios_forward_kinematics(tmp_path: Path) -> None:
    """Random joint positions over the whole range, cut into pieces anywhere: /tf is the forward
    kinematics of the sample it is stamped with, at 100 Hz, whatever the pieces."""
    robot = load_robot("panda")
    rng = np.random.default_rng(7)
    n = 2500  # 2.5 s at 1 kHz, starting off the 10 ms grid
    t = 3_000_000_000 + 4_000_000 + np.arange(n, dtype=np.int64) * 1_000_000
    q = rng.uniform(robot.limits.q_min, robot.limits.q_max, size=(n, 7))
    one = _write(robot, t, q, [])
    path = tmp_path / "fox.mcap"
    path.write_bytes(_write(robot, t, q, sorted(rng.choice(np.arange(1, n), 9, replace=False).tolist())))
    by_topic, _, _ = _decoded(path)
    tmp_one = tmp_path / "one.mcap"
    tmp_one.write_bytes(one)
    one_topic, _, _ = _decoded(tmp_one)
    for topic in TOPICS.values():
        assert [m[0] for m in by_topic.get(topic, [])] == [m[0] for m in one_topic.get(topic, [])], topic
    tf = by_topic["/tf"]
    stamps = np.array([s for s, _ in tf])
    # The first sample of each 10 ms: 3.004 s, then 3.010, 3.020, ...
    period = round(1e9 / TF_RATE_HZ)
    expected = t[np.flatnonzero(np.diff(t // period, prepend=-1) > 0)]
    np.testing.assert_array_equal(stamps, expected)
    assert len(by_topic["/joint_states"]) == n and len(by_topic["/mirrorkit/pose"]) == n
    ((_, static),) = by_topic["/tf_static"]
    q_at = dict(zip(t.tolist(), q, strict=True))
    picks = rng.choice(len(tf), 12, replace=False)
    assert _check_tf_against_pinocchio(tf, static, q_at, picks) == 12 * 13  # every link of the URDF


def test_verify_limits_writes_one_file_foxglove_shows(tmp_path: Path) -> None:
    """A real run (the VICON fixture): every topic, decoded by both readers; the joint states are
    those of ``--joints-out``; /tf is Pinocchio's forward kinematics of them."""
    out, joints = tmp_path / "fox.mcap", tmp_path / "joints.csv"
    args = ["verify-limits", str(FIXTURES / "hand_nexus.csv"), "--subject", "Hand"]
    args += ["--config", str(FIXTURES / "demo.toml"), "--max-duration", "2", "--no-advice", "--quiet"]
    result = CliRunner().invoke(cli, [*args, "--foxglove", str(out), "--joints-out", str(joints)])
    assert result.exit_code == 0, result.stderr
    by_topic, summary, header = _decoded(out)
    assert header.profile == "ros2"
    channels = {c.topic: c for c in summary.channels.values()}
    schemas = {c.topic: summary.schemas[c.schema_id] for c in channels.values()}
    assert {topic: s.name for topic, s in schemas.items()} == {
        "/robot_description": "std_msgs/msg/String",
        "/tf_static": "tf2_msgs/msg/TFMessage",
        "/tf": "tf2_msgs/msg/TFMessage",
        "/joint_states": "sensor_msgs/msg/JointState",
        "/mirrorkit/pose": "geometry_msgs/msg/PoseStamped",
        "/mirrorkit/input": "geometry_msgs/msg/PoseStamped",
    }
    assert all(
        s.encoding == "ros2msg" and c.message_encoding == "cdr"
        for c, s in zip(channels.values(), schemas.values(), strict=True)
    )
    for latched in ("/robot_description", "/tf_static"):
        assert "durability: 1" in channels[latched].metadata["offered_qos_profiles"]
    ((t_description, description),) = by_topic["/robot_description"]
    robot = load_robot("panda")
    assert description.data == robot.urdf_path.read_text()
    # The joint states: every sample of --joints-out, the same numbers.
    table = np.loadtxt(joints, delimiter=",", skiprows=1)
    states = by_topic["/joint_states"]
    assert [s for s, _ in states] == table[:, 0].astype(np.int64).tolist()
    assert all(list(m.name) == list(robot.joint_names) for _, m in states)
    positions = np.array([m.position for _, m in states])
    np.testing.assert_allclose(positions, table[:, 1:8], rtol=1e-11, atol=1e-12)
    # The command and the input, in the root link's frame; the latched messages come first.
    command, hand = by_topic["/mirrorkit/pose"], by_topic["/mirrorkit/input"]
    assert len(command) == len(states) and len(hand) > 100
    assert {m.header.frame_id for _, m in [*command, *hand]} == {"panda_link0"}
    assert t_description == min(command[0][0], hand[0][0]) == by_topic["/tf_static"][0][0]
    # rosbags reads the same file: the same topics, types and messages.
    with AnyReader([out]) as reader:
        counts = {c.topic: (c.msgtype, c.msgcount) for c in reader.connections}
        assert counts == {t: (schemas[t].name, len(by_topic[t])) for t in by_topic}
        tf_raw = [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages() if c.topic == "/tf"]
    tf = by_topic["/tf"]
    assert len(tf_raw) == len(tf) and len(tf) == pytest.approx(len(states) / 10, abs=2)
    for a, (_, b) in zip(tf_raw[::17], tf[::17], strict=False):
        assert [x.child_frame_id for x in a.transforms] == [x.child_frame_id for x in b.transforms]
        assert [x.transform.rotation.w for x in a.transforms] == [
            x.transform.rotation.w for x in b.transforms
        ]
    q_at = dict(zip([s for s, _ in states], positions, strict=True))
    picks = np.random.default_rng(3).choice(len(tf), 10, replace=False)
    assert _check_tf_against_pinocchio(tf, by_topic["/tf_static"][0][1], q_at, picks) == 10 * 13


def test_foxglove_needs_an_mcap_and_keeps_an_existing_file(tmp_path: Path) -> None:
    args = ["verify-limits", str(FIXTURES / "hand_nexus.csv"), "--subject", "Hand", "--quiet"]
    result = CliRunner().invoke(cli, [*args, "--foxglove", str(tmp_path / "fox.bag")])
    assert result.exit_code == 2 and "unknown suffix .bag; use OUT.mcap" in result.stderr
    result = CliRunner().invoke(
        cli, [*args, str(FIXTURES / "hand_tracker.csv"), "--foxglove", str(tmp_path / "f.mcap")]
    )
    assert result.exit_code == 2 and "--foxglove name one file" in result.stderr
    out = tmp_path / "fox.mcap"
    out.write_bytes(b"keep")
    result = CliRunner().invoke(cli, [*args, "--max-duration", "0.5", "--foxglove", str(out)])
    assert result.exit_code == 3 and "output exists" in result.stderr
    assert out.read_bytes() == b"keep"


def test_a_kinova_run_with_continuous_joints_shows_in_foxglove(tmp_path: Path) -> None:
    """example-robot-data's Kinova (three continuous joints, refused before): verify-limits runs on
    it, and the /tf of its file is Pinocchio's forward kinematics of its own (cos, sin) model at the
    joint states' angles."""
    from mirrorkit.robot.files import example_robot_data_file

    urdf = example_robot_data_file("robots/kinova_description/robots/kinova.urdf")
    out, report = tmp_path / "k.mcap", tmp_path / "k.json"
    args = ["verify-limits", str(FIXTURES / "hand_nexus.csv"), "--subject", "Hand", "--robot", str(urdf)]
    args += ["--ee-frame", "j2s6s200_end_effector", "--max-duration", "1", "--no-advice", "--quiet"]
    result = CliRunner().invoke(cli, [*args, "--foxglove", str(out), "--report", str(report)])
    assert result.exit_code in (0, 1), result.stderr
    import json

    robot_json = json.loads(report.read_text())["robot"]
    assert robot_json["continuous_joints"] == ["j2s6s200_joint_1", "j2s6s200_joint_4", "j2s6s200_joint_6"]
    by_topic, _, _ = _decoded(out)
    original = pin.buildModelFromUrdf(str(urdf))
    data = original.createData()
    states = {s: m for s, m in by_topic["/joint_states"]}
    static = by_topic["/tf_static"][0][1]
    root = by_topic["/mirrorkit/pose"][0][1].header.frame_id
    assert root == "base"
    for stamp, message in by_topic["/tf"][::7]:
        edges = [
            (t.header.frame_id, t.child_frame_id, t.transform)
            for t in [*static.transforms, *message.transforms]
        ]
        poses = {root: pin.SE3.Identity()}
        for _ in edges:
            for parent, child, tr in edges:
                if parent in poses and child not in poses:
                    xyzq = [tr.translation.x, tr.translation.y, tr.translation.z]
                    xyzq += [tr.rotation.x, tr.rotation.y, tr.rotation.z, tr.rotation.w]
                    poses[child] = poses[parent] * pin.XYZQUATToSE3(np.array(xyzq))
        q = pin.neutral(original)
        for name, angle in zip(states[stamp].name, states[stamp].position, strict=True):
            joint = original.joints[original.getJointId(name)]
            if joint.nq == 2:
                q[joint.idx_q : joint.idx_q + 2] = np.cos(angle), np.sin(angle)
            else:
                q[joint.idx_q] = angle
        pin.framesForwardKinematics(original, data, q)
        bodies = [(i, f) for i, f in enumerate(original.frames) if f.type == pin.FrameType.BODY]
        assert {f.name for _, f in bodies} <= set(poses)
        for i, frame in bodies:
            np.testing.assert_allclose(poses[frame.name].homogeneous, data.oMf[i].homogeneous, atol=1e-9)
