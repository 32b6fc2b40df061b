"""Dynamics: RNEA against Pinocchio's ABA and gravity, the impedance rollout, the lag estimate."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from test_ik import PERIOD_NS, smooth_joint_trajectory

from mirrorkit.core.errors import ConfigError
from mirrorkit.kernels import dynamics as _dynamics_kernel
from mirrorkit.motion.ik import solve_ik
from mirrorkit.robot.dynamics import (
    ImpedanceParams,
    VelocityLag,
    _lag_s,
    inverse_dynamics,
    rollout,
)
from mirrorkit.robot.model import Robot, forward_kinematics, load_robot


@pytest.fixture(scope="module")
def panda() -> Robot:
    return load_robot("panda")


@pytest.mark.parametrize("name", ["panda", "ur5"])
def test_aba_of_rnea_is_the_acceleration(name: str) -> None:
    robot = load_robot(name)
    rng = np.random.default_rng(0)
    m, n = 500, robot.nq
    q = rng.uniform(robot.limits.q_min, robot.limits.q_max, (m, n))
    dq = rng.normal(0.0, 1.0, (m, n))
    ddq = rng.normal(0.0, 5.0, (m, n))
    tau = inverse_dynamics(robot, q, dq, ddq)
    data = robot.new_data()
    for k in range(m):
        np.testing.assert_allclose(pin.aba(robot.model, data, q[k], dq[k], tau[k]), ddq[k], atol=1e-8)
        np.testing.assert_allclose(tau[k], pin.rnea(robot.model, data, q[k], dq[k], ddq[k]), atol=1e-12)


@pytest.mark.parametrize("name", ["panda", "xarm7", "ur5"])
def test_compiled_aba_and_gravity_match_pinocchio(name: str) -> None:
    """The rollout's own ABA, RNEA and g(q) (compiled, one loop over the samples) against Pinocchio's."""
    robot = load_robot(name)
    rng = np.random.default_rng(4)
    n = robot.nq
    data = robot.new_data()
    chain = robot.chain
    ddq, g = np.empty(n), np.empty(n)
    for _ in range(100):
        q = rng.uniform(robot.limits.q_min, robot.limits.q_max)
        dq = rng.normal(0.0, 1.5, n)
        tau = rng.normal(0.0, 10.0, n)
        _dynamics_kernel.forward_dynamics(chain, q, dq, tau, ddq)
        np.testing.assert_allclose(ddq, pin.aba(robot.model, data, q, dq, tau), rtol=1e-9, atol=1e-9)
        _dynamics_kernel.generalized_gravity(chain, q, g)
        np.testing.assert_allclose(g, pin.computeGeneralizedGravity(robot.model, data, q), atol=1e-12)
        _dynamics_kernel.inverse_dynamics(chain, q, dq, ddq, g)
        np.testing.assert_allclose(g, pin.rnea(robot.model, data, q, dq, ddq), rtol=1e-9, atol=1e-9)


def test_at_rest_the_torque_is_gravity(panda: Robot) -> None:
    rng = np.random.default_rng(1)
    q = rng.uniform(panda.limits.q_min, panda.limits.q_max, (50, 7))
    tau = inverse_dynamics(panda, q, np.zeros_like(q), np.zeros_like(q))
    data = panda.new_data()
    for k in range(50):
        np.testing.assert_allclose(tau[k], pin.computeGeneralizedGravity(panda.model, data, q[k]), atol=1e-12)
    # The Panda's shoulder holds its arm against gravity at home.
    home = inverse_dynamics(panda, panda.q_home[None], np.zeros((1, 7)), np.zeros((1, 7)))
    assert abs(home[0, 1]) > 1.0


def test_inverse_dynamics_checks_shapes(panda: Robot) -> None:
    # Shapes are the caller's contract (a bug if broken), values the input's.
    with pytest.raises(ValueError, match="shape"):
        inverse_dynamics(panda, np.zeros((3, 6)), np.zeros((3, 6)), np.zeros((3, 6)))
    with pytest.raises(ValueError, match="disagree"):
        inverse_dynamics(panda, np.zeros((3, 7)), np.zeros((2, 7)), np.zeros((3, 7)))
    assert inverse_dynamics(panda, np.zeros((0, 7)), np.zeros((0, 7)), np.zeros((0, 7))).shape == (0, 7)


def test_holding_home_the_simulated_arm_stays(panda: Robot) -> None:
    m = 2000
    t = np.arange(m, dtype=np.int64) * PERIOD_NS
    q = np.tile(panda.q_home, (m, 1))
    out = rollout(panda, t, q, np.zeros_like(q))
    assert np.abs(out.tracking_error_rad).max() < 1e-9
    assert out.tracking_error_mm.max() < 1e-6
    assert out.saturated_samples == 0
    assert out.lag_s == 0.0
    # The torque is gravity compensation alone.
    data = panda.new_data()
    np.testing.assert_allclose(
        out.tau[0], pin.computeGeneralizedGravity(panda.model, data, panda.q_home), atol=1e-9
    )


def test_smooth_motion_is_tracked_with_a_small_lag(panda: Robot) -> None:
    t, q_ref = smooth_joint_trajectory(panda, 6.0, seed=5)
    p, w = forward_kinematics(panda, q_ref)
    jt = solve_ik(panda, t, p, w)
    plain = rollout(panda, t, jt.q, jt.dq, jt.ddq, params=ImpedanceParams(feedforward=False))
    assert plain.substeps == 1
    assert np.all(np.isfinite(plain.q))
    # m ë + D ė + K e = m q̈_d: without feed-forward the error follows the commanded acceleration,
    # a lag of a few milliseconds for this slow motion at ω_n = 25 rad/s.
    assert 0.001 < plain.lag_s < 0.05
    assert plain.tracking_error_mm.max() < 20.0
    fed = rollout(panda, t, jt.q, jt.dq, jt.ddq)  # the default: with the feed-forward
    assert fed.lag_s < plain.lag_s / 3
    assert fed.tracking_error_mm.max() < plain.tracking_error_mm.max() / 3
    assert np.all(np.abs(fed.tau) <= panda.limits.tau_max)


def test_the_feedforward_of_the_step_lands_on_the_command(panda: Robot) -> None:
    """The feed-forward of the step k−1 → k is RNEA at sample k−1 with sample k's acceleration:
    semi-implicit Euler then lands on the command exactly, so an unsaturated arm in one substep has
    no tracking error but rounding (with sample k−1's acceleration it lagged by ~0.4 mm)."""
    t, q_ref = smooth_joint_trajectory(panda, 6.0, seed=5)
    p, w = forward_kinematics(panda, q_ref)
    jt = solve_ik(panda, t, p, w)
    fed = rollout(panda, t, jt.q, jt.dq, jt.ddq)
    assert fed.substeps == 1 and fed.saturated_samples == 0
    assert np.abs(fed.tracking_error_rad).max() < 1e-12
    assert fed.tracking_error_mm.max() < 1e-9
    # Pinocchio's ABA from the command's sample k−1 under that torque reaches sample k.
    data = panda.new_data()
    for k in (1, 2500, 5999):
        a = pin.aba(panda.model, data, jt.q[k - 1], jt.dq[k - 1], fed.tau[k])
        np.testing.assert_allclose(jt.dq[k - 1] + 1e-3 * a, jt.dq[k], atol=1e-10)
    # In substeps the step is integrated more finely than the command was made: a small error.
    fine = rollout(panda, t, jt.q, jt.dq, jt.ddq, params=ImpedanceParams(substeps=4))
    assert 1e-9 < fine.tracking_error_mm.max() < 0.5


def test_torques_saturate_at_the_effort_limits(panda: Robot) -> None:
    m = 500
    t = np.arange(m, dtype=np.int64) * PERIOD_NS
    q = np.tile(panda.q_home + 0.5, (m, 1))  # a step of 0.5 rad on every joint
    q = np.clip(q, panda.limits.q_min, panda.limits.q_max)
    q[0] = panda.q_home
    out = rollout(panda, t, q, np.zeros_like(q), params=ImpedanceParams(natural_frequency_rad_s=60.0))
    assert out.saturated_samples > 0
    assert np.all(np.abs(out.tau) <= panda.limits.tau_max + 1e-12)
    assert np.all(np.isfinite(out.q))


def test_stiff_gains_get_substeps_and_stay_stable(panda: Robot) -> None:
    # libfranka's joint impedance example gains, on links without motor inertia.
    params = ImpedanceParams(
        stiffness=(600, 600, 600, 600, 250, 150, 50), damping=(50, 50, 50, 50, 30, 25, 15)
    )
    t, q_ref = smooth_joint_trajectory(panda, 2.0, seed=6)
    dq = np.gradient(q_ref, 1e-3, axis=0)
    out = rollout(panda, t, q_ref, dq, params=params)
    assert out.substeps > 1
    assert np.all(np.isfinite(out.q)) and out.tracking_error_mm.max() < 20.0
    with pytest.raises(ConfigError, match="stiffness"):
        rollout(panda, t, q_ref, dq, params=ImpedanceParams(stiffness=(1.0, 2.0)))
    # Without ddq_d the feed-forward takes the backward differences of dq_d.
    ddq = np.vstack([np.zeros((1, 7)), np.diff(dq, axis=0) / 1e-3])
    np.testing.assert_array_equal(rollout(panda, t, q_ref, dq, ddq, params=params).q, out.q)


def test_lag_estimate_finds_a_known_delay() -> None:
    rng = np.random.default_rng(2)
    m = 5000
    t = np.arange(m, dtype=np.int64) * PERIOD_NS
    signal = np.cumsum(rng.normal(size=(m + 100, 3)), axis=0)
    signal -= signal.mean(axis=0)
    command = signal[100:]
    delayed = signal[63 : 63 + m]  # delayed by 37 samples
    assert _lag_s(t, command, delayed, 1.0) == pytest.approx(0.037, abs=5e-4)
    assert _lag_s(t, command, command, 1.0) == pytest.approx(0.0, abs=5e-4)


def test_rollout_in_chunks_equals_one_piece(panda: Robot) -> None:
    """A trajectory simulated chunk by chunk (any sizes) gives the same bits as in one piece."""
    t, q_ref = smooth_joint_trajectory(panda, 3.0, seed=7)
    p, w = forward_kinematics(panda, q_ref)
    jt = solve_ik(panda, t, p, w)
    params = ImpedanceParams(natural_frequency_rad_s=25.0, substeps=3)
    whole = rollout(panda, t, jt.q, jt.dq, jt.ddq, params=params)
    assert whole.substeps == 3
    for size in (997, 1234):
        parts, state = [], None
        for a in range(0, t.shape[0], size):
            sl = slice(a, a + size)
            part = rollout(panda, t[sl], jt.q[sl], jt.dq[sl], jt.ddq[sl], params=params, state=state)
            parts.append(part)
            state = part.state
        for name in ("q", "dq", "tau", "tracking_error_mm"):
            np.testing.assert_array_equal(
                np.concatenate([getattr(x, name) for x in parts]), getattr(whole, name)
            )


def test_velocity_lag_does_not_depend_on_the_chunks() -> None:
    rng = np.random.default_rng(4)
    m = 30_000
    signal = np.cumsum(rng.normal(size=(m + 50, 7)), axis=0)
    command, delayed = signal[50:], signal[21 : 21 + m]
    lags = set()
    for size in (997, 8192, 10_000, m):
        lag = VelocityLag(1e-3, 1.0)
        for a in range(0, m, size):
            lag.feed(command[a : a + size], delayed[a : a + size])
        lags.add(lag.result())
    assert len(lags) == 1 and lags.pop() == pytest.approx(0.029, abs=5e-4)
