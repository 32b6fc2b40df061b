"""Pose-like messages of ROS bags and MCAP files → pose arrays, and the choice of one stream among them.

Shared by :mod:`mirrorkit.io.rosbag` and :mod:`mirrorkit.io.mcap`. Two decoders give the same
:class:`Poses`:

- :func:`decode_raw` parses the serialized bytes of all messages of a topic at once with numpy (ROS 1
  or little-endian CDR); it knows the fixed layouts of the supported types and raises
  :class:`LayoutError` for anything else,
- :func:`poses_from_objects` converts messages deserialized by a library (rosbags, mcap_ros2), one
  by one: the fallback, and the reference the fast path is tested against.

ROS stores quaternions as (x, y, z, w); :class:`Poses` holds mirrorkit's (w, x, y, z).

A stream is a pose topic (one pose per message, named by its topic) or a TF pair (entries of a TF
topic with one parent and child frame, named ``parent->child``). Pairs on a ``tf_static`` topic are
listed and can be selected, but the automatic choice skips them when a moving stream exists: a
static transform (usually one sample) is never the hand.
"""

from __future__ import annotations

import copy
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt

from mirrorkit.core.errors import InputError
from mirrorkit.core.stream import (
    FloatArray,
    IntArray,
)

POSE_STAMPED = "geometry_msgs/msg/PoseStamped"
POSE_WITH_COVARIANCE_STAMPED = "geometry_msgs/msg/PoseWithCovarianceStamped"
TRANSFORM_STAMPED = "geometry_msgs/msg/TransformStamped"
ODOMETRY = "nav_msgs/msg/Odometry"
TF_MESSAGE = "tf2_msgs/msg/TFMessage"
#: ROS 1's pre-tf2 type: the same layout (``geometry_msgs/TransformStamped[] transforms``).
TF_MESSAGE_ROS1 = "tf/msg/tfMessage"

#: ROS message types read as one pose per message (the stream is the topic).
POSE_TYPES = (POSE_STAMPED, POSE_WITH_COVARIANCE_STAMPED, TRANSFORM_STAMPED, ODOMETRY)
#: ROS message types holding many transforms (the streams are their ``parent->child`` pairs).
TF_TYPES = (TF_MESSAGE, TF_MESSAGE_ROS1)
SUPPORTED_TYPES = POSE_TYPES + TF_TYPES

# Smallest serialized TransformStamped (empty frame names), to bound a corrupt TF array length [bytes].
_MIN_TRANSFORM_BYTES = 72


def normalize_type(msgtype: str) -> str:
    """``"geometry_msgs/PoseStamped"`` (ROS 1 style) → ``"geometry_msgs/msg/PoseStamped"``."""
    parts = msgtype.split("/")
    return f"{parts[0]}/msg/{parts[1]}" if len(parts) == 2 else msgtype


def ros_kind(msgtype: str) -> str | None:
    """``"pose"``, ``"tf"`` or None (not pose-like) for a ROS message type name."""
    name = normalize_type(msgtype)
    if name in POSE_TYPES:
        return "pose"
    if name in TF_TYPES:
        return "tf"
    return None


class LayoutError(ValueError):
    """The bytes do not have the standard layout of the type; the caller falls back to a library."""


#: A stamp's nanoseconds are below this (ROS 1 ``time``, ROS 2 ``builtin_interfaces/Time``).
NSEC_PER_SEC = 1_000_000_000


class StampError(ValueError):
    """A header stamp whose nanoseconds are not below a second: a corrupt stamp.

    Attributes:
        index: The message it is in.
        nsec: Its nanoseconds.
    """

    def __init__(self, index: int, nsec: int) -> None:
        super().__init__(f"header stamp nsec = {nsec:,} is not below {NSEC_PER_SEC:,}")
        self.index = index
        self.nsec = nsec


@dataclass(frozen=True)
class Topic:
    """A topic (channel) of a log, as listed by a reader.

    Attributes:
        name: Topic name as in the file.
        type: Message type or schema name, e.g. ``"geometry_msgs/msg/PoseStamped"``.
        count: Number of messages.
        kind: ``"pose"`` (one pose per message), ``"tf"`` (many ``parent->child`` transforms per
            message) or None when the reader cannot read poses from it.
        note: Why a topic with ``kind`` None is not read, for messages (e.g. an unsupported encoding).
    """

    name: str
    type: str
    count: int
    kind: str | None
    note: str = ""

    @property
    def static(self) -> bool:
        """True for a ``tf_static`` topic (latched transforms that never move)."""
        return self.name.rstrip("/").rsplit("/", 1)[-1] == "tf_static"


@dataclass(frozen=True)
class Poses:
    """Poses decoded from the messages of one topic, one row per pose (a TF message holds several).

    Attributes:
        msg_index: Index of the message (in topic order) each pose came from, shape (M,) int64.
        stamp_ns: Header stamp (``timestamp`` for Foxglove), shape (M,) int64 [ns]; 0 when unset.
        p: Positions, shape (M, 3) [m].
        q_wxyz: Quaternions (w, x, y, z), shape (M, 4), as in the file (not normalised).
        parent: Index into ``frames`` of each pose's ``header.frame_id``, shape (M,) int64.
        child: Index into ``frames`` of each pose's child frame, or -1 for types without one, (M,).
        frames: The frame names, in order of first appearance.
    """

    msg_index: IntArray
    stamp_ns: IntArray
    p: FloatArray
    q_wxyz: FloatArray
    parent: IntArray
    child: IntArray
    frames: tuple[str, ...]

    def __len__(self) -> int:
        return int(self.msg_index.shape[0])

    def take(self, index: npt.NDArray[Any]) -> Poses:
        """The rows at ``index`` (an index array or boolean mask), same frame table."""
        return Poses(
            self.msg_index[index],
            self.stamp_ns[index],
            self.p[index],
            self.q_wxyz[index],
            self.parent[index],
            self.child[index],
            self.frames,
        )

    @classmethod
    def from_rows(cls, rows: Sequence[tuple[int, int, str, str | None, Sequence[float]]]) -> Poses:
        """Build from rows ``(msg_index, stamp_ns, parent, child or None, (x, y, z, qw, qx, qy, qz))``."""
        frames: dict[str, int] = {}
        parent = [frames.setdefault(r[2], len(frames)) for r in rows]
        child = [-1 if r[3] is None else frames.setdefault(r[3], len(frames)) for r in rows]
        values = np.array([r[4] for r in rows], dtype=np.float64).reshape(-1, 7)
        return cls(
            msg_index=np.array([r[0] for r in rows], dtype=np.int64),
            stamp_ns=np.array([r[1] for r in rows], dtype=np.int64),
            p=np.ascontiguousarray(values[:, :3]),
            q_wxyz=np.ascontiguousarray(values[:, 3:]),
            parent=np.array(parent, dtype=np.int64),
            child=np.array(child, dtype=np.int64),
            frames=tuple(frames),
        )


class Decoded(NamedTuple):
    """All messages of one topic, decoded.

    Attributes:
        log_ns: Log (receive) time of each message, shape (N,) int64 [ns].
        poses: The poses in them.
    """

    log_ns: IntArray
    poses: Poses


class _Cursor:
    """Reads one field of every message at once: a byte position per message, moved together.

    ``cdr`` selects CDR (fields aligned to their size, counted from the byte after the 4-byte
    encapsulation header; strings carry a NUL) over ROS 1 (packed, strings without NUL).
    """

    def __init__(self, buf: bytes, start: IntArray, end: IntArray, cdr: bool) -> None:
        self.buf = buf
        self.cdr = cdr
        self.origin = start + 4 if cdr else start
        self.pos = self.origin.copy()
        self.end = end
        self.rows = np.arange(start.shape[0])  # the message each position reads

    def subset(self, index: IntArray) -> _Cursor:
        sub = copy.copy(self)
        sub.origin, sub.pos, sub.end = self.origin[index], self.pos[index], self.end[index]
        sub.rows = self.rows[index]
        return sub

    def _align(self, size: int) -> None:
        if self.cdr:
            self.pos = self.origin + (self.pos - self.origin + size - 1) // size * size

    def _claim(self, nbytes: IntArray | int) -> IntArray:
        at = self.pos
        self.pos = at + nbytes
        if np.any(self.pos > self.end):
            raise LayoutError("message shorter than the layout of its type")
        return at

    def _gather(self, at: IntArray, dtype: str, k: int) -> npt.NDArray[Any]:
        """``k`` consecutive values of ``dtype`` at byte offsets ``at``, shape (len(at), k)."""
        size = np.dtype(dtype).itemsize
        out = np.empty((at.shape[0], k), dtype=dtype)
        rem = at % size
        # One aligned view of the buffer per byte remainder: gather whole values, not bytes.
        groups = [int(rem[0])] if at.shape[0] and np.all(rem == rem[0]) else np.unique(rem).tolist()
        for r in groups:
            view = np.frombuffer(self.buf, dtype=dtype, offset=r, count=(len(self.buf) - r) // size)
            sel = slice(None) if len(groups) == 1 else rem == r
            out[sel] = view[((at[sel] - r) // size)[:, None] + np.arange(k)]
        return out

    def uint32(self) -> IntArray:
        self._align(4)
        return self._gather(self._claim(4), "<u4", 1)[:, 0].astype(np.int64)

    def int32(self) -> IntArray:
        self._align(4)
        return self._gather(self._claim(4), "<i4", 1)[:, 0].astype(np.int64)

    def float64(self, k: int) -> FloatArray:
        self._align(8)
        return self._gather(self._claim(8 * k), "<f8", k).astype(np.float64)

    def skip_float64(self, k: int) -> None:
        self._align(8)
        self._claim(8 * k)

    def string(self) -> tuple[IntArray, IntArray]:
        """Byte offsets and lengths of a string field (without the CDR NUL)."""
        n = self.uint32()
        if self.cdr and np.any(n < 1):
            raise LayoutError("CDR string without its terminating NUL")
        return self._claim(n), n - 1 if self.cdr else n

    def header(self) -> tuple[IntArray, tuple[IntArray, IntArray]]:
        """``std_msgs/Header``: stamps [ns] and the frame_id string."""
        if not self.cdr:
            self.uint32()  # seq, ROS 1 only
        sec = self.int32() if self.cdr else self.uint32()
        nsec = self.uint32()
        bad = np.flatnonzero(nsec >= NSEC_PER_SEC)
        if bad.size:
            raise StampError(int(self.rows[bad[0]]), int(nsec[bad[0]]))
        return sec * NSEC_PER_SEC + nsec, self.string()

    def finish(self) -> None:
        """Check that every message ended where its layout does (CDR may pad to 8 bytes)."""
        slack = self.end - self.pos
        if np.any(slack < 0) or np.any(slack >= (8 if self.cdr else 1)):
            raise LayoutError("message longer than the layout of its type")


def _intern(buf: bytes, start: IntArray, length: IntArray) -> tuple[IntArray, tuple[str, ...]]:
    """Index of each string ``buf[start:start+length]`` in the tuple of distinct ones (first-seen order)."""
    m = start.shape[0]
    if m == 0:
        return np.zeros(0, dtype=np.int64), ()
    lmax = int(length.max())
    if m * (lmax + 4) > 4 * len(buf) + (1 << 20):  # a few very long names: a plain loop is cheaper
        seen: dict[bytes, int] = {}
        ids = np.array(
            [
                seen.setdefault(buf[s : s + n], len(seen))
                for s, n in zip(start.tolist(), length.tolist(), strict=True)
            ],
            dtype=np.int64,
        )
        return ids, tuple(b.decode("utf-8", errors="replace") for b in seen)
    u8 = np.frombuffer(buf, dtype=np.uint8)
    cols = np.arange(lmax)
    inside = cols < length[:, None]
    chars = np.where(inside, u8[np.minimum(start[:, None] + cols, len(buf) - 1)], 0).astype(np.uint8)
    keyed = np.concatenate([chars, length.astype("<u4").view(np.uint8).reshape(m, 4)], axis=1)
    keys = np.ascontiguousarray(keyed).view(f"V{lmax + 4}").ravel()
    _, first, inverse = np.unique(keys, return_index=True, return_inverse=True)
    order = np.argsort(first, kind="stable")
    rank = np.empty_like(order)
    rank[order] = np.arange(order.shape[0])
    names = tuple(
        buf[int(start[f]) : int(start[f] + length[f])].decode("utf-8", errors="replace") for f in first[order]
    )
    return rank[inverse.reshape(-1)].astype(np.int64), names


def _read_stamped(
    cur: _Cursor, msgtype: str
) -> tuple[IntArray, tuple[IntArray, IntArray], tuple[IntArray, IntArray] | None, FloatArray]:
    """Header stamp, frame_id, child_frame_id (or None) and (x, y, z, qx, qy, qz, qw) of each message."""
    stamp, frame = cur.header()
    child = cur.string() if msgtype in (TRANSFORM_STAMPED, ODOMETRY) else None
    pose = cur.float64(7)  # Pose (position, orientation) and Transform (translation, rotation) alike
    if msgtype == POSE_WITH_COVARIANCE_STAMPED:
        cur.skip_float64(36)
    elif msgtype == ODOMETRY:
        cur.skip_float64(36 + 6 + 36)  # pose covariance, twist, twist covariance
    return stamp, frame, child, pose


class Raw(NamedTuple):
    """Serialized messages of one topic: one buffer and each message's byte range in it.

    Attributes:
        buf: The bytes holding every message (possibly with other bytes between them).
        start: Offset of each message, shape (N,) int64 [bytes].
        end: Offset after each message, shape (N,) int64 [bytes].
    """

    buf: bytes
    start: IntArray
    end: IntArray

    @classmethod
    def join(cls, payloads: Sequence[bytes]) -> Raw:
        """Concatenate separate messages."""
        lengths = np.fromiter(map(len, payloads), dtype=np.int64, count=len(payloads))
        end = np.cumsum(lengths)
        return cls(b"".join(payloads), end - lengths, end)

    def __len__(self) -> int:
        return int(self.start.shape[0])

    def payload(self, i: int) -> bytes:
        """The bytes of message ``i``."""
        return self.buf[int(self.start[i]) : int(self.end[i])]


def decode_raw(msgtype: str, raw: Raw, *, cdr: bool) -> Poses:
    """Decode serialized messages of one supported type, all at once.

    Args:
        msgtype: One of :data:`SUPPORTED_TYPES` (ROS 1 names are normalised).
        raw: The serialized messages, N of them.
        cdr: True for CDR (ROS 2; little-endian only), False for ROS 1 serialization.

    Returns:
        The poses, one per message (or per transform of a TF message), in message order.

    Raises:
        LayoutError: a message does not have the standard layout (big-endian CDR, a different
            definition under the same name, truncated bytes).
    """
    msgtype = normalize_type(msgtype)
    if msgtype not in SUPPORTED_TYPES:
        raise LayoutError(f"no fast decoder for {msgtype}")
    buf, start, end = raw
    n = len(raw)
    if n and (start.min() < 0 or np.any(end < start) or end.max() > len(buf)):
        raise LayoutError("message ranges outside the buffer")
    cur = _Cursor(buf, start, end, cdr)
    if cdr:
        u8 = np.frombuffer(buf, dtype=np.uint8)
        if np.any(end - start < 4) or np.any(u8[start] != 0) or np.any(u8[start + 1] != 1):
            raise LayoutError("not little-endian plain CDR")
    if msgtype in TF_TYPES:
        count = cur.uint32()
        if np.any(count * _MIN_TRANSFORM_BYTES > cur.end - cur.pos):
            raise LayoutError("TF array longer than its message")
        parts = []
        for k in range(int(count.max(initial=0))):
            index = np.flatnonzero(count > k)
            sub = cur.subset(index)
            stamp, frame, child, pose = _read_stamped(sub, TRANSFORM_STAMPED)
            cur.pos[index] = sub.pos
            assert child is not None
            parts.append((index, np.full(index.shape[0], k), stamp, frame, child, pose))
        cur.finish()
        if not parts:
            return _empty_poses()
        msg_index = np.concatenate([part[0] for part in parts]).astype(np.int64, copy=False)
        k_index = np.concatenate([part[1] for part in parts])
        stamp = np.concatenate([part[2] for part in parts])
        fs, fl, cs, cl = (np.concatenate([part[j][i] for part in parts]) for j in (3, 4) for i in (0, 1))
        pose = np.concatenate([part[5] for part in parts])
        order = np.lexsort((k_index, msg_index))
        msg_index, stamp, pose = msg_index[order], stamp[order], pose[order]
        frame_start, frame_len = (
            np.concatenate([fs[order], cs[order]]),
            np.concatenate([fl[order], cl[order]]),
        )
    else:
        stamp, (fs, fl), child, pose = _read_stamped(cur, msgtype)
        cur.finish()
        msg_index = np.arange(n, dtype=np.int64)
        frame_start, frame_len = (
            (fs, fl) if child is None else (np.concatenate([fs, child[0]]), np.concatenate([fl, child[1]]))
        )
    ids, frames = _intern(buf, frame_start, frame_len)
    m = msg_index.shape[0]
    return Poses(
        msg_index=msg_index,
        stamp_ns=stamp.astype(np.int64),
        p=np.ascontiguousarray(pose[:, :3]),
        q_wxyz=np.ascontiguousarray(pose[:, [6, 3, 4, 5]]),
        parent=ids[:m],
        child=ids[m:] if ids.shape[0] > m else np.full(m, -1, dtype=np.int64),
        frames=frames,
    )


def _empty_poses() -> Poses:
    return Poses.from_rows([])


def _stamp_ns(stamp: Any) -> int:
    """A deserialized stamp [ns]; a :class:`StampError` (its index unknown here: -1) when corrupt."""
    nsec = int(stamp.nanosec)
    if not 0 <= nsec < NSEC_PER_SEC:
        raise StampError(-1, nsec)
    return int(stamp.sec) * NSEC_PER_SEC + nsec


def _xyz_qwxyz(position: Any, orientation: Any) -> tuple[float, ...]:
    o = orientation
    return (position.x, position.y, position.z, o.w, o.x, o.y, o.z)


def poses_from_objects(msgtype: str, messages: Iterable[Any]) -> Poses:
    """Convert deserialized messages (rosbags or mcap_ros2 objects) of one supported type.

    Args:
        msgtype: One of :data:`SUPPORTED_TYPES`.
        messages: Message objects with the fields of the ROS definitions (``header.stamp.sec``, ...).

    Returns:
        The poses, as :func:`decode_raw` gives them.

    Raises:
        LayoutError: a message lacks a field of the type (the text names the message index).
    """
    msgtype = normalize_type(msgtype)
    rows: list[tuple[int, int, str, str | None, Sequence[float]]] = []
    i = -1
    try:
        for i, msg in enumerate(messages):
            items = msg.transforms if msgtype in TF_TYPES else [msg]
            for item in items:
                head = item.header
                if msgtype in TF_TYPES or msgtype == TRANSFORM_STAMPED:
                    tr = item.transform
                    rows.append(
                        (
                            i,
                            _stamp_ns(head.stamp),
                            head.frame_id,
                            item.child_frame_id,
                            _xyz_qwxyz(tr.translation, tr.rotation),
                        )
                    )
                elif msgtype == POSE_STAMPED:
                    rows.append(
                        (
                            i,
                            _stamp_ns(head.stamp),
                            head.frame_id,
                            None,
                            _xyz_qwxyz(item.pose.position, item.pose.orientation),
                        )
                    )
                else:
                    pose = item.pose.pose
                    child = item.child_frame_id if msgtype == ODOMETRY else None
                    rows.append(
                        (
                            i,
                            _stamp_ns(head.stamp),
                            head.frame_id,
                            child,
                            _xyz_qwxyz(pose.position, pose.orientation),
                        )
                    )
    except StampError as exc:
        raise StampError(i, exc.nsec) from None
    except (AttributeError, TypeError) as exc:
        raise LayoutError(f"message {i} is not a {msgtype}: {exc}") from None
    return Poses.from_rows(rows)


def decode_topic(
    topic: Topic,
    raw: Raw,
    *,
    cdr: bool,
    deserialize: Callable[[int, bytes], Any],
    path: str | Path,
) -> Poses:
    """The fast decoder, else the library's deserializer message by message.

    Args:
        topic: The topic (its type must be one of :data:`SUPPORTED_TYPES`).
        raw: Its serialized messages.
        cdr: CDR (ROS 2) or ROS 1 serialization.
        deserialize: ``(message index, bytes) -> object``; raises InputError for a bad message.
        path: The file, for messages.

    Raises:
        InputError: a message cannot be decoded.
    """
    try:
        try:
            return decode_raw(topic.type, raw, cdr=cdr)
        except LayoutError:
            pass
        return poses_from_objects(topic.type, (deserialize(i, raw.payload(i)) for i in range(len(raw))))
    except StampError as exc:
        raise InputError(
            str(exc),
            path=path,
            where=f"{topic.name} message {exc.index}",
            hint="the stamp is corrupt: its nanoseconds run from 0 to 999,999,999",
        ) from None
    except LayoutError as exc:
        raise InputError(
            f"cannot decode {topic.type}: {exc}",
            path=path,
            where=topic.name,
            hint="is the message definition standard?",
        ) from None


# --------------------------------------------------------------------------------------------------
# Choosing a stream
