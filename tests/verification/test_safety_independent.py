"""The tool's safety claims, checked on every output sample from the files it writes.

Independent of the code under test: nothing of mirrorkit is imported but its command line
(``mirrorkit.cli.main.cli`` through click's ``CliRunner``). The input logs are written with the
fixture writers (``fixtures/writers_*.py``); every number checked is recomputed here from the
CSV/NPZ/JSON files with plain numpy and, for the robot, Pinocchio on example-robot-data's Panda.

1. The up-sampler's bound on random logs (seeded sweep + hypothesis): exact grid, unit and
   continuous quaternions, ω/v/α/a bounds as state and as finite differences of the poses, the
   stderr summary's maxima, the CSV faithful to the NPZ. CSV tolerances are derived from its
   12 significant digits (``%.12g``): a value written ``x`` is the true one within half a unit in
   its 12th digit.
2. The report of ``verify-limits`` on gentle and aggressive logs, and on the real recordings: the
   joint motion of ``--joints-out`` within libfranka's position, velocity, acceleration and jerk
   limits on every sample (backward differences of the written positions), torques by RNEA and
   within what those accelerations can produce, the ``joint_torque`` and ``joint_velocity``
   entries and the exit code.
3. Broken inputs through the CLI: exit 3 with one ``mirrorkit: error:`` line naming the file, or a
   repair (exit 0) reported as a finding.
"""

from __future__ import annotations

import importlib.metadata
import json
import math
import re
import sqlite3
import sys
import tempfile
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from click.testing import CliRunner
from conftest import FIXTURES
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mirrorkit.cli.main import cli

sys.path.insert(0, str(FIXTURES))
import motion
import writers_ros
import writers_vicon

PERIOD_NS = 1_000_000  # the default 1 kHz output
DT = PERIOD_NS * 1e-9
CSV_HEADER = "t_ns,x,y,z,qw,qx,qy,qz,vx,vy,vz,wx,wy,wz"
#: Relative slack of the finite-difference bounds (the tool's stated guarantee).
REL = 1e-6
#: Relative slack of the velocity *states* against their limit (a clamp may leave an ulp or two).
REL_STATE = 1e-12
ROS_EPOCH_NS = 1_700_000_000_000_000_000


# ------------------------------------------------------------------------------------------------
# Own quaternion and rounding helpers (scalar first, w, x, y, z)


def qmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


def qconj(q: np.ndarray) -> np.ndarray:
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def qexp(r: np.ndarray) -> np.ndarray:
    """Rotation vectors (..., 3) [rad] to unit quaternions."""
    angle = np.linalg.norm(r, axis=-1, keepdims=True)
    k = np.where(angle > 0, np.sin(angle / 2) / np.where(angle > 0, angle, 1.0), 0.5)
    return np.concatenate([np.cos(angle / 2), k * r], axis=-1)


def relative_rotvec(q_prev: np.ndarray, q_next: np.ndarray) -> np.ndarray:
    """World rotation vector of q_next ⊗ q_prev* (the shorter way), (..., 3) [rad]."""
    r = qmul(q_next, qconj(q_prev))
    r = np.where(r[..., :1] < 0, -r, r)
    s = np.linalg.norm(r[..., 1:], axis=-1, keepdims=True)
    angle = 2.0 * np.arctan2(s, r[..., :1])
    k = np.where(s > 0, angle / np.where(s > 0, s, 1.0), 2.0)
    return k * r[..., 1:]


def rotation_angle(q_prev: np.ndarray, q_next: np.ndarray) -> np.ndarray:
    """Angle of the rotation between consecutive (normalised) quaternions [rad]."""
    a = q_prev / np.linalg.norm(q_prev, axis=-1, keepdims=True)
    b = q_next / np.linalg.norm(q_next, axis=-1, keepdims=True)
    r = qmul(b, qconj(a))
    return 2.0 * np.arctan2(np.linalg.norm(r[..., 1:], axis=-1), np.abs(r[..., 0]))


def half_ulp12(x: np.ndarray) -> np.ndarray:
    """Largest error of a value printed with ``%.12g`` (half a unit in the 12th digit), from the text.

    Taken from the printed value, this is exact within a decade and an overestimate by 10 at a
    decade boundary (0.9999999999995 printed as 1): safe. A value printed as 0 was exactly 0. Plus
    one float64 ulp for parsing the text.
    """
    ax = np.abs(x)
    with np.errstate(divide="ignore"):
        exponent = np.floor(np.log10(np.where(ax > 0, ax, 1.0)))
    return np.where(ax > 0, 0.5 * 10.0 ** (exponent - 11) + ax * 2.3e-16, 0.0)


def rounding_norm(x: np.ndarray) -> np.ndarray:
    """Bound on the Euclidean norm of the printing error of each row of x, (M,)."""
    return np.linalg.norm(half_ulp12(x), axis=-1)


# ------------------------------------------------------------------------------------------------
# Random hand logs


@dataclass(frozen=True)
class Spec:
    """One random log and the up-sampling limits to run it with."""

    seed: int
    fmt: str  # nexus | tracker | ros1 | ros2-sqlite3 | ros2-mcap | mcap
    rate_hz: int
    duration_s: float
    omega_max: float
    v_max: float
    alpha_max: float | None
    a_max: float | None
    amplitude_m: float
    amplitude_rad: float
    noise: float  # 0..1 scale of tracker noise
    jumps: int
    flip_fraction: float
    gaps: int
    jitter: float  # ROS stamp jitter, fraction of the period


FORMATS = ("nexus", "tracker", "ros1", "ros2-sqlite3", "ros2-mcap", "mcap")


def random_spec(rng: np.random.Generator, seed: int) -> Spec:
    accel = rng.random() < 0.5
    return Spec(
        seed=seed,
        fmt=FORMATS[int(rng.integers(len(FORMATS)))],
        rate_hz=int(rng.integers(10, 101)),
        duration_s=float(rng.uniform(1.0, 5.0)),
        omega_max=float(rng.uniform(0.3, 6.0)),
        v_max=float(rng.uniform(0.05, 2.0)),
        alpha_max=float(rng.uniform(2.0, 40.0)) if accel else None,
        a_max=float(rng.uniform(1.0, 20.0)) if accel and rng.random() < 0.8 else None,
        amplitude_m=float(rng.uniform(0.0, 0.4)),
        amplitude_rad=float(rng.uniform(0.0, 2.5)),
        noise=float(rng.uniform(0.0, 1.0)),
        jumps=int(rng.integers(0, 4)),
        flip_fraction=float(rng.choice([0.0, 0.05, 0.3])),
        gaps=int(rng.integers(0, 3)),
        jitter=float(rng.uniform(0.0, 0.3)),
    )


def hand_motion(spec: Spec) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(k, p, q, valid)``: sample index, positions [m], quaternions (w, x, y, z), validity.

    Smooth sums of sinusoids, tracker noise, jumps (steps that stay, and one-sample spikes),
    random quaternion signs and occlusion gaps (never the first sample).
    """
    rng = np.random.default_rng(spec.seed)
    n = max(10, int(round(spec.duration_s * spec.rate_hz)))
    t = np.arange(n) / spec.rate_hz
    p = np.tile(rng.uniform([0.2, -0.4, 0.8], [0.6, 0.4, 1.3]), (n, 1))
    r = np.zeros((n, 3))
    for _ in range(3):
        f, phase = rng.uniform(0.1, 2.5, 3), rng.uniform(0, 2 * np.pi, 3)
        p += rng.uniform(-1, 1, 3) * spec.amplitude_m / 3 * np.sin(2 * np.pi * f * t[:, None] + phase)
        f, phase = rng.uniform(0.1, 2.5, 3), rng.uniform(0, 2 * np.pi, 3)
        r += rng.uniform(-1, 1, 3) * spec.amplitude_rad / 3 * np.sin(2 * np.pi * f * t[:, None] + phase)
    p += rng.normal(0.0, 0.002 * spec.noise, p.shape)
    r += rng.normal(0.0, 0.01 * spec.noise, r.shape)
    base = qexp(rng.normal(size=3) * 2.0)
    q = qmul(qexp(r), np.broadcast_to(base, (n, 4)))
    for _ in range(spec.jumps):
        k = int(rng.integers(1, n))
        dp, dr = rng.uniform(-0.4, 0.4, 3), rng.normal(size=3) * rng.uniform(0.2, 3.0)
        if rng.random() < 0.5:  # a step that stays
            p[k:] += dp
            q[k:] = qmul(np.broadcast_to(qexp(dr), (n - k, 4)), q[k:])
        else:  # a one-sample spike (an outlier)
            p[k] += dp * 3
            q[k] = qmul(qexp(dr), q[k])
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    if spec.flip_fraction:
        q = motion.sign_flips(q, seed=spec.seed, fraction=spec.flip_fraction)
    valid = np.ones(n, dtype=bool)
    for _ in range(spec.gaps):
        a = int(rng.integers(1, n))
        valid[a : a + int(rng.integers(1, max(2, n // 4)))] = False
    return np.arange(n), p, q, valid


@dataclass(frozen=True)
class Log:
    path: Path
    select: tuple[str, ...]
    t0_ns: int  # the time of the first valid sample: the first output stamp


def write_log(spec: Spec, directory: Path) -> Log:
    """Write the spec's motion in its format; return where, how to select it, and its t0."""
    k, p, q, valid = hand_motion(spec)
    rng = np.random.default_rng(spec.seed + 1)
    if spec.fmt in ("nexus", "tracker"):
        first_frame = int(rng.integers(1, 2000))
        path = directory / f"log{spec.seed}.csv"
        if spec.fmt == "nexus":
            writers_vicon.write_nexus_segments_csv(
                path, None, p, q, valid, rate_hz=spec.rate_hz, first_frame=first_frame
            )
            select: tuple[str, ...] = ("--subject", "Hand")
            # t = (frame - 1) / rate, exactly, rounded to the nanosecond (no ties for rates <= 100).
            t0 = round(Fraction(first_frame - 1, spec.rate_hz) * 10**9)
        else:
            writers_vicon.write_tracker_csv(path, None, p, q, valid, rate_hz=spec.rate_hz)
            select = ()
            t0 = 0
        return Log(path, select, int(t0))
    period = 1e9 / spec.rate_hz
    stamps = (
        ROS_EPOCH_NS
        + int(rng.integers(0, 10**12))
        + np.round(k * period + rng.uniform(-spec.jitter, spec.jitter, k.size) * period).astype(np.int64)
    )
    t, p, q = stamps[valid], p[valid], q[valid]
    msgtype = ("PoseStamped", "PoseWithCovarianceStamped", "TransformStamped", "Odometry", "TFMessage")[
        int(rng.integers(5))
    ]
    select = ("--frame", "hand") if msgtype == "TFMessage" else ()
    topic = "/tf" if msgtype == "TFMessage" else "/hand/pose"
    if spec.fmt == "ros1":
        path = directory / f"log{spec.seed}.bag"
        writers_ros.write_ros1_bag(path, topic, msgtype, t, p, q)
    elif spec.fmt.startswith("ros2"):
        path = directory / f"log{spec.seed}"
        writers_ros.write_ros2_bag(path, topic, msgtype, t, p, q, storage=spec.fmt.split("-")[1])
    else:
        path = directory / f"log{spec.seed}.mcap"
        writers_ros.write_mcap_ros2(path, topic, msgtype, t, p, q)
    return Log(path, select, int(t[0]))


# ------------------------------------------------------------------------------------------------
# Running the CLI


def run_cli(*args: str | Path) -> tuple[int, str, str]:
    result = CliRunner().invoke(cli, [str(a) for a in args])
    return result.exit_code, result.stdout, result.stderr


def limit_args(spec: Spec) -> list[str]:
    args = ["--omega-max", repr(spec.omega_max), "--v-max", repr(spec.v_max)]
    if spec.alpha_max is not None:
        args += ["--set", f"upsample.alpha_max_rad_s2={spec.alpha_max!r}"]
    if spec.a_max is not None:
        args += ["--set", f"upsample.a_max_m_s2={spec.a_max!r}"]
    return args


def read_trajectory_csv(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """``(t_ns int64, values (M, 13))`` of an upsampled CSV, t_ns parsed as exact integers."""
    lines = path.read_text().splitlines()
    assert lines[0] == CSV_HEADER
    t = np.array([int(line.split(",", 1)[0]) for line in lines[1:]], dtype=np.int64)
    values = np.array([[float(x) for x in line.split(",")[1:]] for line in lines[1:]], dtype=np.float64)
    assert values.shape == (t.size, 13)
    return t, values


def summary_number(stderr: str, pattern: str) -> float:
    m = re.search(pattern, stderr)
    assert m is not None, f"{pattern!r} not in the summary:\n{stderr}"
    return float(m.group(1))


# ------------------------------------------------------------------------------------------------
# 1. The up-sampler's bound


def check_npz(spec: Spec, log: Log, data: dict[str, np.ndarray]) -> None:
    """Every sample of the NPZ output, with the tight tolerances float64 allows."""
    t, p, q, v, w = (data[k] for k in ("t_ns", "p", "q", "v", "w"))
    m = t.size
    assert t.dtype == np.int64
    assert p.shape == (m, 3) and q.shape == (m, 4) and v.shape == (m, 3) and w.shape == (m, 3)
    assert m >= 2
    assert np.isfinite(p).all() and np.isfinite(q).all() and np.isfinite(v).all() and np.isfinite(w).all()
    # Exact grid from the first valid input sample.
    assert int(t[0]) == log.t0_ns
    assert np.array_equal(t - t[0], np.arange(m, dtype=np.int64) * PERIOD_NS)
    # Unit quaternions, one hemisphere.
    norm_err = np.abs(np.linalg.norm(q, axis=1) - 1.0)
    assert norm_err.max() <= 1e-12, f"|q| off 1 by {norm_err.max():.3g} at row {norm_err.argmax()}"
    dots = np.einsum("ij,ij->i", q[:-1], q[1:])
    assert (dots > 0).all(), f"hemisphere change at row {int(np.argmin(dots)) + 1}"
    # Starts at rest.
    assert not w[0].any() and not v[0].any()
    # Velocities as state.
    omega, speed = np.linalg.norm(w, axis=1), np.linalg.norm(v, axis=1)
    assert omega.max() <= spec.omega_max * (1 + REL_STATE), (omega.max(), spec.omega_max, omega.argmax())
    assert speed.max() <= spec.v_max * (1 + REL_STATE), (speed.max(), spec.v_max, speed.argmax())
    # Velocities as finite differences of the poses.
    angle_rate = rotation_angle(q[:-1], q[1:]) / DT
    lin_rate = np.linalg.norm(np.diff(p, axis=0), axis=1) / DT
    k = int(angle_rate.argmax())
    assert angle_rate[k] <= spec.omega_max * (1 + REL), f"rotation {angle_rate[k]} rad/s at row {k + 1}"
    k = int(lin_rate.argmax())
    assert lin_rate[k] <= spec.v_max * (1 + REL), f"translation {lin_rate[k]} m/s at row {k + 1}"
    # The velocity columns are the motion of the poses (docs/algorithm.md: w[k] turned q[k-1] into q[k]),
    # so bounding them bounds the motion. Rounding: q to ~2e-16 over dt = 1e-3 s: ~1e-12.
    w_fd = relative_rotvec(q[:-1], q[1:]) / DT
    v_fd = np.diff(p, axis=0) / DT
    err_w = np.linalg.norm(w_fd - w[1:], axis=1)
    err_v = np.linalg.norm(v_fd - v[1:], axis=1)
    assert err_w.max() <= 1e-8, f"w differs from the poses' rotation by {err_w.max():.3g} rad/s"
    tol_v = 1e-9 + 4.5e-16 * np.abs(p[1:]).max() / DT
    assert err_v.max() <= tol_v, f"v differs from the poses' motion by {err_v.max():.3g} m/s"
    # Accelerations, as state differences and as second differences of the poses.
    if spec.alpha_max is not None:
        alpha = np.linalg.norm(np.diff(w, axis=0), axis=1) / DT
        alpha_fd = np.linalg.norm(np.diff(w_fd, axis=0), axis=1) / DT
        k = int(alpha.argmax())
        assert alpha[k] <= spec.alpha_max * (1 + REL), f"|dw|/dt {alpha[k]} at row {k + 1}"
        k = int(alpha_fd.argmax())
        assert alpha_fd[k] <= spec.alpha_max * (1 + REL) + 1e-5, f"poses' |d2q| {alpha_fd[k]} at row {k + 2}"
    if spec.a_max is not None:
        acc = np.linalg.norm(np.diff(v, axis=0), axis=1) / DT
        acc_fd = np.linalg.norm(np.diff(v_fd, axis=0), axis=1) / DT
        k = int(acc.argmax())
        assert acc[k] <= spec.a_max * (1 + REL), f"|dv|/dt {acc[k]} at row {k + 1}"
        k = int(acc_fd.argmax())
        tol = spec.a_max * REL + 2 * tol_v / DT
        assert acc_fd[k] <= spec.a_max + tol, f"poses' |d2p| {acc_fd[k]} at row {k + 2}"


def check_csv(spec: Spec, log: Log, t: np.ndarray, x: np.ndarray, data: dict[str, np.ndarray]) -> None:
    """Every row of the CSV output, with tolerances from its 12 significant digits."""
    m = t.size
    p, q, v, w = x[:, 0:3], x[:, 3:7], x[:, 7:10], x[:, 10:13]
    dp, dq, dv, dw = (rounding_norm(a) for a in (p, q, v, w))
    assert int(t[0]) == log.t0_ns
    assert np.array_equal(t - t[0], np.arange(m, dtype=np.int64) * PERIOD_NS)
    # The CSV is the NPZ's data, printed.
    assert np.array_equal(t, data["t_ns"])
    npz = np.hstack([data["p"], data["q"], data["v"], data["w"]])
    assert (np.abs(x - npz) <= half_ulp12(x)).all(), "the CSV is not the NPZ's values to 12 digits"
    # |q| = 1 within what 12 digits allow: | |q + d| - |q| | <= |d|.
    norm_err = np.abs(np.linalg.norm(q, axis=1) - 1.0)
    excess = norm_err - (dq + 1e-15)
    assert excess.max() <= 0, f"|q| off 1 by {norm_err[excess.argmax()]:.3g} at row {excess.argmax()}"
    assert (np.einsum("ij,ij->i", q[:-1], q[1:]) > 0).all()
    # Normalising a printed q moves it by at most 2|d| on S3, the rotation angle by twice that.
    angle_rate = rotation_angle(q[:-1], q[1:]) / DT
    slack = 4.01 * (dq[:-1] + dq[1:]) / DT
    excess = angle_rate - spec.omega_max * (1 + REL) - slack
    assert excess.max() <= 0, f"rotation {angle_rate[excess.argmax()]} rad/s at row {excess.argmax() + 1}"
    lin_rate = np.linalg.norm(np.diff(p, axis=0), axis=1) / DT
    excess = lin_rate - spec.v_max * (1 + REL) - (dp[:-1] + dp[1:]) / DT
    assert excess.max() <= 0, f"translation {lin_rate[excess.argmax()]} m/s at row {excess.argmax() + 1}"
    assert (np.linalg.norm(w, axis=1) <= spec.omega_max * (1 + REL_STATE) + dw).all()
    assert (np.linalg.norm(v, axis=1) <= spec.v_max * (1 + REL_STATE) + dv).all()
    if spec.alpha_max is not None:
        alpha = np.linalg.norm(np.diff(w, axis=0), axis=1) / DT
        excess = alpha - spec.alpha_max * (1 + REL) - (dw[:-1] + dw[1:]) / DT
        assert excess.max() <= 0, f"|dw|/dt {alpha[excess.argmax()]} at row {excess.argmax() + 1}"
    if spec.a_max is not None:
        acc = np.linalg.norm(np.diff(v, axis=0), axis=1) / DT
        excess = acc - spec.a_max * (1 + REL) - (dv[:-1] + dv[1:]) / DT
        assert excess.max() <= 0, f"|dv|/dt {acc[excess.argmax()]} at row {excess.argmax() + 1}"


def check_summary(spec: Spec, stderr: str, data: dict[str, np.ndarray]) -> None:
    """The stderr summary states the maxima of what was written (4 and 3 decimals)."""
    w, v = data["w"], data["v"]
    assert summary_number(stderr, r"output: (\d+) samples") == data["t_ns"].size
    max_w = summary_number(stderr, r"max \|w\| ([0-9.]+) rad/s")
    max_v = summary_number(stderr, r"max \|v\| ([0-9.]+) m/s")
    assert abs(max_w - np.linalg.norm(w, axis=1).max()) <= 5e-5 + 1e-12, stderr
    assert abs(max_v - np.linalg.norm(v, axis=1).max()) <= 5e-5 + 1e-12, stderr
    assert f"(limit {spec.omega_max:g})" in stderr and f"(limit {spec.v_max:g})" in stderr
    max_alpha = summary_number(stderr, r"max angular acceleration ([0-9.]+) rad/s\^2")
    max_a = summary_number(stderr, r"max linear acceleration ([0-9.]+) m/s\^2")
    assert abs(max_alpha - (np.linalg.norm(np.diff(w, axis=0), axis=1) / DT).max()) <= 5e-4 + 1e-9, stderr
    assert abs(max_a - (np.linalg.norm(np.diff(v, axis=0), axis=1) / DT).max()) <= 5e-4 + 1e-9, stderr


def check_upsample(spec: Spec, directory: Path) -> None:
    log = write_log(spec, directory)
    out_csv, out_npz = directory / f"out{spec.seed}.csv", directory / f"out{spec.seed}.npz"
    context = f"{spec}"
    code, _, err = run_cli("upsample", log.path, *log.select, "-o", out_npz, *limit_args(spec))
    assert code == 0, f"{context}\n{err}"
    with np.load(out_npz) as f:
        data = {k: f[k] for k in ("t_ns", "p", "q", "v", "w")}
        meta = json.loads(str(f["meta"]))
    try:
        used = meta["upsample"]
        assert (used["omega_max_rad_s"], used["v_max_m_s"]) == (spec.omega_max, spec.v_max), used
        assert (used["alpha_max_rad_s2"], used["a_max_m_s2"]) == (spec.alpha_max, spec.a_max), used
        check_npz(spec, log, data)
        check_summary(spec, err, data)
        code, _, err = run_cli("upsample", log.path, *log.select, "-o", out_csv, "--quiet", *limit_args(spec))
        assert code == 0, err
        t, x = read_trajectory_csv(out_csv)
        check_csv(spec, log, t, x, data)
    except AssertionError as exc:
        raise AssertionError(f"{context}: {exc}") from exc


SWEEP_SEEDS = range(30)


@pytest.mark.parametrize("seed", SWEEP_SEEDS)
def test_upsample_bounds_on_every_sample_seeded(seed: int, tmp_path: Path) -> None:
    spec = random_spec(np.random.default_rng([20240611, seed]), seed)
    check_upsample(spec, tmp_path)


spec_strategy = st.builds(
    Spec,
    seed=st.integers(1000, 2**31),
    fmt=st.sampled_from(FORMATS),
    rate_hz=st.integers(10, 100),
    duration_s=st.floats(1.0, 5.0),
    omega_max=st.floats(0.3, 6.0),
    v_max=st.floats(0.05, 2.0),
    alpha_max=st.none() | st.floats(2.0, 40.0),
    a_max=st.none() | st.floats(1.0, 20.0),
    amplitude_m=st.floats(0.0, 0.4),
    amplitude_rad=st.floats(0.0, 3.0),
    noise=st.floats(0.0, 1.0),
    jumps=st.integers(0, 4),
    flip_fraction=st.sampled_from([0.0, 0.05, 0.5]),
    gaps=st.integers(0, 3),
    jitter=st.floats(0.0, 0.3),
)


@settings(max_examples=10, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(spec=spec_strategy)
def test_upsample_bounds_on_every_sample_hypothesis(spec: Spec) -> None:
    with tempfile.TemporaryDirectory() as d:
        check_upsample(spec, Path(d))


# ------------------------------------------------------------------------------------------------
# 2. The report of verify-limits, recomputed with Pinocchio

#: libfranka's joint limits for the Panda (the default profile).
FRANKA_DQ_MAX = np.array([2.175] * 4 + [2.61] * 3)
FRANKA_TAU_MAX = np.array([87.0] * 4 + [12.0] * 3)
# libfranka's "Robot and interface specifications", joint space.
FRANKA_Q_MIN = np.array([-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973])
FRANKA_Q_MAX = np.array([2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973])
FRANKA_DDQ_MAX = np.array([15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0])
FRANKA_DDDQ_MAX = np.array([7500.0, 3750.0, 5000.0, 6250.0, 7500.0, 10000.0, 10000.0])
ARM_JOINTS = tuple(f"panda_joint{i}" for i in range(1, 8))


def _erd_file(suffix: str) -> Path:
    dist = importlib.metadata.distribution("example-robot-data")
    for entry in dist.files or ():
        if entry.as_posix().endswith(suffix):
            return Path(str(dist.locate_file(entry)))
    raise AssertionError(f"example-robot-data has no {suffix}")


@pytest.fixture(scope="module")
def panda() -> pin.Model:
    """The Panda arm from example-robot-data, the fingers locked.

    The fingers are locked where the SRDF's ``default`` state (the documented default home) puts
    them, read with Pinocchio: panda_finger_joint1 = 0.001 m, the other finger at 0. (At zero the
    torques would differ by ~1e-4 N·m: the finger masses are part of the arm's last link.)
    """
    full = pin.buildModelFromUrdf(str(_erd_file("robots/panda_description/urdf/panda.urdf")))
    pin.loadReferenceConfigurations(full, str(_erd_file("robots/panda_description/srdf/panda.srdf")), False)
    q_ref = np.array(full.referenceConfigurations["default"])
    fingers = [full.getJointId(name) for name in full.names if "finger" in name]
    assert len(fingers) == 2
    model = pin.buildReducedModel(full, fingers, q_ref)
    assert tuple(model.names[1:]) == ARM_JOINTS
    return model


@dataclass(frozen=True)
class VerifyCase:
    name: str
    seed: int
    rate_hz: int
    duration_s: float
    amplitude_m: float
    amplitude_rad: float
    jumps: int
    fmt: str


VERIFY_CASES = (
    VerifyCase("gentle-ros1", 1, 30, 1.5, 0.02, 0.05, 0, "ros1"),
    VerifyCase("gentle-nexus", 2, 100, 2.0, 0.01, 0.04, 0, "nexus"),
    VerifyCase("aggressive-ros2", 3, 25, 2.0, 0.5, 2.5, 2, "ros2-sqlite3"),
    VerifyCase("aggressive-mcap", 4, 60, 1.5, 0.3, 1.5, 3, "mcap"),
    # Found by a random sweep: the IK holds joint 4 at its velocity limit from 0.559 s.
    VerifyCase("aggressive-tf-ros2-mcap", 22, 31, 1.37, 0.148, 1.23, 0, "ros2-mcap"),
)


def verify_spec(case: VerifyCase) -> Spec:
    return Spec(
        seed=case.seed,
        fmt=case.fmt,
        rate_hz=case.rate_hz,
        duration_s=case.duration_s,
        omega_max=2.0,
        v_max=1.0,
        alpha_max=None,
        a_max=None,
        amplitude_m=case.amplitude_m,
        amplitude_rad=case.amplitude_rad,
        noise=0.2,
        jumps=case.jumps,
        flip_fraction=0.05,
        gaps=1 if case.jumps else 0,
        jitter=0.1,
    )


def read_joints_csv(path: Path, n: int = 7) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    lines = path.read_text().splitlines()
    header = ["t_ns"] + [f"{part}{i}" for part in ("q", "dq", "tau") for i in range(1, n + 1)]
    assert lines[0] == ",".join(header)
    t = np.array([int(line.split(",", 1)[0]) for line in lines[1:]], dtype=np.int64)
    x = np.array([[float(c) for c in line.split(",")[1:]] for line in lines[1:]], dtype=np.float64)
    assert x.shape == (t.size, 3 * n)
    return t, x[:, :n], x[:, n : 2 * n], x[:, 2 * n :]


def checks_by_id(report: dict) -> dict[str, dict]:
    return {c["id"]: c for c in report["checks"]}


def assert_close_9g(reported: float, mine: float, extra: float = 0.0) -> None:
    """A report number (9 significant digits) equals mine (within ``extra`` more)."""
    assert abs(reported - mine) <= 5e-9 * abs(mine) + 1e-300 + extra, (reported, mine)


def assert_executable(
    t: np.ndarray,
    q: np.ndarray,
    tau: np.ndarray,
    panda: pin.Model,
    stride: int = 1,
    period_ns: int = PERIOD_NS,
) -> None:
    """The joint motion of a ``--joints-out`` file is one a Panda can execute: positions within
    libfranka's limits and the backward differences of the written positions (at rest before the
    first row) within its velocity, acceleration and jerk limits on every sample, allowing only the
    file's 12-digit rounding; and every torque (RNEA of that motion, recomputed on every
    ``stride``-th row) within what accelerations inside the limits can produce:
    |τ_i| ≤ |n_i(q, q̇)| + Σ_j |M_ij(q)|·q̈_max,j, n the gravity and Coriolis terms."""
    assert np.array_equal(np.diff(t), np.full(t.size - 1, period_ns))
    dt = period_ns * 1e-9
    e = float(half_ulp12(q).max())
    assert (q + e >= FRANKA_Q_MIN).all() and (q - e <= FRANKA_Q_MAX).all(), (
        "a joint outside its position limits"
    )
    dq = np.vstack([np.zeros((1, 7)), np.diff(q, axis=0) / dt])
    ddq = np.vstack([np.zeros((1, 7)), np.diff(dq, axis=0) / dt])
    dddq = np.vstack([np.zeros((1, 7)), np.diff(ddq, axis=0) / dt])
    for name, x, limit, slack in (
        ("velocity", dq, FRANKA_DQ_MAX, 2 * e / dt),
        ("acceleration", ddq, FRANKA_DDQ_MAX, 4 * e / dt**2),
        ("jerk", dddq, FRANKA_DDDQ_MAX, 8 * e / dt**3),
    ):
        excess = np.abs(x) - (limit + slack)
        k, j = np.unravel_index(int(np.argmax(excess)), excess.shape)
        assert excess[k, j] <= 0.0, f"joint {name} {x[k, j]!r} beyond {limit[j]} on {ARM_JOINTS[j]}, row {k}"
    data = panda.createData()
    for i in range(0, t.size, stride):
        mine = pin.rnea(panda, data, q[i], dq[i], ddq[i])
        mass = pin.crba(panda, data, q[i])
        mass = np.triu(mass) + np.triu(mass, 1).T
        # The recomputed q̈ is good to 4e/dt² (the file's rounding of q): so is the torque, through M.
        slack = np.abs(mass) @ np.full(7, 4 * e / dt**2) + 1e-6 + 1e-9 * np.abs(tau[i])
        assert (np.abs(mine - tau[i]) <= slack).all(), (i, mine, tau[i])
        bound = np.abs(pin.nonLinearEffects(panda, data, q[i], dq[i])) + np.abs(mass) @ FRANKA_DDQ_MAX
        assert (np.abs(tau[i]) <= bound + 1e-6).all(), (i, tau[i], bound)


@pytest.mark.parametrize("case", VERIFY_CASES, ids=lambda c: c.name)
def test_verify_limits_report_is_honest(case: VerifyCase, panda: pin.Model, tmp_path: Path) -> None:
    log = write_log(verify_spec(case), tmp_path)
    report_path, joints_path = tmp_path / "r.json", tmp_path / "j.csv"
    code, _, err = run_cli(
        "verify-limits", log.path, *log.select, "--report", report_path, "--joints-out", joints_path
    )
    assert code in (0, 1), err
    report = json.loads(report_path.read_text())
    checks = checks_by_id(report)

    # Exit code 1 iff some check failed; the report's verdict agrees.
    any_failed = any(not c["passed"] for c in report["checks"])
    assert code == (1 if any_failed else 0), (code, [c["id"] for c in report["checks"] if not c["passed"]])
    assert report["passed"] is (not any_failed)

    # The limits in force are libfranka's, and those equal the URDF's velocity and effort limits.
    limits = report["robot"]["limits"]
    assert report["robot"]["joints"] == list(ARM_JOINTS)
    dq_max, tau_max = np.array(limits["dq_max"]), np.array(limits["tau_max"])
    q_min, q_max = np.array(limits["q_min"]), np.array(limits["q_max"])
    assert np.array_equal(dq_max, FRANKA_DQ_MAX) and np.array_equal(tau_max, FRANKA_TAU_MAX)
    np.testing.assert_allclose(dq_max, panda.velocityLimit, rtol=1e-9)
    np.testing.assert_allclose(tau_max, panda.effortLimit, rtol=1e-9)
    np.testing.assert_allclose(q_min, panda.lowerPositionLimit, rtol=1e-9)
    np.testing.assert_allclose(q_max, panda.upperPositionLimit, rtol=1e-9)

    t, q, dq, tau = read_joints_csv(joints_path)
    assert report["summary"]["command_samples"] == t.size
    assert_executable(t, q, tau, panda, stride=7)
    eq, edq, etau = half_ulp12(q), half_ulp12(dq), half_ulp12(tau)

    # Joint positions inside the URDF limits at every sample.
    lo, hi = panda.lowerPositionLimit, panda.upperPositionLimit
    assert ((q + eq) >= lo).all() and ((q - eq) <= hi).all(), "a joint position outside the URDF limits"
    dist = np.minimum(q - lo, hi - q)
    assert_close_9g(checks["joint_position"]["value"], float(dist.min()), extra=float(eq.max()))

    # dq, ddq are backward differences (at rest at the first sample); RNEA gives the tau column.
    assert not dq[0].any()
    np.testing.assert_allclose(dq[1:], np.diff(q, axis=0) / DT, rtol=0, atol=2 * eq.max() / DT + 1e-9)
    ddq = np.vstack([np.zeros(7), np.diff(dq, axis=0) / DT])
    data = panda.createData()
    tau_mine = np.array([pin.rnea(panda, data, q[i], dq[i], ddq[i]) for i in range(t.size)])
    tau_err = np.abs(tau_mine - tau)
    assert tau_err.max() <= 1e-6 + 1e-9 * np.abs(tau).max(), (
        f"RNEA differs from the tau column by {tau_err.max():.3g} N*m at row {tau_err.argmax() // 7}"
    )

    # joint_torque: worst |tau|/tau_max, where, which joint; violations counted per sample.
    ratio = np.abs(tau) / tau_max
    i, j = np.unravel_index(int(ratio.argmax()), ratio.shape)
    tq = checks["joint_torque"]
    row = int(np.searchsorted(t, tq["t_ns"]))
    assert t[row] == tq["t_ns"] and tq["joint"] in ARM_JOINTS
    col = ARM_JOINTS.index(tq["joint"])
    rel_round = float((etau / tau_max).max())
    # The reported sample is the worst one (a tie within the CSV's rounding counts as the worst).
    assert ratio[row, col] >= ratio[i, j] - 2 * rel_round, (tq, int(t[i]), ARM_JOINTS[j])
    if ratio[i, j] - np.sort(ratio, axis=None)[-2] > 2 * rel_round:
        assert (tq["t_ns"], tq["joint"]) == (int(t[i]), ARM_JOINTS[j])
    assert_close_9g(tq["value"], float(np.abs(tau[i, j])), extra=float(etau.max()))
    assert tq["limit"] == tau_max[j]
    strict = (ratio > 1 + 1e-9 + rel_round).any(axis=1).sum()
    loose = (ratio > 1 + 1e-9 - rel_round).any(axis=1).sum()
    assert strict <= tq["violations"] <= loose, (tq["violations"], strict, loose)
    assert tq["passed"] is (tq["violations"] == 0)

    # joint_velocity: the worst |dq|/dq_max of the executed motion, times that joint's limit; the motion
    # is executable, so it passes, and the demand (what following exactly would need) is beside it.
    vratio = np.abs(dq) / dq_max
    jv = checks["joint_velocity"]
    vround = float((edq / dq_max).max())
    i, j = np.unravel_index(int(vratio.argmax()), vratio.shape)
    facts = (
        f"joint_velocity reports {jv['value']} rad/s of {jv['limit']} ({jv['joint']}, "
        f"margin {jv['margin']}, passed {jv['passed']}, {jv['violations']} violations); the joints CSV has "
        f"its worst |dq|/dq_max = {vratio[i, j]!r} ({ARM_JOINTS[j]}, row {i}, {dq[i, j]!r} rad/s)"
    )
    assert jv["limit"] == dq_max[ARM_JOINTS.index(jv["joint"])], facts
    assert abs(jv["value"] / jv["limit"] - vratio.max()) <= 1e-8 + vround, facts
    assert jv["passed"] and jv["violations"] == 0, facts
    assert [d["joint"] for d in jv["details"]["demand"]] == list(ARM_JOINTS)
    # A failing verdict names its cause: an interval of the residual or tracking error, with causes.
    if any_failed:
        failing = {c["id"] for c in report["checks"] if not c["passed"]}
        for cid in failing & {"ik_residual", "tracking_error"}:
            assert checks[cid]["details"]["intervals"], cid
            assert all(iv["causes"] for iv in checks[cid]["details"]["intervals"]), cid


REAL_LOGS = (
    ("pyomeca_markers.csv", ("--markers", "Daphnee:STYLr,Daphnee:INDEX,Daphnee:LATH")),
    (
        "pyomeca_markers.csv",
        (
            "--markers",
            "Daphnee:STYLr,Daphnee:INDEX,Daphnee:LATH",
            "--set",
            "retarget.mirror=true",
            "--scale",
            "0.3",
        ),
    ),
    ("tf_example.bag", ()),
    ("tf_example_ros2", ()),
    ("nav2_turtlebot.mcap", ("--topic", "/odom")),
    ("nav2_turtlebot.mcap", ("--topic", "/amcl_pose")),
    # 889 s: at 200 Hz to keep the suite short (the joint motion's limits hold at any step).
    ("ROS_example.bag", ("--topic", "groundtruth", "--set", "upsample.rate_hz=200")),
)


@pytest.mark.slow
@pytest.mark.parametrize("name, select", REAL_LOGS, ids=lambda x: x if isinstance(x, str) else " ".join(x))
def test_real_recordings_give_an_executable_joint_motion(
    name: str, select: tuple[str, ...], panda: pin.Model, tmp_path: Path
) -> None:
    """Robot odometry, mocap and a human arm, reachable or not: the arm never breaks a limit."""
    from conftest import realdata

    joints, report_path = tmp_path / "j.csv", tmp_path / "r.json"
    code, _, err = run_cli(
        "verify-limits", realdata(name), *select, "--joints-out", joints, "--report", report_path, "--quiet"
    )
    assert code in (0, 1), err
    t, q, _, tau = read_joints_csv(joints)
    assert_executable(
        t, q, tau, panda, stride=97, period_ns=PERIOD_NS * (5 if "upsample.rate_hz=200" in select else 1)
    )
    report = json.loads(report_path.read_text())
    checks = checks_by_id(report)
    for cid in ("joint_position", "joint_velocity", "joint_acceleration", "joint_jerk"):
        assert checks[cid]["passed"], (cid, checks[cid])


def test_verify_limits_cases_cover_pass_and_fail(tmp_path: Path) -> None:
    """The gentle logs pass and the aggressive ones fail (else the test above proves less)."""
    codes = {}
    for case in VERIFY_CASES:
        log = write_log(verify_spec(case), tmp_path)
        codes[case.name] = run_cli("verify-limits", log.path, *log.select, "--quiet")[0]
    assert codes == {c.name: 0 if c.name.startswith("gentle") else 1 for c in VERIFY_CASES}, codes


# ------------------------------------------------------------------------------------------------
# 3. Broken inputs through the CLI


def assert_bad_input(path: Path, *select: str, tmp: Path) -> None:
    """``info`` and ``upsample`` both: exit 3, one line naming the file, no traceback, no output."""
    out = tmp / "never.csv"
    for args in (("info", path, *select), ("upsample", path, *select, "-o", out)):
        code, stdout, err = run_cli(*args)
        assert code == 3, (args[0], code, stdout, err)
        lines = err.strip().splitlines()
        assert len(lines) == 1, err
        assert lines[0].startswith("mirrorkit: error: "), err
        assert path.name in lines[0], err
        assert "Traceback" not in err + stdout
        assert not out.exists()


def _hand(rate_hz: float = 30, duration_s: float = 2.0, seed: int = 5) -> tuple[np.ndarray, ...]:
    t, p, q = motion.reach_and_grasp(rate_hz, duration_s=duration_s, seed=seed)
    return t + ROS_EPOCH_NS, p, q


def test_truncated_ros1_bag_is_bad_input(tmp_path: Path) -> None:
    t, p, q = _hand(duration_s=4.0)
    full = writers_ros.write_ros1_bag(tmp_path / "full.bag", "/hand/pose", "PoseStamped", t, p, q)
    data = full.read_bytes()
    for fraction in (0.3, 0.7):
        cut = tmp_path / f"cut{int(fraction * 100)}.bag"
        cut.write_bytes(data[: int(len(data) * fraction)])
        assert_bad_input(cut, tmp=tmp_path)


def test_truncated_mcap_is_bad_input(tmp_path: Path) -> None:
    t, p, q = _hand(duration_s=4.0)
    full = writers_ros.write_mcap_ros2(tmp_path / "full.mcap", "/hand/pose", "PoseStamped", t, p, q)
    data = full.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) // 2])
    assert_bad_input(cut, tmp=tmp_path)


def test_zero_quaternion_everywhere_is_bad_input(tmp_path: Path) -> None:
    t, p, _ = _hand()
    bag = writers_ros.write_ros1_bag(
        tmp_path / "zero_q.bag", "/hand/pose", "PoseStamped", t, p, np.zeros((t.size, 4))
    )
    assert_bad_input(bag, tmp=tmp_path)


def test_all_occluded_markers_is_bad_input(tmp_path: Path) -> None:
    n = 100
    markers = {name: np.full((n, 3), np.nan) for name in ("WRA", "WRB", "KNU")}
    path = writers_vicon.write_nexus_markers_csv(tmp_path / "occluded.csv", None, markers, rate_hz=100)
    assert_bad_input(path, "--markers", "WRA,WRB,KNU", tmp=tmp_path)


def test_all_lost_tracker_object_is_bad_input(tmp_path: Path) -> None:
    _, p, q = motion.reach_and_grasp(100, duration_s=1.0)
    path = writers_vicon.write_tracker_csv(
        tmp_path / "lost.csv", None, p, q, np.zeros(p.shape[0], dtype=bool)
    )
    assert_bad_input(path, tmp=tmp_path)


def test_millimetres_written_as_metres_is_bad_input(tmp_path: Path) -> None:
    t, p, q = _hand()
    bag = writers_ros.write_ros1_bag(tmp_path / "in_mm.bag", "/hand/pose", "PoseStamped", t, p * 1000.0, q)
    assert_bad_input(bag, tmp=tmp_path)
    ros2 = writers_ros.write_ros2_bag(tmp_path / "in_mm_ros2", "/hand/pose", "PoseStamped", t, p * 1000.0, q)
    assert_bad_input(ros2, tmp=tmp_path)


def test_nan_in_every_sample_is_bad_input(tmp_path: Path) -> None:
    t, p, q = _hand()
    bag = writers_ros.write_ros1_bag(
        tmp_path / "all_nan.bag", "/hand/pose", "PoseStamped", t, np.full_like(p, np.nan), q
    )
    assert_bad_input(bag, tmp=tmp_path)


def test_corrupt_sqlite_ros2_bag_is_bad_input(tmp_path: Path) -> None:
    t, p, q = _hand()
    bag = writers_ros.write_ros2_bag(tmp_path / "corrupt", "/hand/pose", "PoseStamped", t, p, q)
    db = next(bag.glob("*.db3"))
    with sqlite3.connect(db) as con:  # messages cut short: the CDR payload no longer holds a pose
        con.execute("UPDATE messages SET data = substr(data, 1, 20)")
    assert_bad_input(bag, tmp=tmp_path)


def test_empty_inputs_are_bad_input(tmp_path: Path) -> None:
    t, p, q = _hand()
    bag = writers_ros.write_ros1_bag(
        tmp_path / "no_messages.bag", "/hand/pose", "PoseStamped", t[:0], p[:0], q[:0]
    )
    assert_bad_input(bag, tmp=tmp_path)
    csv = writers_vicon.write_nexus_segments_csv(tmp_path / "no_rows.csv", None, p[:0], q[:0], rate_hz=100)
    assert_bad_input(csv, "--subject", "Hand", tmp=tmp_path)
    (tmp_path / "empty.csv").write_bytes(b"")
    assert_bad_input(tmp_path / "empty.csv", tmp=tmp_path)


def test_broken_upsampled_csv_is_bad_input_for_verify_limits(tmp_path: Path) -> None:
    """A command CSV is taken as it is by verify-limits: a NaN cell or a cut row must stop it."""
    t, p, q = _hand(duration_s=1.0)
    bag = writers_ros.write_ros1_bag(tmp_path / "hand.bag", "/hand/pose", "PoseStamped", t, p, q)
    assert run_cli("upsample", bag, "-o", tmp_path / "command.csv", "--quiet")[0] == 0
    lines = (tmp_path / "command.csv").read_text().splitlines()
    nan_cell = list(lines)
    cells = nan_cell[100].split(",")
    cells[5] = "nan"
    nan_cell[100] = ",".join(cells)
    cut_row = [*lines[:-1], lines[-1][:20]]
    for name, content in (("nan_cell.csv", nan_cell), ("cut_row.csv", cut_row)):
        path = tmp_path / name
        path.write_text("\n".join(content) + "\n")
        assert_bad_input(path, tmp=tmp_path)
        report = tmp_path / f"{name}.json"
        code, _, err = run_cli("verify-limits", path, "--report", report)
        assert code == 3, err
        lines_err = err.strip().splitlines()
        assert len(lines_err) == 1 and lines_err[0].startswith("mirrorkit: error: ") and name in err, err
        assert not report.exists()


def _findings(path: Path, *select: str) -> list[dict]:
    code, out, err = run_cli("info", path, *select, "--json")
    assert code == 0, err
    return json.loads(out)["findings"]


def assert_repaired(path: Path, *select: str, tmp: Path, codes: set[str]) -> list[dict]:
    """A log with a few bad samples: upsample works (exit 0) and ``info --json`` reports it."""
    out = tmp / f"{path.name}.npz"
    code, _, err = run_cli("upsample", path, *select, "-o", out)
    assert code == 0, err
    assert "Traceback" not in err
    with np.load(out) as f:
        assert np.isfinite(f["p"]).all() and np.isfinite(f["q"]).all()
    findings = _findings(path, *select)
    found = {f["code"] for f in findings}
    assert found & codes, f"none of {sorted(codes)} in the findings {sorted(found)}"
    return findings


def test_a_few_nan_samples_in_a_bag_are_repaired(tmp_path: Path) -> None:
    t, p, q = _hand()
    p, q = p.copy(), q.copy()
    p[[5, 17], 1] = np.nan
    q[30, 2] = np.nan
    bag = writers_ros.write_ros1_bag(tmp_path / "few_nan.bag", "/hand/pose", "PoseStamped", t, p, q)
    assert_repaired(bag, tmp=tmp_path, codes={"non_finite_pose", "non_finite", "invalid_samples"})


def test_a_nan_cell_in_a_nexus_csv_is_repaired(tmp_path: Path) -> None:
    _, p, q = motion.reach_and_grasp(100, duration_s=2.0, seed=7)
    path = writers_vicon.write_nexus_segments_csv(tmp_path / "nan_cell.csv", None, p, q, rate_hz=100)
    lines = path.read_bytes().decode().split("\r\n")
    start = next(i for i, line in enumerate(lines) if line.startswith("Segments")) + 5
    for k in (start + 10, start + 40):
        cells = lines[k].split(",")
        cells[3] = "NaN"  # RX of the row
        lines[k] = ",".join(cells)
    path.write_bytes("\r\n".join(lines).encode())
    assert_repaired(path, "--subject", "Hand", tmp=tmp_path, codes={"non_finite_cells", "non_finite"})


def test_a_zero_quaternion_sample_is_repaired(tmp_path: Path) -> None:
    t, p, q = _hand()
    q = q.copy()
    q[[8, 9]] = 0.0
    bag = writers_ros.write_ros1_bag(tmp_path / "one_zero_q.bag", "/hand/pose", "PoseStamped", t, p, q)
    assert_repaired(bag, tmp=tmp_path, codes={"zero_quaternion"})


def test_math_helpers_agree_with_known_rotations() -> None:
    """The checks above rest on these helpers: keep them honest too."""
    a = qexp(np.array([0.0, 0.0, 0.3]))
    b = qexp(np.array([0.0, 0.0, 0.5]))
    assert math.isclose(float(rotation_angle(a, b)), 0.2, rel_tol=1e-12)
    assert math.isclose(float(rotation_angle(a, -b)), 0.2, rel_tol=1e-12)
    np.testing.assert_allclose(relative_rotvec(a, b), [0.0, 0.0, 0.2], atol=1e-15)
    assert half_ulp12(np.array([1.0]))[0] == pytest.approx(5e-12, rel=1e-3)
    assert half_ulp12(np.array([0.0123]))[0] == pytest.approx(5e-14, rel=1e-3)
    x = np.random.default_rng(0).normal(size=1000) * 10.0 ** np.random.default_rng(1).integers(-8, 8, 1000)
    printed = np.array([float(f"{v:.12g}") for v in x])
    assert (np.abs(printed - x) <= half_ulp12(printed)).all()
