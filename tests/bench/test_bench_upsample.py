"""The up-sampler's kernel: ns per 1 kHz output pose (position + orientation, filtered SLERP),
against the budget of 150 ns, and side by side with scipy's ``Slerp`` evaluated on the same output
grid (orientation only, no limits), which it must beat by 5×."""

from __future__ import annotations

import numpy as np
from benchutil import best_of, report
from reference_upsample import paper_signal
from scipy.spatial.transform import Rotation, Slerp

from mirrorkit.core import quat
from mirrorkit.upsampling.params import UpsampleParams
from mirrorkit.upsampling.upsampler import Upsampler, upsample

SECONDS = 600.0  # ten minutes of a 30 Hz hand: 600,000 output poses
CHUNK = 30  # input samples per feed (1 s): output buffers stay small and warm, as in streaming
BUDGET_NS = 150.0
SCIPY_FACTOR = 5.0


def kernel_ns_per_pose(params: UpsampleParams, repeat: int = 5) -> tuple[float, int]:
    """Best over ``repeat`` runs of the time in the compiled kernel per output pose [ns]."""
    s = paper_signal(30.0, SECONDS, scale=0.3)
    best, n = np.inf, 0
    for _ in range(repeat):
        ups = Upsampler(params)
        n = sum(len(ups.feed(s.take(slice(i, i + CHUNK)))) for i in range(0, len(s), CHUNK))
        best = min(best, ups.kernel_s / n * 1e9)
    return best, n


def test_kernel_per_pose_and_against_scipy_slerp() -> None:
    s = paper_signal(30.0, SECONDS, scale=0.3)
    upsample(s.take(slice(0, 60)))  # compile (or load from the cache) outside the timing
    fs_ns, n = kernel_ns_per_pose(UpsampleParams())
    franka_ns, _ = kernel_ns_per_pose(UpsampleParams.from_profile("franka"))
    slerp_ns, _ = kernel_ns_per_pose(UpsampleParams(method="slerp"))

    grid = s.t_ns[0] + np.arange(n, dtype=np.int64) * 1_000_000
    t_in, t_out = s.t_ns * 1e-9, grid[grid <= s.t_ns[-1]] * 1e-9
    rotations = Rotation.from_quat(quat.to_xyzw(s.q))

    def scipy_slerp() -> None:
        quat.from_xyzw(Slerp(t_in, rotations)(t_out).as_quat())

    scipy_ns = best_of(scipy_slerp, repeat=5) / t_out.size * 1e9
    total_s = best_of(lambda: upsample(s), repeat=1)
    report(
        "upsample",
        kernel_ns_per_pose=fs_ns,
        franka_kernel_ns_per_pose=franka_ns,
        slerp_only_kernel_ns_per_pose=slerp_ns,
        scipy_slerp_ns_per_pose=scipy_ns,
        speedup_vs_scipy=scipy_ns / fs_ns,
        upsample_total_ns_per_pose=total_s / n * 1e9,
        poses=str(n),
    )
    assert fs_ns <= BUDGET_NS
    assert franka_ns <= BUDGET_NS
    assert scipy_ns >= SCIPY_FACTOR * fs_ns
