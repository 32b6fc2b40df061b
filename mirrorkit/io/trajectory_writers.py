"""The bytes of an up-sampled trajectory file (docs/formats.md), written chunk by chunk.

A writer is opened on a file with the number of samples to come, takes consecutive pieces of the
trajectory with :meth:`write`, and ends with :meth:`finish`, which is given the parameters and
statistics (known only once the whole log has run). The bytes depend on the samples only, never on
how they were cut into pieces, so writing a log in chunks gives the same file as in one piece.

- CSV: header ``t_ns,x,y,z,qw,qx,qy,qz,vx,vy,vz,wx,wy,wz``, rows printed by
  :func:`mirrorkit.io.csv_format.csv_rows` (``%.12g``, t_ns exact).
- NPZ: what ``numpy.savez`` writes (stored members ``t_ns, p, q, v, w, meta``), laid out in
  advance from the number of samples so that each piece goes straight to its place in every
  member; ZIP64 records, the CRCs filled in at the end, a fixed member time (1980-01-01) so that
  the same input gives the same bytes.
- MCAP: ROS 2 ``geometry_msgs/msg/PoseStamped`` (CDR) on ``/mirrorkit/pose``, serialised in bulk
  (:mod:`mirrorkit.io.mcap_write`); the parameters as the metadata ``mirrorkit``.
"""

from __future__ import annotations

import io
import json
import struct
import zlib
from typing import Any, BinaryIO, Protocol

import numpy as np
import numpy.typing as npt

from mirrorkit.io.csv_format import CsvTable
from mirrorkit.io.mcap_write import HEADER_DEFINITIONS, FixedSizeMcapWriter, check_ros_time

CSV_HEADER = "t_ns,x,y,z,qw,qx,qy,qz,vx,vy,vz,wx,wy,wz"
MCAP_TOPIC = "/mirrorkit/pose"
MCAP_FRAME = "base"

_POSE_STAMPED_SCHEMA = (
    "std_msgs/Header header\ngeometry_msgs/Pose pose\n"
    + HEADER_DEFINITIONS
    + """================================================================================
MSG: geometry_msgs/Pose
Point position
Quaternion orientation
================================================================================
MSG: geometry_msgs/Point
float64 x
float64 y
float64 z
================================================================================
MSG: geometry_msgs/Quaternion
float64 x
float64 y
float64 z
float64 w
"""
)


class TrajectoryLike(Protocol):
    """What the writers need of an up-sampled trajectory.

    See :class:`mirrorkit.upsampling.trajectory.Trajectory`.
    """

    @property
    def t_ns(self) -> npt.NDArray[np.int64]: ...
    @property
    def p(self) -> npt.NDArray[np.float64]: ...
    @property
    def q(self) -> npt.NDArray[np.float64]: ...
    @property
    def v(self) -> npt.NDArray[np.float64]: ...
    @property
    def w(self) -> npt.NDArray[np.float64]: ...


class TrajectoryWriter(Protocol):
    """A trajectory file being written: :meth:`write` the pieces in order, then :meth:`finish`."""

    def write(self, piece: TrajectoryLike) -> None: ...
    def finish(self, meta: dict[str, Any]) -> None: ...


def open_writer(suffix: str, f: BinaryIO, samples: int) -> TrajectoryWriter:
    """The writer for a ``.csv``, ``.npz`` or ``.mcap`` file open for binary writing at offset 0.

    Args:
        samples: How many samples the pieces will hold in all.

    Raises:
        KeyError: another suffix.
    """
    writers: dict[str, type[CsvWriter] | type[NpzWriter] | type[McapWriter]] = {
        ".csv": CsvWriter,
        ".npz": NpzWriter,
        ".mcap": McapWriter,
    }
    return writers[suffix](f, samples)


class _Counted:
    """Counts the samples written and checks the total at the end."""

    def __init__(self, samples: int) -> None:
        self.samples = samples
        self.written = 0

    def _take(self, piece: TrajectoryLike) -> int:
        n = int(piece.t_ns.shape[0])
        if self.written + n > self.samples:
            raise ValueError(f"more than the {self.samples} samples announced")
        self.written += n
        return n

    def _check_complete(self) -> None:
        if self.written != self.samples:
            raise ValueError(f"{self.written} samples written, {self.samples} announced")


class CsvWriter(_Counted):
    """The trajectory CSV (:class:`mirrorkit.io.csv_format.CsvTable`)."""

    def __init__(self, f: BinaryIO, samples: int) -> None:
        super().__init__(samples)
        self._table = CsvTable(f, CSV_HEADER)

    def write(self, piece: TrajectoryLike) -> None:
        if self._take(piece):
            self._table.write(piece.t_ns, piece.p, piece.q, piece.v, piece.w)

    def finish(self, meta: dict[str, Any]) -> None:
        self._check_complete()


# ZIP records (APPNOTE.TXT 4.3): local file header, ZIP64 extra field, central directory header,
# ZIP64 end of central directory record and locator, end of central directory record.
_LOCAL = struct.Struct("<IHHHHHIIIHH")
_LOCAL_EXTRA = struct.Struct("<HHQQ")
_CENTRAL = struct.Struct("<IHHHHHHIIIHHHHHII")
_CENTRAL_EXTRA = struct.Struct("<HHQQQ")
_END64 = struct.Struct("<IQHHIIQQQQ")
_LOCATOR64 = struct.Struct("<IIQI")
_END = struct.Struct("<IHHHHIIH")
_ZIP64_VERSION = 45
_DOS_DATE = (0 << 9) | (1 << 5) | 1  # 1980-01-01, 00:00:00
_FFFF32 = 0xFFFFFFFF
_CRC_AT = 14  # offset of the CRC-32 in a local file header


class _Member:
    """One stored ZIP member at a fixed offset: its header, then its bytes."""

    def __init__(self, name: str, offset: int, size: int) -> None:
        self.name = name.encode()
        self.offset = offset
        self.size = size
        self.crc = 0
        self.data_at = offset + _LOCAL.size + len(self.name) + _LOCAL_EXTRA.size

    def local_header(self) -> bytes:
        return (
            _LOCAL.pack(
                0x04034B50, _ZIP64_VERSION, 0, 0, 0, _DOS_DATE, self.crc, _FFFF32, _FFFF32, len(self.name),
                _LOCAL_EXTRA.size,
            )
            + self.name
            + _LOCAL_EXTRA.pack(1, 16, self.size, self.size)
        )  # fmt: skip

    def central_header(self) -> bytes:
        return (
            _CENTRAL.pack(
                0x02014B50, _ZIP64_VERSION, _ZIP64_VERSION, 0, 0, 0, _DOS_DATE, self.crc, _FFFF32, _FFFF32,
                len(self.name), _CENTRAL_EXTRA.size, 0, 0, 0, 0o600 << 16, _FFFF32,
            )
            + self.name
            + _CENTRAL_EXTRA.pack(1, 24, self.size, self.size, self.offset)
        )  # fmt: skip

    @property
    def end(self) -> int:
        return self.data_at + self.size


def _npy_header(dtype: str, shape: tuple[int, ...]) -> bytes:
    """The .npy header ``numpy.save`` writes for an array of this dtype and shape (format 1.0)."""
    buf = io.BytesIO()
    np.lib.format.write_array_header_1_0(buf, {"descr": dtype, "fortran_order": False, "shape": shape})
    return buf.getvalue()


class NpzWriter(_Counted):
    """The NPZ file: each piece's rows go to their place in every member (seek and write)."""

    _ARRAYS = (
        ("t_ns", "<i8", ()),
        ("p", "<f8", (3,)),
        ("q", "<f8", (4,)),
        ("v", "<f8", (3,)),
        ("w", "<f8", (3,)),
    )

    def __init__(self, f: BinaryIO, samples: int) -> None:
        super().__init__(samples)
        self._f = f
        self._members: list[_Member] = []
        self._rows_at: list[int] = []  # where each member's array data starts
        offset = 0
        for name, dtype, width in self._ARRAYS:
            header = _npy_header(dtype, (samples, *width))
            itemsize = 8 * (width[0] if width else 1)
            member = _Member(f"{name}.npy", offset, len(header) + samples * itemsize)
            member.crc = zlib.crc32(header)
            f.seek(member.data_at)
            f.write(header)
            self._members.append(member)
            self._rows_at.append(member.data_at + len(header))
            offset = member.end

    def write(self, piece: TrajectoryLike) -> None:
        start = self.written
        if not self._take(piece):
            return
        for member, rows_at, array in zip(
            self._members, self._rows_at, (piece.t_ns, piece.p, piece.q, piece.v, piece.w), strict=True
        ):
            data = np.ascontiguousarray(array, dtype="<i8" if array.dtype.kind == "i" else "<f8").tobytes()
            self._f.seek(rows_at + start * (len(data) // piece.t_ns.shape[0]))
            self._f.write(data)
            member.crc = zlib.crc32(data, member.crc)

    def finish(self, meta: dict[str, Any]) -> None:
        self._check_complete()
        buf = io.BytesIO()
        np.lib.format.write_array(buf, np.array(json.dumps(meta, sort_keys=True)), allow_pickle=False)
        meta_bytes = buf.getvalue()
        last = _Member("meta.npy", self._members[-1].end, len(meta_bytes))
        last.crc = zlib.crc32(meta_bytes)
        members = [*self._members, last]
        f = self._f
        f.seek(last.data_at)
        f.write(meta_bytes)
        for member in members:
            f.seek(member.offset)
            f.write(member.local_header())
        f.seek(last.end)
        central = b"".join(m.central_header() for m in members)
        end64_at = last.end + len(central)
        n = len(members)
        f.write(central)
        f.write(_END64.pack(0x06064B50, _END64.size - 12, _ZIP64_VERSION, _ZIP64_VERSION, 0, 0, n, n,
                            len(central), last.end))  # fmt: skip
        f.write(_LOCATOR64.pack(0x07064B50, 0, end64_at, 1))
        f.write(_END.pack(0x06054B50, 0, 0, n, n, len(central), _FFFF32, 0))


def pose_stamped_cdr(
    t_ns: npt.NDArray[np.int64],
    p: npt.NDArray[np.float64],
    q_wxyz: npt.NDArray[np.float64],
    frame_id: str = MCAP_FRAME,
) -> npt.NDArray[np.uint8]:
    """Serialise poses as ROS 2 ``geometry_msgs/msg/PoseStamped`` CDR payloads, all at once.

    Layout (little-endian CDR, offsets from the end of the 4-byte encapsulation header): sec int32
    at 0, nanosec uint32 at 4, frame_id length (with NUL) uint32 at 8, the bytes, padding to 8,
    then position x, y, z and orientation x, y, z, w as float64.

    Returns:
        (N, size) uint8, one row per message.
    """
    name = frame_id.encode() + b"\x00"
    doubles_at = -(-(12 + len(name)) // 8) * 8
    layout = np.dtype(
        {
            "names": ["encapsulation", "sec", "nanosec", "name_length", "name", "pose"],
            "formats": ["<u4", "<i4", "<u4", "<u4", f"S{len(name)}", ("<f8", (7,))],
            "offsets": [0, 4, 8, 12, 16, 4 + doubles_at],
            "itemsize": 4 + doubles_at + 56,
        }
    )
    n = t_ns.shape[0]
    buf = np.zeros(n, dtype=layout)
    buf["encapsulation"] = 0x100  # CDR little-endian: bytes 00 01 00 00
    sec = t_ns // 1_000_000_000
    buf["sec"] = sec
    buf["nanosec"] = t_ns - sec * 1_000_000_000
    buf["name_length"] = len(name)
    buf["name"] = name
    pose = buf["pose"]
    pose[:, :3] = p
    pose[:, 3:6] = q_wxyz[:, 1:]
    pose[:, 6] = q_wxyz[:, 0]
    return buf.view(np.uint8).reshape(n, layout.itemsize)


class McapWriter(_Counted):
    """The MCAP file of PoseStamped messages, one per sample."""

    def __init__(self, f: BinaryIO, samples: int) -> None:
        super().__init__(samples)
        size = pose_stamped_cdr(np.zeros(1, np.int64), np.zeros((1, 3)), np.zeros((1, 4))).shape[1]
        self._mcap = FixedSizeMcapWriter(
            f,
            schema_name="geometry_msgs/msg/PoseStamped",
            schema_encoding="ros2msg",
            schema_data=_POSE_STAMPED_SCHEMA.encode(),
            topic=MCAP_TOPIC,
            message_encoding="cdr",
            message_size=size,
        )

    def write(self, piece: TrajectoryLike) -> None:
        if self._take(piece):
            check_ros_time(piece.t_ns)
            self._mcap.add(piece.t_ns, pose_stamped_cdr(piece.t_ns, piece.p, piece.q))

    def finish(self, meta: dict[str, Any]) -> None:
        self._check_complete()
        self._mcap.add_metadata("mirrorkit", {"parameters": json.dumps(meta, sort_keys=True)})
        self._mcap.finish()
