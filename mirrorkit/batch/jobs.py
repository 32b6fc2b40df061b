"""A batch's jobs and rows: :class:`Job` (one log, one command, its outputs; picklable) and
:class:`Row` (what came of it, one line of the summary), and a row from a verify-limits report."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any

from mirrorkit.core.stream import Selection

COMMANDS = ("info", "upsample", "verify-limits", "render")


#: The summary's columns, in order (``seconds`` is the only one that changes between runs).
COLUMNS = (
    "log",
    "key",
    "verdict",
    "part",
    "exit_code",
    "stream",
    "selection",
    "settings",
    "failing_checks",
    "worst_margins",
    "duration_s",
    "rate_hz",
    "seconds",
    "error",
)


ROW_SUFFIX = ".summary.json"


EXIT_INTERNAL = 4


@dataclass(frozen=True)
class Job:
    """One log to process.

    Attributes:
        command: One of :data:`COMMANDS`.
        log: The log file or ROS 2 bag folder.
        key: The base name of its outputs.
        selection: Which stream.
        params: :class:`mirrorkit.upsampling.params.UpsampleParams` (upsample), a
            :class:`mirrorkit.config.VerifyConfig` (verify-limits, render) or None (info).
        outputs: Output role → file: ``output`` (upsample, render), ``report``, ``markdown``,
            ``joints`` (verify-limits), ``info`` (info), ``row`` (the summary row of this log).
        force: Overwrite existing outputs.
        options: Further command options: ``rate_3d_hz`` (render); ``advice`` (verify-limits: search
            settings that pass when the log fails) and ``argv``, the log's own command line, which
            the advice's suggestions extend.
        settings: The log's own settings from a manifest, as options (``--scale 0.5``), for its row.
    """

    command: str
    log: str
    key: str
    selection: Selection
    params: Any
    outputs: dict[str, str] = field(default_factory=dict)
    force: bool = False
    options: dict[str, Any] = field(default_factory=dict)
    settings: tuple[str, ...] = ()


@dataclass(frozen=True)
class Row:
    """A log's line in the summary.

    Attributes:
        log: The log, as found.
        key: Its outputs' base name.
        verdict: ``passed`` / ``failed`` (checks), ``ok`` (info, upsample), ``error``.
        exit_code: The log's exit code: 0 ok, 1 a check failed, 3 bad input, 4 a bug.
        stream: The stream read (``groundtruth``, ``Hand:Hand``), if the log was read.
        selection: The options that selected it, those of the log's format (``--topic
            groundtruth``); empty: automatic, the log's only stream.
        settings: The log's own settings (a manifest's cells, ``--scale 0.5``), empty for none.
        failing_checks: Ids of the failing checks.
        worst_margins: The checks (or limits) closest to or furthest beyond their limits, in words.
        duration_s: The log's duration [s], if it was read.
        rate_hz: Its estimated rate [Hz], if known.
        seconds: How long the job took [s] (the one column that changes between runs).
        error: The error line (``<file>[:<where>]: <what>; <hint>``), if any.
        part: The part of the log the verdict is on, when not all of it (``on the first 0.5 s
            of 5.8 s``, ``max_duration_s``), else empty.
    """

    log: str
    key: str
    verdict: str
    exit_code: int
    stream: str = ""
    selection: str = ""
    settings: str = ""
    failing_checks: tuple[str, ...] = ()
    worst_margins: tuple[str, ...] = ()
    duration_s: float | None = None
    rate_hz: float | None = None
    seconds: float = 0.0
    error: str = ""
    part: str = ""

    def to_json(self) -> dict[str, Any]:
        out = asdict(self)
        out["failing_checks"] = list(self.failing_checks)
        out["worst_margins"] = list(self.worst_margins)
        return out

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> Row:
        return cls(
            **{
                **data,
                "failing_checks": tuple(data["failing_checks"]),
                "worst_margins": tuple(data["worst_margins"]),
            }
        )


#: How many of the checks closest to (or beyond) their limits a row names.
WORST_SHOWN = 3


def row_from_report(log: str, key: str, report: dict[str, Any]) -> Row:
    """A verify-limits row from its report: verdict, failing checks, the checks nearest their limits
    (not those the joint motion holds by construction: at their limit they are not near failing)."""
    checks = [
        c
        for c in report["checks"]
        if c["value"] is not None and c["limit"] is not None and not c.get("held_by_motion")
    ]
    checks.sort(key=lambda c: -_closeness(c))
    passed = bool(report["passed"])
    return Row(
        log,
        key,
        "passed" if passed else "failed",
        0 if passed else 1,
        stream=report["input"]["stream"],
        failing_checks=tuple(c["id"] for c in report["checks"] if not c["passed"]),
        worst_margins=tuple(_margin_text(c) for c in checks[:WORST_SHOWN]),
        duration_s=report["input"]["duration_s"],
        rate_hz=report["rate"]["rate_hz"],
        part=(report.get("part") or {}).get("text", ""),
    )


def _closeness(check: dict[str, Any]) -> float:
    """How close a check's worst sample is to its limit: 1 at the limit, above 1 beyond it."""
    value, limit = float(check["value"]), float(check["limit"])
    if check["kind"] == "min":  # a distance that must stay at least the limit
        return limit / value if value > 0 else float("inf")
    return value / limit if limit > 0 else float("inf")


def _margin_text(check: dict[str, Any]) -> str:
    """A check's worst margin in the report's words (:func:`mirrorkit.reporting.report.margin_text`: the
    share of the limit left, how many times the limit beyond it, or how far above or below a
    minimum), with its limit and joint: ``joint_velocity margin 3.0 % (limit 2.61 rad/s,
    panda_joint4)``, ``torque_rate 4.75× the limit 1000 N·m/s (panda_joint2)``."""
    # numba (~0.2 s): a verify-limits row only; a batch of info or upsample starts without it
    from mirrorkit.reporting.report import margin_text

    joint = f", {check['joint']}" if check.get("joint") else ""
    unit = f" {check['unit'].split()[0].replace('*', '·')}" if check["unit"] else ""  # N·m, as the report
    limit = f"{check['limit']:.4g}{unit}"
    if not math.isfinite(float(check["value"])):
        return f"{check['id']} at an exact singularity (rank lost){joint}"
    margin = margin_text(check)
    if margin == "0.0 %":  # within a twentieth of a percent of the limit
        return f"{check['id']} at the limit {limit}" + (f" ({joint[2:]})" if joint else "")
    if check["kind"] == "min" or margin.endswith("the limit"):  # below a minimum, beyond a limit
        return f"{check['id']} {margin} {limit}" + (f" ({joint[2:]})" if joint else "")
    return f"{check['id']} margin {margin} (limit {limit}{joint})"


def limit_text(name: str, value: float, limit: float, unit: str) -> str:
    """An up-sampler's peak against its limit, as :func:`_margin_text` says it."""
    return _margin_text({"id": name, "value": value, "limit": limit, "unit": unit, "kind": "max"})
