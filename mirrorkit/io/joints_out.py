"""``--joints-out``: the joint motion written piece by piece, as CSV or as MCAP joint states.

- ``.csv``: header ``t_ns,q1..qN,dq1..dqN,tau1..tauN``, one row per command sample, the numbers
  printed by :func:`mirrorkit.io.csv_format.csv_rows` (``%.12g``, t_ns exact);
- ``.mcap``: ROS 2 ``sensor_msgs/msg/JointState`` on ``/joint_states`` (:mod:`mirrorkit.io.joint_states`).

The bytes depend on the samples only, not on how they were cut into pieces. The file appears,
atomically, when the block of :func:`open_joints` ends.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Protocol

import numpy as np
import numpy.typing as npt

from mirrorkit.core.errors import OutputError
from mirrorkit.io.csv_format import CsvTable
from mirrorkit.io.joint_states import JointStatesWriter
from mirrorkit.io.outputs import Outputs, atomic_output

SUFFIXES = (".csv", ".mcap")
HEADER_PARTS = ("q", "dq", "tau")


def csv_header(n: int) -> str:
    """The CSV header line of n joints (without its newline)."""
    return ",".join(["t_ns"] + [f"{part}{i + 1}" for part in HEADER_PARTS for i in range(n)])


class JointsWriter(Protocol):
    """The joint motion being written: :meth:`write` the pieces in order, then :meth:`finish`."""

    def write(
        self,
        t_ns: npt.NDArray[np.int64],
        q: npt.NDArray[np.float64],
        dq: npt.NDArray[np.float64],
        tau: npt.NDArray[np.float64],
        /,
    ) -> None: ...

    def finish(self) -> None: ...


@contextlib.contextmanager
def open_joints(
    path: str | Path,
    names: Sequence[str],
    *,
    force: bool = False,
    inputs: tuple[str | Path, ...] = (),
    outputs: Outputs | None = None,
) -> Iterator[JointsWriter]:
    """Write the joint motion to ``path`` (``.csv`` or ``.mcap``): ``write`` the pieces in order
    inside the block.

    Args:
        outputs: The run's :class:`~mirrorkit.io.outputs.Outputs` that ``path`` was added to (the
            file then appears with the run's other outputs); None: on its own, atomically.

    Raises:
        OutputError: an unknown suffix, or as :class:`mirrorkit.io.outputs.Outputs`.
    """
    suffix = Path(path).suffix.lower()
    if suffix not in SUFFIXES:
        raise OutputError(
            f"unknown output type {suffix or '(none)'}", path=path, hint="use a .csv or .mcap file"
        )
    temporary = (
        outputs.writing(path) if outputs is not None else atomic_output(path, force=force, inputs=inputs)
    )
    with temporary as tmp, tmp.open("wb") as f:
        writer: JointsWriter = (
            JointStatesWriter(f, names) if suffix == ".mcap" else CsvTable(f, csv_header(len(names)))
        )
        yield writer
        writer.finish()
