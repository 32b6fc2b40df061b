"""Limit checks over every output sample: each gives its worst value, the limit, where and when.

A check compares a signal of shape (M,) or (M, n) with a limit (a scalar or one per joint). The
*worst* sample is the one closest to (or furthest beyond) its limit relative to that limit, so a
wrist joint at 90 % of its small torque limit outranks a shoulder at 50 % of a large one. A check
without a limit (e.g. joint jerk when the robot profile has none) is reported for information and
passes.

Check ids (docs/cli.md, the report's ``checks`` list): ``input_coverage``, ``cartesian_angular_velocity``,
``cartesian_linear_velocity``, ``cartesian_angular_acceleration``, ``cartesian_linear_acceleration``,
``joint_position``, ``joint_velocity``, ``joint_acceleration``, ``joint_jerk``, ``joint_torque``,
``torque_rate``, ``ik_residual``, ``singularity``, ``tracking_error``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import numpy.typing as npt

from mirrorkit.core.limit_profiles import SINGULARITY_FAIL, SINGULARITY_WARN
from mirrorkit.prepare.rate import CLOCK_ADVICE

FloatArray = npt.NDArray[np.float64]

#: Relative slack for floating-point round-off when comparing with a limit.
REL_TOL = 1e-9
#: ``input_coverage`` fails below this share of the log's duration [%].
COVERAGE_MIN_PERCENT = 90.0
#: A gap of up to this many typical sample intervals (at least ``COVERAGE_HOLD_MIN_S``) between
#: accepted samples still counts as covered.
COVERAGE_HOLD_INTERVALS = 3.0
COVERAGE_HOLD_MIN_S = 0.05
#: No tracker writes faster than this [Hz]: a higher rate means the stamps are not the sample times.
MAX_PLAUSIBLE_RATE_HZ = 10_000.0


@dataclass(frozen=True)
class Check:
    """The outcome of one check.

    Attributes:
        id: Check id.
        passed: No sample beyond the limit.
        value: The worst value (absolute) [unit].
        limit: The limit at the worst sample [unit], or None when there is none.
        unit: Unit of value and limit.
        t_ns: Time of the worst sample [ns].
        joint: Joint name of the worst sample (joint checks), else None.
        violations: Number of samples beyond the limit.
        first_violation_t_ns: Time of the first sample beyond the limit, or None.
        warn: Near the limit, and passing (for ``singularity``: above the warning threshold).
        details: Further JSON-serialisable numbers.
        kind: ``"max"`` (value must stay at most the limit) or ``"min"`` (at least the limit, e.g.
            the distance to a joint limit).
        held_by_motion: The joint motion enforces this limit on every sample (it cannot fail; a
            worst value at the limit means the arm ran there): ``details["at_limit"]`` says how
            long and where (:class:`AtLimit`).
    """

    id: str
    passed: bool
    value: float | None
    limit: float | None
    unit: str
    t_ns: int | None
    joint: str | None = None
    violations: int = 0
    first_violation_t_ns: int | None = None
    warn: bool = False
    details: dict[str, Any] | None = None
    kind: str = "max"
    held_by_motion: bool = False

    @property
    def margin(self) -> float | None:
        """Fraction of the limit left at the worst sample (negative when beyond). A check that
        passes has none beyond: a value past the limit by less than the comparison's tolerance
        (``REL_TOL``, rounding) is at the limit, margin 0."""
        if self.value is None or self.limit is None or self.limit == 0:
            return None
        left = self.value / self.limit - 1.0 if self.kind == "min" else 1.0 - self.value / self.limit
        return max(left, 0.0) if self.passed else left

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "id": self.id,
            "passed": self.passed,
            "value": round_for_report(self.value),
            "limit": round_for_report(self.limit),
            "margin": round_for_report(self.margin),
            "unit": self.unit,
            "t_ns": self.t_ns,
            "joint": self.joint,
            "violations": self.violations,
            "first_violation_t_ns": self.first_violation_t_ns,
            "kind": self.kind,
        }
        if self.warn:
            out["warn"] = True
        if self.held_by_motion:
            out["held_by_motion"] = True
        if self.details:
            out["details"] = {
                k: round_for_report(v) if isinstance(v, float) else v for k, v in self.details.items()
            }
        return out


def round_for_report(x: float | None) -> float | None:
    """A number as the report writes it: 9 significant digits keep the bytes stable across platforms."""
    return None if x is None else float(f"{float(x):.9g}")


class _Worst:
    """The first sample, in time order then column order, with the largest score over chunks."""

    def __init__(self) -> None:
        self.score = -np.inf
        self.t_ns: int | None = None
        self.row: FloatArray | None = None  # what the caller keeps of the worst sample
        self.column = 0

    def add(self, t_ns: npt.NDArray[np.int64], score: FloatArray, rows: FloatArray) -> None:
        """``score`` (K, m) (NaN-free); ``rows`` (K, ...) what to keep of the worst sample's row."""
        if score.size == 0:
            return
        i, j = (int(k) for k in np.unravel_index(int(np.argmax(score)), score.shape))
        if score[i, j] > self.score:  # strictly: a later chunk's tie is not the first
            self.score, self.t_ns, self.row, self.column = float(score[i, j]), int(t_ns[i]), rows[i], j


class _Violations:
    """Counts the samples beyond a limit, and the first one, over chunks."""

    def __init__(self) -> None:
        self.count = 0
        self.first_t_ns: int | None = None

    def add(self, t_ns: npt.NDArray[np.int64], beyond: npt.NDArray[np.bool_]) -> None:
        n = int(np.count_nonzero(beyond))
        if n and self.first_t_ns is None:
            self.first_t_ns = int(t_ns[np.argmax(beyond)])
        self.count += n


class Bound:
    """|values| ≤ limit at every sample, fed in chunks (:func:`bound` for one piece).

    Args:
        check_id: Check id.
        unit: Unit of values and limit.
        limit: Scalar or (n,) limit, or None (informational).
        joint_names: Names of the n columns of joint signals (None for one column).
        details: Further JSON-serialisable data for the report.
    """

    def __init__(
        self,
        check_id: str,
        unit: str,
        limit: float | Sequence[float] | FloatArray | None,
        joint_names: Sequence[str] | None = None,
        *,
        details: dict[str, Any] | None = None,
    ) -> None:
        self.check_id, self.unit, self.joint_names, self.details = check_id, unit, joint_names, details
        self.limit = None if limit is None else np.asarray(limit, dtype=np.float64)
        self._worst = _Worst()
        self._bad = _Violations()
        self._joint = False

    def add(self, t_ns: npt.NDArray[np.int64], values: npt.ArrayLike) -> FloatArray | None:
        """The next (K,) or (K, n) samples at times ``t_ns`` (K,) [ns]; returns their (K, n) ratios
        to the limit (a sample is beyond where one exceeds 1 + REL_TOL), None without a limit."""
        a = np.abs(np.asarray(values, dtype=np.float64))
        self._joint = a.ndim >= 2
        a2 = a.reshape(a.shape[0], -1)
        if self.limit is None:
            self._worst.add(t_ns, a2, a2)
            return None
        ratio: FloatArray = a2 / np.broadcast_to(self.limit, a2.shape[1:])
        self._worst.add(t_ns, ratio, a2)
        self._bad.add(t_ns, np.any(ratio > 1.0 + REL_TOL, axis=1))
        return ratio

    def result(self, details: dict[str, Any] | None = None) -> Check:
        """The check over everything added (``details`` added to the constructor's)."""
        details = {**(self.details or {}), **(details or {})} or None
        w = self._worst
        if w.row is None:
            limit = None if self.limit is None else float(np.max(self.limit))
            return Check(self.check_id, True, None, limit, self.unit, None, details=details)
        j = w.column
        name = self.joint_names[j] if self.joint_names is not None and self._joint else None
        if self.limit is None:
            return Check(self.check_id, True, float(w.row[j]), None, self.unit, w.t_ns, name, details=details)
        lim = np.broadcast_to(self.limit, w.row.shape)
        n_bad = self._bad.count
        return Check(
            self.check_id,
            n_bad == 0,
            float(w.row[j]),
            float(lim[j]),
            self.unit,
            w.t_ns,
            name,
            n_bad,
            self._bad.first_t_ns,
            details=details,
        )


def bound(
    check_id: str,
    unit: str,
    t_ns: npt.NDArray[np.int64],
    values: npt.ArrayLike,
    limit: float | Sequence[float] | FloatArray | None,
    joint_names: Sequence[str] | None = None,
    *,
    details: dict[str, Any] | None = None,
) -> Check:
    """|values| ≤ limit at every sample.

    Args:
        check_id: Check id.
        unit: Unit of values and limit.
        t_ns: (M,) sample times [ns].
        values: (M,) or (M, n) signal; its absolute value is compared.
        limit: Scalar or (n,) limit, or None (informational).
        joint_names: Names of the n columns.
    """
    check = Bound(check_id, unit, limit, joint_names, details=details)
    check.add(t_ns, values)
    return check.result()


class JointRange:
    """Every joint stays at least ``margin_rad`` inside its position limits, fed in chunks.

    value = the smallest distance to a limit over all samples and joints [rad] (negative beyond);
    limit = the margin; a sample violates when some joint is closer than the margin.
    """

    def __init__(
        self, q_min: FloatArray, q_max: FloatArray, margin_rad: float, joint_names: Sequence[str]
    ) -> None:
        self.q_min, self.q_max, self.margin_rad, self.joint_names = q_min, q_max, margin_rad, joint_names
        self._worst = _Worst()
        self._bad = _Violations()

    def add(self, t_ns: npt.NDArray[np.int64], q: FloatArray) -> FloatArray:
        """The next (K, n) joint positions; returns their distances to the limits (K, n) [rad]."""
        dist: FloatArray = np.minimum(q - self.q_min[None, :], self.q_max[None, :] - q)
        self._worst.add(t_ns, -dist, q)
        self._bad.add(t_ns, np.any(dist < self.margin_rad - REL_TOL, axis=1))
        return dist

    def result(self) -> Check:
        w = self._worst
        if w.row is None:
            return Check(
                "joint_position", True, None, float(self.margin_rad), "rad to limit", None, kind="min"
            )
        j, q = w.column, w.row
        side = "lower" if q[j] - self.q_min[j] <= self.q_max[j] - q[j] else "upper"
        return Check(
            "joint_position",
            self._bad.count == 0,
            float(-w.score),
            float(self.margin_rad),
            "rad to limit",
            w.t_ns,
            self.joint_names[j],
            self._bad.count,
            self._bad.first_t_ns,
            details={"q_rad": float(q[j]), "side": side},
            kind="min",
        )


def joint_range(
    t_ns: npt.NDArray[np.int64],
    q: FloatArray,
    q_min: FloatArray,
    q_max: FloatArray,
    margin_rad: float,
    joint_names: Sequence[str],
) -> Check:
    """:class:`JointRange` of one piece."""
    check = JointRange(q_min, q_max, margin_rad, joint_names)
    check.add(t_ns, q)
    return check.result()


class AtLimit:
    """Where the joint motion ran at a limit it enforces: the samples where the limit held a
    joint's step (the IK's ``bound_by``), their share of all samples, and the longest stretches,
    fed in chunks.

    Samples held less than ``JOIN_S`` apart make one stretch; the ``SHOWN`` longest are kept, each
    with the joints it held, most held first.

    Args:
        joint_names: The n joints' names.
    """

    JOIN_S = 0.05
    SHOWN = 5

    def __init__(self, joint_names: Sequence[str]) -> None:
        self.joint_names = joint_names
        self.samples = 0
        self.held = 0
        self.stretches = 0
        self._open: list[Any] | None = None  # [start_ns, end_ns, per-joint held counts]
        self._kept: list[tuple[int, int, FloatArray]] = []

    def add(self, t_ns: npt.NDArray[np.int64], held: npt.NDArray[np.bool_]) -> None:
        """The next (K,) samples' times [ns] and (K, n) whether the limit held each joint there."""
        self.samples += int(t_ns.shape[0])
        rows = np.flatnonzero(np.any(held, axis=1))
        if rows.size == 0:
            return
        self.held += int(rows.size)
        t = t_ns[rows]
        gap = round(self.JOIN_S * 1e9)
        starts = np.concatenate([[0], np.flatnonzero(np.diff(t) > gap) + 1])
        counts = np.add.reduceat(held[rows].astype(np.int64), starts, axis=0)
        ends = np.concatenate([starts[1:], [rows.size]]) - 1
        for i, (a, b) in enumerate(zip(starts, ends, strict=True)):
            if self._open is not None and i == 0 and int(t[a]) - self._open[1] <= gap:
                self._open[1], self._open[2] = int(t[b]), self._open[2] + counts[i]
                continue
            self._close()
            self._open = [int(t[a]), int(t[b]), counts[i]]

    def _close(self) -> None:
        if self._open is None:
            return
        self.stretches += 1
        self._kept.append((self._open[0], self._open[1], self._open[2]))
        self._kept.sort(key=lambda x: (x[0] - x[1], x[0]))
        del self._kept[self.SHOWN :]
        self._open = None

    def result(self, t0_ns: int) -> dict[str, Any]:
        """``share`` of the samples [%], ``samples``, ``stretches`` and the longest ``intervals``
        (``start_s``, ``end_s`` from ``t0_ns``, ``joints``)."""
        self._close()
        intervals = [
            {
                "start_s": round((a - t0_ns) * 1e-9, 6),
                "end_s": round((b - t0_ns) * 1e-9, 6),
                "joints": [self.joint_names[j] for j in np.argsort(-c, kind="stable") if c[j] > 0],
            }
            for a, b, c in sorted(self._kept)
        ]
        share = 100.0 * self.held / self.samples if self.samples else 0.0
        return {
            "share": round_for_report(share),
            "samples": self.held,
            "stretches": self.stretches,
            "intervals": intervals,
        }


def held_by_motion(check: Check, at_limit: AtLimit, t0_ns: int) -> Check:
    """``check`` of a limit the joint motion enforces, marked so, with where it ran at the limit
    (unchanged when it failed: that is a bug to be seen, not explained)."""
    if not check.passed or check.limit is None:
        return check
    return replace(
        check, held_by_motion=True, details={**(check.details or {}), "at_limit": at_limit.result(t0_ns)}
    )


def singularity_check(warn_at: float = SINGULARITY_WARN, fail_at: float = SINGULARITY_FAIL) -> Bound:
    """The Jacobian's condition number stays below ``fail_at``, fed in chunks (finish with
    :func:`singularity_result`)."""
    return Bound("singularity", "", fail_at, details={"warn_at": warn_at})


def singularity_result(check: Bound) -> Check:
    """The singularity check, with its warning above ``warn_at`` while it passes (a failing check
    is past its warning level anyway: it says FAIL, not FAIL and warn)."""
    c = check.result()
    warn_at = (check.details or {})["warn_at"]
    return replace(c, warn=c.passed and c.value is not None and c.value > warn_at)


def singularity(
    t_ns: npt.NDArray[np.int64],
    condition_number: FloatArray,
    warn_at: float = SINGULARITY_WARN,
    fail_at: float = SINGULARITY_FAIL,
) -> Check:
    """The Jacobian's condition number stays below ``fail_at`` (warning above ``warn_at``)."""
    check = singularity_check(warn_at, fail_at)
    check.add(t_ns, condition_number)
    return singularity_result(check)


class Derivative:
    """Backward finite differences dx/dt of (K, ...) samples fed in chunks; the first row of the
    whole is zero [unit/s]."""

    def __init__(self) -> None:
        self._last: tuple[int, FloatArray] | None = None

    def __call__(self, t_ns: npt.NDArray[np.int64], x: FloatArray) -> FloatArray:
        out = np.zeros_like(x, dtype=np.float64)
        if x.shape[0] == 0:
            return out
        if self._last is not None:
            t_prev, x_prev = self._last
            out[0] = (x[0] - x_prev) / ((int(t_ns[0]) - t_prev) * 1e-9)
        if x.shape[0] > 1:
            dt = np.diff(t_ns).astype(np.float64) * 1e-9
            out[1:] = np.diff(x, axis=0) / dt.reshape((-1,) + (1,) * (x.ndim - 1))
        self._last = (int(t_ns[-1]), x[-1].copy())
        return out


def derivative(t_ns: npt.NDArray[np.int64], x: FloatArray) -> FloatArray:
    """Backward finite difference dx/dt of (M, ...) samples; the first row is zero [unit/s]."""
    return Derivative()(t_ns, x)


class PoseError:
    """A position error [mm] and an orientation error [deg] both within their limits, fed in
    chunks (:func:`pose_error` for one piece).

    value/limit are in mm at the sample worst relative to either limit; the orientation error there
    and its limit are in ``details``. A sample violates when either error is beyond its limit.
    """

    def __init__(self, check_id: str, limit_mm: float, limit_deg: float) -> None:
        self.check_id, self.limit_mm, self.limit_deg = check_id, limit_mm, limit_deg
        self._worst = _Worst()
        self._bad = _Violations()
        self._max_mm = -np.inf
        self._max_deg = -np.inf

    def beyond(self, error_mm: FloatArray, error_deg: FloatArray) -> npt.NDArray[np.bool_]:
        """(K,) the samples beyond either limit."""
        return np.maximum(error_mm / self.limit_mm, error_deg / self.limit_deg) > 1.0 + REL_TOL

    def add(self, t_ns: npt.NDArray[np.int64], error_mm: FloatArray, error_deg: FloatArray) -> None:
        if t_ns.size == 0:
            return
        ratio = np.maximum(error_mm / self.limit_mm, error_deg / self.limit_deg)
        self._worst.add(t_ns, ratio[:, None], np.column_stack([error_mm, error_deg]))
        self._bad.add(t_ns, ratio > 1.0 + REL_TOL)
        self._max_mm = max(self._max_mm, float(np.max(error_mm)))
        self._max_deg = max(self._max_deg, float(np.max(error_deg)))

    def result(self, **details: Any) -> Check:
        w = self._worst
        if w.row is None:
            return Check(self.check_id, True, None, self.limit_mm, "mm", None)
        return Check(
            self.check_id,
            self._bad.count == 0,
            float(w.row[0]),
            float(self.limit_mm),
            "mm",
            w.t_ns,
            None,
            self._bad.count,
            self._bad.first_t_ns,
            details={
                "value_deg": float(w.row[1]),
                "limit_deg": float(self.limit_deg),
                "max_mm": self._max_mm,
                "max_deg": self._max_deg,
                **details,
            },
        )


def pose_error(
    check_id: str,
    t_ns: npt.NDArray[np.int64],
    error_mm: FloatArray,
    error_deg: FloatArray,
    limit_mm: float,
    limit_deg: float,
    **details: float,
) -> Check:
    """:class:`PoseError` of one piece."""
    check = PoseError(check_id, limit_mm, limit_deg)
    check.add(t_ns, error_mm, error_deg)
    return check.result(**details)


def input_coverage(
    t_ns: npt.NDArray[np.int64],
    accepted: npt.NDArray[np.bool_],
    rate_hz: float | None,
    *,
    cut_s: float | None = None,
    clock: str | None = None,
) -> Check:
    """The accepted samples cover at least ``COVERAGE_MIN_PERCENT`` of the log's duration, at a
    plausible rate.

    value = the covered share of the duration from the first to the last sample [%]: the sum, over
    consecutive accepted samples, of the time between them, each at most ``COVERAGE_HOLD_INTERVALS``
    median sample intervals (and at least ``COVERAGE_HOLD_MIN_S``). It fails too, whatever the
    share, when fewer than two samples are accepted, or when the samples arrive faster than
    ``MAX_PLAUSIBLE_RATE_HZ`` (stamps that are not sample times: e.g. unset header stamps replaced
    by the times the messages were written); ``details["problem"]`` says which.

    Args:
        t_ns: (N,) every sample's time, sorted [ns].
        accepted: (N,) samples that reached the up-sampler: valid, not rejected as outliers.
        rate_hz: The estimated rate of the signal's changes, for the report.
        clock: Where the times come from (:attr:`mirrorkit.core.stream.Source.clock`), for the
            problem of stamps that are not sample times.
        cut_s: Only the first this many seconds were checked (``max_duration_s`` of the config
            file, not asked for on the command line; the later samples are not accepted): a
            share below the minimum says so.
    """
    n = int(t_ns.shape[0])
    n_acc = int(np.count_nonzero(accepted))
    span_s = float(t_ns[-1] - t_ns[0]) * 1e-9 if n else 0.0
    details: dict[str, Any] = {
        "samples": n,
        "accepted_samples": n_acc,
        "duration_s": span_s,
        "rate_hz": rate_hz,
    }
    sample_rate = (n - 1) / span_s if n > 1 and span_s > 0.0 else None
    problem = None
    share = 0.0
    if n_acc >= 2 and span_s > 0.0:
        typical = float(np.median(np.diff(t_ns))) * 1e-9
        hold = max(COVERAGE_HOLD_INTERVALS * typical, COVERAGE_HOLD_MIN_S)
        gaps = np.diff(t_ns[accepted]).astype(np.float64) * 1e-9
        share = 100.0 * min(float(np.sum(np.minimum(gaps, hold))) / span_s, 1.0)
    if sample_rate is not None and sample_rate > MAX_PLAUSIBLE_RATE_HZ:
        why = CLOCK_ADVICE.get(clock or "", "the stamps are not sample times")
        problem = f"{n} samples within {span_s * 1e3:.3g} ms ({sample_rate:.0f} Hz): {why}"
    elif n_acc < 2:
        problem = f"only {n_acc} accepted sample{'s' if n_acc != 1 else ''}: nothing to follow"
    elif span_s <= 0.0:
        problem = f"all {n} samples share one time stamp"
    elif share < COVERAGE_MIN_PERCENT and cut_s is not None:
        problem = (
            f"only the first {cut_s:g} s of the {span_s:.3g} s log were checked (max_duration_s "
            f"in the config); pass --max-duration {cut_s:g} to check that part on purpose"
        )
    elif share < COVERAGE_MIN_PERCENT:
        problem = (
            f"the {n_acc} accepted of {n} samples cover {share:.1f} % of the {span_s:.3g} s log "
            f"(gaps, invalid samples, outliers)"
        )
    if problem is not None:
        details["problem"] = problem
    first_bad = None if problem is None or n == 0 else int(t_ns[0])
    return Check(
        "input_coverage",
        problem is None,
        round(share, 3),
        COVERAGE_MIN_PERCENT,
        "%",
        int(t_ns[0]) if n else None,
        violations=0 if problem is None else max(n - n_acc, 1),
        first_violation_t_ns=first_bad,
        details=details,
        kind="min",
    )
