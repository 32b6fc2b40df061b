"""Joint torques along a joint trajectory, and a simulated torque-controlled arm following it.

- :func:`inverse_dynamics`: τ = M(q)q̈ + C(q, q̇)q̇ + g(q) by Pinocchio's recursive Newton–Euler
  algorithm (RNEA), batched over the samples (``pinocchio.rneaInParallel``).
- :func:`rollout`: forward dynamics (the articulated-body algorithm, ABA) of the arm under a joint
  impedance controller with gravity compensation, like the torque-controlled arm of the paper:

      τ = sat(K(q_d − q) + D(q̇_d − q̇) + g(q) [+ τ_ff]),   τ_ff = M(q_d)q̈_d⁺ + C(q_d, q̇_d)q̇_d,

  saturated at the effort limits, integrated by semi-implicit Euler (q̇ ← q̇ + h q̈, q ← q + h q̇) at
  the command rate, split into substeps when the gains are stiff for the arm's inertia. The
  feed-forward of the step from sample k − 1 to k is that of the acceleration of the step,
  q̈_d⁺ = q̈_d,k (the backward difference at k), at sample k − 1's command: the command obeys the
  same integrator, so an arm on track lands on the next sample exactly and the error is what the
  saturation and the substeps make of it, not a step of timing. It reports how far the simulated
  arm lags the command, in joint space, at the tool (mm, deg) and in time.

The rollout is one compiled loop over the samples, with its own ABA, RNEA and g(q) on the serial chain
(Featherstone's algorithms, :mod:`mirrorkit.kernels.dynamics`): a Python loop calling ``pinocchio.aba``
and ``computeGeneralizedGravity`` costs ~7 µs per step in call overhead, the compiled loop ~2.5 µs.
The tests hold both against Pinocchio's to 1e-9. The URDF models hold no motor inertia (armature) or
friction: the simulated arm is the bare links.
"""

from __future__ import annotations

import functools
import math
import os
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import pinocchio as pin
import scipy.fft

from mirrorkit.core import quat
from mirrorkit.core.errors import ConfigError, InputError
from mirrorkit.kernels import dynamics as _dk
from mirrorkit.robot.model import Robot, forward_kinematics

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]


def _threads() -> int:
    return max(1, min(2, os.cpu_count() or 1))


def inverse_dynamics(robot: Robot, q: npt.ArrayLike, dq: npt.ArrayLike, ddq: npt.ArrayLike) -> FloatArray:
    """Joint torques that realise a motion: τ = M(q)q̈ + C(q, q̇)q̇ + g(q) (RNEA).

    Args:
        robot: The arm.
        q: (M, n) joint positions [rad]; dq: (M, n) velocities [rad/s]; ddq: (M, n) accelerations [rad/s²].

    Returns:
        (M, n) torques [N·m].

    Raises:
        ValueError: The arrays are not (M, n) alike (the caller broke the contract).
        InputError: They hold NaN or infinite values.
    """
    Q, V, A = (_joint_array(robot, x, name) for x, name in ((q, "q"), (dq, "dq"), (ddq, "ddq")))
    if not Q.shape == V.shape == A.shape:
        raise ValueError(f"q, dq, ddq shapes disagree: {Q.shape}, {V.shape}, {A.shape}")
    if Q.shape[0] == 0:
        return np.zeros_like(Q)
    # (M, n) C-ordered transposes to the (n, M) column-major batch Pinocchio expects, without a copy.
    tau = pin.rneaInParallel(_threads(), robot.model_pool, Q.T, V.T, A.T)
    return np.ascontiguousarray(np.reshape(tau, (robot.nq, -1)).T)


@dataclass(frozen=True)
class ImpedanceParams:
    """Joint impedance controller of the rollout (the ``[dynamics]`` table; each field's type and
    range is checked once, by :data:`mirrorkit.config.KEYS`, on every way in).

    Attributes:
        stiffness: K per joint [N·m/rad], or None: K_i = m_i ω_n², with m_i = 1/(M⁻¹)_ii the smallest
            inertia joint i meets (:func:`smallest_inertias`), so that no configuration makes the
            loop faster than ω_n.
        damping: D per joint [N·m·s/rad], or None: D_i = 2ζ m_i ω_n (critically damped for ζ = 1).
        natural_frequency_rad_s: ω_n for the default gains [rad/s].
        damping_ratio: ζ for the default damping.
        feedforward: Add τ_ff = M(q_d)q̈_d⁺ + C(q_d, q̇_d)q̇_d (RNEA on the command, q̈_d⁺ the
            acceleration of the step being driven), as a torque-controlled arm following a known
            trajectory does: the arm then lags only where a torque saturates.
        substeps: Integration substeps per command sample, or None: the fewest with
            h²K_i/m_i + 2hD_i/m_i ≤ 1 for every joint (well inside semi-implicit Euler's stability region).
        max_lag_s: Longest time lag searched for [s].
    """

    stiffness: tuple[float, ...] | None = None
    damping: tuple[float, ...] | None = None
    natural_frequency_rad_s: float = 25.0
    damping_ratio: float = 1.0
    feedforward: bool = True
    substeps: int | None = None
    max_lag_s: float = 1.0


@dataclass(frozen=True, eq=False)
class Rollout:
    """The simulated arm.

    Attributes:
        t_ns: (M,) sample times [ns].
        q: (M, n) simulated joint positions [rad] at each sample; dq (M, n) [rad/s].
        tau: (M, n) the commanded (saturated) torque of the step into each sample (at the first
            sample of a rollout, the one holding the arm there) [N·m].
        saturated_samples: Number of samples whose step clipped a torque to its limit.
        tracking_error_rad: (M, n) q_d − q [rad].
        tracking_error_mm: (M,) tool position error, command vs simulated [mm].
        tracking_error_deg: (M,) tool orientation error [deg].
        lag_s: Time shift that best aligns the simulated joint velocities with the commanded ones [s].
        stiffness, damping: (n,) the gains used [N·m/rad], [N·m·s/rad].
        substeps: Integration substeps per sample.
        state: Where it ended (for chunked use).
    """

    t_ns: IntArray
    q: FloatArray
    dq: FloatArray
    tau: FloatArray
    saturated_samples: int
    tracking_error_rad: FloatArray
    tracking_error_mm: FloatArray
    tracking_error_deg: FloatArray
    lag_s: float
    stiffness: FloatArray
    damping: FloatArray
    substeps: int
    state: RolloutState | None = None


@dataclass(frozen=True, eq=False)
class RolloutState:
    """Where a rollout ended, to continue with the next chunk of the same trajectory.

    Attributes:
        t_ns: Time of the last sample [ns].
        values: (4, n) the kernel's state, the rows of ``_dynamics_kernel.LoopState`` (the
            simulated q, q̇ there and the command there).
        substeps: Integration substeps per sample.
    """

    t_ns: int
    values: FloatArray
    substeps: int


def rollout(
    robot: Robot,
    t_ns: npt.ArrayLike,
    q_d: npt.ArrayLike,
    dq_d: npt.ArrayLike,
    ddq_d: npt.ArrayLike | None = None,
    *,
    params: ImpedanceParams | None = None,
    state: RolloutState | None = None,
    lag: bool = True,
    pose_d: tuple[FloatArray, FloatArray] | None = None,
) -> Rollout:
    """Simulate the arm following a joint command under joint impedance control.

    The arm starts at the first commanded state; the controller reads the state at each sample and
    holds the command until the next (zero-order hold).

    Args:
        robot: The arm.
        t_ns: (M,) strictly increasing sample times [ns].
        q_d: (M, n) commanded positions [rad]; dq_d: (M, n) velocities [rad/s].
        ddq_d: (M, n) accelerations [rad/s²] for the feed-forward, the backward differences of
            dq_d as the IK defines them (the default: those differences, at rest before the first
            sample or from the end of ``state``).
        params: Controller parameters (defaults: :class:`ImpedanceParams`).
        state: Continue from the end of a previous chunk (``Rollout.state``): the arm goes on from
            there, with the same substeps, exactly as in one piece. ``lag_s`` is then that of this
            chunk alone (see :class:`VelocityLag` for the whole).
        lag: Compute ``lag_s`` (else it is 0: the caller measures the lag over many chunks).
        pose_d: The tool poses of q_d, (M, 3) [m] and (M, 4) (w, x, y, z), if already known (the
            IK's); else their forward kinematics.

    Raises:
        ValueError: The shapes disagree (the caller broke the contract).
        InputError: Values that are not finite, or times that do not strictly increase.
    """
    params = params or ImpedanceParams()
    t = np.ascontiguousarray(t_ns, dtype=np.int64).reshape(-1)
    Qd = _joint_array(robot, q_d, "q_d")
    Vd = _joint_array(robot, dq_d, "dq_d")
    m, n = Qd.shape
    if t.shape[0] != m or Vd.shape != Qd.shape:
        raise ValueError(f"rollout shapes disagree: t_ns {t.shape}, q_d {Qd.shape}, dq_d {Vd.shape}")
    if m > 1 and np.any(np.diff(t) <= 0):
        raise InputError("rollout sample times do not strictly increase")
    K, D, m_eff = _gains(robot, params)
    substeps = state.substeps if state is not None else params.substeps or _substeps(t, K, D, m_eff)

    # The feed-forward of the step k−1 → k is RNEA at sample k−1's command with the step's
    # acceleration, q̈_d,k (``_dynamics_kernel.rollout``): what the integrator needs to land on k.
    if ddq_d is not None:
        Ad = _joint_array(robot, ddq_d, "ddq_d")
    elif m:
        # At rest before the first sample, or from the end of the previous chunk.
        V0 = state.values[3] if state is not None else np.zeros(n)
        dt = np.diff(np.concatenate([[state.t_ns if state is not None else t[0]], t])) * 1e-9
        Ad = np.diff(np.vstack([V0, Vd]), axis=0) / np.where(dt > 0.0, dt, 1.0)[:, None]
    else:
        Ad = np.zeros((0, n))
    if Ad.shape != Qd.shape:
        raise ValueError(f"ddq_d must have the shape of q_d {Qd.shape}, got {Ad.shape}")
    gains = _dk.Gains(K, D, np.ascontiguousarray(robot.limits.tau_max, dtype=np.float64))

    rows = _dk.RolloutRows(np.empty((m, n)), np.empty((m, n)), np.empty((m, n)), np.zeros(m, dtype=np.bool_))
    kernel_state = np.zeros((4, n))
    at = _dk.LoopState(*kernel_state)  # its rows, by name
    if state is not None:
        kernel_state[:] = state.values
    elif m:
        at.q[:], at.v[:] = Qd[0], Vd[0]  # the arm starts at the command, at rest
    if m:
        stamps = np.concatenate([[state.t_ns if state is not None else t[0]], t])
        h = np.diff(stamps) * 1e-9 / substeps
        # At most KERNEL_STEPS integration steps a call (the kernel carries its state in ``at``, so
        # the calls give the bits of one): a stop signal waits for one call, whatever the substeps.
        every = max(1, KERNEL_STEPS // substeps)
        for a in range(0, m, every):
            sl = slice(a, a + every)
            cmd = _dk.Command(Qd[sl], Vd[sl], Ad[sl])
            part = _dk.RolloutRows(rows.q[sl], rows.dq[sl], rows.tau[sl], rows.saturated[sl])
            _dk.rollout(robot.chain, h[sl], substeps, cmd, params.feedforward, gains, at, part)
    Q, V = rows.q, rows.dq

    err = Qd - Q
    p_cmd, w_cmd = forward_kinematics(robot, Qd) if pose_d is None else pose_d
    p_sim, w_sim = forward_kinematics(robot, Q)
    return Rollout(
        t_ns=t,
        q=Q,
        dq=V,
        tau=rows.tau,
        saturated_samples=int(rows.saturated.sum()),
        tracking_error_rad=err,
        tracking_error_mm=np.linalg.norm(p_cmd - p_sim, axis=1) * 1e3,
        tracking_error_deg=np.degrees(quat.rotation_angle(w_cmd, w_sim)),
        lag_s=_lag_s(t, Vd, V, params.max_lag_s) if lag else 0.0,
        stiffness=K,
        damping=D,
        substeps=substeps,
        state=RolloutState(int(t[-1]), kernel_state, substeps) if m else state,
    )


def _joint_array(robot: Robot, x: npt.ArrayLike, name: str) -> FloatArray:
    a = np.ascontiguousarray(x, dtype=np.float64)
    if a.ndim != 2 or a.shape[1] != robot.nq:
        raise ValueError(f"{name} must have shape (M, {robot.nq}), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise InputError(f"{name} holds NaN or infinite values")
    return a


#: Configurations (seeded, uniform within the joint limits) over which the smallest effective
#: inertia of each joint is taken, beside home.
INERTIA_SAMPLES = 256


@functools.cache
def smallest_inertias(robot: Robot) -> FloatArray:
    """The smallest effective inertia m_i = 1/(M⁻¹)_ii that joint i meets [kg·m²]: at home and over
    ``INERTIA_SAMPLES`` configurations within the limits (deterministic). A wrist-bent arm can
    make a joint 30× lighter than at home; gains and substeps sized at home alone would make the
    simulated controller unstable there."""
    data = robot.new_data()
    rng = np.random.default_rng(0)
    configurations = [
        robot.q_home,
        *rng.uniform(robot.limits.q_min, robot.limits.q_max, (INERTIA_SAMPLES, robot.nq)),
    ]
    smallest = np.full(robot.nq, np.inf)
    for q in configurations:
        mass = pin.crba(robot.model, data, q)
        mass = np.triu(mass) + np.triu(mass, 1).T  # crba fills the upper triangle
        smallest = np.minimum(smallest, 1.0 / np.diag(np.linalg.inv(mass)))
    return smallest


def _gains(robot: Robot, params: ImpedanceParams) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Stiffness, damping and the smallest effective joint inertias (:func:`smallest_inertias`)."""
    n = robot.nq
    m_eff = smallest_inertias(robot)
    w, zeta = params.natural_frequency_rad_s, params.damping_ratio
    K = m_eff * w * w if params.stiffness is None else np.array(params.stiffness, dtype=np.float64)
    D = 2.0 * zeta * m_eff * w if params.damping is None else np.array(params.damping, dtype=np.float64)
    for name, gain in (("stiffness", K), ("damping", D)):
        if gain.shape != (n,) or np.any(gain < 0.0) or not np.all(np.isfinite(gain)):
            raise ConfigError(f"impedance {name} needs {n} non-negative values, got {gain.tolist()}")
    return K, D, m_eff


#: The most integration steps (samples × substeps) of one call of the rollout's kernel: some tens
#: of milliseconds.
KERNEL_STEPS = 8192

#: The most substeps per command sample (the range of ``[dynamics] substeps``): gains that need
#: more would make the simulation take hours.
MAX_SUBSTEPS = 100


def _substeps(t: IntArray, K: FloatArray, D: FloatArray, m_eff: FloatArray) -> int:
    """Fewest substeps with h²K/m + 2hD/m ≤ 1 per joint, h the substep of the longest sample.

    Raises:
        ConfigError: the gains would need more than :data:`MAX_SUBSTEPS`.
    """
    if t.shape[0] < 2:
        return 1
    dt = float(np.max(np.diff(t))) * 1e-9
    k, d = K / m_eff, D / m_eff
    # Positive root of k h² + 2 d h − 1 = 0 (h = 1/(2d) when k = 0).
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        h_max = np.where(k > 0.0, (np.sqrt(d * d + k) - d) / k, np.where(d > 0.0, 0.5 / d, np.inf))
    need = dt / float(np.min(h_max))
    if not need <= MAX_SUBSTEPS:
        raise ConfigError(
            f"the impedance gains are too stiff for the arm's inertia: integrating samples of "
            f"{dt * 1e3:.6g} ms stably would take {need:.3g} substeps each, more than {MAX_SUBSTEPS}",
            hint="lower [dynamics] stiffness, damping or natural_frequency_rad_s (docs/cli.md)",
        )
    return max(1, math.ceil(need - 1e-9))


class VelocityLag:
    """The shift s ≥ 0 [s] that minimises the mean of ‖q̇(t + s) − q̇_d(t)‖² over the overlap of the
    simulated and the commanded joint velocities, fed in chunks of any size.

    With c(s) = Σ_k q̇_d[k]·q̇[k + s], the mean squared difference is
    (Σ_{k≥s} ‖q̇[k]‖² + Σ_{k<M−s} ‖q̇_d[k]‖² − 2c(s)) / (M − s); a parabola through the minimum and
    its neighbours gives the sub-sample shift. Shifts up to ``max_lag_s`` and half the record are
    searched. The sums run over fixed blocks of ``BLOCK`` samples counted from the first (c(s) by
    one FFT cross-correlation of each block with the velocities that follow it), in order, so the
    result does not depend on how the samples were chunked.

    Args:
        step_s: The sample step [s] (a uniform grid).
        max_lag_s: The longest shift searched [s].
    """

    BLOCK = 8192

    def __init__(self, step_s: float, max_lag_s: float) -> None:
        self.step_s = step_s
        self.shifts = max(1, round(max_lag_s / step_s))
        self._n_fft = scipy.fft.next_fast_len(self.BLOCK + self.shifts + 1, real=True)
        self._cmd = np.zeros((0, 0))  # samples not yet in a block
        self._sim = np.zeros((0, 0))
        self._m = 0
        self._c = np.zeros(self.shifts + 1)
        self._e_cmd = 0.0  # Σ ‖q̇_d‖², Σ ‖q̇‖² over the blocks done
        self._e_sim = 0.0
        self._head = np.zeros(0)  # ‖q̇[k]‖² of the first shifts + 1 samples
        self._tail = np.zeros(0)  # ‖q̇_d[k]‖² of the last shifts + 1 samples
        self._moving = False

    def feed(self, v_cmd: FloatArray, v_sim: FloatArray) -> None:
        """Add the next (K, n) commanded and simulated velocities [rad/s]."""
        if v_cmd.shape[0] == 0:
            return
        self._moving = self._moving or bool(np.any(v_cmd))
        keep = self.shifts + 1
        if self._m == 0:
            self._cmd, self._sim = np.zeros((0, v_cmd.shape[1])), np.zeros((0, v_sim.shape[1]))
        if self._head.shape[0] < keep:
            self._head = np.concatenate(
                [self._head, np.sum(v_sim[: keep - self._head.shape[0]] ** 2, axis=1)]
            )
        self._tail = np.concatenate([self._tail, np.sum(v_cmd[-keep:] ** 2, axis=1)])[-keep:]
        self._cmd = np.concatenate([self._cmd, v_cmd])
        self._sim = np.concatenate([self._sim, v_sim])
        self._m += v_cmd.shape[0]
        start = 0
        while self._cmd.shape[0] - start >= self.BLOCK + self.shifts:
            self._block(start)
            start += self.BLOCK
        self._cmd, self._sim = self._cmd[start:], self._sim[start:]

    def _block(self, start: int) -> None:
        """Take the block at ``start`` of the buffer (with the velocities after it, zero beyond)."""
        cmd = self._cmd[start : start + self.BLOCK]
        sim = self._sim[start : start + self.BLOCK + self.shifts]
        spectrum = scipy.fft.rfft(sim, self._n_fft, axis=0) * np.conj(
            scipy.fft.rfft(cmd, self._n_fft, axis=0)
        )
        self._c += scipy.fft.irfft(spectrum.sum(axis=1), self._n_fft)[: self.shifts + 1]
        self._e_cmd += float(np.sum(cmd * cmd))
        self._e_sim += float(np.sum(sim[: cmd.shape[0]] * sim[: cmd.shape[0]]))

    def result(self) -> float:
        """The lag [s] (0 when the command does not move or the record is too short)."""
        m = self._m
        if m < 3 or not self._moving:
            return 0.0
        for start in range(0, self._cmd.shape[0], self.BLOCK):
            self._block(start)
        self._cmd, self._sim = self._cmd[:0], self._sim[:0]
        max_shift = max(1, min(m // 2, self.shifts))
        shifts = np.arange(max_shift + 1)
        before = np.concatenate([[0.0], np.cumsum(self._head)])  # Σ_{k<s} ‖q̇[k]‖²
        after = np.concatenate([[0.0], np.cumsum(self._tail[::-1])])  # Σ_{k≥M−s} ‖q̇_d[k]‖²
        mse = ((self._e_sim - before[shifts]) + (self._e_cmd - after[shifts]) - 2.0 * self._c[shifts]) / (
            m - shifts
        )
        s = int(np.argmin(mse))
        frac = 0.0
        if 0 < s < max_shift:
            curvature = mse[s - 1] - 2.0 * mse[s] + mse[s + 1]
            if curvature > 0.0:
                frac = 0.5 * (mse[s - 1] - mse[s + 1]) / curvature
        return (s + frac) * self.step_s


def _lag_s(t: IntArray, v_cmd: FloatArray, v_sim: FloatArray, max_lag_s: float) -> float:
    """:class:`VelocityLag` of one record (its step: the mean of the sample steps)."""
    m = t.shape[0]
    if m < 3:
        return 0.0
    lag = VelocityLag(float(t[-1] - t[0]) * 1e-9 / (m - 1), max_lag_s)
    lag.feed(v_cmd, v_sim)
    return lag.result()
