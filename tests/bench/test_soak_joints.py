"""Soak of the executable joint motion (issue 8): random 1 kHz tool targets through
``mirrorkit.motion.ik.solve_ik`` and zero joint-limit violations by the independent recomputation
(``joint_check``), then the ``--joints-out`` files of whole ``verify-limits`` runs.

The targets (``soak.joint_case``): gentle, fast, unreachable and limit-grazing motions, random jumps,
measurement noise, starts at home, near it or anywhere within the limits; the Panda with the
``franka`` profile, the xarm7 and the UR5 with their URDF limits and the default acceleration and
jerk limits; with and without ``position_margin_rad``; default and random IK parameters.

``MIRRORKIT_SOAK_JOINT_LOGS`` sets the count (default 1,000; ``make soak``: 30,000).
"""

from __future__ import annotations

import json
import resource
import subprocess
import sys
import time
from pathlib import Path

import motion
import writers_vicon
from benchutil import report
from joint_check import KINDS, Limits, check, rounding_bounds
from soak import JointSoakResult, env_count, joint_worker, run_parallel
from test_safety_independent import half_ulp12, read_joints_csv

LOGS = env_count("MIRRORKIT_SOAK_JOINT_LOGS", 1_000)
ROOT = Path(__file__).resolve().parents[2]
REALDATA = ROOT.parent / "shared" / "realdata"
MIRRORKIT = str(Path(sys.executable).parent / "mirrorkit")


def _children_cpu_s() -> float:
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime


def test_soak_joint_motion() -> None:
    began, cpu0 = time.perf_counter(), _children_cpu_s()
    total = JointSoakResult()
    for part in run_parallel(joint_worker, LOGS, chunk=25):
        total.add(part)
    wall, cpu = time.perf_counter() - began, _children_cpu_s() - cpu0
    t = total.tally
    report(
        "joint motion soak",
        logs=str(t.motions),
        samples=str(t.samples),
        violations=str(t.total),
        **{f"{k}_violations": str(t.violations[k]) for k in KINDS},
        **{f"worst_{k}_ratio": t.worst[k] for k in KINDS if k != "position"},
        closest_to_position_limit_rad=t.closest_rad,
        margin_violations=str(total.margin_violations),
        largest_excess_over_margin_rad=total.margin_excess_rad,
        samples_held_by_a_limit=str(total.held),
        logs_unreached=str(total.unreached),
        max_residual_mm=total.max_residual_mm,
        kinds=json.dumps(total.by_kind, sort_keys=True),
        robots=json.dumps(total.by_robot, sort_keys=True),
        errors=str(len(total.errors)),
        logs_with_infinite_condition_number=str(len(total.infinite_condition)),
        first_such_seeds=",".join(map(str, sorted(total.infinite_condition)[:5])),
        ik_us_per_sample=total.ik_seconds / max(t.samples, 1) * 1e6,
        wall_s=wall,
        cpu_s=cpu,
    )
    assert not total.errors, total.errors[:5]
    assert t.motions == LOGS
    assert t.total == 0, f"{t.violations}; first: {t.first}"
    assert total.margin_violations == 0, total.margin_first
    # The soak reaches the limits it checks: joints held at each kind of bound, far targets.
    assert total.held > 0 and total.unreached > 0


def _cli_logs(tmp: Path) -> list[tuple[str, list[str]]]:
    """Whole verify-limits runs: the real capture (when ../shared/realdata is there), the demo, and a
    fast log (the fixture motion three times as large) on the three robots."""
    runs: list[tuple[str, list[str]]] = []
    pyomeca = REALDATA / "pyomeca_markers.csv"
    if pyomeca.exists():
        markers = ["--markers", "Daphnee:STYLr,Daphnee:INDEX,Daphnee:LATH"]
        runs.append(("pyomeca", [str(pyomeca), *markers]))
        runs.append(("pyomeca mirror 0.3", [str(pyomeca), *markers, "--mirror", "--scale", "0.3"]))
    demo = [
        str(ROOT / "fixtures" / "hand_nexus.csv"),
        "--subject",
        "Hand",
        "--config",
        str(ROOT / "fixtures" / "demo.toml"),
    ]
    runs.append(("demo", demo))
    _, p, q = motion.reach_and_grasp(100, duration_s=6.0, seed=7)
    fast = writers_vicon.write_nexus_segments_csv(
        tmp / "fast.csv", None, 3.0 * (p - p[0]) + p[0], q, with_devices_block=False
    )
    runs.append(("fast x3 panda", [str(fast), "--v-max", "3", "--omega-max", "6"]))
    for robot in ("xarm7", "ur5"):
        runs.append((f"demo {robot}", [*demo, "--robot", robot]))
        runs.append((f"fast x3 {robot}", [str(fast), "--v-max", "3", "--omega-max", "6", "--robot", robot]))
    return runs


def test_joints_out_of_verify_limits_runs_within_limits(tmp_path: Path) -> None:
    """The written ``--joints-out`` CSV, recomputed: within every limit but for the file's rounding."""
    for name, args in _cli_logs(tmp_path):
        joints, rep = tmp_path / "j.csv", tmp_path / "r.json"
        cmd = [
            MIRRORKIT,
            "verify-limits",
            *args,
            "--quiet",
            "--force",
            "--joints-out",
            str(joints),
            "--report",
            str(rep),
        ]
        done = subprocess.run(cmd, capture_output=True, text=True, check=False)
        assert done.returncode in (0, 1), (name, done.stderr)
        r = json.loads(rep.read_text())
        lim = Limits.of(r["robot"]["limits"])
        t, q, _, _ = read_joints_csv(joints, n=len(r["robot"]["joints"]))
        eq = half_ulp12(q)
        found = check(t, q, lim, eq=eq, label=name)
        exact = check(t, q, lim, label=name)  # as if the file's digits were exact
        report(
            f"joints-out {name}",
            samples=str(t.size),
            passed=str(r["passed"]),
            violations=str(found.total),
            without_rounding_allowance=str(exact.total),
            **{f"worst_{k}_ratio": found.worst[k] for k in KINDS if k != "position"},
            closest_to_position_limit_rad=found.closest_rad,
            largest_jerk_rounding=float(rounding_bounds(t, eq)[2].max()),
        )
        assert found.total == 0, f"{name}: {found.violations}; first: {found.first}"


TORQUE_LOGS = env_count("MIRRORKIT_SOAK_TORQUE_LOGS", 300)


def test_soak_joint_motion_with_torques() -> None:
    """The joint soak's cases on the Panda with ``[ik] torque_limits`` (the default): zero samples
    beyond the joint, effort or torque-rate limits by Pinocchio's RNEA of the backward differences.
    ``MIRRORKIT_SOAK_TORQUE_LOGS`` sets the seeds (default 300; a third are Panda cases)."""
    from soak import TorqueSoakResult, torque_worker

    began, cpu0 = time.perf_counter(), _children_cpu_s()
    total = TorqueSoakResult()
    for part in run_parallel(torque_worker, TORQUE_LOGS, chunk=10):
        total.add(part)
    t = total.tally
    report(
        "joint motion soak with torques",
        logs=str(total.motions),
        samples=str(total.samples),
        joint_limit_violations=str(t.total),
        effort_violations=str(total.effort_violations),
        torque_rate_violations=str(total.rate_violations),
        worst_effort_ratio=total.worst_effort,
        worst_torque_rate_ratio=total.worst_rate,
        samples_held_by_a_torque=str(total.held),
        errors=str(len(total.errors)),
        ik_us_per_sample=total.ik_seconds / max(total.samples, 1) * 1e6,
        wall_s=time.perf_counter() - began,
        cpu_s=_children_cpu_s() - cpu0,
    )
    assert not total.errors, total.errors[:5]
    assert t.total == 0, f"{t.violations}; first: {t.first}"
    assert total.effort_violations == 0, total.first
    # Measured, not proven (docs/algorithm.md §7): with the brakes planned at the full acceleration
    # and the per-joint share of the torque rate only, 17 of 1,000 hard Panda logs went beyond; with
    # BRAKE_ACCELERATION_SHARE and BRAKES_TOGETHER_SHARE, 0 of 10,000 (30,000 seeds).
    assert total.rate_violations == 0, total.first
    assert total.held > 0
