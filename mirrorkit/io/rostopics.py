"""Which stream of a bag or MCAP file a log is: its pose topics (and the frames of a tf topic) as
candidates, the one rule of selection, and the log's contents from the chosen topic's messages."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mirrorkit.core.errors import ConfigError, InputError, SelectionError
from mirrorkit.core.stream import (
    BoolArray,
    Finding,
    IntArray,
    LogContents,
    PoseStream,
    Selection,
    Source,
    StreamInfo,
    describe_stamp,
    first_out_of_range,
)
from mirrorkit.io.rosmsg import SUPPORTED_TYPES, Decoded, Poses, Topic
from mirrorkit.io.selection import choose


@dataclass(frozen=True)
class _Candidate:
    name: str
    topic: Topic
    pair: tuple[int, int] | None  # (parent, child) indices into the topic's Poses.frames, for TF
    samples: int


def _bare(name: str) -> str:
    return name.lstrip("/")


def _find_topic(topics: Sequence[Topic], wanted: str, path: str | Path) -> Topic:
    """The topic named ``wanted``, exactly, else with or without a leading slash."""
    for same in (lambda t: t.name == wanted, lambda t: _bare(t.name) == _bare(wanted)):
        hits = [t for t in topics if same(t)]
        if len(hits) == 1:
            return hits[0]
        if hits:
            return choose(
                hits, _topic_name, path=path, kind="topics", option="--topic", matches=same, wanted=wanted
            )
    readable = [t for t in topics if t.kind is not None]
    if not readable:
        raise _no_streams(path, topics)
    return choose(
        readable,
        _topic_name,
        path=path,
        kind="pose topics",
        option="--topic",
        matches=lambda t: False,
        wanted=wanted,
    )


def _topic_name(topic: Topic) -> str:
    return topic.name


def _no_streams(path: str | Path, topics: Sequence[Topic]) -> SelectionError:
    listing = (
        ", ".join(f"{t.name} ({t.type}{'; ' + t.note if t.note else ''})" for t in topics) or "no topics"
    )
    return SelectionError(
        f"no pose topics found among: {listing}",
        path=path,
        hint="mirrorkit reads "
        + ", ".join(SUPPORTED_TYPES)
        + " (and Foxglove PoseInFrame/FrameTransform in MCAP)",
    )


def _check_selection(selection: Selection, path: str | Path) -> None:
    if selection.subject is not None or selection.markers:
        option = "--subject" if selection.subject is not None else "--markers"
        raise SelectionError(
            f"{option} selects VICON subjects and markers, this is a ROS bag or MCAP file",
            path=path,
            hint="select a stream with --topic, or --frame [--parent] for TF",
        )
    if selection.time not in ("header", "log"):
        raise ConfigError(f"unknown time source {selection.time!r}", path=path, hint='use "header" or "log"')


def contents(
    path: str | Path,
    fmt: str,
    topics: Sequence[Topic],
    load: Callable[[Topic], Decoded],
    selection: Selection,
) -> LogContents:
    """List the pose streams of a log and read the selected one.

    TF topics are decoded once, for the listing; a pose topic only when it is selected.

    Args:
        path: The log, for messages and :class:`Source`.
        fmt: Reader name (``"ros1-bag"``, ``"ros2-bag"``, ``"mcap"``).
        topics: Every topic of the file, readable or not.
        load: Decodes every message of a topic with ``kind`` set.
        selection: ``topic``, ``frame``/``parent`` and ``time`` are used.

    Raises:
        SelectionError: none or several streams match, or the topic holds no poses.
        InputError: the selected stream has no samples, or a message cannot be decoded.
        ConfigError: an unknown ``selection.time``.
    """
    _check_selection(selection, path)
    chosen_topic = _find_topic(topics, selection.topic, path) if selection.topic is not None else None
    if chosen_topic is not None and chosen_topic.kind is None:
        readable = [t.name for t in topics if t.kind is not None]
        raise SelectionError(
            f"topic {chosen_topic.name} holds {chosen_topic.type}, not poses"
            + (f" ({chosen_topic.note})" if chosen_topic.note else ""),
            path=path,
            where=chosen_topic.name,
            candidates=readable,
            hint=f"pass one of the pose topics: {', '.join(readable) or 'none'}",
        )

    decoded: dict[Topic, Decoded] = {}
    candidates: list[_Candidate] = []
    for topic in topics:
        if topic.kind == "pose":
            candidates.append(_Candidate(topic.name, topic, None, topic.count))
        elif topic.kind == "tf":
            decoded[topic] = load(topic)
            candidates.extend(_pairs(topic, decoded[topic].poses))
    streams = tuple(StreamInfo(c.name, c.topic.type, c.samples) for c in candidates)

    pool = candidates if chosen_topic is None else [c for c in candidates if c.topic is chosen_topic]
    if selection.frame is not None or selection.parent is not None:
        chosen = _choose_frame(pool, chosen_topic, selection, path)
    elif not pool:
        raise _no_streams(path, topics)
    else:
        # The automatic choice passes over empty streams, and never takes a static transform: one
        # latched sample is not a motion, and checks would pass on it.
        filled = [c for c in pool if c.samples] or pool
        auto = [c for c in filled if not c.topic.static]
        if not auto and chosen_topic is None:
            raise _only_static(path, topics, filled)
        auto = auto or filled  # the user named the static topic
        if all(c.pair is not None for c in auto):
            option = "--frame"
        else:
            option = "--topic" if all(c.pair is None for c in auto) else "--topic or --frame"
        chosen = choose(auto, lambda c: c.name, path=path, kind="pose streams", option=option)

    if chosen.samples == 0:
        raise _empty(path, chosen.topic)
    data = decoded[chosen.topic] if chosen.topic in decoded else load(chosen.topic)
    poses = data.poses
    if chosen.pair is not None:
        poses = poses.take((poses.parent == chosen.pair[0]) & (poses.child == chosen.pair[1]))
    return _log_contents(path, fmt, chosen, data.log_ns, poses, streams, selection)


def _only_static(path: str | Path, topics: Sequence[Topic], static: Sequence[_Candidate]) -> SelectionError:
    names = ", ".join(
        f"{c.name} on {c.topic.name} ({c.samples} sample{'s' if c.samples != 1 else ''})" for c in static
    )
    others = [t for t in topics if t.kind is None]
    unread = "; not read: " + ", ".join(f"{t.name} ({t.type})" for t in others) if others else ""
    first = static[0]
    return SelectionError(
        f"only static transforms found: {names}{unread}",
        path=path,
        candidates=[c.name for c in static],
        hint="a static transform never moves; to take it anyway, name it with "
        f"--topic {first.topic.name} --frame {first.name.partition('->')[2]}",
    )


def _empty(path: str | Path, topic: Topic) -> InputError:
    return InputError(
        f"topic {topic.name} has no messages",
        path=path,
        where=topic.name,
        hint="choose a topic with poses (mirrorkit info lists them)",
    )


def _pairs(topic: Topic, poses: Poses) -> list[_Candidate]:
    if len(poses) == 0:
        return [] if topic.count else [_Candidate(topic.name, topic, None, 0)]
    key = poses.parent * (len(poses.frames) + 1) + (poses.child + 1)
    _, first, counts = np.unique(key, return_index=True, return_counts=True)
    out = []
    for f, c in sorted(zip(first.tolist(), counts.tolist(), strict=True)):
        parent, child = int(poses.parent[f]), int(poses.child[f])
        name = f"{poses.frames[parent]}->{poses.frames[child] if child >= 0 else ''}"
        out.append(_Candidate(name, topic, (parent, child), c))
    return out


def _choose_frame(
    pool: Sequence[_Candidate], topic: Topic | None, selection: Selection, path: str | Path
) -> _Candidate:
    if topic is not None and topic.kind != "tf":
        raise SelectionError(
            f"--frame/--parent select TF transforms, but topic {topic.name} holds {topic.type}",
            path=path,
            where=topic.name,
            hint="drop --frame/--parent, or pass a TF topic",
        )
    tf = [c for c in pool if c.pair is not None]
    others = [c.name for c in pool if c.pair is None]
    if not tf and others:  # --frame on a log of pose topics: say what there is instead
        raise SelectionError(
            "--frame/--parent select TF transforms, but this log has none; "
            f"its pose topics: {', '.join(others)}",
            path=path,
            candidates=others,
            hint="drop --frame/--parent" + (", and pass --topic" if len(others) > 1 else ""),
        )

    def matches(c: _Candidate) -> bool:
        parent, _, child = c.name.partition("->")
        return (selection.frame is None or _bare(child) == _bare(selection.frame)) and (
            selection.parent is None or _bare(parent) == _bare(selection.parent)
        )

    wanted = " ".join(
        x
        for x in (selection.frame, f"(parent {selection.parent})" if selection.parent else None)
        if x is not None
    )
    return choose(
        tf, lambda c: c.name, path=path, kind="TF frames", option="--frame", matches=matches, wanted=wanted
    )


def _log_contents(
    path: str | Path,
    fmt: str,
    chosen: _Candidate,
    log_ns_per_msg: IntArray,
    poses: Poses,
    streams: tuple[StreamInfo, ...],
    selection: Selection,
) -> LogContents:
    findings: list[Finding] = []
    log_ns = log_ns_per_msg[poses.msg_index]
    if selection.time == "log":
        # With every header stamp zero the log times are the only times: the same clock as
        # without --time log, so that what is said about them does not send the user back.
        t_ns, clock = log_ns, "log_zero_stamps" if len(poses) and not poses.stamp_ns.any() else "log"
    else:
        unset = poses.stamp_ns == 0
        t_ns = np.where(unset, log_ns, poses.stamp_ns)
        clock = "header" if not unset.any() else "log_zero_stamps" if unset.all() else "mixed"
        if unset.any():
            k = int(unset.sum())
            findings.append(
                Finding(
                    "stamps_from_log_time",
                    f"{k} of {len(poses)} samples have zero header stamps; their log (receive) time is used",
                    t_ns=int(t_ns[np.flatnonzero(unset)[0]]),
                    count=k,
                )
            )
    bad_time = first_out_of_range(t_ns)
    if bad_time is not None:
        stamped = selection.time != "log" and poses.stamp_ns[bad_time] != 0
        raise InputError(
            f"{'header stamp' if stamped else 'log time'} {describe_stamp(int(t_ns[bad_time]))} is "
            f"outside the range mirrorkit reads, ±2^62 ns around the epoch",
            path=path,
            where=f"{chosen.topic.name} message {int(poses.msg_index[bad_time])}",
            hint="the stamp is corrupt; " + ("try --time log" if stamped else "the file is damaged"),
        )
    valid: BoolArray = np.asarray(np.isfinite(poses.p).all(axis=1) & np.isfinite(poses.q_wxyz).all(axis=1))
    if not valid.all():
        bad = np.flatnonzero(~valid)
        findings.append(
            Finding(
                "non_finite_pose",
                f"{bad.shape[0]} samples hold NaN or infinite values; marked invalid",
                t_ns=int(t_ns[bad[0]]),
                count=int(bad.shape[0]),
            )
        )
    parents = np.unique(poses.parent)
    if chosen.pair is None and parents.shape[0] > 1:
        names = [poses.frames[i] for i in parents]
        findings.append(
            Finding(
                "frame_id_changes",
                f"header.frame_id changes within {chosen.topic.name}: {', '.join(names)}",
                details={"frames": names},
            )
        )
    frame = poses.frames[int(poses.parent[0])] if len(poses) else None
    stream = PoseStream.from_arrays(
        t_ns,
        poses.p,
        poses.q_wxyz,
        Source(path=str(path), format=fmt, name=chosen.name, frame=frame or None, clock=clock),
        valid=valid,
    )
    return LogContents(format=fmt, streams=streams, stream=stream, findings=tuple(findings))
