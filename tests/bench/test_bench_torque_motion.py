"""Torques in the joint motion (issue 22): its speed on a 20-minute log, and the motion side by side
with the one without them on pyomeca and the demo (worst torque rate, worst torque, IK residual,
the simulated arm's lag), each recomputed by Pinocchio's RNEA of the backward differences of
``--joints-out``; and the projection against daqp.

The speed: ``verify-limits LOG --config demo.toml [+ [ik] torque_limits = false] --no-advice --quiet``
in a fresh process, warm numba caches, alternating, ``REPEAT`` times each; wall clock and CPU time
(user + sys) as medians, the target (≥ 60× real time) on the fastest wall-clock run.
"""

from __future__ import annotations

import json
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from benchutil import ROOT, report
from test_bench_pipeline import _long_log

MINUTES = 20.0
REPEAT = 3
LAUNCH = [sys.executable, "-c", "from mirrorkit.cli.main import main; main()"]
REALDATA = ROOT.parent / "shared" / "realdata"
TORQUES = "\n[ik]\ntorque_limits = true\n"
NO_TORQUES = "\n[ik]\ntorque_limits = false\n"  # the default is on since issue 22


def _run(args: list[str]) -> tuple[float, float]:
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    began = time.perf_counter()
    done = subprocess.run(args, capture_output=True, text=True, check=False)
    wall = time.perf_counter() - began
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    assert done.returncode in (0, 1), done.stderr
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def _configs(tmp: Path) -> dict[str, Path]:
    demo = (ROOT / "fixtures" / "demo.toml").read_text()
    (tmp / "off.toml").write_text(demo + NO_TORQUES)
    (tmp / "on.toml").write_text(demo + TORQUES)
    return {"without torques": tmp / "off.toml", "with torques": tmp / "on.toml"}


def test_verify_limits_twenty_minutes_with_torques(tmp_path: Path) -> None:
    log = _long_log(tmp_path / "twenty.csv", MINUTES)
    configs = _configs(tmp_path)
    args = {
        name: [
            *LAUNCH,
            "verify-limits",
            str(log),
            "--config",
            str(c),
            "--no-advice",
            "--quiet",
            "--force",
            "--report",
            str(tmp_path / "r.json"),
        ]
        for name, c in configs.items()
    }
    for cmd in args.values():
        _run(cmd)  # warm the caches
    runs: dict[str, list[tuple[float, float]]] = {k: [] for k in args}
    for _ in range(REPEAT):
        for name, cmd in args.items():
            runs[name].append(_run(cmd))
    for name, r in runs.items():
        report(
            f"verify-limits {MINUTES:g} min --no-advice, {name}",
            median_wall_s=statistics.median(x[0] for x in r),
            fastest_wall_s=min(x[0] for x in r),
            median_cpu_s=statistics.median(x[1] for x in r),
            real_time_factor=MINUTES * 60.0 / min(x[0] for x in r),
        )
    assert MINUTES * 60.0 / min(x[0] for x in runs["with torques"]) >= 60.0


def _audit(joints: Path) -> tuple[float, float]:
    from mirrorkit.robot.model import load_robot

    robot = load_robot("panda")
    rows = np.loadtxt(joints, delimiter=",", skiprows=1)
    q = rows[:, 1:8]
    h = float(np.diff(rows[:, 0]).mean()) * 1e-9
    dq = np.vstack([np.zeros((1, 7)), np.diff(q, axis=0) / h])
    ddq = np.vstack([np.zeros((1, 7)), np.diff(dq, axis=0) / h])
    tau = np.asarray(
        pin.rneaInParallel(2, pin.ModelPool(robot.model, 2), q.T.copy(), dq.T.copy(), ddq.T.copy())
    ).T
    return float(np.abs(tau).max()), float(np.abs(np.diff(tau, axis=0)).max() / h)


def test_side_by_side_on_pyomeca_and_the_demo(tmp_path: Path) -> None:
    configs = _configs(tmp_path)
    plain = tmp_path / "plain.toml"
    plain.write_text(NO_TORQUES)
    (tmp_path / "plain_on.toml").write_text(TORQUES)
    logs: list[tuple[str, list[str], bool]] = [
        ("demo", [str(ROOT / "fixtures" / "hand_nexus.csv"), "--subject", "Hand"], True),
        (
            "hand_nexus default options",
            [str(ROOT / "fixtures" / "hand_nexus.csv"), "--subject", "Hand"],
            False,
        ),
    ]
    pyomeca = REALDATA / "pyomeca_markers.csv"
    if pyomeca.exists():
        markers = ["--markers", "Daphnee:STYLr,Daphnee:INDEX,Daphnee:LATH"]
        logs += [
            ("pyomeca", [str(pyomeca), *markers], False),
            ("pyomeca --mirror --scale 0.3", [str(pyomeca), *markers, "--mirror", "--scale", "0.3"], False),
        ]
    for name, args, demo in logs:
        for variant in ("without torques", "with torques"):
            config = (
                configs[variant]
                if demo
                else (plain if variant == "without torques" else tmp_path / "plain_on.toml")
            )
            joints, rep = tmp_path / "j.csv", tmp_path / "r.json"
            _run(
                [
                    *LAUNCH,
                    "verify-limits",
                    *args,
                    "--config",
                    str(config),
                    "--no-advice",
                    "--quiet",
                    "--force",
                    "--joints-out",
                    str(joints),
                    "--report",
                    str(rep),
                ]
            )
            checks = {c["id"]: c for c in json.loads(rep.read_text())["checks"]}
            torque, rate = _audit(joints)
            report(
                f"{name}, {variant}",
                worst_torque_rate_N_m_s=rate,
                worst_torque_N_m=torque,
                ik_residual_mm=checks["ik_residual"]["value"],
                ik_residual_samples_beyond=str(checks["ik_residual"]["violations"]),
                lag_s=checks["tracking_error"]["details"]["lag_s"],
            )


def test_projection_against_daqp() -> None:
    daqp = pytest.importorskip("daqp", reason="daqp is a bench extra (pip install -e '.[bench]')")
    from mirrorkit.kernels import ik as _ik_kernel
    from mirrorkit.robot.model import load_robot

    robot = load_robot("panda")
    data, n = robot.new_data(), robot.nq
    worst, solved = 0.0, 0
    for seed in range(2000):
        rng = np.random.default_rng(seed)
        mass = pin.crba(robot.model, data, rng.uniform(robot.limits.q_min, robot.limits.q_max))
        mass = np.triu(mass) + np.triu(mass, 1).T
        lo, hi = -rng.uniform(0.0, 8.0, n), rng.uniform(0.0, 8.0, n)
        low, high = -rng.uniform(0.01, 1.0, n), rng.uniform(0.01, 1.0, n)
        x0 = rng.normal(0.0, 5.0, n)
        x = x0.copy()
        ok = _ik_kernel.project_torque(x, lo, hi, mass, low, high, np.empty(4 * n))
        xs, _, flag, _ = daqp.solve(
            np.eye(n),
            -x0,
            mass.copy(),
            np.concatenate([hi, high]),
            np.concatenate([lo, low]),
            np.zeros(2 * n, dtype=np.intc),
        )
        assert ok == (flag == 1), seed
        if flag == 1:
            solved += 1
            worst = max(worst, float(np.abs(x - xs).max()))
    report("projection against daqp", solved=str(solved), worst_difference=worst)
    assert worst < 1e-8
