"""What the stages of :mod:`mirrorkit.pipeline` hand on: a log inspected, up-sampled, fitted to the
arm and verified, and the advice on a failing one. Types only, so that the reporting stage (report,
figures, recording) and the batch runner take them without importing the pipeline that makes them.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Generic, TypeVar

import numpy as np

from mirrorkit.config import VerifyConfig, jsonable
from mirrorkit.core.stream import Finding, FloatArray, LogContents, PoseStream
from mirrorkit.core.version import VERSION as __version__
from mirrorkit.prepare.rate import RateEstimate
from mirrorkit.verification.checks import Check

if TYPE_CHECKING:
    from mirrorkit.io.outputs import TrajectoryLike
    from mirrorkit.motion.ik import JointTrajectory
    from mirrorkit.robot.dynamics import Rollout
    from mirrorkit.robot.model import Robot
    from mirrorkit.upsampling.params import UpsampleParams
    from mirrorkit.upsampling.trajectory import UpsampleResult, UpsampleSummary
    from mirrorkit.verification.series import Figured


@dataclass(frozen=True)
class Inspection:
    """A log read, cleaned and timed: what ``mirrorkit info`` shows.

    Attributes:
        contents: What the reader found (format, streams, findings); its ``stream`` is the cleaned
            one, as the raw samples are not kept (on a long log they are a copy of it in memory).
        stream: The selected stream after cleaning.
        rate: Timing statistics of the cleaned stream.
        findings: Reader and cleaning findings, in that order.
        samples_read: How many samples the reader gave (before cleaning).
        poses: False when the stream's positions and orientations were let go
            (:meth:`without_poses`): its ``p`` and ``q`` are then read-only NaN placeholders.
    """

    contents: LogContents
    stream: PoseStream
    rate: RateEstimate
    findings: tuple[Finding, ...]
    samples_read: int
    poses: bool = True

    def without_poses(self) -> Inspection:
        """The same inspection without the stream's positions and orientations (40 MB for a 2-hour
        100 Hz log): what a report needs, its times, validity and statistics, are kept."""
        stream = stream_without_poses(self.stream)
        return dataclasses.replace(
            self, stream=stream, contents=dataclasses.replace(self.contents, stream=stream), poses=False
        )

    def to_json(self) -> dict[str, Any]:
        """The object ``mirrorkit info --json`` prints."""
        s = self.stream
        valid_t = s.t_ns[s.valid]
        duration = float(valid_t[-1] - valid_t[0]) * 1e-9 if valid_t.size else 0.0
        r = self.rate
        return {
            "file": Path(s.source.path).name,
            "format": self.contents.format,
            "streams": [info.to_json() for info in self.contents.streams],
            "selected": s.source.name,
            "frame": s.source.frame,
            "samples": self.samples_read,
            "valid_samples": int(s.valid.sum()),
            "duration_s": round(duration, 6),
            "rate_hz": None if r.rate_hz is None else round(r.rate_hz, 4),
            "message_rate_hz": None if r.message_rate_hz is None else round(r.message_rate_hz, 4),
            "declared_rate_hz": r.declared_rate_hz,
            "jitter_ms": None if r.jitter_ms is None else round(r.jitter_ms, 4),
            "held_samples": r.held_samples,
            "gaps": [g.to_json() for g in r.gaps],
            "holds": [h.to_json() for h in r.holds],
            "findings": [f.to_json() for f in self.findings],
        }


def stream_without_poses(stream: PoseStream) -> PoseStream:
    """``stream`` with read-only NaN placeholders for ``p`` and ``q`` (no memory): anything computed
    from them is NaN, anything written to them fails."""
    n = len(stream)
    return dataclasses.replace(stream, p=np.broadcast_to(np.nan, (n, 3)), q=np.broadcast_to(np.nan, (n, 4)))


R = TypeVar("R", bound="UpsampleSummary")


@dataclass(frozen=True)
class UpsampleRun(Generic[R]):
    """A log up-sampled: the inspection of its input and the up-sampler's result (with the
    trajectory, or only its summary when the trajectory was streamed to a file)."""

    inspection: Inspection
    result: R

    @property
    def findings(self) -> tuple[Finding, ...]:
        return self.inspection.findings + self.result.findings

    def meta(self, params: UpsampleParams) -> dict[str, Any]:
        """Parameters and provenance, stored in the output files."""
        src = self.inspection.stream.source
        return {
            "mirrorkit": __version__,
            "input": {"file": Path(src.path).name, "format": src.format, "stream": src.name},
            "upsample": dataclasses.asdict(params),
            "stats": jsonable(self.result.stats.to_json()),
        }


@dataclass(frozen=True)
class VerifyRun:
    """Everything ``verify-limits`` computed, for the report and the recording.

    Attributes:
        inspection: The input log, read and cleaned (tracker frame).
        targets: The retargeted tracker samples (base frame), the up-sampler's input; None when the
            input was already up-sampled (there are no tracker samples then).
        upsampled: The up-sampler's result, or None (input already a trajectory).
        trajectory: The 1 kHz tool command (base frame).
        robot: The arm.
        joints: The IK solution at every command sample.
        tau: Torques required by inverse dynamics, (M, n) [N·m].
        rollout: The simulated torque-controlled arm following the joints.
        checks: The limit checks.
        config: The parameters in force (with ``place = "auto"``: the placement it chose).
        fit_findings: What fitting the log to the arm noticed (``vertical_axis``, ``placement``).
        lag_s: The simulated arm's lag behind the joint motion [s].
        figured: What the figures draw (:class:`~mirrorkit.verification.series.Figured`).
    """

    inspection: Inspection
    targets: PoseStream | None
    upsampled: UpsampleResult | None
    trajectory: TrajectoryLike
    robot: Robot
    joints: JointTrajectory
    tau: FloatArray
    rollout: Rollout
    checks: tuple[Check, ...]
    config: VerifyConfig
    fit_findings: tuple[Finding, ...] = ()
    lag_s: float = 0.0
    figured: Figured | None = None

    @property
    def passed(self) -> bool:
        return all(c.passed for c in self.checks)

    @property
    def findings(self) -> tuple[Finding, ...]:
        up = self.upsampled.findings if self.upsampled is not None else ()
        return self.inspection.findings + self.fit_findings + up + self.joints.findings

    @property
    def command(self) -> CommandSpan:
        t = self.trajectory.t_ns
        return CommandSpan(int(t.size), int(t[0]) if t.size else None, int(t[-1]) if t.size else None)

    @property
    def torque_saturated_samples(self) -> int:
        return self.rollout.saturated_samples


@dataclass(frozen=True)
class CommandSpan:
    """The command's samples: how many, the first and the last time [ns] (None without samples)."""

    samples: int
    t0_ns: int | None
    t_end_ns: int | None


@dataclass(frozen=True)
class VerifySummary:
    """What ``verify-limits`` found on a log run piece by piece (:func:`verify_streamed`): what the
    report says, without the arrays (those went to the outputs as they were computed).

    Attributes: as :class:`VerifyRun` where they share a name; ``command`` the command's span,
    ``lag_s`` the simulated arm's lag [s], ``torque_saturated_samples`` the samples where one of
    its torques was clipped, ``ik_findings`` what the IK noticed, ``stopped_ns`` the command time
    where a run asked to stop at its first failure did (the end of the piece where a check first
    failed; the checks are those of the command up to there), None when it ran through,
    ``figured`` what the figures draw when it was asked to keep it.
    """

    inspection: Inspection
    upsampled: UpsampleSummary | None
    robot: Robot
    checks: tuple[Check, ...]
    config: VerifyConfig
    fit_findings: tuple[Finding, ...]
    ik_findings: tuple[Finding, ...]
    command: CommandSpan
    lag_s: float
    torque_saturated_samples: int
    stopped_ns: int | None = None
    figured: Figured | None = None

    @property
    def passed(self) -> bool:
        return all(c.passed for c in self.checks)

    @property
    def findings(self) -> tuple[Finding, ...]:
        up = self.upsampled.findings if self.upsampled is not None else ()
        return self.inspection.findings + self.fit_findings + up + self.ik_findings


@dataclass(frozen=True)
class Fitted:
    """A log fitted to the arm: the parameters in force (with ``place = "auto"``, the placement it
    chose), what fitting noticed, and the up-sampler's input (the retargeted tracker samples) or,
    for a log that is already a command, the command itself; the command's sample step [s]."""

    config: VerifyConfig
    findings: tuple[Finding, ...]
    targets: PoseStream | None
    trajectory: TrajectoryLike | None
    step_s: float
    log: PoseStream

    @property
    def upsample(self) -> UpsampleParams:
        """The up-sampler's parameters for :attr:`targets`: those in force, without
        ``max_duration_s``, which :func:`fit` applied to the log already (in its own time)."""
        return dataclasses.replace(self.config.upsample, max_duration_s=None)


@dataclass(frozen=True)
class Suggestion:
    """One searched setting.

    Attributes:
        option: The option searched, e.g. ``"--scale"``.
        passed: A value was found that passes at full rate.
        options: The options to add to the command (``[]`` when nothing passed).
        command: The complete command line that passes, or None.
        message: One sentence: what passes, or why nothing in the range does.
        config_lines: Config lines that do the same (``--place auto``: the chosen transform).
        checked: What the value passed before it was suggested, e.g. ``checked on the whole log
            at 1000 Hz`` (:meth:`mirrorkit.advice._Search.check`); empty when nothing passed.
    """

    option: str
    passed: bool
    options: tuple[str, ...]
    command: str | None
    message: str
    config_lines: tuple[str, ...] = ()
    checked: str = ""

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "option": self.option,
            "passed": self.passed,
            "options": list(self.options),
            "command": self.command,
            "message": self.message,
        }
        if self.config_lines:
            out["config"] = list(self.config_lines)
        if self.checked:
            out["checked"] = self.checked
        return out


@dataclass(frozen=True)
class Advice:
    """The outcome of :func:`advise`.

    Attributes:
        suggestions: One per searched setting, in the order of the module docstring's table.
        previews: Runs made at the preview rate.
        full_runs: Runs made at the full rate.
        preview_rate_hz: The preview rate [Hz].
        preview_stretches: The stretches of the log the previews ran at the end of the search,
            ``(start_s, judged_s, end_s)`` from the log's first stamp [s] (the run-up from start,
            judged from judged_s); empty when they ran the whole log.
    """

    suggestions: tuple[Suggestion, ...]
    previews: int
    full_runs: int
    preview_rate_hz: int
    preview_stretches: tuple[tuple[float, float, float], ...] = ()

    @property
    def passing(self) -> tuple[Suggestion, ...]:
        return tuple(s for s in self.suggestions if s.passed)

    def to_json(self) -> dict[str, Any]:
        return {
            "suggestions": [s.to_json() for s in self.suggestions],
            "previews": self.previews,
            "full_runs": self.full_runs,
            "preview_rate_hz": self.preview_rate_hz,
            "preview_stretches": [list(x) for x in self.preview_stretches],
        }
