"""The joint limits of a joint motion, recomputed from its positions alone (numpy only, no mirrorkit).

The executed motion is a sequence of positions q_k at times t_k. Anybody checking it computes the
backward differences, at rest before the first sample (q_{−1} = q_0, v_{−1} = a_{−1} = 0)::

    v_k = (q_k − q_{k−1})/h_k,   a_k = (v_k − v_{k−1})/h_k,   j_k = (a_k − a_{k−1})/h_k,

and compares q, |v|, |a|, |j| with the robot's q_min/q_max, q̇_max, q̈_max and jerk limits on every
sample. A file written with ``%.12g`` (``--joints-out``) holds each q within half a unit in its
12th digit (``test_safety_independent.half_ulp12``); :func:`rounding_bounds` carries that error
through the differences explicitly, and only that much is allowed beyond a limit.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
KINDS = ("position", "velocity", "acceleration", "jerk")


@dataclass(frozen=True)
class Limits:
    """The limits the motion is held to, each (n,): [rad], [rad/s], [rad/s²], [rad/s³]."""

    q_min: FloatArray
    q_max: FloatArray
    dq_max: FloatArray
    ddq_max: FloatArray
    dddq_max: FloatArray

    @classmethod
    def of(cls, limits: object) -> Limits:
        """From an object with those attributes (``mirrorkit.robot.limits.JointLimits``, or a report's)."""
        get = limits.get if isinstance(limits, dict) else lambda k: getattr(limits, k)  # type: ignore[attr-defined]
        return cls(
            *(
                np.asarray(get(k), dtype=np.float64)
                for k in ("q_min", "q_max", "dq_max", "ddq_max", "dddq_max")
            )
        )


def backward_differences(t_ns: npt.ArrayLike, q: npt.ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
    """v, a, j (M, n) of positions q (M, n) at times t_ns (M,) [ns], at rest before the first sample."""
    t = np.asarray(t_ns, dtype=np.int64)
    Q = np.asarray(q, dtype=np.float64)
    h = np.diff(t).astype(np.float64)[:, None] * 1e-9
    zero = np.zeros((1, Q.shape[1]))
    v = np.vstack([zero, np.diff(Q, axis=0) / h])
    a = np.vstack([zero, np.diff(v, axis=0) / h])
    j = np.vstack([zero, np.diff(a, axis=0) / h])
    return v, a, j


def rounding_bounds(t_ns: npt.ArrayLike, eq: npt.ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Largest errors of v, a, j (M, n) when each q_k is known within eq_k (M, n): the triangle
    inequality through each difference (for a uniform step, (1, 1), (1, 2, 1), (1, 3, 3, 1) times
    the eq of the samples involved, over h, h², h³)."""
    t = np.asarray(t_ns, dtype=np.int64)
    E = np.asarray(eq, dtype=np.float64)
    h = np.diff(t).astype(np.float64)[:, None] * 1e-9
    zero = np.zeros((1, E.shape[1]))
    ev = np.vstack([zero, (E[1:] + E[:-1]) / h])
    ea = np.vstack([zero, (ev[1:] + ev[:-1]) / h])
    ej = np.vstack([zero, (ea[1:] + ea[:-1]) / h])
    return ev, ea, ej


@dataclass
class Tally:
    """Violations found over many motions.

    Attributes:
        motions, samples: How many motions and samples were checked.
        violations: Per kind, the samples (rows) where some joint was beyond its limit.
        worst: Per kind, the largest |x|/limit seen (position: the largest excursion beyond a
            limit as a fraction of the range, ≤ 0 when inside; the closest approach is in
            ``closest_rad``).
        closest_rad: The smallest distance of any joint to a position limit [rad] (< 0: beyond).
        first: The first violation: (label, kind, sample, joint, value, limit).
    """

    motions: int = 0
    samples: int = 0
    violations: dict[str, int] = field(default_factory=lambda: dict.fromkeys(KINDS, 0))
    worst: dict[str, float] = field(default_factory=lambda: dict.fromkeys(KINDS, -np.inf))
    closest_rad: float = np.inf
    first: tuple[object, ...] | None = None

    def add(self, other: Tally) -> None:
        self.motions += other.motions
        self.samples += other.samples
        for k in KINDS:
            self.violations[k] += other.violations[k]
            self.worst[k] = max(self.worst[k], other.worst[k])
        self.closest_rad = min(self.closest_rad, other.closest_rad)
        if self.first is None:
            self.first = other.first

    @property
    def total(self) -> int:
        return sum(self.violations.values())


def check(
    t_ns: npt.ArrayLike,
    q: npt.ArrayLike,
    lim: Limits,
    *,
    eq: npt.ArrayLike | None = None,
    label: object = None,
) -> Tally:
    """Recompute the limits of one motion: q (M, n) at t_ns (M,) [ns].

    Args:
        eq: (M, n) how far each q may be from the true value (the file's rounding), or None (exact).
        label: Names the motion in ``Tally.first``.
    """
    Q = np.asarray(q, dtype=np.float64)
    out = Tally(motions=1, samples=int(Q.shape[0]))
    if Q.shape[0] == 0:
        return out
    v, a, j = backward_differences(t_ns, Q)
    if eq is None:
        E = np.zeros_like(Q)
        ev = ea = ej = E
    else:
        E = np.asarray(eq, dtype=np.float64)
        ev, ea, ej = rounding_bounds(t_ns, E)
    room = np.minimum(Q - lim.q_min, lim.q_max - Q)
    out.closest_rad = float(room.min())
    beyond_pos = room < -E
    out.worst["position"] = float((-room / (lim.q_max - lim.q_min)).max())
    if not np.all(np.isfinite(Q)):
        beyond_pos |= ~np.isfinite(Q)
        out.worst["position"] = np.inf
    checks = [("position", beyond_pos, Q, np.where(lim.q_min > Q, lim.q_min, lim.q_max))]
    for kind, x, e, limit in (
        ("velocity", v, ev, lim.dq_max),
        ("acceleration", a, ea, lim.ddq_max),
        ("jerk", j, ej, lim.dddq_max),
    ):
        ax = np.abs(x)
        beyond = (ax > limit + e) | ~np.isfinite(x)
        out.worst[kind] = float(np.max(ax / limit)) if np.all(np.isfinite(x)) else np.inf
        checks.append((kind, beyond, x, np.broadcast_to(limit, x.shape)))
    for kind, beyond, x, limit in checks:
        rows = np.any(beyond, axis=1)
        out.violations[kind] = int(rows.sum())
        if rows.any() and out.first is None:
            k = int(np.argmax(rows))
            jn = int(np.argmax(beyond[k]))
            out.first = (label, kind, k, jn, float(x[k, jn]), float(limit[k, jn]))
    return out
