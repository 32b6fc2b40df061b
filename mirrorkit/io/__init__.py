"""Readers and writers. :func:`read_log` picks the reader by content, never by file name.

:func:`read_log` imports the reader of the format it found, and only that one: this package is
imported with each of its modules, by every command. The bag and MCAP readers load ``rosbags``,
``mcap``, ``zstandard`` and ``lz4`` (~0.1 s); the OptiTrack reader and the trajectory CSV's (with
the writers: ~10 ms together) are more than a VICON log's ``info`` needs."""

from __future__ import annotations

import dataclasses
import errno
import os
import stat
from pathlib import Path
from typing import Any

from mirrorkit.core.errors import InputError
from mirrorkit.core.stream import LogContents, Selection
from mirrorkit.io.csvtext import sniff_delimiter

_HEAD_BYTES = 4096


def detect_format(path: str | Path) -> str:
    """Name the format of ``path`` from its bytes (or, for a ROS 2 bag directory, its metadata).
    Only regular files and folders are read: a FIFO or a device would block or never end.

    Returns:
        One of ``"ros2-bag"``, ``"ros1-bag"``, ``"mcap"``, ``"vicon-csv"``, ``"optitrack-csv"``,
        ``"mirrorkit-csv"``, ``"mirrorkit-npz"``.

    Raises:
        InputError: missing, empty, or of no known format; a part of a ROS 2 bag (its
            ``metadata.yaml``, a compressed storage file) rather than the bag folder.
    """
    p = Path(path)
    try:
        st = os.stat(p)
    except FileNotFoundError:
        raise InputError("no such file", path=p, hint="check the path") from None
    except OSError as exc:
        code = errno.errorcode.get(exc.errno or 0, "")
        what = "a loop of symbolic links" if exc.errno == errno.ELOOP else exc.strerror
        raise InputError(f"cannot read: {what} ({code})", path=p, hint="check the path") from None
    if stat.S_ISDIR(st.st_mode):
        if (p / "metadata.yaml").is_file():
            return "ros2-bag"
        raise InputError(
            "is a directory without metadata.yaml", path=p, hint="pass a ROS 2 bag directory or a log file"
        )
    if not stat.S_ISREG(st.st_mode):
        kind = "a FIFO" if stat.S_ISFIFO(st.st_mode) else "a device or socket"
        raise InputError(
            f"is {kind}, not a regular file", path=p, hint="mirrorkit reads log files and bag folders only"
        )
    try:
        with p.open("rb") as f:
            head = f.read(_HEAD_BYTES)
    except OSError as exc:
        raise InputError(f"cannot read: {exc.strerror}", path=p) from None
    if not head:
        raise InputError("file is empty", path=p, hint="pass a non-empty log")
    if head.startswith(b"#ROSBAG V2.0"):
        return "ros1-bag"
    if head.startswith(b"\x89MCAP0\r\n"):
        return "mcap"
    if head.startswith(b"SQLite format 3\x00"):
        return "ros2-bag"
    if head.startswith(b"PK\x03\x04"):  # a zip archive: NumPy's .npz
        return "mirrorkit-npz"
    _refuse_bag_part(p, head)
    text = head.decode("utf-8-sig", errors="replace").lstrip()
    lines = text.splitlines()
    delimiter = sniff_delimiter(lines)
    first = lines[0].replace(delimiter, ",").strip().rstrip(",") if lines else ""
    if first.startswith("t_ns,x,y,z,qw,qx,qy,qz"):
        return "mirrorkit-csv"
    if first in {"Segments", "Joints", "Trajectories", "Devices", "Objects", "Model Outputs"}:
        return "vicon-csv"
    if first.startswith("Format Version,"):
        return "optitrack-csv"
    raise InputError(
        "not a known log format",
        path=p,
        where="1",
        hint="mirrorkit reads VICON Nexus/Tracker and OptiTrack Motive CSV, ROS 1 and ROS 2 bags, MCAP "
        "files, and its own CSV and NPZ outputs",
    )


_ZSTD_MAGIC = b"\x28\xb5\x2f\xfd"


def _refuse_bag_part(p: Path, head: bytes) -> None:
    """A ROS 2 bag's ``metadata.yaml`` or compressed storage file is not a log: name the folder.

    Raises:
        InputError: always, for such a file.
    """
    folder = p.resolve().parent
    if head.lstrip().startswith(b"rosbag2_bagfile_information:"):
        raise InputError(
            "is the metadata.yaml of a ROS 2 bag, not a log",
            path=p,
            hint=f"give the bag folder: {folder}",
        )
    if head.startswith(_ZSTD_MAGIC):
        if (folder / "metadata.yaml").is_file():
            raise InputError(
                "is a compressed storage file of a ROS 2 bag",
                path=p,
                hint=f"give the bag folder: {folder}",
            )
        raise InputError(
            "is a zstd-compressed file", path=p, where="byte 0", hint="decompress it first (zstd -d)"
        )


#: The selection fields each kind of format reads; the others are refused by its reader.
_SELECTS = {
    "vicon-csv": ("subject", "markers"),
    "optitrack-csv": ("subject", "markers"),
    "ros1-bag": ("topic", "frame", "parent"),
    "ros2-bag": ("topic", "frame", "parent"),
    "mcap": ("topic", "frame", "parent"),
}


def selection_for(path: str | Path, selection: Selection) -> Selection:
    """``selection`` without the fields that the format of ``path`` does not read: in a batch of
    VICON files and bags, ``--subject`` picks in the VICON files and ``--topic`` in the bags.

    Raises:
        InputError: as :func:`detect_format`.
    """
    kept = _SELECTS.get(detect_format(path))
    if kept is None:  # mirrorkit's own outputs hold one stream
        return selection
    cleared: dict[str, Any] = {"topic": None, "frame": None, "parent": None, "subject": None, "markers": ()}
    return dataclasses.replace(selection, **{k: v for k, v in cleared.items() if k not in kept})


def read_log(path: str | Path, selection: Selection | None = None) -> LogContents:
    """Read the selected pose stream of a log, whatever its format.

    Args:
        path: A log file, or a ROS 2 bag directory.
        selection: Which stream; None selects automatically (exactly one candidate).

    Raises:
        InputError: unreadable, corrupt, empty, or the selection is ambiguous.
    """
    sel = selection or Selection()
    fmt = detect_format(path)
    if fmt == "vicon-csv":
        from mirrorkit.io import vicon

        return vicon.read(Path(path), sel)
    if fmt in {"ros1-bag", "ros2-bag"}:
        from mirrorkit.io import rosbag

        return rosbag.read(Path(path), sel)
    if fmt == "mcap":
        from mirrorkit.io import mcap

        return mcap.read(Path(path), sel)
    if fmt == "optitrack-csv":
        from mirrorkit.io import optitrack

        return optitrack.read(Path(path), sel)
    from mirrorkit.io import trajectory_csv

    if fmt == "mirrorkit-npz":
        return trajectory_csv.read_npz(Path(path), sel)
    return trajectory_csv.read(Path(path), sel)
