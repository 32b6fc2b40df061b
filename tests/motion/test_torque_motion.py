"""Torques in the joint motion (``[ik] torque_limits``): the projection of a step onto the torque
window (checked by its optimality conditions, independently of the solver), and the motion's
torques recomputed by Pinocchio's RNEA from the backward differences of ``--joints-out`` (payload
included): no sample beyond the effort or the torque-rate limits, on the fixtures, the real
recordings and random logs."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import scipy.optimize
from click.testing import CliRunner
from conftest import FIXTURES

from mirrorkit.cli.main import cli
from mirrorkit.kernels import ik as _ik_kernel
from mirrorkit.robot.model import Robot, load_robot


@pytest.fixture(scope="module")
def panda() -> Robot:
    return load_robot("panda")


def _mass(robot: Robot, q: np.ndarray) -> np.ndarray:
    mass = pin.crba(robot.model, robot.new_data(), q)
    return np.triu(mass) + np.triu(mass, 1).T


@pytest.mark.parametrize("seed", range(40))
def test_the_projection_is_the_nearest_point_of_box_and_window(panda: Robot, seed: int) -> None:
    """Feasible: within the box exactly and the window to its tolerance; optimal: x0 − x is a
    non-negative combination of the normals of the active constraints (KKT, by NNLS)."""
    rng = np.random.default_rng(seed)
    n = panda.nq
    mass = _mass(panda, rng.uniform(panda.limits.q_min, panda.limits.q_max))
    lo, hi = -rng.uniform(0.1, 8.0, n), rng.uniform(0.1, 8.0, n)  # the box holds 0 (the brake's δ)
    centre = rng.uniform(-0.5, 0.5, n)
    low, high = centre - rng.uniform(0.05, 1.0, n), centre + rng.uniform(0.05, 1.0, n)
    inside = lo + rng.uniform(0.2, 0.8, n) * (hi - lo)
    window_holds_a_point = np.all((mass @ inside >= low) & (mass @ inside <= high))
    x0 = rng.normal(0.0, 5.0, n)
    x = x0.copy()
    ok = _ik_kernel.project_torque(x, lo, hi, mass, low, high, np.empty(4 * n))
    assert np.all(x >= lo) and np.all(x <= hi)
    tol = 1e-6
    if window_holds_a_point:
        assert ok
    if not ok:
        return
    w = mass @ x
    assert np.all(w <= high + tol) and np.all(w >= low - tol)
    normals, active = [], []
    for j in range(n):
        if x[j] >= hi[j] - 1e-9:
            normals.append(np.eye(n)[j])
        if x[j] <= lo[j] + 1e-9:
            normals.append(-np.eye(n)[j])
    for i in range(n):
        if w[i] >= high[i] - tol:
            normals.append(mass[i])
        if w[i] <= low[i] + tol:
            normals.append(-mass[i])
        active.append(i)
    if not normals:
        np.testing.assert_allclose(x, x0, atol=1e-9)
        return
    mu, residual = scipy.optimize.nnls(np.array(normals).T, x0 - x)
    assert residual <= 1e-5 * (1.0 + np.linalg.norm(x0 - x)), (residual, mu)


def _run(*args: str | Path) -> int:
    result = CliRunner().invoke(cli, ["verify-limits", *map(str, args)])
    assert result.exit_code in (0, 1), result.output
    return result.exit_code


def _audit(robot: Robot, joints: Path) -> tuple[float, float]:
    """The worst |τ|/τ_max and |Δτ/Δt|/τ̇_max, RNEA of the backward differences of a joints file."""
    rows = np.loadtxt(joints, delimiter=",", skiprows=1)
    t, q = rows[:, 0], rows[:, 1 : robot.nq + 1]
    h = float(np.diff(t).mean()) * 1e-9
    dq = np.vstack([np.zeros((1, robot.nq)), np.diff(q, axis=0) / h])
    ddq = np.vstack([np.zeros((1, robot.nq)), np.diff(dq, axis=0) / h])
    pool = pin.ModelPool(robot.model, 2)
    tau = np.asarray(pin.rneaInParallel(2, pool, q.T.copy(), dq.T.copy(), ddq.T.copy())).T
    rate = np.diff(tau, axis=0) / h
    # The file's 12 digits: q to 5e-13 rad, so the recomputed q̈ to ~2e-6 rad/s² and τ to ~1e-5 N·m.
    slack = 1e-4
    effort = float(np.max((np.abs(tau) - slack) / robot.limits.tau_max))
    assert robot.limits.dtau_max is not None
    torque_rate = float(np.max((np.abs(rate) - slack / h) / robot.limits.dtau_max))
    return effort, torque_rate


TORQUES_ON = "[ik]\ntorque_limits = true\n"


@pytest.mark.parametrize(
    "log, select",
    [
        ("hand_nexus.csv", ("--subject", "Hand")),
        ("hand_nexus.csv", ("--subject", "Hand", "--config", "demo.toml")),
        ("hand_ros1.bag", ()),
        ("hand_motive.csv", ("--subject", "Hand")),
        ("hand_odom.mcap", ()),
    ],
)
def test_fixtures_move_within_the_torque_limits(log: str, select: tuple[str, ...], tmp_path: Path) -> None:
    config = tmp_path / "c.toml"
    extra = (FIXTURES / "demo.toml").read_text() if "demo.toml" in select else ""
    config.write_text(extra + TORQUES_ON)
    select = tuple(s for s in select if s not in ("--config", "demo.toml"))
    _run(
        FIXTURES / log,
        *select,
        "--config",
        config,
        "--joints-out",
        tmp_path / "j.csv",
        "--report",
        tmp_path / "r.json",
    )
    robot = load_robot("panda")
    effort, rate = _audit(robot, tmp_path / "j.csv")
    assert effort <= 1.0 and rate <= 1.0, (effort, rate)
    report = json.loads((tmp_path / "r.json").read_text())
    checks = {c["id"]: c for c in report["checks"]}
    assert checks["joint_torque"]["passed"] and checks["torque_rate"]["passed"]
    assert checks["joint_torque"].get("held_by_motion") and checks["torque_rate"].get("held_by_motion")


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
    ("nav2_turtlebot.mcap", ("--topic", "/odom")),
    ("nav2_turtlebot.mcap", ("--topic", "/amcl_pose")),
    ("ROS_example.bag", ("--topic", "groundtruth", "--set", "upsample.rate_hz=200")),
)


@pytest.mark.slow
@pytest.mark.parametrize("name, select", REAL_LOGS, ids=lambda x: x if isinstance(x, str) else " ".join(x))
def test_real_recordings_move_within_the_torque_limits(
    name: str, select: tuple[str, ...], panda: Robot, tmp_path: Path
) -> None:
    """The logs where the brake or the command asked for 4,000–35,000 N·m/s: none beyond 1,000."""
    from conftest import realdata

    config = tmp_path / "c.toml"
    config.write_text(TORQUES_ON)
    _run(realdata(name), *select, "--config", config, "--joints-out", tmp_path / "j.csv", "--quiet")
    effort, rate = _audit(panda, tmp_path / "j.csv")
    assert effort <= 1.0 and rate <= 1.0, (effort, rate)


@pytest.mark.parametrize("seed", [3, 4, 22, 31])
def test_random_logs_move_within_the_torque_limits(seed: int, panda: Robot, tmp_path: Path) -> None:
    """Random hand motions (jumps, gaps, noise, fast turns) as real writers write them."""
    from test_safety_independent import random_spec, write_log

    log = write_log(random_spec(np.random.default_rng(seed), seed), tmp_path)
    config = tmp_path / "c.toml"
    config.write_text(TORQUES_ON)
    _run(log.path, *log.select, "--config", config, "--joints-out", tmp_path / "j.csv", "--quiet")
    effort, rate = _audit(panda, tmp_path / "j.csv")
    assert effort <= 1.0 and rate <= 1.0, (effort, rate)


def test_with_a_payload_the_motion_keeps_the_torque_limits(tmp_path: Path) -> None:
    """3 kg at the tool: the motion keeps both limits, recomputed on the model with the body
    appended (independently of the payload code)."""
    from test_payload import _appended

    from mirrorkit.robot.payload import Payload

    config = tmp_path / "c.toml"
    config.write_text(TORQUES_ON)
    load = ("--payload-mass", "3", "--payload-com", "0,0,0.08")
    _run(
        FIXTURES / "hand_nexus.csv",
        "--subject",
        "Hand",
        *load,
        "--config",
        config,
        "--joints-out",
        tmp_path / "j.csv",
    )
    bare = load_robot("panda")
    loaded = load_robot("panda", payload=Payload(3.0, (0.0, 0.0, 0.08)))
    appended = Robot(**{**vars(loaded), "model": _appended(bare, Payload(3.0, (0.0, 0.0, 0.08)))})
    effort, rate = _audit(appended, tmp_path / "j.csv")
    assert effort <= 1.0 and rate <= 1.0, (effort, rate)
    # Without the payload in the model the same motion's torques would differ: the check is not vacuous.
    assert _audit(bare, tmp_path / "j.csv") != (effort, rate)


@pytest.mark.slow
def test_where_the_torque_rate_holds_the_arm_the_report_names_it(tmp_path: Path) -> None:
    """A torque-rate limit of 200 N·m/s on the default options: the arm falls behind, and the
    residual's causes name the joint and the torque-rate limit. So low a limit is beyond what the
    motion keeps everywhere (box and window can fail to meet, docs/algorithm.md §7): the check then
    fails as any check does, and is not said to be held."""
    config = tmp_path / "c.toml"
    config.write_text(TORQUES_ON + "[limits]\ndtau_max = 200.0\n")
    code = _run(
        FIXTURES / "hand_nexus.csv", "--subject", "Hand", "--config", config, "--report", tmp_path / "r.json"
    )
    assert code == 1
    report = json.loads((tmp_path / "r.json").read_text())
    checks = {c["id"]: c for c in report["checks"]}
    causes = [x for iv in checks["ik_residual"]["details"]["intervals"] for x in iv["causes"]]
    assert any(x.get("limit") == "torque-rate" and x["joint"].startswith("panda_joint") for x in causes), (
        causes
    )
    rate = checks["torque_rate"]
    assert rate.get("held_by_motion", False) is rate["passed"]
    assert rate["value"] < 1.1 * 200.0  # within 10 % where it fails (2,706 N·m/s without the torques)
