"""IK and dynamics at 1 kHz: µs per sample for IK, inverse dynamics and the impedance rollout, against
the budget of 20 µs per sample (verify-limits ≥ 50× real time), and side by side with pin-pink's
differential IK on the same trajectory (a benchmark-only peer: ``pip install pin-pink daqp``)."""

from __future__ import annotations

import importlib.util

import numpy as np
import pytest
from benchutil import best_of, report
from test_ik import smooth_targets

from mirrorkit.motion.ik import solve_ik
from mirrorkit.robot.dynamics import inverse_dynamics, rollout
from mirrorkit.robot.model import Robot, load_robot

SECONDS = 60.0
PINK_SECONDS = 5.0
BUDGET_US = 20.0


@pytest.fixture(scope="module")
def panda() -> Robot:
    return load_robot("panda")


def _pink_ik(robot: Robot, p: np.ndarray, w: np.ndarray, dt: float) -> np.ndarray:
    """pink's differential IK: one QP per sample (frame task + posture task, configuration and
    velocity limits), integrated at dt, as pink's examples do."""
    import pink
    import pinocchio as pin
    from pink.tasks import FrameTask, PostureTask

    data = robot.new_data()
    configuration = pink.Configuration(robot.model, data, robot.q_home.copy())
    frame = FrameTask(robot.ee_frame, position_cost=1.0, orientation_cost=1.0)
    posture = PostureTask(cost=1e-3)
    posture.set_target(robot.q_home)
    q_out = np.empty((p.shape[0], robot.nq))
    for k in range(p.shape[0]):
        quaternion = pin.Quaternion(w[k, 0], w[k, 1], w[k, 2], w[k, 3])
        frame.set_target(pin.SE3(quaternion.toRotationMatrix(), p[k]))
        velocity = pink.solve_ik(configuration, [frame, posture], dt, solver="daqp", safety_break=False)
        configuration.integrate_inplace(velocity, dt)
        q_out[k] = configuration.q
    return q_out


def test_ik_and_dynamics_per_sample(panda: Robot) -> None:
    t, p, w = smooth_targets(panda, SECONDS, seed=11)
    m = t.shape[0]
    solve_ik(panda, t[:10], p[:10], w[:10])  # compile / load the cached kernels
    jt = solve_ik(panda, t, p, w)
    rollout(panda, t[:10], jt.q[:10], jt.dq[:10], jt.ddq[:10])

    ik_us = best_of(lambda: solve_ik(panda, t, p, w)) / m * 1e6
    id_us = best_of(lambda: inverse_dynamics(panda, jt.q, jt.dq, jt.ddq)) / m * 1e6
    ro_us = best_of(lambda: rollout(panda, t, jt.q, jt.dq, jt.ddq), repeat=2) / m * 1e6
    report(
        "ik+dynamics panda 1 kHz",
        samples=m,
        ik_us=ik_us,
        inverse_dynamics_us=id_us,
        rollout_us=ro_us,
        ik_plus_id_us=ik_us + id_us,
        all_us=ik_us + id_us + ro_us,
        realtime_factor_ik_id=1000.0 / (ik_us + id_us),
        realtime_factor_all=1000.0 / (ik_us + id_us + ro_us),
        residual_max_mm=float(jt.residual_mm.max()),
    )
    assert jt.residual_mm.max() < 0.1
    assert ik_us + id_us + ro_us < BUDGET_US


def test_ik_side_by_side_with_pink(panda: Robot) -> None:
    if importlib.util.find_spec("pink") is None:
        pytest.skip("pin-pink is not installed: `pip install pin-pink daqp` for the comparison")
    t, p, w = smooth_targets(panda, PINK_SECONDS, seed=12)
    m = t.shape[0]
    solve_ik(panda, t[:10], p[:10], w[:10])
    ours_us = best_of(lambda: solve_ik(panda, t, p, w)) / m * 1e6
    ours = solve_ik(panda, t, p, w)
    pink_q: list[np.ndarray] = []
    pink_us = best_of(lambda: pink_q.append(_pink_ik(panda, p, w, 1e-3)), repeat=1) / m * 1e6
    from mirrorkit.robot.model import forward_kinematics

    reached, _ = forward_kinematics(panda, pink_q[0])
    pink_mm = np.linalg.norm(reached - p, axis=1) * 1e3
    report(
        "ik vs pink panda 1 kHz",
        samples=m,
        mirrorkit_us=ours_us,
        pink_us=pink_us,
        ratio=pink_us / ours_us,
        mirrorkit_residual_max_mm=float(ours.residual_mm.max()),
        pink_residual_max_mm=float(pink_mm.max()),
    )
    assert ours_us < pink_us
