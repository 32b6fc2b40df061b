"""Robot loading: the model from example-robot-data's metadata, frames, homes, limits, the kernel FK."""

from __future__ import annotations

import importlib.metadata
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
import pytest

from mirrorkit.core.errors import ConfigError, ModelError, NotWithinLimits
from mirrorkit.core.limit_profiles import FRANKA_JOINT_LIMITS
from mirrorkit.robot import model as robot_module
from mirrorkit.robot.files import example_robot_data_file
from mirrorkit.robot.limits import URDF_DEFAULT_DDDQ_MAX, URDF_DEFAULT_DDQ_MAX
from mirrorkit.robot.model import forward_kinematics, load_robot


def _erd_file(suffix: str) -> Path:
    """Independent lookup of an installed example-robot-data file."""
    dist = importlib.metadata.distribution("example-robot-data")
    entries = [f for f in dist.files or () if f.as_posix().endswith(suffix)]
    assert len(entries) == 1, suffix
    return Path(str(dist.locate_file(entries[0])))


PANDA_URDF = "robots/panda_description/urdf/panda.urdf"
PANDA_SRDF = "robots/panda_description/srdf/panda.srdf"


@pytest.fixture(scope="module")
def panda() -> robot_module.Robot:
    return load_robot("panda")


def test_panda_model_is_found_through_the_distribution_metadata(monkeypatch: pytest.MonkeyPatch) -> None:
    asked: list[str] = []
    real = importlib.metadata.distribution

    def spy(name: str) -> importlib.metadata.Distribution:
        asked.append(name)
        return real(name)

    monkeypatch.setattr(importlib.metadata, "distribution", spy)
    robot = load_robot("panda")
    assert "example-robot-data" in asked
    assert robot.urdf_path == _erd_file(PANDA_URDF)
    assert robot.srdf_path == _erd_file(PANDA_SRDF)
    assert robot.urdf_path.is_file()


def test_missing_distribution_is_a_model_error(monkeypatch: pytest.MonkeyPatch) -> None:
    def missing(name: str) -> importlib.metadata.Distribution:
        raise importlib.metadata.PackageNotFoundError(name)

    monkeypatch.setattr(importlib.metadata, "distribution", missing)
    with pytest.raises(ModelError, match="example-robot-data"):
        load_robot("panda")


def test_panda_is_the_seven_joint_arm_with_fingers_locked(panda: robot_module.Robot) -> None:
    assert panda.nq == 7
    assert panda.joint_names == tuple(f"panda_joint{i}" for i in range(1, 8))
    assert panda.ee_frame == "panda_hand_tcp"
    assert panda.model.frames[panda.ee_frame_id].name == "panda_hand_tcp"


def test_panda_home_is_the_srdf_default_state(panda: robot_module.Robot) -> None:
    root = ET.parse(_erd_file(PANDA_SRDF)).getroot()
    state = next(s for s in root.iter("group_state") if s.get("name") == "default")
    values = {j.get("name"): float(j.get("value", "nan")) for j in state.iter("joint")}
    expected = [values[name] for name in panda.joint_names]
    np.testing.assert_allclose(panda.q_home, expected)
    assert panda.home_name == "default"


def test_panda_tcp_is_0_1034_m_along_the_hand_z_axis(panda: robot_module.Robot) -> None:
    full = pin.buildModelFromUrdf(str(_erd_file(PANDA_URDF)))
    data = full.createData()
    q = np.concatenate([panda.q_home, [0.0, 0.0]])
    pin.framesForwardKinematics(full, data, q)
    hand = data.oMf[full.getFrameId("panda_hand")]
    tcp = data.oMf[full.getFrameId("panda_hand_tcp")]
    np.testing.assert_allclose(hand.actInv(tcp).translation, [0.0, 0.0, 0.1034], atol=1e-12)
    p, _ = panda.home_pose()
    np.testing.assert_allclose(p, tcp.translation, atol=1e-12)


def test_franka_profile_has_libfranka_limits(panda: robot_module.Robot) -> None:
    lim = panda.limits
    assert lim.profile == "franka"
    np.testing.assert_array_equal(lim.dq_max, [2.175] * 4 + [2.61] * 3)
    np.testing.assert_array_equal(lim.ddq_max, [15, 7.5, 10, 12.5, 15, 20, 20])
    np.testing.assert_array_equal(lim.dddq_max, [7500, 3750, 5000, 6250, 7500, 10000, 10000])
    np.testing.assert_array_equal(lim.tau_max, [87] * 4 + [12] * 3)
    np.testing.assert_array_equal(lim.dtau_max, [1000] * 7)


def test_urdf_profile_reads_the_urdf_limits() -> None:
    robot = load_robot("panda", limits_profile="urdf")
    root = ET.parse(_erd_file(PANDA_URDF)).getroot()
    limits = {j.get("name"): j.find("limit") for j in root.iter("joint")}
    for i, name in enumerate(robot.joint_names):
        element = limits[name]
        assert element is not None
        assert robot.limits.q_min[i] == float(element.get("lower", "nan"))
        assert robot.limits.q_max[i] == float(element.get("upper", "nan"))
        assert robot.limits.dq_max[i] == float(element.get("velocity", "nan"))
        assert robot.limits.tau_max[i] == float(element.get("effort", "nan"))
    # A URDF has no acceleration or jerk limits: MoveIt's defaults stand in (docs/cli.md).
    assert np.all(robot.limits.ddq_max == URDF_DEFAULT_DDQ_MAX)
    assert np.all(robot.limits.dddq_max == URDF_DEFAULT_DDDQ_MAX)
    # libfranka's position, velocity and torque limits agree with the URDF.
    for key in ("q_min", "q_max", "dq_max", "tau_max"):
        np.testing.assert_array_equal(getattr(robot.limits, key), FRANKA_JOINT_LIMITS[key])


def test_limit_overrides_scalar_and_per_joint() -> None:
    robot = load_robot("panda", limits={"dq_max": 1.0, "tau_max": [50, 50, 50, 50, 10, 10, 10]})
    np.testing.assert_array_equal(robot.limits.dq_max, np.ones(7))
    np.testing.assert_array_equal(robot.limits.tau_max, [50, 50, 50, 50, 10, 10, 10])
    assert robot.limits.profile == "franka+overrides"
    with pytest.raises(ConfigError, match="unknown limit"):
        load_robot("panda", limits={"speed": 1.0})
    with pytest.raises(ConfigError, match="1 or 7 values"):
        load_robot("panda", limits={"dq_max": [1.0, 2.0]})
    with pytest.raises(ConfigError, match="positive"):
        load_robot("panda", limits={"dq_max": -1.0})
    with pytest.raises(ConfigError, match="franka limits profile is for 7 joints"):
        load_robot("ur5", limits_profile="franka")
    with pytest.raises(ConfigError, match="unknown limits profile"):
        load_robot("panda", limits_profile="fast")


def test_wrong_ee_frame_lists_the_frames() -> None:
    with pytest.raises(ModelError) as info:
        load_robot("panda", ee_frame="panda_tool")
    assert "panda_hand_tcp" in info.value.candidates
    assert "panda_link7" in info.value.candidates
    assert "panda_tool" in str(info.value) and "panda_hand_tcp" in str(info.value)


def test_unknown_robot_name_lists_the_builtin_robots() -> None:
    with pytest.raises(ModelError) as info:
        load_robot("kuka")
    assert set(info.value.candidates) == {"panda", "xarm7", "ur5"}


def test_any_urdf_with_ee_frame_and_srdf() -> None:
    urdf = _erd_file(PANDA_URDF)
    robot = load_robot(urdf, ee_frame="panda_hand", srdf=_erd_file(PANDA_SRDF))
    assert robot.nq == 7 and robot.name == "panda" and robot.home_name == "default"
    assert (
        robot.home_from
        == "the SRDF state 'default', the first of default, home, ready, neutral in panda.srdf"
    )
    # Without --srdf: the SRDF beside the URDF (../srdf/panda.srdf), said so.
    beside = load_robot(urdf, ee_frame="panda_link8")
    assert beside.home_name == "default" and "(found beside the URDF)" in beside.home_from
    np.testing.assert_array_equal(beside.q_home, robot.q_home)
    with pytest.raises(ModelError, match="no tool frame") as info:
        load_robot(urdf)
    assert "panda_hand_tcp" in info.value.candidates


def test_home_given_by_state_name_or_values() -> None:
    values = [0.1, -0.5, 0.0, -2.0, 0.0, 1.5, 0.7]
    np.testing.assert_allclose(load_robot("panda", home=values).q_home, values)
    with pytest.raises(ModelError) as info:
        load_robot("panda", home="ready")
    assert info.value.candidates == ("default",)
    with pytest.raises(NotWithinLimits, match="outside the joint limits at panda_joint4;") as outside:
        load_robot("panda", home=[0.0] * 7)
    assert isinstance(outside.value, ModelError)
    assert (outside.value.joint, outside.value.value, outside.value.limit) == ("panda_joint4", 0.0, -0.0698)
    with pytest.raises(ModelError, match="needs 7 joint values"):
        load_robot("panda", home=[0.0] * 3)


@pytest.mark.parametrize(("name", "n", "frame"), [("xarm7", 7, "link_eef"), ("ur5", 6, "tool0")])
def test_other_arms_load(name: str, n: int, frame: str) -> None:
    robot = load_robot(name)
    assert robot.nq == n and robot.ee_frame == frame
    assert np.all(robot.q_home >= robot.limits.q_min) and np.all(robot.q_home <= robot.limits.q_max)
    # The homes are away from singularities.
    data = robot.new_data()
    J = pin.computeFrameJacobian(robot.model, data, robot.q_home, robot.ee_frame_id, pin.LOCAL_WORLD_ALIGNED)
    s = np.linalg.svd(J, compute_uv=False)
    assert s[0] / s[-1] < 20.0


@pytest.mark.parametrize("name", ["panda", "xarm7", "ur5"])
def test_kernel_forward_kinematics_matches_pinocchio(name: str) -> None:
    robot = load_robot(name)
    rng = np.random.default_rng(3)
    Q = rng.uniform(robot.limits.q_min, robot.limits.q_max, (64, robot.nq))
    P, W = forward_kinematics(robot, Q)
    data = robot.new_data()
    for k in range(Q.shape[0]):
        pin.framesForwardKinematics(robot.model, data, Q[k])
        oMf = data.oMf[robot.ee_frame_id]
        np.testing.assert_allclose(P[k], oMf.translation, atol=1e-12)
        R = pin.Quaternion(W[k, 0], W[k, 1], W[k, 2], W[k, 3]).toRotationMatrix()
        np.testing.assert_allclose(R, oMf.rotation, atol=1e-12)
    assert np.all(W[:, 0] >= 0.0)


def _urdf_with(joint_type: str) -> str:
    """A three-link arm whose middle joint has the given type."""
    link = (
        '<link name="{0}"><inertial><mass value="1"/><origin xyz="0 0 0.1"/>'
        '<inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>'
    )
    joint = (
        '<joint name="{0}" type="{1}"><parent link="{2}"/><child link="{3}"/>'
        '<origin xyz="{4}" rpy="{5}"/><axis xyz="{6}"/>'
        '<limit lower="-1" upper="1" effort="10" velocity="1"/></joint>'
    )
    return (
        '<robot name="toy">'
        + "".join(link.format(n) for n in ("base", "l1", "l2", "tip"))
        + joint.format("j1", "revolute", "base", "l1", "0 0 0.1", "0 0 0", "0 0 1")
        + joint.format("j2", joint_type, "l1", "l2", "0.1 0 0.2", "0.3 0 0", "0.6 0 0.8")
        + joint.format("j3", "revolute", "l2", "tip", "0 0.1 0.2", "0 0.2 0.1", "1 0 0")
        + "</robot>"
    )


def test_prismatic_joint_and_unaligned_axis_match_pinocchio(tmp_path: Path) -> None:
    path = tmp_path / "toy.urdf"
    path.write_text(_urdf_with("prismatic"))
    robot = load_robot(path, ee_frame="tip")
    assert robot.chain.prismatic.tolist() == [False, True, False]
    rng = np.random.default_rng(0)
    Q = rng.uniform(-1, 1, (20, 3))
    P, _ = forward_kinematics(robot, Q)
    data = robot.new_data()
    for k in range(20):
        pin.framesForwardKinematics(robot.model, data, Q[k])
        np.testing.assert_allclose(P[k], data.oMf[robot.ee_frame_id].translation, atol=1e-12)


def _cos_sin_configuration(original: Any, robot: robot_module.Robot, q: np.ndarray) -> np.ndarray:
    """The configuration of Pinocchio's own model of the URDF (a continuous joint as cos θ, sin θ)
    for one angle per arm joint; the other joints at neutral."""
    full = pin.neutral(original)
    for name, angle in zip(robot.joint_names, q, strict=True):
        joint = original.joints[original.getJointId(name)]
        if joint.nq == 2:
            full[joint.idx_q : joint.idx_q + 2] = np.cos(angle), np.sin(angle)
        else:
            full[joint.idx_q] = angle
    return full


def test_a_continuous_joint_is_one_unwrapped_angle(tmp_path: Path) -> None:
    """The toy arm's middle joint continuous: read (it was refused, exit 3), one angle, no position
    limit a hand reaches; the tool pose is that of Pinocchio's own (cos, sin) model at any angle."""
    path = tmp_path / "toy.urdf"
    path.write_text(_urdf_with("continuous"))
    robot = load_robot(path, ee_frame="tip")
    assert robot.nq == 3 and robot.continuous_joints == ("j2",)
    assert robot.limits.q_max[1] == -robot.limits.q_min[1] == robot_module.CONTINUOUS_LIMIT_RAD
    assert robot.limits.q_max[0] == 1.0  # the revolute joints keep theirs
    assert robot.to_json()["continuous_joints"] == ["j2"]
    original = pin.buildModelFromUrdf(str(path))
    assert original.joints[2].nq == 2 and original.joints[2].nv == 1  # Pinocchio's own: cos, sin
    data = original.createData()
    rng = np.random.default_rng(5)
    Q = np.column_stack([rng.uniform(-1, 1, 40), rng.uniform(-30, 30, 40), rng.uniform(-1, 1, 40)])
    P, W = forward_kinematics(robot, Q)
    tip = original.getFrameId("tip")
    for k in range(Q.shape[0]):
        pin.framesForwardKinematics(original, data, _cos_sin_configuration(original, robot, Q[k]))
        np.testing.assert_allclose(P[k], data.oMf[tip].translation, atol=1e-12)
        R = pin.Quaternion(W[k, 0], W[k, 1], W[k, 2], W[k, 3]).toRotationMatrix()
        np.testing.assert_allclose(R, data.oMf[tip].rotation, atol=1e-12)


def test_a_planar_joint_is_still_refused(tmp_path: Path) -> None:
    path = tmp_path / "toy.urdf"
    path.write_text(_urdf_with("planar"))
    with pytest.raises(ModelError, match="not supported"):
        load_robot(path, ee_frame="tip")


def test_the_kinova_arm_reads_and_its_dynamics_are_pinocchios() -> None:
    """example-robot-data's Kinova Jaco (joints 1, 4 and 6 continuous): the tool pose and the
    inverse dynamics at random angles, beyond ±2π too, are those of Pinocchio's own model of the
    URDF, which holds those joints as (cos θ, sin θ) and their velocities as θ̇."""
    from mirrorkit.robot.dynamics import inverse_dynamics

    urdf = example_robot_data_file("robots/kinova_description/robots/kinova.urdf")
    robot = load_robot(urdf, ee_frame="j2s6s200_end_effector")
    assert robot.continuous_joints == ("j2s6s200_joint_1", "j2s6s200_joint_4", "j2s6s200_joint_6")
    assert robot.nq == 6 and np.all(np.isfinite(robot.limits.q_min))
    original = pin.buildModelFromUrdf(str(urdf))
    assert original.nq == 9 and original.nv == 6
    data = original.createData()
    rng = np.random.default_rng(11)
    m = 25
    lo = np.maximum(robot.limits.q_min, -20.0)
    hi = np.minimum(robot.limits.q_max, 20.0)
    Q = rng.uniform(lo, hi, (m, 6))
    dQ, ddQ = rng.uniform(-1, 1, (m, 6)), rng.uniform(-3, 3, (m, 6))
    P, _ = forward_kinematics(robot, Q)
    tau = inverse_dynamics(robot, Q, dQ, ddQ)
    tool = original.getFrameId("j2s6s200_end_effector")
    for k in range(m):
        q_full = _cos_sin_configuration(original, robot, Q[k])
        pin.framesForwardKinematics(original, data, q_full)
        np.testing.assert_allclose(P[k], data.oMf[tool].translation, atol=1e-12)
        np.testing.assert_allclose(
            tau[k], pin.rnea(original, data, q_full, dQ[k], ddQ[k]), rtol=1e-9, atol=1e-9
        )


def test_unreadable_urdf_is_a_model_error(tmp_path: Path) -> None:
    path = tmp_path / "bad.urdf"
    path.write_text("<robot name='x'><link name='a'/><joint name='j' type='revolute'></robot>")
    with pytest.raises(ModelError) as info:
        load_robot(path, ee_frame="a")
    assert info.value.path == str(path)


def test_to_json_names_the_robot(panda: robot_module.Robot) -> None:
    out = panda.to_json()
    assert out["name"] == "panda" and out["ee_frame"] == "panda_hand_tcp"
    version = importlib.metadata.version("example-robot-data")
    assert out["source"] == f"example-robot-data {version}:{PANDA_URDF}"  # no machine-specific path
    assert out["limits"]["profile"] == "franka" and len(out["limits"]["ddq_max"]) == 7


def _condition_number(robot: robot_module.Robot, q: np.ndarray) -> float:
    """σ_max/σ_min of the tool Jacobian, by Pinocchio (not the kernel the home search uses)."""
    data = robot.model.createData()
    J = pin.computeFrameJacobian(robot.model, data, q, robot.ee_frame_id, pin.LOCAL_WORLD_ALIGNED)
    return float(np.linalg.cond(J))


def test_a_urdf_without_srdf_or_home_gets_a_well_conditioned_home(tmp_path: Path) -> None:
    """Not the neutral configuration clipped into the limits (the Panda stretched out, condition
    number 46, beyond the singularity check's 30): the best conditioned one within the limits, the
    same on every load, and the robot says how it was chosen."""
    urdf = tmp_path / "my_arm.urdf"
    urdf.write_text(_erd_file(PANDA_URDF).read_text())
    arm = load_robot(urdf, ee_frame="panda_hand_tcp")
    assert arm.home_name is None and arm.home_from.startswith("chosen: the best conditioned of 512")
    assert "nor an SRDF" in arm.home_from and arm.to_json()["home_from"] == arm.home_from
    assert np.all(arm.q_home > arm.limits.q_min) and np.all(arm.q_home < arm.limits.q_max)
    clipped = np.clip(pin.neutral(arm.model), arm.limits.q_min, arm.limits.q_max)
    assert _condition_number(arm, clipped) > 30.0  # the singularity check fails it
    assert _condition_number(arm, arm.q_home) < 17.0  # below the singularity check's warning
    assert f"{_condition_number(arm, arm.q_home):.3g}" in arm.home_from
    np.testing.assert_array_equal(load_robot(urdf, ee_frame="panda_hand_tcp").q_home, arm.q_home)
    # The tool is within reach of the shoulder, not folded onto the base or stretched out.
    p, _ = forward_kinematics(arm, arm.q_home[None, :])
    shoulder, radius = arm.reach_sphere()
    assert 0.3 * radius < np.linalg.norm(p[0] - shoulder) < 0.8 * radius
    # Given values are taken as they are, and said so.
    given = load_robot(urdf, ee_frame="panda_hand_tcp", home=list(clipped))
    assert given.home_from == "the joint values given"
    np.testing.assert_allclose(given.q_home, clipped)


def test_the_joint_position_figure_of_a_continuous_joint_shows_its_motion(tmp_path: Path) -> None:
    """The Kinova's continuous joints have ±100 turns as limits: their panels take the motion's own
    range (a ±628 rad axis would flatten it) and say the joint is continuous."""
    import re

    from click.testing import CliRunner
    from conftest import FIXTURES

    from mirrorkit.cli.main import cli

    urdf = example_robot_data_file("robots/kinova_description/robots/kinova.urdf")
    args = ["verify-limits", str(FIXTURES / "hand_nexus.csv"), "--subject", "Hand", "--robot", str(urdf)]
    args += ["--ee-frame", "j2s6s200_end_effector", "--max-duration", "1", "--no-advice", "--quiet"]
    result = CliRunner().invoke(cli, [*args, "--plots", str(tmp_path / "fig")])
    assert result.exit_code in (0, 1), result.stderr
    svg = (tmp_path / "fig" / "joint_position.svg").read_text()
    for name in ("j2s6s200_joint_1", "j2s6s200_joint_4", "j2s6s200_joint_6"):
        assert re.search(rf"{name}: continuous, \S+ … \S+ rad \(no position limit\)", svg), name
    assert "j2s6s200_joint_2: range 0.82 … 5.46 rad" in svg
    assert not re.search(r">[−-]?[1-9]\d{2,}(\.\d+)?</text>", svg)  # no tick at hundreds of rad
