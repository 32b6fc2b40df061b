"""The figures' signals kept as a run streams (mirrorkit.verification.series): the same envelope
and the same failing intervals whatever the pieces, as the whole run's arrays give them."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from mirrorkit.reporting.plots import envelope
from mirrorkit.verification import attribution, series


def _pieces(rng: np.random.Generator, m: int) -> list[int]:
    """Random cut points of m samples (pieces of 1 to 3,000 samples)."""
    cuts, at = [0], 0
    while at < m:
        at = min(m, at + int(rng.integers(1, 3000)))
        cuts.append(at)
    return cuts


@pytest.mark.parametrize("seed", range(6))
def test_an_envelope_fed_in_pieces_is_the_whole_signals(seed: int) -> None:
    rng = np.random.default_rng(seed)
    m = int(rng.choice([500, 2400, 2401, 9_999, 50_000]))
    t = np.sort(rng.uniform(0.0, 60.0, m))
    y = rng.normal(size=(m, 3))
    y[rng.random((m, 3)) < 0.05] = np.nan
    y[rng.integers(0, m)] = 1e6  # one spike: an envelope keeps it
    stream = series.EnvelopeStream(m)
    cuts = _pieces(rng, m)
    for a, b in itertools.pairwise(cuts):
        stream.add(t[a:b], y[a:b])
    got_t, got_y = stream.result()
    want_t, want_y = envelope(t, y)
    np.testing.assert_array_equal(got_t, want_t)
    np.testing.assert_array_equal(got_y, want_y)
    assert np.nanmax(got_y) == 1e6


@pytest.mark.parametrize("seed", range(8))
def test_intervals_kept_in_pieces_are_the_whole_runs(seed: int) -> None:
    """The longest MAX_INTERVALS of the whole run's intervals (merged across short gaps, as
    attribution.intervals makes them) and the one of the worst sample, with the same counts."""
    rng = np.random.default_rng(100 + seed)
    m = 40_000
    t_ns = np.cumsum(rng.integers(500_000, 1_500_000, m)).astype(np.int64)  # ~1 kHz, jittered
    p = rng.choice([0.001, 0.01, 0.2])
    beyond = rng.random((m, 2)) < p
    for _ in range(int(rng.integers(0, 20))):  # long stretches beyond too
        a = int(rng.integers(0, m - 500))
        beyond[a : a + int(rng.integers(1, 500)), int(rng.integers(0, 2))] = True
    score = np.where(beyond.any(axis=1), 1.0 + rng.random(m), rng.random(m))
    score[int(rng.integers(0, m))] = 5.0 if seed % 2 else 0.5  # the worst: beyond, or within
    kept = series.BeyondStream()
    cuts = _pieces(rng, m)
    for a, b in itertools.pairwise(cuts):
        kept.add(t_ns[a:b], beyond[a:b], score[a:b])
    got = [(iv.start, iv.start + iv.length, iv.t0_ns, iv.t1_ns, tuple(iv.counts)) for iv in kept.result()]
    found = attribution.intervals(beyond.any(axis=1), t_ns)
    longest = sorted(found, key=lambda iv: -(iv.stop - iv.start))[: series.MAX_INTERVALS]
    worst = int(np.argmax(score))
    at_worst = [iv for iv in found if iv.start <= worst < iv.stop]
    if at_worst and at_worst[0] not in longest:
        longest = [*longest[:-1], at_worst[0]]
    want = [
        (
            iv.start,
            iv.stop,
            int(t_ns[iv.start]),
            int(t_ns[iv.stop - 1]),
            tuple(beyond[iv.start : iv.stop].sum(axis=0)),
        )
        for iv in sorted(longest, key=lambda iv: iv.start)
    ]
    assert got == want
