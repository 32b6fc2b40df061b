"""The journey of a log, top to bottom: read, clean, estimate the rate, (retarget, upsample, IK,
dynamics, check), write. The only module that knows the order of the stages.
"""

from __future__ import annotations

import collections
import concurrent.futures
import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Generic, Protocol, TypeVar

import numpy as np

from mirrorkit import __version__, checks
from mirrorkit.checks import Check
from mirrorkit.clean import clean
from mirrorkit.config import VerifyConfig, jsonable
from mirrorkit.errors import ConfigError
from mirrorkit.io import read_log
from mirrorkit.rate import RateEstimate, estimate_rate, require_capture_times, timing_findings
from mirrorkit.stream import Finding, FloatArray, IntArray, LogContents, PoseStream, Selection

if TYPE_CHECKING:
    from mirrorkit.dynamics import Rollout, RolloutState
    from mirrorkit.ik import IKState, JointTrajectory
    from mirrorkit.io.outputs import TrajectoryLike
    from mirrorkit.recording import RecordingInfo
    from mirrorkit.robot import Robot
    from mirrorkit.upsampling import UpsampleParams, UpsampleResult, UpsampleSummary


#: :func:`verify_streamed` follows the command this many samples at a time (two pieces in flight:
#: some 30 MB of working arrays, whatever the log's length).
VERIFY_PIECE = 8192

#: :func:`verify` follows the command this many samples at a time (8 s of it, some 0.1 s of
#: compiled work, in calls of tens of milliseconds): a stop signal is honoured between two calls
#: (docs/reliability.md, "Signals"); the pieces give the bits of one.
FOLLOW_PIECE = 8192

#: Formats of commands already up-sampled by ``mirrorkit upsample`` (taken as the command).
UPSAMPLED_FORMATS = ("mirrorkit-csv", "mirrorkit-npz", "mirrorkit-mcap")

#: A progress callback: ``progress(stage, fraction_done)``.
Progress = Callable[[str, float], None]


def _no_progress(stage: str, fraction: float) -> None:
    """The progress callback used when nobody is watching."""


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
        stream = _without_poses(self.stream)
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


def inspect(path: str | Path, selection: Selection | None = None, *, orientation: bool = True) -> Inspection:
    """Read, clean and time the selected stream of a log.

    Args:
        orientation: Whether the orientations will be used; without (``--orientation off``) a
            sample with a position is valid whatever its quaternion holds.
    """
    contents = read_log(path, selection)
    samples_read = len(contents.stream)
    # The raw samples are let go: cleaned in place (own), then replaced by the cleaned ones.
    stream, cleaning = clean(contents.stream, contents.streams, orientation=orientation, own=True)
    contents = dataclasses.replace(contents, stream=stream)
    rate = estimate_rate(stream)
    timing = timing_findings(rate, stream.source, int(np.count_nonzero(stream.valid)))
    return Inspection(contents, stream, rate, contents.findings + cleaning + timing, samples_read)


def _without_poses(stream: PoseStream) -> PoseStream:
    """``stream`` with read-only NaN placeholders for ``p`` and ``q`` (no memory): anything computed
    from them is NaN, anything written to them fails."""
    n = len(stream)
    return dataclasses.replace(stream, p=np.broadcast_to(np.nan, (n, 3)), q=np.broadcast_to(np.nan, (n, 4)))


# ---------------------------------------------------------------------------------------------
# upsample: read → clean → rate → upsample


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


def upsample_log(
    path: str | Path,
    selection: Selection | None,
    params: UpsampleParams,
    *,
    progress: Progress | None = None,
) -> UpsampleRun[UpsampleResult]:
    """Read a log and up-sample its selected stream (hand poses in the tracker frame).

    Args:
        progress: Told the stage and the fraction of this job done.
    """
    from mirrorkit.upsampling import upsample

    report = progress or _no_progress
    report("read", 0.0)
    inspection = inspect(path, selection)
    require_capture_times(inspection.rate, inspection.stream.source)
    result = upsample(inspection.stream, params, progress=lambda f: report("upsample", 0.1 + 0.9 * f))
    report("upsample", 1.0)
    return UpsampleRun(inspection, result)


def upsample_to_file(
    path: str | Path,
    selection: Selection | None,
    params: UpsampleParams,
    output: str | Path,
    *,
    force: bool = False,
    chunk_samples: int | None = None,
    keep_bytes: int | None = None,
    progress: Progress | None = None,
) -> UpsampleRun[UpsampleSummary]:
    """Read a log, up-sample it and write the result to ``output`` (``.csv``, ``.npz``, ``.mcap``),
    streamed in bounded memory whatever the log's length; the file's bytes are those of
    :func:`upsample_log` + :func:`mirrorkit.io.outputs.write_trajectory`.

    Args:
        chunk_samples: Input samples up-sampled at a time (default: 20 s of the log); the output
            does not depend on it.
        keep_bytes: An output of at most this many bytes is computed once and kept in memory until
            written (default :data:`mirrorkit.upsampling.STREAM_KEEP_BYTES`); a longer one is computed
            again piece by piece. The output does not depend on it.

    Raises:
        InputError: as :func:`inspect`. OutputError: as :func:`mirrorkit.io.outputs.open_trajectory`.
    """
    from mirrorkit.io.outputs import check_trajectory_output, open_trajectory
    from mirrorkit.upsampling import STREAM_KEEP_BYTES, StreamedUpsample

    check_trajectory_output(output, force=force, inputs=(path,))
    report = progress or _no_progress
    report("read", 0.0)
    inspection = inspect(path, selection)
    require_capture_times(inspection.rate, inspection.stream.source)
    streamed = StreamedUpsample(inspection.stream, params, chunk_samples=chunk_samples)
    # Counted first (the NPZ writer lays out its file from the count); a short output is kept.
    keep = STREAM_KEEP_BYTES if keep_bytes is None else keep_bytes
    samples = streamed.measure(progress=lambda f: report("upsample", 0.1 + 0.3 * f), keep_bytes=keep)
    with open_trajectory(output, samples, force=force, inputs=(path,)) as out:
        summary = streamed.run(out.write, progress=lambda f: report("write", 0.4 + 0.6 * f))
        run = UpsampleRun(inspection, summary)
        out.finish(run.meta(params))
    report("write", 1.0)
    return run


# ---------------------------------------------------------------------------------------------
# verify-limits: … → retarget → upsample → IK → dynamics → checks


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
    its torques was clipped, ``ik_findings`` what the IK noticed.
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

    @property
    def passed(self) -> bool:
        return all(c.passed for c in self.checks)

    @property
    def findings(self) -> tuple[Finding, ...]:
        up = self.upsampled.findings if self.upsampled is not None else ()
        return self.inspection.findings + self.fit_findings + up + self.ik_findings


def verify(
    path: str | Path,
    selection: Selection | None,
    config: VerifyConfig,
    *,
    keep_stage1: bool = False,
    progress: Progress | None = None,
) -> VerifyRun:
    """Read, retarget, up-sample, solve IK, compute dynamics and check every limit.

    A CSV or NPZ written by ``mirrorkit upsample`` is not up-sampled again: it is retargeted (like a
    raw log, relative to its first sample) and taken as the command.
    """
    report = progress or _no_progress
    report("read", 0.0)
    robot = load_arm(config)
    inspection = inspect(path, selection, orientation=config.calibration.uses_orientation)
    return verify_inspection(inspection, robot, config, keep_stage1=keep_stage1, progress=report)


def load_arm(config: VerifyConfig) -> Robot:
    """The arm of the ``[robot]`` and ``[limits]`` tables: one that can follow a 6-D pose.

    Raises:
        ModelError: as :func:`mirrorkit.robot.load_robot` and :func:`mirrorkit.robot.require_pose_arm`.
    """
    from mirrorkit.robot import load_robot, require_pose_arm

    robot = load_robot(
        config.robot.name,
        ee_frame=config.robot.ee_frame,
        srdf=config.robot.srdf,
        home=config.robot.home,
        limits_profile=config.robot.limits_profile,
        limits=config.limit_overrides or None,
        payload=config.robot.payload,
    )
    require_pose_arm(robot)
    return robot


def verify_inspection(
    inspection: Inspection,
    robot: Robot,
    config: VerifyConfig,
    *,
    keep_stage1: bool = False,
    progress: Progress | None = None,
) -> VerifyRun:
    """:func:`verify` of a log already read and cleaned, on a loaded arm (the advice search runs
    it again and again with other settings)."""
    from mirrorkit.upsampling import upsample
    from mirrorkit.verdict import Verdict

    report = progress or _no_progress
    fitted = fit(inspection, robot, config)
    config = fitted.config
    upsampled: UpsampleResult | None = None
    if fitted.trajectory is not None:
        trajectory = fitted.trajectory
    else:
        assert fitted.targets is not None
        upsampled = upsample(
            fitted.targets,
            fitted.upsample,
            keep_stage1=keep_stage1,
            progress=lambda f: report("upsample", 0.2 * f),
        )
        trajectory = upsampled.trajectory
    # Stage weights below are the measured shares of the work (docs/performance.md): IK ~45 %,
    # the rollout ~45 %, the rest small.
    report("ik", 0.2)
    motion = JointMotion(robot, config, fitted.step_s)
    verdict = Verdict(robot, config)
    # Followed and checked a piece at a time (a stop signal waits for one piece at most), the
    # pieces gathered whole for the report's figures and the recording.
    whole = WholeMotion(int(trajectory.t_ns.size))
    m = max(int(trajectory.t_ns.size), 1)  # an empty command is one empty piece
    for a in range(0, m, FOLLOW_PIECE):
        piece = _piece(trajectory, slice(a, a + FOLLOW_PIECE))
        joints, tau, sim = motion.follow(piece)
        verdict.add(piece, joints, tau, sim)
        whole.add(joints, tau, sim)
        report("ik", 0.2 + 0.75 * min(a + FOLLOW_PIECE, m) / m)
    joints, tau, sim = whole.result(motion)
    coverage = input_coverage(inspection, upsampled, fitted)
    lag = motion.lag_s()
    checks = (coverage, *verdict.checks(lag))
    report("checks", 1.0)
    return VerifyRun(
        inspection,
        fitted.targets,
        upsampled,
        trajectory,
        robot,
        joints,
        tau,
        sim,
        checks,
        config,
        fitted.findings,
        lag,
    )


def verify_streamed(
    path: str | Path,
    selection: Selection | None,
    config: VerifyConfig,
    *,
    joints_out: JointsSink | None = None,
    recording: PieceSink | None = None,
    keep_stage1: bool = False,
    chunk_samples: int | None = None,
    progress: Progress | None = None,
) -> VerifySummary:
    """:func:`verify`, piece by piece, in memory bounded whatever the log's length: the command is
    up-sampled, followed, simulated and checked a piece at a time, and its joint motion handed to
    ``joints_out`` (and every piece to ``recording``) as it comes. The checks (and so the report)
    are the same bits as :func:`verify`'s. Once the log is fitted to the arm, the poses as read are
    let go (the summary's inspection is :meth:`Inspection.without_poses`; :func:`with_poses` reads
    them again, for the advice).

    Args:
        joints_out: Takes each piece's joint motion: ``write(t_ns, q, dq, tau)``.
        recording: Told the fitted log before the first piece, then takes every piece of the
            command with its joint motion and torques (:class:`PieceSink`).
        keep_stage1: The pieces hold the up-sampler's SLERP stage (as :func:`verify`).
        chunk_samples: Input samples up-sampled at a time (default: 20 s of the log); nothing
            depends on it.
    """
    report = progress or _no_progress
    report("read", 0.0)
    robot = load_arm(config)
    inspection = inspect(path, selection, orientation=config.calibration.uses_orientation)
    return verify_inspection_streamed(
        inspection,
        robot,
        config,
        joints_out=joints_out,
        recording=recording,
        keep_stage1=keep_stage1,
        chunk_samples=chunk_samples,
        progress=progress,
    )


def verify_inspection_streamed(
    inspection: Inspection,
    robot: Robot,
    config: VerifyConfig,
    *,
    joints_out: JointsSink | None = None,
    recording: PieceSink | None = None,
    keep_stage1: bool = False,
    chunk_samples: int | None = None,
    progress: Progress | None = None,
) -> VerifySummary:
    """:func:`verify_streamed` of a log already read and cleaned, on a loaded arm (the advice
    search runs it again and again with other settings, in bounded memory); ``inspection`` is left
    as it is."""
    from mirrorkit.upsampling import STREAM_MAX_TICKS, StreamedUpsample, Trajectory
    from mirrorkit.verdict import Verdict

    report = progress or _no_progress
    fitted = fit(inspection, robot, config)
    config = fitted.config
    if recording is not None:
        recording.start(inspection, robot, fitted)
    # From here on the log's times and validity are what is used (the up-sampler takes the
    # retargeted targets): its poses as read are let go, 40 MB for 2 hours at 100 Hz.
    inspection = inspection.without_poses()
    fitted = dataclasses.replace(fitted, log=_without_poses(fitted.log))
    motion = JointMotion(robot, config, fitted.step_s)
    verdict = Verdict(robot, config)
    samples, first, last = 0, None, None

    def output(piece: TrajectoryLike, joints: JointTrajectory, tau: FloatArray) -> None:
        """The third stage of a piece: the joints file and the recording."""
        if joints_out is not None:
            joints_out.write(joints.t_ns, joints.q, joints.dq, tau)
        if recording is not None:
            recording.add(piece, joints, tau)

    def finish(piece: TrajectoryLike, joints: JointTrajectory) -> None:
        """The second stage of a piece: dynamics and checks; then its output, in the third."""
        nonlocal samples, first, last
        tau, sim = motion.simulate(joints)
        verdict.add(piece, joints, tau, sim)
        if joints_out is not None or recording is not None:
            written.append(out_pool.submit(output, piece, joints, tau))
            while len(written) > 1:
                written.popleft().result()
        samples += int(piece.t_ns.size)
        first = int(piece.t_ns[0]) if first is None else first
        last = int(piece.t_ns[-1])

    # Three stages on the two cores: the IK of a piece runs while the dynamics and checks of the
    # one before do, and the output of the one before that (the compiled kernels release the GIL).
    # Each stage takes the pieces in order, so the bits are those of one piece after the other.
    pool = concurrent.futures.ThreadPoolExecutor(max_workers=1)
    out_pool = concurrent.futures.ThreadPoolExecutor(max_workers=1)
    pending: collections.deque[concurrent.futures.Future[None]] = collections.deque()
    written: collections.deque[concurrent.futures.Future[None]] = collections.deque()

    def drain() -> None:
        """Wait for the pieces in the later stages (their errors are raised here), then stop them."""
        try:
            while pending:
                pending.popleft().result()
        finally:
            pool.shutdown()
            try:
                while written:
                    written.popleft().result()
            finally:
                out_pool.shutdown()

    def take(piece: TrajectoryLike) -> None:
        for a in range(0, int(piece.t_ns.size), VERIFY_PIECE):
            sl = slice(a, a + VERIFY_PIECE)
            p_slerp, q_slerp = getattr(piece, "p_slerp", None), getattr(piece, "q_slerp", None)
            part = Trajectory(
                piece.t_ns[sl],
                piece.p[sl],
                piece.q[sl],
                piece.v[sl],
                piece.w[sl],
                None if p_slerp is None else p_slerp[sl],
                None if q_slerp is None else q_slerp[sl],
            )
            joints = motion.solve(part)
            pending.append(pool.submit(finish, part, joints))
            while len(pending) > 1:
                pending.popleft().result()

    upsampled: UpsampleSummary | None = None
    if fitted.trajectory is not None:
        tr = fitted.trajectory
        try:
            for a in range(0, int(tr.t_ns.size), STREAM_MAX_TICKS):
                sl = slice(a, a + STREAM_MAX_TICKS)
                take(Trajectory(tr.t_ns[sl], tr.p[sl], tr.q[sl], tr.v[sl], tr.w[sl]))
        finally:
            drain()
    else:
        assert fitted.targets is not None
        streamed = StreamedUpsample(
            fitted.targets, fitted.upsample, chunk_samples=chunk_samples, keep_stage1=keep_stage1
        )
        streamed.measure(progress=lambda f: report("upsample", 0.05 * f))
        try:
            upsampled = streamed.run(take, progress=lambda f: report("verify", 0.05 + 0.9 * f))
        finally:
            drain()
    report("checks", 0.95)
    coverage = input_coverage(inspection, upsampled, fitted)
    lag = motion.lag_s()
    checks = (coverage, *verdict.checks(lag))
    report("checks", 1.0)
    return VerifySummary(
        inspection,
        upsampled,
        robot,
        checks,
        config,
        fitted.findings,
        motion.findings.findings(),
        CommandSpan(samples, first, last),
        lag,
        motion.saturated,
    )


def with_poses(run: VerifySummary, path: str | Path, selection: Selection | None) -> VerifySummary:
    """``run`` of :func:`verify_streamed` with the log read again whole, poses and all (for the
    advice, which runs the log again with other settings): the same inspection as the run's before
    it let the poses go."""
    inspection = inspect(path, selection, orientation=run.config.calibration.uses_orientation)
    return dataclasses.replace(run, inspection=inspection)


class JointsSink(Protocol):
    """Where :func:`verify_streamed` hands the joint motion, piece by piece."""

    def write(self, t_ns: IntArray, q: FloatArray, dq: FloatArray, tau: FloatArray) -> None: ...


class PieceSink(Protocol):
    """Where :func:`verify_streamed` hands everything it computes, piece by piece (the recording
    of :func:`render_streamed`)."""

    def start(self, inspection: Inspection, robot: Robot, fitted: Fitted) -> None:
        """The log read and fitted to the arm, before the first piece."""

    def add(self, command: TrajectoryLike, joints: JointTrajectory, tau: FloatArray) -> None:
        """The next piece of the command, its joint motion and its torques (M, n) [N·m]."""


def render_streamed(
    path: str | Path,
    selection: Selection | None,
    config: VerifyConfig,
    output: Path,
    *,
    rate_3d_hz: float | None = None,
    chunk_samples: int | None = None,
    progress: Progress | None = None,
) -> tuple[VerifySummary, RecordingInfo]:
    """:func:`verify_streamed` with the SLERP stage, every piece logged to a rerun recording written
    to ``output`` as it comes (the caller makes the file atomic): bounded memory whatever the log's
    length, and the data of :func:`mirrorkit.recording.write_recording` of :func:`verify`'s run.

    Returns:
        What :func:`verify_streamed` found, and what :func:`mirrorkit.recording.write_recording` says
        of the file.

    Raises:
        ConfigError: ``rate_3d_hz`` out of range (before any work). ModelError, InputError,
        OSError: as :func:`verify_streamed` and :func:`mirrorkit.recording.write_recording`.
    """
    from mirrorkit.recording import RecordingWriter

    with RecordingWriter(output, rate_3d_hz=rate_3d_hz) as recording:
        summary = verify_streamed(
            path,
            selection,
            config,
            recording=recording,
            keep_stage1=True,
            chunk_samples=chunk_samples,
            progress=progress,
        )
        return summary, recording.finish(summary.findings, summary.checks)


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


def fit(inspection: Inspection, robot: Robot, config: VerifyConfig) -> Fitted:
    """Retarget a log to the arm (placing it first with ``place = "auto"``)."""
    from mirrorkit.placement import place
    from mirrorkit.retarget import retarget, velocities, vertical_axis_finding
    from mirrorkit.upsampling import Trajectory, first_part

    calibration = config.calibration
    hint = vertical_axis_finding(inspection.stream, calibration)
    findings: tuple[Finding, ...] = () if hint is None else (hint,)
    if calibration.place == "auto":
        placement = place(inspection.stream, robot, calibration)
        calibration = placement.calibration
        config = dataclasses.replace(config, calibration=calibration)
        findings += (placement.finding(),)
    # max_duration_s counts the log's own seconds: cut before retargeting, where --time-scale
    # stretches the times, so a slower replay checks the same stretch of the recording.
    stream, truncated = first_part(inspection.stream, config.upsample)
    if truncated is not None:
        findings += (truncated,)
    home_p, home_q = robot.home_pose()
    command = retarget(stream, calibration, home_p=home_p, home_q=home_q)
    if inspection.contents.format not in UPSAMPLED_FORMATS:
        return Fitted(config, findings, command, None, config.upsample.period_ns * 1e-9, stream)
    # Already up-sampled (in the tracker frame): map it to the base frame as it is. The map is
    # rigid times the scale, so the velocities are the differences of the mapped poses.
    if calibration.time_scale != 1.0:
        raise ConfigError(
            "time_scale applies to a tracker log, not to a command that is already up-sampled",
            path=inspection.stream.source.path,
            hint="give verify-limits the original log with --time-scale",
        )
    v, w = velocities(command.t_ns, command.p, command.q)
    t = command.t_ns
    step_s = float(t[-1] - t[0]) * 1e-9 / (t.size - 1) if t.size > 1 else config.upsample.period_ns * 1e-9
    return Fitted(config, findings, None, Trajectory(t, command.p, command.q, v, w), step_s, stream)


class JointMotion:
    """The command's joint motion (the IK), its torques (RNEA) and the simulated arm following
    it, piece by piece: :meth:`follow` the pieces in order; the solver's and the simulation's state
    carry over, so any pieces give the same bits.

    Args:
        robot: The arm.
        config: The IK, impedance and check parameters.
        step_s: The command's sample step [s] (for the simulated arm's lag).
    """

    def __init__(self, robot: Robot, config: VerifyConfig, step_s: float) -> None:
        from mirrorkit.dynamics import VelocityLag
        from mirrorkit.ik import IKFindings

        self.robot, self.config = robot, config
        self.findings = IKFindings(robot, config.ik)
        self.saturated = 0
        self._lag = VelocityLag(step_s, config.impedance.max_lag_s)
        self._m = 0
        self._ik: IKState | None = None
        self._sim: RolloutState | None = None

    def follow(self, traj: TrajectoryLike) -> tuple[JointTrajectory, FloatArray, Rollout]:
        """The next piece of the command: its joint motion, torques (M, n) [N·m] and simulated arm."""
        joints = self.solve(traj)
        return (joints, *self.simulate(joints))

    def solve(self, traj: TrajectoryLike) -> JointTrajectory:
        """The joint motion of the next piece of the command (the IK)."""
        from mirrorkit.ik import solve_ik

        joints = solve_ik(
            self.robot,
            traj.t_ns,
            traj.p,
            traj.q,
            twist=np.hstack([traj.v, traj.w]),
            params=self.config.ik,
            state=self._ik,
            position_margin_rad=self.config.checks.joint_margin_rad,
        )
        self._ik = joints.state
        self.findings.add(joints)
        return joints

    def simulate(self, joints: JointTrajectory) -> tuple[FloatArray, Rollout]:
        """The torques of the next piece of the joint motion (RNEA) and the simulated arm following
        it (pieces in order, as :meth:`solve` gave them)."""
        from mirrorkit.dynamics import inverse_dynamics, rollout

        tau = inverse_dynamics(self.robot, joints.q, joints.dq, joints.ddq)
        sim = rollout(
            self.robot,
            joints.t_ns,
            joints.q,
            joints.dq,
            joints.ddq,
            params=self.config.impedance,
            state=self._sim,
            lag=False,
            pose_d=(joints.tool_p, joints.tool_q),
        )
        self._sim = sim.state
        self.saturated += sim.saturated_samples
        self._lag.feed(joints.dq, sim.dq)
        self._m += joints.t_ns.size
        return tau, sim

    def lag_s(self) -> float:
        """The simulated arm's lag behind the joint motion over everything followed [s]."""
        return self._lag.result() if self._m >= 3 else 0.0


def _piece(traj: TrajectoryLike, sl: slice) -> TrajectoryLike:
    """The samples ``sl`` of a command, as the IK and the checks take them (views, no copy)."""
    from mirrorkit.upsampling import Trajectory

    return Trajectory(traj.t_ns[sl], traj.p[sl], traj.q[sl], traj.v[sl], traj.w[sl])


class WholeMotion:
    """The joint motion, torques and simulated arm of a whole command, from the pieces
    :meth:`JointMotion.follow` gave in order: each piece is copied into arrays of the whole as it
    comes, so that the whole and one piece are in memory, never the pieces and their concatenation.

    Args:
        samples: The command's samples, M.
    """

    #: The fields of a :class:`~mirrorkit.ik.JointTrajectory` that do not hold one row per sample.
    JOINTS_NOT_ROWS = ("findings", "state")
    #: The fields of a :class:`~mirrorkit.dynamics.Rollout` that hold one row per sample.
    ROLLOUT_ROWS = ("t_ns", "q", "dq", "tau", "tracking_error_rad", "tracking_error_mm", "tracking_error_deg")

    def __init__(self, samples: int) -> None:
        self.samples = samples
        self._rows: dict[tuple[str, str], np.ndarray] = {}  # (part, field): the whole's rows
        self._at = 0
        self._saturated = 0
        self._last: tuple[JointTrajectory, Rollout] | None = None

    def add(self, joints: JointTrajectory, tau: FloatArray, sim: Rollout) -> None:
        """The next piece."""
        a, b = self._at, self._at + len(joints)
        pieces = [(("tau", "tau"), tau)]
        pieces += [
            (("joints", f.name), getattr(joints, f.name))
            for f in dataclasses.fields(joints)
            if f.name not in self.JOINTS_NOT_ROWS
        ]
        pieces += [(("sim", name), getattr(sim, name)) for name in self.ROLLOUT_ROWS]
        for key, x in pieces:
            if key not in self._rows:
                self._rows[key] = np.empty((self.samples, *x.shape[1:]), dtype=x.dtype)
            self._rows[key][a:b] = x
        self._at, self._saturated, self._last = b, self._saturated + sim.saturated_samples, (joints, sim)

    def result(self, motion: JointMotion) -> tuple[JointTrajectory, FloatArray, Rollout]:
        """The whole: joint motion (with the findings of ``motion``), torques (M, n) [N·m] and
        simulated arm, as :meth:`JointMotion.follow` of the command in one piece gives them."""
        assert self._last is not None and self._at == self.samples, "the pieces do not make the command"
        joints, sim = self._last

        def part(name: str) -> dict[str, Any]:
            return {field: x for (of, field), x in self._rows.items() if of == name}

        return (
            dataclasses.replace(joints, **part("joints"), findings=motion.findings.findings()),
            self._rows["tau", "tau"],
            dataclasses.replace(sim, **part("sim"), saturated_samples=self._saturated),
        )


def input_coverage(
    inspection: Inspection, upsampled: UpsampleResult | UpsampleSummary | None, fitted: Fitted
) -> Check:
    """The ``input_coverage`` check of a log: its accepted samples (valid, not rejected as
    outliers) cover the duration of the log, at a plausible rate. With ``max_duration_s`` given on
    the command line (:attr:`VerifyConfig.part_asked`), the duration of the part checked; from the
    config file alone, the whole log's (the samples left out are not accepted)."""
    stream = fitted.log
    # The up-sampler saw the targets: the same samples in the same order, their stamps stretched
    # by ``time_scale``.
    seen = stream.t_ns if fitted.targets is None else fitted.targets.t_ns
    accepted = stream.valid
    if upsampled is not None:
        accepted = accepted & ~np.isin(seen, upsampled.rejected_t_ns)
    whole = inspection.stream
    clock = whole.source.clock
    if fitted.config.part_asked or len(whole) == len(stream):
        return checks.input_coverage(stream.t_ns, accepted, inspection.rate.rate_hz, clock=clock)
    # The part is the log's first samples (upsample.first_part).
    left_out = np.zeros(len(whole) - len(stream), dtype=bool)
    return checks.input_coverage(
        whole.t_ns,
        np.concatenate([accepted, left_out]),
        inspection.rate.rate_hz,
        cut_s=fitted.config.upsample.max_duration_s,
        clock=clock,
    )
