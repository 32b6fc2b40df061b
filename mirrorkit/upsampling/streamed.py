"""The up-sampler over a log of any length in bounded memory (:class:`StreamedUpsample`): one run to
count and gather the statistics, one for the delay's samples, one to write."""

from __future__ import annotations

import itertools
from collections.abc import Callable, Iterator

import numpy as np

from mirrorkit.core.stream import FloatArray, IntArray, PoseStream
from mirrorkit.upsampling.delay import DelaySearch, Reference, at_shifts
from mirrorkit.upsampling.params import UpsampleParams
from mirrorkit.upsampling.statistics import OutputStats, output_stats
from mirrorkit.upsampling.trajectory import Trajectory, UpsampleSummary, among
from mirrorkit.upsampling.upsampler import (
    Upsampler,
    check_size,
    first_part,
    no_valid_sample,
    refuse_long_gaps,
    rejected,
    run_findings,
)


class _Gather:
    """Picks the output's p and q at given indices out of consecutive pieces."""

    def __init__(self, idx: IntArray) -> None:
        self.shape = idx.shape
        self.unique, self.inverse = np.unique(idx.ravel(), return_inverse=True)
        self.p = np.zeros((self.unique.size, 3))
        self.q = np.zeros((self.unique.size, 4))
        self.seen = 0  # output samples passed so far

    def add(self, piece: Trajectory) -> None:
        a, b = self.seen, self.seen + len(piece)
        lo, hi = np.searchsorted(self.unique, [a, b])
        self.p[lo:hi] = piece.p[self.unique[lo:hi] - a]
        self.q[lo:hi] = piece.q[self.unique[lo:hi] - a]
        self.seen = b

    def values(self) -> tuple[FloatArray, FloatArray]:
        return self.p[self.inverse].reshape(*self.shape, 3), self.q[self.inverse].reshape(*self.shape, 4)


#: :class:`StreamedUpsample` feeds the input in pieces of this duration [s] by default.
STREAM_CHUNK_S = 20.0


#: … and never makes an output block longer than this many ticks (a long gap in the input).
STREAM_MAX_TICKS = 65_536


#: ``upsample`` keeps an output of at most this many bytes in memory from the counting run
#: (:meth:`StreamedUpsample.measure`), 160 MiB: 25 minutes at 1 kHz (112 bytes a sample). A longer
#: one is computed again, piece by piece, so memory stays bounded whatever the log's length.
STREAM_KEEP_BYTES = 160 * 2**20


class StreamedUpsample:
    """Up-sample a cleaned stream of any length in bounded memory: the output goes, piece by piece,
    to a writer, and is never whole in memory.

    :meth:`measure` runs the up-sampler once to count the output samples (a writer such as the NPZ
    one lays out its file from the count) and gather the statistics; :meth:`run` runs it again (the
    output is deterministic), handing every piece to the writer, and returns the same findings and
    statistics as :func:`upsample`, bit for bit. The delay search (:func:`delay_s`) compares a few
    thousand output samples that depend on the output's length; they are picked out of the pieces of
    one more run (the coarse stage) and of the writing run (the fine stage). Each run costs about as
    long as the compiled kernel (70 ns per output sample), a small part of writing the output.

    Args:
        stream: The cleaned input.
        params: The parameters (defaults: :class:`UpsampleParams`).
        chunk_samples: Feed this many input samples at a time; default: :data:`STREAM_CHUNK_S` of
            input time.
        max_ticks: The longest output piece (:data:`STREAM_MAX_TICKS`).
        keep_stage1: The pieces handed to :meth:`run`'s writer also hold the stage-1 (SLERP)
            samples (as :class:`Upsampler`).

    Raises:
        InputError: the stream has no valid sample, a gap longer than ``max_gap_s``, or more output
            than ``max_samples`` (before anything runs).
    """

    def __init__(
        self,
        stream: PoseStream,
        params: UpsampleParams | None = None,
        *,
        chunk_samples: int | None = None,
        max_ticks: int = STREAM_MAX_TICKS,
        keep_stage1: bool = False,
    ) -> None:
        self.params = params if params is not None else UpsampleParams()
        self.keep_stage1 = keep_stage1
        if not np.any(stream.valid):
            raise no_valid_sample(stream)
        stream, self._cut = first_part(stream, self.params)
        refuse_long_gaps(stream, self.params)
        check_size(stream, self.params)
        self.stream = stream
        self.max_ticks = max_ticks
        t = stream.t_ns
        if chunk_samples is None:
            edges = t[0] + np.arange(1, int((t[-1] - t[0]) / (STREAM_CHUNK_S * 1e9)) + 1) * int(
                STREAM_CHUNK_S * 1e9
            )
            self._starts = np.unique(np.concatenate([[0], np.searchsorted(t, edges)]))
        else:
            self._starts = np.arange(0, len(stream), max(1, chunk_samples))
        self._measured: tuple[OutputStats, Upsampler] | None = None
        self._kept: list[Trajectory] | None = None

    def _pieces(self, ups: Upsampler, progress: Callable[[float], None] | None) -> Iterator[Trajectory]:
        """One run of the up-sampler over the stream, as output pieces."""
        n = len(self.stream)
        bounds = [*self._starts.tolist(), n]
        for a, b in itertools.pairwise(bounds):
            yield from ups.feed_blocks(self.stream.take(slice(a, b)), self.max_ticks)
            if progress is not None:
                progress(b / n)
        yield ups.finish()

    def measure(self, progress: Callable[[float], None] | None = None, *, keep_bytes: int = 0) -> int:
        """Run once: the number of output samples (and the statistics, kept for :meth:`run`).

        Args:
            keep_bytes: Keep the output in memory while it takes at most this many bytes, so that
                :meth:`run` hands over these pieces instead of computing them twice more (the same
                bits: the up-sampler is deterministic); a longer output is let go as soon as it
                passes the bound. Not with ``keep_stage1``.
        """
        if keep_bytes and self.keep_stage1:
            raise ValueError("StreamedUpsample.measure(keep_bytes=...) with keep_stage1")
        ups = Upsampler(self.params)
        out = OutputStats(self.params.period_ns * 1e-9)
        kept: list[Trajectory] | None = [] if keep_bytes > 0 else None
        size = 0
        for piece in self._pieces(ups, progress):
            out.add(piece)
            if kept is not None:
                size += sum(a.nbytes for a in (piece.t_ns, piece.p, piece.q, piece.v, piece.w))
                if size <= keep_bytes:
                    kept.append(piece)
                else:
                    kept = None  # too long: let it go
        self._measured = (out, ups)
        self._kept = kept
        return out.samples

    def _again(self, progress: Callable[[float], None] | None) -> Iterator[Trajectory]:
        """The output once more: the pieces :meth:`measure` kept (handed over once), or a new run."""
        kept, self._kept = self._kept, None
        if kept is None:
            yield from self._pieces(Upsampler(self.params, keep_stage1=self.keep_stage1), progress)
            return
        for i, piece in enumerate(kept):
            yield piece
            if progress is not None:
                progress((i + 1) / len(kept))

    def run(
        self, write: Callable[[Trajectory], None], progress: Callable[[float], None] | None = None
    ) -> UpsampleSummary:
        """Run again, handing each output piece to ``write`` in order; :meth:`measure` first."""
        if self._measured is None:
            raise RuntimeError("StreamedUpsample.run() before measure()")
        out, ups = self._measured
        targets = np.concatenate(ups._target_times)
        stream = self.stream
        search = None
        if out.samples >= 3:
            t0 = int(stream.t_ns[np.flatnonzero(stream.valid)[0]])
            search = DelaySearch.plan(stream, targets, t0, self.params.period_ns, out.samples)
        fine: tuple[IntArray, Reference, _Gather] | None = None
        if search is not None:
            shifts, ref = search.coarse()
            coarse = _Gather(at_shifts(shifts, ref))
            if self._kept is not None:
                for piece in self._kept:
                    coarse.add(piece)
            else:
                for piece in self._pieces(Upsampler(self.params), _part(progress, 0.0, 0.3)):
                    coarse.add(piece)
            best = search.best_coarse(shifts, search.costs(shifts, ref, *coarse.values()))
            shifts, ref = search.fine(best)
            fine = (shifts, ref, _Gather(at_shifts(shifts, ref)))
        for piece in self._again(_part(progress, 0.3, 1.0)):
            write(piece)
            if fine is not None:
                fine[2].add(piece)
        delay = (0.0, False)
        if search is not None and fine is not None:
            shifts, ref, gather = fine
            delay = search.result(shifts, search.costs(shifts, ref, *gather.values()))
        del search, fine  # its times and indices of the input: before the statistics make their own
        accepted = among(stream.t_ns, targets)
        stats = output_stats(stream, out, targets, accepted, ups, self.params, delay)
        return UpsampleSummary(
            findings=run_findings(ups, stats, self.params, self._cut),
            stats=stats,
            rejected_t_ns=rejected(ups),
        )


def _part(progress: Callable[[float], None] | None, a: float, b: float) -> Callable[[float], None] | None:
    return None if progress is None else (lambda f: progress(a + (b - a) * f))
