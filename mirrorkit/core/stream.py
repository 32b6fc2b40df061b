"""The data every reader produces: a :class:`PoseStream` of timestamped hand poses.

Conventions (docs/architecture.md): time in int64 nanoseconds, positions in metres, quaternions unit and
scalar first ``(w, x, y, z)``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
BoolArray = npt.NDArray[np.bool_]

#: Sample times lie within ±T_NS_LIMIT [ns] (±146 years around the epoch, or around the start of
#: a recording): far enough from 2^63 that no time plus a duration (a grid tick, a tail, a lag) can
#: wrap. Readers refuse a stamp outside it, naming the message or line.
T_NS_LIMIT = 2**62


def first_out_of_range(t_ns: npt.NDArray[Any]) -> int | None:
    """The index of the first time outside ±:data:`T_NS_LIMIT` [ns], or None."""
    bad = np.flatnonzero(np.abs(t_ns.astype(np.float64)) >= float(T_NS_LIMIT))
    return int(bad[0]) if bad.size else None


def describe_stamp(t_ns: int) -> str:
    """A time for a message: ``4.611686e+18 ns (year 2116)``."""
    return f"{t_ns:.7g} ns (year {1970 + t_ns / 1e9 / 31_556_952:.0f})"


@dataclass(frozen=True)
class Finding:
    """Something noteworthy about the input or the result, reported rather than hidden.

    Attributes:
        code: A stable identifier, e.g. ``"gap"``, ``"duplicate_stamp"``, ``"hemisphere_flip"``.
        message: One human sentence.
        t_ns: The time it concerns, if any [ns].
        count: How many samples it concerns.
        details: Further JSON-serialisable data.
    """

    code: str
    message: str
    t_ns: int | None = None
    count: int | None = None
    details: dict[str, Any] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        """A plain dict for JSON output: ``{code, message, [t_ns], [count], **details}``."""
        out: dict[str, Any] = {"code": self.code, "message": self.message}
        if self.t_ns is not None:
            out["t_ns"] = int(self.t_ns)
        if self.count is not None:
            out["count"] = int(self.count)
        out.update(self.details)
        return out


#: :func:`collapse` keeps the times of at most this many of the findings it merges.
COLLAPSED_TIMES = 10


def collapse(findings: Sequence[Finding]) -> tuple[Finding, ...]:
    """Merge findings that share a code into one, so that 150 outliers are one line, not 150.

    The merged finding keeps the first one's message and time, says how many there were, and sums
    their counts; ``details`` holds ``t_ns_first`` (the times of the first :data:`COLLAPSED_TIMES`)
    and ``t_ns_last``. Findings of a code that occurs once are kept as they are. The order is that
    of each code's first finding.
    """
    groups: dict[str, list[Finding]] = {}
    for f in findings:
        groups.setdefault(f.code, []).append(f)
    out = []
    for code, group in groups.items():
        if len(group) == 1:
            out.append(group[0])
            continue
        first = group[0]
        times = [f.t_ns for f in group if f.t_ns is not None]
        details: dict[str, Any] = {"findings": len(group)}
        if times:
            details.update(t_ns_first=[int(t) for t in times[:COLLAPSED_TIMES]], t_ns_last=int(times[-1]))
        out.append(
            Finding(
                code,
                f"{len(group)} times; the first: {first.message}",
                t_ns=first.t_ns,
                count=sum(f.count if f.count is not None else 1 for f in group),
                details=details,
            )
        )
    return tuple(out)


@dataclass(frozen=True)
class Source:
    """Where a stream came from.

    Attributes:
        path: The log file (or bag directory).
        format: Reader name, e.g. ``"vicon-nexus-csv"``, ``"ros1-bag"``, ``"ros2-bag"``, ``"mcap"``.
        name: The selected stream: topic, ``parent->child`` TF pair, subject or marker set.
        frame: The reference frame of the poses, if the file names it.
        declared_rate_hz: The rate the file declares, if any [Hz].
        clock: Where the times of a ROS bag or MCAP stream come from: ``"header"`` (message header
            stamps), ``"log"`` (the recorder's log time, as ``--time log`` asks), ``"log_zero_stamps"``
            (log time, as every header stamp is zero) or ``"mixed"`` (header stamps, log time where
            one is zero); None for files with their own frame times.
    """

    path: str
    format: str
    name: str
    frame: str | None = None
    declared_rate_hz: float | None = None
    clock: str | None = None


@dataclass(frozen=True)
class PoseStream:
    """Timestamped poses of one rigid body, as read from a log.

    Attributes:
        t_ns: Sample times, shape (N,), int64 [ns]. In file order as read;
            :func:`mirrorkit.prepare.clean.clean` sorts them.
        p: Positions, shape (N, 3) [m].
        q: Orientations as quaternions (w, x, y, z), shape (N, 4). Unit after cleaning; readers
            pass through what the file holds.
        valid: Shape (N,) bool; False where the tracker lost the body (occlusion, empty cells,
            all-zero poses) or the value is unusable.
        source: Where the stream came from.
    """

    t_ns: IntArray
    p: FloatArray
    q: FloatArray
    valid: BoolArray
    source: Source

    def __post_init__(self) -> None:
        n = self.t_ns.shape[0] if self.t_ns.ndim == 1 else -1
        if self.t_ns.dtype != np.int64 or n < 0:
            raise ValueError(f"t_ns must be int64 of shape (N,), got {self.t_ns.dtype} {self.t_ns.shape}")
        if self.p.shape != (n, 3) or self.q.shape != (n, 4) or self.valid.shape != (n,):
            raise ValueError(
                f"shapes disagree: t_ns {self.t_ns.shape}, p {self.p.shape}, q {self.q.shape}, "
                f"valid {self.valid.shape}"
            )
        if self.valid.dtype != np.bool_:
            raise ValueError(f"valid must be bool, got {self.valid.dtype}")

    @classmethod
    def from_arrays(
        cls,
        t_ns: npt.ArrayLike,
        p: npt.ArrayLike,
        q: npt.ArrayLike,
        source: Source,
        valid: npt.ArrayLike | None = None,
    ) -> PoseStream:
        """Build a stream from array-likes, converting dtypes; ``valid`` defaults to all True."""
        t = np.ascontiguousarray(t_ns, dtype=np.int64)
        v = np.ones(t.shape[0], dtype=np.bool_) if valid is None else np.asarray(valid, dtype=np.bool_)
        return cls(
            t_ns=t,
            p=np.ascontiguousarray(p, dtype=np.float64).reshape(-1, 3),
            q=np.ascontiguousarray(q, dtype=np.float64).reshape(-1, 4),
            valid=np.ascontiguousarray(v),
            source=source,
        )

    def __len__(self) -> int:
        return int(self.t_ns.shape[0])

    def take(self, index: npt.NDArray[np.bool_] | npt.NDArray[np.int64] | slice) -> PoseStream:
        """A new stream with the samples at ``index`` (an index array, boolean mask or slice)."""
        return PoseStream(
            t_ns=self.t_ns[index],
            p=self.p[index],
            q=self.q[index],
            valid=self.valid[index],
            source=self.source,
        )


@dataclass(frozen=True)
class StreamInfo:
    """One pose-like stream found in a log (for listing and selection).

    Attributes:
        name: Topic, ``parent->child`` TF pair, VICON subject, or marker name.
        type: Message type or block kind, e.g. ``"geometry_msgs/msg/PoseStamped"``, ``"vicon/segment"``.
        samples: Number of samples (messages, frames or TF entries).
    """

    name: str
    type: str
    samples: int

    def to_json(self) -> dict[str, Any]:
        return {"name": self.name, "type": self.type, "samples": int(self.samples)}


@dataclass(frozen=True)
class Selection:
    """Which stream of a log to read (the SELECT options of the CLI).

    Attributes:
        topic: Bag or MCAP topic.
        frame: TF child frame.
        parent: TF parent frame (optional with ``frame``).
        subject: VICON subject or segment (``Subject:Segment`` or either part).
        markers: VICON marker names for a rigid-body fit (three or more).
        time: ``"header"`` (message header stamps; log time where they are zero) or ``"log"``.
    """

    topic: str | None = None
    frame: str | None = None
    parent: str | None = None
    subject: str | None = None
    markers: tuple[str, ...] = ()
    time: str = "header"


@dataclass(frozen=True)
class LogContents:
    """What a reader returns: the streams in the file and the selected one.

    Attributes:
        format: Reader name (as :attr:`Source.format`).
        streams: Every pose-like stream in the file.
        stream: The selected stream.
        findings: What the reader noticed (e.g. stamps taken from log time).
    """

    format: str
    streams: tuple[StreamInfo, ...]
    stream: PoseStream
    findings: tuple[Finding, ...] = ()
