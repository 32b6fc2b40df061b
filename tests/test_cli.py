"""The command line: exit codes, one-line errors without tracebacks, lazy imports, info output."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
from click.testing import CliRunner
from conftest import FIXTURES

from mirrorkit.cli.main import cli

HEAVY = ("numpy", "scipy", "numba", "rosbags", "mcap", "pinocchio", "rerun", "matplotlib")


def run(*args: str) -> tuple[int, str, str]:
    result = CliRunner().invoke(cli, list(args))
    return result.exit_code, result.stdout, result.stderr


def assert_one_line_error(code: int, err: str, expected_code: int, *fragments: str) -> None:
    assert code == expected_code, err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("mirrorkit: error: "), err
    assert "Traceback" not in err
    for fragment in fragments:
        assert fragment in lines[0], f"{fragment!r} not in {lines[0]!r}"


def test_help_imports_no_heavy_package() -> None:
    code = (
        "import sys; from mirrorkit.cli.main import cli\n"
        "try:\n    cli(['--help'])\nexcept SystemExit:\n    pass\n"
        f"print('heavy:' + ','.join(m for m in {HEAVY!r} if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert "Commands:" in out.stdout
    assert out.stdout.strip().splitlines()[-1] == "heavy:"


def test_console_script_runs() -> None:
    exe = Path(sys.executable).parent / "mirrorkit"
    out = subprocess.run([str(exe), "--version"], capture_output=True, text=True, check=True)
    assert "0.1.0" in out.stdout


def test_info_text_names_streams_rate_gaps_and_findings() -> None:
    code, out, _ = run("info", str(FIXTURES / "hand_nexus.csv"), "--subject", "Hand")
    assert code == 0
    assert "vicon-nexus-csv" in out
    assert "* Hand:Hand  vicon/segment  (900 samples)" in out
    assert "rate: 100.00 Hz of new poses estimated, samples at 100.00 Hz, 100 Hz declared" in out
    assert "3.090 s - 3.250 s  (15 missing)" in out
    assert "hemisphere_flip" in out


def test_info_json_has_the_documented_keys() -> None:
    code, out, _ = run("info", str(FIXTURES / "hand_ros2_tf"), "--frame", "hand", "--json")
    assert code == 0
    info = json.loads(out)
    for key in (
        "format",
        "streams",
        "selected",
        "samples",
        "valid_samples",
        "duration_s",
        "rate_hz",
        "declared_rate_hz",
        "jitter_ms",
        "message_rate_hz",
        "held_samples",
        "gaps",
        "holds",
        "findings",
    ):
        assert key in info
    assert info["selected"] == "world->hand"
    assert {"name": "world->elbow", "type": "tf2_msgs/msg/TFMessage", "samples": 440} in info["streams"]


def test_missing_file_is_exit_3(tmp_path: Path) -> None:
    missing = tmp_path / "nope.csv"
    assert_one_line_error(*run("info", str(missing))[::2], 3, f"{missing}: no such file; check the path")


def test_ambiguous_selection_lists_candidates() -> None:
    code, _, err = run("info", str(FIXTURES / "hand_ros2_tf"))
    assert_one_line_error(code, err, 3, "world->hand", "world->elbow", "--frame")


def test_usage_error_is_exit_2() -> None:
    code, _, err = run("info", str(FIXTURES / "hand_nexus.csv"), "--time", "sometimes")
    assert code == 2
    assert "Traceback" not in err


def test_unknown_error_is_exit_4_without_traceback(monkeypatch: pytest.MonkeyPatch) -> None:
    from mirrorkit import pipeline

    def boom(*args: object, **kwargs: object) -> None:
        raise RuntimeError("kaboom")

    monkeypatch.setattr(pipeline, "inspect", boom)
    code, _, err = run("info", str(FIXTURES / "hand_nexus.csv"))
    assert_one_line_error(code, err, 4, "internal error: RuntimeError: kaboom", "--debug")


def test_a_broken_contract_inside_the_pipeline_is_exit_4(monkeypatch: pytest.MonkeyPatch) -> None:
    # Wrong shapes handed to a stage are a bug of its caller: ValueError, so exit 4 (not 3, which
    # would blame the input).
    from mirrorkit.robot.model import dynamics

    real = dynamics.inverse_dynamics

    def sliced(robot: Any, q: Any, dq: Any, ddq: Any) -> Any:
        return real(robot, q[:, :-1], dq[:, :-1], ddq[:, :-1])

    monkeypatch.setattr(dynamics, "inverse_dynamics", sliced)
    code, _, err = run("verify-limits", str(FIXTURES / "hand_nexus.csv"), "--subject", "Hand", "-q")
    assert_one_line_error(code, err, 4, "internal error: ValueError: q must have shape (M, 7)", "--debug")


# The failure ladder, through the command line, for every format. Each damaged file must give exit 3
# and one line naming the file.
def _damaged(tmp_path: Path, name: str, data: bytes) -> Path:
    path = tmp_path / name
    path.write_bytes(data)
    return path


def _ladder() -> list[tuple[str, str, bytes, str]]:
    cases: list[tuple[str, str, bytes, str]] = [("empty", "log.csv", b"", "file is empty")]
    rng_bytes = bytes(range(256)) * 8
    nexus = (FIXTURES / "hand_nexus.csv").read_bytes()
    cases += [
        ("nexus-header-only", "n.csv", b"\n".join(nexus.split(b"\n")[:5]) + b"\n", "n.csv"),
        ("nexus-garbage", "n.csv", b"Segments\r\nthis is not, a vicon file\r\n\x00\x01", "n.csv"),
        ("random-behind-csv", "n.csv", b"Trajectories\r\n" + rng_bytes, "n.csv"),
        ("garbage", "g.dat", b"hello world\n", "not a known log format"),
    ]
    for magic_name in ("hand_ros1.bag", "hand_odom.mcap", "hand_foxglove.mcap"):
        data = (FIXTURES / magic_name).read_bytes()
        cases.append((f"{magic_name}-random", magic_name, data[:16] + rng_bytes, magic_name))
        for frac in (0.1, 0.5, 0.9):
            cases.append(
                (f"{magic_name}-truncated-{frac}", magic_name, data[: int(len(data) * frac)], magic_name)
            )
    return cases


@pytest.mark.parametrize(("case", "name", "data", "fragment"), _ladder(), ids=[c[0] for c in _ladder()])
def test_failure_ladder(tmp_path: Path, case: str, name: str, data: bytes, fragment: str) -> None:
    path = _damaged(tmp_path, name, data)
    code, _, err = run("info", str(path))
    assert_one_line_error(code, err, 3, fragment)


def test_debug_shows_traceback(tmp_path: Path) -> None:
    env = {**os.environ}
    exe = Path(sys.executable).parent / "mirrorkit"
    out = subprocess.run(
        [str(exe), "--debug", "info", str(tmp_path / "x")], capture_output=True, text=True, env=env
    )
    assert out.returncode == 3
    assert "Traceback" in out.stderr


@pytest.mark.parametrize(
    ("args", "fragment"),
    [
        (("--omega-max", "0"), "error: --omega-max must be a number from 1e-06 to 1000"),
        (("--omega-max", "nan"), "error: --omega-max must be a number from 1e-06 to 1000"),
        (("--v-max", "-1"), "error: --v-max must be a number from 1e-06 to 1000"),
        (("--rate", "7"), "error: --rate must be a positive integer that divides 1e9"),
        (("--max-duration", "-1"), "error: --max-duration must be"),
    ],
)
def test_invalid_upsample_parameters_are_exit_3(tmp_path: Path, args: tuple[str, ...], fragment: str) -> None:
    out = tmp_path / "o.csv"
    code, _, err = run(
        "upsample", str(FIXTURES / "hand_nexus.csv"), "--subject", "Hand", "-o", str(out), *args
    )
    assert_one_line_error(code, err, 3, fragment)
    assert not out.exists()


def test_config_file_unknown_key_and_limit_overrides(tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text("[upsample]\nomega_max = 2.0\n")
    code, _, err = run(
        "upsample", str(FIXTURES / "hand_ros1.bag"), "-o", str(tmp_path / "o.npz"), "--config", str(bad)
    )
    assert_one_line_error(
        code, err, 3, "bad.toml", "unknown key 'omega_max' in [upsample]", "omega_max_rad_s"
    )
    good = tmp_path / "good.toml"
    good.write_text(
        "[retarget]\nmirror = true\nscale = 0.3\n\n[limits]\ntau_max = [50, 50, 50, 50, 10, 10, 10]\n"
    )
    report = tmp_path / "r.json"
    code, _, err = run(
        "verify-limits", str(FIXTURES / "hand_ros1.bag"), "--config", str(good), "--report", str(report)
    )
    assert code in (0, 1), err
    data = json.loads(report.read_text())
    assert data["robot"]["limits"]["tau_max"] == [50, 50, 50, 50, 10, 10, 10]
    assert data["config"]["retarget"]["scale"] == 0.3
    assert next(c for c in data["checks"] if c["id"] == "joint_torque")["limit"] in (50, 10)


def test_upsample_summary_and_each_output_format(tmp_path: Path) -> None:
    for suffix in ("csv", "npz", "mcap"):
        out = tmp_path / f"o.{suffix}"
        code, _, err = run("upsample", str(FIXTURES / "hand_odom.mcap"), "-o", str(out))
        assert code == 0, err
        assert out.stat().st_size > 0
        assert "max |w|" in err and "delay" in err and f"wrote {out}" in err
    code, _, err = run("upsample", str(FIXTURES / "hand_odom.mcap"), "-o", str(tmp_path / "o.csv"), "--quiet")
    assert code == 3 and "output exists" in err


def test_progress_bar_only_after_a_while_and_only_when_enabled(monkeypatch: pytest.MonkeyPatch) -> None:
    import io

    from mirrorkit.cli import progress

    quiet = io.StringIO()
    progress.ProgressBar(quiet, enabled=False)("ik", 0.5)
    assert quiet.getvalue() == ""
    soon = io.StringIO()
    progress.ProgressBar(soon, enabled=True)("ik", 0.5)
    assert soon.getvalue() == ""  # a quick job shows no bar
    monkeypatch.setattr(progress, "SHOW_AFTER_S", 0.0)
    shown = io.StringIO()
    bar = progress.ProgressBar(shown, enabled=True)
    bar("ik", 0.5)
    bar.clear()
    assert "[###############...............]  50%  ik" in shown.getvalue()
    assert shown.getvalue().endswith("\r")


def test_info_text_reads_right_without_a_rate_and_with_one_stretch() -> None:
    from mirrorkit import pipeline
    from mirrorkit.cli.text import format_info
    from mirrorkit.core.stream import Selection

    info = pipeline.inspect(FIXTURES / "hand_nexus.csv", Selection(subject="Hand")).to_json()
    info.update(rate_hz=None, held_samples=1, holds=[{"start_s": 1.0, "end_s": 2.0, "samples": 1}])
    text = format_info(info)
    assert "rate of new poses: not estimated" in text and "unknown of new poses" not in text
    assert "held (the pose repeats): 1 sample, 1 stretch at rest or held" in text


@pytest.mark.parametrize(
    ("log", "topic"), [("hand_ros1.bag", "/vicon/hand/pose"), ("hand_odom.mcap", "/hand/odom")]
)
def test_frame_on_a_log_without_tf_names_its_pose_topics(log: str, topic: str) -> None:
    code, _, err = run("info", str(FIXTURES / log), "--frame", "hand")
    assert code == 3
    assert err.count("\n") == 1
    assert f"this log has none; its pose topics: {topic}; drop --frame/--parent" in err
