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
from mirrorkit.cli.options import ADVANCED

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
    from mirrorkit.robot import dynamics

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
        (("--set", "upsample.rate_hz=7"), "rate_hz must be a positive integer that divides 1e9"),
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


# --- --set, and the options that moved to it (issue 20; the help and its groups: test_help.py) ---


def _report_config(tmp_path: Path, *args: str) -> tuple[dict[str, Any], str]:
    report = tmp_path / "r.json"
    code, _, err = run(
        "verify-limits", str(FIXTURES / "hand_nexus.csv"), "--subject", "Hand", "--config",
        str(FIXTURES / "demo.toml"), "--report", str(report), "--no-advice", "--force", "-q", *args,
    )  # fmt: skip
    assert code in (0, 1), err
    return json.loads(report.read_text())["config"], err


def test_set_gives_any_key_and_an_option_wins_over_it(tmp_path: Path) -> None:
    config, err = _report_config(
        tmp_path,
        "--set", "ik.torque_limits=false",
        "--set", "upsample.max_gap_s=2.5",
        "--set", "limits.ddq_max=[5, 5, 5, 5, 8, 8, 8]",
        "--set", "upsample.omega_max_rad_s=1.5",
        "--omega-max", "1.25",
        "--set", "retarget.scale=0.2",
    )  # fmt: skip
    assert err == ""
    assert config["ik"]["torque_limits"] is False  # on by default
    assert config["upsample"]["max_gap_s"] == 2.5
    assert config["limits"]["ddq_max"] == [5, 5, 5, 5, 8, 8, 8]
    assert config["upsample"]["omega_max_rad_s"] == 1.25  # the option over --set
    assert config["retarget"]["scale"] == 0.2  # --set over the file (demo.toml sets scale)


def test_set_is_over_the_config_file(tmp_path: Path) -> None:
    cfg = tmp_path / "c.toml"
    cfg.write_text("[upsample]\nmax_gap_s = 5.0\n[ik]\ntorque_limits = false\n")
    report = tmp_path / "r.json"
    code, _, err = run(
        "verify-limits", str(FIXTURES / "hand_nexus.csv"), "--subject", "Hand", "--config", str(cfg),
        "--set", "upsample.max_gap_s=7", "--report", str(report), "--no-advice", "-q",
    )  # fmt: skip
    assert code in (0, 1), err
    config = json.loads(report.read_text())["config"]
    assert config["upsample"]["max_gap_s"] == 7.0 and config["ik"]["torque_limits"] is False


@pytest.mark.parametrize(
    ("setting", "fragments"),
    [
        ("upsample.max_gapp=0.2", ("upsample.max_gapp: unknown key", "close ones: upsample.max_gap_s")),
        ("upsample.scale=0.5", ("upsample.scale: unknown key", "retarget.scale")),
        ("ik.torque_limit=true", ("ik.torque_limit: unknown key", "ik.torque_limits")),
        ("upsample.max_gap_s=-1", ("upsample.max_gap_s", "must be a number from 0.001 to 1e+06")),
        ("upsample.max_gap_s=abc", ("upsample.max_gap_s", "not a TOML value")),
        ("ik.torque_limits=yes", ("ik.torque_limits", "true or false")),
        ("upsample.method=spline", ("upsample.method", "one of filtered-slerp, slerp, filter")),
        ("render.rate_3d_hz=50", ("render.rate_3d_hz", "does not read [render]")),
        ("upsample", ("is not table.key=value",)),
    ],
)
def test_a_bad_set_is_a_usage_error_naming_the_key(
    tmp_path: Path, setting: str, fragments: tuple[str, ...]
) -> None:
    report = tmp_path / "r.json"
    code, _, err = run(
        "verify-limits", str(FIXTURES / "hand_nexus.csv"), "--set", setting, "--report", str(report)
    )
    assert_one_line_error(code, err, 2, f"error: --set {setting.partition('=')[0]}", *fragments)
    assert not report.exists()


def test_upsample_reads_only_upsample_keys_from_set(tmp_path: Path) -> None:
    out = tmp_path / "o.csv"
    args = ("upsample", str(FIXTURES / "hand_nexus.csv"), "--subject", "Hand", "-o", str(out), "-q")
    code, _, err = run(*args, "--set", "retarget.scale=0.5")
    assert code == 2 and "does not read [retarget]" in err
    code, _, err = run(*args, "--set", "upsample.method=slerp", "--set", "upsample.rate_hz=500")
    assert code == 0, err
    rows = out.read_text().splitlines()[1:3]
    assert int(rows[1].split(",")[0]) - int(rows[0].split(",")[0]) == 2_000_000  # 500 Hz


@pytest.mark.parametrize(
    ("old", "new"),
    [
        (("--max-gap", "100"), ("--set", "upsample.max_gap_s=100")),
        (("--no-sync",), ("--set", "upsample.sync=false")),
        (("--method", "slerp"), ("--set", "upsample.method=slerp")),
        (("--mirror",), ("--set", "retarget.mirror=true")),
        (("--anchor", "center"), ("--set", "retarget.anchor=center")),
        (("--payload-mass", "1.5", "--payload-com", "0,0,0.05"), ("--set", "robot.payload_mass_kg=1.5")),
        (("--ee-frame", "panda_hand_tcp"), ("--set", "robot.ee_frame=panda_hand_tcp")),
    ],
)
def test_a_moved_option_still_works_with_one_deprecation_line(
    tmp_path: Path, old: tuple[str, ...], new: tuple[str, ...]
) -> None:
    before, err = _report_config(tmp_path, *old)
    warnings = [line for line in err.splitlines() if "deprecated" in line]
    assert len(warnings) == (2 if "--payload-com" in old else 1), err
    assert warnings[0].startswith(f"mirrorkit: warning: {old[0]} is deprecated")
    assert f"use {new[0]} {new[1]}" in warnings[0], warnings[0]
    payload = ("--set", "robot.payload_com_m=[0, 0, 0.05]") if "--payload-com" in old else ()
    after, err = _report_config(tmp_path, *new, *payload)
    assert err == ""
    assert before == after


def test_joints_out_is_a_flag_in_a_batch(tmp_path: Path) -> None:
    logs = [str(FIXTURES / "hand_nexus.csv"), str(FIXTURES / "hand_ros1.bag")]
    out = tmp_path / "out"
    code, _, err = run(
        "verify-limits",
        *logs,
        "--subject",
        "Hand",
        "--out-dir",
        str(out),
        "--no-advice",
        "-q",
        "--joints-out",
    )
    assert code in (0, 1, 3), err
    assert sorted(p.name for p in out.glob("*.joints.csv")), list(out.iterdir())
    code, _, err = run("verify-limits", logs[0], "--subject", "Hand", "--joints-out")
    assert code == 2 and "--joints-out names the output for one log" in err


def _documented_command_lines() -> list[tuple[str, str, list[str]]]:
    """Every ``mirrorkit COMMAND ...`` line of README.md and docs/*.md (with its continuation
    lines): (file, command, its ``--options``)."""
    import re

    root = Path(__file__).resolve().parents[2]
    found = []
    for doc in [root / "README.md", *sorted((root / "docs").glob("*.md"))]:
        text = re.sub(r"\\\n\s*", " ", doc.read_text(encoding="utf-8"))
        for match in re.finditer(r"mirrorkit (info|upsample|verify-limits|render|warmup)\b([^\n`|]*)", text):
            options = re.findall(r"(?<![\w-])(--[a-z0-9][a-z0-9-]*)", match.group(2))
            found.append((doc.name, match.group(1), options))
    return found


def test_every_documented_command_line_uses_options_the_command_has() -> None:
    """README.md and docs/*.md: each option of each command line shown is one of the command's,
    and not one of the spellings that moved to --set (those are in docs/cli.md's table only)."""
    lines = _documented_command_lines()
    assert len(lines) > 30
    for doc, command, options in lines:
        params = cli.commands[command].params  # type: ignore[attr-defined]
        known = {o for p in params for o in (*p.opts, *p.secondary_opts)} | {"--help"}
        hidden = {  # the moved ones; an advanced one (--help-all's) may be shown
            o
            for p in params
            if getattr(p, "hidden", False) and p.name not in ADVANCED
            for o in (*p.opts, *p.secondary_opts)
        }
        for option in options:
            assert option in known, f"{doc}: mirrorkit {command} ... {option}: no such option"
            assert option not in hidden, f"{doc}: mirrorkit {command} ... {option}: moved, use --set"


def test_the_advice_repeats_set_and_writes_a_moved_option_as_its_set() -> None:
    """The command lines the advice prints (cli.main._command_line) repeat each --set and give a
    moved option as its --set replacement, so that they run without a deprecation line."""
    from mirrorkit.cli.main import VERIFY_OUTPUT_OPTIONS, _command_line

    command = cli.commands["verify-limits"]  # type: ignore[attr-defined]
    args = ["log.csv", "--set", "ik.torque_limits=true", "--max-gap", "5", "--no-sync", "--scale", "0.5"]
    args += ["--report", "r.json"]
    runner = CliRunner()
    with runner.isolation():
        ctx = command.make_context("verify-limits", args)
        argv = _command_line(ctx, drop=VERIFY_OUTPUT_OPTIONS)
    assert argv[:3] == ["mirrorkit", "verify-limits", "log.csv"]
    assert "--max-gap" not in argv and "--no-sync" not in argv and "--report" not in argv
    pairs = {(argv[i], argv[i + 1]) for i in range(len(argv) - 1)}
    assert ("--set", "ik.torque_limits=true") in pairs
    assert ("--set", "upsample.max_gap_s=5") in pairs
    assert ("--set", "upsample.sync=false") in pairs
    assert ("--scale", "0.5") in pairs


def test_set_reaches_every_log_of_a_batch_under_a_manifest_row(tmp_path: Path) -> None:
    """--set is part of the command line each log's parameters are made from; a manifest row's own
    setting still wins over it."""
    manifest = tmp_path / "m.csv"
    nexus, bag = FIXTURES / "hand_nexus.csv", FIXTURES / "hand_ros1.bag"
    manifest.write_text(f"log,subject,scale\n{nexus},Hand,0.25\n{bag},,\n")
    out = tmp_path / "out"
    code, _, err = run(
        "verify-limits", "--manifest", str(manifest), "--out-dir", str(out), "--no-advice", "-q",
        "--jobs", "1", "--set", "retarget.scale=0.2", "--set", "ik.torque_limits=false",
    )  # fmt: skip
    assert code in (0, 1), err
    configs = {p.name: json.loads(p.read_text())["config"] for p in out.glob("*.report.json")}
    assert len(configs) == 2, list(out.iterdir())
    scales = sorted(c["retarget"]["scale"] for c in configs.values())
    assert scales == [0.2, 0.25]
    assert all(c["ik"]["torque_limits"] is False for c in configs.values())


def test_render_takes_its_3d_rate_from_set_and_a_batch_from_the_file(tmp_path: Path) -> None:
    """[render] rate_3d_hz: --set for one log (the deprecated --3d-rate the same), the config file's
    for a batch too (a batch read only the option before)."""
    log = str(FIXTURES / "hand_nexus.csv")
    sizes = {}
    for name, args in {
        "default": (),
        "set": ("--set", "render.rate_3d_hz=5"),
        "moved": ("--3d-rate", "5"),
    }.items():
        code, _, err = run(
            "render", log, "--subject", "Hand", "-o", str(tmp_path / f"{name}.rrd"), "-q", *args
        )
        assert code in (0, 1), err
        sizes[name] = (tmp_path / f"{name}.rrd").stat().st_size
    # The arm's transforms at 5 Hz instead of 100 Hz: some 0.3 MB less (the plots keep every sample).
    assert abs(sizes["set"] - sizes["moved"]) < 20_000 < 100_000 < sizes["default"] - sizes["set"], sizes
    cfg = tmp_path / "slow.toml"
    cfg.write_text("[render]\nrate_3d_hz = 5.0\n")
    for name, args in {"plain": (), "file": ("--config", str(cfg))}.items():
        code, _, err = run(
            "render", log, "--subject", "Hand", "--out-dir", str(tmp_path / name), "-q", "--jobs", "1", *args
        )
        assert code in (0, 1), err
    (plain,), (slow,) = (list((tmp_path / n).glob("*.rrd")) for n in ("plain", "file"))
    assert plain.stat().st_size - slow.stat().st_size > 100_000
