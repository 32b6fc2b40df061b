"""Retargeting: identity, scale, calibration rotation, the mirror's geometry, absolute mode, streams."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from mirrorkit.core import quat
from mirrorkit.core.errors import ConfigError, InputError
from mirrorkit.core.stream import PoseStream, Source
from mirrorkit.motion.retarget import (
    Calibration,
    first_valid_pose,
    retarget,
    retarget_arrays,
    vertical_axis_finding,
)

HOME_P = np.array([0.3, 0.0, 0.5])
HOME_Q = quat.from_xyzw(Rotation.from_euler("x", 180, degrees=True).as_quat())  # tool pointing down


def _matrix(q_wxyz: np.ndarray) -> np.ndarray:
    """Rotation matrices (scipy, independent of mirrorkit.core.quat)."""
    return Rotation.from_quat(quat.to_xyzw(q_wxyz)).as_matrix()


def _quat(rotation: Rotation) -> np.ndarray:
    return quat.from_xyzw(rotation.as_quat())


def _hand_motion(n: int = 50, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    p = np.array([1.0, 2.0, 1.2]) + np.cumsum(rng.normal(0, 0.01, (n, 3)), axis=0)
    rotvec = np.cumsum(rng.normal(0, 0.05, (n, 3)), axis=0)
    return p, _quat(Rotation.from_rotvec(rotvec) * Rotation.from_euler("z", 40, degrees=True))


def _relative(calibration: Calibration, p: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return retarget_arrays(p, q, calibration, home_p=HOME_P, home_q=HOME_Q, reference=(p[0], q[0]))


def test_identity_calibration_reproduces_the_displacement_and_rotation() -> None:
    p, q = _hand_motion()
    p_out, q_out = _relative(Calibration(), p, q)
    np.testing.assert_allclose(p_out - HOME_P, p - p[0], atol=1e-12)
    # The tool turns as the hand turned since the first sample, about world axes: R R₀ᵀ R_h.
    expected = _matrix(q) @ _matrix(q[0]).T @ _matrix(HOME_Q)
    np.testing.assert_allclose(_matrix(q_out), expected, atol=1e-12)
    np.testing.assert_allclose(p_out[0], HOME_P)
    assert quat.rotation_angle(q_out[0], HOME_Q) < 1e-9


def test_scale_multiplies_displacements_only() -> None:
    p, q = _hand_motion()
    p1, q1 = _relative(Calibration(), p, q)
    p2, q2 = _relative(Calibration(scale=0.5), p, q)
    np.testing.assert_allclose(p2 - HOME_P, 0.5 * (p1 - HOME_P), atol=1e-12)
    np.testing.assert_allclose(quat.rotation_angle(q1, q2), 0.0, atol=1e-9)


def test_base_tracker_rotation_turns_the_motion() -> None:
    yaw = Rotation.from_euler("z", 90, degrees=True)
    calibration = Calibration(q_base_tracker=tuple(_quat(yaw)))
    p = np.array([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0]])
    q = np.tile([1.0, 0.0, 0.0, 0.0], (2, 1))
    p_out, _ = _relative(calibration, p, q)
    np.testing.assert_allclose(p_out[1] - HOME_P, [0.0, 0.1, 0.0], atol=1e-12)  # tracker x is base y
    # A hand rotation about tracker x is a tool rotation about base y.
    q_turn = np.vstack([q[0], _quat(Rotation.from_euler("x", 30, degrees=True))])
    _, q_out = _relative(calibration, p, q_turn)
    delta = _matrix(q_out[1]) @ _matrix(HOME_Q).T
    np.testing.assert_allclose(
        Rotation.from_matrix(delta).as_rotvec(), [0.0, np.radians(30), 0.0], atol=1e-12
    )


def test_mirror_is_a_proper_rotation_for_every_sample() -> None:
    p, q = _hand_motion(200, seed=1)
    _, q_out = _relative(Calibration(mirror=True), p, q)
    R = _matrix(q_out)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-12)
    np.testing.assert_allclose(
        R @ np.transpose(R, (0, 2, 1)), np.broadcast_to(np.eye(3), R.shape), atol=1e-12
    )
    np.testing.assert_allclose(np.linalg.norm(q_out, axis=1), 1.0, atol=1e-12)
    assert np.linalg.det(Calibration(mirror=True).mirror_matrix()) == pytest.approx(-1.0)


def test_mirror_maps_the_operator_motion_as_documented() -> None:
    """Operator at +x facing the robot (−x): toward robot → toward operator; their left → robot's right."""
    mirror = Calibration(mirror=True)
    still = np.tile([1.0, 0.0, 0.0, 0.0], (2, 1))
    for step, expected in (
        ([-0.1, 0.0, 0.0], [0.1, 0.0, 0.0]),  # steps toward the robot → tool toward the operator
        ([0.0, -0.1, 0.0], [0.0, -0.1, 0.0]),  # to the operator's left (−y) → the robot's right (−y)
        ([0.0, 0.0, 0.1], [0.0, 0.0, 0.1]),  # up stays up
    ):
        p_out, _ = _relative(mirror, np.array([[0.0, 0.0, 0.0], step]), still)
        np.testing.assert_allclose(p_out[1] - HOME_P, expected, atol=1e-12)
    # Rotations: the sense reverses about the vertical and the left–right axis, and is kept about
    # the facing axis: axis a → −M a.
    for axis, expected in (("z", [0, 0, -1]), ("y", [0, -1, 0]), ("x", [1, 0, 0])):
        q_turn = np.vstack([still[0], _quat(Rotation.from_euler(axis, 20, degrees=True))])
        _, q_out = _relative(mirror, np.zeros((2, 3)), q_turn)
        delta = Rotation.from_matrix(_matrix(q_out[1]) @ _matrix(HOME_Q).T).as_rotvec()
        np.testing.assert_allclose(delta, np.radians(20) * np.array(expected, dtype=float), atol=1e-12)


def test_mirror_twice_is_the_identity_and_facing_axis_is_respected() -> None:
    p, q = _hand_motion()
    side = Calibration(mirror=True, facing_axis=(0.0, 2.0, 0.0))  # operator on the robot's left
    p1, q1 = retarget_arrays(p, q, side, home_p=p[0], home_q=q[0], reference=(p[0], q[0]))
    # Reflection across the plane normal to y: only the y displacement flips.
    np.testing.assert_allclose(p1 - p[0], (p - p[0]) * [1, -1, 1], atol=1e-12)
    p2, q2 = retarget_arrays(p1, q1, side, home_p=p[0], home_q=q[0], reference=(p1[0], q1[0]))
    np.testing.assert_allclose(p2, p, atol=1e-12)
    np.testing.assert_allclose(quat.rotation_angle(q2, q), 0.0, atol=1e-7)


def test_absolute_mode_applies_the_full_calibration() -> None:
    R_bt = Rotation.from_euler("z", 90, degrees=True)
    calibration = Calibration(
        mode="absolute",
        q_base_tracker=tuple(_quat(R_bt)),
        p_base_tracker=(0.5, 0.0, 0.1),
        p_hand_tool=(0.0, 0.0, 0.1),
        q_hand_tool=tuple(_quat(Rotation.from_euler("x", 180, degrees=True))),
    )
    p, q = _hand_motion(20)
    p_out, q_out = retarget_arrays(p, q, calibration)
    R_hand = R_bt.as_matrix() @ _matrix(q)
    expected_p = np.array([0.5, 0.0, 0.1]) + p @ R_bt.as_matrix().T + R_hand @ [0.0, 0.0, 0.1]
    np.testing.assert_allclose(p_out, expected_p, atol=1e-12)
    np.testing.assert_allclose(
        _matrix(q_out), R_hand @ Rotation.from_euler("x", 180, degrees=True).as_matrix(), atol=1e-12
    )
    mirrored_p, mirrored_q = retarget_arrays(p, q, Calibration(mode="absolute", mirror=True))
    np.testing.assert_allclose(mirrored_p, p * [-1, 1, 1], atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(_matrix(mirrored_q)), 1.0, atol=1e-12)


def test_stream_is_measured_from_its_first_valid_sample() -> None:
    p, q = _hand_motion(10)
    p[0] = 0.0
    valid = np.ones(10, dtype=bool)
    valid[0] = False
    source = Source(path="hand.csv", format="test", name="Hand")
    stream = PoseStream.from_arrays(np.arange(10) * 10_000_000, p, q, source, valid)
    out = retarget(stream, Calibration(), home_p=HOME_P, home_q=HOME_Q)
    assert isinstance(out, PoseStream) and out.source == source
    np.testing.assert_array_equal(out.valid, valid)
    np.testing.assert_array_equal(out.t_ns, stream.t_ns)
    np.testing.assert_allclose(out.p[1], HOME_P, atol=1e-12)
    np.testing.assert_allclose(out.p[5] - HOME_P, p[5] - p[1], atol=1e-12)
    ref_p, ref_q = first_valid_pose(stream)
    np.testing.assert_array_equal(ref_p, p[1])
    np.testing.assert_array_equal(ref_q, q[1])
    with pytest.raises(InputError, match="no valid sample"):
        retarget(stream.take(np.zeros(10, dtype=bool)), Calibration(), home_p=HOME_P, home_q=HOME_Q)


def test_bad_calibrations_are_config_errors() -> None:
    with pytest.raises(ConfigError, match="mode"):
        Calibration(mode="mirror")
    with pytest.raises(ConfigError, match="scale"):
        Calibration(scale=0.0)
    with pytest.raises(ConfigError, match="unit quaternion"):
        Calibration(q_base_tracker=(1.0, 1.0, 0.0, 0.0))
    with pytest.raises(ConfigError, match="facing_axis"):
        Calibration(facing_axis=(0.0, 0.0, 0.0))


def test_a_caller_breaking_the_contract_gets_a_value_error() -> None:
    # Missing arguments and shapes that disagree are bugs of the caller (exit 4), not bad input.
    with pytest.raises(ValueError, match="home tool pose"):
        retarget_arrays(np.zeros((1, 3)), [[1.0, 0, 0, 0]], Calibration())
    with pytest.raises(ValueError, match="2 positions but 1 orientations"):
        retarget_arrays(np.zeros((2, 3)), [[1.0, 0, 0, 0]], Calibration(mode="absolute"))


# --- axes, anchor, offset, orientation mappings, time: each against a hand-computed case ---------

STILL = np.array([1.0, 0.0, 0.0, 0.0])


def _stream(p: np.ndarray, q: np.ndarray, valid: np.ndarray | None = None) -> PoseStream:
    source = Source(path="hand.csv", format="test", name="Hand")
    return PoseStream.from_arrays(np.arange(p.shape[0]) * 10_000_000, p, q, source, valid)


def test_up_y_takes_the_trackers_y_to_the_bases_z() -> None:
    """Y-up (x right, y up, z toward the viewer): +y → +z, +z → −y, +x stays; and it matches the
    hand-written q_base_tracker = (√½, √½, 0, 0) of a Motive user."""
    calibration = Calibration(up="y")
    for step, expected in (
        ([0.0, 0.1, 0.0], [0.0, 0.0, 0.1]),  # up stays up
        ([0.0, 0.0, 0.1], [0.0, -0.1, 0.0]),
        ([0.1, 0.0, 0.0], [0.1, 0.0, 0.0]),
    ):
        p_out, _ = _relative(calibration, np.array([[0.0, 0.0, 0.0], step]), np.tile(STILL, (2, 1)))
        np.testing.assert_allclose(p_out[1] - HOME_P, expected, atol=1e-12)
    # A turn about the tracker's vertical (y) is a turn about the base's vertical (z).
    q_turn = np.vstack([STILL, _quat(Rotation.from_euler("y", 30, degrees=True))])
    _, q_out = _relative(calibration, np.zeros((2, 3)), q_turn)
    delta = Rotation.from_matrix(_matrix(q_out[1]) @ _matrix(HOME_Q).T).as_rotvec()
    np.testing.assert_allclose(delta, [0.0, 0.0, np.radians(30)], atol=1e-12)
    p, q = _hand_motion()
    by_hand = Calibration(q_base_tracker=(np.sqrt(0.5), np.sqrt(0.5), 0.0, 0.0))
    for a, b in zip(_relative(calibration, p, q), _relative(by_hand, p, q), strict=True):
        np.testing.assert_allclose(a, b, atol=1e-12)
    # q_base_tracker applies after the up axis: a yaw of 90° on top of y-up.
    yawed = Calibration(up="y", q_base_tracker=tuple(_quat(Rotation.from_euler("z", 90, degrees=True))))
    p_out, _ = _relative(yawed, np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.1]]), np.tile(STILL, (2, 1)))
    np.testing.assert_allclose(p_out[1] - HOME_P, [0.1, 0.0, 0.0], atol=1e-12)  # −y turned to +x


def test_anchor_center_puts_the_bounding_box_centre_at_home_plus_offset() -> None:
    # The hand moves from (1, 2, 1) to (1.4, 2, 1) and to (1.2, 2.3, 0.9): box x 1..1.4, y 2..2.3,
    # z 0.9..1; its centre (1.2, 2.15, 0.95) is 0.2, 0.15, −0.05 from the first sample.
    p = np.array([[1.0, 2.0, 1.0], [1.4, 2.0, 1.0], [1.2, 2.3, 0.9]])
    q = np.tile(STILL, (3, 1))
    offset = (0.05, 0.0, -0.1)
    first = retarget(_stream(p, q), Calibration(anchor_offset=offset), home_p=HOME_P, home_q=HOME_Q)
    np.testing.assert_allclose(first.p[0], HOME_P + offset, atol=1e-12)
    centred = retarget(
        _stream(p, q), Calibration(anchor="center", anchor_offset=offset), home_p=HOME_P, home_q=HOME_Q
    )
    np.testing.assert_allclose(centred.p[0], HOME_P + offset - [0.2, 0.15, -0.05], atol=1e-12)
    box = 0.5 * (centred.p.min(axis=0) + centred.p.max(axis=0))
    np.testing.assert_allclose(box, HOME_P + offset, atol=1e-12)
    # With scale 0.5, mirror (x flips) and y-up, the box of the mapped motion is still centred:
    # mapped displacements (−0.5·dx, 0.5·dz... ) computed by hand for the extreme samples.
    cal = Calibration(anchor="center", scale=0.5, mirror=True, up="y")
    out = retarget(_stream(p, q), cal, home_p=HOME_P, home_q=HOME_Q)
    # tracker (dx, dy, dz) → base (x, −z, y) → mirror (−x, −z, y) → ×0.5
    d = p - p[0]
    mapped = 0.5 * np.column_stack([-d[:, 0], -d[:, 2], d[:, 1]])
    centre = 0.5 * (mapped.min(axis=0) + mapped.max(axis=0))
    np.testing.assert_allclose(out.p, HOME_P + mapped - centre, atol=1e-12)
    # An invalid sample far away does not move the box.
    far = np.vstack([p, [[9.0, 9.0, 9.0]]])
    out_far = retarget(
        _stream(far, np.tile(STILL, (4, 1)), np.array([True, True, True, False])),
        Calibration(anchor="center"),
        home_p=HOME_P,
        home_q=HOME_Q,
    )
    np.testing.assert_allclose(out_far.p[:3], centred.p - offset, atol=1e-12)


def _turn(q_out: np.ndarray) -> np.ndarray:
    """Rotation vectors of the tool's turns from home, base frame (scipy)."""
    return Rotation.from_matrix(_matrix(q_out) @ _matrix(HOME_Q).T).as_rotvec()


def test_orientation_scaled_yaw_and_off() -> None:
    # Hand turns: 60° about z, then 90° about x, then 40° about z followed by 30° about x
    # (world axes: R = Rx(30) Rz(40)).
    turns = [
        Rotation.identity(),
        Rotation.from_euler("z", 60, degrees=True),
        Rotation.from_euler("x", 90, degrees=True),
        Rotation.from_euler("x", 30, degrees=True) * Rotation.from_euler("z", 40, degrees=True),
    ]
    q = np.array([_quat(r) for r in turns])
    p = np.zeros((4, 3))
    _, scaled = _relative(Calibration(orientation="scaled", rotation_scale=0.5), p, q)
    # Half the angle about the same axis.
    for k, r in enumerate(turns):
        np.testing.assert_allclose(_turn(scaled[k : k + 1])[0], 0.5 * r.as_rotvec(), atol=1e-12)
    _, yaw = _relative(Calibration(orientation="yaw"), p, q)
    np.testing.assert_allclose(_turn(yaw[1:2])[0], [0, 0, np.radians(60)], atol=1e-12)
    np.testing.assert_allclose(_turn(yaw[2:3])[0], [0, 0, 0], atol=1e-12)  # no vertical part
    # The twist of Rx(30) Rz(40) about z: q = (c15 c20, s15 c20, −s15 s20, c15 s20) → twist angle
    # 2·atan2(c15 s20, c15 c20) = 40°.
    np.testing.assert_allclose(_turn(yaw[3:4])[0], [0, 0, np.radians(40)], atol=1e-12)
    _, yaw_half = _relative(Calibration(orientation="yaw", rotation_scale=0.5), p, q)
    np.testing.assert_allclose(_turn(yaw_half[1:2])[0], [0, 0, np.radians(30)], atol=1e-12)
    _, off = _relative(Calibration(orientation="off"), p, np.zeros((4, 4)))  # unusable orientations
    np.testing.assert_allclose(off, np.tile(HOME_Q, (4, 1)), atol=0)
    _, full = _relative(Calibration(orientation="full"), p, q)
    for k, r in enumerate(turns):
        np.testing.assert_allclose(_turn(full[k : k + 1])[0], r.as_rotvec(), atol=1e-12)


def test_scaled_rotation_is_continuous_past_a_half_turn() -> None:
    # The hand turns steadily about z from 0 to 300°: the half-scaled tool turns 0 to 150° with no
    # jump at 180° (where the shortest-angle reading would flip to −180°).
    angle = np.radians(np.linspace(0.0, 300.0, 301))
    q = quat.from_rotvec(np.column_stack([0 * angle, 0 * angle, angle]))
    q, _ = quat.make_continuous(q)
    _, out = _relative(Calibration(orientation="scaled", rotation_scale=0.5), np.zeros((301, 3)), q)
    tool_turn = quat.rotation_angle(out, HOME_Q)
    np.testing.assert_allclose(tool_turn, 0.5 * angle, atol=1e-9)
    steps = quat.rotation_angle(out[1:], out[:-1])
    np.testing.assert_allclose(steps, np.radians(0.5), atol=1e-9)


def test_time_scale_stretches_the_stamps_from_the_first() -> None:
    p, q = _hand_motion(5)
    stream = _stream(p, q)
    stream = replace_t(stream, np.array([1_000, 11_000, 21_000, 31_001, 41_000], dtype=np.int64))
    out = retarget(stream, Calibration(time_scale=2.5), home_p=HOME_P, home_q=HOME_Q)
    np.testing.assert_array_equal(out.t_ns, [1_000, 26_000, 51_000, 76_002, 101_000])  # 30_001·2.5 rounds
    assert out.t_ns.dtype == np.int64
    same = retarget(stream, Calibration(), home_p=HOME_P, home_q=HOME_Q)
    np.testing.assert_array_equal(same.t_ns, stream.t_ns)
    np.testing.assert_allclose(out.p, same.p)


def replace_t(stream: PoseStream, t_ns: np.ndarray) -> PoseStream:
    return PoseStream(t_ns=t_ns, p=stream.p, q=stream.q, valid=stream.valid, source=stream.source)


def test_vertical_axis_finding_points_to_the_other_up_axis() -> None:
    rng = np.random.default_rng(3)
    # A Y-up capture: heights 0.9-1.3 m in y, the floor centred on the origin (z around −0.4).
    p_yup = np.column_stack(
        [rng.uniform(-0.3, 0.3, 200), rng.uniform(0.9, 1.3, 200), rng.uniform(-0.6, -0.2, 200)]
    )
    stream = _stream(p_yup, np.tile(STILL, (200, 1)))
    finding = vertical_axis_finding(stream, Calibration())
    assert finding is not None and finding.code == "vertical_axis"
    assert finding.details == {"up": "z", "suggested_up": "y"} and "--up y" in finding.message
    assert vertical_axis_finding(stream, Calibration(up="y")) is None
    # Z-up with a floor origin (heights in z) or an origin that is not on the floor: no finding.
    p_zup = p_yup[:, [0, 2, 1]]  # heights in z, y around −0.4
    assert vertical_axis_finding(_stream(p_zup, np.tile(STILL, (200, 1))), Calibration()) is None
    assert vertical_axis_finding(_stream(p_yup - 5.0, np.tile(STILL, (200, 1))), Calibration()) is None
    # The y-up reading of that z-up capture is the mirror case.
    flipped = vertical_axis_finding(_stream(p_zup, np.tile(STILL, (200, 1))), Calibration(up="y"))
    assert flipped is not None and flipped.details["suggested_up"] == "z"


def test_new_calibration_keys_are_checked_with_their_ranges() -> None:
    for kwargs, match in (
        ({"up": "x"}, "unknown up"),
        ({"anchor": "last"}, "unknown anchor"),
        ({"place": "manual"}, "unknown place"),
        ({"orientation": "pitch"}, "unknown orientation"),
        ({"rotation_scale": 1.5, "orientation": "scaled"}, r"rotation_scale must be in \[0, 1\]"),
        ({"rotation_scale": 0.5}, "needs orientation"),
        ({"time_scale": 0.5}, r"time_scale must be in \[1, 100\]"),
        ({"time_scale": float("nan")}, "time_scale"),
        ({"scale": 20.0}, "scale must be in"),
        ({"anchor_offset": (3.0, 0.0, 0.0)}, "±2 m"),
        ({"mode": "absolute", "anchor": "center"}, "relative mode only"),
        ({"mode": "absolute", "orientation": "off"}, "relative mode only"),
        ({"mode": "absolute", "place": "auto"}, "relative mode only"),
    ):
        with pytest.raises(ConfigError, match=match):
            Calibration(**kwargs)  # type: ignore[arg-type]


CALIBRATIONS = [
    Calibration(scale=0.4, mirror=True, q_base_tracker=(0.0, 0.0, 0.0, 1.0)),
    Calibration(mode="absolute", scale=0.9, mirror=True, p_hand_tool=(0.0, 0.0, 0.1)),
    Calibration(orientation="scaled", rotation_scale=0.5, anchor="center", up="y"),
    Calibration(orientation="yaw", rotation_scale=0.7, mirror=True),
    Calibration(orientation="off", time_scale=2.0),
]


@pytest.mark.parametrize("n", [1, 2, 7, 8, 15, 16, 1000])
@pytest.mark.parametrize("calibration", CALIBRATIONS, ids=range(len(CALIBRATIONS)))
def test_a_stream_mapped_in_blocks_is_the_stream_mapped_whole(
    monkeypatch: pytest.MonkeyPatch, n: int, calibration: Calibration
) -> None:
    import mirrorkit.motion.retarget as retarget_module

    rng = np.random.default_rng(n)
    p = rng.normal(0.0, 0.3, (n, 3))
    q = Rotation.random(n, random_state=n).as_quat()[:, [3, 0, 1, 2]]
    valid = rng.random(n) > 0.2
    valid[0] = True
    source = Source(path="hand.csv", format="test", name="Hand")
    s = PoseStream.from_arrays(np.arange(n) * 10_000_000, p, q, source, valid=valid)
    monkeypatch.setattr(retarget_module, "RETARGET_BLOCK", 7)
    mapped = retarget(s, calibration, home_p=HOME_P, home_q=HOME_Q)
    reference = retarget_module.reference_pose(s, calibration)
    p_whole, q_whole = retarget_arrays(p, q, calibration, home_p=HOME_P, home_q=HOME_Q, reference=reference)
    assert mapped.p.tobytes() == p_whole.tobytes() and mapped.q.tobytes() == q_whole.tobytes()


def test_a_y_up_hand_moving_in_a_horizontal_plane_points_to_up_y() -> None:
    """OptiTrack through a ROS driver (Y-up): y nearly constant at a hand's height, the motion in x
    and z, z never below the floor. The z-up reading keeps the hand above the floor, so only the
    flat height gives it away (issue 23: no finding, and the advice never tried --up y)."""
    rng = np.random.default_rng(8)
    n = 400
    s = np.linspace(0, 2 * np.pi, n)
    p_yup = np.column_stack([0.3 * np.sin(s), 1.05 + 0.004 * rng.normal(size=n), 0.5 + 0.25 * np.sin(2 * s)])
    finding = vertical_axis_finding(_stream(p_yup, np.tile(STILL, (n, 1))), Calibration())
    assert finding is not None and finding.details == {"up": "z", "suggested_up": "y"}
    assert "only 13 mm in y" in finding.message and "--up y" in finding.message
    assert vertical_axis_finding(_stream(p_yup, np.tile(STILL, (n, 1))), Calibration(up="y")) is None
    # The same motion captured z-up (z the flat height, y horizontal): nothing to say either way.
    p_zup = p_yup[:, [0, 2, 1]]
    assert vertical_axis_finding(_stream(p_zup, np.tile(STILL, (n, 1))), Calibration()) is None
    # A hand moving in all three directions at a height in y, z-up: no plane, no finding.
    p_free = p_yup.copy()
    p_free[:, 1] = 1.05 + 0.2 * np.cos(3 * s)
    assert vertical_axis_finding(_stream(p_free, np.tile(STILL, (n, 1))), Calibration()) is None
    # Nearly flat but not at a hand's height (a table-top origin, y around 0.05 m): no finding.
    p_table = p_yup.copy()
    p_table[:, 1] -= 1.0
    assert vertical_axis_finding(_stream(p_table, np.tile(STILL, (n, 1))), Calibration()) is None
