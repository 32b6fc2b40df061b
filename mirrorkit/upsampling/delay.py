"""The command's delay behind the input: the time shift that best lays the output on the input's
samples (a coarse then fine search over a bounded window)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mirrorkit.core import quat
from mirrorkit.core.stream import FloatArray, IntArray, PoseStream
from mirrorkit.upsampling.statistics import SPEED_BLOCK
from mirrorkit.upsampling.trajectory import Trajectory, among

#: :func:`delay_s` looks for the best shift in [0, DELAY_SEARCH_S] [s], first in steps of
#: DELAY_COARSE_S on a sparser set of times, then tick by tick around the best.
DELAY_SEARCH_S = 1.0


DELAY_COARSE_S = 0.01


Reference = tuple[IntArray, FloatArray, FloatArray]


@dataclass(frozen=True)
class DelaySearch:
    """The problem of :func:`delay_s` for an output of ``samples`` ticks from ``t0``: the input
    reference, and which output samples each stage compares with it (so that a streamed output can
    hand over just those).

    It keeps the times of the input samples it compares with (``t_in``) and their indices in the
    stream, not copies of their poses: the reference needs only the samples on either side of its
    few thousand times (:meth:`_reference`).
    """

    t0: int
    period: int
    samples: int
    max_shift: int
    last: int
    step: int
    max_points: int
    t_in: IntArray
    index: IntArray
    p: FloatArray
    q: FloatArray
    v2: float
    w2: float

    @classmethod
    def plan(
        cls,
        stream: PoseStream,
        targets: IntArray | None,
        t0: int,
        period: int,
        samples: int,
        max_points: int = 2000,
    ) -> DelaySearch | None:
        """The search, or None when the delay is 0 (nothing moves, or too few samples).

        Args:
            targets: Compare with the valid samples at these times only (None: every valid sample).
        """
        use = stream.valid if targets is None else stream.valid & among(stream.t_ns, targets)
        valid = np.flatnonzero(use)
        del use
        if valid.size < 2 or samples < 3:
            return None
        t_in = stream.t_ns[valid]
        dt_in = np.diff(t_in) * 1e-9
        # The mean squared speeds between consecutive samples, element by element in blocks (the
        # same numbers as from whole arrays, without copies of the input's poses). The rotation
        # angle is the same for q and −q, so the signs need not be made continuous here.
        v2_each, w2_each = np.empty(dt_in.size), np.empty(dt_in.size)
        for a in range(0, dt_in.size, SPEED_BLOCK):
            pair = valid[a : a + SPEED_BLOCK + 1]
            p, q = stream.p[pair], quat.normalize(stream.q[pair])
            dt = dt_in[a : a + pair.size - 1]
            v2_each[a : a + dt.size] = np.sum(np.diff(p, axis=0) ** 2, axis=1) / dt**2
            w2_each[a : a + dt.size] = (quat.rotation_angle(q[:-1], q[1:]) / dt) ** 2
        v2, w2 = float(np.mean(v2_each)), float(np.mean(w2_each))
        del v2_each, w2_each, dt_in
        if v2 == 0.0 and w2 == 0.0:
            return None
        max_shift = min(int(DELAY_SEARCH_S / (period * 1e-9)), samples // 2)
        last = min((int(t_in[-1]) - t0) // period, samples - 1 - max_shift)
        if last < 1 or max_shift < 2:
            return None
        step = max(1, round(DELAY_COARSE_S / (period * 1e-9)))
        return cls(
            t0, period, samples, max_shift, last, step, max_points, t_in, valid, stream.p, stream.q, v2, w2
        )

    def _reference(self, n: int) -> Reference:
        """The input at ``n`` grid times: positions linearly interpolated, quaternions by normalised
        linear interpolation of sign-continuous neighbours.

        Only the samples on either side of each time are taken; np.interp finds the same interval
        among them and computes the same value as among all the samples. Their signs are made
        continuous among themselves: each interval's two ends get the relative sign they have in
        the whole sequence, and a sign common to both changes only the sign of the interpolated
        quaternion, which the costs square away (negation is exact).
        """
        ticks = np.unique(np.linspace(0, self.last, min(n, self.last + 1)).round().astype(np.int64))
        t_eval = self.t0 + ticks * self.period
        before = np.searchsorted(self.t_in, t_eval, side="right") - 1
        near = np.unique(np.clip(np.concatenate([before, before + 1]), 0, self.t_in.size - 1))
        t_near, rows = self.t_in[near], self.index[near]
        p_near = self.p[rows]
        q_near, _ = quat.make_continuous(quat.normalize(self.q[rows]))
        p_ref = np.column_stack([np.interp(t_eval, t_near, p_near[:, i]) for i in range(3)])
        q_ref = quat.normalize(np.column_stack([np.interp(t_eval, t_near, q_near[:, i]) for i in range(4)]))
        return ticks, p_ref, q_ref

    def coarse(self) -> tuple[IntArray, Reference]:
        """The coarse shifts and their reference; compare at ``ticks[None, :] + shifts[:, None]``."""
        return np.arange(0, self.max_shift + 1, self.step), self._reference(self.max_points // 5)

    def fine(self, best: int) -> tuple[IntArray, Reference]:
        """Every tick around the best coarse shift, and the full reference."""
        shifts = np.arange(max(0, best - self.step), min(self.max_shift, best + self.step) + 1)
        return shifts, self._reference(self.max_points)

    def costs(self, shifts: IntArray, ref: Reference, p_at: FloatArray, q_at: FloatArray) -> FloatArray:
        """Cost of each shift, given the output's p and q at ``ticks[None, :] + shifts[:, None]``."""
        _, p_ref, q_ref = ref
        c = np.zeros(shifts.size)
        if self.v2 > 0.0:
            c += np.mean(np.sum((p_at - p_ref) ** 2, axis=-1), axis=1) / self.v2
        if self.w2 > 0.0:
            dot = np.einsum("skc,kc->sk", q_at, q_ref)
            c += np.mean(4.0 * (1.0 - np.minimum(dot * dot, 1.0)), axis=1) / self.w2
        return c

    def best_coarse(self, shifts: IntArray, c: FloatArray) -> int:
        return int(shifts[np.argmin(c)])

    def result(self, shifts: IntArray, c: FloatArray) -> tuple[float, bool]:
        """The delay [s] from the fine costs (the best tick, refined by a parabola), and whether it
        is the end of the search."""
        i = int(np.argmin(c))
        frac = 0.0
        if 0 < i < shifts.size - 1:
            curv = c[i - 1] - 2.0 * c[i] + c[i + 1]
            if curv > 0.0:
                frac = 0.5 * (c[i - 1] - c[i + 1]) / curv
        return float((shifts[i] + frac) * self.period * 1e-9), bool(shifts[i] == self.max_shift)


def at_shifts(shifts: IntArray, ref: Reference) -> IntArray:
    """The output indices a stage of the delay search compares, (shifts, ticks)."""
    return ref[0][None, :] + shifts[:, None]


def delay_s(stream: PoseStream, traj: Trajectory, max_points: int = 2000) -> float:
    """The time shift [s] that best aligns the output with the input (0 when nothing moves).

    See :func:`search_delay`, which also says whether the shift is the end of the search.
    """
    return search_delay(stream, traj, max_points)[0]


def search_delay(stream: PoseStream, traj: Trajectory, max_points: int = 2000) -> tuple[float, bool]:
    """The time shift [s] that best aligns the output with the input, and whether it is the end of
    the search (then the true delay is at least that; 0 when nothing moves).

    The input's valid samples, linearly interpolated (positions; normalised linear interpolation of
    sign-continuous quaternions), are compared with the output shifted by s ≥ 0 whole ticks at up to
    ``max_points`` grid times. The cost is the mean squared distance divided by the input's mean
    squared speed, plus the same for the orientation (chordal: 4·sin²(angle/2) ≈ angle²), so both
    terms are in s² and neither unit dominates. Its minimum over [0, :data:`DELAY_SEARCH_S`] is
    refined by a parabola through the neighbouring ticks (:class:`DelaySearch`).
    """
    if len(traj) < 3:
        return 0.0, False
    t0, period = int(traj.t_ns[0]), int(traj.t_ns[1] - traj.t_ns[0])
    search = DelaySearch.plan(stream, None, t0, period, len(traj), max_points)
    if search is None:
        return 0.0, False
    shifts, ref = search.coarse()
    idx = at_shifts(shifts, ref)
    best = search.best_coarse(shifts, search.costs(shifts, ref, traj.p[idx], traj.q[idx]))
    shifts, ref = search.fine(best)
    idx = at_shifts(shifts, ref)
    return search.result(shifts, search.costs(shifts, ref, traj.p[idx], traj.q[idx]))
