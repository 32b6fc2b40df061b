"""``verify-limits --foxglove OUT.mcap``: one MCAP file that Foxglove's 3D panel shows as it is.

ROS 2 messages (CDR, ``ros2msg`` schemas, profile ``ros2``), written with the mcap library's own
writer (zstd chunks, message and chunk indexes, statistics):

- ``/robot_description`` ``std_msgs/msg/String``: the URDF's text, one message at the start, its
  channel "latched" as rosbag2 marks it (``offered_qos_profiles``: durability transient local);
- ``/tf_static`` ``tf2_msgs/msg/TFMessage``: the transforms of the joints that do not move (fixed,
  or locked at home), one message at the start, latched too;
- ``/tf`` ``tf2_msgs/msg/TFMessage``: the transform of each joint of the arm, parent link → child
  link, named as the URDF names the links (:func:`mirrorkit.robot.frames.link_frames`), from the joint
  positions of the command sample — the first sample in each 10 ms (:data:`TF_RATE_HZ`);
- ``/joint_states`` ``sensor_msgs/msg/JointState``: every command sample (:mod:`mirrorkit.io.joint_states`);
- ``/mirrorkit/pose`` ``geometry_msgs/msg/PoseStamped``: the command (the tool's target), every sample;
- ``/mirrorkit/input`` ``geometry_msgs/msg/PoseStamped``: the hand's input as the up-sampler took
  it (retargeted into the base frame), its valid samples; absent when the input was a command.

Poses are in the URDF's root link's frame. The file is written piece by piece as the command comes
(:class:`FoxgloveWriter` is a :class:`mirrorkit.pipeline.PieceSink`): the mcap writer holds one chunk
and the chunk index, so the memory is bounded whatever the log's length.
"""

from __future__ import annotations

import contextlib
import struct
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, BinaryIO

import numpy as np
import numpy.typing as npt

from mirrorkit.io.joint_states import SCHEMA as JOINT_STATE_SCHEMA
from mirrorkit.io.joint_states import joint_state_cdr
from mirrorkit.io.mcap_write import check_ros_time
from mirrorkit.io.trajectory_writers import _POSE_STAMPED_SCHEMA, MCAP_TOPIC, pose_stamped_cdr
from mirrorkit.robot.urdf import read_robot_xml

if TYPE_CHECKING:
    from mirrorkit.core.stream import PoseStream
    from mirrorkit.io.outputs import Outputs
    from mirrorkit.io.trajectory_writers import TrajectoryLike
    from mirrorkit.robot.frames import LinkFrames
    from mirrorkit.robot.model import Robot

#: The rate of ``/tf`` [Hz]. A TFMessage of the Panda's 7 moving joints is 684 bytes, twice a
#: JointState (356): at the command's 1 kHz ``/tf`` would more than double the file for motion a
#: 60 Hz viewer does not show (Foxglove draws the latest transform at or before its time, here at
#: most 10 ms old). ``/joint_states`` keeps every sample, for the plots.
TF_RATE_HZ = 100.0

TOPICS = {
    "description": "/robot_description",
    "tf_static": "/tf_static",
    "tf": "/tf",
    "joints": "/joint_states",
    "command": MCAP_TOPIC,
    "input": "/mirrorkit/input",
}


def tf_schema() -> str:
    """The ``ros2msg`` definition of ``tf2_msgs/msg/TFMessage`` with its dependencies, as rosbags'
    typestore (ROS 2 Humble) generates it."""
    from rosbags.typesys import Stores, get_typestore  # rosbags (~15 ms): only a --foxglove file

    text, _ = get_typestore(Stores.ROS2_HUMBLE).generate_msgdef("tf2_msgs/msg/TFMessage", ros_version=2)
    return str(text)


#: rosbag2's QoS of a latched topic (durability 1: transient local), as ``ros2 bag record`` stores
#: it in the channel's metadata: a player offers the message to whoever subscribes later.
LATCHED_QOS = """- history: 3
  depth: 0
  reliability: 1
  durability: 1
  deadline:
    sec: 2147483647
    nsec: 4294967295
  lifespan:
    sec: 2147483647
    nsec: 4294967295
  liveliness: 1
  liveliness_lease_duration:
    sec: 2147483647
    nsec: 4294967295
  avoid_ros_namespace_conventions: false
"""

#: Samples serialised at a time (bounds the payload arrays of a large piece).
_BLOCK = 8192


def _pad(buf: bytearray, size: int) -> None:
    buf += b"\x00" * (-len(buf) % size)


def _cdr_string(buf: bytearray, text: str) -> None:
    _pad(buf, 4)
    data = text.encode() + b"\x00"
    buf += struct.pack("<I", len(data)) + data


def string_cdr(text: str) -> bytes:
    """A ``std_msgs/msg/String`` CDR payload."""
    buf = bytearray()
    _cdr_string(buf, text)
    return b"\x00\x01\x00\x00" + bytes(buf)


def tf_message_cdr(
    t_ns: npt.NDArray[np.int64],
    parents: Sequence[str],
    children: Sequence[str],
    p: npt.NDArray[np.float64],
    q_wxyz: npt.NDArray[np.float64],
) -> npt.NDArray[np.uint8]:
    """Serialise ``tf2_msgs/msg/TFMessage`` CDR payloads, all at once.

    Every message holds the same k transforms (``parents[i]`` → ``children[i]``), so the layout is
    worked out once: the count, then per transform (each field aligned to its size, from the end of
    the 4-byte encapsulation header) sec int32, nanosec uint32, frame_id and child_frame_id (uint32
    length with the NUL, bytes), translation x, y, z and rotation x, y, z, w as float64.

    Args:
        t_ns: Stamps, (M,) [ns].
        parents, children: The k frame ids.
        p: Translations (M, k, 3) [m].
        q_wxyz: Rotations (M, k, 4) (w, x, y, z).

    Returns:
        (M, size) uint8, one row per message.
    """
    m, k = t_ns.shape[0], len(parents)
    if len(children) != k or p.shape != (m, k, 3) or q_wxyz.shape != (m, k, 4):
        raise ValueError(f"p {p.shape} and q {q_wxyz.shape} do not fit {m} messages of {k} transforms")
    head = bytearray(struct.pack("<I", k))
    stamps, doubles = [], []
    for parent, child in zip(parents, children, strict=True):
        _pad(head, 4)
        stamps.append(len(head))
        head += bytes(8)
        _cdr_string(head, parent)
        _cdr_string(head, child)
        _pad(head, 8)
        doubles.append(len(head))
        head += bytes(56)
    buf = np.tile(np.frombuffer(b"\x00\x01\x00\x00" + bytes(head), dtype=np.uint8), (m, 1))
    sec = t_ns // 1_000_000_000
    sec_bytes = sec.astype("<i4").view(np.uint8).reshape(m, 4)
    nsec_bytes = (t_ns - sec * 1_000_000_000).astype("<u4").view(np.uint8).reshape(m, 4)
    values = np.concatenate([p, q_wxyz[..., 1:], q_wxyz[..., :1]], axis=-1).astype("<f8")
    for i, (at, d) in enumerate(zip(stamps, doubles, strict=True)):
        buf[:, 4 + at : 8 + at] = sec_bytes
        buf[:, 8 + at : 12 + at] = nsec_bytes
        buf[:, 4 + d : 4 + d + 56] = np.ascontiguousarray(values[:, i]).view(np.uint8).reshape(m, 56)
    return buf


class FoxgloveWriter:
    """The MCAP file for Foxglove being written: :meth:`open` (or :meth:`start`), :meth:`add` the
    pieces of the command in order, then :meth:`finish`.

    Args:
        f: The open file (written from its start).
    """

    def __init__(self, f: BinaryIO) -> None:
        from mcap.writer import CompressionType, Writer  # mcap: only a --foxglove file

        self._mcap = Writer(f, compression=CompressionType.ZSTD)
        self._channels: dict[str, int] = {}
        self._frames: LinkFrames | None = None
        self._root = ""
        self._static_at: int | None = None
        self._description = ""
        self._tf_bin: int | None = None
        self._joint_names: tuple[str, ...] = ()

    def _channel(self, role: str, name: str, schema: str, latched: bool = False) -> None:
        schema_id = self._mcap.register_schema(name, "ros2msg", schema.encode())
        metadata = {"offered_qos_profiles": LATCHED_QOS} if latched else {}
        self._channels[role] = self._mcap.register_channel(TOPICS[role], "cdr", schema_id, metadata)

    def _messages(self, role: str, t_ns: npt.NDArray[np.int64], payloads: npt.NDArray[np.uint8]) -> None:
        channel = self._channels[role]
        add = self._mcap.add_message
        for t, row in zip(t_ns.tolist(), payloads, strict=True):
            add(channel, t, row.tobytes(), t)

    def start(self, inspection: Any, robot: Robot, fitted: Any) -> None:
        """:meth:`open` for a log fitted to the arm (:class:`mirrorkit.pipeline.PieceSink`)."""
        self.open(robot, fitted.targets)

    def open(self, robot: Robot, targets: PoseStream | None) -> None:
        """Start the file: its channels, and the hand's input.

        Args:
            robot: The arm (its URDF, its link frames).
            targets: The retargeted tracker samples (base frame); None when the input was the command.

        Raises:
            OutputError: an input time outside 0 .. 2^31 s.
        """
        from mirrorkit.robot.frames import link_frames  # pinocchio (~0.3 s): not with the batch's import

        self._frames = link_frames(robot)
        self._root = self._frames.root
        self._joint_names = robot.joint_names
        self._description = read_robot_xml(robot.urdf_path, "URDF").text
        self._mcap.start(profile="ros2", library="mirrorkit")
        self._channel("description", "std_msgs/msg/String", "string data\n", latched=True)
        tf = tf_schema()
        self._channel("tf_static", "tf2_msgs/msg/TFMessage", tf, latched=True)
        self._channel("tf", "tf2_msgs/msg/TFMessage", tf)
        self._channel("joints", "sensor_msgs/msg/JointState", JOINT_STATE_SCHEMA)
        self._channel("command", "geometry_msgs/msg/PoseStamped", _POSE_STAMPED_SCHEMA)
        if targets is None:
            return
        self._channel("input", "geometry_msgs/msg/PoseStamped", _POSE_STAMPED_SCHEMA)
        keep = np.flatnonzero(targets.valid)
        if keep.size:
            self._static_at = int(targets.t_ns[keep[0]])
        for a in range(0, keep.size, _BLOCK):
            at = keep[a : a + _BLOCK]
            t = targets.t_ns[at]
            check_ros_time(t)
            self._messages("input", t, pose_stamped_cdr(t, targets.p[at], targets.q[at], self._root))

    def add(self, command: TrajectoryLike, joints: Any, tau: npt.NDArray[np.float64]) -> None:
        """The next piece of the command, its joint motion (``t_ns``, ``q``, ``dq``) and torques
        (M, n) [N·m] (:class:`mirrorkit.pipeline.PieceSink`).

        Raises:
            OutputError: a time outside 0 .. 2^31 s.
        """
        assert self._frames is not None, "open the writer first"
        for a in range(0, int(command.t_ns.shape[0]), _BLOCK):
            sl = slice(a, a + _BLOCK)
            t = joints.t_ns[sl]
            check_ros_time(t)
            if self._tf_bin is None:
                self._write_static(int(t[0]))
            self._messages("command", t, pose_stamped_cdr(t, command.p[sl], command.q[sl], self._root))
            self._messages(
                "joints", t, joint_state_cdr(t, self._joint_names, joints.q[sl], joints.dq[sl], tau[sl])
            )
            self._write_tf(t, joints.q[sl])

    def _write_static(self, t0_ns: int) -> None:
        """/robot_description and /tf_static, at the first sample of the input or the command."""
        assert self._frames is not None
        t = np.array([min(t0_ns, self._static_at if self._static_at is not None else t0_ns)], np.int64)
        self._messages("description", t, np.frombuffer(string_cdr(self._description), np.uint8)[None, :])
        static = self._frames.static
        if static:
            p = np.array([[s[2] for s in static]])
            q = np.array([[s[3] for s in static]])
            parents, children = [s[0] for s in static], [s[1] for s in static]
            self._messages("tf_static", t, tf_message_cdr(t, parents, children, p, q))
        self._tf_bin = -1

    def _write_tf(self, t_ns: npt.NDArray[np.int64], q: npt.NDArray[np.float64]) -> None:
        """/tf at the first sample of each period of :data:`TF_RATE_HZ` (by time, so that the
        pieces do not matter)."""
        assert self._frames is not None and self._tf_bin is not None
        period_ns = round(1e9 / TF_RATE_HZ)
        bins = t_ns // period_ns
        first = np.flatnonzero(np.diff(bins, prepend=self._tf_bin) > 0)
        self._tf_bin = int(bins[-1])
        if first.size:
            p, w = self._frames.moving(q[first])
            frames = self._frames
            self._messages(
                "tf", t_ns[first], tf_message_cdr(t_ns[first], frames.parents, frames.children, p, w)
            )

    def finish(self) -> None:
        """Write the summary (indexes, statistics) and end the file."""
        self._mcap.finish()


@contextlib.contextmanager
def open_foxglove(path: str | Path, outputs: Outputs) -> Iterator[FoxgloveWriter]:
    """Write the Foxglove file ``path`` (added to the run's ``outputs``, with which it appears):
    :meth:`FoxgloveWriter.open` and :meth:`FoxgloveWriter.add` inside the block, which finishes it.

    Raises:
        OutputError: as :class:`mirrorkit.io.outputs.Outputs`, or a time an MCAP of ROS 2 messages
            cannot hold.
    """
    with outputs.writing(path) as tmp, tmp.open("wb") as f:
        writer = FoxgloveWriter(f)
        yield writer
        writer.finish()
