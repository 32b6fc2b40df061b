"""Properties of the up-sampler over random logs (hypothesis, plus seeded sweeps).

The guarantee (velocity and acceleration limits as state and as finite differences, unit norm,
one hemisphere, the exact grid) on every log; invariance to quaternion signs, to a shift of all
times and to chunking; constant input; identical and antipodal (180°) targets.
"""

from __future__ import annotations

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from reference_upsample import SOURCE, assert_guarantees, random_log

from mirrorkit.core import quat
from mirrorkit.core.stream import PoseStream
from mirrorkit.upsampling.params import MAX_TAIL_S, UpsampleParams
from mirrorkit.upsampling.trajectory import Trajectory
from mirrorkit.upsampling.upsampler import Upsampler

FIELDS = ("p", "q", "v", "w", "p_slerp", "q_slerp")
SETTINGS = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])

params_strategy = st.builds(
    UpsampleParams,
    rate_hz=st.sampled_from([1000, 1000, 500, 250]),
    omega_max_rad_s=st.sampled_from([0.3, 2.0, 2.5, 6.0]),
    v_max_m_s=st.sampled_from([0.1, 1.0, 1.7]),
    alpha_max_rad_s2=st.sampled_from([None, None, 3.0, 25.0]),
    a_max_m_s2=st.sampled_from([None, None, 1.0, 13.0]),
    method=st.sampled_from(["filtered-slerp", "filtered-slerp", "slerp", "filter"]),
    sync=st.booleans(),
    K=st.sampled_from([400.0, 100.0, 2500.0]),
    tau=st.just(1.0),
    D=st.sampled_from([100.0, 120.0]),
    outlier_speed_m_s=st.sampled_from([10.0, 1.0, np.inf]),
    outlier_rate_rad_s=st.sampled_from([50.0, 5.0, np.inf]),
)


def run(s: PoseStream, params: UpsampleParams) -> tuple[Trajectory, Upsampler]:
    ups = Upsampler(params, keep_stage1=True)
    return Trajectory.concatenate([ups.feed(s), ups.finish()]), ups


def log_from_seed(seed: int) -> PoseStream:
    return random_log(np.random.default_rng(seed))


@SETTINGS
@given(seed=st.integers(0, 2**32 - 1), params=params_strategy)
def test_the_guarantee_holds_on_random_logs(seed: int, params: UpsampleParams) -> None:
    s = log_from_seed(seed)
    traj, ups = run(s, params)
    assert_guarantees(traj, params)
    if s.valid.any():
        assert traj.t_ns[0] == s.t_ns[np.argmax(s.valid)]
        assert traj.t_ns[-1] >= s.t_ns[-1] - params.period_ns
        # It comes to rest, unless the rest is beyond the tail's bound (MAX_TAIL_S: a far last
        # target at low limits, e.g. metres at 0.1 m/s); then the tail runs the whole bound and
        # a finding says so.
        if not ups.settled:
            assert any(f.code == "tail_not_settled" for f in ups.findings)
            assert traj.t_ns[-1] - s.t_ns[-1] >= (MAX_TAIL_S - 0.01) * 1e9


def test_a_rest_beyond_the_tail_bound_runs_the_whole_bound_and_says_so() -> None:
    """Seed 1439 at 0.3 rad/s, 0.1 m/s and an over-damped filter (K 100, D 120): the last target
    is too far to reach within MAX_TAIL_S (found by hypothesis); the limits hold all the same."""
    s = log_from_seed(1439)
    params = UpsampleParams(omega_max_rad_s=0.3, v_max_m_s=0.1, K=100.0, D=120.0)
    traj, ups = run(s, params)
    assert_guarantees(traj, params)
    assert not ups.settled and any(f.code == "tail_not_settled" for f in ups.findings)
    assert (MAX_TAIL_S - 0.01) * 1e9 <= traj.t_ns[-1] - s.t_ns[-1] <= MAX_TAIL_S * 1e9


def test_the_guarantee_holds_on_a_seeded_sweep() -> None:
    rng = np.random.default_rng(123)
    for i in range(120):
        params = UpsampleParams(
            method=("filtered-slerp", "slerp")[i % 2],
            omega_max_rad_s=float(rng.choice([0.5, 2.0, 5.0])),
            v_max_m_s=float(rng.choice([0.2, 1.0])),
            alpha_max_rad_s2=float(rng.choice([2.0, 25.0])) if i % 3 == 0 else None,
            a_max_m_s2=float(rng.choice([1.0, 13.0])) if i % 3 == 0 else None,
        )
        traj, ups = run(random_log(rng, step_rad=float(rng.choice([0.3, 1.0, 3.0]))), params)
        assert_guarantees(traj, params)
        if params.alpha_max_rad_s2 is None:
            assert ups.guard_clamps == 0


@SETTINGS
@given(seed=st.integers(0, 2**32 - 1), params=params_strategy, flip_seed=st.integers(0, 2**32 - 1))
def test_flipping_input_quaternion_signs_changes_nothing(
    seed: int, params: UpsampleParams, flip_seed: int
) -> None:
    s = log_from_seed(seed)
    flip = np.where(np.random.default_rng(flip_seed).random(len(s)) < 0.5, -1.0, 1.0)[:, None]
    flipped = PoseStream(s.t_ns, s.p, s.q * flip, s.valid, s.source)
    a, _ = run(s, params)
    b, _ = run(flipped, params)
    for name in FIELDS:
        assert np.array_equal(getattr(a, name), getattr(b, name)), name


@SETTINGS
@given(seed=st.integers(0, 2**32 - 1), params=params_strategy, shift=st.integers(-(10**15), 10**15))
def test_shifting_all_times_shifts_the_output(seed: int, params: UpsampleParams, shift: int) -> None:
    s = log_from_seed(seed)
    shifted = PoseStream(s.t_ns + shift, s.p, s.q, s.valid, s.source)
    a, _ = run(s, params)
    b, _ = run(shifted, params)
    assert np.array_equal(b.t_ns, a.t_ns + shift)
    for name in FIELDS:
        assert np.array_equal(getattr(a, name), getattr(b, name)), name


@SETTINGS
@given(
    seed=st.integers(0, 2**32 - 1),
    params=params_strategy,
    cuts=st.lists(st.integers(1, 12), min_size=1, max_size=40),
)
def test_any_chunking_gives_the_same_output(seed: int, params: UpsampleParams, cuts: list[int]) -> None:
    s = log_from_seed(seed)
    whole, _ = run(s, params)
    ups = Upsampler(params, keep_stage1=True)
    parts, i, k = [], 0, 0
    while i < len(s):
        j = i + cuts[k % len(cuts)]
        parts.append(ups.feed(s.take(slice(i, j))))
        i, k = j, k + 1
    parts.append(ups.finish())
    chunked = Trajectory.concatenate(parts)
    assert np.array_equal(chunked.t_ns, whole.t_ns)
    for name in FIELDS:
        assert np.array_equal(getattr(chunked, name), getattr(whole, name)), name


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), params=params_strategy, n=st.integers(1, 30))
def test_constant_input_gives_zero_velocity(seed: int, params: UpsampleParams, n: int) -> None:
    rng = np.random.default_rng(seed)
    q = quat.normalize(rng.normal(size=4))
    t = np.cumsum(rng.integers(1_000_000, 100_000_000, size=n))
    signs = np.where(rng.random(n) < 0.5, -1.0, 1.0)[:, None]
    s = PoseStream.from_arrays(t, np.tile(rng.normal(size=3), (n, 1)), q * signs, SOURCE)
    traj, _ = run(s, params)
    # q ⊗ q* has a vector part of rounding size (fused multiply-adds): ω is zero to rounding.
    assert np.max(np.abs(traj.w)) < 1e-12 and np.all(traj.v == 0.0)
    assert np.max(quat.rotation_angle(traj.q, q)) < 1e-14
    assert np.all(traj.p == s.p[0])


def antipodal_log(rng: np.random.Generator, n: int) -> PoseStream:
    """Targets that alternate between q and a half turn of q about a random axis (q·q_s = 0)."""
    q = quat.canonical(quat.normalize(rng.normal(size=4)))
    axis = rng.normal(size=3)
    half_turn = np.concatenate([[0.0], axis / np.linalg.norm(axis)])
    q_far = quat.multiply(half_turn, q)
    qs = np.array([q if i % 2 == 0 else q_far for i in range(n)])
    qs *= np.where(rng.random(n) < 0.5, -1.0, 1.0)[:, None]
    t = np.arange(n, dtype=np.int64) * 2_000_000_000
    return PoseStream.from_arrays(t, np.zeros((n, 3)), qs, SOURCE)


def test_antipodal_and_identical_targets() -> None:
    rng = np.random.default_rng(4)
    for method in ("filtered-slerp", "slerp"):
        params = UpsampleParams(method=method, outlier_rate_rad_s=np.inf)
        for _ in range(5):
            s = antipodal_log(rng, 4)
            traj, ups = run(s, params)
            assert_guarantees(traj, params)
            assert ups.settled
            # Each half turn is made: stage 1 reaches each target as the next one arrives (T_q = T_s),
            # and the output ends on the last.
            assert traj.q_slerp is not None
            for i in range(1, 4):
                at = np.searchsorted(traj.t_ns, s.t_ns[i])
                assert quat.rotation_angle(traj.q_slerp[at], s.q[i - 1]) < 1e-12
            assert quat.rotation_angle(traj.q[-1], s.q[-1]) < 1e-6
            flipped, _ = run(PoseStream(s.t_ns, s.p, -s.q, s.valid, s.source), params)
            assert np.array_equal(flipped.q, traj.q)
        # The same target again and again: no motion at all.
        same = PoseStream.from_arrays(
            np.arange(10, dtype=np.int64) * 10_000_000, np.zeros((10, 3)), np.tile(s.q[0], (10, 1)), SOURCE
        )
        traj, _ = run(same, params)
        assert np.max(np.abs(traj.w)) < 1e-12
