"""``place = "auto"``: where to put a hand motion so that the arm can follow it comfortably.

The search chooses the two things of the calibration that a person would otherwise find by trial:
the anchor offset o (where the motion sits relative to the tool's home, base frame) and a turn ψ
of the tracker about the vertical (composed onto ``q_base_tracker``: R_BT ← Rz(ψ) R_BT). It scores
a candidate on a decimated preview of the log — :data:`PREVIEW_SAMPLES` valid samples evenly spaced
over it — retargeted with the candidate, each pose solved on its own by
:func:`mirrorkit.motion.ik.solve_poses` (:data:`PREVIEW_IK_ITERATIONS` iterations, warm-started from the
previous pose's solution): where the arm can be, not how fast it gets there, which the
verification judges.

1. fewer *bad* samples first: a target not reached (the IK's residual tolerance) or a joint closer
   than the IK's limit margin to a position limit;
2. then the larger *minimum manipulability* over the preview, measured as 1/κ, the inverse
   condition number of the Jacobian (the measure the ``singularity`` check applies): the motion is
   kept where the arm is furthest from a singularity at its worst sample.

The search itself: every ψ on a 15° grid at the given offset; from the best, a compass search on
o (steps of ±10 cm along x, y and z, halved down to 1.25 cm when no step improves, each component
within ±:data:`OFFSET_LIMIT_M`); then ψ and its two neighbours on each side at the final offset.
About sixty previews, a few tenths of a second. Deterministic: the same log gives the same placement.

Pure math on arrays (through :mod:`mirrorkit.motion.retarget` and :mod:`mirrorkit.motion.ik`), no I/O.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from mirrorkit.core import quat
from mirrorkit.core.stream import Finding, PoseStream
from mirrorkit.motion.ik import IKParams, solve_poses
from mirrorkit.motion.retarget import Calibration, reference_pose, retarget_arrays
from mirrorkit.robot.model import Robot

#: Valid samples in the preview a candidate is scored on.
PREVIEW_SAMPLES = 48
#: Static IK iterations per preview pose (warm-started from the previous one).
PREVIEW_IK_ITERATIONS = 50
#: Grid of turns about the vertical [deg].
YAW_STEP_DEG = 15.0
#: First and last step of the compass search on the offset [m].
OFFSET_STEP_M = (0.1, 0.0125)
#: Largest offset component the search considers [m].
OFFSET_LIMIT_M = 0.5


@dataclass(frozen=True)
class Placement:
    """The placement chosen by :func:`place`.

    Attributes:
        calibration: The calibration with the chosen ``q_base_tracker`` and ``anchor_offset``
            (``place = "none"``: running it again gives the same targets).
        yaw_deg: ψ, the turn added about the vertical [deg].
        preview_samples: Samples in the preview.
        bad_samples: Preview samples out of reach or at a joint limit at the chosen placement.
        worst_condition_number: κ at the worst preview sample (1/the minimum manipulability).
        given_bad_samples, given_condition_number: The same for the calibration as given.
    """

    calibration: Calibration
    yaw_deg: float
    preview_samples: int
    bad_samples: int
    worst_condition_number: float
    given_bad_samples: int
    given_condition_number: float

    def config_lines(self) -> tuple[str, ...]:
        """The ``[retarget]`` lines that reproduce the placement without the search."""
        c = self.calibration
        return (
            "[retarget]",
            "q_base_tracker = [" + ", ".join(f"{x + 0.0:.9g}" for x in c.q_base_tracker) + "]",
            "anchor_offset = [" + ", ".join(f"{x + 0.0:.6g}" for x in c.anchor_offset) + "]",
        )

    def finding(self) -> Finding:
        """A ``placement`` finding: what was chosen, how much it helps, and its config lines."""
        o = self.calibration.anchor_offset
        lines = self.config_lines()
        return Finding(
            "placement",
            f"--place auto turned the tracker {self.yaw_deg:g} deg about the vertical and put the motion's "
            f"anchor at home + ({o[0]:.4g}, {o[1]:.4g}, {o[2]:.4g}) m; on a {self.preview_samples}-sample "
            f"preview {self.bad_samples} samples are out of reach or at a joint limit (as given: "
            f"{self.given_bad_samples}) and the worst condition number is "
            f"{_kappa(self.worst_condition_number)} (as given: {_kappa(self.given_condition_number)}); "
            f"to keep it, put {'; '.join(lines[1:])} in [retarget] instead of --place auto",
            details={
                "config": list(lines),
                "yaw_deg": self.yaw_deg,
                "anchor_offset": [float(x) for x in o],
                "bad_samples": self.bad_samples,
                "worst_condition_number": (
                    self.worst_condition_number if np.isfinite(self.worst_condition_number) else None
                ),
            },
        )


def _kappa(kappa: float) -> str:
    return f"{kappa:.3g}" if np.isfinite(kappa) else "unbounded (a singular pose)"


def preview_indices(stream: PoseStream, samples: int = PREVIEW_SAMPLES) -> np.ndarray:
    """Indices of up to ``samples`` valid samples, evenly spaced over the valid ones, first and last
    included."""
    valid = np.flatnonzero(stream.valid)
    if valid.shape[0] <= samples:
        return valid
    return valid[np.round(np.linspace(0, valid.shape[0] - 1, samples)).astype(np.int64)]


def place(
    stream: PoseStream, robot: Robot, calibration: Calibration, ik: IKParams | None = None
) -> Placement:
    """Choose ``anchor_offset`` and a turn of ``q_base_tracker`` about the vertical (module docstring).

    Args:
        stream: The cleaned hand poses, tracker frame.
        robot: The arm.
        calibration: The calibration as given (relative mode); its offset is the search's start.
        ik: The IK parameters of the run (the preview's static solves use fewer iterations).

    Returns:
        The chosen placement.
    """
    home_p, home_q = robot.home_pose()
    index = preview_indices(stream)
    preview = stream.take(index)
    params = dataclasses.replace(ik or IKParams(), static_iterations=PREVIEW_IK_ITERATIONS)
    margin = np.minimum(params.limit_margin_rad, 0.1 * (robot.limits.q_max - robot.limits.q_min))
    base = dataclasses.replace(calibration, place="none")
    q_bt = np.asarray(base.q_base_tracker, dtype=np.float64)
    cache: dict[tuple[float, tuple[float, float, float]], tuple[int, float]] = {}

    def candidate(yaw_deg: float, offset: tuple[float, float, float]) -> Calibration:
        turn = quat.from_rotvec(np.array([0.0, 0.0, np.radians(yaw_deg)]))
        w, x, y, z = (float(v) for v in quat.canonical(quat.multiply(turn, q_bt)))
        return dataclasses.replace(base, q_base_tracker=(w, x, y, z), anchor_offset=offset)

    def score(yaw_deg: float, offset: tuple[float, float, float]) -> tuple[int, float]:
        """(−bad samples, −κ at the worst sample): larger is better (κ = 1/manipulability)."""
        key = (yaw_deg, offset)
        if key not in cache:
            c = candidate(yaw_deg, offset)
            p, q = retarget_arrays(
                preview.p,
                preview.q,
                c,
                home_p=home_p,
                home_q=home_q,
                reference=reference_pose(stream, c),
            )
            joints, mm, deg, kappa = solve_poses(robot, p, q, params=params)
            reached = (mm <= params.residual_tol_mm) & (deg <= params.residual_tol_deg)
            lim = robot.limits
            inside = np.all((joints - lim.q_min >= margin) & (lim.q_max - joints >= margin), axis=1)
            bad = int(np.count_nonzero(~(reached & inside)))
            cache[key] = (-bad, -float(np.max(kappa)))
        return cache[key]

    yaws = [float(k * YAW_STEP_DEG) for k in range(int(round(360.0 / YAW_STEP_DEG)))]
    ox, oy, oz = (float(v) for v in base.anchor_offset)
    given = offset = (ox, oy, oz)
    yaw = max(yaws, key=lambda y: score(y, offset))
    step = OFFSET_STEP_M[0]
    while step >= OFFSET_STEP_M[1] * (1 - 1e-9):
        moves = []
        for axis in range(3):
            for sign in (1.0, -1.0):
                o = list(offset)
                o[axis] = round(o[axis] + sign * step, 6)
                if abs(o[axis]) <= OFFSET_LIMIT_M:
                    moves.append((o[0], o[1], o[2]))
        best = max(moves, key=lambda o: score(yaw, o), default=offset)
        if score(yaw, best) > score(yaw, offset):
            offset = best
        else:
            step /= 2.0
    near = [(yaw + k * YAW_STEP_DEG) % 360.0 for k in (0, -2, -1, 1, 2)]
    yaw = max(near, key=lambda y: score(y, offset))
    chosen = score(yaw, offset)
    as_given = score(0.0, given)
    return Placement(
        calibration=candidate(yaw, offset),
        yaw_deg=yaw if yaw <= 180.0 else yaw - 360.0,
        preview_samples=int(index.shape[0]),
        bad_samples=-chosen[0],
        worst_condition_number=-chosen[1],
        given_bad_samples=-as_given[0],
        given_condition_number=-as_given[1],
    )
