"""The journey of a log, top to bottom: read, clean, estimate the rate, (retarget, upsample, IK,
dynamics, check), write. The only module that knows the order of the stages.

Three stages are imported by the functions that need them, for the commands that do without: the
arm (:mod:`mirrorkit.robot.model`, the placement: pinocchio and numba, ~0.3 s) and the verdict
(numba, ~0.2 s), which ``upsample`` and ``info`` never load (``upsample`` loads numba with the
up-sampler's kernel only), and the recording's writer (:mod:`mirrorkit.reporting.recording`, some
10 ms), which only ``render`` needs.
"""

from __future__ import annotations

import collections
import concurrent.futures
import dataclasses
import itertools
from collections.abc import Callable, Collection, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Protocol

import numpy as np

from mirrorkit.config import VerifyConfig
from mirrorkit.core.errors import ConfigError
from mirrorkit.core.stream import Finding, FloatArray, IntArray, Selection, collapse
from mirrorkit.follow import JointMotion, WholeMotion, input_coverage, piece_of
from mirrorkit.io import read_log
from mirrorkit.io.outputs import check_trajectory_output, open_trajectory
from mirrorkit.motion.retarget import retarget, velocities, vertical_axis_finding
from mirrorkit.prepare.clean import clean
from mirrorkit.prepare.rate import estimate_rate, require_capture_times, timing_findings
from mirrorkit.results import (
    CommandSpan,
    Fitted,
    Inspection,
    UpsampleRun,
    VerifyRun,
    VerifySummary,
    stream_without_poses,
)
from mirrorkit.upsampling.outliers import gate_outliers
from mirrorkit.upsampling.params import UpsampleParams
from mirrorkit.upsampling.streamed import STREAM_KEEP_BYTES, STREAM_MAX_TICKS, StreamedUpsample
from mirrorkit.upsampling.trajectory import Trajectory
from mirrorkit.upsampling.upsampler import first_part, upsample, upsampled_command

if TYPE_CHECKING:
    from mirrorkit.io.outputs import TrajectoryLike
    from mirrorkit.motion.ik import JointTrajectory
    from mirrorkit.reporting.recording import RecordingInfo
    from mirrorkit.robot.model import Robot
    from mirrorkit.upsampling.trajectory import UpsampleResult, UpsampleSummary


#: :func:`verify_streamed` follows the command this many samples at a time (two pieces in flight:
#: some 30 MB of working arrays, whatever the log's length).
VERIFY_PIECE = 8192

#: :func:`verify_streamed` keeps a command of at most this many bytes from the up-sampler's counting
#: run instead of computing it twice more (32 MiB: 5 minutes at 1 kHz, 50 at the advice's 100 Hz).
VERIFY_KEEP_BYTES = 32 * 2**20

#: :func:`verify` follows the command this many samples at a time (8 s of it, some 0.1 s of
#: compiled work, in calls of tens of milliseconds): a stop signal is honoured between two calls
#: (docs/reliability.md, "Signals"); the pieces give the bits of one.
FOLLOW_PIECE = 8192

#: :func:`verify_stretches` up-samples each stretch with the targets this long past its end [s],
#: and judges it up to its end.
STRETCH_RUN_OUT_S = 1.0

#: Formats of commands already up-sampled by ``mirrorkit upsample`` (taken as the command).
UPSAMPLED_FORMATS = ("mirrorkit-csv", "mirrorkit-npz", "mirrorkit-mcap")

#: A progress callback: ``progress(stage, fraction_done)``.
Progress = Callable[[str, float], None]


def _no_progress(stage: str, fraction: float) -> None:
    """The progress callback used when nobody is watching."""


def inspect(
    path: str | Path, selection: Selection | None = None, *, orientation: bool = True, outliers: bool = False
) -> Inspection:
    """Read, clean and time the selected stream of a log.

    Args:
        orientation: Whether the orientations will be used; without (``--orientation off``) a
            sample with a position is valid whatever its quaternion holds.
        outliers: Also the ``outlier`` findings the up-sampler would give the stream with its
            default gate (``info``: :func:`mirrorkit.upsampling.outliers.gate_outliers`).
    """
    contents = read_log(path, selection)
    samples_read = len(contents.stream)
    # The raw samples are let go: cleaned in place (own), then replaced by the cleaned ones.
    stream, cleaning = clean(contents.stream, contents.streams, orientation=orientation, own=True)
    contents = dataclasses.replace(contents, stream=stream)
    rate = estimate_rate(stream)
    timing = timing_findings(rate, stream.source, int(np.count_nonzero(stream.valid)))
    if outliers:
        timing += collapse(gate_outliers(stream, UpsampleParams()))
    return Inspection(contents, stream, rate, contents.findings + cleaning + timing, samples_read)


# ---------------------------------------------------------------------------------------------
# upsample: read → clean → rate → upsample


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
            written (default :data:`mirrorkit.upsampling.streamed.STREAM_KEEP_BYTES`); a longer one is
            computed again piece by piece. The output does not depend on it.

    Raises:
        InputError: as :func:`inspect`. OutputError: as :func:`mirrorkit.io.outputs.open_trajectory`.
    """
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


def verify(
    path: str | Path,
    selection: Selection | None,
    config: VerifyConfig,
    *,
    keep_stage1: bool = False,
    progress: Progress | None = None,
) -> VerifyRun:
    """Read, retarget, up-sample, solve IK, compute dynamics and check every limit, keeping the
    whole run's arrays (for the Python API, ``mirrorkit.verify``: a notebook uses them). The
    command line runs :func:`verify_streamed` instead, in bounded memory: its checks, report and
    figures are the same bytes.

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
        ModelError: as :func:`mirrorkit.robot.model.load_robot` and
            :func:`mirrorkit.robot.model.require_pose_arm`.
    """
    from mirrorkit.robot.model import load_robot, require_pose_arm  # see the module's docstring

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
    from mirrorkit.verification.verdict import Verdict  # see the module's docstring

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
    verdict.keep_figures(int(trajectory.t_ns.size))
    # Followed and checked a piece at a time (a stop signal waits for one piece at most), the
    # pieces gathered whole for the report's figures and the recording.
    whole = WholeMotion(int(trajectory.t_ns.size))
    m = max(int(trajectory.t_ns.size), 1)  # an empty command is one empty piece
    for a in range(0, m, FOLLOW_PIECE):
        piece = piece_of(trajectory, slice(a, a + FOLLOW_PIECE))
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
        verdict.figures.result() if verdict.figures is not None else None,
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
    keep_poses: bool = False,
    figures: bool = False,
    progress: Progress | None = None,
) -> VerifySummary:
    """:func:`verify`, piece by piece, in memory bounded whatever the log's length: the command is
    up-sampled, followed, simulated and checked a piece at a time, and its joint motion handed to
    ``joints_out`` (and every piece to ``recording``) as it comes. The checks (and so the report)
    are the same bits as :func:`verify`'s. Once the log is fitted to the arm, the poses as read are
    let go (the summary's inspection is :meth:`Inspection.without_poses`), unless ``keep_poses``
    (for the advice; :func:`with_poses` reads them again for a run that let them go).

    Args:
        joints_out: Takes each piece's joint motion: ``write(t_ns, q, dq, tau)``.
        recording: Told the fitted log before the first piece, then takes every piece of the
            command with its joint motion and torques (:class:`PieceSink`).
        keep_stage1: The pieces hold the up-sampler's SLERP stage (as :func:`verify`).
        chunk_samples: Input samples up-sampled at a time (default: 20 s of the log); nothing
            depends on it.
        keep_poses: Keep the poses as read in the summary's inspection (for the advice, which
            runs the log again: 56 bytes a sample, 40 MB for 2 hours at 100 Hz).
        figures: Keep what the figures draw (:attr:`VerifySummary.figured`; about 1 MB).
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
        keep_poses=keep_poses,
        figures=figures,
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
    stop_at_failure: bool = False,
    not_judged: Collection[str] = (),
    simulated: bool = True,
    keep_poses: bool = False,
    figures: bool = False,
    progress: Progress | None = None,
) -> VerifySummary:
    """:func:`verify_streamed` of a log already read and cleaned, on a loaded arm (the advice
    search runs it again and again with other settings, in bounded memory); ``inspection`` is left
    as it is.

    Args:
        stop_at_failure: Stop after the first piece where a check (but those ``not_judged``) has
            failed, for a run that is only judged pass or fail (the advice's): a failed check
            stays failed, so the verdict is the whole run's; the values are those of the command
            up to there (:attr:`VerifySummary.stopped_ns`).
        simulated: Simulate the arm; without (the advice's previews), the checks have no
            ``tracking_error`` (:class:`~mirrorkit.verification.verdict.Verdict`).
        keep_poses: As :func:`verify_streamed`'s.
        figures: Keep what the figures draw (:attr:`VerifySummary.figured`), decimated as it
            goes: memory bounded whatever the log's length, the same figures as :func:`verify`'s.
    """
    from mirrorkit.verification.verdict import Verdict  # see the module's docstring

    if stop_at_failure and (joints_out is not None or recording is not None or figures):
        raise ValueError("a run that stops at its first failure writes no joints file, recording or figures")
    report = progress or _no_progress
    fitted = fit(inspection, robot, config)
    config = fitted.config
    if recording is not None:
        recording.start(inspection, robot, fitted)
    # From here on the log's times and validity are what is used (the up-sampler takes the
    # retargeted targets): its poses as read are let go, 40 MB for 2 hours at 100 Hz (unless the
    # advice will run the log again: keep_poses).
    if not keep_poses:
        inspection = inspection.without_poses()
    fitted = dataclasses.replace(fitted, log=stream_without_poses(fitted.log))
    motion = JointMotion(robot, config, fitted.step_s, simulated=simulated)
    verdict = Verdict(robot, config, simulated=simulated)
    samples, first, last = 0, None, None
    stopped: int | None = None

    def output(piece: TrajectoryLike, joints: JointTrajectory, tau: FloatArray) -> None:
        """The third stage of a piece: the joints file and the recording."""
        if joints_out is not None:
            joints_out.write(joints.t_ns, joints.q, joints.dq, tau)
        if recording is not None:
            recording.add(piece, joints, tau)

    def finish(piece: TrajectoryLike, joints: JointTrajectory) -> None:
        """The second stage of a piece: dynamics and checks; then its output, in the third."""
        nonlocal samples, first, last, stopped
        if stopped is not None:  # the pieces in flight when the run stopped: not checked
            return
        tau, sim = motion.simulate(joints)
        verdict.add(piece, joints, tau, sim)
        if stop_at_failure and verdict.failed(not_judged):
            stopped = int(piece.t_ns[-1])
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
            if stopped is not None:
                raise _Stopped
            part = _slice(piece, slice(a, a + VERIFY_PIECE))
            joints = motion.solve(part)
            pending.append(pool.submit(finish, part, joints))
            while len(pending) > 1:
                pending.popleft().result()

    upsampled: UpsampleSummary | None = None
    if fitted.trajectory is not None:
        tr = fitted.trajectory
        if figures:
            verdict.keep_figures(int(tr.t_ns.size))
        try:
            for a in range(0, int(tr.t_ns.size), STREAM_MAX_TICKS):
                sl = slice(a, a + STREAM_MAX_TICKS)
                take(Trajectory(tr.t_ns[sl], tr.p[sl], tr.q[sl], tr.v[sl], tr.w[sl]))
        except _Stopped:
            pass
        finally:
            drain()
    else:
        assert fitted.targets is not None
        streamed = StreamedUpsample(
            fitted.targets, fitted.upsample, chunk_samples=chunk_samples, keep_stage1=keep_stage1
        )
        keep = 0 if keep_stage1 else VERIFY_KEEP_BYTES
        count = streamed.measure(progress=lambda f: report("upsample", 0.05 * f), keep_bytes=keep)
        if figures:
            verdict.keep_figures(count)
        try:
            upsampled = streamed.run(take, progress=lambda f: report("verify", 0.05 + 0.9 * f))
        except _Stopped:
            pass  # the up-sampler's summary is the whole command's: there is none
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
        # A stopped run solved a piece or two beyond the stop: what the IK noticed is not said.
        motion.findings.findings() if stopped is None else (),
        CommandSpan(samples, first, last),
        lag,
        motion.saturated,
        stopped,
        verdict.figures.result() if verdict.figures is not None else None,
    )


@dataclass(frozen=True)
class Stretch:
    """A stretch of a log to run alone (:func:`verify_stretches`): from ``start_ns`` (the run-up:
    the arm starts there, at rest), judged from ``judged_ns`` to ``end_ns``; times of the log as
    read [ns]."""

    start_ns: int
    judged_ns: int
    end_ns: int


def verify_stretches(
    inspection: Inspection,
    robot: Robot,
    config: VerifyConfig,
    stretches: Sequence[Stretch],
    *,
    not_judged: Collection[str] = (),
    simulated: bool = True,
) -> VerifySummary:
    """The checks of the command of some stretches of a log only, each run alone: the log is
    fitted to the arm whole (the anchor, the placement and the time scale are the whole run's),
    then each stretch's targets are up-sampled, and the arm starts at the stretch's first target
    at rest (a static IK solve from home), and follows it through the run-up, unjudged, and the
    judged part. A run-up of a few seconds brings the up-sampler and the arm to where the whole
    run has them, as far as the command decides it (not in the arm's null space): an estimate
    of the whole run on those stretches, at a small part of its cost, for the advice's search.

    A stretch is up-sampled with the targets up to :data:`STRETCH_RUN_OUT_S` past its end, so
    that the up-sampler's stop after its last target (which the whole run does not make there)
    falls after the judged part. Judged pass or fail: it stops at the first stretch where a check
    (but those ``not_judged``) fails, and its checks are that stretch's (those of the last
    stretch when all pass); ``simulated`` is :func:`verify_inspection_streamed`'s;
    ``input_coverage`` is the whole log's. The up-sampler's summary is not kept (``upsampled`` is
    None). Where no stretch holds a sample to judge, the whole log is run
    (:func:`verify_inspection_streamed`, stopping at its first failure). Not for a log that is
    already a command (``UPSAMPLED_FORMATS``).
    """
    from mirrorkit.verification.verdict import Verdict  # see the module's docstring

    given = config
    fitted = fit(inspection, robot, config)
    config = fitted.config
    if fitted.targets is None:
        raise ValueError("verify_stretches runs the up-sampler: give it a tracker log, not a command")
    log_t, targets = fitted.log.t_ns, fitted.targets
    runs: list[tuple[JointMotion, Verdict]] = []  # one arm and its checks per stretch
    samples, first, last, stopped, stopped_in = 0, None, None, None, None

    def pieces() -> Iterator[tuple[int, Trajectory, bool]]:
        """Each stretch's command, piece by piece: (its index in ``runs``, the piece, judged)."""
        for stretch in stretches:
            # The targets up to STRETCH_RUN_OUT_S past the end: the up-sampler's wind-down after
            # its last target (a stop that the whole run does not make) falls beyond the judged part.
            inside = (log_t >= stretch.start_ns) & (log_t <= stretch.end_ns + round(STRETCH_RUN_OUT_S * 1e9))
            part = targets.take(inside)
            if np.count_nonzero(part.valid) < 2:
                continue
            # The judged part in the command's time (stretched by the time scale as the targets are).
            within = log_t[inside]
            at = min(int(np.searchsorted(within, stretch.judged_ns)), len(part) - 1)
            to = max(int(np.searchsorted(within, stretch.end_ns, side="right")) - 1, 0)
            command = upsampled_command(part, fitted.upsample)
            split = int(np.searchsorted(command.t_ns, int(part.t_ns[at])))
            stop = int(np.searchsorted(command.t_ns, int(part.t_ns[to]), side="right"))
            if split >= stop:
                continue
            motion = JointMotion(robot, config, fitted.step_s, simulated=simulated)
            runs.append((motion, Verdict(robot, config, simulated=simulated)))
            edges = sorted({0, split, *range(0, stop, VERIFY_PIECE), stop})
            for a, b in itertools.pairwise(edges):
                yield len(runs) - 1, _slice(command, slice(a, b)), a >= split

    def finish(k: int, piece: Trajectory, joints: JointTrajectory, judged: bool) -> None:
        """The dynamics and checks of a piece (the arm of its stretch carries on through it)."""
        nonlocal samples, first, last, stopped, stopped_in
        if stopped is not None:
            return
        motion, verdict = runs[k]
        tau, sim = motion.simulate(joints)
        if not judged:
            return
        verdict.add(piece, joints, tau, sim)
        samples += int(piece.t_ns.size)
        first = int(piece.t_ns[0]) if first is None else first
        last = int(piece.t_ns[-1])
        if verdict.failed(not_judged):
            stopped, stopped_in = last, k

    # As in verify_inspection_streamed: the IK of a piece runs while the dynamics and checks of the
    # one before do (its stretch's or the stretch before's: each has its own arm).
    pool = concurrent.futures.ThreadPoolExecutor(max_workers=1)
    pending: collections.deque[concurrent.futures.Future[None]] = collections.deque()
    try:
        for k, piece, judged in pieces():
            if stopped is not None:
                break
            joints = runs[k][0].solve(piece)
            pending.append(pool.submit(finish, k, piece, joints, judged))
            while len(pending) > 1:
                pending.popleft().result()
        while pending:
            pending.popleft().result()
    finally:
        pool.shutdown()
    if not runs:  # no stretch held a judged sample: the whole log, then
        return verify_inspection_streamed(
            inspection, robot, given, stop_at_failure=True, not_judged=not_judged, simulated=simulated
        )
    motion, verdict = runs[stopped_in if stopped_in is not None else -1]
    lag, saturated = motion.lag_s(), motion.saturated
    checks_of = verdict.checks(lag)
    coverage = input_coverage(inspection, None, fitted)
    return VerifySummary(
        inspection,
        None,
        robot,
        (coverage, *checks_of),
        config,
        fitted.findings,
        (),
        CommandSpan(samples, first, last),
        lag,
        saturated,
        stopped,
    )


class _Stopped(Exception):
    """A run that stops at its first failure did (``stop_at_failure``)."""


def _slice(piece: TrajectoryLike, sl: slice) -> Trajectory:
    """The samples ``sl`` of a piece of the command (with its SLERP stage, if it has one)."""
    p_slerp, q_slerp = getattr(piece, "p_slerp", None), getattr(piece, "q_slerp", None)
    return Trajectory(
        piece.t_ns[sl],
        piece.p[sl],
        piece.q[sl],
        piece.v[sl],
        piece.w[sl],
        None if p_slerp is None else p_slerp[sl],
        None if q_slerp is None else q_slerp[sl],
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
    length, and the data of :func:`mirrorkit.reporting.recording.write_recording` of :func:`verify`'s run.

    Returns:
        What :func:`verify_streamed` found, and what
        :func:`mirrorkit.reporting.recording.write_recording` says of the file.

    Raises:
        ConfigError: ``rate_3d_hz`` out of range (before any work). ModelError, InputError,
        OSError: as :func:`verify_streamed` and :func:`mirrorkit.reporting.recording.write_recording`.
    """
    from mirrorkit.reporting.recording import RecordingWriter  # see the module's docstring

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


def fit(inspection: Inspection, robot: Robot, config: VerifyConfig) -> Fitted:
    """Retarget a log to the arm (placing it first with ``place = "auto"``)."""
    from mirrorkit.motion.placement import place  # see the module's docstring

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
