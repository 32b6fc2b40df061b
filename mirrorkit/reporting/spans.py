"""The failing intervals of a run, as the figures draw them: where each check fails, the cause the
attribution names there, and the joint it names (:func:`failing_spans`)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from mirrorkit.verification import attribution

if TYPE_CHECKING:
    from mirrorkit.robot.model import Robot
    from mirrorkit.verification.series import Figured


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


def failing_spans(figured: Figured, robot: Robot, report: dict[str, Any]) -> tuple[Span, ...]:
    """Every interval in which a check of the report fails, in the report's order of checks.

    ``ik_residual`` and ``tracking_error`` carry their intervals and causes in the report; for the
    other checks the intervals are those the run kept (:class:`~mirrorkit.verification.series.
    BeyondStream`: the longest ``attribution.MAX_INTERVALS`` and the worst sample's), and a joint
    check's cause is the joint beyond its limit there. ``input_coverage`` is about the input, not a
    time of the command, and has no span.
    """
    t0 = figured.t0_ns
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
        kept = figured.beyond.get(c["id"])
        if not kept:
            continue
        for k, iv in enumerate(kept):
            causes: tuple[dict[str, Any], ...] = ()
            if c["id"] in _LIMIT_WORDS:
                per_joint = iv.counts
                causes = tuple(
                    {
                        "cause": "joint_limit",
                        "joint": robot.joint_names[jj],
                        "limit": _LIMIT_WORDS[c["id"]],
                        "share": round(float(per_joint[jj]) / iv.length, 3),
                    }
                    for jj in np.argsort(-per_joint, kind="stable")
                    if per_joint[jj] > 0
                )[: attribution.MAX_CAUSES]
            spans.append(
                Span(
                    c["id"],
                    k,
                    round((iv.t0_ns - t0) * 1e-9, 3),
                    round((iv.t1_ns - t0) * 1e-9, 3),
                    causes,
                    _NOTES.get(c["id"], "").format(limit=c["limit"]),
                )
            )
    return tuple(spans)
