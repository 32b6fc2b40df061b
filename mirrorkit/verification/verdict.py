"""Every check of ``verify-limits`` over the command and the joint motion, fed piece by piece.

:class:`Verdict` takes consecutive pieces of the command, of its joint motion (the IK), of the
motion's torques and of the simulated arm, and gives the checks in the report's order
(docs/cli.md#checks-verify-limits). Each check is an accumulator of :mod:`mirrorkit.verification.checks`, the
failing intervals and the demand those of :mod:`mirrorkit.verification.attribution`: whatever the pieces, the
checks are the same bits, so a log of any length is checked in bounded memory.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Collection
from typing import TYPE_CHECKING

import numpy as np

from mirrorkit.core.limit_profiles import FRANKA_CARTESIAN_LIMITS
from mirrorkit.kernels import joint_limits as _jl
from mirrorkit.verification import attribution, checks, series
from mirrorkit.verification.checks import Check

if TYPE_CHECKING:
    from mirrorkit.config import VerifyConfig
    from mirrorkit.core.stream import BoolArray, FloatArray, IntArray
    from mirrorkit.io.outputs import TrajectoryLike
    from mirrorkit.motion.ik import JointTrajectory
    from mirrorkit.robot.dynamics import Rollout
    from mirrorkit.robot.model import Robot


#: The checks of the limits the joint motion enforces on every sample, and the IK's ``bound_by``
#: code of each (docs/algorithm.md §7): they cannot fail, and say where the arm ran at the limit.
HELD_BY_MOTION = {
    "joint_position": _jl.BY_POSITION,
    "joint_velocity": _jl.BY_VELOCITY,
    "joint_acceleration": _jl.BY_ACCELERATION,
    "joint_jerk": _jl.BY_JERK,
}
#: And those it enforces with ``[ik] torque_limits`` (the torque rate where the profile has one).
HELD_WITH_TORQUES = {"joint_torque": _jl.BY_TORQUE, "torque_rate": _jl.BY_TORQUE_RATE}


class Verdict:
    """The checks of one command and its joint motion (see the module docstring).

    Args:
        robot: The arm (its limits and joint names).
        config: The parameters in force (the up-sampler's limits and the check thresholds).
        simulated: The pieces come with the simulated arm; without (the advice's previews), there
            is no ``tracking_error`` check, and a torque at its limit is the motion's.
    """

    def __init__(self, robot: Robot, config: VerifyConfig, *, simulated: bool = True) -> None:
        self.robot = robot
        self.simulated = simulated
        lim = robot.limits
        names = robot.joint_names
        up = config.upsample
        cart = FRANKA_CARTESIAN_LIMITS if lim.profile.startswith("franka") else {}
        alpha_max = up.alpha_max_rad_s2 if up.alpha_max_rad_s2 is not None else cart.get("alpha_max_rad_s2")
        a_max = up.a_max_m_s2 if up.a_max_m_s2 is not None else cart.get("a_max_m_s2")
        c = self.thresholds = config.checks
        self.shoulder, self.radius = robot.reach_sphere()
        self.t0_ns: int | None = None
        self.omega = checks.Bound("cartesian_angular_velocity", "rad/s", up.omega_max_rad_s)
        self.speed = checks.Bound("cartesian_linear_velocity", "m/s", up.v_max_m_s)
        self.alpha = checks.Bound("cartesian_angular_acceleration", "rad/s^2", alpha_max)
        self.accel = checks.Bound("cartesian_linear_acceleration", "m/s^2", a_max)
        self.position = checks.JointRange(lim.q_min, lim.q_max, c.joint_margin_rad, names)
        self.velocity = checks.Bound("joint_velocity", "rad/s", lim.dq_max, names)
        self.acceleration = checks.Bound("joint_acceleration", "rad/s^2", lim.ddq_max, names)
        self.jerk = checks.Bound("joint_jerk", "rad/s^3", lim.dddq_max, names)
        self.torque = checks.Bound("joint_torque", "N*m", lim.tau_max, names)
        self.torque_rate = checks.Bound("torque_rate", "N*m/s", lim.dtau_max, names)
        self.residual = checks.PoseError("ik_residual", c.ik_residual_mm, c.ik_residual_deg)
        self.singular = checks.singularity_check(c.singularity_warn, c.singularity_fail)
        self.tracking = checks.PoseError("tracking_error", c.tracking_error_mm, c.tracking_error_deg)
        self.residual_intervals = attribution.FailingIntervals(names)
        self.tracking_intervals = attribution.FailingIntervals(names, tracking=True)
        self.demand = attribution.Demand(
            lim.dq_max, lim.ddq_max if lim.ddq_max is not None else np.full(robot.nq, np.inf), names
        )
        self._d_w, self._d_v, self._d_tau = checks.Derivative(), checks.Derivative(), checks.Derivative()
        # Where the joint motion ran at the limits it enforces (the IK's bound_by codes).
        held = dict(HELD_BY_MOTION)
        if config.ik.torque_limits:
            held["joint_torque"] = HELD_WITH_TORQUES["joint_torque"]
            if lim.dtau_max is not None:
                held["torque_rate"] = HELD_WITH_TORQUES["torque_rate"]
        self.held = held
        self.at_limit = {code: checks.AtLimit(names) for code in held.values()}
        #: Keeps what the figures draw, when set before the first piece (:meth:`keep_figures`).
        self.figures: series.FigureSeries | None = None

    def keep_figures(self, samples: int) -> None:
        """Keep the figures' signals of the ``samples`` samples to come (:attr:`figures`)."""
        self.figures = series.FigureSeries(samples)

    def add(
        self, traj: TrajectoryLike, joints: JointTrajectory, tau: FloatArray, sim: Rollout | None
    ) -> None:
        """The next piece: the command, its joint motion, the motion's torques and the simulated arm
        (None when not ``simulated``), all on the same samples."""
        if (sim is None) == self.simulated:
            raise ValueError("Verdict.add: a simulated verdict takes the simulated arm, only that one")
        t = traj.t_ns
        if t.size == 0:
            return
        if self.t0_ns is None:
            self.t0_ns = int(t[0])
        lim = self.robot.limits
        c = self.thresholds
        omega, speed = np.linalg.norm(traj.w, axis=1), np.linalg.norm(traj.v, axis=1)
        # Each check's ratios to its limit, for the figures' failing intervals.
        ratios = {
            "cartesian_angular_velocity": self.omega.add(t, omega),
            "cartesian_linear_velocity": self.speed.add(t, speed),
            "cartesian_angular_acceleration": self.alpha.add(t, np.linalg.norm(self._d_w(t, traj.w), axis=1)),
            "cartesian_linear_acceleration": self.accel.add(t, np.linalg.norm(self._d_v(t, traj.v), axis=1)),
            "joint_velocity": self.velocity.add(t, joints.dq),
            "joint_acceleration": self.acceleration.add(t, joints.ddq),
            "joint_jerk": self.jerk.add(t, joints.dddq),
            "joint_torque": self.torque.add(t, tau),
            "torque_rate": self.torque_rate.add(t, self._d_tau(t, tau)),
            "singularity": self.singular.add(t, joints.condition_number),
        }
        distance = self.position.add(t, joints.q)
        for code, at_limit in self.at_limit.items():
            at_limit.add(t, joints.bound_by == code)
        self.residual.add(t, joints.residual_mm, joints.residual_deg)
        singular = joints.condition_number > c.singularity_fail
        from_shoulder = np.linalg.norm(traj.p - self.shoulder, axis=1)
        evidence = attribution.Evidence(
            t_ns=t,
            bound_by=joints.bound_by,
            beyond_reach=from_shoulder > self.radius,
            singular=singular,
            torque_saturated=np.abs(tau if sim is None else sim.tau) >= lim.tau_max * (1.0 - 1e-9),
        )
        self.residual_intervals.add(
            self.residual.beyond(joints.residual_mm, joints.residual_deg), joints.residual_mm, evidence
        )
        if sim is not None:
            self.tracking.add(t, sim.tracking_error_mm, sim.tracking_error_deg)
            self.tracking_intervals.add(
                self.tracking.beyond(sim.tracking_error_mm, sim.tracking_error_deg),
                sim.tracking_error_mm,
                evidence,
            )
        self.demand.add(t, joints.dq_demand, joints.ddq_demand, ~singular & ~evidence.beyond_reach)
        if self.figures is not None:
            reachable = (from_shoulder <= self.radius) & (joints.condition_number <= c.singularity_fail)
            self._figures(t, joints, tau, sim, (omega, speed, reachable), ratios, distance)

    def _figures(
        self,
        t: IntArray,
        joints: JointTrajectory,
        tau: FloatArray,
        sim: Rollout | None,
        command: tuple[FloatArray, FloatArray, BoolArray],
        ratios: dict[str, FloatArray | None],
        distance: FloatArray,
    ) -> None:
        """The piece's signals for :attr:`figures` (the tool's speeds and where the target is
        reachable among them), and where each check that has no failing intervals of its own is
        beyond its limit (``mirrorkit.reporting.spans``), from the checks' own ratios."""
        assert self.figures is not None
        omega, speed, reachable = command
        zero = np.zeros(t.shape[0])
        signals = {
            "angular_speed": omega,
            "linear_speed": speed,
            "q": joints.q,
            "dq": joints.dq,
            "ddq": joints.ddq,
            "dq_demand": np.where(reachable[:, None], joints.dq_demand, np.nan),
            "ddq_demand": np.where(reachable[:, None], joints.ddq_demand, np.nan),
            "tau": tau,
            "residual_mm": joints.residual_mm,
            "residual_deg": joints.residual_deg,
            "tracking_mm": zero if sim is None else sim.tracking_error_mm,
            "tracking_deg": zero if sim is None else sim.tracking_error_deg,
        }
        beyond = {
            cid: (ratio > 1.0 + checks.REL_TOL, np.max(ratio, axis=1) if ratio.shape[0] else zero)
            for cid, ratio in ratios.items()
            if ratio is not None
        }
        beyond["joint_position"] = (
            distance < self.thresholds.joint_margin_rad - checks.REL_TOL,
            np.max(-distance, axis=1) if distance.shape[0] else zero,
        )
        self.figures.add(signals, t, beyond)

    def failed(self, ignore: Collection[str] = ()) -> tuple[str, ...]:
        """The checks (but those in ``ignore``) that failed on what was added so far: a check
        that failed stays failed whatever comes after (each counts its samples beyond the limit),
        so a run judged only pass or fail can stop there."""
        every = (
            self.omega,
            self.speed,
            self.alpha,
            self.accel,
            self.position,
            self.velocity,
            self.acceleration,
            self.jerk,
            self.torque,
            self.torque_rate,
            self.residual,
            self.singular,
        )
        results = [c.result() for c in every]
        if self.simulated:
            results.append(self.tracking.result())
        return tuple(r.id for r in results if r.id not in ignore and not r.passed)

    def checks(self, lag_s: float) -> tuple[Check, ...]:
        """The checks of everything added, in the report's order (``input_coverage`` aside);
        ``lag_s`` is the simulated arm's lag behind the joint motion [s]."""
        t0 = self.t0_ns if self.t0_ns is not None else 0
        demand = self.demand.result(t0)

        def held(check: Check) -> Check:
            if check.id not in self.held:
                return check
            return checks.held_by_motion(check, self.at_limit[self.held[check.id]], t0)

        def with_intervals(check: Check, found: attribution.FailingIntervals) -> Check:
            if check.passed:
                return check
            return dataclasses.replace(
                check, details={**(check.details or {}), "intervals": found.result(t0)}
            )

        return (
            self.omega.result(),
            self.speed.result(),
            self.alpha.result(),
            self.accel.result(),
            held(self.position.result()),
            held(self.velocity.result({"demand": [{"joint": d["joint"], **d["velocity"]} for d in demand]})),
            held(
                self.acceleration.result(
                    {"demand": [{"joint": d["joint"], **d["acceleration"]} for d in demand]}
                )
            ),
            held(self.jerk.result()),
            held(self.torque.result()),
            held(self.torque_rate.result()),
            with_intervals(self.residual.result(), self.residual_intervals),
            checks.singularity_result(self.singular),
            *(
                (with_intervals(self.tracking.result(lag_s=lag_s), self.tracking_intervals),)
                if self.simulated
                else ()
            ),
        )
