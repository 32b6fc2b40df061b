"""Following the command: :class:`JointMotion`, the IK and the simulated arm over the command piece
by piece with their state carried across, :class:`WholeMotion`, the pieces gathered into arrays of
the whole run, and how much of the input the command covers (:func:`input_coverage`). The pipeline
(:mod:`mirrorkit.pipeline`) runs them; the stages they call are below.

The IK and the dynamics are imported when a motion is first followed: they load pinocchio and numba
(~0.45 s), and this module is imported with the pipeline, by ``upsample`` and ``info`` too."""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING, Any

import numpy as np

from mirrorkit.config import VerifyConfig
from mirrorkit.core.stream import FloatArray
from mirrorkit.results import (
    Fitted,
    Inspection,
)
from mirrorkit.upsampling.trajectory import Trajectory
from mirrorkit.verification import checks
from mirrorkit.verification.checks import Check

if TYPE_CHECKING:
    from mirrorkit.io.outputs import TrajectoryLike
    from mirrorkit.motion.ik import IKState, JointTrajectory
    from mirrorkit.robot.dynamics import Rollout, RolloutState
    from mirrorkit.robot.model import Robot
    from mirrorkit.upsampling.trajectory import UpsampleResult, UpsampleSummary


class JointMotion:
    """The command's joint motion (the IK), its torques (RNEA) and the simulated arm following
    it, piece by piece: :meth:`follow` the pieces in order; the solver's and the simulation's state
    carry over, so any pieces give the same bits.

    Args:
        robot: The arm.
        config: The IK, impedance and check parameters.
        step_s: The command's sample step [s] (for the simulated arm's lag).
        simulated: Simulate the arm; without (the advice's previews, which do not judge the
            tracking), :meth:`simulate` gives the torques only, and None for the arm.
    """

    def __init__(self, robot: Robot, config: VerifyConfig, step_s: float, *, simulated: bool = True) -> None:
        from mirrorkit.motion.ik import IKFindings  # pinocchio and numba: see the module's docstring
        from mirrorkit.robot.dynamics import VelocityLag

        self.robot, self.config, self.simulated = robot, config, simulated
        self.findings = IKFindings(robot, config.ik)
        self.saturated = 0
        self._lag = VelocityLag(step_s, config.impedance.max_lag_s)
        self._m = 0
        self._ik: IKState | None = None
        self._sim: RolloutState | None = None

    def follow(self, traj: TrajectoryLike) -> tuple[JointTrajectory, FloatArray, Rollout]:
        """The next piece of the command: its joint motion, torques (M, n) [N·m] and simulated arm
        (of a ``simulated`` motion)."""
        joints = self.solve(traj)
        tau, sim = self.simulate(joints)
        if sim is None:
            raise ValueError("JointMotion.follow needs a simulated arm: use solve and simulate")
        return joints, tau, sim

    def solve(self, traj: TrajectoryLike) -> JointTrajectory:
        """The joint motion of the next piece of the command (the IK)."""
        from mirrorkit.motion.ik import solve_ik  # pinocchio and numba: see the module's docstring

        joints = solve_ik(
            self.robot,
            traj.t_ns,
            traj.p,
            traj.q,
            twist=np.hstack([traj.v, traj.w]),
            params=self.config.ik,
            state=self._ik,
            position_margin_rad=self.config.checks.joint_margin_rad,
        )
        self._ik = joints.state
        self.findings.add(joints)
        return joints

    def simulate(self, joints: JointTrajectory) -> tuple[FloatArray, Rollout | None]:
        """The torques of the next piece of the joint motion (RNEA) and the simulated arm following
        it (pieces in order, as :meth:`solve` gave them; None when not ``simulated``)."""
        from mirrorkit.robot.dynamics import inverse_dynamics, rollout  # pinocchio: as above

        tau = inverse_dynamics(self.robot, joints.q, joints.dq, joints.ddq)
        if not self.simulated:
            return tau, None
        sim = rollout(
            self.robot,
            joints.t_ns,
            joints.q,
            joints.dq,
            joints.ddq,
            params=self.config.impedance,
            state=self._sim,
            lag=False,
            pose_d=(joints.tool_p, joints.tool_q),
        )
        self._sim = sim.state
        self.saturated += sim.saturated_samples
        self._lag.feed(joints.dq, sim.dq)
        self._m += joints.t_ns.size
        return tau, sim

    def lag_s(self) -> float:
        """The simulated arm's lag behind the joint motion over everything followed [s]."""
        return self._lag.result() if self._m >= 3 else 0.0


def piece_of(traj: TrajectoryLike, sl: slice) -> TrajectoryLike:
    """The samples ``sl`` of a command, as the IK and the checks take them (views, no copy)."""
    return Trajectory(traj.t_ns[sl], traj.p[sl], traj.q[sl], traj.v[sl], traj.w[sl])


class WholeMotion:
    """The joint motion, torques and simulated arm of a whole command, from the pieces
    :meth:`JointMotion.follow` gave in order: each piece is copied into arrays of the whole as it
    comes, so that the whole and one piece are in memory, never the pieces and their concatenation.

    Args:
        samples: The command's samples, M.
    """

    #: The fields of a :class:`~mirrorkit.motion.ik.JointTrajectory` that do not hold one row per sample.
    JOINTS_NOT_ROWS = ("findings", "state")
    #: The fields of a :class:`~mirrorkit.robot.dynamics.Rollout` that hold one row per sample.
    ROLLOUT_ROWS = ("t_ns", "q", "dq", "tau", "tracking_error_rad", "tracking_error_mm", "tracking_error_deg")

    def __init__(self, samples: int) -> None:
        self.samples = samples
        self._rows: dict[tuple[str, str], np.ndarray] = {}  # (part, field): the whole's rows
        self._at = 0
        self._saturated = 0
        self._last: tuple[JointTrajectory, Rollout] | None = None

    def add(self, joints: JointTrajectory, tau: FloatArray, sim: Rollout) -> None:
        """The next piece."""
        a, b = self._at, self._at + len(joints)
        pieces = [(("tau", "tau"), tau)]
        pieces += [
            (("joints", f.name), getattr(joints, f.name))
            for f in dataclasses.fields(joints)
            if f.name not in self.JOINTS_NOT_ROWS
        ]
        pieces += [(("sim", name), getattr(sim, name)) for name in self.ROLLOUT_ROWS]
        for key, x in pieces:
            if key not in self._rows:
                self._rows[key] = np.empty((self.samples, *x.shape[1:]), dtype=x.dtype)
            self._rows[key][a:b] = x
        self._at, self._saturated, self._last = b, self._saturated + sim.saturated_samples, (joints, sim)

    def result(self, motion: JointMotion) -> tuple[JointTrajectory, FloatArray, Rollout]:
        """The whole: joint motion (with the findings of ``motion``), torques (M, n) [N·m] and
        simulated arm, as :meth:`JointMotion.follow` of the command in one piece gives them."""
        assert self._last is not None and self._at == self.samples, "the pieces do not make the command"
        joints, sim = self._last

        def part(name: str) -> dict[str, Any]:
            return {field: x for (of, field), x in self._rows.items() if of == name}

        return (
            dataclasses.replace(joints, **part("joints"), findings=motion.findings.findings()),
            self._rows["tau", "tau"],
            dataclasses.replace(sim, **part("sim"), saturated_samples=self._saturated),
        )


def input_coverage(
    inspection: Inspection, upsampled: UpsampleResult | UpsampleSummary | None, fitted: Fitted
) -> Check:
    """The ``input_coverage`` check of a log: its accepted samples (valid, not rejected as
    outliers) cover the duration of the log, at a plausible rate. With ``max_duration_s`` given on
    the command line (:attr:`VerifyConfig.part_asked`), the duration of the part checked; from the
    config file alone, the whole log's (the samples left out are not accepted)."""
    stream = fitted.log
    # The up-sampler saw the targets: the same samples in the same order, their stamps stretched
    # by ``time_scale``.
    seen = stream.t_ns if fitted.targets is None else fitted.targets.t_ns
    accepted = stream.valid
    if upsampled is not None:
        accepted = accepted & ~np.isin(seen, upsampled.rejected_t_ns)
    whole = inspection.stream
    clock = whole.source.clock
    if fitted.config.part_asked or len(whole) == len(stream):
        return checks.input_coverage(stream.t_ns, accepted, inspection.rate.rate_hz, clock=clock)
    # The part is the log's first samples (upsample.first_part).
    left_out = np.zeros(len(whole) - len(stream), dtype=bool)
    return checks.input_coverage(
        whole.t_ns,
        np.concatenate([accepted, left_out]),
        inspection.rate.rate_hz,
        cut_s=fitted.config.upsample.max_duration_s,
        clock=clock,
    )
