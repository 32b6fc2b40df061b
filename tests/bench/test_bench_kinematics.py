"""Why the kinematics and dynamics are hand-written kernels: Pinocchio's own algorithms driven from a
Python loop over the same 1 kHz trajectory, beside mirrorkit's compiled loops (µs per sample).

- FK + Jacobian: ``pinocchio.computeFrameJacobian`` (``LOCAL_WORLD_ALIGNED``, which runs the joints'
  forward kinematics) and ``updateFramePlacement`` (the tool pose) per sample, against
  :func:`mirrorkit.kernels.kinematics.fk_batch` (the same tool pose and 6×n Jacobian per sample, in
  one compiled loop; :func:`mirrorkit.kernels.ik.solve_trajectory` calls the same ``fk_jacobian``
  two to three times per sample).
- ABA + g(q): ``pinocchio.aba`` and ``computeGeneralizedGravity`` per integration step, against
  :func:`mirrorkit.kernels.dynamics.rollout` per step, which does more: each step the joint
  transforms, one ABA, one g(q) and the impedance torque, and each sample two more g(q) (at the
  command and at the state) — all in one compiled loop. The Python side leaves out the controller
  and the integration, so the ratio understates the kernel's lead.

The benchmark checks that both sides compute the same numbers before it times them.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from benchutil import best_of, report
from test_ik import smooth_joint_trajectory

from mirrorkit.kernels import dynamics as _dynamics_kernel
from mirrorkit.kernels import kinematics as _kinematics_kernel
from mirrorkit.robot.dynamics import ImpedanceParams, _gains, _substeps, inverse_dynamics
from mirrorkit.robot.model import Robot, load_robot

SECONDS = 10.0


@pytest.fixture(scope="module")
def panda() -> Robot:
    return load_robot("panda")


def _pinocchio_fk_jacobian(robot: Robot, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Tool positions (M, 3) and Jacobians (M, 6, n) by Pinocchio, one Python call chain per sample."""
    model, data, frame = robot.model, robot.new_data(), robot.ee_frame_id
    P = np.empty((Q.shape[0], 3))
    J = np.empty((Q.shape[0], 6, robot.nq))
    for k in range(Q.shape[0]):
        # computeFrameJacobian runs the forward kinematics of the joints itself; the tool's placement
        # follows from them (the fewest calls for a pose and its Jacobian).
        J[k] = pin.computeFrameJacobian(model, data, Q[k], frame, pin.LOCAL_WORLD_ALIGNED)
        P[k] = pin.updateFramePlacement(model, data, frame).translation
    return P, J


def _pinocchio_aba_gravity(robot: Robot, Q: np.ndarray, V: np.ndarray, T: np.ndarray) -> np.ndarray:
    """q̈ (M, n) by ``pinocchio.aba`` and g(q) by ``computeGeneralizedGravity``, one call each per step."""
    model, data = robot.model, robot.new_data()
    out = np.empty_like(Q)
    for k in range(Q.shape[0]):
        out[k] = pin.aba(model, data, Q[k], V[k], T[k])
        pin.computeGeneralizedGravity(model, data, Q[k])
    return out


def test_fk_jacobian_against_pinocchio_from_python(panda: Robot) -> None:
    _, Q = smooth_joint_trajectory(panda, SECONDS, seed=3)
    m = Q.shape[0]
    P, W = np.empty((m, 3)), np.empty((m, 4))
    _kinematics_kernel.fk_batch(panda.chain, Q[:2], P[:2], W[:2])  # compile / load the cached kernel
    # The same numbers on both sides (the Jacobian through the kernel's own fk_jacobian).
    P_pin, J_pin = _pinocchio_fk_jacobian(panda, Q[:50])
    R, p, J = np.empty((3, 3)), np.empty(3), np.empty((6, panda.nq))
    work = np.empty((panda.nq, 3)), np.empty((panda.nq, 3))
    for k in range(50):
        _kinematics_kernel.fk_jacobian(panda.chain, Q[k], R, p, J, *work)
        np.testing.assert_allclose(p, P_pin[k], atol=1e-12)
        np.testing.assert_allclose(J, J_pin[k], atol=1e-12)

    ours_us = best_of(lambda: _kinematics_kernel.fk_batch(panda.chain, Q, P, W)) / m * 1e6
    pin_us = best_of(lambda: _pinocchio_fk_jacobian(panda, Q)) / m * 1e6
    report(
        "fk+jacobian panda per sample",
        samples=m,
        mirrorkit_fk_batch_us=ours_us,
        pinocchio_python_loop_us=pin_us,
        ratio=pin_us / ours_us,
    )
    assert ours_us < pin_us


def test_aba_gravity_against_pinocchio_from_python(panda: Robot) -> None:
    t, Q = smooth_joint_trajectory(panda, SECONDS, seed=4)
    m, n = Q.shape
    V = np.gradient(Q, 1e-3, axis=0)
    rng = np.random.default_rng(0)
    T = rng.normal(0.0, 5.0, (m, n))
    # The same numbers on both sides: the kernel's ABA and g(q) against Pinocchio's.
    ddq, g = np.empty(n), np.empty(n)
    data = panda.new_data()
    for k in range(0, m, m // 20):
        _dynamics_kernel.forward_dynamics(panda.chain, Q[k], V[k], T[k], ddq)
        np.testing.assert_allclose(ddq, pin.aba(panda.model, data, Q[k], V[k], T[k]), rtol=1e-9, atol=1e-9)
        _dynamics_kernel.generalized_gravity(panda.chain, Q[k], g)
        np.testing.assert_allclose(g, pin.computeGeneralizedGravity(panda.model, data, Q[k]), atol=1e-12)

    # The rollout's kernel alone (its caller adds RNEA of the command and the tool poses), with the
    # gains and substeps rollout() would use.
    K, D, m_eff = _gains(panda, ImpedanceParams())
    substeps = _substeps(t, K, D, m_eff)
    gains = _dynamics_kernel.Gains(K, D, np.ascontiguousarray(panda.limits.tau_max, dtype=np.float64))
    command = _dynamics_kernel.Command(Q, V, inverse_dynamics(panda, Q, V, np.gradient(V, 1e-3, axis=0)))
    h = np.full(m, 1e-3 / substeps)
    h[0] = 0.0

    def run() -> None:
        state = _dynamics_kernel.LoopState(*np.zeros((6, n)))
        state.q[:] = Q[0]
        rows = _dynamics_kernel.RolloutRows(
            np.empty((m, n)), np.empty((m, n)), np.empty((m, n)), np.zeros(m, bool)
        )
        _dynamics_kernel.rollout(panda.chain, h, substeps, command, True, gains, state, rows)

    run()  # compile / load the cached kernel
    ours_s = best_of(run)
    ours_us = ours_s / (m * substeps) * 1e6
    pin_us = best_of(lambda: _pinocchio_aba_gravity(panda, Q, V, T), repeat=2) / m * 1e6
    report(
        "aba+gravity panda per step",
        samples=m,
        substeps=substeps,
        mirrorkit_rollout_us_per_step=ours_us,
        mirrorkit_rollout_us_per_sample=ours_s / m * 1e6,
        pinocchio_python_aba_gravity_us=pin_us,
        ratio=pin_us / ours_us,
    )
    assert ours_us < pin_us
