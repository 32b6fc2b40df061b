"""What the figures of ``verify-limits`` draw, kept as the run goes, in memory bounded whatever the
log's length (:class:`FigureSeries`, fed by the :class:`~mirrorkit.verification.verdict.Verdict`
piece by piece).

It keeps:

- every signal as its min/max envelope (:class:`EnvelopeStream`): for each of
  :data:`ENVELOPE_COLUMNS` blocks of samples, the first minimum and the first maximum of each
  column, which is every value a column of pixels shows (no peak is lost to decimation);
- for each check whose failing intervals the report does not list, the intervals where its samples
  are beyond the limit (:class:`BeyondStream`): the :data:`MAX_INTERVALS` longest and the one of
  the worst sample, each with how many samples each joint was beyond.

Both give the same numbers whatever the pieces (the blocks of the envelope are the whole run's, as
the number of samples is known before the first piece), so the figures of a streamed run are the
figures of the run in memory, to the byte.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from mirrorkit.kernels.envelope import envelope_indices
from mirrorkit.verification import attribution

if TYPE_CHECKING:
    from mirrorkit.core.stream import BoolArray, FloatArray, IntArray

#: Blocks of an envelope: about one per pixel column of a figure's time axis.
ENVELOPE_COLUMNS = 1200
#: Failing intervals kept per check (the longest), as the report keeps them.
MAX_INTERVALS = attribution.MAX_INTERVALS


def block_size(samples: int, columns: int = ENVELOPE_COLUMNS) -> int:
    """The samples per block of an envelope of ``samples`` samples; 0: the signal is kept whole
    (at most ``2 * columns`` samples)."""
    return 0 if samples <= 2 * columns else -(-samples // columns)


class EnvelopeStream:
    """The min/max envelope of a (M, n) signal fed in pieces (``mirrorkit.reporting.plots.envelope``
    of the whole, the same bits).

    Args:
        samples: M, the signal's length (known before the first piece).
        columns: The envelope's blocks.
    """

    def __init__(self, samples: int, columns: int = ENVELOPE_COLUMNS) -> None:
        self.k = block_size(samples, columns)
        self._t: list[FloatArray] = []  # whole blocks' times and values, or every sample (k = 0)
        self._y: list[FloatArray] = []
        self._rest_t: FloatArray | None = None  # the samples of the block begun
        self._rest_y: FloatArray | None = None

    def add(self, t: FloatArray, y: FloatArray) -> None:
        """The next (K,) times [s] and (K, n) values."""
        if self.k == 0:
            self._t.append(t.copy())
            self._y.append(np.array(y, dtype=np.float64))
            return
        if self._rest_t is not None and self._rest_y is not None:
            t, y = np.concatenate([self._rest_t, t]), np.concatenate([self._rest_y, y])
        whole = (t.shape[0] // self.k) * self.k
        self._take(t[:whole], y[:whole])
        self._rest_t, self._rest_y = t[whole:].copy(), np.array(y[whole:], dtype=np.float64)

    def _take(self, t: FloatArray, y: FloatArray) -> None:
        if t.shape[0] == 0:
            return
        y2 = np.ascontiguousarray(y, dtype=np.float64)
        at = envelope_indices(y2, self.k)
        self._y.append(np.take_along_axis(y2, at, axis=0))
        self._t.append(t[at])

    def result(self) -> tuple[FloatArray, FloatArray]:
        """Times (2B, n) and values (2B, n) (every sample, times per column, for a short signal)."""
        if self.k and self._rest_t is not None and self._rest_y is not None:
            self._take(self._rest_t, self._rest_y)
            self._rest_t = self._rest_y = None
        if not self._t:
            return np.zeros((0, 1)), np.zeros((0, 1))
        t, y = np.concatenate(self._t), np.concatenate(self._y)
        return (np.repeat(t[:, None], y.shape[1], axis=1), y) if self.k == 0 else (t, y)


@dataclass(eq=False)
class Interval:
    """Samples beyond a check's limit, one after the other: from sample ``start`` (the run's
    index) for ``length`` samples, at times ``t0_ns`` … ``t1_ns``, and how many were beyond per
    joint."""

    start: int
    length: int
    t0_ns: int
    t1_ns: int
    counts: IntArray


class BeyondStream:
    """The intervals of a check's samples beyond its limit, fed in pieces: the
    :data:`MAX_INTERVALS` longest (the earlier first among equals) and the one holding the run's
    worst sample (the first with the largest score, as :class:`~mirrorkit.verification.checks.Bound`
    picks it), so memory is bounded whatever their number."""

    def __init__(self) -> None:
        self.kept: list[Interval] = []
        self.worst: Interval | None = None  # the closed interval holding the worst sample so far
        self.best = -np.inf
        self.seen = 0
        self._open: Interval | None = None  # an interval going on at the end of the last piece
        self._open_is_worst = False

    def add(self, t_ns: IntArray, beyond: BoolArray, score: FloatArray) -> None:
        """The next (K,) times, (K, n) whether each joint's sample is beyond, (K,) the score.

        Samples beyond less than ``attribution.MERGE_S`` apart make one interval, as
        :func:`~mirrorkit.verification.attribution.intervals` makes them of the whole run."""
        k = int(t_ns.shape[0])
        if k == 0:
            return
        i = int(np.argmax(score))
        new_best = bool(score[i] > self.best)  # strictly: the first of equals stays the worst
        if new_best:
            self.best = float(score[i])
            self.worst, self._open_is_worst = None, False  # a later sample holds it now
        idx = np.flatnonzero(np.any(beyond, axis=1))
        if idx.size:
            t = t_ns[idx]
            merge = attribution.MERGE_S * 1e9
            breaks = np.flatnonzero((np.diff(idx) > 1) & (np.diff(t) > merge))
            firsts = np.concatenate([[0], breaks + 1])
            lasts = np.concatenate([breaks, [idx.size - 1]])
            o = self._open
            if o is not None:
                last = o.start + o.length - 1  # its last sample beyond
                g = self.seen + int(idx[0])
                if g - last > 1 and int(t[0]) - o.t1_ns > merge:  # it ended before this piece
                    self._close(o, self._open_is_worst)
                    self._open = o = None
            for f, la in zip(firsts.tolist(), lasts.tolist(), strict=True):
                a, b = int(idx[f]), int(idx[la]) + 1
                counts = beyond[a:b].sum(axis=0, dtype=np.int64)
                holds = new_best and a <= i < b
                if f == 0 and o is not None:  # it goes on from the last piece
                    holds = holds or self._open_is_worst or (new_best and i < a)
                    o.length, o.t1_ns, o.counts = self.seen + b - o.start, int(t_ns[b - 1]), o.counts + counts
                    iv, self._open = o, None
                else:
                    iv = Interval(self.seen + a, b - a, int(t_ns[a]), int(t_ns[b - 1]), counts)
                if la == idx.size - 1:  # the last may go on in the next piece
                    self._open, self._open_is_worst = iv, holds
                else:
                    self._close(iv, holds)
        self.seen += k

    def _close(self, iv: Interval, holds_worst: bool) -> None:
        if holds_worst:
            self.worst = iv
        self.kept.append(iv)
        self.kept.sort(key=lambda x: (-x.length, x.start))
        del self.kept[MAX_INTERVALS:]

    def result(self) -> tuple[Interval, ...]:
        """The intervals a figure draws, in time order: the longest, and the worst's in place of
        the last of them when it is not among them."""
        if self._open is not None:
            self._close(self._open, self._open_is_worst)
            self._open = None
        kept = list(self.kept)
        if self.worst is not None and not any(x is self.worst for x in kept):
            kept = [*kept[:-1], self.worst]
        return tuple(sorted(kept, key=lambda x: x.start))


@dataclass(frozen=True)
class Figured:
    """What :class:`FigureSeries` kept of a run: its samples, its first sample's time [ns] and its
    duration [s], each signal's envelope (times [s] from the first sample, values) by name, and the
    intervals beyond each check's limit by check id."""

    samples: int
    t0_ns: int
    duration_s: float
    envelopes: dict[str, tuple[FloatArray, FloatArray]]
    beyond: dict[str, tuple[Interval, ...]]


class FigureSeries:
    """The signals of the figures, fed the pieces of a run by its verdict (module docstring).

    Args:
        samples: The command's samples, M (known before the first piece).
    """

    SIGNALS = (
        "angular_speed",
        "linear_speed",
        "q",
        "dq",
        "ddq",
        "dq_demand",
        "ddq_demand",
        "tau",
        "residual_mm",
        "residual_deg",
        "tracking_mm",
        "tracking_deg",
    )

    def __init__(self, samples: int) -> None:
        self.samples = samples
        self.t0_ns: int | None = None
        self.t_last_ns: int | None = None
        self.envelopes = {name: EnvelopeStream(samples) for name in self.SIGNALS}
        self.beyond: dict[str, BeyondStream] = {}

    def add(
        self, signals: dict[str, FloatArray], t_ns: IntArray, beyond: dict[str, tuple[BoolArray, FloatArray]]
    ) -> None:
        """The next piece: its (K,) times, each signal of :data:`SIGNALS` as (K,) or (K, n), and
        for each check that can be beyond its limit, (K, n) beyond and (K,) the worst-sample score."""
        if t_ns.shape[0] == 0:
            return
        if self.t0_ns is None:
            self.t0_ns = int(t_ns[0])
        self.t_last_ns = int(t_ns[-1])
        t = (t_ns - self.t0_ns).astype(np.float64) * 1e-9
        for name, stream in self.envelopes.items():
            y = signals[name]
            stream.add(t, y.reshape(y.shape[0], -1))
        for cid, (mask, score) in beyond.items():
            self.beyond.setdefault(cid, BeyondStream()).add(t_ns, mask, score)

    def result(self) -> Figured:
        t0, t1 = self.t0_ns, self.t_last_ns
        return Figured(
            self.samples,
            0 if t0 is None else t0,
            0.0 if t0 is None or t1 is None else (t1 - t0) * 1e-9,
            {name: s.result() for name, s in self.envelopes.items()},
            {cid: s.result() for cid, s in self.beyond.items()},
        )
