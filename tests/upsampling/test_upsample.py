"""The up-sampler: parameters, the reference check, chunking, the paper's comparison, input rates,
gaps, outliers, acceleration limits, the tail, statistics and the lazy numba import.

Random-input properties (sign flips, time shifts, the bound over many logs) are in
``test_upsample_properties.py``; the 10,000-log soak and the benchmark in ``tests/bench``.
"""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest
from conftest import realdata
from reference_upsample import (
    JUMP,
    REJECTED,
    SOURCE,
    TARGET,
    assert_guarantees,
    paper_signal,
    random_log,
    reference_upsample,
)
from scipy.signal import find_peaks
from scipy.spatial.transform import Rotation, Slerp

from mirrorkit.core import quat
from mirrorkit.core.errors import ConfigError, InputError
from mirrorkit.core.stream import PoseStream, Selection
from mirrorkit.io import read_log
from mirrorkit.prepare.clean import clean
from mirrorkit.upsampling import delay, statistics, trajectory
from mirrorkit.upsampling import upsampler as up
from mirrorkit.upsampling.params import UpsampleParams
from mirrorkit.upsampling.trajectory import Trajectory
from mirrorkit.upsampling.upsampler import Upsampler, upsample

FIELDS = ("t_ns", "p", "q", "v", "w", "p_slerp", "q_slerp")


def stream(t_ns: object, p: object, q: object, valid: object = None) -> PoseStream:
    return PoseStream.from_arrays(t_ns, p, q, SOURCE, valid=valid)


def run(s: PoseStream, params: UpsampleParams, *, keep: bool = False) -> Trajectory:
    ups = Upsampler(params, keep_stage1=keep)
    return Trajectory.concatenate([ups.feed(s), ups.finish()])


def random_params(rng: np.random.Generator) -> UpsampleParams:
    kw: dict[str, object] = {
        "method": str(rng.choice(["filtered-slerp", "filtered-slerp", "slerp", "filter"])),
        "omega_max_rad_s": float(rng.choice([0.5, 2.0, 5.0])),
        "v_max_m_s": float(rng.choice([0.2, 1.0, 3.0])),
        "sync": bool(rng.random() < 0.7),
        "outlier_speed_m_s": float(rng.choice([10.0, 2.0])),
        "outlier_rate_rad_s": float(rng.choice([50.0, 5.0])),
    }
    if rng.random() < 0.4:
        kw["alpha_max_rad_s2"] = float(rng.choice([2.0, 25.0]))
        kw["a_max_m_s2"] = float(rng.choice([1.0, 13.0]))
    if rng.random() < 0.3:
        kw.update(K=100.0, D=25.0)  # over-damped
    if rng.random() < 0.2:
        kw["rate_hz"] = 500
    return UpsampleParams(**kw)  # type: ignore[arg-type]


# --- Parameters --------------------------------------------------------------------------------


def test_defaults_are_critically_damped() -> None:
    par = UpsampleParams()
    assert pytest.approx(math.sqrt(4 * par.K * par.tau), rel=1e-15) == par.D
    a_fast, a_slow = par.poles
    assert a_fast == pytest.approx(20.0) and a_slow == pytest.approx(20.0)
    assert par.period_ns == 1_000_000


@pytest.mark.parametrize(
    "kwargs",
    [
        {"omega_max_rad_s": 0.0},
        {"omega_max_rad_s": -1.0},
        {"omega_max_rad_s": math.nan},
        {"omega_max_rad_s": math.inf},
        {"v_max_m_s": math.nan},
        {"v_max_m_s": "1"},
        {"alpha_max_rad_s2": 0.0},
        {"a_max_m_s2": math.inf},
        {"rate_hz": 999},
        {"rate_hz": 0},
        {"rate_hz": 1000.0},
        {"rate_hz": True},
        {"method": "spline"},
        {"sync": "yes"},
        {"D": 39.0},
        {"K": 401.0},
        {"tau": 0.0},
        {"outlier_speed_m_s": math.nan},
        {"initial_period_s": -0.01},
        {"rate_hz": 10, "omega_max_rad_s": 16.0},
    ],
)
def test_invalid_parameters_raise_config_error(kwargs: dict[str, object]) -> None:
    """Every way in checks them: the config's keys (one home, config.KEYS), then what spans keys."""
    from mirrorkit.config import load_upsample

    with pytest.raises(ConfigError) as info:
        load_upsample(None, kwargs)
    named = info.value.where or info.value.what  # the key given, or D for the filter's bound on K, tau
    assert any(key in named for key in (*kwargs, "D")), info.value


def test_damping_below_critical_names_the_bound() -> None:
    with pytest.raises(ConfigError, match=r"below √\(4·K·τ\) = 40"):
        UpsampleParams(D=39.9)


def test_outlier_gating_can_be_switched_off_and_profiles() -> None:
    assert UpsampleParams(outlier_speed_m_s=math.inf).outlier_speed_m_s == math.inf
    franka = UpsampleParams.from_profile("franka", rate_hz=500)
    assert (franka.v_max_m_s, franka.a_max_m_s2) == (1.7, 13.0)
    assert (franka.omega_max_rad_s, franka.alpha_max_rad_s2) == (2.5, 25.0)
    assert franka.rate_hz == 500
    with pytest.raises(ConfigError, match="known profiles: franka"):
        UpsampleParams.from_profile("ur5")


# --- Against the reference, and in chunks ----------------------------------------------------


@pytest.mark.slow
def test_kernel_matches_the_reference_on_random_logs() -> None:
    rng = np.random.default_rng(2024)
    checked = 0
    while checked < 24:
        s = random_log(rng)
        if not s.valid.any():
            continue
        par = random_params(rng)
        ref = reference_upsample(s, par)
        got = upsample(s, par, keep_stage1=True)
        tr, ra = got.trajectory, ref.arrays()
        assert np.array_equal(tr.t_ns, ra["t_ns"])
        dt = par.period_ns * 1e-9
        for name in ("p", "q", "p_slerp", "q_slerp"):
            assert np.max(np.abs(getattr(tr, name) - ra[name]), initial=0.0) <= 1e-12, name
        # Velocities are pose differences over dt: compare the step per tick.
        for name in ("v", "w"):
            assert np.max(np.abs(getattr(tr, name) - ra[name]), initial=0.0) * dt <= 1e-12, name
        assert got.stats.guard_clamps == ref.guard_clamps
        assert got.stats.guard_max_excess == pytest.approx(ref.guard_max_excess, rel=1e-6, abs=1e-12)
        # A step exactly at A·dt may count on one side of the comparison and not the other.
        assert abs(got.stats.accel_limited_ticks - ref.accel_limited) <= 2
        assert got.stats.settled == ref.settled
        checked += 1


def test_chunks_of_any_size_give_bit_identical_output() -> None:
    rng = np.random.default_rng(99)
    for trial in range(20):
        s = random_log(rng, n=int(rng.integers(5, 60)))
        par = random_params(rng)
        whole = run(s, par, keep=True)
        ups = Upsampler(par, keep_stage1=True)
        parts, i = [], 0
        while i < len(s):
            j = i + int(rng.integers(1, 9 if trial % 2 else 3))
            parts.append(ups.feed(s.take(slice(i, j))))
            i = j
        parts.append(ups.finish())
        chunked = Trajectory.concatenate(parts)
        for name in FIELDS:
            assert np.array_equal(getattr(chunked, name), getattr(whole, name)), name


# --- The paper -----------------------------------------------------------------------------


@pytest.mark.parametrize("rate_hz", [25.0, 30.0])
def test_slerp_with_T_q_equal_T_s_is_scipy_slerp_one_sample_late(rate_hz: float) -> None:
    s = paper_signal(rate_hz, 2.0, scale=0.5)
    t_s = (s.t_ns[1] - s.t_ns[0]) * 1e-9
    par = UpsampleParams(
        method="slerp", omega_max_rad_s=100.0, v_max_m_s=100.0, initial_period_s=t_s, outlier_rate_rad_s=1e3
    )
    tr = upsample(s, par).trajectory
    slerp = Slerp(s.t_ns * 1e-9, Rotation.from_quat(quat.to_xyzw(s.q)))
    t = tr.t_ns * 1e-9
    inside = (t >= s.t_ns[1] * 1e-9) & (t - t_s <= s.t_ns[-1] * 1e-9)
    expected = quat.from_xyzw(slerp(t[inside] - t_s).as_quat())
    assert inside.sum() > 1500
    # 30 Hz stamps are rounded to whole ns: intervals differ from T_s by 1 ns (≈ 2e-9 rad).
    assert np.max(quat.rotation_angle(tr.q[inside], expected)) < 1e-8


def speed_peaks(traj: Trajectory) -> int:
    return len(find_peaks(np.linalg.norm(traj.w, axis=1), prominence=0.05)[0])


def test_paper_comparison_figs_3_to_5() -> None:
    """At 25 Hz (Section III): ``filter`` exceeds ω_max and its speed rises and falls with every
    sample; ``slerp`` stays under ω_max but its velocity jumps at every target; ``filtered-slerp``
    does neither."""
    s = paper_signal(25.0, 4.0)
    out = {m: upsample(s, UpsampleParams(method=m)) for m in ("filter", "slerp", "filtered-slerp")}
    w_max = UpsampleParams().omega_max_rad_s
    targets = out["slerp"].stats.targets
    assert targets == len(s)

    filt = out["filter"]
    assert filt.stats.max_omega_rad_s > 1.5 * w_max
    assert speed_peaks(filt.trajectory) > 0.5 * targets
    assert any(f.code == "limits_not_enforced" for f in filt.findings)

    slerp = out["slerp"]
    assert slerp.stats.max_omega_rad_s <= w_max * (1 + 1e-9)
    jumps = np.linalg.norm(np.diff(slerp.trajectory.w, axis=0), axis=1) > 0.05  # rad/s within 1 ms
    assert jumps.sum() > 0.9 * targets

    fs = out["filtered-slerp"]
    assert fs.stats.max_omega_rad_s <= w_max * (1 + 1e-9)
    assert fs.stats.max_alpha_rad_s2 < 50.0  # no jumps: < 0.05 rad/s per tick
    assert speed_peaks(fs.trajectory) < 0.1 * targets
    assert fs.stats.guard_clamps == 0
    for result in out.values():
        assert_guarantees(result.trajectory, UpsampleParams(method="filter"))


# --- Input rates, held values, gaps, outliers -----------------------------------------------


def test_held_values_are_the_rate_of_their_data() -> None:
    """A 1 kHz log that repeats 30 Hz data is a 30 Hz signal: the same output as the log of just
    the samples where the data changes."""
    data = paper_signal(30.0, 2.0, scale=0.5)
    t_fast = np.arange(data.t_ns[0], data.t_ns[-1] + 1, 1_000_000, dtype=np.int64)
    source = np.searchsorted(data.t_ns, t_fast, side="right") - 1
    fast = stream(t_fast, data.p[source], data.q[source])
    slow = fast.take(np.flatnonzero(np.diff(source, prepend=-1)))
    par = UpsampleParams(initial_period_s=0.001)
    a, b = upsample(slow, par), upsample(fast, par)
    assert b.stats.input_rate_hz == pytest.approx(30.0, rel=0.02)
    assert b.stats.samples_in == len(fast) and b.stats.targets == len(slow)
    n = len(a.trajectory)
    for name in ("t_ns", "p", "q", "v", "w"):
        assert np.array_equal(getattr(b.trajectory, name)[:n], getattr(a.trajectory, name))


@pytest.mark.parametrize("rate_hz", [10.0, 100.0])
def test_low_and_high_input_rates(rate_hz: float) -> None:
    s = paper_signal(rate_hz, 4.0, scale=0.2)
    par = UpsampleParams()
    res = upsample(s, par)
    assert_guarantees(res.trajectory, par)
    assert res.stats.input_rate_hz == pytest.approx(rate_hz)
    # One sample of stage 1 plus the filter's D/K; the sinusoid is not quite a ramp.
    assert res.stats.delay_s == pytest.approx(1.0 / rate_hz + par.D / par.K, abs=0.015)
    assert res.stats.settled and res.stats.guard_clamps == 0
    assert res.trajectory.t_ns[-1] > s.t_ns[-1]


def test_delay_of_slerp_is_one_sample() -> None:
    s = paper_signal(25.0, 4.0, scale=0.2)
    res = upsample(s, UpsampleParams(method="slerp"))
    assert res.stats.delay_s == pytest.approx(0.04, abs=0.002)


@pytest.mark.parametrize("kind", ["invalid", "silence"])
def test_gap_comes_to_rest_on_the_last_target_and_resumes_smoothly(kind: str) -> None:
    s = paper_signal(30.0, 4.0, scale=0.6)
    t = s.t_ns * 1e-9
    in_gap = (t >= 1.0) & (t < 2.5)
    s = s.take(~in_gap) if kind == "silence" else stream(s.t_ns, s.p, s.q, valid=~in_gap)
    par = UpsampleParams()
    tr = upsample(s, par).trajectory
    assert_guarantees(tr, par)
    last = np.flatnonzero(t < 1.0)[-1]
    tt = (tr.t_ns - tr.t_ns[0]) * 1e-9
    resting = (tt > 2.0) & (tt < 2.5)
    assert np.max(np.linalg.norm(tr.w[resting], axis=1)) < 1e-3
    assert np.max(np.linalg.norm(tr.v[resting], axis=1)) < 1e-3
    assert np.max(quat.rotation_angle(tr.q[resting], paper_signal(30.0, 4.0, 0.6).q[last])) < 1e-3
    # Smooth: no velocity jumps when stopping or resuming.
    assert np.max(np.linalg.norm(np.diff(tr.w, axis=0), axis=1)) / 1e-3 < 50.0
    assert np.max(np.linalg.norm(tr.w[tt > 2.6], axis=1)) > 0.5  # moving again


def test_a_teleport_outlier_is_rejected_with_a_finding() -> None:
    smooth = paper_signal(30.0, 2.0, scale=0.3)
    p, q = smooth.p.copy(), smooth.q.copy()
    p[30] += [3.0, 0.0, 0.0]
    q[30] = quat.multiply(quat.from_rotvec([0.0, 2.5, 0.0]), q[30])
    res = upsample(stream(smooth.t_ns, p, q), UpsampleParams())
    base = upsample(smooth, UpsampleParams())
    (finding,) = [f for f in res.findings if f.code == "outlier"]
    assert finding.t_ns == smooth.t_ns[30] and finding.details == {"index": 30}
    assert res.stats.outliers_rejected == 1
    # Never followed: the output stays within a few cm of the output without the outlier.
    n = min(len(res.trajectory), len(base.trajectory))
    assert np.max(np.linalg.norm(res.trajectory.p[:n] - base.trajectory.p[:n], axis=1)) < 0.05
    assert np.max(quat.rotation_angle(res.trajectory.q[:n], base.trajectory.q[:n])) < 0.1


def test_outlier_in_a_held_1khz_log_and_a_jump_that_stays() -> None:
    t = np.arange(600, dtype=np.int64) * 1_000_000
    data = np.arange(600) // 33  # 30 Hz data held at 1 kHz
    p = np.column_stack([0.01 * data, 0 * data, 0 * data]).astype(float)
    q = np.tile([1.0, 0.0, 0.0, 0.0], (600, 1))
    p[data == 5] += [2.0, 0.0, 0.0]  # one 30 Hz sample, held for 33 ms
    res = upsample(stream(t, p, q), UpsampleParams(initial_period_s=0.033))
    assert [f.code for f in res.findings] == ["outlier"]  # the rejected sample is not the input's speed
    assert np.max(res.trajectory.p[:, 0]) < 0.2
    # A jump that stays (two samples agree) is followed, within the limits.
    p2 = np.column_stack([0.01 * data + 2.0 * (data >= 5), 0 * data, 0 * data]).astype(float)
    par = UpsampleParams(initial_period_s=0.033)
    res2 = upsample(stream(t, p2, q), par)
    assert [f.code for f in res2.findings] == ["input_above_v_max", "outlier", "jump_followed"]
    assert res2.trajectory.p[-1, 0] == pytest.approx(p2[-1, 0], abs=1e-6)
    assert_guarantees(res2.trajectory, par)


def test_status_of_inputs_in_the_reference() -> None:
    t = np.arange(6, dtype=np.int64) * 10_000_000
    p = np.zeros((6, 3))
    p[2] = [5.0, 0.0, 0.0]
    status = reference_upsample(stream(t, p, np.tile([1.0, 0, 0, 0], (6, 1))), UpsampleParams()).status
    assert status[:4] == [TARGET, 0, REJECTED, TARGET] and JUMP not in status


@pytest.mark.parametrize(
    ("name", "topic"), [("ROS_example.bag", "groundtruth"), ("nav2_turtlebot.mcap", "/odom")]
)
def test_real_recordings(name: str, topic: str) -> None:
    """Real timing from other people's tools: an irregular ~17 Hz bag (15 min) and 28 Hz odometry."""
    s, _ = clean(read_log(realdata(name), Selection(topic=topic)).stream)
    par = UpsampleParams.from_profile("franka")
    res = upsample(s, par)
    assert_guarantees(res.trajectory, par)
    assert res.stats.settled and res.stats.guard_clamps == 0
    assert 10.0 < res.stats.input_rate_hz < 40.0


# --- Acceleration limits, sync, the tail -----------------------------------------------------


def test_franka_limits_hold_together_on_fast_random_motion() -> None:
    rng = np.random.default_rng(5)
    par = UpsampleParams.from_profile("franka")
    dt = par.period_ns * 1e-9
    for _ in range(6):
        s = random_log(rng, rate_hz=30.0, n=60, step_rad=0.3, step_m=0.1, invalid=0.05)
        res = upsample(s, par)
        assert_guarantees(res.trajectory, par)
        # Bonus of limiting the first stage's step: jerk ≤ 2·g2·A/dt (docs/algorithm.md).
        g2 = par.gains[1]
        jerk = np.linalg.norm(np.diff(res.trajectory.w, n=2, axis=0), axis=1) / dt**2
        assert np.max(jerk) <= 2 * g2 * par.alpha_max_rad_s2 / dt * (1 + 1e-6)
        assert res.stats.settled


def test_acceleration_limited_stop_hardly_overshoots() -> None:
    """A fast turn that stops dead, with limits far below what the filter would use: braking."""
    t = np.arange(40, dtype=np.int64) * 33_333_333
    angle = np.minimum(np.arange(40), 12) * 0.2
    q = quat.from_rotvec(np.column_stack([0 * angle, 0 * angle, angle]))
    p = np.column_stack([angle / 2, 0 * angle, 0 * angle])
    for alpha, a_max in [(25.0, 13.0), (5.0, 3.0), (1.0, 0.5)]:
        par = UpsampleParams(omega_max_rad_s=2.5, v_max_m_s=1.7, alpha_max_rad_s2=alpha, a_max_m_s2=a_max)
        res = upsample(stream(t, p, q), par)
        assert_guarantees(res.trajectory, par)
        turned = 2 * np.arctan2(res.trajectory.q[:, 3], res.trajectory.q[:, 0])
        assert np.max(turned) - angle[-1] < 0.01
        assert np.max(res.trajectory.p[:, 0]) - p[-1, 0] < 0.005
        assert res.stats.settled


def step_log(angle: float, dist: float) -> PoseStream:
    t = np.array([0, 10_000_000, 2_000_000_000], dtype=np.int64)
    q = quat.from_rotvec([[0.0, 0.0, 0.0], [0.0, 0.0, angle], [0.0, 0.0, angle]])
    p = [[0.0, 0.0, 0.0], [dist, 0.0, 0.0], [dist, 0.0, 0.0]]
    return stream(t, p, q)


@pytest.mark.parametrize("sync", [True, False])
def test_sync_makes_position_and_orientation_arrive_together(sync: bool) -> None:
    par = UpsampleParams(sync=sync, outlier_speed_m_s=math.inf, outlier_rate_rad_s=math.inf)
    tr = upsample(step_log(1.0, 0.1), par, keep_stage1=True).trajectory
    assert tr.p_slerp is not None and tr.q_slerp is not None
    q_end = quat.rotation_angle(tr.q_slerp, tr.q_slerp[-1]) == 0.0
    p_end = np.all(tr.p_slerp == tr.p_slerp[-1], axis=1)
    arrive_q, arrive_p = np.argmax(q_end), np.argmax(p_end)
    assert arrive_q == pytest.approx(10 + 500, abs=1)  # 1 rad at 2 rad/s after the target at 10 ms
    assert arrive_p == (arrive_q if sync else pytest.approx(10 + 100, abs=1))  # 0.1 m at 1 m/s


def test_tail_rests_on_the_last_target_or_says_so(monkeypatch: pytest.MonkeyPatch) -> None:
    s = step_log(2.0, 0.5).take(slice(0, 2))
    par = UpsampleParams(outlier_speed_m_s=math.inf, outlier_rate_rad_s=math.inf)
    res = upsample(s, par)
    tr = res.trajectory
    assert res.stats.settled and not [f for f in res.findings if f.code == "tail_not_settled"]
    assert quat.rotation_angle(tr.q[-1], s.q[-1]) <= up.SETTLE_EPS
    assert np.linalg.norm(tr.p[-1] - s.p[-1]) <= up.SETTLE_EPS
    assert np.linalg.norm(tr.w[-1]) <= up.SETTLE_EPS and np.linalg.norm(tr.v[-1]) <= up.SETTLE_EPS
    assert np.linalg.norm(tr.w[-2]) > up.SETTLE_EPS or quat.rotation_angle(tr.q[-2], s.q[-1]) > up.SETTLE_EPS
    monkeypatch.setattr(up, "TAIL_TIME_CONSTANTS", 1.0)
    short = upsample(s, par)
    assert not short.stats.settled
    assert [f.code for f in short.findings if f.code == "tail_not_settled"] == ["tail_not_settled"]


# --- Findings, errors, edges ---------------------------------------------------------------


def test_limits_a_method_does_not_enforce_are_reported() -> None:
    s = paper_signal(25.0, 0.5)
    slerp = upsample(s, UpsampleParams.from_profile("franka", method="slerp"))
    assert [f.code for f in slerp.findings if f.code == "limits_not_enforced"] == ["limits_not_enforced"]
    assert not [
        f for f in upsample(s, UpsampleParams(method="slerp")).findings if f.code == "limits_not_enforced"
    ]


def test_no_valid_sample_and_empty_chunks() -> None:
    t = np.arange(3, dtype=np.int64)
    q = np.tile([1.0, 0.0, 0.0, 0.0], (3, 1))
    none_valid = stream(t, np.zeros((3, 3)), q, valid=[False, False, False])
    with pytest.raises(InputError, match="no valid sample"):
        upsample(none_valid)
    ups = Upsampler()
    assert len(ups.feed(none_valid)) == 0
    assert len(ups.feed(none_valid.take(slice(0, 0)))) == 0
    first = ups.feed(stream(t + 10, np.zeros((3, 3)), q, valid=[False, True, True]))
    assert first.t_ns.tolist() == [11]  # the grid starts at the first valid sample
    assert ups.finish().t_ns.tolist() == [11 + 1_000_000]  # at rest: the tail is one resting sample
    assert len(Upsampler().finish()) == 0


def test_times_must_increase_across_chunks() -> None:
    s = paper_signal(25.0, 1.0)
    ups = Upsampler()
    ups.feed(s.take(slice(0, 10)))
    with pytest.raises(InputError, match="not strictly increasing"):
        ups.feed(s.take(slice(5, 15)))
    ups.finish()
    with pytest.raises(RuntimeError):
        ups.feed(s)


def test_stats_report_what_the_issue_asks() -> None:
    res = upsample(paper_signal(25.0, 2.0, scale=0.3), UpsampleParams.from_profile("franka"))
    for key in (
        "input_rate_hz",
        "samples_in",
        "samples_out",
        "max_omega_rad_s",
        "max_v_m_s",
        "max_alpha_rad_s2",
        "max_a_m_s2",
        "delay_s",
        "guard_clamps",
        "outliers_rejected",
    ):
        assert key in res.stats.to_json()
    assert res.stats.samples_out == len(res.trajectory)
    assert 0.0 < res.stats.delay_s < 0.5


def test_trajectory_checks_shapes_and_concatenates() -> None:
    with pytest.raises(ValueError, match="q must have shape"):
        z3 = np.zeros((2, 3))
        Trajectory(np.zeros(2, np.int64), z3, z3, z3, z3)
    assert len(Trajectory.concatenate([])) == 0


def test_import_does_not_load_numba_until_first_use() -> None:
    """Importing the up-sampler loads no numba; the first Upsampler does (its kernel)."""
    code = (
        "import sys, mirrorkit.upsampling.upsampler as u; assert 'numba' not in sys.modules; "
        "u.Upsampler(); assert 'numba' in sys.modules"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


# --- What the input asks of the limits (issue 12) -----------------------------------------------


def _line(speed_m_s: float, seconds: float, rate_hz: int = 50) -> PoseStream:
    t = np.arange(int(seconds * rate_hz), dtype=np.int64) * (1_000_000_000 // rate_hz)
    x = speed_m_s * t * 1e-9
    return stream(t, np.column_stack([x, 0 * x, 0 * x]), np.tile([1.0, 0.0, 0.0, 0.0], (t.size, 1)))


def test_among_is_isin_for_increasing_times() -> None:
    rng = np.random.default_rng(5)
    for n in (0, 1, 2, 50, 5000):
        t = np.cumsum(rng.integers(1, 9, n)).astype(np.int64)
        for times in (t[rng.random(n) < 0.6], rng.integers(-5, 9 * n + 5, n), t[:0], t[-1:] + 1 if n else t):
            assert np.array_equal(trajectory.among(t, times), np.isin(t, times))


@pytest.mark.parametrize("seed", range(6))
def test_delay_search_takes_the_whole_input_s_numbers_without_copying_it(seed: int) -> None:
    """The delay search keeps no copy of the input's poses: its mean squared speeds (blocks) and
    its reference (interpolated among the samples either side of each time) are those of the
    obvious whole-array computation, bit for bit (the reference up to the sign of a quaternion,
    which the costs square away). Logs longer than a block, with sign flips and invalid samples."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(3, 3 * statistics.SPEED_BLOCK))
    t = np.cumsum(rng.integers(5_000_000, 15_000_000, n))
    p = np.cumsum(rng.normal(0.0, 0.003, (n, 3)), axis=0)
    q = quat.normalize(np.cumsum(rng.normal(0.0, 0.05, (n, 4)), axis=0) + np.array([1.0, 0.0, 0.0, 0.0]))
    q *= np.where(rng.random(n) < 0.3, -1.0, 1.0)[:, None]
    s = stream(t, p, q, valid=rng.random(n) > 0.1)
    samples, period = 15 * n, 1_000_000
    t0 = int(s.t_ns[np.flatnonzero(s.valid)[0]])
    targets = None if seed % 2 else s.t_ns[s.valid][:: 1 + seed]
    search = delay.DelaySearch.plan(s, targets, t0, period, samples)
    assert search is not None
    use = s.valid if targets is None else s.valid & np.isin(s.t_ns, targets)
    t_in, p_in = s.t_ns[use], s.p[use]
    q_in, _ = quat.make_continuous(quat.normalize(s.q[use]))
    dt = np.diff(t_in) * 1e-9
    assert search.v2 == float(np.mean(np.sum(np.diff(p_in, axis=0) ** 2, axis=1) / dt**2))
    assert search.w2 == float(np.mean((quat.rotation_angle(q_in[:-1], q_in[1:]) / dt) ** 2))
    for n in (5, 400, 2000):
        ticks, p_ref, q_ref = search._reference(n)
        t_eval = t0 + ticks * period
        assert np.array_equal(p_ref, np.column_stack([np.interp(t_eval, t_in, p_in[:, i]) for i in range(3)]))
        whole = quat.normalize(np.column_stack([np.interp(t_eval, t_in, q_in[:, i]) for i in range(4)]))
        assert np.array_equal(np.abs(q_ref), np.abs(whole))
        assert np.all((q_ref == whole).all(axis=1) | (q_ref == -whole).all(axis=1))


def test_a_delay_at_the_end_of_the_search_is_a_lower_bound_with_its_reason() -> None:
    res = upsample(_line(1.5, 10.0), UpsampleParams())
    assert res.stats.delay_s == pytest.approx(delay.DELAY_SEARCH_S)
    assert res.stats.delay_at_limit is True
    assert res.stats.input_above_v_max == pytest.approx(1.0)
    assert res.stats.input_median_v_m_s == pytest.approx(1.5)
    (above,) = [f for f in res.findings if f.code == "input_above_v_max"]
    assert "for 100 % of its time (median 1.5 m/s" in above.message
    slow = upsample(_line(0.5, 3.0), UpsampleParams())
    assert slow.stats.delay_at_limit is False and slow.stats.delay_s < 0.2
    assert slow.stats.input_above_v_max == 0.0
    assert not [f for f in slow.findings if f.code.startswith(("input_above", "catch_up"))]


def test_a_command_faster_than_its_input_is_reported_as_catch_up() -> None:
    # Position at 2.5 m/s for 1 s (above franka's 1.7 m/s); rotation at 1.5 rad/s for 3 s. With
    # sync the rotation falls behind with the position, then turns faster than the input to catch up.
    t = np.arange(200, dtype=np.int64) * 20_000_000
    ts = t * 1e-9
    x = 2.5 * np.minimum(ts, 1.0)
    angle = 1.5 * np.minimum(ts, 3.0)
    q = quat.from_rotvec(np.column_stack([0 * angle, 0 * angle, angle]))
    par = UpsampleParams.from_profile("franka")
    res = upsample(stream(t, np.column_stack([x, 0 * x, 0 * x]), q), par)
    assert res.stats.input_max_omega_rad_s == pytest.approx(1.5)
    assert res.stats.max_omega_rad_s > 2.4
    codes = [f.code for f in res.findings]
    assert "catch_up_omega" in codes and "input_above_v_max" in codes
    assert "catch_up_v" not in codes and "input_above_omega_max" not in codes
    (catch,) = [f for f in res.findings if f.code == "catch_up_omega"]
    assert "faster than the input ever did (1.5 rad/s)" in catch.message
    without_sync = upsample(
        stream(t, np.column_stack([x, 0 * x, 0 * x]), q), UpsampleParams.from_profile("franka", sync=False)
    )
    assert "catch_up_omega" not in [f.code for f in without_sync.findings]


def test_repeated_findings_collapse_into_one_with_a_count() -> None:
    # Every other sample teleports 3 m away and back: 20 outliers, one finding.
    s = paper_signal(30.0, 2.0, scale=0.3)
    p = s.p.copy()
    p[5:45:2] += [3.0, 0.0, 0.0]
    res = upsample(stream(s.t_ns, p, s.q), UpsampleParams())
    (outliers,) = [f for f in res.findings if f.code == "outlier"]
    assert res.stats.outliers_rejected == 20 == outliers.count
    assert outliers.message.startswith("20 times; the first: a target 3.01 m")
    assert outliers.t_ns == s.t_ns[5] and outliers.details["t_ns_last"] == s.t_ns[43]
    assert outliers.details["t_ns_first"] == s.t_ns[5:25:2].tolist()
    assert len({f.code for f in res.findings}) == len(res.findings)
