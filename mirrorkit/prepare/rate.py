"""How often the tracker really delivered new poses: the paper's frequency observer, and whole-log
statistics.

The observer (docs/algorithm.md §1) watches for *changes* of the signal, not for samples: a 1 kHz log that
repeats a 30 Hz signal has a sample time of 1/30 s. It estimates T_s from the last ``window`` (4)
intervals between changes. We take their median rather than their mean: a single long interval
(a dropout, an occlusion) then does not stretch T_s, while a real change of rate is followed within
``window // 2 + 1`` changes. Intervals that span invalid samples are not counted at all.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mirrorkit.core import quat
from mirrorkit.core.errors import InputError
from mirrorkit.core.stream import BoolArray, Finding, FloatArray, IntArray, PoseStream, Source

#: A sample counts as a change when it moves more than this [m] or turns more than this [rad].
CHANGE_EPS_M = 1e-9
CHANGE_EPS_RAD = 1e-9
#: An interval between changes longer than this many median intervals is a gap.
GAP_FACTOR = 3.0


#: :func:`changed_mask` compares this many valid samples at a time.
CHANGE_BLOCK = 65_536


def changed_mask(
    p: FloatArray, q: FloatArray, valid: BoolArray, prev: tuple[FloatArray, FloatArray] | None = None
) -> BoolArray:
    """Which valid samples differ from the previous valid sample (new targets).

    Args:
        p: Positions (N, 3) [m].
        q: Unit quaternions (N, 4), (w, x, y, z); q and −q count as equal.
        valid: (N,) bool.
        prev: The last valid (p, q) before this chunk, or None at the start (the first valid sample
            is then a change).

    Returns:
        (N,) bool.
    """
    n = p.shape[0]
    out = np.zeros(n, dtype=np.bool_)
    idx = np.flatnonzero(valid)
    # Element by element in blocks of CHANGE_BLOCK valid samples, so that a long log makes no large
    # temporaries (the same booleans as in one piece).
    for a in range(0, idx.size, CHANGE_BLOCK):
        block = idx[a : a + CHANGE_BLOCK]
        pv, qv = p[block], q[block]
        if prev is None:
            p_before = np.vstack([np.full((1, 3), np.inf), pv[:-1]])
            q_before = np.vstack([np.zeros((1, 4)), qv[:-1]])
        else:
            p_before = np.vstack([prev[0][None], pv[:-1]])
            q_before = np.vstack([prev[1][None], qv[:-1]])
        moved = np.max(np.abs(pv - p_before), axis=1) > CHANGE_EPS_M
        # The vector part of q_before* ⊗ q is sin(angle/2)·axis: exactly zero for a repeated sample
        # (unlike 1 − |q·q_before|, which rounding leaves at ~1e-16, far above CHANGE_EPS_RAD² / 8).
        rel = quat.multiply(quat.conjugate(q_before), qv)
        turned = np.linalg.norm(rel[:, 1:], axis=1) > 0.5 * CHANGE_EPS_RAD
        out[block] = moved | turned
        prev = (pv[-1], qv[-1])
    return out


class FrequencyObserver:
    """Causal estimate of the tracker's sample time T_s, fed sample by sample or in chunks.

    Chunking does not change the result: the state carried between calls is the last valid pose,
    the time of the last change, whether invalid samples came since, and the last ``window``
    intervals.

    Args:
        initial_period_s: T_s used before the first interval is seen [s] (the declared rate if the
            file has one).
        window: Number of intervals between changes the estimate is taken over (4 in the paper).
    """

    def __init__(self, initial_period_s: float = 0.01, window: int = 4) -> None:
        if not (np.isfinite(initial_period_s) and initial_period_s > 0.0):
            raise ValueError(f"initial_period_s must be positive, got {initial_period_s}")
        if window < 1:
            raise ValueError(f"window must be at least 1, got {window}")
        self.period_s = float(initial_period_s)
        self._intervals: deque[int] = deque(maxlen=window)
        self._last_change_ns: int | None = None
        self._broken = False
        self._prev: tuple[FloatArray, FloatArray] | None = None

    def update(
        self, t_ns: IntArray, p: FloatArray, q: FloatArray, valid: BoolArray
    ) -> tuple[BoolArray, FloatArray]:
        """Feed the next samples (in time order).

        Args:
            t_ns: (N,) int64 [ns]. p: (N, 3) [m]. q: (N, 4) unit (w, x, y, z). valid: (N,) bool.

        Returns:
            ``(changed, period_s)``: per sample, whether it is a new target, and T_s [s] as
            estimated once that sample is seen.
        """
        changed = changed_mask(p, q, valid, self._prev)
        n = t_ns.shape[0]
        period = np.full(n, self.period_s)
        change = np.flatnonzero(changed)  # changed samples are valid
        if change.size:
            # An interval counts when it has a start and no invalid sample lies between its ends.
            invalid = (~valid).astype(np.int64)
            invalid_before: IntArray = np.cumsum(invalid) - invalid  # invalid samples before each
            broken = np.diff(invalid_before[change], prepend=0) > 0
            broken[0] |= self._broken
            starts = np.concatenate(
                [[-1 if self._last_change_ns is None else self._last_change_ns], t_ns[change[:-1]]]
            )
            counted = ~broken
            if self._last_change_ns is None:
                counted[0] = False
            new_intervals = (t_ns[change] - starts)[counted]
            if new_intervals.size:
                medians = self._medians(new_intervals)
                # T_s after each sample: the median after the last counted change up to it.
                at = np.full(n, -1)
                at[change[counted]] = np.arange(new_intervals.size)
                at = np.maximum.accumulate(at)
                period = np.where(at >= 0, medians[np.maximum(at, 0)], self.period_s)
                self.period_s = float(medians[-1])
            self._last_change_ns = int(t_ns[change[-1]])
            self._broken = bool(np.any(~valid[change[-1] :]))
        elif np.any(~valid):
            self._broken = True
        idx = np.flatnonzero(valid)
        if idx.size:
            self._prev = (p[idx[-1]].copy(), q[idx[-1]].copy())
        return changed, period

    def _medians(self, new: IntArray) -> FloatArray:
        """T_s [s] after each new interval [ns]: the median of the last ``window`` intervals."""
        window = self._intervals.maxlen or 1
        older = np.array(self._intervals, dtype=np.int64)
        everything = np.concatenate([older, new])
        out = np.empty(new.size)
        # The first intervals of the log, before the window is full, one by one.
        partial = max(0, min(new.size, window - older.size))
        for j in range(partial):
            out[j] = _median(everything[: older.size + j + 1].tolist()) * 1e-9
        if new.size > partial:
            full = np.sort(np.lib.stride_tricks.sliding_window_view(everything, window), axis=1)
            full = full[older.size + partial - window + 1 :]
            mid = window // 2
            # As _median: the middle value, or half the sum of the two middle ones (exact integers).
            med = full[:, mid].astype(np.float64) if window % 2 else 0.5 * (full[:, mid - 1] + full[:, mid])
            out[partial:] = med * 1e-9
        self._intervals.extend(new[-window:].tolist())
        return out


def _median(values: deque[int] | list[int]) -> float:
    """Median of a handful of integers."""
    ordered = sorted(values)
    mid = len(ordered) // 2
    return float(ordered[mid]) if len(ordered) % 2 else 0.5 * (ordered[mid - 1] + ordered[mid])


@dataclass(frozen=True)
class Gap:
    """A stretch without data: no messages (or frames), or samples the reader marked invalid.

    Attributes:
        start_s: Time of the last valid sample before the gap, from the stream's first sample [s].
        end_s: Time of the first valid sample after the gap [s].
        missing: Samples missing at the message rate (invalid samples, or the time gap / the median
            sample interval − 1).
    """

    start_s: float
    end_s: float
    missing: int

    def to_json(self) -> dict[str, Any]:
        return {
            "start_s": round(self.start_s, 6),
            "end_s": round(self.end_s, 6),
            "missing": int(self.missing),
        }


@dataclass(frozen=True)
class Hold:
    """A stretch where samples keep arriving but repeat the same pose (at rest, or held by the tracker).

    Attributes:
        start_s: Time of the sample that brought the pose, from the stream's first sample [s].
        end_s: Time of the last sample repeating it [s].
        samples: Valid samples that repeat the pose.
    """

    start_s: float
    end_s: float
    samples: int

    def to_json(self) -> dict[str, Any]:
        return {
            "start_s": round(self.start_s, 6),
            "end_s": round(self.end_s, 6),
            "samples": int(self.samples),
        }


@dataclass(frozen=True)
class RateEstimate:
    """Whole-log timing statistics, keeping three things apart: samples (messages, frames) that
    arrive, samples that bring a new pose (changes, the paper's observer), and samples that repeat
    the previous pose (held).

    Attributes:
        declared_rate_hz: What the file says, or None.
        rate_hz: Estimated rate of new data: 1 / median interval between changes [Hz] (None when
            fewer than two changes).
        jitter_ms: Standard deviation of the intervals between changes, gaps and holds left out [ms].
        gaps: Stretches without data (no samples, or invalid ones).
        held_samples: Valid samples that repeat the previous pose (a log faster than its data, or a
            body at rest).
        message_rate_hz: 1 / median interval between samples, whatever they hold [Hz] (None for
            fewer than two samples).
        holds: Stretches where the pose stays the same for longer than :data:`GAP_FACTOR` intervals
            between changes while samples keep arriving.
        samples: Number of samples.
        duration_s: From the first to the last sample [s].
    """

    declared_rate_hz: float | None
    rate_hz: float | None
    jitter_ms: float | None
    gaps: tuple[Gap, ...] = field(default_factory=tuple)
    held_samples: int = 0
    message_rate_hz: float | None = None
    holds: tuple[Hold, ...] = field(default_factory=tuple)
    samples: int = 0
    duration_s: float = 0.0


def estimate_rate(stream: PoseStream, declared_rate_hz: float | None = None) -> RateEstimate:
    """Timing statistics of a cleaned stream (sorted times, unit quaternions).

    A gap is a run of invalid samples, or an interval between valid samples longer than
    :data:`GAP_FACTOR` times the median sample interval: no data arrived. A hold is a run of
    samples repeating one pose that lasts longer than :data:`GAP_FACTOR` times the median interval
    between changes: data arrived, and said that nothing moved.
    """
    declared = declared_rate_hz if declared_rate_hz is not None else stream.source.declared_rate_hz
    t = stream.t_ns
    if t.size == 0:
        return RateEstimate(declared, None, None)
    t0 = int(t[0])
    valid = stream.valid
    steps = np.diff(t)
    message_median = float(np.median(steps)) if steps.size else 0.0
    invalid_before = np.cumsum(~valid)  # an interval is "broken" when an invalid sample lies inside

    vidx = np.flatnonzero(valid)
    v_steps = np.diff(t[vidx])
    no_data = (np.diff(invalid_before[vidx]) > 0) | (v_steps > GAP_FACTOR * message_median)
    gaps = []
    for k in np.flatnonzero(no_data):
        a, b = int(vidx[k]), int(vidx[k + 1])
        by_time = max(round(float(t[b] - t[a]) / message_median) - 1, 0) if message_median > 0 else 0
        gaps.append(Gap((int(t[a]) - t0) * 1e-9, (int(t[b]) - t0) * 1e-9, max(b - a - 1, by_time)))

    changed = changed_mask(stream.p, stream.q, valid)
    cidx = np.flatnonzero(changed)
    held = int(vidx.size - cidx.size)
    intervals = np.diff(t[cidx])
    clean_intervals = intervals[np.diff(invalid_before[cidx]) == 0]
    median = float(np.median(clean_intervals)) if clean_intervals.size else None
    holds = _holds(t, changed, vidx, None if median is None else GAP_FACTOR * median)
    jitter = None
    if median is not None:
        regular = clean_intervals[clean_intervals <= GAP_FACTOR * median]
        jitter = float(np.std(regular)) * 1e-6 if regular.size else None
    return RateEstimate(
        declared_rate_hz=declared,
        rate_hz=1e9 / median if median else None,
        jitter_ms=jitter,
        gaps=tuple(gaps),
        held_samples=held,
        message_rate_hz=1e9 / message_median if message_median > 0 else None,
        holds=holds,
        samples=int(t.size),
        duration_s=(int(t[-1]) - t0) * 1e-9,
    )


def _holds(t: IntArray, changed: BoolArray, vidx: IntArray, longer_than_ns: float | None) -> tuple[Hold, ...]:
    """Runs of valid samples (``vidx``) repeating the pose of the change before them, lasting longer
    than ``longer_than_ns`` (any length when None: the pose never changed twice)."""
    if vidx.size == 0:
        return ()
    t0 = int(t[0])
    starts = np.flatnonzero(changed[vidx])  # among the valid samples: where each pose arrives
    ends = np.append(starts[1:], vidx.size) - 1  # and its last repeat
    t_start, t_end = t[vidx[starts]], t[vidx[ends]]
    keep = ends > starts
    if longer_than_ns is not None:
        keep &= (t_end - t_start) > longer_than_ns
    return tuple(
        Hold((a - t0) * 1e-9, (b - t0) * 1e-9, n)
        for a, b, n in zip(
            t_start[keep].tolist(), t_end[keep].tolist(), (ends - starts)[keep].tolist(), strict=True
        )
    )


def timing_findings(rate: RateEstimate, source: Source, valid: int | None = None) -> tuple[Finding, ...]:
    """What the timing of a log says, one finding each: a single valid sample (``valid``, nothing
    moves), gaps (no data), holds (the pose repeats) and a rate no tracker has (the stamps are not
    capture times)."""
    single = single_sample_finding(source) if valid == 1 else None
    implausible = rate_finding(rate, source)
    # Gaps are counted in samples of the estimated rate: at a rate no tracker has (times in
    # bursts), "2,197,591 samples missing" says nothing true; the rate's finding says why.
    gaps = gap_finding(rate) if implausible is None else None
    found = (single, gaps, hold_finding(rate), implausible)
    return tuple(f for f in found if f is not None)


def single_sample_finding(source: Source) -> Finding:
    """A stream of one valid sample: a static transform or a lone message, not a motion."""
    return Finding(
        "single_sample",
        f"the stream {source.name!r} holds one valid sample: nothing moves (a static transform or a "
        "lone message?), the output only holds that pose; choose the moving stream (mirrorkit info "
        "lists the streams)",
        count=1,
    )


def gap_finding(rate: RateEstimate) -> Finding | None:
    """One finding that sums up the gaps of a log (None without gaps)."""
    if not rate.gaps:
        return None
    longest = max(rate.gaps, key=lambda g: g.end_s - g.start_s)
    missing = sum(g.missing for g in rate.gaps)
    return Finding(
        "gaps",
        f"{len(rate.gaps)} gap{'s' if len(rate.gaps) != 1 else ''} without data, {missing} samples "
        "missing; the longest "
        f"{longest.end_s - longest.start_s:.3f} s from {longest.start_s:.3f} s",
        count=len(rate.gaps),
        details={"missing": missing},
    )


def hold_finding(rate: RateEstimate) -> Finding | None:
    """One finding that sums up the stretches where the pose repeats (None without any)."""
    if not rate.holds:
        return None
    longest = max(rate.holds, key=lambda h: h.end_s - h.start_s)
    total = sum(h.end_s - h.start_s for h in rate.holds)
    n = len(rate.holds)
    span = longest.end_s - longest.start_s
    return Finding(
        "held",
        f"the pose stays the same in {n} stretch{'es' if n != 1 else ''} ({total:.3f} s in all) while "
        f"samples keep arriving: at rest, or held by the tracker; the longest {span:.3f} s "
        f"from {longest.start_s:.3f} s ({longest.samples} repeated samples)",
        count=n,
        details={"held_s": round(total, 6)},
    )


#: A rate of new poses above this is not a hand tracker's (optical motion capture at full frame
#: reaches 2 kHz) [Hz]: the stamps are not capture times.
MAX_PLAUSIBLE_RATE_HZ = 2000.0

CLOCK_ADVICE = {
    "header": "the header stamps are not capture times; the recorder's receive times may be: try --time log",
    "mixed": "some header stamps are zero and were replaced by log times, two clocks in one stream: "
    "use one with --time log",
    "log": "the log (receive) times are bunched, the recorder wrote these messages in a burst: try "
    "--time header",
    "log_zero_stamps": "the header stamps are all zero, so the log (receive) times were used (as "
    "--time log would), and they are bunched: the recorder wrote these messages in a burst, and "
    "the file holds no capture times",
}


def require_capture_times(rate: RateEstimate, source: Source) -> None:
    """Refuse to up-sample a log whose times are not capture times (:func:`rate_finding`): the
    output would be a few samples of a motion squeezed into milliseconds.

    Raises:
        InputError: naming the samples, their span and where the times came from.
    """
    found = rate_finding(rate, source)
    if found is None:
        return
    fastest = found.details["rate_hz"]
    no_times = source.clock == "log_zero_stamps"
    raise InputError(
        f"{rate.samples} samples within {1e3 * rate.duration_s:.1f} ms ({fastest:.0f} Hz): "
        + ("the file holds no capture times" if no_times else "these times are not capture times")
        + ", nothing to up-sample",
        path=source.path,
        where=source.name,
        hint="the header stamps are all zero and the recorder wrote the messages in a burst: record "
        "the tracker's stamps in the headers"
        if no_times
        else CLOCK_ADVICE.get(source.clock or "", "check how the file's times were written"),
    )


def rate_finding(rate: RateEstimate, source: Source) -> Finding | None:
    """A finding when the estimated rate is more than :data:`MAX_PLAUSIBLE_RATE_HZ` (None if not).

    mirrorkit's own outputs are left alone: they hold the rate they were written at.
    """
    fastest = max((r for r in (rate.rate_hz, rate.message_rate_hz) if r is not None), default=None)
    if fastest is None or fastest <= MAX_PLAUSIBLE_RATE_HZ or source.format.startswith("mirrorkit"):
        return None
    why = CLOCK_ADVICE.get(source.clock or "", "check how the file's times were written")
    return Finding(
        "implausible_rate",
        f"{rate.samples} samples within {1e3 * rate.duration_s:.1f} ms ({fastest:.0f} Hz) is faster than "
        f"any hand tracker: {why}",
        details={"rate_hz": round(fastest, 3), "clock": source.clock},
    )
