"""Inverse kinematics: accuracy against Pinocchio's FK, limits on every sample, hard targets, chunking."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import numpy.typing as npt
import pinocchio as pin
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mirrorkit.config import load_verify
from mirrorkit.core.errors import ConfigError, InputError, NotWithinLimits
from mirrorkit.kernels import kinematics as _kinematics_kernel
from mirrorkit.kernels.joint_limits import BY_POSITION
from mirrorkit.motion.ik import IKParams, JointTrajectory, solve_ik
from mirrorkit.robot.model import Robot, forward_kinematics, load_robot

PERIOD_NS = 1_000_000


def smooth_joint_trajectory(
    robot: Robot, seconds: float, seed: int, amplitude_rad: float = 0.3, f_max_hz: float = 0.4
) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.float64]]:
    """A smooth 1 kHz joint motion from home, at rest at t = 0, inside the limits (sums of sines)."""
    rng = np.random.default_rng(seed)
    t = np.arange(round(seconds * 1000)) * 1e-3
    q = np.tile(robot.q_home, (t.shape[0], 1))
    for _ in range(3):
        a = rng.uniform(-amplitude_rad, amplitude_rad, robot.nq) / 3
        f = rng.uniform(0.05, f_max_hz, robot.nq)
        # a(1 − cos ωt): starts at home with zero velocity.
        q += a * (1.0 - np.cos(2 * np.pi * f * t[:, None]))
    q = np.clip(q, robot.limits.q_min + 0.05, robot.limits.q_max - 0.05)
    return np.arange(t.shape[0], dtype=np.int64) * PERIOD_NS, q


def smooth_targets(
    robot: Robot, seconds: float, seed: int
) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """Reachable tool targets: the FK of :func:`smooth_joint_trajectory`."""
    t, q = smooth_joint_trajectory(robot, seconds, seed)
    p, w = forward_kinematics(robot, q)
    return t, p, w


def _pinocchio_pose_error(robot: Robot, q: np.ndarray, p: np.ndarray, w: np.ndarray) -> tuple[float, float]:
    """Position [mm] and angle [deg] between the FK of q (by Pinocchio) and the target."""
    data = robot.new_data()
    pin.framesForwardKinematics(robot.model, data, q)
    oMf = data.oMf[robot.ee_frame_id]
    target = pin.Quaternion(w[0], w[1], w[2], w[3]).toRotationMatrix()
    angle = np.linalg.norm(pin.log3(target @ oMf.rotation.T))
    return float(np.linalg.norm(oMf.translation - p) * 1e3), float(np.degrees(angle))


def _assert_within_limits(robot: Robot, jt: JointTrajectory) -> None:
    """Position, velocity, acceleration and jerk limits on every sample, recomputed here from the
    joint positions alone by backward differences (at rest before the first sample)."""
    lim = robot.limits
    assert np.all(jt.q >= lim.q_min) and np.all(jt.q <= lim.q_max)
    dt = np.diff(jt.t_ns)[:, None] * 1e-9
    v = np.vstack([np.zeros((1, robot.nq)), np.diff(jt.q, axis=0) / dt])
    a = np.vstack([np.zeros((1, robot.nq)), np.diff(v, axis=0) / dt])
    j = np.vstack([np.zeros((1, robot.nq)), np.diff(a, axis=0) / dt])
    assert lim.ddq_max is not None and lim.dddq_max is not None
    for name, x, limit in (
        ("velocity", v, lim.dq_max),
        ("acceleration", a, lim.ddq_max),
        ("jerk", j, lim.dddq_max),
    ):
        worst = float(np.max(np.abs(x) / limit))
        assert worst <= 1.0, f"joint {name} at {worst:.9g}× its limit"


@pytest.fixture(scope="module")
def panda() -> Robot:
    return load_robot("panda")


@pytest.mark.parametrize("name", ["panda", "xarm7", "ur5"])
def test_kernel_jacobian_matches_pinocchio(name: str) -> None:
    robot = load_robot(name)
    rng = np.random.default_rng(7)
    n = robot.nq
    R, p, J = np.empty((3, 3)), np.empty(3), np.empty((6, n))
    origins, axes = np.empty((n, 3)), np.empty((n, 3))
    data = robot.new_data()
    for _ in range(32):
        q = rng.uniform(robot.limits.q_min, robot.limits.q_max)
        _kinematics_kernel.fk_jacobian(robot.chain, q, R, p, J, origins, axes)
        ref = pin.computeFrameJacobian(robot.model, data, q, robot.ee_frame_id, pin.LOCAL_WORLD_ALIGNED)
        np.testing.assert_allclose(J, ref, atol=1e-12)


@pytest.mark.parametrize("name", ["panda", "xarm7", "ur5"])
def test_smooth_reachable_trajectory_is_tracked_accurately(name: str) -> None:
    robot = load_robot(name)
    t, p, w = smooth_targets(robot, 10.0, seed=1)
    jt = solve_ik(robot, t, p, w)
    assert jt.residual_mm.max() < 0.1 and jt.residual_deg.max() < 0.1
    assert jt.findings == ()
    # The tool pose it reports is the forward kinematics of its joints, to the bit.
    fk_p, fk_q = forward_kinematics(robot, jt.q)
    np.testing.assert_array_equal(jt.tool_p, fk_p)
    np.testing.assert_array_equal(jt.tool_q, fk_q)
    _assert_within_limits(robot, jt)
    # The reported residual is what Pinocchio's forward kinematics of the joints gives.
    for k in range(0, t.shape[0], 499):
        mm, deg = _pinocchio_pose_error(robot, jt.q[k], p[k], w[k])
        assert mm <= jt.residual_mm[k] + 1e-9 and deg <= jt.residual_deg[k] + 1e-7
        assert abs(mm - jt.residual_mm[k]) < 1e-9


def test_condition_number_matches_an_svd(panda: Robot) -> None:
    t, p, w = smooth_targets(panda, 3.0, seed=2)
    jt = solve_ik(panda, t, p, w)
    data = panda.new_data()
    for k in (0, 1, 10, 1000, 2999):
        J = pin.computeFrameJacobian(panda.model, data, jt.q[k], panda.ee_frame_id, pin.LOCAL_WORLD_ALIGNED)
        s = np.linalg.svd(J, compute_uv=False)  # rotation weight 1 m/rad: J is the weighted Jacobian
        assert jt.condition_number[k] == pytest.approx(s[0] / s[-1], rel=1e-3)


def test_velocities_and_accelerations_integrate_back_to_the_joints(panda: Robot) -> None:
    t, p, w = smooth_targets(panda, 2.0, seed=3)
    jt = solve_ik(panda, t, p, w)
    dt = 1e-3
    # Semi-implicit Euler from rest: dq[k] = dq[k-1] + ddq[k]·dt, q[k] = q[k-1] + dq[k]·dt.
    dq = np.cumsum(jt.ddq * dt, axis=0)
    q = jt.q[0] + np.cumsum(dq * dt, axis=0) - dq[0] * dt
    np.testing.assert_allclose(dq, jt.dq, atol=1e-9)
    np.testing.assert_allclose(q, jt.q, atol=1e-9)
    assert np.all(jt.dq[0] == 0.0) and np.all(jt.ddq[0] == 0.0)
    # A smooth command gives smooth joints: finite-difference jerk stays small.
    jerk = np.diff(jt.ddq[3:], axis=0) / dt  # past the start, where the test motion's ddq steps up
    assert np.abs(jerk).max() < 50.0


@pytest.mark.parametrize("seed", range(6))
def test_limits_hold_on_every_sample_of_random_wild_targets(panda: Robot, seed: int) -> None:
    """Random walks with jumps across and beyond the workspace: limits hold, nothing blows up."""
    rng = np.random.default_rng(seed)
    m = 3000
    t = np.arange(m, dtype=np.int64) * PERIOD_NS
    p0, w0 = panda.home_pose()
    steps = rng.normal(0.0, 2e-3, (m, 3))
    steps[rng.random(m) < 0.003] += rng.normal(0.0, 0.3, 3)  # occasional jumps
    p = p0 + np.cumsum(steps, axis=0)
    rot = rng.normal(0.0, 0.01, (m, 3)).cumsum(axis=0)
    angle = np.linalg.norm(rot, axis=1, keepdims=True)
    axis = rot / np.maximum(angle, 1e-12)
    dw = np.concatenate([np.cos(angle / 2), np.sin(angle / 2) * axis], axis=1)
    w = np.array([(pin.Quaternion(*a) * pin.Quaternion(*w0)).coeffs() for a in dw])[:, [3, 0, 1, 2]]
    jt = solve_ik(panda, t, p, w)
    assert np.all(np.isfinite(jt.q)) and np.all(np.isfinite(jt.residual_mm))
    _assert_within_limits(panda, jt)


def test_target_beyond_reach_gives_best_pose_and_a_finding(panda: Robot) -> None:
    m = 3000
    t = np.arange(m, dtype=np.int64) * PERIOD_NS
    p0, w0 = panda.home_pose()
    p = np.tile(p0, (m, 1))
    p[:, 0] += np.linspace(0.0, 1.5, m)  # 1.8 m from the base: far out of reach
    w = np.tile(w0, (m, 1))
    jt = solve_ik(panda, t, p, w)
    codes = {f.code for f in jt.findings}
    assert "ik_unreached" in codes
    assert np.all(np.isfinite(jt.q))
    _assert_within_limits(panda, jt)
    # Best reachable: the tool ends stretched toward the target, as far out as the arm reaches.
    reached, _ = forward_kinematics(panda, jt.q[-1:])
    assert reached[0, 0] > 0.7
    assert jt.residual_mm[-1] == pytest.approx(np.linalg.norm(p[-1] - reached[0]) * 1e3, rel=1e-9)
    # And it settles there instead of thrashing.
    assert np.abs(jt.dq[-200:]).max() < 0.5


def test_stretched_arm_stays_finite(panda: Robot) -> None:
    q_stretched = panda.q_home.copy()
    q_stretched[[1, 3, 5]] = [0.0, -0.0698, 0.0]
    p, w = forward_kinematics(panda, q_stretched[None])
    m = 3500
    t = np.arange(m, dtype=np.int64) * PERIOD_NS
    # Back and forth along the singular (radial, here vertical) direction, partly out of reach,
    # then holding a reachable point below.
    z = np.full(m, -0.03)
    z[:2000] = 0.05 * np.sin(np.linspace(0, 4 * np.pi, 2000))
    targets = np.tile(p[0], (m, 1))
    targets[:, 2] += z
    jt = solve_ik(panda, t, targets, np.tile(w[0], (m, 1)), q_init=q_stretched)
    assert np.all(np.isfinite(jt.q)) and np.all(np.isfinite(jt.condition_number))
    _assert_within_limits(panda, jt)
    assert "ik_near_singular" in {f.code for f in jt.findings}
    # Near the singularity the joints would need unbounded speed: the arm lags (held at a limit),
    # but it never runs off. (Once the elbow is held straight at its limit, the damped step toward
    # a target below points through the limit: the arm stays there, short of the target, and says
    # so; it does not thrash.)
    assert "joint_limited" in {f.code for f in jt.findings}
    assert jt.residual_mm.max() < 60.0
    assert np.abs(jt.dq[-500:]).max() < 1e-3


@pytest.mark.parametrize("torques", [False, True], ids=["joint-limits", "with-torques"])
def test_joint_brakes_before_its_position_limit(panda: Robot, torques: bool) -> None:
    """A target that turns the base past joint 1's limit: the joint slows within its q̈_max and jerk
    (the franka profile's 15 rad/s², 7500 rad/s³) and comes to rest at the limit, instead of
    stopping dead; the joint's samples say the position limit held it. With the torques in the
    motion (the default) the brake ramps its deceleration at the jerk the torque rate allows
    (``brake_jerk``: 58 rad/s³ for joint 1) up to ``BRAKE_ACCELERATION_SHARE`` of q̈_max, so it
    starts earlier and brakes softer."""
    m = 7000
    t = np.arange(m, dtype=np.int64) * PERIOD_NS
    s = np.linspace(0.0, 7.0, m)
    q = np.tile(panda.q_home, (m, 1))
    q[:, 0] = np.where(s < 0.5, s**2, s - 0.25)  # up to 1 rad/s, to 6.75 rad: far past 2.8973
    p, w = forward_kinematics(panda, q)
    jt = solve_ik(panda, t, p, w, params=IKParams(torque_limits=torques))
    _assert_within_limits(panda, jt)

    assert "joint_limited" in {f.code for f in jt.findings}
    held = jt.bound_by[:, 0] == BY_POSITION
    first = int(np.argmax(held))
    assert first > 0
    # It braked on the way: well before it came to rest the joint decelerated.
    stop = int(np.argmax(np.abs(jt.dq[first:, 0]) < 1e-6)) + first
    assert jt.q[stop, 0] == pytest.approx(panda.limits.q_max[0], abs=1e-6)
    if not torques:
        assert np.min(jt.ddq[first:stop, 0]) < -0.9 * panda.limits.ddq_max[0]  # type: ignore[index]
    else:  # the brake's own jerk and deceleration, by differences of the motion's accelerations
        from mirrorkit.motion.ik import BRAKE_ACCELERATION_SHARE, TORQUE_DESIGN_FACTOR, brake_jerk

        assert panda.limits.dtau_max is not None and panda.limits.ddq_max is not None
        soft = brake_jerk(panda, tuple(panda.limits.dtau_max * TORQUE_DESIGN_FACTOR))[0]
        jerk = np.abs(np.diff(jt.ddq[first:stop, 0])) / (PERIOD_NS * 1e-9)
        assert np.percentile(jerk, 90) <= 1.001 * soft < 100.0  # the brake ramps at its soft jerk
        decel = -np.min(jt.ddq[first:stop, 0])
        assert 0.9 * BRAKE_ACCELERATION_SHARE * panda.limits.ddq_max[0] < decel
        assert decel <= 1.001 * BRAKE_ACCELERATION_SHARE * panda.limits.ddq_max[0]


def test_jump_is_followed_within_the_limits_and_the_limits_are_named(panda: Robot) -> None:
    p0, w0 = panda.home_pose()
    start = solve_ik(panda, [0], p0[None], w0[None])
    m = 1500
    t = np.arange(1, m + 1, dtype=np.int64) * PERIOD_NS
    p = np.tile(p0 + np.array([0.0, 0.2, -0.1]), (m, 1))
    jt = solve_ik(panda, t, p, np.tile(w0, (m, 1)), state=start.state)
    limited = next(f for f in jt.findings if f.code == "joint_limited")
    assert limited.count == int(np.any(jt.bound_by != 0, axis=1).sum()) > 10
    assert limited.t_ns == t[0]
    assert {h["limit"] for h in limited.details["held"]} <= {
        *("position", "velocity", "acceleration", "jerk", "torque", "torque-rate")
    }
    # The whole state carries on from the previous chunk (at rest there): the limits hold across.
    both = replace(jt, t_ns=np.concatenate([[0], t]), q=np.vstack([start.q, jt.q]))
    _assert_within_limits(panda, both)
    assert jt.residual_mm[0] > 100.0 and jt.residual_mm[-1] < 1e-6


def test_null_space_pull_returns_to_home(panda: Robot) -> None:
    """Holding the home pose from another configuration of the same pose, the elbow drifts home."""
    p0, w0 = panda.home_pose()
    m = 8000
    t = np.arange(m, dtype=np.int64) * PERIOD_NS
    hold_p, hold_w = np.tile(p0, (m, 1)), np.tile(w0, (m, 1))
    params = IKParams(null_gain_per_s=5.0)
    # Another configuration of the same tool pose: let the self-motion drift to another home.
    elsewhere = load_robot("panda", home=panda.q_home + np.array([0.5, 0.0, -0.5, 0.0, 0.4, 0.0, 0.0]))
    q_other = solve_ik(elsewhere, t, hold_p, hold_w, q_init=panda.q_home, params=params).q[-1]
    assert np.abs(q_other - panda.q_home).max() > 0.1
    jt = solve_ik(panda, t, hold_p, hold_w, q_init=q_other, params=params)
    assert jt.residual_mm.max() < 1e-3
    assert np.abs(jt.q[-1] - panda.q_home).max() < 0.01


def test_chunks_give_the_same_result_as_one_piece(panda: Robot) -> None:
    t, p, w = smooth_targets(panda, 3.0, seed=4)
    whole = solve_ik(panda, t, p, w)
    first = solve_ik(panda, t[:1234], p[:1234], w[:1234])
    second = solve_ik(panda, t[1234:], p[1234:], w[1234:], state=first.state)
    np.testing.assert_array_equal(np.concatenate([first.q, second.q]), whole.q)
    np.testing.assert_array_equal(np.concatenate([first.ddq, second.ddq]), whole.ddq)
    np.testing.assert_array_equal(
        np.concatenate([first.condition_number, second.condition_number]), whole.condition_number
    )


@pytest.mark.parametrize("name", ["xarm7", "ur5"])
def test_unreachable_start_is_reported(name: str) -> None:
    robot = load_robot(name)
    p0, w0 = robot.home_pose()
    jt = solve_ik(robot, [0, PERIOD_NS], np.tile(p0 + np.array([3.0, 0.0, 0.0]), (2, 1)), np.tile(w0, (2, 1)))
    assert {"ik_start_unreached", "ik_unreached"} <= {f.code for f in jt.findings}


def test_bad_inputs_are_input_errors(panda: Robot) -> None:
    p0, w0 = panda.home_pose()
    with pytest.raises(InputError, match="NaN"):
        solve_ik(panda, [0, 1], [p0, [np.nan, 0, 0]], [w0, w0])
    with pytest.raises(InputError, match="increase"):
        solve_ik(panda, [0, 0], [p0, p0], [w0, w0])
    with pytest.raises(ValueError, match="shapes"):  # the caller's bug, not the input's
        solve_ik(panda, [0], [p0, p0], [w0])
    with pytest.raises(InputError, match="unit"):
        solve_ik(panda, [0], [p0], [2 * w0])
    with pytest.raises(ConfigError, match="iterations must be a whole number from 1"):
        load_verify(None, {"ik": {"iterations": 0}})  # each key's range has one home: config.KEYS
    with pytest.raises(NotWithinLimits, match="outside the joint limits") as outside:
        solve_ik(panda, [0], [p0], [w0], q_init=np.zeros(7))
    # Joint 4 of the Panda cannot be straight: its range is -3.07..-0.07 rad.
    assert (outside.value.joint, outside.value.value) == ("panda_joint4", 0.0)
    assert outside.value.limit == outside.value.upper == panda.limits.q_max[3]
    start = solve_ik(panda, [0], [p0], [w0])
    with pytest.raises(ValueError, match="not both"):
        solve_ik(panda, [1], [p0], [w0], q_init=panda.q_home, state=start.state)
    with pytest.raises(InputError, match="before the previous one ended"):
        solve_ik(panda, [0], [p0], [w0], state=start.state)
    empty = solve_ik(panda, np.zeros(0), np.zeros((0, 3)), np.zeros((0, 4)))
    assert len(empty) == 0 and empty.q.shape == (0, 7)


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    seed=st.integers(0, 2**32 - 1),
    step_m=st.sampled_from([1e-4, 1e-3, 5e-3]),
    jump_m=st.sampled_from([0.0, 0.1, 0.5, 2.0]),
    spin=st.sampled_from([0.0, 0.01, 0.05]),
    margin=st.sampled_from([0.0, 0.01, 0.2]),
)
def test_random_targets_never_break_a_joint_limit(
    panda: Robot, seed: int, step_m: float, jump_m: float, spin: float, margin: float
) -> None:
    """Random walks of the target, gentle to wild, with jumps and spins, reachable or not: the joint
    motion holds every position, velocity, acceleration and jerk limit (recomputed from q)."""
    rng = np.random.default_rng(seed)
    m = 600
    t = np.arange(m, dtype=np.int64) * PERIOD_NS
    p0, w0 = panda.home_pose()
    steps = rng.normal(0.0, step_m, (m, 3))
    steps[rng.random(m) < 0.01] += rng.normal(0.0, jump_m + 1e-12, 3)
    p = p0 + np.cumsum(steps, axis=0)
    rot = rng.normal(0.0, spin + 1e-12, (m, 3)).cumsum(axis=0)
    angle = np.linalg.norm(rot, axis=1, keepdims=True)
    axis = rot / np.maximum(angle, 1e-12)
    dw = np.concatenate([np.cos(angle / 2), np.sin(angle / 2) * axis], axis=1)
    w = np.array([(pin.Quaternion(*a) * pin.Quaternion(*w0)).coeffs() for a in dw])[:, [3, 0, 1, 2]]
    jt = solve_ik(panda, t, p, w, position_margin_rad=margin)
    assert np.all(np.isfinite(jt.q))
    _assert_within_limits(panda, jt)
    inset = min(margin, 0.25 * float(np.min(panda.limits.q_max - panda.limits.q_min)))
    assert np.all(jt.q >= panda.limits.q_min + inset - 1e-9) and np.all(
        jt.q <= panda.limits.q_max - inset + 1e-9
    )


def test_solve_poses_reaches_each_pose_on_its_own(panda: Robot) -> None:
    """Poses far apart, each the FK of a random configuration: every one is reached, the first the
    same as solve_ik's static solve of a first sample, and an unreachable one is reported as such."""
    from mirrorkit.motion.ik import solve_poses

    rng = np.random.default_rng(7)
    lim = panda.limits
    mid, half = 0.5 * (lim.q_min + lim.q_max), 0.25 * (lim.q_max - lim.q_min)
    q_true = panda.q_home + rng.uniform(-0.5, 0.5, (6, panda.nq)) * np.minimum(half, 0.6)
    q_true = np.clip(q_true, mid - 0.8 * (mid - lim.q_min), mid + 0.8 * (lim.q_max - mid))
    p, w = forward_kinematics(panda, q_true)
    p = np.vstack([p, [[2.0, 0.0, 0.5]]])  # 2 m out: beyond reach
    w = np.vstack([w, w[:1]])
    params = IKParams(static_iterations=200)
    joints, mm, deg, cond = solve_poses(panda, p, w, params=params)
    assert joints.shape == (7, panda.nq) and mm.shape == deg.shape == cond.shape == (7,)
    assert np.all(mm[:6] < 1e-3) and np.all(deg[:6] < 1e-3)
    assert mm[6] > 1000.0  # more than a metre short
    p_reached, _ = forward_kinematics(panda, joints[:6])
    np.testing.assert_allclose(p_reached, p[:6], atol=1e-5)
    assert np.all((joints >= lim.q_min) & (joints <= lim.q_max))
    first = solve_ik(panda, np.zeros(1, dtype=np.int64), p[:1], w[:1], params=params)
    np.testing.assert_allclose(joints[0], first.q[0], atol=1e-12)
    assert cond[0] == pytest.approx(first.condition_number[0], rel=1e-12)
