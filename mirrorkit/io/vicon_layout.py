"""The layout of a VICON CSV export as the reader sees it: the block names, the column kinds and
units, and the records of a block, a listed stream and the file being read."""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from fractions import Fraction
from pathlib import Path

from mirrorkit.core.stream import (
    Finding,
    FloatArray,
    StreamInfo,
)
from mirrorkit.io.csvtext import Mark, TextFile

FORMAT_NEXUS = "vicon-nexus-csv"


FORMAT_TRACKER = "vicon-tracker-csv"


BLOCK_NAMES = ("Segments", "Joints", "Trajectories", "Devices", "Objects", "Model Outputs")


LENGTH_UNITS = {"mm": 1e-3, "cm": 1e-2, "m": 1.0}


ANGLE_UNITS = {"deg": math.pi / 180.0, "rad": 1.0}


HELICAL = ("RX", "RY", "RZ")


QUATERNION = ("RX", "RY", "RZ", "RW")


TRANSLATION = ("TX", "TY", "TZ")


POSITION = ("X", "Y", "Z")


OBJECT_GROUP = re.compile(r"^(Global|Local) (Angle|Translation)(?: \(([^)]*)\))? (.+)$")


NON_FINITE = frozenset({"nan", "+nan", "-nan", "inf", "+inf", "-inf", "infinity", "+infinity", "-infinity"})


_LISTED_MARKERS = 12


NUMBER = re.compile(r"[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?", re.ASCII)


#: A table may hold this many cells more than twice its bytes (rows cut short are padded) [cells].
MAX_PADDED_CELLS = 1_000_000


#: Element-wise conversions run over this many rows at a time (the same numbers, small temporaries).
ROW_BLOCK = 65_536


@dataclass(frozen=True)
class Block:
    """One block's header; ``start``/``stop`` index its data rows in the file's lines (0-based),
    ``mark`` is where the chunk of the file that holds line ``start`` begins."""

    name: str
    line: int
    rate: Fraction
    groups_row: list[str]
    labels: list[str]
    units: list[str]
    start: int
    stop: int
    mark: Mark

    @property
    def n_cols(self) -> int:
        return max((i + 1 for i, lab in enumerate(self.labels) if lab), default=0)


@dataclass(frozen=True)
class Stream:
    """A listed stream: where its columns are and how to read them."""

    name: str
    kind: str
    block: Block
    columns: dict[str, int]
    angle: str = ""
    repeated: str = ""  # the name the file gives it, when several streams share it (then name ends #k)

    @property
    def info(self) -> StreamInfo:
        return StreamInfo(self.name, f"vicon/{self.kind}", self.block.stop - self.block.start)


@dataclass
class File:
    """The file's text (read a chunk at a time) and what the reader noticed so far."""

    path: Path
    text: TextFile
    findings: list[Finding] = field(default_factory=list)
    tables: dict[int, FloatArray] = field(default_factory=dict)


def blank(line: str) -> bool:
    return not line.strip(" \t,")


def cells(line: str) -> list[str]:
    """The cells of a header row, without the padding of empty cells at its end."""
    return [c.strip() for c in line.rstrip(" \t,").split(",")]


def count(n: int, noun: str) -> str:
    return f"{n} {noun}" + ("" if n == 1 else "s")


def show(text: str, limit: int = 40) -> str:
    """A cell for a message: quoted, non-ASCII escaped, shortened."""
    return ascii(text[:limit] + ("..." if len(text) > limit else ""))


def listing(streams: Sequence[Stream]) -> str:
    names = [s.name for s in streams[:_LISTED_MARKERS]]
    more = len(streams) - len(names)
    return ", ".join(names) + (f" and {more} more" if more > 0 else "")
