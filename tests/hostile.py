"""Inputs built by the hardening and fuzz tests: small logs written from scratch, and a runner of the
command line that reports what a user would see."""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from click.testing import CliRunner

from mirrorkit.cli.main import cli

TRACKER_HEAD = (
    "Objects\n100\n,,Global Translation Hand:Hand,,,Global Angle (Quaternion) Hand:Hand,,,\n"
    "Frame,Sub Frame,TX,TY,TZ,RX,RY,RZ,RW\n,,mm,mm,mm,,,,\n"
)


def tracker_rows(frames: Sequence[int]) -> list[str]:
    """Tracker data rows: a hand moving slowly (mm, quaternion x, y, z, w) at the given frames."""
    rows = []
    for k, frame in enumerate(frames):
        a = 0.002 * k
        rows.append(
            f"{frame},0,{300 + 10 * math.sin(a):.6f},{-200 + 5 * k / 100:.6f},1000.000000,"
            f"0,0,{math.sin(a / 2):.9f},{math.cos(a / 2):.9f}"
        )
    return rows


def tracker_csv(path: Path, frames: Sequence[int] | None = None, rows: Sequence[str] | None = None) -> Path:
    """A VICON Tracker CSV of one object ``Hand:Hand`` at 100 Hz (default frames 1..200)."""
    body = list(rows) if rows is not None else tracker_rows(frames if frames is not None else range(1, 201))
    path.write_text(TRACKER_HEAD + "\n".join(body) + "\n")
    return path


def foxglove_mcap(path: Path, payloads: Sequence[bytes], log_ns: Sequence[int] | None = None) -> Path:
    """An MCAP file of ``foxglove.PoseInFrame`` JSON messages on ``/hand`` with the given payloads."""
    from mcap.writer import Writer

    times = (
        list(log_ns) if log_ns is not None else [1_000_000_000 + 10_000_000 * i for i in range(len(payloads))]
    )
    with path.open("wb") as f:
        writer = Writer(f)
        writer.start()
        schema = writer.register_schema("foxglove.PoseInFrame", "jsonschema", b"{}")
        channel = writer.register_channel("/hand", "json", schema)
        for t, data in zip(times, payloads, strict=True):
            writer.add_message(channel, t, data, t)
        writer.finish()
    return path


def pose_json(i: int, sec: object = None, nsec: object = 0) -> bytes:
    """A valid PoseInFrame message, sample ``i`` at 100 Hz, with ``timestamp.sec`` replaceable."""
    stamp = {
        "sec": 1 + i // 100 if sec is None else sec,
        "nsec": (i % 100) * 10_000_000 if sec is None else nsec,
    }
    return json.dumps(
        {
            "timestamp": stamp,
            "frame_id": "world",
            "pose": {
                "position": {"x": 0.3 + 0.001 * i, "y": 0.0, "z": 1.0},
                "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0},
            },
        }
    ).encode()


@dataclass(frozen=True)
class Outcome:
    """What the user sees: the exit code and the lines on stderr."""

    code: int
    stderr: str
    stdout: str

    @property
    def lines(self) -> list[str]:
        return [line for line in self.stderr.splitlines() if line.strip()]

    def error(self, code: int, *fragments: str) -> str:
        """Assert one ``mirrorkit: error:`` line with ``code`` and ``fragments``; return the line."""
        assert self.code == code, (self.code, self.stderr)
        assert len(self.lines) == 1, self.stderr
        line = self.lines[0]
        assert line.startswith("mirrorkit: error: "), line
        assert "Traceback" not in self.stderr
        for fragment in fragments:
            assert fragment in line, f"{fragment!r} not in {line!r}"
        return line


def mirrorkit(*args: str | Path) -> Outcome:
    """Run the command line in this process."""
    result = CliRunner().invoke(cli, [str(a) for a in args])
    if result.exception is not None and not isinstance(result.exception, SystemExit):
        raise result.exception
    return Outcome(result.exit_code, result.stderr, result.stdout)


def leftovers(folder: Path) -> list[str]:
    """Temporary files mirrorkit may have left in ``folder``."""
    return sorted(
        p.name for p in folder.iterdir() if p.name.startswith(".") and (".tmp" in p.name or ".bak" in p.name)
    )


def chain_urdf(
    path: Path, joints: int = 6, *, limit: str = 'effort="10" velocity="1"', mass: str = "1"
) -> Path:
    """A URDF of a serial arm: ``joints`` revolute joints about alternating axes, links 0.2 m long,
    a fixed tool frame ``tool`` at the end."""
    axes = ("0 0 1", "0 1 0", "1 0 0")
    parts = ['<robot name="chain">', '  <link name="l0"/>']
    for j in range(1, joints + 1):
        parts += [
            f'  <link name="l{j}"><inertial><mass value="{mass}"/><origin xyz="0 0 0.1"/>'
            f'<inertia ixx="{mass}" ixy="0" ixz="0" iyy="{mass}" iyz="0" izz="{mass}"/></inertial></link>',
            f'  <joint name="j{j}" type="revolute"><parent link="l{j - 1}"/><child link="l{j}"/>'
            f'<origin xyz="0 0 {0.2 if j > 1 else 0.1}"/><axis xyz="{axes[j % 3]}"/>'
            f'<limit lower="-3" upper="3" {limit}/></joint>',
        ]
    parts += [
        '  <link name="tool"/>',
        f'  <joint name="jt" type="fixed"><parent link="l{joints}"/><child link="tool"/>'
        '<origin xyz="0 0 0.1"/></joint>',
        "</robot>",
    ]
    path.write_text("\n".join(parts) + "\n")
    return path
