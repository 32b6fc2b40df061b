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
sample. The recording is deterministic: its id is derived from the input and the parameters, no
``log_time`` or ``log_tick`` is written, and the recording properties hold no start time. Only
rerun's row ids, which carry the wall clock by design, differ between two renderings of the same
input; ``rerun rrd compare`` ignores them.

``rerun`` is imported inside :func:`render_recording`, so importing this module is cheap.
"""

from __future__ import annotations

import hashlib
import json
import math
import re
import tempfile
import uuid
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from mirrorkit import quat
from mirrorkit.errors import ConfigError, InputError, ModelError
from mirrorkit.io.outputs import atomic_output
from mirrorkit.stream import FloatArray, IntArray

if TYPE_CHECKING:
    from mirrorkit.checks import Check
    from mirrorkit.pipeline import VerifyRun
    from mirrorkit.robot import Robot

TIMELINE = "time"
APPLICATION_ID = "mirrorkit"
#: Rate of the arm's joint transforms and the command pose in the 3D view [Hz]: smooth to the eye,
#: a tenth of the 1 kHz command's rows.
DEFAULT_RATE_3D_HZ = 100.0

ARM = "/arm"
HAND = "/scene/hand"
HAND_SAMPLES = "/scene/hand_samples"
COMMAND = "/scene/command"
TOOL_PATH = "/scene/tool_path"
ORIENTATION = "/plots/orientation"
ANGULAR_SPEED = "/plots/angular_speed"
LINEAR_SPEED = "/plots/linear_speed"
JOINT_POSITION = "/plots/joint_position"
JOINT_TORQUE = "/plots/joint_torque"
IK_RESIDUAL = "/plots/ik_residual"
FINDINGS = "/log/findings"
CHECKS = "/log/checks"

QUAT_COMPONENTS = ("w", "x", "y", "z")

# The paper's colours: input red, SLERP blue, output black (here light grey, on rerun's dark theme).
_INPUT = (230, 70, 70)
_SLERP = (80, 140, 240)
_INPUT_CLOUD = (245, 165, 165)  # opaque light red: alpha renders as a dark line in the viewer
_OUTPUT = (255, 150, 0)  # orange: reads on the light and the dark theme
_LIMIT = (150, 150, 150)
_AXES = ((230, 60, 60), (70, 200, 70), (70, 120, 250))
# One colour per joint (matplotlib's "tab10").
_PALETTE = (
    (31, 119, 180),
    (255, 127, 14),
    (44, 160, 44),
    (214, 39, 40),
    (148, 103, 189),
    (140, 86, 75),
    (227, 119, 194),
)
_HAND_AXIS_M = 0.04
_COMMAND_AXIS_M = 0.06

# uuid5 namespace of recording ids (a fixed random UUID: ids differ from other tools' uuid5 ids).
_ID_NAMESPACE = uuid.UUID("5f0c4b8e-2d4a-4c1e-9a57-3f1f0f6b7a21")

_MESH_FILENAME = re.compile(r"""(<mesh\b[^>]*?\bfilename\s*=\s*)(["'])(.*?)\2""", re.DOTALL)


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
    """Write ``run`` as a ``.rrd`` file at ``path`` as it is (the caller makes it atomic).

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
    import rerun as rr
    import rerun.blueprint as rrb
    from rerun.urdf import UrdfTree

    rate = check_rate_3d(rate_3d_hz)
    traj = run.trajectory
    if len(traj.t_ns) == 0:
        raise InputError("nothing to render: the command is empty", path=run.inspection.stream.source.path)
    source = Path(run.inspection.stream.source.path)
    keep_3d = thin(traj.t_ns, rate)
    rec_id = recording_id(run, rate)
    with tempfile.TemporaryDirectory(prefix="mirrorkit-render-") as tmp_dir:
        urdf = Path(tmp_dir) / run.robot.urdf_path.name
        urdf.write_text(resolved_urdf(run.robot), encoding="utf-8")
        tree = UrdfTree.from_file_path(
            urdf,
            # One path part: "/arm" would become the escaped part "\\/arm".
            entity_path_prefix=ARM.lstrip("/"),
            static_transform_entity_path=f"{ARM}/tf_static",
        )
        joints = []
        for name in run.robot.joint_names:
            joint = tree.get_joint_by_name(name)
            if joint is None:
                raise ModelError(f"joint {name!r} of the arm is not in the URDF", path=run.robot.urdf_path)
            joints.append(joint)
        base_frame = tree.root_link().name

        rec = rr.RecordingStream(APPLICATION_ID, recording_id=rec_id, send_properties=False)
        # rerun's own file sink prints a write error and then waits forever in flush (a full disk):
        # take its bytes from a binary stream and write them here, where an OSError is an OSError.
        # One read at the end: each read is a stream of its own (header, manifest).
        stream = rr.binary_stream(rec)
        try:
            with path.open("wb") as f:
                # Nothing of the wall clock: no log_time/log_tick timelines, no start time property.
                rec.set_log_time_enabled(False)
                rec.set_log_tick_enabled(False)
                blueprint = _blueprint(rrb, f"{ARM}/{tree.name}", base_frame, run)
                rec.send_blueprint(blueprint, make_active=False, make_default=True)
                rec.send_recording_name(source.name)
                out = _Recorder(rr, rec, int(traj.t_ns[0]))
                urdf_chunks = tree.stream().to_chunks()  # the links, their meshes read from the files
                rec.send_chunks(urdf_chunks)
                out.entities.update(chunk.entity_path for chunk in urdf_chunks)
                t_3d = traj.t_ns[keep_3d]
                for j, (name, joint) in enumerate(zip(run.robot.joint_names, joints, strict=True)):
                    columns = joint.compute_transform_columns(run.joints.q[keep_3d, j], clamp=False)
                    out.send(f"{ARM}/joints/{name}", t_3d, columns)
                _scene(rr, out, run, keep_3d, base_frame)
                rows_3d = out.rows
                _plots(rr, out, run)
                _log(rr, out, run)
                rec.flush()
                f.write(stream.read() or b"")
        finally:
            rec.disconnect()
    return RecordingInfo(
        file=str(path),
        recording_id=rec_id,
        entities=len(out.entities),
        rows=out.rows,
        rows_3d=rows_3d,
        rate_3d_hz=float(rate),
        size_bytes=path.stat().st_size,
    )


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
            hint="e.g. --3d-rate 100",
        )
    return rate


def recording_id(run: VerifyRun, rate_3d_hz: float = DEFAULT_RATE_3D_HZ) -> str:
    """The recording's id: a uuid5 of the input's name, the parameters and the command itself.

    The same input with the same parameters gives the same id; a change of either gives another.
    """
    src = run.inspection.stream.source
    head = {
        "input": {"file": Path(src.path).name, "format": src.format, "stream": src.name},
        "config": run.config.to_json(),
        "robot": run.robot.source,
        "rate_3d_hz": float(rate_3d_hz),
    }
    digest = hashlib.sha256(json.dumps(head, sort_keys=True).encode())
    for array in (run.trajectory.t_ns, run.trajectory.p, run.trajectory.q, run.joints.q):
        digest.update(np.ascontiguousarray(array).tobytes())
    return str(uuid.uuid5(_ID_NAMESPACE, digest.hexdigest()))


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


def resolved_urdf(robot: Robot) -> str:
    """The robot's URDF with every mesh ``filename`` an absolute path, for reading from elsewhere.

    ``package://PKG/REST`` is looked up as ``DIR/PKG/REST`` (and ``DIR/REST`` when ``DIR`` is named
    ``PKG``) for each ``DIR`` of ``robot.package_dirs`` and of the URDF's parent folders, as ROS
    does; ``file://`` and relative names are taken from the URDF's folder.

    Raises:
        ModelError: A mesh file does not exist.
    """
    urdf = robot.urdf_path
    roots = [*robot.package_dirs, *urdf.parents]

    def candidates(uri: str) -> list[Path]:
        if uri.startswith("package://"):
            package, _, rest = uri.removeprefix("package://").partition("/")
            found = []
            for root in roots:
                found.append(root / package / rest)
                if root.name == package:
                    found.append(root / rest)
            return found
        return [urdf.parent / uri.removeprefix("file://")]

    def absolute(match: re.Match[str]) -> str:
        uri = match.group(3)
        for path in candidates(uri):
            if path.is_file():
                return f"{match.group(1)}{match.group(2)}{path.resolve().as_posix()}{match.group(2)}"
        raise ModelError(
            f"mesh {uri!r} not found",
            path=urdf,
            hint="looked for " + ", ".join(dict.fromkeys(str(p) for p in candidates(uri))),
        )

    return _MESH_FILENAME.sub(absolute, urdf.read_text(encoding="utf-8"))


class _Recorder:
    """Sends columns on the ``time`` timeline and counts what it sent."""

    def __init__(self, rr: Any, rec: Any, t0_ns: int) -> None:
        self.rr, self.rec, self.t0_ns = rr, rec, t0_ns
        self.entities: set[str] = set()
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

    def series(
        self,
        entity: str,
        t_ns: IntArray,
        values: FloatArray,
        names: str | list[str],
        colors: Any = None,
        widths: Any = None,
    ) -> None:
        """Line plots: one series per column of ``values`` (M,) or (M, k), named ``names``."""
        v = np.asarray(values, dtype=np.float64)
        k = 1 if v.ndim == 1 else v.shape[1]
        self.static(entity, self.rr.SeriesLines(names=names, colors=colors, widths=widths))
        columns = self.rr.Scalars.columns(scalars=v.reshape(-1))
        self.send(entity, t_ns, columns if k == 1 else columns.partition(np.full(len(t_ns), k)))

    def limits(
        self, entity: str, t_ns: IntArray, values: Sequence[float | None], names: list[str], colors: Any
    ) -> None:
        """Limits as thin lines over the whole recording (two rows); absent or infinite ones are left out."""
        keep = [i for i, v in enumerate(values) if v is not None and math.isfinite(v)]
        if not keep:
            return
        ends = np.array([t_ns[0], t_ns[-1]], dtype=np.int64)
        v = np.array([[values[i] for i in keep]] * 2, dtype=np.float64)
        self.series(entity, ends, v, [names[i] for i in keep], [colors[i] for i in keep], 1.0)


def _pose_columns(rr: Any, p: FloatArray, q_wxyz: FloatArray, axis_m: float) -> list[Any]:
    """Point and orientation axes (x red, y green, z blue) of each pose, one row per pose."""
    n = p.shape[0]
    axes = np.stack([quat.rotate(q_wxyz, axis_m * e) for e in np.eye(3)], axis=1)
    lengths = np.full(n, 3)
    return [
        *rr.Points3D.columns(positions=p),
        *rr.Arrows3D.columns(vectors=axes.reshape(-1, 3), origins=np.repeat(p, 3, axis=0)).partition(lengths),
    ]


def _scene(rr: Any, out: _Recorder, run: VerifyRun, keep_3d: IntArray, base_frame: str) -> None:
    """The hand samples, the command pose and the tool path, in the base frame."""
    traj = run.trajectory
    frame = rr.CoordinateFrame(base_frame)
    targets = run.targets
    if targets is not None and targets.valid.any():
        ok = targets.valid
        out.static(
            HAND,
            frame,
            rr.Points3D.from_fields(colors=_INPUT, radii=0.008),
            rr.Arrows3D.from_fields(colors=_AXES, radii=0.002),
        )
        out.send(HAND, targets.t_ns[ok], _pose_columns(rr, targets.p[ok], targets.q[ok], _HAND_AXIS_M))
        out.static(HAND_SAMPLES, frame, rr.Points3D(targets.p[ok], colors=_INPUT_CLOUD, radii=0.003))
    out.static(
        COMMAND,
        frame,
        rr.Points3D.from_fields(colors=_OUTPUT, radii=0.006),
        rr.Arrows3D.from_fields(colors=_AXES, radii=0.003),
    )
    pose = _pose_columns(rr, traj.p[keep_3d], traj.q[keep_3d], _COMMAND_AXIS_M)
    out.send(COMMAND, traj.t_ns[keep_3d], pose)
    out.static(TOOL_PATH, frame, rr.LineStrips3D([traj.p[keep_3d]], colors=_SLERP, radii=0.0015))


def _plots(rr: Any, out: _Recorder, run: VerifyRun) -> None:
    """The paper's plots (every sample), with the limits.

    A plot's series share one entity where they share a view (the SLERP stage and the output of a
    quaternion component; all joints): one row per sample instead of one per series keeps a minute
    of 1 kHz plots at about 22 MB.
    """
    traj, joints, robot = run.trajectory, run.joints, run.robot
    t = traj.t_ns
    q_slerp = getattr(traj, "q_slerp", None)
    p_slerp = getattr(traj, "p_slerp", None)
    targets = run.targets
    # q and −q are one rotation: the input and the SLERP stage are shown in the output's hemisphere.
    if targets is not None and targets.valid.any():
        t_in = targets.t_ns[targets.valid]
        at = np.clip(np.searchsorted(t, t_in, side="right") - 1, 0, len(t) - 1)
        q_in = _same_hemisphere(targets.q[targets.valid], traj.q[at])
        for i, c in enumerate(QUAT_COMPONENTS):
            entity = f"{ORIENTATION}/{c}/input"
            out.static(entity, rr.SeriesPoints(names=f"input q{c}", colors=_INPUT, marker_sizes=1.5))
            out.send(entity, t_in, rr.Scalars.columns(scalars=q_in[:, i]))
    stages = [("output", traj.q, _OUTPUT)]
    if q_slerp is not None:
        stages.insert(0, ("SLERP", _same_hemisphere(q_slerp, traj.q), _SLERP))
    for i, c in enumerate(QUAT_COMPONENTS):
        out.series(
            f"{ORIENTATION}/{c}/command",
            t,
            np.column_stack([q[:, i] for _, q, _ in stages]),
            [f"{name} q{c}" for name, _, _ in stages],
            [color for _, _, color in stages],
        )

    omega = [np.linalg.norm(traj.w, axis=1)]
    speed = [np.linalg.norm(traj.v, axis=1)]
    stage_names, colors = ["output"], [_OUTPUT]
    if q_slerp is not None and p_slerp is not None:
        # The SLERP stage's speeds, as the output's: the step from the previous sample over dt.
        dt = np.diff(t) * 1e-9
        omega.insert(0, np.concatenate([[0.0], quat.rotation_angle(q_slerp[:-1], q_slerp[1:]) / dt]))
        speed.insert(0, np.concatenate([[0.0], np.linalg.norm(np.diff(p_slerp, axis=0), axis=1) / dt]))
        stage_names.insert(0, "SLERP")
        colors.insert(0, _SLERP)
    up = run.config.upsample
    omega_names = [f"|ω| {n}" for n in stage_names]
    out.series(f"{ANGULAR_SPEED}/command", t, np.column_stack(omega), omega_names, colors)
    out.limits(f"{ANGULAR_SPEED}/limit", t, [up.omega_max_rad_s], ["ω_max"], [_LIMIT])
    out.series(
        f"{LINEAR_SPEED}/command", t, np.column_stack(speed), [f"|v| {n}" for n in stage_names], colors
    )
    out.limits(f"{LINEAR_SPEED}/limit", t, [up.v_max_m_s], ["v_max"], [_LIMIT])

    lim = robot.limits
    tj = joints.t_ns
    n = len(robot.joint_names)
    palette = [_PALETTE[j % len(_PALETTE)] for j in range(n)]
    # Short legend names (q1 … q7; the joint names are in the report), each joint's limits in its
    # colour, dimmed: [q1 min, q1 max, q2 min, …]. The legend lists entities in path order: the
    # limits' entities are "q_limits" and "tau_limits" so that they follow the joints.
    dim = [(*color, 140) for color in palette]
    dims = [c for c in dim for _ in (0, 1)]
    q_names = [f"q{j + 1}" for j in range(n)]
    tau_names = [f"τ{j + 1}" for j in range(n)]
    out.series(f"{JOINT_POSITION}/q", tj, joints.q, q_names, palette)
    bounds = [float(v) for pair in zip(lim.q_min, lim.q_max, strict=True) for v in pair]
    out.limits(
        f"{JOINT_POSITION}/q_limits", tj, bounds, [f"{m} {e}" for m in q_names for e in ("min", "max")], dims
    )
    out.series(f"{JOINT_TORQUE}/tau", tj, run.tau, tau_names, palette)
    bounds = [float(s * v) for v in lim.tau_max for s in (-1.0, 1.0)]
    out.limits(
        f"{JOINT_TORQUE}/tau_limits",
        tj,
        bounds,
        [f"{m} {e}" for m in tau_names for e in ("-max", "+max")],
        dims,
    )

    checks = run.config.checks
    out.series(f"{IK_RESIDUAL}/position_mm/value", tj, joints.residual_mm, "position [mm]", _OUTPUT)
    out.limits(f"{IK_RESIDUAL}/position_mm/limit", tj, [checks.ik_residual_mm], ["limit"], [_LIMIT])
    out.series(f"{IK_RESIDUAL}/rotation_deg/value", tj, joints.residual_deg, "rotation [deg]", _OUTPUT)
    out.limits(f"{IK_RESIDUAL}/rotation_deg/limit", tj, [checks.ik_residual_deg], ["limit"], [_LIMIT])


def _log(rr: Any, out: _Recorder, run: VerifyRun) -> None:
    """Findings and failed checks as text entries at their time (the start when they have none)."""
    t0 = out.t0_ns
    findings = [(t0 if f.t_ns is None else int(f.t_ns), f"{f.code}: {f.message}") for f in run.findings]
    failed = [(_check_time(c, t0), _check_text(c)) for c in run.checks if not c.passed]
    for entity, entries, level in ((FINDINGS, findings, "WARN"), (CHECKS, failed, "ERROR")):
        if entries:
            entries.sort(key=lambda entry: entry[0])
            times = np.array([t for t, _ in entries], dtype=np.int64)
            text = [message for _, message in entries]
            out.send(entity, times, rr.TextLog.columns(text=text, level=[level] * len(text)))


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


def _blueprint(rrb: Any, robot_entity: str, base_frame: str, run: VerifyRun) -> Any:
    """3D view and text log on the left, orientation and speeds in the middle, joints on the right.

    Plots with a limit get a y range up to 1.15 × the limit (or the data, if larger), so that the
    limit line is not drawn on the panel's border; it opens paused.
    """

    def plot(origin: str, name: str, limit: float | None = None, data: FloatArray | None = None) -> Any:
        legend = rrb.PlotLegend(corner=rrb.components.Corner2D.RightTop)
        if limit is None:
            return rrb.TimeSeriesView(origin=origin, name=name, plot_legend=legend)
        top = 1.15 * max(limit, float(np.max(data)) if data is not None and data.size else 0.0)
        axis = rrb.ScalarAxis(range=(0.0, top))
        return rrb.TimeSeriesView(origin=origin, name=name, plot_legend=legend, axis_y=axis)

    up, chk, traj, joints = run.config.upsample, run.config.checks, run.trajectory, run.joints
    omega = np.linalg.norm(traj.w, axis=1)
    speed = np.linalg.norm(traj.v, axis=1)

    scene = rrb.Spatial3DView(
        name="hand, command and arm",
        origin="/",
        contents=[f"+ {ARM}/**", f"- {robot_entity}/collision_geometries/**", "+ /scene/**"],
        spatial_information=rrb.SpatialInformation(target_frame=base_frame, show_axes=True),
    )
    log = rrb.TextLogView(origin="/log", name="findings and failed checks")
    orientation = [plot(f"{ORIENTATION}/{c}", f"q{c}: input, SLERP, output") for c in QUAT_COMPONENTS]
    layout = rrb.Horizontal(
        rrb.Vertical(scene, log, row_shares=[4, 1]),
        rrb.Vertical(
            *orientation,
            plot(ANGULAR_SPEED, "|ω| [rad/s]", up.omega_max_rad_s, omega),
            plot(LINEAR_SPEED, "|v| [m/s]", up.v_max_m_s, speed),
        ),
        rrb.Vertical(
            plot(JOINT_POSITION, "joint positions [rad]"),
            plot(JOINT_TORQUE, "joint torques [N·m]"),
            plot(f"{IK_RESIDUAL}/position_mm", "IK residual [mm]", chk.ik_residual_mm, joints.residual_mm),
            plot(
                f"{IK_RESIDUAL}/rotation_deg", "IK residual [deg]", chk.ik_residual_deg, joints.residual_deg
            ),
            row_shares=[2, 2, 1, 1],
        ),
        column_shares=[2, 1, 1],
    )
    return rrb.Blueprint(
        layout,
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(state="expanded", timeline=TIMELINE, play_state="paused"),
    )
