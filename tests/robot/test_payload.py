"""The payload at the tool: the dynamics, the simulated arm and the checks carry it, recomputed on
a Pinocchio model with the body appended (``appendBodyToJoint``) and by hand (a point mass held
against gravity), independently of :func:`mirrorkit.robot.payload.attach`."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from mirrorkit.config import RobotSpec, load_verify
from mirrorkit.core.errors import ConfigError
from mirrorkit.kernels import dynamics as _dynamics_kernel
from mirrorkit.robot.dynamics import inverse_dynamics, rollout
from mirrorkit.robot.model import Robot, load_robot
from mirrorkit.robot.payload import Payload

FIXTURES = Path(__file__).resolve().parents[2] / "fixtures"

# A 1.5 kg tool, off the axis, with a full (non-diagonal) inertia about its centre of mass.
INERTIA = np.array([[0.012, 0.001, -0.002], [0.001, 0.009, 0.0005], [-0.002, 0.0005, 0.006]])
LOAD = Payload(1.5, (0.03, -0.02, 0.06), tuple(INERTIA.flatten(order="F")))


@pytest.fixture(scope="module")
def bare() -> Robot:
    return load_robot("panda")


@pytest.fixture(scope="module")
def loaded() -> Robot:
    return load_robot("panda", payload=LOAD)


def _appended(robot: Robot, payload: Payload) -> pin.Model:
    """The bare arm's model with the payload as a body of the last joint, where the tool frame is."""
    model = pin.Model(robot.model)
    frame = model.frames[robot.ee_frame_id]
    body = pin.Inertia(
        payload.mass_kg, np.array(payload.com_m), INERTIA if payload.inertia_kg_m2 else np.zeros((3, 3))
    )
    model.appendBodyToJoint(frame.parentJoint, body, frame.placement)
    return model


def _states(robot: Robot, m: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    q = rng.uniform(robot.limits.q_min, robot.limits.q_max, (m, robot.nq))
    return q, rng.normal(0.0, 1.0, q.shape), rng.normal(0.0, 5.0, q.shape)


def test_inverse_dynamics_carry_the_payload(bare: Robot, loaded: Robot) -> None:
    model = _appended(bare, LOAD)
    data = model.createData()
    q, dq, ddq = _states(bare, 300, 0)
    tau = inverse_dynamics(loaded, q, dq, ddq)
    for k in range(q.shape[0]):
        np.testing.assert_allclose(tau[k], pin.rnea(model, data, q[k], dq[k], ddq[k]), atol=1e-10)
    # And it matters: more than a newton-metre somewhere on the shoulder.
    assert np.abs(tau - inverse_dynamics(bare, q, dq, ddq))[:, 1].max() > 1.0


def test_compiled_dynamics_carry_the_payload(bare: Robot, loaded: Robot) -> None:
    """The rollout's own ABA and g(q) (the chain's inertias) see the payload too."""
    model = _appended(bare, LOAD)
    data = model.createData()
    q, dq, _ = _states(bare, 50, 1)
    ddq, g = np.empty(7), np.empty(7)
    rng = np.random.default_rng(2)
    for k in range(q.shape[0]):
        tau = rng.normal(0.0, 10.0, 7)
        _dynamics_kernel.forward_dynamics(loaded.chain, q[k], dq[k], tau, ddq)
        np.testing.assert_allclose(ddq, pin.aba(model, data, q[k], dq[k], tau), rtol=1e-9, atol=1e-9)
        _dynamics_kernel.generalized_gravity(loaded.chain, q[k], g)
        np.testing.assert_allclose(g, pin.computeGeneralizedGravity(model, data, q[k]), atol=1e-10)


def test_a_point_mass_is_held_against_gravity(bare: Robot) -> None:
    """By hand: at rest, a point mass m at c adds (c − o_i) × (−m g) · a_i to joint i (o_i, a_i its
    axis in the base frame)."""
    point = Payload(2.0, (0.0, 0.05, 0.1))
    loaded = load_robot("panda", payload=point)
    data = bare.new_data()
    q, _, _ = _states(bare, 20, 3)
    zero = np.zeros_like(q)
    extra = inverse_dynamics(loaded, q, zero, zero) - inverse_dynamics(bare, q, zero, zero)
    weight = 2.0 * np.array([0.0, 0.0, -9.81])
    for k in range(q.shape[0]):
        pin.framesForwardKinematics(bare.model, data, q[k])
        tool = data.oMf[bare.ee_frame_id]
        c = tool.translation + tool.rotation @ np.array(point.com_m)
        for i in range(7):
            joint = data.oMi[i + 1]
            axis = joint.rotation @ bare.chain.axis[i]
            expected = -np.dot(np.cross(c - joint.translation, weight), axis)
            assert extra[k, i] == pytest.approx(expected, abs=1e-9)


def test_the_simulated_arm_carries_it(bare: Robot, loaded: Robot) -> None:
    """Held at home without a feed-forward, the loaded arm sags under its payload only if its
    gravity compensation ignored it: it does not."""
    m = 1000
    t = np.arange(m, dtype=np.int64) * 1_000_000
    q = np.tile(loaded.q_home, (m, 1))
    out = rollout(loaded, t, q, np.zeros_like(q))
    assert np.abs(out.tracking_error_rad).max() < 1e-9
    model = _appended(bare, LOAD)
    np.testing.assert_allclose(
        out.tau[0], pin.computeGeneralizedGravity(model, model.createData(), loaded.q_home), atol=1e-9
    )


def test_the_report_states_the_payload(loaded: Robot, bare: Robot) -> None:
    assert bare.to_json()["payload"] is None
    described = loaded.to_json()["payload"]
    assert described["mass_kg"] == 1.5 and described["com_m"] == [0.03, -0.02, 0.06]
    assert described["frame"] == "tool"


@pytest.mark.parametrize(
    ("keys", "message"),
    [
        ({"payload_com_m": (0.0, 0.0, 0.1)}, "without its mass"),
        (
            {"payload_mass_kg": 1.0, "payload_inertia_kg_m2": (1.0, 0, 0, 0, 1.0, 0, 0, 0, 3.0)},
            "not that of a body",
        ),
        (
            {"payload_mass_kg": 1.0, "payload_inertia_kg_m2": (1.0, 0.2, 0, 0, 1.0, 0, 0, 0, 1.0)},
            "not symmetric",
        ),
        (
            {"payload_mass_kg": 1.0, "payload_inertia_kg_m2": (-1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0)},
            "not that of a body",
        ),
    ],
)
def test_bad_payloads_are_refused(keys: dict[str, object], message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        RobotSpec(**keys)  # type: ignore[arg-type]


def test_payload_from_the_config_file(tmp_path: Path) -> None:
    path = tmp_path / "c.toml"
    path.write_text("[robot]\npayload_mass_kg = 1.0\npayload_com_m = [0.0, 0.0, 0.05]\n")
    assert load_verify(path).robot.payload == Payload(1.0, (0.0, 0.0, 0.05))
    assert load_verify(None).robot.payload is None
    path.write_text("[robot]\npayload_mass_kg = -1.0\n")
    with pytest.raises(ConfigError, match="payload_mass_kg"):
        load_verify(path)
    path.write_text("[robot]\npayload_com_m = [0.0, 0.05]\npayload_mass_kg = 1.0\n")
    with pytest.raises(ConfigError, match="payload_com_m"):
        load_verify(path)


@pytest.mark.slow
def test_verify_limits_with_a_payload_checks_its_torques(tmp_path: Path, bare: Robot) -> None:
    """``--payload-mass``/``--payload-com`` end to end: the torques of ``--joints-out`` are RNEA of
    the joints on the model with the body appended, the report states the payload."""
    from click.testing import CliRunner

    from mirrorkit.cli.main import cli

    log = ["verify-limits", str(FIXTURES / "hand_nexus.csv"), "--subject", "Hand", "--scale", "0.5"]
    for name, extra in (("bare", []), ("loaded", ["--payload-mass", "2", "--payload-com", "0,0.01,0.05"])):
        out = [
            *("--report", str(tmp_path / f"{name}.json"), "--markdown", str(tmp_path / f"{name}.md")),
            *("--joints-out", str(tmp_path / f"{name}.csv")),
        ]
        result = CliRunner().invoke(cli, [*log, *extra, *out])
        assert result.exit_code in (0, 1), result.output
    assert "no payload" in (tmp_path / "bare.md").read_text()
    assert (
        "payload 2 kg at (0, 0.01, 0.05) m in the tool frame, point mass"
        in (tmp_path / "loaded.md").read_text()
    )
    report = json.loads((tmp_path / "loaded.json").read_text())
    assert report["robot"]["payload"]["mass_kg"] == 2.0
    model = _appended(bare, Payload(2.0, (0.0, 0.01, 0.05)))
    data = model.createData()
    n = 7
    rows = np.loadtxt(tmp_path / "loaded.csv", delimiter=",", skiprows=1)
    t, q, dq, tau = rows[:, 0], rows[:, 1 : n + 1], rows[:, n + 1 : 2 * n + 1], rows[:, 2 * n + 1 :]
    ddq = np.vstack([np.zeros((1, n)), np.diff(dq, axis=0) / np.diff(t)[:, None] * 1e9])
    for k in range(0, t.size, 13):
        np.testing.assert_allclose(tau[k], pin.rnea(model, data, q[k], dq[k], ddq[k]), rtol=1e-6, atol=1e-6)
    bare_tau = np.loadtxt(tmp_path / "bare.csv", delimiter=",", skiprows=1)[:, 2 * n + 1 :]
    assert np.abs(tau - bare_tau)[:, 1].max() > 2.0  # the shoulder holds 2 kg more
