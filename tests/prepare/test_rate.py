"""The frequency observer (docs/algorithm.md §1) and whole-log timing statistics."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mirrorkit.core.stream import PoseStream, Source
from mirrorkit.prepare.rate import (
    FrequencyObserver,
    changed_mask,
    estimate_rate,
    gap_finding,
    hold_finding,
    rate_finding,
    timing_findings,
)

SRC = Source(path="x", format="test", name="s")


def _moving(t_ns: np.ndarray, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    n = t_ns.size
    p = np.cumsum(rng.normal(0, 0.001, (n, 3)), axis=0)
    q = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
    return p, q


def _held(rate_log: int, rate_data: int, seconds: float) -> PoseStream:
    """A log at ``rate_log`` Hz repeating data that changes at ``rate_data`` Hz."""
    t = np.arange(int(seconds * rate_log), dtype=np.int64) * (1_000_000_000 // rate_log)
    data_t = (t * rate_data) // 1_000_000_000  # index of the data sample being repeated
    p_data, q_data = _moving(np.arange(data_t.max() + 1))
    return PoseStream.from_arrays(t, p_data[data_t], q_data[data_t], SRC)


def test_a_1khz_log_repeating_30hz_data_is_30hz() -> None:
    s = _held(1000, 30, 3.0)
    obs = FrequencyObserver()
    changed, period = obs.update(s.t_ns, s.p, s.q, s.valid)
    assert 88 <= changed.sum() <= 91
    assert period[-1] == pytest.approx(1 / 30, abs=1.01e-3)
    est = estimate_rate(s)
    assert est.rate_hz == pytest.approx(30.0, rel=0.04)
    assert est.held_samples == s.valid.sum() - changed.sum()
    assert est.gaps == ()


@settings(max_examples=50, deadline=None)
@given(st.lists(st.integers(1, 40), min_size=1, max_size=10), st.sampled_from([10, 25, 100]))
def test_observer_is_chunk_invariant(cuts: list[int], rate: int) -> None:
    t = np.arange(200, dtype=np.int64) * (1_000_000_000 // rate)
    p, q = _moving(t)
    p[50:53] = p[49]  # held values
    valid = np.ones(t.size, dtype=bool)
    valid[120:130] = False
    whole = FrequencyObserver().update(t, p, q, valid)
    obs = FrequencyObserver()
    parts, start = [], 0
    for c in [*np.cumsum(cuts), t.size]:
        end = min(int(c), t.size)
        if end > start:
            parts.append(obs.update(t[start:end], p[start:end], q[start:end], valid[start:end]))
            start = end
    np.testing.assert_array_equal(np.concatenate([a for a, _ in parts]), whole[0])
    np.testing.assert_array_equal(np.concatenate([b for _, b in parts]), whole[1])


def test_observer_follows_a_rate_change_and_ignores_a_single_dropout() -> None:
    t100 = np.arange(100, dtype=np.int64) * 10_000_000
    t10 = t100[-1] + np.arange(1, 21, dtype=np.int64) * 100_000_000
    t = np.concatenate([t100, t10])
    t = np.delete(t, 50)  # one dropped sample at 100 Hz
    p, q = _moving(t)
    _, period = FrequencyObserver().update(t, p, q, np.ones(t.size, dtype=bool))
    assert period[60] == pytest.approx(0.01)
    assert period[-1] == pytest.approx(0.1)
    # After the switch the median follows within window // 2 + 1 = 3 changes.
    assert period[99 + 3] == pytest.approx(0.1)


def test_intervals_across_invalid_samples_are_not_counted() -> None:
    t = np.arange(40, dtype=np.int64) * 10_000_000
    p, q = _moving(t)
    valid = np.ones(t.size, dtype=bool)
    valid[10:30] = False
    _, period = FrequencyObserver(initial_period_s=0.5).update(t, p, q, valid)
    assert period[30] == pytest.approx(0.01)
    est = estimate_rate(PoseStream.from_arrays(t, p, q, SRC, valid))
    assert est.rate_hz == pytest.approx(100.0)
    assert len(est.gaps) == 1
    g = est.gaps[0]
    assert (g.start_s, g.end_s, g.missing) == (pytest.approx(0.09), pytest.approx(0.30), 20)


def test_time_gaps_and_jitter() -> None:
    rng = np.random.default_rng(3)
    t = np.arange(300, dtype=np.int64) * 10_000_000 + rng.integers(-500_000, 500_000, 300)
    t[200:] += 1_000_000_000  # one second without data
    p, q = _moving(t)
    est = estimate_rate(PoseStream.from_arrays(t, p, q, SRC), declared_rate_hz=100.0)
    assert est.declared_rate_hz == 100.0
    assert est.rate_hz == pytest.approx(100.0, rel=0.02)
    assert len(est.gaps) == 1 and est.gaps[0].missing == pytest.approx(100, abs=2)
    # uniform ±0.5 ms on each stamp: interval std = sqrt(2/12) ms ≈ 0.41 ms
    assert est.jitter_ms == pytest.approx(0.41, abs=0.06)


def test_changed_mask_treats_q_and_minus_q_as_equal() -> None:
    p = np.zeros((3, 3))
    q = np.array([[1.0, 0, 0, 0], [-1.0, 0, 0, 0], [0.0, 1, 0, 0]])
    assert changed_mask(p, q, np.ones(3, dtype=bool)).tolist() == [True, False, True]


def test_a_standing_robot_is_held_not_a_gap() -> None:
    # 50 Hz odometry; from 2 s to 4.2 s the robot stands: 111 messages bring 5 distinct poses.
    t = np.arange(400, dtype=np.int64) * 20_000_000
    p, q = _moving(t)
    window = (t >= 2_000_000_000) & (t < 4_220_000_000)
    idx = np.flatnonzero(window)
    assert idx.size == 111
    p[idx] = p[idx[0] + np.repeat(np.arange(5) * 22, 23)[: idx.size]]
    est = estimate_rate(PoseStream.from_arrays(t, p, q, SRC))
    assert est.gaps == ()
    assert est.message_rate_hz == pytest.approx(50.0)
    assert est.rate_hz == pytest.approx(50.0)
    assert len(est.holds) == 5
    assert est.held_samples == 111 - 5
    assert est.holds[0].start_s == pytest.approx(2.0)
    assert sum(h.samples for h in est.holds) == 106
    finding = hold_finding(est)
    assert finding is not None and finding.count == 5 and "the longest" in finding.message
    assert gap_finding(est) is None


def test_no_messages_is_a_gap_and_a_trailing_rest_is_held() -> None:
    t = np.arange(200, dtype=np.int64) * 10_000_000
    t[100:] += 500_000_000  # half a second without messages
    p, q = _moving(t)
    p[150:] = p[149]  # at rest from sample 149 to the end
    est = estimate_rate(PoseStream.from_arrays(t, p, q, SRC))
    assert [(g.start_s, g.end_s, g.missing) for g in est.gaps] == [
        (pytest.approx(0.99), pytest.approx(1.5), 50)
    ]
    assert [(h.start_s, h.end_s, h.samples) for h in est.holds] == [
        (pytest.approx(1.99), pytest.approx(2.49), 50)
    ]


def test_a_stream_that_never_moves_is_one_hold() -> None:
    t = np.arange(20, dtype=np.int64) * 10_000_000
    p, q = np.zeros((20, 3)), np.tile([1.0, 0.0, 0.0, 0.0], (20, 1))
    est = estimate_rate(PoseStream.from_arrays(t, p, q, SRC))
    assert est.rate_hz is None and est.message_rate_hz == pytest.approx(100.0)
    assert [(h.start_s, h.end_s, h.samples) for h in est.holds] == [(0.0, pytest.approx(0.19), 19)]


@pytest.mark.parametrize(
    ("clock", "words"),
    [
        ("header", "--time log"),
        ("mixed", "--time log"),
        ("log_zero_stamps", "header stamps are all zero"),
        ("log", "--time header"),
    ],
)
def test_a_burst_of_stamps_is_one_finding_that_names_the_clock(clock: str, words: str) -> None:
    # 150 messages within 5.9 ms of log time (a recorder flushing its buffer).
    t = np.arange(150, dtype=np.int64) * 39_600
    p, q = _moving(t)
    src = Source(path="x", format="ros1-bag", name="/odom", clock=clock)
    stream = PoseStream.from_arrays(t, p, q, src)
    est = estimate_rate(stream)
    assert est.rate_hz == pytest.approx(25252.5, rel=1e-3)
    findings = timing_findings(est, src)
    assert [f.code for f in findings] == ["implausible_rate"]
    assert "150 samples within 5.9 ms" in findings[0].message and words in findings[0].message


def test_plausible_rates_and_mirrorkit_outputs_give_no_rate_finding() -> None:
    t = np.arange(100, dtype=np.int64) * 1_000_000  # 1 kHz
    p, q = _moving(t)
    for fmt in ("mcap", "mirrorkit-csv"):
        src = Source(path="x", format=fmt, name="s", clock="header")
        assert rate_finding(estimate_rate(PoseStream.from_arrays(t, p, q, src)), src) is None
    t10k = np.arange(100, dtype=np.int64) * 100_000
    src = Source(path="x", format="mirrorkit-npz", name="s")
    assert rate_finding(estimate_rate(PoseStream.from_arrays(t10k, p, q, src)), src) is None


def _observer_loop(
    t: np.ndarray, p: np.ndarray, q: np.ndarray, valid: np.ndarray, window: int = 4
) -> np.ndarray:
    """The observer as the paper states it, one sample at a time (the slow obvious reference)."""
    changed = changed_mask(p, q, valid)
    intervals: list[int] = []
    last, broken, period_s = None, False, 0.01
    out = np.empty(t.size)
    for i in range(t.size):
        if not valid[i]:
            broken = True
        elif changed[i]:
            if last is not None and not broken:
                intervals = [*intervals, int(t[i]) - last][-window:]
                period_s = float(np.median(intervals)) * 1e-9
            last, broken = int(t[i]), False
        out[i] = period_s
    return out


@settings(max_examples=100, deadline=None)
@given(
    st.lists(st.integers(1, 30_000_000), min_size=1, max_size=120),
    st.lists(st.integers(0, 5), min_size=1, max_size=120),
    st.lists(st.integers(1, 50), min_size=1, max_size=6),
    st.integers(1, 6),
)
def test_observer_matches_the_sample_by_sample_loop(
    steps: list[int], kinds: list[int], cuts: list[int], window: int
) -> None:
    t = np.cumsum(steps).astype(np.int64)
    kind = np.resize(np.array(kinds), t.size)
    p, q = _moving(t)
    for i in np.flatnonzero(kind == 1)[1:]:
        p[i], q[i] = p[i - 1], q[i - 1]  # held samples
    valid = kind != 2
    obs = FrequencyObserver(window=window)
    parts, start = [], 0
    for c in [*np.cumsum(cuts), t.size]:
        end = min(int(c), t.size)
        if end > start:
            parts.append(obs.update(t[start:end], p[start:end], q[start:end], valid[start:end])[1])
            start = end
    np.testing.assert_array_equal(np.concatenate(parts), _observer_loop(t, p, q, valid, window))
