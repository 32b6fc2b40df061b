"""The cleaning stage: every repair is done and reported, nothing is dropped silently."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mirrorkit.core import quat
from mirrorkit.core.errors import InputError
from mirrorkit.core.stream import PoseStream, Source
from mirrorkit.prepare.clean import clean

SRC = Source(path="hand.csv", format="test", name="Hand")


def _stream(n: int = 50, seed: int = 0) -> PoseStream:
    rng = np.random.default_rng(seed)
    t = np.arange(n, dtype=np.int64) * 10_000_000
    p = np.cumsum(rng.normal(0, 0.001, (n, 3)), axis=0)
    q = quat.normalize(np.array([1.0, 0.0, 0.0, 0.0]) + np.cumsum(rng.normal(0, 0.01, (n, 4)), axis=0))
    return PoseStream.from_arrays(t, p, q, SRC)


def _codes(findings: tuple) -> dict[str, int]:
    return {f.code: f.count for f in findings}


def test_clean_stream_passes_through_without_findings() -> None:
    s = _stream()
    out, findings = clean(s)
    assert findings == ()
    np.testing.assert_array_equal(out.t_ns, s.t_ns)
    np.testing.assert_allclose(out.q, s.q, atol=1e-12)


def test_nan_and_zero_and_non_unit_quaternions_are_marked_invalid_and_reported() -> None:
    s = _stream()
    p, q = s.p.copy(), s.q.copy()
    p[3, 1] = np.nan
    q[7] = 0.0
    q[9] *= 3.0
    q[11] *= 1.01
    out, findings = clean(PoseStream.from_arrays(s.t_ns, p, q, SRC))
    codes = _codes(findings)
    assert codes == {"non_finite": 1, "zero_quaternion": 1, "non_unit_quaternion": 1, "renormalized": 1}
    assert list(np.flatnonzero(~out.valid)) == [3, 7, 9]
    np.testing.assert_allclose(np.linalg.norm(out.q, axis=1), 1.0, atol=1e-12)
    assert np.isfinite(out.p).all()


def test_out_of_order_samples_are_sorted_and_duplicates_keep_the_last() -> None:
    s = _stream(10)
    order = np.array([0, 1, 2, 5, 3, 4, 6, 7, 7, 8, 9])
    p = s.p[order].copy()
    p[8] += 0.5  # the second sample at stamp 7 carries another value: it is the one kept
    out, findings = clean(PoseStream.from_arrays(s.t_ns[order], p, s.q[order], SRC))
    assert _codes(findings) == {"out_of_order": 1, "duplicate_stamp": 1}
    np.testing.assert_array_equal(out.t_ns, s.t_ns)
    np.testing.assert_allclose(out.p[7], s.p[7] + 0.5)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.booleans(), min_size=2, max_size=40))
def test_sign_flips_are_made_continuous_and_counted(flips: list[bool]) -> None:
    s = _stream(len(flips))
    q = s.q.copy()
    q[np.array(flips)] *= -1.0
    out, findings = clean(PoseStream.from_arrays(s.t_ns, s.p, q, SRC))
    dots = np.einsum("ij,ij->i", out.q[:-1], out.q[1:])
    assert (dots > 0).all()
    # Same rotations as before: equal up to one global sign.
    assert np.allclose(np.abs(np.einsum("ij,ij->i", out.q, s.q)), 1.0)
    expected = int(np.count_nonzero(np.diff(np.array(flips, dtype=int)) != 0))
    assert _codes(findings).get("hemisphere_flip", 0) == expected


def test_reader_gaps_are_reported() -> None:
    s = _stream()
    valid = np.ones(len(s), dtype=bool)
    valid[10:15] = False
    _, findings = clean(PoseStream.from_arrays(s.t_ns, s.p, s.q, SRC, valid))
    assert _codes(findings) == {"invalid_samples": 5}
    assert findings[0].t_ns == s.t_ns[10]


def test_kilometre_workspace_is_an_error_with_a_units_hint() -> None:
    s = _stream()
    with pytest.raises(InputError, match=r"hand.csv:t = .* s: positions reach .* m .*millimetres"):
        clean(PoseStream.from_arrays(s.t_ns, s.p * 1e6, s.q, SRC))


def test_a_few_far_samples_are_called_corrupt_not_a_units_mistake() -> None:
    s = _stream()
    p = s.p.copy()
    p[7] = [9000.0, 0.0, 0.0]  # one sample 9 km away (9,000,000 mm in a millimetre file)
    with pytest.raises(
        InputError, match=r"positions reach 9000 m .* 1 of \d+ valid samples are that far"
    ) as err:
        clean(PoseStream.from_arrays(s.t_ns, p, s.q, SRC))
    assert "millimetres" not in str(err.value) and "corrupt" in str(err.value)


def test_no_valid_sample_and_no_sample_are_errors() -> None:
    s = _stream()
    with pytest.raises(InputError, match="no valid sample"):
        clean(PoseStream.from_arrays(s.t_ns, s.p, s.q, SRC, np.zeros(len(s), dtype=bool)))
    with pytest.raises(InputError, match="has no samples"):
        clean(s.take(slice(0, 0)))


def test_positions_only_keeps_samples_whose_orientation_is_unusable() -> None:
    s = _stream()
    q = s.q.copy()
    q[:] = 0.0  # all-zero quaternions, valid positions: a positions-only export
    q[3] = np.nan
    p = s.p.copy()
    p[7] = np.nan  # a position that is missing stays invalid
    zero = PoseStream.from_arrays(s.t_ns, p, q, SRC)
    with pytest.raises(InputError, match="no valid sample") as refused:
        clean(zero)
    assert "--orientation off" in refused.value.one_line()
    out, findings = clean(zero, orientation=False)
    assert _codes(findings) == {"orientation_unused": 49, "non_finite": 1}
    assert out.valid.sum() == 49 and not out.valid[7]
    np.testing.assert_array_equal(out.q, np.tile([1.0, 0.0, 0.0, 0.0], (50, 1)))
    np.testing.assert_array_equal(out.p[out.valid], p[np.arange(50) != 7])
    # Good orientations are not reported, and are replaced all the same (they are not used).
    out, findings = clean(s, orientation=False)
    assert findings == () and np.all(out.q == [1.0, 0.0, 0.0, 0.0])
    # Nothing to do with orientations: the usual hint.
    lost = PoseStream.from_arrays(s.t_ns, s.p, s.q, SRC, np.zeros(50, dtype=bool))
    with pytest.raises(InputError, match="check the selection"):
        clean(lost)


def _messy(seed: int) -> PoseStream:
    """Every repair at once: NaN, zero and non-unit quaternions, a non-finite position, reader gaps,
    samples out of order, a repeated stamp and sign flips."""
    s = _stream(400, seed)
    t, p, q, valid = s.t_ns.copy(), s.p.copy(), s.q.copy(), s.valid.copy()
    q[10], q[20], q[30] = np.nan, 0.0, q[30] * 1.5
    p[40, 1] = np.inf
    valid[50:55] = False
    t[60], t[61] = t[61], t[60]
    t[70] = t[69]
    q[100:200] *= -1.0
    return PoseStream(t, p, q, valid, SRC)


@pytest.mark.parametrize("orientation", [True, False])
def test_cleaning_in_place_gives_the_bits_of_cleaning_a_copy(orientation: bool) -> None:
    """``own=True`` repairs the reader's arrays instead of copies: the same stream and findings, and
    an input that is not writeable is copied, not written."""
    kept = _messy(1)
    copied, findings = clean(_messy(1), orientation=orientation)
    owned, findings_owned = clean(_messy(1), orientation=orientation, own=True)
    assert findings_owned == findings and len(findings) >= 5
    for name in ("t_ns", "p", "q", "valid"):
        assert getattr(owned, name).tobytes() == getattr(copied, name).tobytes(), name
    frozen = _messy(1)
    for a in (frozen.p, frozen.q):
        a.flags.writeable = False
    again, _ = clean(frozen, orientation=orientation, own=True)
    assert again.q.tobytes() == copied.q.tobytes()
    assert frozen.p.tobytes() == kept.p.tobytes() and frozen.q.tobytes() == kept.q.tobytes()


def test_the_hint_of_no_valid_sample_judges_the_positions_as_read_when_cleaning_in_place() -> None:
    s = _stream(5)
    p, q = np.full((5, 3), np.nan), np.zeros((5, 4))  # cleaning zeroes the NaN positions
    messages = []
    for own in (False, True):
        with pytest.raises(InputError) as exc:
            clean(PoseStream(s.t_ns, p.copy(), q.copy(), s.valid.copy(), SRC), own=own)
        messages.append(exc.value.one_line())
    assert messages[0] == messages[1] and "check the selection" in messages[0]
