"""Hostile input, faults and signals (issue 11), as a failure ladder: each input is built here, and
the exit code and the one line on stderr are asserted. Each of these crashed, hung, ate memory or
destroyed a file before."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import FIXTURES
from hostile import (
    TRACKER_HEAD,
    chain_urdf,
    foxglove_mcap,
    leftovers,
    mirrorkit,
    pose_json,
    tracker_csv,
    tracker_rows,
)

from mirrorkit.core.errors import OutputError
from mirrorkit.io.outputs import Outputs
from mirrorkit.robot.files import example_robot_data_file

NEXUS = FIXTURES / "hand_nexus.csv"
MIRRORKIT = (sys.executable, "-c", "from mirrorkit.cli.main import main; main()")
BAG = FIXTURES / "hand_ros2_mcap"


def digest(path: Path) -> str:
    """A hash of a file, or of every file of a folder, names included."""
    h = hashlib.sha256()
    for p in sorted([path] if path.is_file() else path.rglob("*")):
        h.update(p.name.encode())
        if p.is_file():
            h.update(p.read_bytes())
    return h.hexdigest()


def write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


# --- resources: bounded whatever the input ---------------------------------------------------------


def test_a_row_padded_with_millions_of_commas_is_read_as_it_is(tmp_path: Path) -> None:
    rows = tracker_rows(range(1, 201))
    rows[0] += "," * 5_000_000
    log = tracker_csv(tmp_path / "padded.csv", rows=rows)
    out = mirrorkit("info", log, "--json")
    assert out.code == 0, out.stderr
    assert json.loads(out.stdout)["samples"] == 200


def test_a_value_beyond_the_labelled_columns_is_refused(tmp_path: Path) -> None:
    rows = tracker_rows(range(1, 201))
    rows[3] += "," * 1000 + "7"
    log = tracker_csv(tmp_path / "extra.csv", rows=rows)
    mirrorkit("info", log).error(3, "line 9, column 1009", "a value stands in a column without a label")


def test_a_label_row_of_millions_of_columns_is_refused(tmp_path: Path) -> None:
    log = write(tmp_path / "wide.csv", wide_head(1_000_000) + "\n".join(tracker_rows(range(1, 201))) + "\n")
    mirrorkit("info", log).error(3, "line 4", "far too few for the 1,000,009 columns")


def wide_head(extra: int) -> str:
    """The Tracker header with ``extra`` more labels (distinct) on its label row."""
    labels = "".join(f",L{k}" for k in range(extra))
    return TRACKER_HEAD.replace("TX,TY,TZ,RX,RY,RZ,RW", "TX,TY,TZ,RX,RY,RZ,RW" + labels)


@pytest.mark.parametrize(
    ("option", "key"),
    [
        ("--v-max=1e-300", "v_max_m_s"),
        ("--omega-max=1e-12", "omega_max_rad_s"),
        ("--set=upsample.a_max_m_s2=1e-300", "a_max_m_s2"),
        ("--set=upsample.alpha_max_rad_s2=1e-300", "alpha_max_rad_s2"),
    ],
)
def test_tiny_limits_are_refused_naming_the_option(tmp_path: Path, option: str, key: str) -> None:
    out = mirrorkit("upsample", NEXUS, "-o", tmp_path / "x.csv", option)
    if option.startswith("--set"):  # a usage error naming the key
        out.error(2, f"--set upsample.{key}: {key} must be a number from 1e-06")
    else:
        out.error(3, f"{option.split('=')[0]} must be a number from 1e-06")
    # The same value from a config file names the file and the key.
    cfg = write(tmp_path / "c.toml", f"[upsample]\n{key} = {option.rpartition('=')[2]}\n")
    out = mirrorkit("upsample", NEXUS, "-o", tmp_path / "x.csv", "--config", cfg)
    out.error(3, f"c.toml: [upsample] {key} must be a number from 1e-06")
    assert not (tmp_path / "x.csv").exists() and leftovers(tmp_path) == []


def test_the_lowest_limits_end_the_tail_within_its_bound(tmp_path: Path) -> None:
    log = tracker_csv(tmp_path / "t.csv")
    out = tmp_path / "x.csv"
    done = mirrorkit("upsample", log, "-o", out, "--v-max=1e-6", "--omega-max=1e-6")
    assert done.code == 0, done.stderr
    assert "tail_not_settled" in done.stderr
    rows = len(out.read_text().splitlines()) - 1
    assert 60_000 < rows <= 2000 + 60_000 + 1  # 2 s of log, at most 60 s of tail


@pytest.mark.parametrize("rate", ["1000000000", "2000000"])
def test_huge_rates_are_refused_naming_the_option(tmp_path: Path, rate: str) -> None:
    out = mirrorkit("upsample", NEXUS, "-o", tmp_path / "x.csv", "--set", f"upsample.rate_hz={rate}")
    out.error(2, f"--set upsample.rate_hz: rate_hz must be a whole number from 1 to 100000 [Hz], got {rate}")


def test_huge_grids_are_refused_with_their_size_and_how_to_cap_them(tmp_path: Path) -> None:
    cfg = write(tmp_path / "c.toml", "[upsample]\nrate_hz = 100000\nmax_samples = 1000000\n")
    out = mirrorkit("upsample", NEXUS, "-o", tmp_path / "x.csv", "--config", cfg)
    out.error(
        3,
        "the output would hold up to 6,899,001 samples",
        "more than max_samples = 1,000,000",
        "a lower rate (--set upsample.rate_hz=N)",
    )


def test_a_log_beyond_max_samples_is_refused_with_the_duration_that_fits(tmp_path: Path) -> None:
    cfg = write(tmp_path / "c.toml", "[upsample]\nmax_samples = 61000\n")
    log = tracker_csv(tmp_path / "t.csv")
    out = mirrorkit("upsample", log, "-o", tmp_path / "x.csv", "--config", cfg)
    out.error(3, "up to 61,991 samples (1.99 s at 1000 Hz", "max_samples = 61,000", "--max-duration 0.999,")
    ok = mirrorkit("upsample", log, "-o", tmp_path / "x.csv", "--config", cfg, "--max-duration=0.999")
    assert ok.code == 0, ok.stderr
    assert "truncated: only the first 0.999 s" in ok.stderr


def test_frames_a_year_apart_end_the_command_at_the_first_gap(tmp_path: Path) -> None:
    year = 100 * 365 * 24 * 3600
    log = tracker_csv(tmp_path / "years.csv", frames=[1 + k * year for k in range(50)])
    out = mirrorkit("upsample", log, "-o", tmp_path / "x.csv")
    out.error(3, "sample 1", "no valid sample for 3.1536e+07 s", "longer than max_gap_s = 300 s")


def test_a_two_hour_gap_is_not_filled_and_the_part_before_it_can_be_taken(tmp_path: Path) -> None:
    frames = [*range(1, 1201), *range(1201 + 720_000, 1201 + 720_000 + 100)]
    log = tracker_csv(tmp_path / "gap.csv", frames=frames)
    began = time.monotonic()
    line = mirrorkit("upsample", log, "-o", tmp_path / "x.csv").error(
        3, "sample 1200", "no valid sample for 7200"
    )
    assert time.monotonic() - began < 10
    assert "--max-duration 11.99" in line and "--set upsample.max_gap_s=7201" in line
    ok = mirrorkit("upsample", log, "-o", tmp_path / "x.csv", "--max-duration=11.99", "-q")
    assert ok.code == 0, ok.stderr
    assert len((tmp_path / "x.csv").read_text().splitlines()) < 11_990 + 60_000 + 2


RLIMIT_CASES = """
import json, resource, sys
resource.setrlimit(resource.RLIMIT_AS, (1 << 30, 1 << 30))
from mirrorkit.cli.main import cli
codes = []
for args in json.loads(sys.argv[1]):
    try:
        cli(args, standalone_mode=False)
        codes.append(0)
    except SystemExit as exc:
        codes.append(exc.code)
print(json.dumps(codes))
"""


@pytest.mark.slow
def test_no_input_of_ten_megabytes_takes_a_gigabyte(tmp_path: Path) -> None:
    rows = tracker_rows(range(1, 201))
    rows[0] += "," * 9_000_000
    padded = tracker_csv(tmp_path / "padded.csv", rows=rows)
    wide = write(tmp_path / "wide.csv", wide_head(1_000_000) + "\n".join(tracker_rows(range(1, 2001))) + "\n")
    years = tracker_csv(tmp_path / "years.csv", frames=[1 + k * 3_153_600_000 for k in range(50)])
    deep = foxglove_mcap(tmp_path / "deep.mcap", [b"[" * 9_000_000])
    assert max(p.stat().st_size for p in (padded, wide, years, deep)) <= 10_000_000
    out = str(tmp_path / "x.csv")
    rate = write(tmp_path / "rate.toml", "[upsample]\nrate_hz = 2000000\n")
    cases = [
        ["info", str(padded)],
        ["upsample", str(padded), "-o", out, "--force", "-q"],
        ["info", str(wide)],
        ["upsample", str(years), "-o", out, "--force", "-q"],
        ["upsample", str(NEXUS), "-o", out, "--force", "-q", "--config", str(rate)],
        ["upsample", str(NEXUS), "-o", out, "--force", "-q", "--v-max", "1e-6"],
        ["info", str(deep)],
    ]
    done = subprocess.run(
        [sys.executable, "-c", RLIMIT_CASES, json.dumps(cases)], capture_output=True, text=True, timeout=300
    )
    assert done.returncode == 0, done.stderr[-3000:]
    assert json.loads(done.stdout.splitlines()[-1]) == [0, 0, 3, 3, 3, 0, 3], done.stderr[-3000:]
    assert "MemoryError" not in done.stderr and "internal error" not in done.stderr


# --- time stamps: never wrap, never overflow -------------------------------------------------------


def test_frames_near_two_to_the_63_ns_are_refused(tmp_path: Path) -> None:
    log = tracker_csv(tmp_path / "late.csv", frames=[1, 2, 3])
    text = log.read_text().replace("Objects\n100\n", "Objects\n1\n")
    rows = text.splitlines()
    rows[-1] = "9223372036," + rows[-1].split(",", 1)[1]
    write(log, "\n".join(rows) + "\n")
    mirrorkit("info", log).error(3, "line 8", "frame 9223372036 at 1 Hz is more than 2^62 ns")


def test_zero_header_stamps_with_a_log_time_near_two_to_the_63_are_refused(tmp_path: Path) -> None:
    payloads = [pose_json(i, sec=0, nsec=0) for i in range(5)]
    log = foxglove_mcap(tmp_path / "f.mcap", payloads, log_ns=[2**63 - 50 + i for i in range(5)])
    mirrorkit("info", log).error(3, "/hand message 0", "log time 9.223372e+18 ns", "outside the range")


@pytest.mark.parametrize(
    ("sec", "words"),
    [
        (10**10, "timestamp.sec = 10000000000 is outside"),
        (2**62, "timestamp.sec = 4611686018427387904 is outside"),
        (12.5, "timestamp.sec must be a JSON integer, got 12.5"),
        ("12", "timestamp.sec must be a JSON integer, got '12'"),
    ],
)
def test_foxglove_stamps_out_of_range_or_of_the_wrong_type_name_the_message(
    tmp_path: Path, sec: object, words: str
) -> None:
    payloads = [pose_json(i) for i in range(10)]
    payloads[7] = pose_json(7, sec=sec)
    log = foxglove_mcap(tmp_path / "f.mcap", payloads)
    mirrorkit("info", log).error(3, "/hand message 7", words)


def test_a_foxglove_stamp_of_1e400_is_refused(tmp_path: Path) -> None:
    payloads = [pose_json(i) for i in range(3)] + [pose_json(3).replace(b'"sec": 1', b'"sec": 1e400')]
    log = foxglove_mcap(tmp_path / "f.mcap", payloads)
    mirrorkit("info", log).error(3, "/hand message 3", "must be a JSON integer, got inf")


@pytest.mark.parametrize(("sec", "at"), [(-1, "-1"), (3_000_000_000, "300000000")])
@pytest.mark.parametrize("output", ["x.mcap", "j.mcap"])
def test_times_a_ros_2_mcap_cannot_hold_are_refused_not_wrapped(
    tmp_path: Path, sec: int, at: str, output: str
) -> None:
    log = foxglove_mcap(
        tmp_path / "f.mcap", [pose_json(i, sec=sec + i // 100, nsec=i % 100 * 10**7) for i in range(200)]
    )
    if output == "x.mcap":
        out = mirrorkit("upsample", log, "-o", tmp_path / output)
    else:
        out = mirrorkit("verify-limits", log, "--joints-out", tmp_path / output, "-q")
    out.error(3, output, "holds times from 0 to 2^31 s, and sample 0 is at " + at, "write .csv or .npz")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f.mcap"]


@pytest.mark.parametrize(
    ("stamp", "where"),
    [("9223372036854775808", "line 3"), ("1_000", "line 3"), ("\u0661\u0662\u0663", "line 3")],
)
def test_mirrorkit_csv_stamps_must_be_ascii_integers_in_range(tmp_path: Path, stamp: str, where: str) -> None:
    row = ",0,0,0,1,0,0,0,0,0,0,0,0,0"
    text = "t_ns,x,y,z,qw,qx,qy,qz,vx,vy,vz,wx,wy,wz\n" + "0" + row + "\n" + stamp + row + "\n"
    log = write(tmp_path / "u.csv", text)
    mirrorkit("info", log).error(3, where, "t_ns must be a whole number of nanoseconds")


# --- parsers ---------------------------------------------------------------------------------------


def test_a_deeply_nested_json_payload_is_refused(tmp_path: Path) -> None:
    payloads = [pose_json(i) for i in range(3)] + [b"[" * 100_000]
    log = foxglove_mcap(tmp_path / "f.mcap", payloads)
    mirrorkit("info", log).error(3, "/hand message 3", "JSON nested deeper than 32 levels")


def test_a_fifo_is_refused_at_once(tmp_path: Path) -> None:
    fifo = tmp_path / "f"
    os.mkfifo(fifo)
    done = subprocess.run([*MIRRORKIT, "info", str(fifo)], capture_output=True, text=True, timeout=60)
    assert done.returncode == 3, done.stderr
    assert done.stderr.strip() == (
        f"mirrorkit: error: {fifo}: is a FIFO, not a regular file; "
        "mirrorkit reads log files and bag folders only"
    )


def test_a_symlink_loop_says_so(tmp_path: Path) -> None:
    (tmp_path / "a").symlink_to(tmp_path / "b")
    (tmp_path / "b").symlink_to(tmp_path / "a")
    mirrorkit("info", tmp_path / "a").error(3, "a loop of symbolic links (ELOOP)")


# --- never destroy a file --------------------------------------------------------------------------


@pytest.fixture
def bag(tmp_path: Path) -> Path:
    copy = tmp_path / "bag"
    shutil.copytree(BAG, copy)
    return copy


@pytest.mark.parametrize(
    "args",
    [
        ("upsample", "{bag}", "-o", "{bag}/hand_ros2_mcap.mcap", "--force"),
        ("verify-limits", "{bag}", "--report", "{bag}/x.db3", "--force"),
        ("verify-limits", "{bag}", "--markdown", "{bag}/metadata.yaml", "--force"),
        ("upsample", "{bag}/hand_ros2_mcap.mcap", "-o", "{bag}/metadata.yaml.csv", "--force"),
    ],
)
def test_no_output_goes_into_an_input_bag(bag: Path, args: tuple[str, ...]) -> None:
    before = digest(bag)
    out = mirrorkit(*(a.format(bag=bag) for a in args))
    out.error(3, "output is inside the input folder", "mirrorkit never writes to its inputs")
    assert digest(bag) == before


def test_no_output_is_an_input_through_a_link(tmp_path: Path) -> None:
    log = tracker_csv(tmp_path / "t.csv")
    (tmp_path / "alias.csv").symlink_to(log)
    os.link(log, tmp_path / "hard.csv")
    before = digest(log)
    mirrorkit("upsample", log, "-o", tmp_path / "alias.csv", "--force").error(3, "output is the input file")
    mirrorkit("upsample", log, "-o", tmp_path / "hard.csv", "--force").error(3, "output is the input file")
    cfg = write(tmp_path / "c.toml", "[upsample]\nv_max_m_s = 1.0\n")
    mirrorkit("upsample", log, "-o", tmp_path / "c.toml", "--config", cfg, "--force").error(
        2, "unknown output type"
    )
    mirrorkit("verify-limits", log, "--report", cfg, "--config", cfg, "--force").error(
        3, "output is the input file"
    )
    assert digest(log) == before


def test_only_regular_files_are_replaced(tmp_path: Path) -> None:
    log = tracker_csv(tmp_path / "t.csv")
    fifo = tmp_path / "fifo.csv"
    os.mkfifo(fifo)
    mirrorkit("upsample", log, "-o", fifo, "--force").error(
        3, "fifo.csv: output exists and is a FIFO, not a regular"
    )
    assert fifo.is_fifo()
    (tmp_path / "folder.csv").mkdir()
    mirrorkit("upsample", log, "-o", tmp_path / "folder.csv", "--force").error(
        3, "is a folder, not a regular file"
    )
    (tmp_path / "link.json").symlink_to(tmp_path / "elsewhere.json")
    mirrorkit("verify-limits", log, "--report", tmp_path / "link.json", "--force").error(
        3, "is a symbolic link"
    )
    assert (tmp_path / "link.json").is_symlink()


def test_a_device_node_is_never_replaced(tmp_path: Path) -> None:
    node = tmp_path / "null.json"
    try:
        os.mknod(node, 0o666 | 0o020000, os.makedev(1, 3))
    except PermissionError:
        pytest.skip("creating a device node needs root (CAP_MKNOD)")
    log = tracker_csv(tmp_path / "t.csv")
    mirrorkit("verify-limits", log, "--report", node, "--force").error(
        3, "is a character device, not a regular"
    )
    assert node.is_char_device()


def test_two_outputs_may_not_share_a_path(tmp_path: Path) -> None:
    log = tracker_csv(tmp_path / "t.csv")
    p = tmp_path / "P.csv"
    for force in ((), ("--force",)):
        out = mirrorkit("verify-limits", log, "--report", p, "--markdown", p, *force)
        out.error(2, "--markdown and --report name the same file", "give each output its own path")
        assert not p.exists() and leftovers(tmp_path) == []
    (tmp_path / "sub").mkdir()
    out = mirrorkit("verify-limits", log, "--report", p, "--joints-out", tmp_path / "sub" / ".." / "P.csv")
    out.error(2, "name the same file")


def test_refuse_if_it_exists_holds_at_the_moment_of_placing(tmp_path: Path) -> None:
    target = tmp_path / "same.csv"
    with pytest.raises(OutputError, match="another program wrote it while mirrorkit ran"), Outputs() as outs:
        outs.add(target)
        outs.write_text(target, "mine")
        target.write_text("theirs")  # the other run placed its output first
    assert target.read_text() == "theirs"
    assert leftovers(tmp_path) == []


def test_two_runs_racing_for_one_name_do_not_both_win(tmp_path: Path) -> None:
    log = tracker_csv(tmp_path / "t.csv")
    out = tmp_path / "same.csv"
    exe = [*MIRRORKIT, "upsample", str(log), "-o", str(out), "-q"]
    runs = [subprocess.Popen(exe, stderr=subprocess.PIPE, text=True) for _ in range(2)]
    results = [(r.wait(timeout=120), r.stderr.read() if r.stderr else "") for r in runs]
    assert sorted(code for code, _ in results) == [0, 3], results
    assert "output exists" in next(err for code, err in results if code == 3)
    assert leftovers(tmp_path) == []


def test_outputs_of_one_run_appear_together_even_if_placing_fails_midway(tmp_path: Path) -> None:
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    a.write_text("old a")
    with pytest.raises(OutputError, match=r"b\.json: output exists"), Outputs(force=False) as outs:
        outs.add(b)
        outs.add(tmp_path / "c.json")
        outs.write_text(b, "new b")
        outs.write_text(tmp_path / "c.json", "new c")
        b.write_text("theirs")
    assert not (tmp_path / "c.json").exists() and b.read_text() == "theirs"
    with (
        pytest.raises(OutputError, match=r"b\.json: output exists and is a folder"),
        Outputs(force=True) as outs,
    ):
        outs.add(a)
        outs.add(b)
        outs.write_text(a, "new a")
        outs.write_text(b, "new b")
        b.unlink()
        b.mkdir()
    assert a.read_text() == "old a"  # restored from its hard link
    assert leftovers(tmp_path) == []


SIGNAL_RUN = """
import importlib, os, signal, sys, time
module, _, name = "{target}".partition(":")
owner = importlib.import_module(module)
*path, attr = name.split(".")
for part in path:
    owner = getattr(owner, part)
original = getattr(owner, attr)
def stop(*args, **kwargs):
    out = original(*args, **kwargs)
    {action}
    time.sleep(30)  # the signal's handler raises here
    return out
setattr(owner, attr, stop)
from mirrorkit.cli.main import main
sys.argv = ["mirrorkit", *sys.argv[1:]]
main()
"""


def signal_script(target: str, signame: str | None) -> str:
    """A mirrorkit whose ``target`` (``module:attribute``) is followed by the signal, or a pause."""
    action = f"os.kill(os.getpid(), signal.{signame})" if signame else "pass"
    return SIGNAL_RUN.format(target=target, action=action)


@pytest.mark.parametrize(("signame", "code"), [("SIGTERM", 143), ("SIGHUP", 129), ("SIGINT", 130)])
def test_a_signal_during_writing_leaves_nothing_and_exits_128_plus_signum(
    tmp_path: Path, signame: str, code: int
) -> None:
    log = tracker_csv(tmp_path / "t.csv")
    script = signal_script("mirrorkit.io.trajectory_writers:CsvWriter.write", signame)
    done = subprocess.run(
        [sys.executable, "-c", script, "upsample", str(log), "-o", str(tmp_path / "x.csv")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == code, done.stderr
    assert done.stderr.strip() == f"mirrorkit: error: interrupted by {signame}; no partial output is left"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t.csv"]


def test_verify_limits_interrupted_at_its_last_output_writes_none(tmp_path: Path) -> None:
    log = tracker_csv(tmp_path / "t.csv")
    script = signal_script("mirrorkit.reporting.report:report_markdown", "SIGTERM")
    outs = ["--report", "r.json", "--markdown", "r.md", "--joints-out", "j.csv"]
    done = subprocess.run(
        [sys.executable, "-c", script, "verify-limits", str(log), *outs, "-q"],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=tmp_path,
    )
    assert done.returncode == 143, done.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t.csv"]


@pytest.mark.parametrize("target", ["RecordingWriter.open", "RecordingWriter.finish"])
def test_render_interrupted_midway_leaves_no_partial_recording(tmp_path: Path, target: str) -> None:
    """A stop signal once the first bytes of the recording are in its temporary file, or all of
    them: exit 143, nothing left."""
    log = tracker_csv(tmp_path / "t.csv")
    script = signal_script(f"mirrorkit.reporting.recording:{target}", "SIGTERM")
    done = subprocess.run(
        [sys.executable, "-c", script, "render", str(log), "-o", "x.rrd", "-q"],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=tmp_path,
    )
    assert done.returncode == 143, done.stderr
    assert done.stderr.strip() == "mirrorkit: error: interrupted by SIGTERM; no partial output is left"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t.csv"]


def test_a_real_sigterm_from_outside_cleans_up(tmp_path: Path) -> None:
    log = tracker_csv(tmp_path / "t.csv")
    script = signal_script("mirrorkit.io.trajectory_writers:CsvWriter.finish", None)
    run = subprocess.Popen(
        [sys.executable, "-c", script, "upsample", str(log), "-o", str(tmp_path / "x.csv")],
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.monotonic() + 120
    while not leftovers(tmp_path) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert leftovers(tmp_path), "the temporary output never appeared"
    time.sleep(0.5)
    run.send_signal(signal.SIGTERM)
    assert run.wait(timeout=60) == 143
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t.csv"]


@pytest.mark.parametrize(
    ("target", "words"),
    [
        ("/proc/mirrorkit-x.csv", "cannot write: No such file or directory (ENOENT)"),
        ("/sys/mirrorkit-x.csv", "cannot write:"),
        ("missing/x.csv", "output folder does not exist"),
        ("x" * 300 + ".csv", "longer than the 255 this filesystem allows (ENAMETOOLONG)"),
    ],
)
def test_unwritable_outputs_are_exit_3_with_their_cause(tmp_path: Path, target: str, words: str) -> None:
    log = tracker_csv(tmp_path / "t.csv")
    path = target if target.startswith("/") else str(tmp_path / target)
    mirrorkit("upsample", log, "-o", path).error(3, path, words)


def test_a_name_of_250_characters_is_written(tmp_path: Path) -> None:
    log = tracker_csv(tmp_path / "t.csv")
    out = tmp_path / ("x" * 246 + ".csv")
    assert mirrorkit("upsample", log, "-o", out, "-q").code == 0
    assert out.stat().st_size > 0 and leftovers(tmp_path) == []


FULL_DISK = """
import resource, sys
resource.setrlimit(resource.RLIMIT_FSIZE, (20000, 20000))
from mirrorkit.cli.main import main
sys.argv = ["mirrorkit", *sys.argv[1:]]
main()
"""


@pytest.mark.parametrize(
    "args",
    [
        ("upsample", "{log}", "-o", "{tmp}/x.csv"),
        ("upsample", "{log}", "-o", "{tmp}/x.npz"),
        ("upsample", "{log}", "-o", "{tmp}/x.mcap"),
        ("verify-limits", "{log}", "--joints-out", "{tmp}/j.csv", "--report", "{tmp}/r.json"),
        ("render", "{log}", "-o", "{tmp}/x.rrd"),
    ],
)
def test_a_full_disk_is_exit_3_naming_the_file(tmp_path: Path, args: tuple[str, ...]) -> None:
    log = tracker_csv(tmp_path / "t.csv")
    argv = [a.format(log=log, tmp=tmp_path) for a in args]
    done = subprocess.run(
        [sys.executable, "-c", FULL_DISK, *argv, "-q"], capture_output=True, text=True, timeout=300
    )
    assert done.returncode == 3, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1, done.stderr
    assert lines[0].startswith(f"mirrorkit: error: {tmp_path}/"), lines
    assert "(EFBIG)" in lines[0] or "File too large" in lines[0], lines
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t.csv"]


# --- configuration and parameters ------------------------------------------------------------------


@pytest.mark.parametrize(
    ("toml", "words"),
    [
        (
            "[checks]\ntracking_error_mm = nan\n",
            "[checks] tracking_error_mm must be a number from 1e-06 to 1e+06 [mm]",
        ),
        ("[checks]\ntracking_error_mm = inf\n", "[checks] tracking_error_mm must be a number"),
        ('[checks]\ntracking_error_mm = "x"\n', "got 'x'"),
        ('[limits]\ndq_max = "x"\n', "[limits] dq_max must be a number or a list of numbers"),
        ("[limits]\ndq_max = {a = 1}\n", "[limits] dq_max must be"),
        ("[limits]\ndq_max = [1.0, nan]\n", "[limits] dq_max must be"),
        ("[robot]\nname = 5\n", "[robot] name must be a name, got 5"),
        ("[render]\ncolour = 1\n", "unknown key 'colour' in [render]"),
        ("[render]\nrate_3d_hz = 1e-300\n", "[render] rate_3d_hz must be a number from 0.01"),
        ("[ik]\niterations = 1e9\n", "[ik] iterations must be a whole number from 1 to 50"),
        ("[ik]\niterations = 1000000000\n", "[ik] iterations must be a whole number from 1 to 50"),
        ("[dynamics]\nsubsteps = 100000000\n", "[dynamics] substeps must be a whole number from 1 to 100"),
        ("[upsample]\nrate_hz = 0\n", "[upsample] rate_hz must be a whole number from 1"),
        ("[retarget]\np_base_tracker = [0, 0]\n", "[retarget] p_base_tracker must be a list of 3 numbers"),
        ("x = " + "[" * 5000 + "]" * 5000 + "\n", "not valid TOML"),
    ],
)
@pytest.mark.parametrize("command", ["upsample", "verify-limits"])
def test_every_config_key_is_checked_by_every_command(
    tmp_path: Path, toml: str, words: str, command: str
) -> None:
    cfg = write(tmp_path / "c.toml", toml)
    outputs = ["-o", tmp_path / "x.csv"] if command == "upsample" else ["--report", tmp_path / "r.json"]
    out = mirrorkit(command, tracker_csv(tmp_path / "t.csv"), "--config", cfg, *outputs)
    out.error(3, str(cfg), words)
    assert (
        leftovers(tmp_path) == [] and not (tmp_path / "x.csv").exists() and not (tmp_path / "r.json").exists()
    )


def test_a_toml_file_with_a_byte_order_mark_is_read(tmp_path: Path) -> None:
    cfg = tmp_path / "c.toml"
    cfg.write_bytes(b"\xef\xbb\xbf[upsample]\nv_max_m_s = 0.5\n")
    out = mirrorkit("upsample", tracker_csv(tmp_path / "t.csv"), "--config", cfg, "-o", tmp_path / "x.csv")
    assert out.code == 0, out.stderr
    assert "(limit 0.5)" in out.stderr


def test_render_refuses_a_3d_rate_of_1e_300(tmp_path: Path) -> None:
    out = mirrorkit(
        "render",
        tracker_csv(tmp_path / "t.csv"),
        "-o",
        tmp_path / "x.rrd",
        "--set",
        "render.rate_3d_hz=1e-300",
    )
    out.error(2, "--set render.rate_3d_hz: rate_3d_hz must be a number from 0.01 to 1e+06 [Hz], got 1e-300")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t.csv"]


# --- robot errors ----------------------------------------------------------------------------------


def test_a_one_joint_arm_is_refused_with_the_reason(tmp_path: Path) -> None:
    urdf = chain_urdf(tmp_path / "one.urdf", joints=1)
    out = mirrorkit(
        "verify-limits", tracker_csv(tmp_path / "t.csv"), "--robot", urdf, "--set", "robot.ee_frame=tool"
    )
    out.error(3, f"{urdf}: 1 joint moves the frame 'tool' (j1)", "needs at least 6")


def test_a_six_joint_urdf_is_checked(tmp_path: Path) -> None:
    urdf = chain_urdf(tmp_path / "six.urdf")
    report = tmp_path / "r.json"
    out = mirrorkit("verify-limits", tracker_csv(tmp_path / "t.csv"), "--robot", urdf,
                    "--set", "robot.ee_frame=tool", "--report", report, "-q")  # fmt: skip
    assert out.code in (0, 1), out.stderr
    assert json.loads(report.read_text())["robot"]["joints"] == [f"j{j}" for j in range(1, 7)]


def test_a_link_and_a_joint_of_one_name_select_the_link() -> None:
    urdf = example_robot_data_file("robots/so_arm_description/urdf/so100.urdf")
    out = mirrorkit(
        "verify-limits", FIXTURES / "hand_tracker.csv", "--robot", urdf, "--set", "robot.ee_frame=gripper"
    )
    # The link 'gripper' is found (the joint of that name no longer trips Pinocchio); its arm is short.
    out.error(3, "5 joints move the frame 'gripper' (shoulder_pan, shoulder_lift", "needs at least 6")


def test_the_xarm7_urdf_gives_a_report_of_plain_json(tmp_path: Path) -> None:
    urdf = example_robot_data_file("robots/xarm_description/urdf/xarm7.urdf")
    report = tmp_path / "r.json"
    out = mirrorkit("verify-limits", tracker_csv(tmp_path / "t.csv"), "--robot", urdf,
                    "--set", "robot.ee_frame=link7", "--report", report, "-q")  # fmt: skip
    assert out.code in (0, 1), out.stderr
    assert "inf" not in report.read_text().replace("info", "")


@pytest.mark.parametrize(
    ("limit", "attribute"),
    [
        ('effort="10" velocity="0"', "velocity"),
        ('effort="0" velocity="1"', "effort"),
    ],
)
def test_a_zero_or_missing_urdf_limit_names_the_file_the_joint_and_the_fix(
    tmp_path: Path, limit: str, attribute: str
) -> None:
    urdf = chain_urdf(tmp_path / "zero.urdf", limit=limit)
    log = tracker_csv(tmp_path / "t.csv")
    out = mirrorkit("verify-limits", log, "--robot", urdf, "--set", "robot.ee_frame=tool")
    key = {"velocity": "dq_max", "effort": "tau_max"}[attribute]
    out.error(
        3,
        f"{urdf}:joint j1: joint 'j1' has no usable {attribute} limit (0)",
        f'<limit {attribute}="..."/> > 0 in the URDF, or set [limits] {key}',
    )
    cfg = write(tmp_path / "c.toml", f"[limits]\n{key} = 2.0\n")
    fixed = mirrorkit(
        "verify-limits", log, "--robot", urdf, "--set", "robot.ee_frame=tool", "--config", cfg, "-q"
    )
    assert fixed.code in (0, 1), fixed.stderr


def test_a_missing_urdf_limit_is_urdfdoms_reason_in_one_line(tmp_path: Path) -> None:
    urdf = chain_urdf(tmp_path / "none.urdf", limit='velocity="1"')
    out = mirrorkit(
        "verify-limits", tracker_csv(tmp_path / "t.csv"), "--robot", urdf, "--set", "robot.ee_frame=tool"
    )
    out.error(3, f"{urdf}: cannot parse the URDF", "joint [j1]: limit has no effort", "check the URDF's XML")


def test_a_massless_arm_is_a_model_error(tmp_path: Path) -> None:
    urdf = chain_urdf(tmp_path / "light.urdf", mass="0")
    out = mirrorkit(
        "verify-limits", tracker_csv(tmp_path / "t.csv"), "--robot", urdf, "--set", "robot.ee_frame=tool"
    )
    out.error(3, str(urdf), "mass matrix is singular", "<inertial>")


def test_urdf_parse_errors_are_one_line(tmp_path: Path) -> None:
    urdf = write(
        tmp_path / "bad.urdf", "<robot name='x'><link name='a'/><joint name='j' type='revolute'></robot>"
    )
    done = subprocess.run(
        [
            *MIRRORKIT,
            "verify-limits",
            str(FIXTURES / "hand_tracker.csv"),
            "--robot",
            str(urdf),
            "--set",
            "robot.ee_frame=a",
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 3
    assert len(done.stderr.strip().splitlines()) == 1, done.stderr
    # Read as XML before urdfdom: the place is named (docs/reliability.md).
    assert done.stderr.startswith(f"mirrorkit: error: {urdf}:line 1, column ")
    assert "the URDF is not well-formed XML" in done.stderr


def test_srdf_errors_name_the_srdf(tmp_path: Path) -> None:
    urdf = chain_urdf(tmp_path / "six.urdf")
    log = tracker_csv(tmp_path / "t.csv")
    garbage = write(tmp_path / "bad.srdf", "garbage")
    base = ("verify-limits", log, "--robot", urdf, "--set", "robot.ee_frame=tool")
    mirrorkit(*base, "--set", f"robot.srdf={garbage}").error(
        3, f"{garbage}:line 1, column 1: the SRDF is not well-formed"
    )
    states = write(tmp_path / "s.srdf", "<robot name='chain'><group_state name='up' group='g'>"
                   "<joint name='j1' value='0.5'/></group_state></robot>")  # fmt: skip
    mirrorkit(*base, "--set", f"robot.srdf={states}", "--home", "nope").error(
        3, f"{states}: no state 'nope' in the SRDF", "up"
    )
    mirrorkit(*base, "--home", "nope").error(
        3, f"{urdf}: no SRDF, so no state 'nope'", "--set robot.srdf=FILE"
    )


# --- messages --------------------------------------------------------------------------------------


def test_two_objects_blocks_of_one_name_say_how_to_select_one(tmp_path: Path) -> None:
    block = TRACKER_HEAD + "\n".join(tracker_rows(range(1, 201))) + "\n"
    log = write(tmp_path / "twice.csv", block + "\n" + block)
    out = mirrorkit("info", log, "--subject", "Hand:Hand")
    out.error(3, "names 2 streams called Hand:Hand", "Objects block at line 1", "--subject 'Hand:Hand#2'")
    assert mirrorkit("info", log, "--subject", "Hand:Hand#2").code == 0


def test_a_repeated_group_in_one_block_says_how_to_select_one(tmp_path: Path) -> None:
    head = (
        "Segments\n100\n,,Hand:Hand,,,,,,Hand:Hand,,,,,\n"
        "Frame,Sub Frame,RX,RY,RZ,TX,TY,TZ,RX,RY,RZ,TX,TY,TZ\n,,deg,deg,deg,mm,mm,mm,deg,deg,deg,mm,mm,mm\n"
    )
    rows = [f"{k},0,0,0,{0.1 * k},{300 + k},0,1000,0,0,{0.2 * k},{400 + k},0,1000" for k in range(1, 201)]
    log = write(tmp_path / "rep.csv", head + "\n".join(rows) + "\n")
    out = mirrorkit("info", log, "--subject", "Hand")
    out.error(3, "names 2 streams called Hand:Hand", "--subject 'Hand:Hand#1' or --subject 'Hand:Hand#2'")
    chosen = mirrorkit("info", log, "--subject", "Hand:Hand#2", "--json")
    assert chosen.code == 0, chosen.stderr
    assert json.loads(chosen.stdout)["selected"] == "Hand:Hand#2"


def test_values_of_1e308_print_no_numpy_warning(tmp_path: Path) -> None:
    rows = tracker_rows(range(1, 201))
    for k in range(10, 20):  # the quaternion's z: its norm overflows, the samples are invalid
        cells = rows[k].split(",")
        cells[7] = "1e308"
        rows[k] = ",".join(cells)
    out = mirrorkit("upsample", tracker_csv(tmp_path / "huge.csv", rows=rows), "-o", tmp_path / "x.csv")
    assert out.code == 0, out.stderr
    assert "Warning" not in out.stderr and "non_unit_quaternion" in out.stderr
    cells = rows[50].split(",")
    cells[2] = "1e308"
    rows[50] = ",".join(cells)
    far = tracker_csv(tmp_path / "far.csv", rows=rows)
    mirrorkit("info", far).error(
        3,
        "t = 0.5 s",
        "positions reach 1e+305 m",
        "1 of 190 valid samples are that far",
        "those values are corrupt",
    )


@pytest.mark.parametrize("cell", ["1_000", "\u0661\u0662\u0663", "\u0661"])
def test_tracker_cells_must_be_ascii_numbers(tmp_path: Path, cell: str) -> None:
    rows = tracker_rows(range(1, 201))
    cells = rows[4].split(",")
    cells[3] = cell
    rows[4] = ",".join(cells)
    log = tracker_csv(tmp_path / "digits.csv", rows=rows)
    mirrorkit("info", log).error(3, "line 10, column 4 (Global Translation Hand:Hand TY)", "not a number")


def test_numbers_still_parse_in_every_ascii_form(tmp_path: Path) -> None:
    rows = tracker_rows(range(1, 201))
    cells = rows[4].split(",")
    cells[2:5] = ["+300.", ".5e3", "1E3"]
    rows[4] = ",".join(cells)
    out = mirrorkit("info", tracker_csv(tmp_path / "forms.csv", rows=rows), "--json")
    assert out.code == 0, out.stderr
    assert np.isclose(json.loads(out.stdout)["duration_s"], 1.99)


def test_every_key_has_a_range_and_docs_cli_lists_it() -> None:
    from mirrorkit.config import KEYS, CheckParams, RobotSpec
    from mirrorkit.motion.ik import IKParams
    from mirrorkit.motion.retarget import Calibration
    from mirrorkit.robot.dynamics import ImpedanceParams
    from mirrorkit.robot.limits import LIMIT_KEYS
    from mirrorkit.upsampling.params import UpsampleParams

    fields = {
        "upsample": UpsampleParams,
        "retarget": Calibration,
        "robot": RobotSpec,
        "ik": IKParams,
        "dynamics": ImpedanceParams,
        "checks": CheckParams,
    }
    for table, cls in fields.items():
        assert set(KEYS[table]) == {f.name for f in dataclasses.fields(cls)}, table
    assert set(KEYS["limits"]) == set(LIMIT_KEYS)
    docs = (FIXTURES.parent / "docs" / "cli.md").read_text()
    for table, keys in KEYS.items():
        for key, spec in keys.items():
            assert f"| `[{table}]` | `{key}` | {spec.describe()} |" in docs, (table, key)


def test_control_characters_in_names_cannot_break_the_one_line(tmp_path: Path) -> None:
    head = TRACKER_HEAD.replace(",,Global Translation", ",,G\x0blobal Translation")
    log = write(tmp_path / "vt.csv", head + "\n".join(tracker_rows(range(1, 201))) + "\n")
    line = mirrorkit("info", log).error(3, "2 subjects found: G\\x0blobal Translation Hand:Hand, Hand:Hand")
    assert "\x0b" not in line


def test_a_marker_at_1e151_m_is_refused_instead_of_hanging_the_fit(tmp_path: Path) -> None:
    lines = (FIXTURES / "hand_markers_nexus.csv").read_text(encoding="utf-8-sig").split("\n")
    k = next(i for i, line in enumerate(lines) if line.startswith("267,0,"))
    cells = lines[k].split(",")
    cells[10] = "1e154"  # mm
    lines[k] = ",".join(cells)
    log = write(tmp_path / "far.csv", "\n".join(lines))
    done = subprocess.run(
        [*MIRRORKIT, "info", str(log), "--markers", "Hand:WRA,Hand:WRB,Hand:KNU"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert done.returncode == 3, done.stderr
    assert done.stderr.strip().endswith(
        f"far.csv:line {k + 1}: marker Hand:KNU is 1e+151 m from the origin, implausible; "
        "the value is corrupt; check the file there"
    )
