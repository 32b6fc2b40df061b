"""Hand poses in the tracker frame → tool target poses in the robot base frame. Pure math, no I/O.

Retargeting runs before up-sampling, so that the velocity limits of the up-sampler apply to the tool.
docs/retargeting.md explains every key of the ``[retarget]`` table with a worked example.

Frames and symbols: T is the tracker's world frame, B the robot's base frame. R_up turns the
tracker's vertical axis into z (``up``: identity for ``"z"``, +90° about x for ``"y"``, which takes
+y to +z and +z to −y); R_BT (``q_base_tracker``) then rotates these z-up tracker coordinates into
base coordinates, so the whole tracker-to-base rotation is R = R_BT R_up. p_BT (``p_base_tracker``)
is the tracker's origin in the base frame (absolute mode). A hand pose is (p, R_hand) in T; R₀ is the
hand's orientation at the first valid sample, and (p_h, R_h) the tool at the robot's home
configuration, in B.

**Relative mode** (default): the tool starts near home and copies the hand's motion, expressed in
the base frame:

    p_tool = p_h + o + s·M·R (p − p_a)
    R_tool = f(M R (R_hand R₀ᵀ) Rᵀ M) R_h

s is ``scale``, o is ``anchor_offset`` (base frame [m]). The anchor p_a is the hand's first valid
position (``anchor = "first"``: the motion starts at home + o), or the point whose image is the
centre of the axis-aligned bounding box of the mapped motion (``anchor = "center"``: the box of
s·M·R p is centred on home + o). The hand's rotation increment R_hand R₀ᵀ is taken about world
axes, so no hand-to-tool calibration is needed: turning the hand about the vertical turns the tool
about the vertical. f is the ``orientation`` mapping of that increment ΔR (an angle θ about a unit
axis a, in the base frame):

- ``"full"``: f(ΔR) = ΔR;
- ``"scaled"``: the angle scaled by r = ``rotation_scale``, f(ΔR) = Rot(a, r·θ);
- ``"yaw"``: only the turn about the base vertical (the twist of the swing–twist decomposition
  about z), its angle scaled by r;
- ``"off"``: f(ΔR) = I, the tool holds its home orientation (the log's orientations are not used,
  and may be missing).

The angle θ is followed continuously (up to a full turn), so a scaled rotation does not jump where
ΔR passes a half turn.

**Mirror** (``mirror=True``): for an operator who faces the robot, the robot moves as the operator's
mirror image. With n the unit ``facing_axis`` (in B, the horizontal direction from the robot toward
the operator; default +x), M = I − 2nnᵀ reflects across the plane normal to n (the operator's
sagittal plane composed with a 180° turn about the vertical). Then, for the default n = +x and a
z-up base:

- the operator steps toward the robot (−x) → the tool moves toward the operator (+x);
- the operator moves a hand to *their* left (−y, since they face −x) → the tool moves to −y, which is
  the *robot's* right: their left is the robot's right, as in a mirror;
- up stays up.

Displacements are reflected (a mirror image is), but orientations are conjugated, M R M, which is a
proper rotation (det +1) for every R: a rotation about axis a by θ becomes a rotation about −Ma by θ,
so the sense of turning about the vertical and about the left–right axis reverses, and about the
facing axis it is kept. Without mirror (M = I) the tool copies the hand's world-frame motion.

**Absolute mode**: a full calibration, tool pose = M (T_BT · T_hand · T_HT) M, with T_HT the tool frame
in the hand frame (``p_hand_tool``, ``q_hand_tool``) and the mirror taken across the plane through
the base origin; positions are scaled about the tracker origin. The anchor, the offset, the
placement search and the orientation mappings other than ``"full"`` belong to relative mode.

**Time** (``time_scale`` F): the log is replayed F× slower, t' = t_first + F·(t − t_first), so every
velocity of the hand is divided by F and every acceleration by F².

Quaternions are (w, x, y, z) throughout.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import numpy.typing as npt

from mirrorkit.core import quat
from mirrorkit.core.errors import ConfigError, InputError
from mirrorkit.core.stream import Finding, PoseStream

FloatArray = npt.NDArray[np.float64]

MODES = ("relative", "absolute")
UP_AXES = ("z", "y")
ANCHORS = ("first", "center")
PLACEMENTS = ("none", "auto")
ORIENTATIONS = ("full", "scaled", "yaw", "off")
#: Documented ranges of the numeric keys (docs/retargeting.md).
SCALE_RANGE = (1e-3, 10.0)
ROTATION_SCALE_RANGE = (0.0, 1.0)
TIME_SCALE_RANGE = (1.0, 100.0)
ANCHOR_OFFSET_MAX_M = 2.0

#: R_up for ``up = "y"``: +90° about x, (x, y, z) → (x, −z, y), so the tracker's +y becomes +z.
Q_Y_UP = (float(np.sqrt(0.5)), float(np.sqrt(0.5)), 0.0, 0.0)


def _choice(name: str, value: object, choices: tuple[str, ...]) -> None:
    if value not in choices:
        raise ConfigError(f"unknown {name} {value!r}", where=name, hint=f"use one of {', '.join(choices)}")


def _in_range(name: str, value: object, low: float, high: float, *, low_open: bool = False) -> None:
    ok = isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool)
    v = float(value) if ok else float("nan")  # type: ignore[arg-type]
    if not (ok and np.isfinite(v) and (v > low if low_open else v >= low) and v <= high):
        bracket = "(" if low_open else "["
        raise ConfigError(f"{name} must be in {bracket}{low:g}, {high:g}], got {value!r}", where=name)


@dataclass(frozen=True)
class Calibration:
    """How the tracker frame maps to the robot base frame (the ``[retarget]`` table).

    Attributes:
        mode: ``"relative"`` or ``"absolute"`` (see the module docstring).
        q_base_tracker: R_BT as a quaternion (w, x, y, z), from the z-up tracker frame to the base.
        p_base_tracker: Tracker origin in the base frame [m] (absolute mode).
        scale: Factor on displacements (relative) or positions (absolute), in [0.001, 10].
        mirror: Reflect the motion for an operator facing the robot.
        facing_axis: Unit direction from the robot toward the operator, base frame.
        q_hand_tool: Tool frame orientation in the hand frame (absolute mode), (w, x, y, z).
        p_hand_tool: Tool frame origin in the hand frame [m] (absolute mode).
        up: The tracker's vertical axis, ``"z"`` or ``"y"`` (OptiTrack Motive, Unity, Unreal).
        anchor: The hand position placed at home + offset: ``"first"`` valid sample, or the
            ``"center"`` of the motion's bounding box (relative mode).
        anchor_offset: o, where the anchor sits relative to the tool's home, base frame [m], each
            component within ±2 m (relative mode).
        place: ``"auto"``: choose ``anchor_offset`` and a turn of ``q_base_tracker`` about the
            vertical that keep the motion where the arm is well conditioned (mirrorkit.motion.placement);
            ``"none"``: use them as given.
        orientation: ``"full"``, ``"scaled"``, ``"yaw"`` or ``"off"`` (module docstring).
        rotation_scale: r, the factor on the rotation angle with ``"scaled"`` and ``"yaw"``, in [0, 1].
        time_scale: F, replay the log F× slower, in [1, 100].
    """

    mode: str = "relative"
    q_base_tracker: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)
    p_base_tracker: tuple[float, float, float] = (0.0, 0.0, 0.0)
    scale: float = 1.0
    mirror: bool = False
    facing_axis: tuple[float, float, float] = (1.0, 0.0, 0.0)
    q_hand_tool: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)
    p_hand_tool: tuple[float, float, float] = (0.0, 0.0, 0.0)
    up: str = "z"
    anchor: str = "first"
    anchor_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    place: str = "none"
    orientation: str = "full"
    rotation_scale: float = 1.0
    time_scale: float = 1.0

    def __post_init__(self) -> None:
        _choice("mode", self.mode, MODES)
        _choice("up", self.up, UP_AXES)
        _choice("anchor", self.anchor, ANCHORS)
        _choice("place", self.place, PLACEMENTS)
        _choice("orientation", self.orientation, ORIENTATIONS)
        _in_range("scale", self.scale, *SCALE_RANGE)
        _in_range("rotation_scale", self.rotation_scale, *ROTATION_SCALE_RANGE)
        _in_range("time_scale", self.time_scale, *TIME_SCALE_RANGE)
        for name in ("q_base_tracker", "q_hand_tool"):
            value = np.asarray(getattr(self, name), dtype=np.float64)
            if value.shape != (4,) or not np.isfinite(value).all() or abs(np.linalg.norm(value) - 1.0) > 1e-6:
                raise ConfigError(f"{name} must be a unit quaternion (w, x, y, z), got {list(value)}")
        for name in ("p_base_tracker", "p_hand_tool", "facing_axis", "anchor_offset"):
            value = np.asarray(getattr(self, name), dtype=np.float64)
            if value.shape != (3,) or not np.isfinite(value).all():
                raise ConfigError(f"{name} must be 3 finite numbers, got {list(value)}")
        if np.max(np.abs(self.anchor_offset)) > ANCHOR_OFFSET_MAX_M:
            raise ConfigError(
                f"anchor_offset must be within ±{ANCHOR_OFFSET_MAX_M:g} m per axis, "
                f"got {list(self.anchor_offset)}",
                where="anchor_offset",
            )
        if np.linalg.norm(self.facing_axis) < 1e-9:
            raise ConfigError("facing_axis must not be zero")
        if self.rotation_scale != 1.0 and self.orientation not in ("scaled", "yaw"):
            raise ConfigError(
                f'rotation_scale = {self.rotation_scale:g} needs orientation = "scaled" or "yaw", '
                f"not {self.orientation!r}",
                where="rotation_scale",
            )
        if self.mode == "absolute":
            relative_only = {
                "anchor": self.anchor != "first",
                "anchor_offset": any(self.anchor_offset),
                "place": self.place != "none",
                "orientation": self.orientation != "full",
            }
            for name, used in relative_only.items():
                if used:
                    raise ConfigError(
                        f"{name} = {getattr(self, name)!r} applies to relative mode only",
                        where=name,
                        hint='remove it, or use mode = "relative"',
                    )

    @property
    def uses_orientation(self) -> bool:
        """Whether the log's orientations enter the targets (False with ``orientation = "off"``)."""
        return self.orientation != "off"

    def tracker_rotation(self) -> FloatArray:
        """R = R_BT R_up as a quaternion (w, x, y, z): tracker coordinates → base coordinates."""
        q_bt = np.asarray(self.q_base_tracker, dtype=np.float64)
        return q_bt if self.up == "z" else quat.multiply(q_bt, np.asarray(Q_Y_UP))

    def mirror_matrix(self) -> FloatArray:
        """M = I − 2nnᵀ with n the unit facing axis (mirror on), else I. (3, 3), det −1 or +1."""
        if not self.mirror:
            return np.eye(3)
        n = np.asarray(self.facing_axis, dtype=np.float64)
        n = n / np.linalg.norm(n)
        return np.eye(3) - 2.0 * np.outer(n, n)


def retarget_arrays(
    p: npt.ArrayLike,
    q_wxyz: npt.ArrayLike,
    calibration: Calibration,
    *,
    home_p: npt.ArrayLike | None = None,
    home_q: npt.ArrayLike | None = None,
    reference: tuple[npt.ArrayLike, npt.ArrayLike] | None = None,
) -> tuple[FloatArray, FloatArray]:
    """Map hand poses to tool targets.

    Args:
        p: (N, 3) hand positions in the tracker frame [m].
        q_wxyz: (N, 4) hand orientations (w, x, y, z) in the tracker frame, continuous in sign
            (as :func:`mirrorkit.prepare.clean.clean` leaves them); ignored with ``orientation = "off"``.
        calibration: The mapping.
        home_p: (3,) tool position at home in the base frame [m] (relative mode).
        home_q: (4,) tool orientation at home (w, x, y, z) (relative mode).
        reference: (p_a (3,), R₀ (4,)): the anchor position and the orientation the rotation is
            measured from (relative mode; see :func:`reference_pose`).

    Returns:
        Tool positions (N, 3) [m] and unit quaternions (N, 4) (w, x, y, z), base frame.

    Raises:
        ValueError: As many positions as orientations are not given, or relative mode without
            ``home_p``, ``home_q`` and ``reference`` (the caller broke the contract).
    """
    P = np.asarray(p, dtype=np.float64).reshape(-1, 3)
    W = np.asarray(q_wxyz, dtype=np.float64).reshape(-1, 4)
    if P.shape[0] != W.shape[0]:
        raise ValueError(f"retarget: {P.shape[0]} positions but {W.shape[0]} orientations")
    q_r = calibration.tracker_rotation()
    M = calibration.mirror_matrix()
    s = calibration.scale
    if calibration.mode == "relative":
        if home_p is None or home_q is None or reference is None:
            raise ValueError("relative retargeting needs the home tool pose and a reference hand pose")
        pa = np.asarray(reference[0], dtype=np.float64).reshape(3)
        q0 = np.asarray(reference[1], dtype=np.float64).reshape(4)
        # p_tool = p_h + o + s·M·R (p − p_a)
        origin = np.asarray(home_p, dtype=np.float64).reshape(3) + np.asarray(calibration.anchor_offset)
        p_out = origin + s * (quat.rotate(q_r, P - pa) @ M.T)
        q_home = np.broadcast_to(np.asarray(home_q, dtype=np.float64).reshape(4), W.shape)
        if not calibration.uses_orientation:
            return np.ascontiguousarray(p_out), np.ascontiguousarray(q_home)
        # ΔR_B = R (R_hand R₀ᵀ) Rᵀ, mirrored M ΔR_B M, mapped by f, then R_tool = f(ΔR) R_h
        delta = quat.multiply(quat.multiply(q_r, quat.multiply(W, quat.conjugate(q0))), quat.conjugate(q_r))
        delta = _map_increment(_mirror_rotation(delta, calibration), calibration)
        q_out = quat.multiply(delta, q_home)
    else:
        q_ht = np.asarray(calibration.q_hand_tool, dtype=np.float64)
        # T_BT · T_hand · T_HT
        q_hand_b = quat.multiply(q_r, W)
        p_hand_b = np.asarray(calibration.p_base_tracker, dtype=np.float64) + s * quat.rotate(q_r, P)
        p_tool = p_hand_b + quat.rotate(q_hand_b, np.asarray(calibration.p_hand_tool, dtype=np.float64))
        p_out = p_tool @ M.T
        q_out = _mirror_rotation(quat.multiply(q_hand_b, q_ht), calibration)
    return np.ascontiguousarray(p_out), quat.normalize(q_out)


def _map_increment(delta: FloatArray, calibration: Calibration) -> FloatArray:
    """f(ΔR) of the module docstring on (N, 4) increments (w, x, y, z), continuous in sign.

    The angle is read as θ = 2·atan2(|v|, w) ∈ [0, 2π] from the sign-continuous quaternion, so
    it grows past π without the jump of the shortest-angle reading; Rot(a, r·θ) is then
    (cos(rθ/2), sin(rθ/2)·a).
    """
    mode, r = calibration.orientation, calibration.rotation_scale
    if mode == "full":
        return delta
    if mode == "yaw":
        # Twist about z: the projection (w, 0, 0, z), normalised; none (identity) for a pure half
        # turn about a horizontal axis, where w = z = 0.
        twist = np.zeros_like(delta)
        twist[:, 0], twist[:, 3] = delta[:, 0], delta[:, 3]
        norm = np.linalg.norm(twist, axis=1)
        flat = norm < 1e-12
        twist[flat] = (1.0, 0.0, 0.0, 0.0)
        delta = twist / np.where(flat, 1.0, norm)[:, None]
    if r == 1.0:
        return delta
    vec = np.linalg.norm(delta[:, 1:], axis=1)
    theta = 2.0 * np.arctan2(vec, delta[:, 0])
    axis = delta[:, 1:] / np.where(vec > 1e-300, vec, 1.0)[:, None]
    half = 0.5 * r * theta
    return np.column_stack([np.cos(half), np.sin(half)[:, None] * axis])


#: :func:`retarget` maps this many samples at a time.
RETARGET_BLOCK = 65_536


def retarget(
    stream: PoseStream,
    calibration: Calibration,
    *,
    home_p: npt.ArrayLike | None = None,
    home_q: npt.ArrayLike | None = None,
    reference: tuple[npt.ArrayLike, npt.ArrayLike] | None = None,
) -> PoseStream:
    """:func:`retarget_arrays` on a stream, and its time stretched by ``time_scale``.

    The reference defaults to :func:`reference_pose` of the stream. Invalid samples are mapped too
    (whatever values they hold) and stay invalid.

    Raises:
        InputError: Relative mode and no valid sample to measure the motion from.
    """
    if calibration.mode == "relative" and reference is None:
        reference = reference_pose(stream, calibration)
    n = len(stream)
    p, q = np.empty((n, 3)), np.empty((n, 4))
    # Sample by sample, so a block at a time gives the same numbers in bounded temporaries; never
    # a block of one row when there are more, as numpy multiplies a lone row by another route.
    starts = list(range(0, n, RETARGET_BLOCK))
    if len(starts) > 1 and n - starts[-1] == 1:
        starts.pop()
    for a, b in zip(starts, [*starts[1:], n], strict=True):
        p[a:b], q[a:b] = retarget_arrays(
            stream.p[a:b], stream.q[a:b], calibration, home_p=home_p, home_q=home_q, reference=reference
        )
    return replace(stream, t_ns=stretch_time(stream.t_ns, calibration.time_scale), p=p, q=q)


def stretch_time(t_ns: npt.NDArray[np.int64], time_scale: float) -> npt.NDArray[np.int64]:
    """t' = t₀ + F·(t − t₀) [ns], rounded to whole nanoseconds; t₀ the first stamp (F ≥ 1 keeps
    strictly increasing stamps strictly increasing)."""
    if time_scale == 1.0 or t_ns.shape[0] == 0:
        return t_ns
    elapsed = (t_ns - t_ns[0]).astype(np.float64)
    return t_ns[0] + np.round(elapsed * time_scale).astype(np.int64)


def first_valid_pose(stream: PoseStream) -> tuple[FloatArray, FloatArray]:
    """The hand pose (p (3,), q (4,)) at the first valid sample of the stream."""
    valid = np.flatnonzero(stream.valid)
    if valid.shape[0] == 0:
        raise InputError(
            "no valid sample to measure the hand's motion from",
            path=stream.source.path,
            where=stream.source.name,
        )
    k = int(valid[0])
    return stream.p[k].copy(), stream.q[k].copy()


def reference_pose(stream: PoseStream, calibration: Calibration) -> tuple[FloatArray, FloatArray]:
    """The anchor p_a (3,) [m] and the orientation R₀ (4,) (w, x, y, z) of relative mode.

    R₀ is the first valid orientation. p_a is the first valid position (``anchor = "first"``), or
    the tracker point whose image s·M·R p_a is the centre of the bounding box of the images of the
    valid positions (``"center"``): p_a = p₀ + Rᵀ M c / s, with c the box centre of s·M·R (p − p₀)
    (M is its own inverse).
    """
    p0, q0 = first_valid_pose(stream)
    if calibration.anchor == "first":
        return p0, q0
    q_r = calibration.tracker_rotation()
    M = calibration.mirror_matrix()
    s = calibration.scale
    mapped = s * (quat.rotate(q_r, stream.p[stream.valid] - p0) @ M.T)
    centre = 0.5 * (mapped.min(axis=0) + mapped.max(axis=0))
    return p0 + quat.rotate(quat.conjugate(q_r), centre @ M.T) / s, q0


#: A hand's height above a tracker's floor origin lies in this band [m] (vertical_axis finding).
HEIGHT_BAND_M = (0.2, 2.5)
#: Below this height [m] a hand would be under the floor of a tracker whose origin is on it.
BELOW_FLOOR_M = -0.05


#: A coordinate that moves less than this share of the other two's motion is nearly constant: the
#: hand then moves in the plane of those two (vertical_axis finding).
FLAT_SHARE = 0.1


def vertical_axis_finding(stream: PoseStream, calibration: Calibration) -> Finding | None:
    """A ``vertical_axis`` finding when the positions suggest the other up axis, else None.

    The statistics are those gravity leaves in a capture (5th to 95th percentile of the valid
    samples). A motion-capture origin lies on the floor, so a hand's height stays above it, within
    :data:`HEIGHT_BAND_M`, for the whole log: the finding is raised when the axis read as vertical
    would put the hand under the floor (its 5th percentile below :data:`BELOW_FLOOR_M`) while the
    other candidate axis (z or y) stays in the band. It is raised too when the other axis stays in
    the band and moves less than :data:`FLAT_SHARE` of each of the two others (the hand moves in
    their plane at a constant height, as over a table), while the axis read as vertical moves as a
    horizontal one does: e.g. an OptiTrack capture (Y-up) through a ROS driver, y nearly constant,
    the motion in x and z. A tracker whose origin is not on the floor gives no finding either way.
    """
    valid = stream.p[stream.valid]
    if valid.shape[0] < 2:
        return None
    low, high = np.percentile(valid, [5.0, 95.0], axis=0)
    spread = high - low
    index = {"z": 2, "y": 1}
    chosen = calibration.up
    other = "y" if chosen == "z" else "z"
    i, j = index[chosen], index[other]
    like_height = HEIGHT_BAND_M[0] <= low[j] and high[j] <= HEIGHT_BAND_M[1]
    if not like_height:
        return None
    where = f"its {other} stays {low[j]:.2f}-{high[j]:.2f} m like a height"
    if low[i] < BELOW_FLOOR_M:
        what = (
            f"read as {chosen}-up, the hand goes {-low[i]:.2f} m below the floor "
            f"({chosen} from {low[i]:.2f} m)"
        )
    elif spread[j] < FLAT_SHARE * min(spread[0], spread[i]):
        what = (
            f"read as {chosen}-up, the hand moves {spread[0]:.2f} m in x and {spread[i]:.2f} m in {chosen}, "
            f"only {spread[j] * 1e3:.0f} mm in {other}"
        )
        where = (
            f"its {other} stays {low[j]:.2f}-{high[j]:.2f} m like the height of a hand moving in a "
            "horizontal plane"
        )
    else:
        return None
    return Finding(
        "vertical_axis",
        f"{what}, while {where}: the tracker may be {other}-up (try --up {other})",
        details={"up": chosen, "suggested_up": other},
    )


def _mirror_rotation(q: FloatArray, calibration: Calibration) -> FloatArray:
    """M R M as a quaternion: (w, v) → (w, −M v), since M R(a, θ) M = R(−M a, θ) for a reflection M."""
    if not calibration.mirror:
        return q
    out = np.array(q, dtype=np.float64)
    out[..., 1:] = -(out[..., 1:] @ calibration.mirror_matrix().T)
    return out


def velocities(
    t_ns: npt.NDArray[np.int64], p: FloatArray, q_wxyz: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Backward-difference velocities of a pose sequence, as the up-sampler defines them.

    v[k] moves p[k−1] to p[k]; w[k] (world frame) turns q[k−1] into q[k]: q[k] = exp(w[k]·dt) ⊗ q[k−1].
    Both are zero at k = 0. Used when a trajectory is retargeted after up-sampling: the map is rigid
    (times the scale), so these equal the mapped velocities.

    Returns:
        v (M, 3) [m/s] and w (M, 3) [rad/s].
    """
    v = np.zeros_like(p)
    w = np.zeros_like(p)
    if t_ns.shape[0] > 1:
        dt = (np.diff(t_ns).astype(np.float64) * 1e-9)[:, None]
        v[1:] = np.diff(p, axis=0) / dt
        w[1:] = quat.to_rotvec(quat.multiply(q_wxyz[1:], quat.conjugate(q_wxyz[:-1]))) / dt
    return v, w
