"""A verified run as one rerun recording (``.rrd``): the operator's hand, the command mirrorkit made
of it, the arm following it, and the plots of the paper (Figs. 7 and 8), laid out by a blueprint.

Everything lies on one timeline, ``time``: the duration since the first command sample, which is the
first valid input sample (docs/architecture.md, Conventions). Positions are in the robot's base frame,
the URDF's root link.

Entity paths (``<robot>`` is the URDF's robot name, ``<joint>`` a joint of the arm):

- ``/arm/<robot>/visual_geometries/…``, ``…/collision_geometries/…``: the links with their meshes
  (rerun's URDF support, static); ``/arm/tf_static``: the URDF's joint origins (static);
  ``/arm/joints/<joint>``: the moving joints, ``Transform3D`` between the named link frames.
- ``/scene/hand``: the retargeted tracker samples at their own stamps, a point and axes each;
  ``/scene/hand_samples``: all of them as one point cloud (static).
- ``/scene/command``: the command pose, a point and axes; ``/scene/tool_path``: its path (static).
- ``/plots/orientation/{w,x,y,z}/input``: a quaternion component of the targets, at their stamps;
  ``…/command``: the same component of the SLERP stage and of the filter output (two series).
- ``/plots/angular_speed/command`` (|ω| of the SLERP stage and the output) and ``…/limit`` [rad/s];
  ``/plots/linear_speed/…`` the same for |v| [m/s].
- ``/plots/joint_position/q`` (one series per joint) and ``…/q_limits`` [rad];
  ``/plots/joint_torque/tau`` and ``…/tau_limits`` [N·m];
  ``/plots/ik_residual/{position_mm,rotation_deg}/{value,limit}`` [mm], [deg].
- ``/log/findings``, ``/log/checks``: findings and failed checks as text entries at their time.

The arm and the command pose (the 3D transforms) are thinned to ``rate_3d_hz``; the plots keep every
sample. The recording is written piece by piece (:class:`RecordingWriter`), in memory bounded
whatever the log's length: :func:`mirrorkit.pipeline.render_streamed` hands it each piece of a log
as it is computed, :func:`write_recording` the pieces of a whole run; both give the same data.

The recording is deterministic: its id is derived from the input and the parameters, no
``log_time`` or ``log_tick`` is written, and the recording properties hold no start time. Only
rerun's row ids, which carry the wall clock by design, differ between two renderings of the same
input; ``rerun rrd compare`` ignores them.

``rerun`` is imported when a recording is opened, so importing this module is cheap.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
import os
import tempfile
import threading
import uuid
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, BinaryIO, Protocol

import numpy as np

from mirrorkit.core import quat
from mirrorkit.core.errors import ConfigError, InputError, ModelError
from mirrorkit.core.stream import Finding, FloatArray, IntArray, PoseStream, Source
from mirrorkit.io.outputs import atomic_output
from mirrorkit.reporting.meshes import resolved_urdf
from mirrorkit.reporting.rerun_layout import (
    ANGULAR_SPEED,
    APPLICATION_ID,
    ARM,
    AXES,
    CHECKS,
    COMMAND,
    COMMAND_AXIS_M,
    DEFAULT_RATE_3D_HZ,
    FINDINGS,
    HAND,
    HAND_AXIS_M,
    HAND_SAMPLES,
    ID_NAMESPACE,
    IK_RESIDUAL,
    INPUT,
    INPUT_CLOUD,
    JOINT_POSITION,
    JOINT_TORQUE,
    LIMIT,
    LINEAR_SPEED,
    ORIENTATION,
    OUTPUT,
    PALETTE,
    QUAT_COMPONENTS,
    SLERP,
    TIMELINE,
    TOOL_PATH,
    viewer_blueprint,
)

if TYPE_CHECKING:
    from mirrorkit.config import VerifyConfig
    from mirrorkit.io.outputs import TrajectoryLike
    from mirrorkit.results import Fitted, Inspection, VerifyRun
    from mirrorkit.robot.model import Robot
    from mirrorkit.verification.checks import Check


#: The pieces :func:`write_recording` cuts a whole run into, as :func:`mirrorkit.pipeline.verify_streamed`.
PIECE_SAMPLES = 8192

#: Bytes copied at a time from rerun's file sink to the output.
_READ_BYTES = 1 << 20


@dataclass(frozen=True)
class RecordingInfo:
    """What :func:`write_recording` wrote: the file, its recording id, the entities in it, the rows
    of temporal data logged (and of them those of the 3D view), the 3D rate in force [Hz] and the
    file's size [bytes]."""

    file: str
    recording_id: str
    entities: int
    rows: int
    rows_3d: int
    rate_3d_hz: float
    size_bytes: int


def render_recording(
    run: VerifyRun,
    out_path: str | Path,
    *,
    force: bool = False,
    rate_3d_hz: float | None = None,
) -> RecordingInfo:
    """Write ``run`` as one ``.rrd`` file, atomically (:func:`mirrorkit.io.outputs.atomic_output`).

    Args:
        run: What :func:`mirrorkit.pipeline.verify` computed (with ``keep_stage1=True`` for the SLERP
            stage's plots; without it they are left out).
        out_path: The ``.rrd`` file.
        force: Overwrite an existing file.
        rate_3d_hz: Rate of the 3D transforms (arm and command pose) [Hz]; default
            :data:`DEFAULT_RATE_3D_HZ`, at most the command's rate. The plots keep every sample.

    Returns:
        As :func:`write_recording`, with ``file`` = ``out_path``.

    Raises:
        OutputError: ``out_path`` exists and ``force`` is False, is the input, or cannot be written.
        ConfigError, ModelError, InputError: as :func:`write_recording`.
    """
    rate = check_rate_3d(rate_3d_hz)
    with atomic_output(out_path, force=force, inputs=(run.inspection.stream.source.path,)) as tmp:
        stats = write_recording(run, tmp, rate_3d_hz=rate)
    return replace(stats, file=str(out_path))


def write_recording(run: VerifyRun, path: Path, *, rate_3d_hz: float | None = None) -> RecordingInfo:
    """Write ``run`` as a ``.rrd`` file at ``path`` as it is (the caller makes it atomic): a
    :class:`RecordingWriter` given the run in pieces, as :func:`mirrorkit.pipeline.render_streamed`
    gives it a log's.

    Args:
        run: As :func:`render_recording`.
        path: The file written.
        rate_3d_hz: As :func:`render_recording`.

    Returns:
        What it wrote (:class:`RecordingInfo`).

    Raises:
        OSError: the file cannot be written (:class:`mirrorkit.io.outputs.Outputs` names the cause).
        ConfigError: ``rate_3d_hz`` is out of :data:`RATE_3D_RANGE_HZ`.
        ModelError: A mesh of the URDF cannot be found, or a joint of the arm is not in the URDF.
        InputError: The command is empty.
    """
    traj, joints = run.trajectory, run.joints
    with RecordingWriter(path, rate_3d_hz=rate_3d_hz) as recording:
        recording.open(run.robot, run.config, run.inspection.stream.source, run.targets, run.trajectory)
        p_slerp, q_slerp = getattr(traj, "p_slerp", None), getattr(traj, "q_slerp", None)
        for a in range(0, len(traj.t_ns), PIECE_SAMPLES):
            sl = slice(a, a + PIECE_SAMPLES)
            piece = _Command(
                traj.t_ns[sl],
                traj.p[sl],
                traj.q[sl],
                traj.v[sl],
                traj.w[sl],
                None if p_slerp is None else p_slerp[sl],
                None if q_slerp is None else q_slerp[sl],
            )
            motion = _Joints(joints.t_ns[sl], joints.q[sl], joints.residual_mm[sl], joints.residual_deg[sl])
            recording.add(piece, motion, run.tau[sl])
        return recording.finish(run.findings, run.checks)


class RecordingWriter:
    """One recording written piece by piece, in memory bounded whatever the command's length:
    :meth:`open` (or :meth:`start`), :meth:`add` the pieces of the command in order, :meth:`finish`.

    Each piece is logged with rerun's columnar API (``send_columns``); what the recording needs of
    the whole command (the tool path, the limits' end time, the plots' ranges, the last sample of
    the 3D view) is gathered as the pieces pass, and logged by :meth:`finish`. The bytes reach the
    file as they are encoded: rerun's file sink writes one RRD stream (its chunks, then the footer
    that indexes them) into a FIFO, which :class:`_Drain` copies to ``path``. rerun's sink writing
    to the file itself would print a write error and then wait forever in flush (a full disk);
    here it writes to a pipe that is always read, and an ``OSError`` of the file is an ``OSError``,
    raised at the next piece.

    Args:
        path: The file written, as it is (the caller makes it atomic).
        rate_3d_hz: As :func:`render_recording`.

    Raises:
        ConfigError: ``rate_3d_hz`` is out of :data:`RATE_3D_RANGE_HZ` (here, before any work).
    """

    def __init__(self, path: str | Path, *, rate_3d_hz: float | None = None) -> None:
        self.path = Path(path)
        self.rate_3d_hz = check_rate_3d(rate_3d_hz)
        self._period_3d_ns = max(int(round(1e9 / self.rate_3d_hz)), 1)
        self._stack = contextlib.ExitStack()
        self._opened = False
        self._out: _Recorder | None = None
        self._rows_3d = 0
        self._last_bin = -1  # the 3D period of the last sample seen
        self._last: tuple[IntArray, FloatArray, FloatArray, FloatArray] | None = None  # … if not logged
        self._tool_path: list[FloatArray] = []
        self._slerp_prev: tuple[IntArray, FloatArray, FloatArray] | None = None
        self._q_last: FloatArray | None = None  # the output's orientation at the last sample seen
        self._inputs_done = 0
        self._top = {"omega": 0.0, "v": 0.0, "mm": 0.0, "deg": 0.0}  # the largest values plotted
        self._t_end = 0

    def __enter__(self) -> RecordingWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Stop the recording and close the file (what :meth:`finish` did not write is lost)."""
        self._stack.close()

    def start(self, inspection: Inspection, robot: Robot, fitted: Fitted) -> None:
        """:meth:`open` for a log fitted to the arm (:class:`mirrorkit.pipeline.PieceSink`)."""
        self.open(robot, fitted.config, inspection.stream.source, fitted.targets, fitted.trajectory)

    def open(
        self,
        robot: Robot,
        config: VerifyConfig,
        source: Source,
        targets: PoseStream | None,
        command: TrajectoryLike | None,
    ) -> None:
        """Open the file and log what is known before the command: the arm (URDF and meshes), the
        hand's samples, the styles of the plots.

        Args:
            robot: The arm.
            config: The parameters in force.
            source: The input.
            targets: The retargeted tracker samples (base frame), the up-sampler's input; None when
                the input was already up-sampled.
            command: Without targets, the command (the input); its arrays go into the recording id.

        Raises:
            ModelError: A mesh of the URDF cannot be found, or a joint of the arm is not in the URDF.
            OSError: the file cannot be written.
        """
        import rerun as rr
        from rerun.urdf import UrdfTree

        self.rr, self.robot, self.config, self._source = rr, robot, config, source
        tmp_dir = self._stack.enter_context(tempfile.TemporaryDirectory(prefix="mirrorkit-render-"))
        urdf = Path(tmp_dir) / robot.urdf_path.name
        urdf.write_text(resolved_urdf(robot, config.robot.mesh_dirs or ()), encoding="utf-8")
        tree = UrdfTree.from_file_path(
            urdf,
            # One path part: "/arm" would become the escaped part "\\/arm".
            entity_path_prefix=ARM.lstrip("/"),
            static_transform_entity_path=f"{ARM}/tf_static",
        )
        self._joints: list[Any] = []
        for name in robot.joint_names:
            joint = tree.get_joint_by_name(name)
            if joint is None:
                raise ModelError(f"joint {name!r} of the arm is not in the URDF", path=robot.urdf_path)
            self._joints.append(joint)
        self._robot_entity = f"{ARM}/{tree.name}"
        self._base_frame = tree.root_link().name
        arrays: tuple[np.ndarray, ...] = ()
        if targets is not None:
            arrays = (targets.t_ns, targets.p, targets.q, targets.valid)
        elif command is not None:
            arrays = (command.t_ns, command.p, command.q)
        self.recording_id = _recording_id(source, config, robot, self.rate_3d_hz, arrays)
        self._file = self._stack.enter_context(self.path.open("wb"))
        fifo = Path(tmp_dir) / "recording.rrd"
        os.mkfifo(fifo)
        self._drain = _Drain(fifo, self._file)
        self._stack.callback(self._drain.close)
        rec = rr.RecordingStream(APPLICATION_ID, recording_id=self.recording_id, send_properties=False)
        self._stack.callback(rec.disconnect)  # (first): rerun's sink ends its stream, then the drain
        rec.save(fifo)
        self._drain.start()
        self._rec = rec
        self._opened = True
        # Nothing of the wall clock: no log_time/log_tick timelines, no start time property.
        rec.set_log_time_enabled(False)
        rec.set_log_tick_enabled(False)
        rec.send_recording_name(Path(source.path).name)
        self.entities: set[str] = set()
        urdf_chunks = tree.stream().to_chunks()  # the links, their meshes read from the files
        rec.send_chunks(urdf_chunks)
        self.entities.update(chunk.entity_path for chunk in urdf_chunks)
        self._targets = targets if targets is not None and targets.valid.any() else None
        # The valid tracker samples (indices, not copies: the targets are as long as the log).
        self._valid = (
            np.flatnonzero(self._targets.valid) if self._targets is not None else np.zeros(0, np.int64)
        )

    def add(self, command: TrajectoryLike, joints: _JointsLike, tau: FloatArray) -> None:
        """The next piece of the command (base frame, with ``p_slerp``/``q_slerp`` if kept), its joint
        motion and its torques (M, n) [N·m]: the 3D view at the 3D rate, the plots at every sample.

        Raises:
            OSError: the file cannot be written.
        """
        if not self._opened:
            raise RuntimeError("RecordingWriter.add() before open()")
        t = command.t_ns
        if t.size == 0:
            return
        if self._out is None:
            self._begin(command)
        out = self._out
        assert out is not None
        bins = (t - out.t0_ns) // self._period_3d_ns
        keep = np.flatnonzero(np.diff(bins, prepend=self._last_bin) != 0)
        self._last_bin = int(bins[-1])
        self._scene(t[keep], joints.q[keep], command.p[keep], command.q[keep])
        last = t.size - 1
        kept_last = keep.size > 0 and keep[-1] == last
        tail = (t[last:], joints.q[last:], command.p[last:], command.q[last:])
        self._last = None if kept_last else tuple(a.copy() for a in tail)  # type: ignore[assignment]
        self._plots(command, joints, tau)
        self._t_end = int(t[-1])
        self._drain.check()

    def finish(self, findings: Iterable[Finding], checks: Iterable[Check]) -> RecordingInfo:
        """Log what needs the whole command (the last 3D sample, the tool path, the limits, the
        findings and failed checks, the blueprint) and write the rest of the file.

        Returns:
            As :func:`write_recording`.

        Raises:
            InputError: no piece of command was added.
            OSError: the file cannot be written.
        """
        import rerun.blueprint as rrb

        if not self._opened:
            raise RuntimeError("RecordingWriter.finish() before open()")
        rr, out = self.rr, self._out
        if out is None:
            raise InputError("nothing to render: the command is empty", path=self._source.path)
        if self._last is not None:
            self._scene(*self._last)
        if self._targets is not None:
            self._input_orientation(self._valid.size, np.zeros(0, dtype=np.int64), np.zeros((0, 4)))
        frame = rr.CoordinateFrame(self._base_frame)
        path = np.concatenate(self._tool_path)
        out.static(TOOL_PATH, frame, rr.LineStrips3D([path], colors=SLERP, radii=0.0015))
        self._limits(out)
        self._log(out, findings, checks)
        rows_3d, rows = self._rows_3d, out.rows
        blueprint = viewer_blueprint(rrb, self._robot_entity, self._base_frame, self.config, self._top)
        # Active, not only the default: the viewer reads the data first and lays it out by its own
        # heuristics, and a default arriving later only replaces that on "reset blueprint".
        self._rec.send_blueprint(blueprint, make_active=True, make_default=True)
        self._rec.flush()
        self._rec.disconnect()  # rerun's sink writes the footer and closes the FIFO
        self._drain.close()
        self._drain.check()
        self._file.flush()
        return RecordingInfo(
            file=str(self.path),
            recording_id=self.recording_id,
            entities=len(self.entities),
            rows=rows,
            rows_3d=rows_3d,
            rate_3d_hz=float(self.rate_3d_hz),
            size_bytes=self.path.stat().st_size,
        )

    def _begin(self, command: TrajectoryLike) -> None:
        """At the first piece (its first sample is the timeline's 0): the hand and the plots' styles."""
        rr = self.rr
        out = self._out = _Recorder(rr, self._rec, int(command.t_ns[0]), self.entities)
        frame = rr.CoordinateFrame(self._base_frame)
        targets = self._targets
        if targets is not None:
            out.static(
                HAND,
                frame,
                rr.Points3D.from_fields(colors=INPUT, radii=0.008),
                rr.Arrows3D.from_fields(colors=AXES, radii=0.002),
            )
            for a in range(0, self._valid.size, PIECE_SAMPLES):
                ok = self._valid[a : a + PIECE_SAMPLES]
                out.send(HAND, targets.t_ns[ok], _pose_columns(rr, targets.p[ok], targets.q[ok], HAND_AXIS_M))
                self._rows_3d += ok.size
            cloud = rr.Points3D(targets.p[self._valid], colors=INPUT_CLOUD, radii=0.003)
            out.static(HAND_SAMPLES, frame, cloud)
            for c in QUAT_COMPONENTS:
                entity = f"{ORIENTATION}/{c}/input"
                out.static(entity, rr.SeriesPoints(names=f"input q{c}", colors=INPUT, marker_sizes=1.5))
        out.static(
            COMMAND,
            frame,
            rr.Points3D.from_fields(colors=OUTPUT, radii=0.006),
            rr.Arrows3D.from_fields(colors=AXES, radii=0.003),
        )
        slerp = getattr(command, "q_slerp", None) is not None
        stages = [("SLERP", SLERP), ("output", OUTPUT)] if slerp else [("output", OUTPUT)]
        names, colors = [name for name, _ in stages], [color for _, color in stages]
        for c in QUAT_COMPONENTS:
            out.style(f"{ORIENTATION}/{c}/command", [f"{name} q{c}" for name in names], colors)
        out.style(f"{ANGULAR_SPEED}/command", [f"|ω| {name}" for name in names], colors)
        out.style(f"{LINEAR_SPEED}/command", [f"|v| {name}" for name in names], colors)
        n = len(self.robot.joint_names)
        self._palette = [PALETTE[j % len(PALETTE)] for j in range(n)]
        out.style(f"{JOINT_POSITION}/q", [f"q{j + 1}" for j in range(n)], self._palette)
        out.style(f"{JOINT_TORQUE}/tau", [f"τ{j + 1}" for j in range(n)], self._palette)
        out.style(f"{IK_RESIDUAL}/position_mm/value", "position [mm]", OUTPUT)
        out.style(f"{IK_RESIDUAL}/rotation_deg/value", "rotation [deg]", OUTPUT)

    def _scene(self, t: IntArray, q_joints: FloatArray, p: FloatArray, q: FloatArray) -> None:
        """The 3D view at samples kept: the arm's joint transforms and the command pose."""
        if t.size == 0:
            return
        out = self._out
        assert out is not None
        for j, (name, joint) in enumerate(zip(self.robot.joint_names, self._joints, strict=True)):
            out.send(f"{ARM}/joints/{name}", t, joint.compute_transform_columns(q_joints[:, j], clamp=False))
        out.send(COMMAND, t, _pose_columns(self.rr, p, q, COMMAND_AXIS_M))
        self._rows_3d += (len(self._joints) + 1) * t.size
        self._tool_path.append(p)

    def _plots(self, command: TrajectoryLike, joints: _JointsLike, tau: FloatArray) -> None:
        """The paper's plots of a piece, every sample.

        A plot's series share one entity where they share a view (the SLERP stage and the output of
        a quaternion component; all joints): one row per sample instead of one per series keeps a
        minute of 1 kHz plots at about 22 MB.
        """
        out = self._out
        assert out is not None
        t, q = command.t_ns, command.q
        p_slerp, q_slerp = getattr(command, "p_slerp", None), getattr(command, "q_slerp", None)
        # q and −q are one rotation: the input and the SLERP stage are shown in the output's hemisphere.
        if self._targets is not None:
            before = np.searchsorted(self._targets.t_ns, t[-1], side="right")  # samples up to t[-1]
            self._input_orientation(int(np.searchsorted(self._valid, before)), t, q)
        self._q_last = q[-1:].copy()
        stages = [q]
        if q_slerp is not None:
            stages.insert(0, _same_hemisphere(q_slerp, q))
        for i, c in enumerate(QUAT_COMPONENTS):
            out.values(f"{ORIENTATION}/{c}/command", t, np.column_stack([s[:, i] for s in stages]))

        omega = [np.linalg.norm(command.w, axis=1)]
        speed = [np.linalg.norm(command.v, axis=1)]
        if q_slerp is not None and p_slerp is not None:
            # The SLERP stage's speeds, as the output's: the step from the previous sample over dt
            # (0 at the first sample of the command).
            head: list[float] = [0.0]
            ts, qs, ps = t, q_slerp, p_slerp
            if self._slerp_prev is not None:
                head = []
                t0, q0, p0 = self._slerp_prev
                ts, qs, ps = np.concatenate([t0, t]), np.vstack([q0, q_slerp]), np.vstack([p0, p_slerp])
            dt = np.diff(ts) * 1e-9
            omega.insert(0, np.concatenate([head, quat.rotation_angle(qs[:-1], qs[1:]) / dt]))
            speed.insert(0, np.concatenate([head, np.linalg.norm(np.diff(ps, axis=0), axis=1) / dt]))
            self._slerp_prev = (t[-1:], q_slerp[-1:].copy(), p_slerp[-1:].copy())
        out.values(f"{ANGULAR_SPEED}/command", t, np.column_stack(omega))
        out.values(f"{LINEAR_SPEED}/command", t, np.column_stack(speed))
        top = self._top
        top["omega"] = max(top["omega"], float(np.max(omega[-1])))
        top["v"] = max(top["v"], float(np.max(speed[-1])))

        tj = joints.t_ns
        out.values(f"{JOINT_POSITION}/q", tj, joints.q)
        out.values(f"{JOINT_TORQUE}/tau", tj, tau)
        out.values(f"{IK_RESIDUAL}/position_mm/value", tj, joints.residual_mm)
        out.values(f"{IK_RESIDUAL}/rotation_deg/value", tj, joints.residual_deg)
        top["mm"] = max(top["mm"], float(np.max(joints.residual_mm)))
        top["deg"] = max(top["deg"], float(np.max(joints.residual_deg)))

    def _input_orientation(self, done: int, t: IntArray, q: FloatArray) -> None:
        """The input quaternions up to the ``done``-th, each in the hemisphere of the output at the
        last command sample at or before its stamp (the first sample for those before it): ``t``,
        ``q`` the piece's times and orientations, empty for those after the last piece."""
        out = self._out
        assert out is not None
        a = self._inputs_done
        if done <= a:
            return
        assert self._targets is not None
        ok = self._valid[a:done]
        t_in = self._targets.t_ns[ok]
        if t.size == 0:
            assert self._q_last is not None
            reference = np.repeat(self._q_last, t_in.size, axis=0)
        else:
            at = np.searchsorted(t, t_in, side="right") - 1
            reference = q[np.maximum(at, 0)]
            if self._q_last is not None:
                reference[at < 0] = self._q_last  # after the previous piece's last sample
        q_in = _same_hemisphere(self._targets.q[ok], reference)
        for i, c in enumerate(QUAT_COMPONENTS):
            out.send(f"{ORIENTATION}/{c}/input", t_in, self.rr.Scalars.columns(scalars=q_in[:, i]))
        self._inputs_done = done

    def _limits(self, out: _Recorder) -> None:
        """The limits, as thin lines from the first to the last command sample."""
        up, checks, lim = self.config.upsample, self.config.checks, self.robot.limits
        ends = np.array([out.t0_ns, self._t_end], dtype=np.int64)
        out.limits(f"{ANGULAR_SPEED}/limit", ends, [up.omega_max_rad_s], ["ω_max"], [LIMIT])
        out.limits(f"{LINEAR_SPEED}/limit", ends, [up.v_max_m_s], ["v_max"], [LIMIT])
        n = len(self.robot.joint_names)
        # Short legend names (q1 … q7; the joint names are in the report), each joint's limits in
        # its colour, dimmed: [q1 min, q1 max, q2 min, …]. The legend lists entities in path order:
        # the limits' entities are "q_limits" and "tau_limits" so that they follow the joints.
        dim = [(*color, 140) for color in self._palette]
        dims = [c for c in dim for _ in (0, 1)]
        q_names = [f"q{j + 1}" for j in range(n)]
        tau_names = [f"τ{j + 1}" for j in range(n)]
        bounds = [float(v) for pair in zip(lim.q_min, lim.q_max, strict=True) for v in pair]
        names = [f"{m} {e}" for m in q_names for e in ("min", "max")]
        out.limits(f"{JOINT_POSITION}/q_limits", ends, bounds, names, dims)
        bounds = [float(s * v) for v in lim.tau_max for s in (-1.0, 1.0)]
        names = [f"{m} {e}" for m in tau_names for e in ("-max", "+max")]
        out.limits(f"{JOINT_TORQUE}/tau_limits", ends, bounds, names, dims)
        out.limits(f"{IK_RESIDUAL}/position_mm/limit", ends, [checks.ik_residual_mm], ["limit"], [LIMIT])
        out.limits(f"{IK_RESIDUAL}/rotation_deg/limit", ends, [checks.ik_residual_deg], ["limit"], [LIMIT])

    def _log(self, out: _Recorder, findings: Iterable[Finding], checks: Iterable[Check]) -> None:
        """Findings and failed checks as text entries at their time (the start when they have none)."""
        t0 = out.t0_ns
        noted = [(t0 if f.t_ns is None else int(f.t_ns), f"{f.code}: {f.message}") for f in findings]
        failed = [(_check_time(c, t0), _check_text(c)) for c in checks if not c.passed]
        for entity, entries, level in ((FINDINGS, noted, "WARN"), (CHECKS, failed, "ERROR")):
            if entries:
                entries.sort(key=lambda entry: entry[0])
                times = np.array([t for t, _ in entries], dtype=np.int64)
                text = [message for _, message in entries]
                out.send(entity, times, self.rr.TextLog.columns(text=text, level=[level] * len(text)))


class _Drain:
    """Copies what rerun's file sink writes into a FIFO to the output file, in a thread of its own,
    until rerun closes it. It reads to the end whatever happens, so that rerun never waits on a
    full pipe; the first ``OSError`` of the file is kept for :meth:`check` and :meth:`close`."""

    def __init__(self, fifo: Path, out: BinaryIO) -> None:
        # Open for reading without waiting for a writer, so that rerun's open does not wait either.
        self._fd: int | None = os.open(fifo, os.O_RDONLY | os.O_NONBLOCK)
        self._out = out
        self._thread: threading.Thread | None = None
        self.error: OSError | None = None

    def start(self) -> None:
        """Start copying, once rerun has the FIFO open for writing (from then on a read waits for
        its bytes, and ends when it closes the FIFO)."""
        assert self._fd is not None
        os.set_blocking(self._fd, True)
        self._thread = threading.Thread(
            target=self._copy, args=(self._fd,), name="mirrorkit-rrd", daemon=True
        )
        self._thread.start()

    def _copy(self, fd: int) -> None:
        while chunk := os.read(fd, _READ_BYTES):
            if self.error is None:
                try:
                    self._out.write(chunk)
                except OSError as exc:
                    self.error = exc

    def check(self) -> None:
        """Raise the ``OSError`` writing the file met, if any."""
        if self.error is not None:
            raise self.error

    def close(self) -> None:
        """Wait for the copy to end (rerun closed the FIFO) and close the FIFO."""
        if self._thread is not None:
            self._thread.join()
            self._thread = None
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None


class _JointsLike(Protocol):
    """What the recording needs of the joint motion (see :class:`mirrorkit.motion.ik.JointTrajectory`)."""

    @property
    def t_ns(self) -> IntArray: ...
    @property
    def q(self) -> FloatArray: ...
    @property
    def residual_mm(self) -> FloatArray: ...
    @property
    def residual_deg(self) -> FloatArray: ...


@dataclass(frozen=True)
class _Command:
    """A piece of a command (a slice of :class:`mirrorkit.upsampling.trajectory.Trajectory`)."""

    t_ns: IntArray
    p: FloatArray
    q: FloatArray
    v: FloatArray
    w: FloatArray
    p_slerp: FloatArray | None
    q_slerp: FloatArray | None


@dataclass(frozen=True)
class _Joints:
    """A piece of a joint motion (a slice of what :class:`_JointsLike` names)."""

    t_ns: IntArray
    q: FloatArray
    residual_mm: FloatArray
    residual_deg: FloatArray


#: The 3D rate accepted [Hz]: a transform every 100 s at least, and above the command's rate every
#: sample is kept anyway.
RATE_3D_RANGE_HZ = (0.01, 1e6)


def check_rate_3d(rate_3d_hz: float | None) -> float:
    """The 3D rate in force [Hz] (:data:`DEFAULT_RATE_3D_HZ` for None).

    Raises:
        ConfigError: not a number within :data:`RATE_3D_RANGE_HZ`.
    """
    if rate_3d_hz is None:
        return DEFAULT_RATE_3D_HZ
    try:
        rate = float(rate_3d_hz)
    except (TypeError, ValueError):
        rate = math.nan
    low, high = RATE_3D_RANGE_HZ
    if isinstance(rate_3d_hz, bool) or not low <= rate <= high:
        raise ConfigError(
            f"the 3D rate must be a number from {low:g} to {high:g} [Hz], got {rate_3d_hz!r}",
            where="rate_3d_hz",
            hint="e.g. --set render.rate_3d_hz=100",
        )
    return rate


def recording_id(run: VerifyRun, rate_3d_hz: float = DEFAULT_RATE_3D_HZ) -> str:
    """The recording id of ``run`` (:func:`render_recording`; see :class:`RecordingWriter`)."""
    targets, traj = run.targets, run.trajectory
    arrays: tuple[np.ndarray, ...] = (traj.t_ns, traj.p, traj.q)
    if targets is not None:
        arrays = (targets.t_ns, targets.p, targets.q, targets.valid)
    return _recording_id(run.inspection.stream.source, run.config, run.robot, rate_3d_hz, arrays)


def _recording_id(
    source: Source, config: VerifyConfig, robot: Robot, rate_3d_hz: float, arrays: Sequence[np.ndarray]
) -> str:
    """A uuid5 of the input's name, the parameters and the up-sampler's input (the retargeted tracker
    samples, or the command given as input), known before the first piece of the command.

    The same input with the same parameters gives the same id; a change of either gives another
    (the command and the joint motion follow from them).
    """
    head = {
        "input": {"file": Path(source.path).name, "format": source.format, "stream": source.name},
        "config": config.to_json(),
        "robot": robot.source,
        "rate_3d_hz": float(rate_3d_hz),
    }
    digest = hashlib.sha256(json.dumps(head, sort_keys=True).encode())
    for array in arrays:
        digest.update(np.ascontiguousarray(array).tobytes())
    return str(uuid.uuid5(ID_NAMESPACE, digest.hexdigest()))


def thin(t_ns: IntArray, rate_hz: float) -> IntArray:
    """Indices of the samples kept at ``rate_hz``: the first of each period, and the last sample.

    Args:
        t_ns: (M,) increasing sample times [ns].
        rate_hz: The rate kept [Hz]; at or above the samples' rate every sample is kept.
    """
    if t_ns.shape[0] == 0:
        return np.zeros(0, dtype=np.int64)
    bins = (t_ns - t_ns[0]) // max(int(round(1e9 / rate_hz)), 1)
    keep = np.flatnonzero(np.diff(bins, prepend=-1) != 0)
    if keep[-1] != t_ns.shape[0] - 1:
        keep = np.append(keep, t_ns.shape[0] - 1)
    return keep.astype(np.int64)


class _Recorder:
    """Sends columns on the ``time`` timeline (0 at ``t0_ns``) and counts what it sent."""

    def __init__(self, rr: Any, rec: Any, t0_ns: int, entities: set[str]) -> None:
        self.rr, self.rec, self.t0_ns = rr, rec, t0_ns
        self.entities = entities
        self.rows = 0

    def send(self, entity: str, t_ns: IntArray, columns: Iterable[Any]) -> None:
        """Columns of ``len(t_ns)`` rows at ``t_ns`` [ns]."""
        since_t0 = (np.asarray(t_ns, dtype=np.int64) - self.t0_ns).astype("timedelta64[ns]")
        time = self.rr.TimeColumn(TIMELINE, duration=since_t0)
        self.rec.send_columns(entity, indexes=[time], columns=columns)
        self.entities.add(entity)
        self.rows += int(len(t_ns))

    def static(self, entity: str, *archetypes: Any) -> None:
        self.rec.log(entity, *archetypes, static=True)
        self.entities.add(entity)

    def style(self, entity: str, names: str | list[str], colors: Any = None, widths: Any = None) -> None:
        """The names (and colours, widths) of a plot's line series, one per column of its values."""
        self.static(entity, self.rr.SeriesLines(names=names, colors=colors, widths=widths))

    def values(self, entity: str, t_ns: IntArray, values: FloatArray) -> None:
        """Rows of line plots: ``values`` (M,) or (M, k), one series per column."""
        v = np.asarray(values, dtype=np.float64)
        k = 1 if v.ndim == 1 else v.shape[1]
        columns = self.rr.Scalars.columns(scalars=v.reshape(-1))
        self.send(entity, t_ns, columns if k == 1 else columns.partition(np.full(len(t_ns), k)))

    def limits(
        self, entity: str, ends: IntArray, values: Sequence[float | None], names: list[str], colors: Any
    ) -> None:
        """Limits as thin lines at the two ``ends`` [ns]; absent or infinite ones are left out."""
        keep = [i for i, v in enumerate(values) if v is not None and math.isfinite(v)]
        if not keep:
            return
        v = np.array([[values[i] for i in keep]] * 2, dtype=np.float64)
        self.style(entity, [names[i] for i in keep], [colors[i] for i in keep], 1.0)
        self.values(entity, ends, v)


def _pose_columns(rr: Any, p: FloatArray, q_wxyz: FloatArray, axis_m: float) -> list[Any]:
    """Point and orientation axes (x red, y green, z blue) of each pose, one row per pose."""
    n = p.shape[0]
    axes = np.stack([quat.rotate(q_wxyz, axis_m * e) for e in np.eye(3)], axis=1)
    lengths = np.full(n, 3)
    return [
        *rr.Points3D.columns(positions=p),
        *rr.Arrows3D.columns(vectors=axes.reshape(-1, 3), origins=np.repeat(p, 3, axis=0)).partition(lengths),
    ]


def _check_time(check: Check, t0_ns: int) -> int:
    for t in (check.first_violation_t_ns, check.t_ns):
        if t is not None:
            return int(t)
    return t0_ns


def _check_text(check: Check) -> str:
    joint = f" at {check.joint}" if check.joint else ""
    worst = "" if check.value is None else f"worst {check.value:.4g} {check.unit}{joint}"
    limit = "" if check.limit is None else f" against {check.limit:.4g} {check.unit}"
    return f"{check.id} failed: {worst}{limit}, {check.violations} samples beyond the limit"


def _same_hemisphere(q: FloatArray, reference: FloatArray) -> FloatArray:
    """``q`` with each row negated where it lies opposite ``reference`` (both (N, 4))."""
    flip = np.einsum("ij,ij->i", q, reference) < 0.0
    return np.where(flip[:, None], -q, q)
