"""Limit checks on hand-made signals: worst sample relative to its limit, counts, first violation."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from mirrorkit.verification import checks

T = np.arange(5, dtype=np.int64) * 1_000_000


def test_the_worst_sample_is_the_worst_relative_to_its_own_limit() -> None:
    values = np.array([[50.0, 5.0], [80.0, 11.0], [-86.0, 2.0], [10.0, -12.5], [0.0, 0.0]])
    c = checks.bound("joint_torque", "N*m", T, values, [87.0, 12.0], ["j1", "j2"])
    assert (c.passed, c.value, c.limit, c.joint, c.t_ns) == (False, 12.5, 12.0, "j2", T[3])
    assert c.violations == 1 and c.first_violation_t_ns == T[3]
    assert c.margin == pytest.approx(1 - 12.5 / 12.0)


def test_at_the_limit_passes_and_no_limit_is_informational() -> None:
    c = checks.bound("cartesian_linear_velocity", "m/s", T, [0.2, 1.0, 0.5, 1.0, 0.0], 1.0)
    assert c.passed and c.violations == 0 and c.value == 1.0 and c.t_ns == T[1]
    info = checks.bound("joint_jerk", "rad/s^3", T, np.ones((5, 2)) * [3.0, -7.0], None, ["a", "b"])
    assert info.passed and info.limit is None and info.value == 7.0 and info.joint == "b"


@pytest.mark.parametrize("size", [1, 2, 3, 7, 997])
def test_every_check_fed_in_chunks_equals_one_piece(size: int) -> None:
    """Worst value, its time and joint (the first of ties), violations and the first violation:
    the same whatever the chunks, ties across chunk boundaries included."""
    rng = np.random.default_rng(size)
    m = 3000
    t = np.arange(m, dtype=np.int64) * 1_000_000
    x = np.round(rng.uniform(-3.0, 3.0, (m, 3)), 1)  # rounded: many exact ties
    q = np.round(rng.uniform(-1.0, 1.0, (m, 3)), 2)
    mm, deg = np.round(rng.uniform(0, 2, m), 1), np.round(rng.uniform(0, 2, m), 1)
    names = ["a", "b", "c"]
    lim = np.array([2.0, 2.9, 3.0])

    def chunks() -> list[slice]:
        return [slice(a, a + size) for a in range(0, m, size)]

    b = checks.Bound("x", "u", lim, names)
    b_info = checks.Bound("x", "u", None, names)
    r = checks.JointRange(np.full(3, -1.0), np.full(3, 1.0), 0.05, names)
    pe = checks.PoseError("p", 1.0, 1.5)
    d = checks.Derivative()
    ds = []
    for sl in chunks():
        b.add(t[sl], x[sl])
        b_info.add(t[sl], x[sl])
        r.add(t[sl], q[sl])
        pe.add(t[sl], mm[sl], deg[sl])
        ds.append(d(t[sl], x[sl]))
    assert b.result() == checks.bound("x", "u", t, x, lim, names)
    assert b_info.result() == checks.bound("x", "u", t, x, None, names)
    assert r.result() == checks.joint_range(t, q, np.full(3, -1.0), np.full(3, 1.0), 0.05, names)
    assert pe.result(lag_s=0.5) == checks.pose_error("p", t, mm, deg, 1.0, 1.5, lag_s=0.5)
    np.testing.assert_array_equal(np.concatenate(ds), checks.derivative(t, x))


def test_joint_range_reports_the_closest_approach() -> None:
    q = np.array([[0.0, 1.0], [0.5, 1.95], [-0.9, 1.0], [0.0, 0.0], [0.0, 0.0]])
    c = checks.joint_range(T, q, np.array([-1.0, -2.0]), np.array([1.0, 2.0]), 0.1, ["a", "b"])
    assert c.joint == "b" and c.value == pytest.approx(0.05) and c.kind == "min"
    assert not c.passed and c.violations == 1 and c.details == {"q_rad": 1.95, "side": "upper"}


def test_pose_error_fails_on_either_part() -> None:
    c = checks.pose_error(
        "ik_residual", T, np.array([0.1, 0.2, 0.3, 0.0, 0.0]), np.array([0.0, 0, 0, 2.0, 0]), 1.0, 1.0
    )
    assert not c.passed and c.violations == 1 and c.t_ns == T[3] and c.details["value_deg"] == 2.0


def test_singularity_warns_between_thresholds() -> None:
    c = checks.singularity(T, np.array([3.0, 18.0, 5.0, 4.0, 4.0]))
    assert c.passed and c.warn and c.limit == checks.SINGULARITY_FAIL
    # Past the failing level it fails, and is not a warning as well ("FAIL (warn)").
    failing = checks.singularity(T, np.array([3.0, 18.0, 50.0, 4.0, 4.0]))
    assert not failing.passed and not failing.warn and "warn" not in failing.to_json()


@pytest.mark.parametrize("seed", range(5))
def test_a_passing_check_never_reports_a_negative_margin(seed: int) -> None:
    """A value past its limit by less than the comparison's tolerance (a joint held at its limit,
    rounding) passes, and its margin is 0, not -1.5e-10; a value past the tolerance fails with the
    margin it has. Randomised limits, the margins recomputed here."""
    rng = np.random.default_rng(seed)
    limit = float(rng.uniform(0.1, 100.0))
    over = float(rng.uniform(0.01, 0.9)) * checks.REL_TOL  # within the tolerance
    values = rng.uniform(0, limit, 5)
    values[int(rng.integers(5))] = limit * (1.0 + over)
    held = checks.bound("joint_velocity", "rad/s", T, values, limit)
    assert held.passed and held.value > limit
    assert held.margin == 0.0 and held.to_json()["margin"] == 0.0
    values[0] = limit * (1.0 + 1e3 * checks.REL_TOL)
    beyond = checks.bound("joint_velocity", "rad/s", T, values, limit)
    assert not beyond.passed and beyond.margin == pytest.approx(-1e3 * checks.REL_TOL, rel=1e-3)


def test_derivative_is_a_backward_difference() -> None:
    x = np.array([[0.0], [1.0], [3.0], [6.0], [10.0]])
    np.testing.assert_allclose(checks.derivative(T, x)[:, 0], [0.0, 1000.0, 2000.0, 3000.0, 4000.0])


@settings(max_examples=100, deadline=None)
@given(arrays(np.float64, (5, 3), elements=st.floats(-10, 10)), st.floats(0.5, 8.0))
def test_bound_agrees_with_the_obvious_count(values: np.ndarray, limit: float) -> None:
    c = checks.bound("x", "u", T, values, limit, ["a", "b", "c"])
    beyond = (np.abs(values) > limit * (1 + checks.REL_TOL)).any(axis=1)
    assert c.violations == int(beyond.sum()) and c.passed == (not beyond.any())
    assert c.value == np.abs(values).max()


def test_the_markdown_margin_of_a_passing_check_at_its_limit_is_zero() -> None:
    from mirrorkit.reporting.report import margin_text

    held = checks.bound("joint_velocity", "rad/s", T, [1.0, 2.0 * (1 + 5e-10), 0.0, 0.0, 0.0], 2.0)
    assert held.passed and margin_text(held.to_json()) == "0.0 %"
    beyond = checks.bound("joint_velocity", "rad/s", T, [1.0, 3.0, 0.0, 0.0, 0.0], 2.0)
    assert margin_text(beyond.to_json()) == "1.5× the limit"


def _at_limit_slow(t: np.ndarray, held: np.ndarray, names: list[str], join_s: float) -> dict:
    """The obvious AtLimit: walk the held samples one by one."""
    rows = [k for k in range(t.size) if held[k].any()]
    stretches: list[list] = []
    for k in rows:
        if stretches and t[k] - stretches[-1][1] <= round(join_s * 1e9):
            stretches[-1][1] = t[k]
            stretches[-1][2] = stretches[-1][2] + held[k]
        else:
            stretches.append([t[k], t[k], held[k].astype(int)])
    longest = sorted(stretches, key=lambda s: (s[0] - s[1], s[0]))[: checks.AtLimit.SHOWN]
    return {
        "share": 100.0 * len(rows) / t.size,
        "samples": len(rows),
        "stretches": len(stretches),
        "intervals": [
            (
                round(a * 1e-9, 6),
                round(b * 1e-9, 6),
                [names[j] for j in np.argsort(-c, kind="stable") if c[j]],
            )
            for a, b, c in sorted(longest, key=lambda s: s[0])
        ],
    }


@pytest.mark.parametrize("size", [1, 37, 1000, 5000])
def test_at_limit_share_and_stretches_in_any_chunks(size: int) -> None:
    """Where the motion ran at a limit: the share of the samples and the longest stretches, the
    same whatever the chunks, as the obvious walk over the samples finds them."""
    rng = np.random.default_rng(size)
    m, names = 5000, ["a", "b", "c"]
    t = np.arange(m, dtype=np.int64) * 1_000_000
    # Bursts of holding of random lengths, on random joints, with gaps around the join distance.
    held = np.zeros((m, 3), dtype=bool)
    k = 0
    while k < m:
        k += int(rng.integers(20, 120))
        n = int(rng.integers(1, 90))
        held[k : k + n, int(rng.integers(0, 3))] = True
        k += n
    at = checks.AtLimit(names)
    for a in range(0, m, size):
        at.add(t[a : a + size], held[a : a + size])
    got = at.result(0)
    want = _at_limit_slow(t, held, names, checks.AtLimit.JOIN_S)
    assert got["samples"] == want["samples"] and got["stretches"] == want["stretches"]
    assert got["share"] == pytest.approx(want["share"], rel=1e-9)
    assert [(i["start_s"], i["end_s"], i["joints"]) for i in got["intervals"]] == want["intervals"]


def test_a_limit_held_by_the_motion_says_so_unless_it_failed() -> None:
    at = checks.AtLimit(["j1", "j2"])
    at.add(T, np.array([[False, False], [False, True], [False, True], [False, False], [False, False]]))
    ok = checks.bound("joint_velocity", "rad/s", T, np.ones((5, 2)) * [0.5, 2.17], [2.0, 2.175], ["j1", "j2"])
    held = checks.held_by_motion(ok, at, 0)
    assert held.held_by_motion and held.to_json()["held_by_motion"] is True
    assert held.details is not None and held.details["at_limit"]["share"] == pytest.approx(40.0)
    assert held.details["at_limit"]["intervals"] == [{"start_s": 0.001, "end_s": 0.002, "joints": ["j2"]}]
    # A failure of a limit the motion enforces is a bug to be seen, not explained away.
    bad = checks.bound("joint_velocity", "rad/s", T, np.ones((5, 2)) * 3.0, [2.0, 2.175], ["j1", "j2"])
    assert checks.held_by_motion(bad, at, 0) == bad
    assert "held_by_motion" not in bad.to_json()
