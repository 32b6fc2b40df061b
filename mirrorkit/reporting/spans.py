"""The failing intervals of a run, as the figures draw them: where each check fails, the cause the
attribution names there, and the joint it names (:func:`failing_spans`)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from mirrorkit.verification import attribution, checks

if TYPE_CHECKING:
    from mirrorkit.results import VerifyRun


FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class Span:
    """An interval [start_s, end_s] in which a check fails, with what bounded the arm there.

    Attributes:
        check: Check id.
        index: Its place among the check's intervals (for the SVG ids).
        start_s, end_s: From the first command sample [s].
        causes: The attribution's causes (``joint_limit`` entries name a joint and a limit).
        note: What is beyond its limit, for a check without causes (e.g. the condition number).
    """

    check: str
    index: int
    start_s: float
    end_s: float
    causes: tuple[dict[str, Any], ...] = ()
    note: str = ""

    @property
    def label(self) -> str:
        """The first cause in words, else what is beyond its limit."""
        return attribution.describe(self.causes[0]) if self.causes else self.note or self.check

    def joint_limit(self, joint: str) -> str | None:
        """The limit of ``joint`` that a cause names, or None."""
        for c in self.causes:
            if c["cause"] == "joint_limit" and c["joint"] == joint:
                return str(c["limit"])
        return None


# The signal and limit of each check that has no intervals of its own in the report, as a function
# of the run: (M, n) values compared with (n,) limits the way the check compares them.
def _beyond(run: VerifyRun, check: dict[str, Any]) -> npt.NDArray[np.bool_] | None:
    lim = run.robot.limits
    j, traj = run.joints, run.trajectory
    by_joint: dict[str, tuple[Any, Any]] = {
        "joint_velocity": (j.dq, lim.dq_max),
        "joint_acceleration": (j.ddq, lim.ddq_max),
        "joint_jerk": (j.dddq, lim.dddq_max),
        "joint_torque": (run.tau, lim.tau_max),
        "torque_rate": (checks.derivative(j.t_ns, run.tau), lim.dtau_max),
    }
    cid = check["id"]
    if cid in by_joint:
        values, limit = by_joint[cid]
        if limit is None:
            return None
        return np.abs(values) / limit > 1.0 + checks.REL_TOL
    if cid == "joint_position":
        dist = np.minimum(j.q - lim.q_min, lim.q_max - j.q)
        return dist < check["limit"] - checks.REL_TOL
    scalar = {
        "cartesian_angular_velocity": lambda: np.linalg.norm(traj.w, axis=1),
        "cartesian_linear_velocity": lambda: np.linalg.norm(traj.v, axis=1),
        "cartesian_angular_acceleration": lambda: np.linalg.norm(
            checks.derivative(traj.t_ns, traj.w), axis=1
        ),
        "cartesian_linear_acceleration": lambda: np.linalg.norm(checks.derivative(traj.t_ns, traj.v), axis=1),
        "singularity": lambda: j.condition_number,
    }
    if cid in scalar and check["limit"]:
        return (scalar[cid]() / check["limit"] > 1.0 + checks.REL_TOL)[:, None]
    return None


_LIMIT_WORDS = {
    "joint_position": "position",
    "joint_velocity": "velocity",
    "joint_acceleration": "acceleration",
    "joint_jerk": "jerk",
    "joint_torque": "torque",
    "torque_rate": "torque rate",
}


_NOTES = {
    "cartesian_angular_velocity": "|ω| above {limit:g} rad/s",
    "cartesian_linear_velocity": "|v| above {limit:g} m/s",
    "cartesian_angular_acceleration": "angular acceleration above {limit:g} rad/s²",
    "cartesian_linear_acceleration": "linear acceleration above {limit:g} m/s²",
    "singularity": "Jacobian condition number above {limit:g}",
}


def failing_spans(run: VerifyRun, report: dict[str, Any]) -> tuple[Span, ...]:
    """Every interval in which a check of the report fails, in the report's order of checks.

    ``ik_residual`` and ``tracking_error`` carry their intervals and causes in the report; for the
    other checks the intervals are found on the run's signals (the longest
    ``attribution.MAX_INTERVALS``), and a joint check's cause is the joint beyond its limit there.
    ``input_coverage`` is about the input, not a time of the command, and has no span.
    """
    t0 = int(run.joints.t_ns[0]) if len(run.joints) else 0
    spans: list[Span] = []
    for c in report["checks"]:
        if c["passed"]:
            continue
        listed = (c.get("details") or {}).get("intervals")
        if listed:
            spans += [
                Span(c["id"], k, iv["start_s"], iv["end_s"], tuple(iv["causes"]))
                for k, iv in enumerate(listed)
            ]
            continue
        beyond = _beyond(run, c)
        if beyond is None:
            continue
        t_ns = run.joints.t_ns
        found = attribution.intervals(np.asarray(beyond.any(axis=1), dtype=bool), t_ns)
        found.sort(key=lambda iv: -(iv.stop - iv.start))
        kept = found[: attribution.MAX_INTERVALS]
        # The interval of the worst sample is always drawn, however short (a spike of the torque
        # rate): the report names its time, and the figure must show a bar there.
        worst = int(np.searchsorted(t_ns, c["t_ns"])) if c["t_ns"] is not None else -1
        at_worst = [iv for iv in found if iv.start <= worst < iv.stop]
        if at_worst and at_worst[0] not in kept:
            kept = [*kept[:-1], at_worst[0]]
        for k, iv in enumerate(sorted(kept, key=lambda iv: iv.start)):
            causes: tuple[dict[str, Any], ...] = ()
            if c["id"] in _LIMIT_WORDS:
                per_joint = beyond[iv.start : iv.stop].sum(axis=0)
                causes = tuple(
                    {
                        "cause": "joint_limit",
                        "joint": run.robot.joint_names[jj],
                        "limit": _LIMIT_WORDS[c["id"]],
                        "share": round(float(per_joint[jj]) / (iv.stop - iv.start), 3),
                    }
                    for jj in np.argsort(-per_joint, kind="stable")
                    if per_joint[jj] > 0
                )[: attribution.MAX_CAUSES]
            spans.append(
                Span(
                    c["id"],
                    k,
                    round((int(t_ns[iv.start]) - t0) * 1e-9, 3),
                    round((int(t_ns[iv.stop - 1]) - t0) * 1e-9, 3),
                    causes,
                    _NOTES.get(c["id"], "").format(limit=c["limit"]),
                )
            )
    return tuple(spans)
