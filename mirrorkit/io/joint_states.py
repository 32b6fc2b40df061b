"""The joint trajectory as ROS 2 ``sensor_msgs/msg/JointState`` on ``/joint_states`` in an MCAP file.

``verify-limits --joints-out OUT.mcap`` writes it, so that Foxglove, RViz (through ``ros2 bag play``)
and rerun replay the arm beside the command (``/mirrorkit/pose``). One message per command sample:
``header.stamp`` the sample time, ``name`` the joint names of the URDF, ``position`` [rad],
``velocity`` [rad/s] and ``effort`` [N·m] (the inverse-dynamics torques).

The names are the same in every message, so every message has the same layout: it is worked out
once, and the numbers of all messages are written into one array with numpy.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence
from pathlib import Path
from typing import BinaryIO

import numpy as np
import numpy.typing as npt

from mirrorkit.core.errors import OutputError
from mirrorkit.io.mcap_write import HEADER_DEFINITIONS, FixedSizeMcapWriter, check_ros_time
from mirrorkit.io.outputs import atomic_output

TOPIC = "/joint_states"
SCHEMA_NAME = "sensor_msgs/msg/JointState"
SCHEMA = (
    "std_msgs/Header header\nstring[] name\nfloat64[] position\nfloat64[] velocity\nfloat64[] effort\n"
    + HEADER_DEFINITIONS
)


def _align(n: int, size: int) -> int:
    return -(-n // size) * size


def joint_state_cdr(
    t_ns: npt.NDArray[np.int64],
    names: Sequence[str],
    q: npt.NDArray[np.float64],
    dq: npt.NDArray[np.float64],
    tau: npt.NDArray[np.float64],
    frame_id: str = "",
) -> npt.NDArray[np.uint8]:
    """Serialise joint states as little-endian CDR payloads, all at once.

    Layout (offsets from the end of the 4-byte encapsulation header, each field aligned to its
    size): sec int32, nanosec uint32, frame_id (uint32 length with the NUL, bytes), name (uint32
    count, then each string), then position, velocity and effort, each a uint32 count followed by
    the float64 values aligned to 8.

    Args:
        t_ns: Sample times, (M,) int64 [ns].
        names: The n joint names.
        q, dq, tau: Positions [rad], velocities [rad/s] and torques [N·m], (M, n).
        frame_id: ``header.frame_id`` (empty for joint states, as robot_state_publisher expects).

    Returns:
        (M, size) uint8, one row per message.
    """
    n = len(names)
    m = t_ns.shape[0]
    for label, a in (("q", q), ("dq", dq), ("tau", tau)):
        if a.shape != (m, n):
            raise ValueError(f"{label} has shape {a.shape}, expected ({m}, {n})")
    head = bytearray(8)  # sec, nanosec: filled per message below
    frame = frame_id.encode() + b"\x00"
    head += struct.pack("<I", len(frame)) + frame
    head += b"\x00" * (_align(len(head), 4) - len(head)) + struct.pack("<I", n)
    for name in names:
        text = name.encode() + b"\x00"
        head += b"\x00" * (_align(len(head), 4) - len(head)) + struct.pack("<I", len(text)) + text
    starts = []
    for _ in range(3):
        head += b"\x00" * (_align(len(head), 4) - len(head)) + struct.pack("<I", n)
        head += b"\x00" * (_align(len(head), 8) - len(head))
        starts.append(len(head))
        head += bytes(8 * n)
    template = np.frombuffer(b"\x00\x01\x00\x00" + bytes(head), dtype=np.uint8)
    buf = np.tile(template, (m, 1))
    sec = t_ns // 1_000_000_000
    buf[:, 4:8] = sec.astype("<i4").view(np.uint8).reshape(m, 4)
    buf[:, 8:12] = (t_ns - sec * 1_000_000_000).astype("<u4").view(np.uint8).reshape(m, 4)
    for start, values in zip(starts, (q, dq, tau), strict=True):
        at = 4 + start
        buf[:, at : at + 8 * n] = np.ascontiguousarray(values, dtype="<f8").view(np.uint8).reshape(m, 8 * n)
    return buf


class JointStatesWriter:
    """The MCAP file of joint states being written, piece by piece (:mod:`mirrorkit.io.mcap_write`:
    fixed chunks of messages, so the bytes do not depend on the pieces).

    Args:
        f: The open file (written from its start).
        names: The joint names.
    """

    def __init__(self, f: BinaryIO, names: Sequence[str]) -> None:
        self.names = tuple(names)
        n = len(self.names)
        size = joint_state_cdr(np.zeros(1, np.int64), self.names, *(np.zeros((1, n)),) * 3).shape[1]
        self._mcap = FixedSizeMcapWriter(
            f,
            schema_name=SCHEMA_NAME,
            schema_encoding="ros2msg",
            schema_data=SCHEMA.encode(),
            topic=TOPIC,
            message_encoding="cdr",
            message_size=size,
        )

    def write(
        self,
        t_ns: npt.NDArray[np.int64],
        q: npt.NDArray[np.float64],
        dq: npt.NDArray[np.float64],
        tau: npt.NDArray[np.float64],
    ) -> None:
        """The next samples (as :func:`joint_state_cdr`)."""
        if t_ns.shape[0]:
            check_ros_time(t_ns)
            self._mcap.add(t_ns, joint_state_cdr(t_ns, self.names, q, dq, tau))

    def finish(self) -> None:
        self._mcap.finish()


def write_joint_states(
    path: str | Path,
    t_ns: npt.NDArray[np.int64],
    names: Sequence[str],
    q: npt.NDArray[np.float64],
    dq: npt.NDArray[np.float64],
    tau: npt.NDArray[np.float64],
    *,
    force: bool = False,
    inputs: tuple[str | Path, ...] = (),
) -> None:
    """Write joint states to an MCAP file (ROS 2 profile), atomically.

    Args:
        path: The ``.mcap`` file.
        t_ns, names, q, dq, tau: As :func:`joint_state_cdr`.
        force: Overwrite an existing file.
        inputs: Files that must not be overwritten.

    Raises:
        OutputError: the file exists (without ``force``), is an input, or its folder is missing.
    """
    if t_ns.ndim != 1 or t_ns.shape[0] == 0:
        raise OutputError("no joint states to write", path=path, hint="the command has no samples")
    with atomic_output(path, force=force, inputs=inputs) as tmp, tmp.open("wb") as f:
        writer = JointStatesWriter(f, names)
        writer.write(t_ns, q, dq, tau)
        writer.finish()
