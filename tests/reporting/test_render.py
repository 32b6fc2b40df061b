"""The rerun recording: every file read back with rerun's own reader (``rerun.chunk.RrdReader``) and
CLI (``rerun rrd verify``, ``rerun rrd compare``), and compared with the pipeline's arrays."""

from __future__ import annotations

import dataclasses
import subprocess
import sys
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pytest
from conftest import FIXTURES

from mirrorkit import pipeline
from mirrorkit.config import CheckParams, RobotSpec, VerifyConfig
from mirrorkit.core import quat
from mirrorkit.core.errors import ConfigError, ModelError, OutputError
from mirrorkit.core.stream import Selection
from mirrorkit.io.outputs import write_trajectory
from mirrorkit.motion.ik import IKParams
from mirrorkit.motion.retarget import Calibration
from mirrorkit.reporting.meshes import resolved_urdf
from mirrorkit.reporting.recording import RecordingInfo, recording_id, render_recording, thin
from mirrorkit.reporting.rerun_layout import DEFAULT_RATE_3D_HZ
from mirrorkit.robot.dynamics import ImpedanceParams
from mirrorkit.robot.model import forward_kinematics
from mirrorkit.upsampling.params import UpsampleParams

RERUN = Path(sys.executable).parent / "rerun"
LOG = FIXTURES / "hand_nexus.csv"


def _config() -> VerifyConfig:
    return VerifyConfig(
        UpsampleParams(omega_max_rad_s=1.0, v_max_m_s=0.5, alpha_max_rad_s2=10, a_max_m_s2=5),
        Calibration(mirror=True, scale=0.5),
        RobotSpec(),
        {},
        IKParams(),
        ImpedanceParams(),
        CheckParams(),
    )


@pytest.fixture(scope="module")
def run() -> pipeline.VerifyRun:
    return pipeline.verify(LOG, Selection(subject="Hand"), _config(), keep_stage1=True)


@pytest.fixture(scope="module")
def rendered(run: pipeline.VerifyRun, tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, RecordingInfo]:
    path = tmp_path_factory.mktemp("render") / "demo.rrd"
    return path, render_recording(run, path)


class Recording:
    """A recording read back: its chunks' record batches by entity, static and temporal apart."""

    def __init__(self, path: Path) -> None:
        import rerun as rr

        reader = rr.chunk.RrdReader(path)
        (self.store,) = reader.recordings()
        self.blueprints = reader.blueprints()
        self.static: dict[str, list[pa.RecordBatch]] = defaultdict(list)
        self.temporal: dict[str, list[pa.RecordBatch]] = defaultdict(list)
        self.timelines: set[str] = set()
        for chunk in reader.stream().to_chunks():
            (self.static if chunk.is_static else self.temporal)[chunk.entity_path].append(
                chunk.to_record_batch()
            )
            self.timelines.update(chunk.timeline_names)

    @property
    def entities(self) -> set[str]:
        return set(self.static) | set(self.temporal)

    def static_value(self, entity: str, component: str) -> list[Any]:
        """The static value of a component (one row)."""
        (batch,) = [b for b in self.static[entity] if component in b.schema.names]
        (value,) = batch.column(component).to_pylist()
        return list(value)

    def rows(self, entity: str, component: str) -> tuple[np.ndarray, pa.Array]:
        """Times [ns since the first command sample] and the values of every row, in time order."""
        batches = [b for b in self.temporal[entity] if component in b.schema.names]
        t = np.concatenate([b.column("time").cast(pa.int64()).to_numpy() for b in batches])
        values = pa.concat_arrays([b.column(component) for b in batches])
        order = np.argsort(t, kind="stable")
        return t[order], values.take(pa.array(order))

    def array(self, entity: str, component: str) -> tuple[np.ndarray, np.ndarray]:
        """Times and values as (rows, instances[, width]) numbers, every row of the same size."""
        t, values = self.rows(entity, component)
        flat = values.flatten()
        if pa.types.is_fixed_size_list(flat.type):
            width = flat.type.list_size
            return t, flat.flatten().to_numpy().reshape(len(values), -1, width)
        return t, flat.to_numpy(zero_copy_only=False).reshape(len(values), -1)


@pytest.fixture(scope="module")
def recording(rendered: tuple[Path, RecordingInfo]) -> Recording:
    return Recording(rendered[0])


def _since_t0(run: pipeline.VerifyRun, t_ns: np.ndarray) -> np.ndarray:
    return t_ns - run.trajectory.t_ns[0]


# ---------------------------------------------------------------------------------------------
# The file as rerun sees it


def test_rerun_verifies_the_file(rendered: tuple[Path, RecordingInfo]) -> None:
    done = subprocess.run([RERUN, "rrd", "verify", rendered[0]], capture_output=True, text=True, check=False)
    assert done.returncode == 0, done.stderr


def test_the_blueprint_is_the_one_the_viewer_opens_with(rendered: tuple[Path, RecordingInfo]) -> None:
    """The file activates its blueprint for the recording's application (rerun's
    BlueprintActivationCommand, make_active): a viewer that has laid the data out by its own
    heuristics before the blueprint arrives switches to it, not only on "reset blueprint"."""
    import re

    done = subprocess.run([RERUN, "rrd", "print", rendered[0]], capture_output=True, text=True, check=False)
    assert done.returncode == 0, done.stderr
    commands = re.findall(
        r'BlueprintActivationCommand\(StoreId\(Blueprint, "([^"]+)", "[^"]+"\), make_active: (\w+), '
        r"make_default: (\w+)\)",
        done.stdout,
    )
    assert commands == [("mirrorkit", "true", "true")]
    recordings = re.findall(r'StoreId\(\s*Recording,\s*"([^"]+)"', done.stdout)
    assert set(recordings) == {"mirrorkit"}  # the blueprint's application is the recording's


def test_the_entities_are_there(recording: Recording, rendered: tuple[Path, RecordingInfo]) -> None:
    joints = [f"/arm/joints/panda_joint{j}" for j in range(1, 8)]
    plots = [f"/plots/orientation/{c}/{s}" for c in "wxyz" for s in ("input", "command")]
    plots += [f"/plots/{p}/{s}" for p in ("angular_speed", "linear_speed") for s in ("command", "limit")]
    plots += ["/plots/joint_position/q", "/plots/joint_position/q_limits"]
    plots += ["/plots/joint_torque/tau", "/plots/joint_torque/tau_limits"]
    plots += [
        f"/plots/ik_residual/{p}/{s}" for p in ("position_mm", "rotation_deg") for s in ("value", "limit")
    ]
    scene = ["/scene/hand", "/scene/hand_samples", "/scene/command", "/scene/tool_path"]
    expected = {"/arm/panda", "/arm/tf_static", *joints, *plots, *scene, "/log/findings", "/log/checks"}
    assert expected <= recording.entities
    assert rendered[1].entities == len(recording.entities - {"/__properties"})
    assert recording.blueprints, "the file holds its blueprint"


def test_the_meshes_are_in_the_file(run: pipeline.VerifyRun, recording: Recording) -> None:
    visuals = {e for e in recording.static if e.startswith("/arm/panda/visual_geometries/")}
    links = {e.split("/")[4] for e in visuals}
    assert links == {f"panda_link{k}" for k in range(8)} | {
        "panda_hand",
        "panda_leftfinger",
        "panda_rightfinger",
    }
    for entity in visuals:
        (blob,) = recording.static_value(entity, "Asset3D:blob")
        (media_type,) = recording.static_value(entity, "Asset3D:media_type")
        assert media_type == "model/vnd.collada+xml"
        assert len(blob) > 10_000
        assert recording.static_value(entity, "CoordinateFrame:frame") == [entity.split("/")[4]]
    (batch,) = [
        b
        for b in recording.static["/arm/panda/visual_geometries/panda_link3/visual_0"]
        if "Asset3D:blob" in b.schema.names
    ]
    blob = batch.column("Asset3D:blob").flatten().flatten().to_numpy().tobytes()
    mesh = run.robot.urdf_path.parents[1] / "meshes" / "visual" / "link3.dae"
    assert blob == mesh.read_bytes(), "the mesh file itself is in the recording"


def test_no_wall_clock_in_the_recording(recording: Recording) -> None:
    assert recording.timelines == {"time"}
    assert "/__properties" not in recording.temporal
    for batch in recording.static.get("/__properties", []):
        assert not any("start_time" in name for name in batch.schema.names)


# ---------------------------------------------------------------------------------------------
# Contents against the pipeline


def test_joint_transforms_follow_the_joints_at_the_3d_rate(
    run: pipeline.VerifyRun, recording: Recording
) -> None:
    keep = thin(run.trajectory.t_ns, DEFAULT_RATE_3D_HZ)
    assert 0.09 * len(run.trajectory) < len(keep) < 0.11 * len(run.trajectory)
    want_t = _since_t0(run, run.trajectory.t_ns[keep])
    at_zero = {
        row["Transform3D:child_frame"][0]: quat.from_xyzw(np.array(row["Transform3D:quaternion"][0]))
        for batch in recording.static["/arm/tf_static"]
        for row in batch.to_pylist()
    }
    for j, name in enumerate(run.robot.joint_names):
        entity = f"/arm/joints/{name}"
        t, rot = recording.array(entity, "Transform3D:quaternion")
        np.testing.assert_array_equal(t, want_t)
        _, parents = recording.rows(entity, "Transform3D:parent_frame")
        _, children = recording.rows(entity, "Transform3D:child_frame")
        assert set(parents.flatten().to_pylist()) == {f"panda_link{j}"}
        assert set(children.flatten().to_pylist()) == {f"panda_link{j + 1}"}
        # The joint turns its link about its axis from the URDF origin by the joint's value.
        angle = quat.rotation_angle(
            at_zero[f"panda_link{j + 1}"], quat.from_xyzw(rot[:, 0].astype(np.float64))
        )
        np.testing.assert_allclose(angle, np.abs(run.joints.q[keep, j]), atol=2e-5)
    assert want_t[-1] == _since_t0(run, run.trajectory.t_ns[-1:])[0]


def test_the_arm_in_the_file_reaches_the_tool_poses(run: pipeline.VerifyRun, recording: Recording) -> None:
    """Chaining the file's link transforms from the base to the tool gives Pinocchio's tool pose."""
    keep = thin(run.trajectory.t_ns, DEFAULT_RATE_3D_HZ)
    links: dict[str, tuple[str, np.ndarray, np.ndarray]] = {}
    for batch in recording.static["/arm/tf_static"]:
        for row in batch.to_pylist():
            (child,), (parent,) = row["Transform3D:child_frame"], row["Transform3D:parent_frame"]
            q = quat.from_xyzw(np.array(row["Transform3D:quaternion"], dtype=np.float64))
            links[child] = (parent, np.array(row["Transform3D:translation"], dtype=np.float64), q)
    for name in run.robot.joint_names:
        entity = f"/arm/joints/{name}"
        _, p = recording.array(entity, "Transform3D:translation")
        _, q = recording.array(entity, "Transform3D:quaternion")
        (child,) = set(recording.rows(entity, "Transform3D:child_frame")[1].flatten().to_pylist())
        (parent,) = set(recording.rows(entity, "Transform3D:parent_frame")[1].flatten().to_pylist())
        links[child] = (parent, p[:, 0].astype(np.float64), quat.from_xyzw(q[:, 0].astype(np.float64)))
    frame, p_tool, q_tool = run.robot.ee_frame, np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0])
    while frame in links:  # p_parent = p_link + R_link · p_child
        frame, p_link, q_link = links[frame]
        p_tool = p_link + quat.rotate(q_link, p_tool)
        q_tool = quat.multiply(q_link, q_tool)
    assert frame == "panda_link0"
    p_fk, q_fk = forward_kinematics(run.robot, run.joints.q[keep])
    np.testing.assert_allclose(p_tool, p_fk, atol=2e-5)  # float32 in the file
    assert np.max(quat.rotation_angle(q_tool, q_fk)) < 1e-4


def test_the_hand_samples_are_at_their_own_stamps(run: pipeline.VerifyRun, recording: Recording) -> None:
    targets = run.targets
    assert targets is not None and not targets.valid.all(), "the fixture has occlusions"
    ok = targets.valid
    t, p = recording.array("/scene/hand", "Points3D:positions")
    np.testing.assert_array_equal(t, _since_t0(run, targets.t_ns[ok]))
    np.testing.assert_allclose(p[:, 0], targets.p[ok], atol=1e-6)
    _, axes = recording.array("/scene/hand", "Arrows3D:vectors")
    x_axis = quat.rotate(targets.q[ok], np.array([1.0, 0.0, 0.0]))
    np.testing.assert_allclose(
        axes[:, 0] / np.linalg.norm(axes[:, 0], axis=1, keepdims=True), x_axis, atol=1e-5
    )
    assert recording.static_value("/scene/hand", "CoordinateFrame:frame") == ["panda_link0"]
    cloud = recording.static_value("/scene/hand_samples", "Points3D:positions")
    np.testing.assert_allclose(np.array(cloud), targets.p[ok], atol=1e-6)


def test_the_command_pose_and_the_tool_path(run: pipeline.VerifyRun, recording: Recording) -> None:
    keep = thin(run.trajectory.t_ns, DEFAULT_RATE_3D_HZ)
    t, p = recording.array("/scene/command", "Points3D:positions")
    np.testing.assert_array_equal(t, _since_t0(run, run.trajectory.t_ns[keep]))
    np.testing.assert_allclose(p[:, 0], run.trajectory.p[keep], atol=1e-6)
    (strip,) = recording.static_value("/scene/tool_path", "LineStrips3D:strips")
    np.testing.assert_allclose(np.array(strip), run.trajectory.p[keep], atol=1e-6)


def test_plots_hold_every_sample_of_the_pipeline(run: pipeline.VerifyRun, recording: Recording) -> None:
    traj, joints = run.trajectory, run.joints
    grid = _since_t0(run, traj.t_ns)
    assert grid[0] == 0
    t, tau = recording.array("/plots/joint_torque/tau", "Scalars:scalars")
    np.testing.assert_array_equal(t, grid)
    for j in range(run.robot.nq):
        np.testing.assert_array_equal(tau[:, j], run.tau[:, j])
    _, q = recording.array("/plots/joint_position/q", "Scalars:scalars")
    np.testing.assert_array_equal(q, joints.q)
    assert recording.static_value("/plots/joint_torque/tau", "SeriesLines:names") == [
        f"τ{j + 1}" for j in range(run.robot.nq)
    ]
    for i, c in enumerate("wxyz"):
        t, q_c = recording.array(f"/plots/orientation/{c}/command", "Scalars:scalars")
        np.testing.assert_array_equal(t, grid)
        np.testing.assert_array_equal(q_c[:, 1], traj.q[:, i])
        assert traj.q_slerp is not None
        flip = np.einsum("ij,ij->i", traj.q_slerp, traj.q) < 0
        np.testing.assert_array_equal(q_c[:, 0], np.where(flip, -1.0, 1.0) * traj.q_slerp[:, i])
    _, omega = recording.array("/plots/angular_speed/command", "Scalars:scalars")
    np.testing.assert_array_equal(omega[:, 1], np.linalg.norm(traj.w, axis=1))
    assert omega[:, 0].max() <= run.config.upsample.omega_max_rad_s * (1 + 1e-9), "SLERP stage within ω_max"
    _, speed = recording.array("/plots/linear_speed/command", "Scalars:scalars")
    np.testing.assert_array_equal(speed[:, 1], np.linalg.norm(traj.v, axis=1))
    _, mm = recording.array("/plots/ik_residual/position_mm/value", "Scalars:scalars")
    np.testing.assert_array_equal(mm[:, 0], joints.residual_mm)
    _, deg = recording.array("/plots/ik_residual/rotation_deg/value", "Scalars:scalars")
    np.testing.assert_array_equal(deg[:, 0], joints.residual_deg)


def test_input_quaternions_at_their_stamps_in_the_output_hemisphere(
    run: pipeline.VerifyRun, recording: Recording
) -> None:
    targets = run.targets
    assert targets is not None
    ok = targets.valid
    t, w = recording.array("/plots/orientation/w/input", "Scalars:scalars")
    np.testing.assert_array_equal(t, _since_t0(run, targets.t_ns[ok]))
    np.testing.assert_array_equal(np.abs(w[:, 0]), np.abs(targets.q[ok, 0]))
    at = np.searchsorted(run.trajectory.t_ns, targets.t_ns[ok], side="right") - 1
    q_in = np.column_stack(
        [recording.array(f"/plots/orientation/{c}/input", "Scalars:scalars")[1] for c in "wxyz"]
    )
    assert np.all(np.einsum("ij,ij->i", q_in, run.trajectory.q[at]) >= 0.0)


def test_limits_span_the_whole_recording(run: pipeline.VerifyRun, recording: Recording) -> None:
    end = _since_t0(run, run.trajectory.t_ns[-1:])[0]
    t, omega_max = recording.array("/plots/angular_speed/limit", "Scalars:scalars")
    np.testing.assert_array_equal(t, [0, end])
    np.testing.assert_array_equal(omega_max[:, 0], [1.0, 1.0])
    _, v_max = recording.array("/plots/linear_speed/limit", "Scalars:scalars")
    np.testing.assert_array_equal(v_max[:, 0], [0.5, 0.5])
    lim = run.robot.limits
    _, q_lim = recording.array("/plots/joint_position/q_limits", "Scalars:scalars")
    np.testing.assert_array_equal(q_lim[0, 0::2], lim.q_min)
    np.testing.assert_array_equal(q_lim[0, 1::2], lim.q_max)
    _, tau_lim = recording.array("/plots/joint_torque/tau_limits", "Scalars:scalars")
    np.testing.assert_array_equal(tau_lim[1, 0::2], -lim.tau_max)
    np.testing.assert_array_equal(tau_lim[1, 1::2], lim.tau_max)
    _, mm = recording.array("/plots/ik_residual/position_mm/limit", "Scalars:scalars")
    np.testing.assert_array_equal(mm[:, 0], [run.config.checks.ik_residual_mm] * 2)


def test_findings_and_failed_checks_are_logged_at_their_time(
    run: pipeline.VerifyRun, recording: Recording
) -> None:
    t0 = run.trajectory.t_ns[0]
    t, text = recording.rows("/log/findings", "TextLog:text")
    want = sorted((t0 if f.t_ns is None else f.t_ns, f.code) for f in run.findings)
    # Findings at one time (those without a time are logged at t0) come in any order among themselves.
    assert sorted((int(a) + t0, b.split(":")[0]) for a, (b,) in zip(t, text.to_pylist(), strict=True)) == want
    failed = [c for c in run.checks if not c.passed]
    assert failed, "the fixture's run fails a check (a log entry to look at)"
    t, text = recording.rows("/log/checks", "TextLog:text")
    assert sorted(int(x) + t0 for x in t) == sorted(c.first_violation_t_ns for c in failed)
    assert {s.split(" ")[0] for (s,) in text.to_pylist()} == {c.id for c in failed}
    _, levels = recording.rows("/log/checks", "TextLog:level")
    assert set(levels.flatten().to_pylist()) == {"ERROR"}


# ---------------------------------------------------------------------------------------------
# Determinism, parameters, output rules


def test_same_input_twice_gives_recordings_rerun_calls_equal(
    run: pipeline.VerifyRun, rendered: tuple[Path, RecordingInfo], tmp_path: Path
) -> None:
    again = pipeline.verify(LOG, Selection(subject="Hand"), _config(), keep_stage1=True)
    second = render_recording(again, tmp_path / "again.rrd")
    assert second.recording_id == rendered[1].recording_id == recording_id(run)
    assert Recording(tmp_path / "again.rrd").store.recording_id == rendered[1].recording_id
    # The same data, in whatever order rerun's asynchronous batcher flushed its chunks (rerun's own
    # advice for comparing recordings: its data model is unordered).
    done = subprocess.run(
        [RERUN, "rrd", "compare", "--unordered", rendered[0], tmp_path / "again.rrd"],
        capture_output=True,
        text=True,
        check=False,
    )
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]


def test_3d_rate_thins_the_3d_only_and_changes_the_recording(
    run: pipeline.VerifyRun, rendered: tuple[Path, RecordingInfo], tmp_path: Path
) -> None:
    stats = render_recording(run, tmp_path / "sparse.rrd", rate_3d_hz=20)
    assert stats.recording_id != rendered[1].recording_id
    assert stats.size_bytes < rendered[1].size_bytes
    sparse = Recording(tmp_path / "sparse.rrd")
    keep = thin(run.trajectory.t_ns, 20)
    t, _ = sparse.array("/arm/joints/panda_joint4", "Transform3D:translation")
    np.testing.assert_array_equal(t, _since_t0(run, run.trajectory.t_ns[keep]))
    assert np.all(np.diff(t[:-1]) == 50_000_000)
    t, _ = sparse.array("/plots/joint_torque/tau", "Scalars:scalars")
    assert len(t) == len(run.trajectory)
    done = subprocess.run(
        [RERUN, "rrd", "compare", rendered[0], tmp_path / "sparse.rrd"], capture_output=True, check=False
    )
    assert done.returncode != 0


def test_thin_keeps_the_first_of_each_period_and_the_last() -> None:
    t = np.arange(0, 1_000_000_000 + 1, 1_000_000, dtype=np.int64) + 123
    np.testing.assert_array_equal(thin(t, 100.0), np.arange(0, 1001, 10))
    np.testing.assert_array_equal(thin(t[:-5], 100.0), [*range(0, 991, 10), 995])
    np.testing.assert_array_equal(thin(t, 5000.0), np.arange(1001))
    assert thin(t[:0], 100.0).shape == (0,)


def test_existing_output_is_refused_without_force(run: pipeline.VerifyRun, tmp_path: Path) -> None:
    out = tmp_path / "a.rrd"
    out.write_bytes(b"keep me")
    with pytest.raises(OutputError, match="exists"):
        render_recording(run, out)
    assert out.read_bytes() == b"keep me"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.rrd"], "no temporary file left behind"
    render_recording(run, out, force=True)
    assert out.read_bytes()[:4] == b"RRF2"


@pytest.mark.parametrize("rate", [0.0, -5.0, float("nan"), float("inf"), "fast", True])
def test_bad_3d_rate_is_a_config_error(run: pipeline.VerifyRun, tmp_path: Path, rate: Any) -> None:
    with pytest.raises(ConfigError, match="3D rate"):
        render_recording(run, tmp_path / "a.rrd", rate_3d_hz=rate)
    assert not (tmp_path / "a.rrd").exists()


def test_a_missing_mesh_is_a_model_error_naming_it(run: pipeline.VerifyRun, tmp_path: Path) -> None:
    urdf = tmp_path / "robot.urdf"
    urdf.write_text(
        run.robot.urdf_path.read_text().replace("meshes/visual/link3.dae", "meshes/visual/nope.dae"),
        encoding="utf-8",
    )
    robot = dataclasses.replace(run.robot, urdf_path=urdf)
    with pytest.raises(ModelError, match=r"nope\.dae.*not found"):
        resolved_urdf(robot)
    with pytest.raises(ModelError, match="nope"):
        render_recording(dataclasses.replace(run, robot=robot), tmp_path / "a.rrd")
    assert not (tmp_path / "a.rrd").exists()


def test_relative_and_package_mesh_names_become_absolute(run: pipeline.VerifyRun, tmp_path: Path) -> None:
    text = resolved_urdf(run.robot)
    assert "package://" not in text
    meshes = run.robot.urdf_path.parents[1] / "meshes"
    assert f'filename="{(meshes / "visual" / "link0.dae").resolve().as_posix()}"' in text
    urdf = tmp_path / "robot.urdf"
    (tmp_path / "m").mkdir()
    (tmp_path / "m" / "a.stl").write_bytes(b"solid a\nendsolid a\n")
    urdf.write_text(
        '<robot name="r"><link name="l"><visual><geometry><mesh filename="m/a.stl"/></geometry></visual>'
        "</link></robot>",
        encoding="utf-8",
    )
    text = resolved_urdf(dataclasses.replace(run.robot, urdf_path=urdf, package_dirs=()))
    assert f'filename="{(tmp_path / "m" / "a.stl").resolve().as_posix()}"' in text


def test_without_the_slerp_stage_or_the_targets(run: pipeline.VerifyRun, tmp_path: Path) -> None:
    """A trajectory CSV as input: no targets, no SLERP stage; the rest is there."""
    csv = tmp_path / "command.csv"
    write_trajectory(csv, run.trajectory, {})
    # The CSV already holds base-frame poses: an identity calibration takes them as they are.
    identity = dataclasses.replace(_config(), calibration=Calibration(mode="absolute"))
    plain = pipeline.verify(csv, None, identity)
    assert plain.targets is None
    stats = render_recording(plain, tmp_path / "plain.rrd")
    back = Recording(tmp_path / "plain.rrd")
    assert "/scene/hand" not in back.entities and "/plots/orientation/w/input" not in back.entities
    _, q_w = back.array("/plots/orientation/w/command", "Scalars:scalars")
    np.testing.assert_allclose(q_w[:, 0], run.trajectory.q[:, 0], atol=1e-11)
    assert back.static_value("/plots/angular_speed/command", "SeriesLines:names") == ["|ω| output"]
    assert stats.rows > 0


# ---------------------------------------------------------------------------------------------
# Streamed: the log piece by piece, each piece logged as it is computed


def _contents(path: Path) -> dict[tuple[str, str, str], Any]:
    """Every component of a recording as plain values: static ones as logged, temporal ones as
    (times, values) in time order, whatever the chunks they came in."""
    back = Recording(path)
    contents: dict[tuple[str, str, str], Any] = {}
    for entity, batches in back.static.items():
        for batch in batches:
            for name in batch.schema.names:
                if ":" in name:
                    contents["static", entity, name] = batch.column(name).to_pylist()
    for entity, batches in back.temporal.items():
        for name in {n for b in batches for n in b.schema.names if ":" in n}:
            t, values = back.rows(entity, name)
            contents["temporal", entity, name] = (t.tolist(), values.to_pylist())
    return contents


@pytest.fixture(scope="module")
def whole_contents(rendered: tuple[Path, RecordingInfo]) -> dict[tuple[str, str, str], Any]:
    return _contents(rendered[0])


@pytest.mark.parametrize("chunk", [100, 997, None], ids=["1s", "997", "default"])
def test_a_log_rendered_piece_by_piece_holds_the_whole_runs_data(
    run: pipeline.VerifyRun,
    rendered: tuple[Path, RecordingInfo],
    whole_contents: dict[tuple[str, str, str], Any],
    tmp_path: Path,
    chunk: int | None,
) -> None:
    out = tmp_path / "streamed.rrd"
    summary, stats = pipeline.render_streamed(
        LOG, Selection(subject="Hand"), _config(), out, chunk_samples=chunk
    )
    assert summary.checks == run.checks
    expected = rendered[1]
    for key in ("recording_id", "entities", "rows", "rows_3d", "rate_3d_hz"):
        assert getattr(stats, key) == getattr(expected, key), key
    contents = _contents(out)
    assert contents.keys() == whole_contents.keys()
    for key, value in whole_contents.items():
        assert contents[key] == value, key
    assert Recording(out).store.recording_id == expected.recording_id


def test_the_bytes_reach_the_file_as_the_pieces_come(
    monkeypatch: pytest.MonkeyPatch,
    rendered: tuple[Path, RecordingInfo],
    whole_contents: dict[tuple[str, str, str], Any],
    tmp_path: Path,
) -> None:
    """The file grows piece by piece (rerun holds no whole recording), and is one RRD stream that
    rerun's CLI finds sound and equal to the whole run's recording, chunk for chunk."""
    import mirrorkit.reporting.recording

    sizes: list[int] = []
    add = mirrorkit.reporting.recording.RecordingWriter.add

    def measured(self: mirrorkit.reporting.recording.RecordingWriter, *args: Any) -> None:
        add(self, *args)
        self._rec.flush()
        sizes.append(self.path.stat().st_size)

    monkeypatch.setattr(mirrorkit.reporting.recording.RecordingWriter, "add", measured)
    out = tmp_path / "streamed.rrd"
    _, stats = pipeline.render_streamed(LOG, Selection(subject="Hand"), _config(), out)
    assert len(sizes) >= 2 and sizes == sorted(sizes) and sizes[0] < sizes[-1]
    assert sizes[-1] > 0.8 * stats.size_bytes, "all but the last bits are in the file before the end"
    assert _contents(out) == whole_contents
    done = subprocess.run([RERUN, "rrd", "verify", out], capture_output=True, text=True, check=False)
    assert done.returncode == 0, done.stderr[-2000:]


def test_an_upsampled_command_rendered_piece_by_piece(run: pipeline.VerifyRun, tmp_path: Path) -> None:
    csv = tmp_path / "command.csv"
    write_trajectory(csv, run.trajectory, {})
    identity = dataclasses.replace(_config(), calibration=Calibration(mode="absolute"))
    whole = render_recording(pipeline.verify(csv, None, identity), tmp_path / "whole.rrd")
    _, stats = pipeline.render_streamed(csv, None, identity, tmp_path / "streamed.rrd")
    assert stats.recording_id == whole.recording_id and stats.rows == whole.rows
    assert _contents(tmp_path / "streamed.rrd") == _contents(tmp_path / "whole.rrd")


def test_render_on_the_command_line_streams_and_says_what_it_wrote(tmp_path: Path) -> None:
    from hostile import mirrorkit

    out = tmp_path / "x.rrd"
    done = mirrorkit(
        "render", LOG, "--subject", "Hand", "--scale", "0.5", "--set", "retarget.mirror=true", "-o", out
    )
    assert done.code in (0, 1), done.stderr  # 1: a check failed, the recording is written
    assert done.stderr.startswith(f"wrote {out} (") and "checks " in done.stderr
    assert "/arm/joints/panda_joint1" in Recording(out).temporal
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.rrd"]
    again = mirrorkit("render", LOG, "--subject", "Hand", "-o", out)
    assert again.code == 3 and "exists" in again.stderr


def test_render_of_many_logs_writes_one_recording_each(tmp_path: Path) -> None:
    from hostile import mirrorkit

    logs = tmp_path / "logs"
    logs.mkdir()
    for name in ("a.csv", "b.csv"):
        (logs / name).write_bytes(LOG.read_bytes())
    done = mirrorkit("render", logs, "--subject", "Hand", "--out-dir", tmp_path / "out", "--jobs", "1", "-q")
    assert done.code in (0, 1), done.stderr
    for name in ("a", "b"):
        (recording,) = (tmp_path / "out").glob(f"{name}*.rrd")
        assert "/plots/joint_torque/tau" in Recording(recording).temporal


def test_importing_the_module_does_not_import_rerun() -> None:
    code = "import sys, mirrorkit.reporting.recording; print('rerun' in sys.modules)"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert done.stdout.strip() == "False"


def test_render_of_a_failing_log_writes_the_recording_and_exits_1(tmp_path: Path) -> None:
    """As verify-limits: exit 1 when a check fails, naming the checks; the recording is written."""
    from click.testing import CliRunner

    from mirrorkit.cli.main import cli

    out = tmp_path / "t.rrd"
    result = CliRunner().invoke(cli, ["render", str(FIXTURES / "hand_tracker.csv"), "-o", str(out)])
    assert result.exit_code == 1, result.stderr
    assert "checks failed: " in result.stderr and "ik_residual" in result.stderr
    assert out.stat().st_size > 0
