"""What the up-sampler gives: the 1 kHz :class:`Trajectory`, its :class:`UpsampleStats`, and the
summary and result of a run."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mirrorkit.core.stream import BoolArray, Finding, FloatArray, IntArray


@dataclass(frozen=True)
class Trajectory:
    """An up-sampled pose stream on the exact grid ``t0 + k·period_ns``.

    Attributes:
        t_ns: Sample times (M,) int64 [ns].
        p: Positions (M, 3) [m].
        q: Orientations (M, 4), unit (w, x, y, z); consecutive samples in the same hemisphere.
        v: Linear velocity (M, 3) [m/s]: the one that moved p[k−1] to p[k] (0 at k = 0).
        w: Angular velocity (M, 3) [rad/s] in the world (base) frame, the one that turned q[k−1]
            into q[k]: q[k] = exp(w[k]·dt) ⊗ q[k−1].
        p_slerp: Stage-1 positions (M, 3) [m] (the filter's reference), or None when not kept.
        q_slerp: Stage-1 orientations (M, 4) (w, x, y, z), or None when not kept.
    """

    t_ns: IntArray
    p: FloatArray
    q: FloatArray
    v: FloatArray
    w: FloatArray
    p_slerp: FloatArray | None = None
    q_slerp: FloatArray | None = None

    def __post_init__(self) -> None:
        m = self.t_ns.shape[0] if self.t_ns.ndim == 1 else -1
        if self.t_ns.dtype != np.int64 or m < 0:
            raise ValueError(f"t_ns must be int64 of shape (M,), got {self.t_ns.dtype} {self.t_ns.shape}")
        shapes = {"p": (m, 3), "q": (m, 4), "v": (m, 3), "w": (m, 3), "p_slerp": (m, 3), "q_slerp": (m, 4)}
        for name, shape in shapes.items():
            a = getattr(self, name)
            if a is not None and a.shape != shape:
                raise ValueError(f"{name} must have shape {shape}, got {a.shape}")
        if (self.p_slerp is None) != (self.q_slerp is None):
            raise ValueError("p_slerp and q_slerp are kept together or not at all")

    def __len__(self) -> int:
        return int(self.t_ns.shape[0])

    @classmethod
    def concatenate(cls, parts: list[Trajectory] | tuple[Trajectory, ...]) -> Trajectory:
        """One trajectory from consecutive pieces (e.g. the results of :meth:`Upsampler.feed`)."""
        if not parts:
            return empty_trajectory(False)
        if len(parts) == 1:
            return parts[0]
        keep = parts[0].p_slerp is not None

        def cat(name: str, width: int) -> FloatArray:
            return np.concatenate([getattr(t, name) for t in parts]).reshape(-1, width)

        return cls(
            t_ns=np.concatenate([t.t_ns for t in parts]).astype(np.int64),
            p=cat("p", 3),
            q=cat("q", 4),
            v=cat("v", 3),
            w=cat("w", 3),
            p_slerp=cat("p_slerp", 3) if keep else None,
            q_slerp=cat("q_slerp", 4) if keep else None,
        )


def empty_trajectory(keep: bool) -> Trajectory:
    z3, z4 = np.zeros((0, 3)), np.zeros((0, 4))
    return Trajectory(np.zeros(0, np.int64), z3, z4, z3, z3, z3 if keep else None, z4 if keep else None)


@dataclass(frozen=True)
class UpsampleStats:
    """What the up-sampler measured of a run (the report's ``summary`` and the output files'
    ``meta`` echo them, in this order).

    Attributes:
        input_rate_hz: The median rate of the accepted targets [Hz] (None with fewer than two).
        samples_in: Input samples seen. samples_out: Output samples. targets: Accepted targets.
        max_omega_rad_s, max_v_m_s: The output's largest |ω| [rad/s] and |v| [m/s].
        max_alpha_rad_s2, max_a_m_s2: Their largest finite-difference rates [rad/s²], [m/s²].
        delay_s: The shift that best aligns the output with the accepted targets [s] (see
            :func:`delay_s`). delay_at_limit: That shift is the end of the search, so the delay
            is at least ``delay_s``.
        guard_clamps, guard_max_excess: See :attr:`Upsampler.guard_clamps`.
        accel_limited_ticks: See :attr:`Upsampler.accel_limited_ticks`.
        outliers_rejected, jumps_followed: Targets rejected as outliers, jumps followed.
        settled: The output reached the last target within the tail.
        input_max_v_m_s, input_max_omega_rad_s, input_median_v_m_s, input_median_omega_rad_s: Of
            the accepted targets (see :func:`input_speeds`) [m/s], [rad/s].
        input_above_v_max, input_above_omega_max: The share of the input's time above each limit
            (0..1).
    """

    input_rate_hz: float | None
    samples_in: int
    samples_out: int
    targets: int
    max_omega_rad_s: float
    max_v_m_s: float
    max_alpha_rad_s2: float
    max_a_m_s2: float
    delay_s: float
    delay_at_limit: bool
    guard_clamps: int
    guard_max_excess: float
    accel_limited_ticks: int
    outliers_rejected: int
    jumps_followed: int
    settled: bool
    input_max_v_m_s: float
    input_max_omega_rad_s: float
    input_median_v_m_s: float
    input_median_omega_rad_s: float
    input_above_v_max: float
    input_above_omega_max: float

    def to_json(self) -> dict[str, Any]:
        """The statistics under their names, in field order."""
        return dataclasses.asdict(self)


@dataclass(frozen=True)
class UpsampleSummary:
    """What up-sampling found and measured (:class:`StreamedUpsample` returns it: the trajectory
    itself went to a writer piece by piece).

    Attributes:
        findings: Outliers rejected, jumps followed, limits a method does not enforce, a tail that
            did not settle.
        stats: What the up-sampler measured (:class:`UpsampleStats`).
        rejected_t_ns: (K,) the times of the input samples rejected as outliers [ns].
    """

    findings: tuple[Finding, ...]
    stats: UpsampleStats
    rejected_t_ns: IntArray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))


@dataclass(frozen=True)
class UpsampleResult(UpsampleSummary):
    """What :func:`upsample` returns: the summary and the output.

    Attributes:
        trajectory: The output.
    """

    trajectory: Trajectory = field(kw_only=True)


def among(t_ns: IntArray, times: IntArray) -> BoolArray:
    """Which of the strictly increasing times ``t_ns`` are in ``times``: ``np.isin``'s answer by
    binary search, without its sort of both arrays (a long log's largest transient)."""
    out = np.zeros(t_ns.size, dtype=np.bool_)
    if t_ns.size and times.size:
        at = np.minimum(np.searchsorted(t_ns, times), t_ns.size - 1)
        out[at[t_ns[at] == times]] = True
    return out
