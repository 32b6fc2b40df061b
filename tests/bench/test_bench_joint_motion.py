"""The choice of joint motion, side by side with the others on the same logs (issue 8, item 1).

- **new**: ``mirrorkit.motion.ik.solve_ik``, the damped least-squares IK whose per-joint box is the viable
  interval of the next acceleration (position, velocity, acceleration, jerk; docs/algorithm.md).
- **previous**: the IK of ``benchutil.BASELINE_COMMIT`` (bb541e7: steps clamped at q̇_max·Δt, a
  position box), run from its own tree in a subprocess (``baseline_ik.py``).
- **ruckig**: per-joint Ruckig (PyPI ``ruckig``, community edition; ``Synchronization.No``, so each
  joint on its own) tracking the previous IK's output online, one 1 ms cycle per sample, with the
  velocity, acceleration and jerk limits at the same design values as the new motion (0.999×).
  Ruckig's community edition does not enforce position limits (``min_position``/``max_position``
  are ignored), so none are given.

Every method gets the same 1 kHz tool command: the command that ``verify-limits`` (this code) makes
of the pyomeca capture (default settings, and ``--mirror --scale 0.3``) and of the demo log
(``fixtures/demo.toml``), and the targets of the first soak cases (``soak.joint_case``, all three
robots). For each: samples beyond a position, velocity, acceleration or jerk limit by the independent
recomputation (``joint_check``), the largest |τ|/τ_max by Pinocchio's RNEA of the motion, the largest
residual (FK of the motion against the command), the largest tracking error of the simulated
torque-controlled arm (``mirrorkit.robot.dynamics.rollout``) against the motion, and the CPU time per
sample of a warm solve (best of 3 on the real logs; ruckig: its own loop, and with the IK it tracks; CPU time
because other jobs share this machine).

Run: ``.venv/bin/python -m pytest -q -s tests/bench/test_bench_joint_motion.py`` (needs the ``bench``
extra for ruckig). The table goes to ``out/bench_joint_motion.md``.
"""

from __future__ import annotations

import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
import pytest
from benchutil import ROOT, baseline_env, baseline_tree, report
from joint_check import KINDS, Limits, backward_differences, check
from soak import joint_case, robot

from mirrorkit.core import quat
from mirrorkit.motion.ik import solve_ik
from mirrorkit.robot.dynamics import inverse_dynamics, rollout
from mirrorkit.robot.model import Robot, forward_kinematics

ruckig = pytest.importorskip("ruckig", reason="install the bench extra: pip install -e '.[bench]'")

REALDATA = ROOT.parent / "shared" / "realdata"
MARKERS = ("Daphnee:STYLr", "Daphnee:INDEX", "Daphnee:LATH")
SOAK_CASES = 60  # seeds 0..59: 20 per robot
DESIGN = 1.0 - 1e-3  # mirrorkit.kernels.joint_limits.DESIGN_FACTOR, for Ruckig's limits
METHODS = ("new", "previous", "ruckig")


@dataclass
class Command:
    """One log's 1 kHz tool command and the new motion's inputs."""

    name: str
    robot: Robot
    t_ns: np.ndarray
    p: np.ndarray
    w: np.ndarray
    solve_kwargs: dict[str, Any]
    q_init: np.ndarray | None = None


@dataclass
class Figures:
    """One method's figures, over one log or many."""

    logs: int = 0
    samples: int = 0
    violations: dict[str, int] = field(default_factory=lambda: dict.fromkeys(KINDS, 0))
    torque_ratio: float = 0.0
    torque_log: str = ""
    residual_mm: float = 0.0
    residual_deg: float = 0.0
    tracking_mm: float = 0.0
    seconds: float = 0.0
    seconds_with_reference: float = 0.0
    errors: int = 0

    def add(self, other: Figures) -> None:
        self.logs += other.logs
        self.samples += other.samples
        for k in KINDS:
            self.violations[k] += other.violations[k]
        if other.torque_ratio > self.torque_ratio:
            self.torque_log = other.torque_log
        for name in ("torque_ratio", "residual_mm", "residual_deg", "tracking_mm"):
            setattr(self, name, max(getattr(self, name), getattr(other, name)))
        self.seconds += other.seconds
        self.seconds_with_reference += other.seconds_with_reference
        self.errors += other.errors

    def row(self, log: str, method: str) -> str:
        v = self.violations
        us = self.seconds / self.samples * 1e6
        time_text = f"{us:.2f}"
        if self.seconds_with_reference:
            time_text += f" (+ IK: {self.seconds_with_reference / self.samples * 1e6:.2f})"
        return (
            f"| {log} | {method} | {self.samples:,} | {v['position']:,} | {v['velocity']:,} | "
            f"{v['acceleration']:,} | {v['jerk']:,} | {self.torque_ratio:.2f} | {self.residual_mm:.1f} mm, "
            f"{self.residual_deg:.1f}° | {self.tracking_mm:.1f} | {time_text} |"
        )


HEADER = (
    "| log | motion | samples | samples beyond q limits | q̇ | q̈ | jerk | max \\|τ\\|/τ_max (RNEA) | "
    "max residual | max tracking error [mm] | CPU µs per sample |\n" + "|---" * 11 + "|"
)


def _verify_command(
    name: str, path: Path, selection: Any, config_path: Path | None, **calibration: Any
) -> Command:
    """The command that verify-limits makes of a log (the configuration as the CLI builds it)."""
    from mirrorkit import pipeline
    from mirrorkit.config import load_verify

    config = load_verify(config_path, {"retarget": calibration})
    run = pipeline.verify(path, selection, config)
    tr = run.trajectory
    kwargs = {
        "twist": np.hstack([tr.v, tr.w]),
        "params": config.ik,
        "position_margin_rad": config.checks.joint_margin_rad,
    }
    return Command(name, run.robot, tr.t_ns, tr.p, tr.q, kwargs)


def _commands() -> list[Command]:
    from mirrorkit.core.stream import Selection

    out = []
    pyomeca = REALDATA / "pyomeca_markers.csv"
    if pyomeca.exists():
        sel = Selection(markers=MARKERS)
        out.append(_verify_command("pyomeca", pyomeca, sel, None))
        out.append(
            _verify_command("pyomeca --mirror --scale 0.3", pyomeca, sel, None, mirror=True, scale=0.3)
        )
    demo = ROOT / "fixtures"
    out.append(
        _verify_command("demo", demo / "hand_nexus.csv", Selection(subject="Hand"), demo / "demo.toml")
    )
    for seed in range(SOAK_CASES):
        case, kw = joint_case(seed)
        solve = {k: kw[k] for k in ("twist", "params", "q_init", "position_margin_rad")}
        cmd = Command(
            f"soak {seed}", robot(case.robot), kw["t_ns"], kw["p"], kw["q_wxyz"], solve, kw["q_init"]
        )
        out.append(cmd)
    return out


def _best(fn: Any, repeat: int) -> tuple[Any, float]:
    result = fn()  # warm
    best = np.inf
    for _ in range(repeat):
        began = time.process_time()
        fn()
        best = min(best, time.process_time() - began)
    return result, float(best)


def _previous(commands: list[Command], repeat: int, tmp: Path) -> list[tuple[np.ndarray, float]]:
    """The previous IK's joint motion of each command and its best time [s], from its own tree."""
    tree = baseline_tree()
    src, dst = tmp / "commands.npz", tmp / "previous.npz"
    arrays: dict[str, Any] = {"repeat": np.array(repeat)}
    for i, c in enumerate(commands):
        arrays |= {f"robot_{i}": np.array(c.robot.name), f"t_{i}": c.t_ns, f"p_{i}": c.p, f"w_{i}": c.w}
        arrays[f"q_init_{i}"] = np.empty(0) if c.q_init is None else c.q_init
    np.savez(src, **arrays)
    script = Path(__file__).with_name("baseline_ik.py")
    subprocess.run(
        [sys.executable, str(script), str(src), str(dst)], env=baseline_env(tree), check=True, cwd=tmp
    )
    data = np.load(dst)
    assert str(data["mirrorkit_file"]).startswith(str(tree)), data["mirrorkit_file"]
    return [(data[f"q_{i}"], float(data[f"seconds_{i}"])) for i in range(len(commands))]


def ruckig_track(t_ns: np.ndarray, q_ref: np.ndarray, arm: Robot) -> tuple[np.ndarray, float, int]:
    """Per-joint Ruckig following q_ref online: (motion (M, n), seconds, error results)."""
    lim = arm.limits
    n = arm.nq
    h = float(np.diff(t_ns[:2])[0]) * 1e-9
    otg = ruckig.Ruckig(n, h)
    inp, out = ruckig.InputParameter(n), ruckig.OutputParameter(n)
    vmax = lim.dq_max * DESIGN
    inp.max_velocity = vmax.tolist()
    inp.max_acceleration = (lim.ddq_max * DESIGN).tolist()
    inp.max_jerk = (lim.dddq_max * DESIGN).tolist()
    inp.synchronization = ruckig.Synchronization.No
    inp.current_position = q_ref[0].tolist()
    inp.current_velocity = [0.0] * n
    inp.current_acceleration = [0.0] * n
    inp.target_acceleration = [0.0] * n
    dq_ref = np.clip(backward_differences(t_ns, q_ref)[0], -vmax, vmax)
    q = np.empty_like(q_ref)
    q[0] = q_ref[0]
    errors = 0
    targets, speeds = q_ref.tolist(), dq_ref.tolist()
    began = time.process_time()
    for k in range(1, q_ref.shape[0]):
        inp.target_position = targets[k]
        inp.target_velocity = speeds[k]
        result = otg.update(inp, out)
        if result not in (ruckig.Result.Working, ruckig.Result.Finished):
            errors += 1
        q[k] = out.new_position
        out.pass_to_input(inp)
    return q, time.process_time() - began, errors


def figures(c: Command, q: np.ndarray, seconds: float, impedance: Any) -> Figures:
    """The figures of one joint motion q (M, n) of command c."""
    arm = c.robot
    f = Figures(logs=1, samples=int(q.shape[0]), seconds=seconds)
    found = check(c.t_ns, q, Limits.of(arm.limits))
    f.violations = dict(found.violations)
    v, a, _ = backward_differences(c.t_ns, q)
    data = arm.model.createData()
    tau = np.array([pin.rnea(arm.model, data, q[k], v[k], a[k]) for k in range(q.shape[0])])
    f.torque_ratio = float(np.max(np.abs(tau) / arm.limits.tau_max))
    f.torque_log = c.name
    p, w = forward_kinematics(arm, q)
    f.residual_mm = float(np.max(np.linalg.norm(p - c.p, axis=1))) * 1e3
    f.residual_deg = float(np.degrees(np.max(quat.rotation_angle(w, c.w))))
    sim = rollout(arm, c.t_ns, q, v, a, tau_d=inverse_dynamics(arm, q, v, a), params=impedance)
    f.tracking_mm = float(np.max(sim.tracking_error_mm))
    return f


def test_joint_motion_side_by_side(tmp_path: Path) -> None:
    from mirrorkit.robot.dynamics import ImpedanceParams

    commands = _commands()
    previous = _previous(commands, repeat=3, tmp=tmp_path)
    impedance = ImpedanceParams()
    rows = {}
    soak: dict[str, Figures] = {m: Figures() for m in METHODS}
    for c, (q_prev, s_prev) in zip(commands, previous, strict=True):
        repeat = 1 if c.name.startswith("soak") else 3
        jt, s_new = _best(lambda c=c: solve_ik(c.robot, c.t_ns, c.p, c.w, **c.solve_kwargs), repeat)
        q_ruck, s_ruck, errors = ruckig_track(c.t_ns, q_prev, c.robot)
        figs = {
            "new": figures(c, jt.q, s_new, impedance),
            "previous": figures(c, q_prev, s_prev, impedance),
            "ruckig": figures(c, q_ruck, s_ruck, impedance),
        }
        figs["ruckig"].seconds_with_reference = s_ruck + s_prev
        figs["ruckig"].errors = errors
        if c.name.startswith("soak"):
            for m in METHODS:
                soak[m].add(figs[m])
        else:
            rows[c.name] = figs
    rows[f"{SOAK_CASES} soak cases (panda, xarm7, ur5)"] = soak
    lines = [HEADER]
    for log, figs in rows.items():
        for m in METHODS:
            lines.append(figs[m].row(log, m))
            report(
                f"joint motion {m} on {log}",
                samples=str(figs[m].samples),
                **{f"{k}_violations": str(figs[m].violations[k]) for k in KINDS},
                max_torque_ratio=figs[m].torque_ratio,
                max_torque_on=figs[m].torque_log,
                max_residual_mm=figs[m].residual_mm,
                max_residual_deg=figs[m].residual_deg,
                max_tracking_mm=figs[m].tracking_mm,
                us_per_sample=figs[m].seconds / figs[m].samples * 1e6,
                ruckig_errors=str(figs[m].errors),
            )
    table = "\n".join(lines) + "\n"
    (ROOT / "out").mkdir(exist_ok=True)
    (ROOT / "out" / "bench_joint_motion.md").write_text(table)
    print("\n" + table)
    for log, figs in rows.items():
        assert sum(figs["new"].violations.values()) == 0, (log, figs["new"].violations)
        assert figs["ruckig"].errors == 0, log
