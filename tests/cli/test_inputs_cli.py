"""The logs users actually have, end to end through the command line: parts of a ROS 2 bag,
mirrorkit's own outputs as inputs, tab- and semicolon-separated CSV, analog-only VICON exports,
odometry without orientations, bursts of stamps, and ``info --json`` on failure."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from conftest import FIXTURES, realdata

from mirrorkit.cli.main import cli

sys.path.insert(0, str(FIXTURES))
import writers_ros
import writers_vicon

T0_NS = 1_765_000_000_000_000_000


def run(*args: str) -> tuple[int, str, str]:
    result = CliRunner().invoke(cli, list(args))
    return result.exit_code, result.stdout, result.stderr


def _line(n: int, speed_m_s: float, rate_hz: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    t = T0_NS + np.arange(n, dtype=np.int64) * (1_000_000_000 // rate_hz)
    x = speed_m_s * (t - T0_NS) * 1e-9
    return t, np.column_stack([x, 0.1 * np.sin(x), 0 * x]), np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))


# --- parts of a ROS 2 bag --------------------------------------------------------------------------


def test_metadata_yaml_of_a_real_bag_names_the_folder() -> None:
    bag = realdata("tf_example_ros2")
    code, _, err = run("info", str(bag / "metadata.yaml"))
    assert code == 3
    assert "is the metadata.yaml of a ROS 2 bag, not a log; give the bag folder: " in err
    assert err.strip().endswith(str(bag.resolve()))


def test_a_compressed_storage_file_names_the_folder(tmp_path: Path) -> None:
    bag = writers_ros.write_ros2_bag(
        tmp_path / "bag", "/pose", "PoseStamped", *_line(10, 0.1, 50), compression="file"
    )
    code, _, err = run("info", str(bag / "bag.db3.zstd"))
    assert code == 3
    assert f"is a compressed storage file of a ROS 2 bag; give the bag folder: {bag.resolve()}" in err
    assert run("info", str(bag))[0] == 0


def test_a_db3_beside_its_metadata_is_read_as_the_bag() -> None:
    bag = realdata("tf_example_ros2")
    code, out, _ = run("info", str(bag / "tf_example.db3"), "--frame", "base_footprint", "--json")
    assert code == 0 and json.loads(out)["samples"] == 517


# --- mirrorkit's own outputs -----------------------------------------------------------------------


@pytest.fixture(scope="module")
def outputs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("outputs")
    paths = {}
    for suffix in ("csv", "npz", "mcap"):
        paths[suffix] = d / f"hand.{suffix}"
        code, _, err = run(
            "upsample", str(FIXTURES / "hand_nexus.csv"), "--subject", "Hand", "-o", str(paths[suffix]), "-q"
        )
        assert code == 0, err
    return paths


@pytest.mark.parametrize("suffix", ["csv", "npz", "mcap"])
def test_info_on_mirrorkit_outputs_reads_rest_as_held_not_a_gap(
    outputs: dict[str, Path], suffix: str
) -> None:
    code, out, err = run("info", str(outputs[suffix]), "--json")
    assert code == 0, err
    info = json.loads(out)
    assert info["format"] == f"mirrorkit-{suffix}"
    assert info["gaps"] == []  # a 1 kHz command has no stretch without samples
    assert info["message_rate_hz"] == pytest.approx(1000.0)
    # The command rests on the first target for its first ticks (the hand starts at rest):
    # those repeat one pose, a hold, not missing data.
    assert info["holds"] and info["holds"][0]["start_s"] == 0.0
    assert not [f for f in info["findings"] if f["code"] in ("gaps", "implausible_rate")]
    if suffix in ("npz", "mcap"):
        assert info["declared_rate_hz"] == 1000.0


def test_verify_limits_takes_each_output_of_upsample_as_the_command(
    outputs: dict[str, Path], tmp_path: Path
) -> None:
    """The CSV, the NPZ and the MCAP of one up-sampling are the same command: none is up-sampled
    again, and all three give the same checks."""
    found = {}
    for suffix, path in outputs.items():
        report = tmp_path / f"{suffix}.json"
        code, _, err = run("verify-limits", str(path), "--quiet", "--no-advice", "--report", str(report))
        assert code in (0, 1), err
        data = json.loads(report.read_text())
        assert data["input"]["format"] == f"mirrorkit-{suffix}" and data["input"]["upsampled"] is False
        found[suffix] = (data["summary"]["command_samples"], [(c["id"], c["passed"]) for c in data["checks"]])
    assert found["mcap"] == found["npz"] == found["csv"]


def test_an_npz_without_the_arrays_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "other.npz"
    np.savez(path, x=np.zeros(3))
    code, _, err = run("info", str(path))
    assert code == 3
    assert (
        "an NPZ without the arrays t_ns, p, q, v, w (it holds: x); pass an .npz written by mirrorkit" in err
    )


def test_a_tab_separated_mirrorkit_csv_is_read(outputs: dict[str, Path], tmp_path: Path) -> None:
    tabbed = tmp_path / "tabbed.csv"
    tabbed.write_text(outputs["csv"].read_text().replace(",", "\t"))
    code, out, err = run("info", str(tabbed), "--json")
    assert code == 0, err
    assert json.loads(out)["samples"] == json.loads(run("info", str(outputs["csv"]), "--json")[1])["samples"]


# --- delimiters, analog-only exports ---------------------------------------------------------------


def _nexus(tmp_path: Path) -> Path:
    _, p, q = _line(50, 0.2, 100)
    return writers_vicon.write_nexus_segments_csv(tmp_path / "n.csv", None, p, q, with_devices_block=False)


def test_a_tab_separated_vicon_export_is_read_and_reported(tmp_path: Path) -> None:
    path = _nexus(tmp_path)
    commas = json.loads(run("info", str(path), "--json")[1])
    path.write_text(path.read_text().replace(",", "\t"))
    code, out, err = run("info", str(path), "--json")
    assert code == 0, err
    info = json.loads(out)
    assert info["samples"] == commas["samples"] == 50 and info["rate_hz"] == commas["rate_hz"]
    assert "tab_delimited" in [f["code"] for f in info["findings"]]


def test_a_semicolon_separated_export_names_its_delimiter(tmp_path: Path) -> None:
    path = _nexus(tmp_path)
    path.write_text(path.read_text().replace(",", ";"))
    code, _, err = run("info", str(path))
    assert code == 3
    assert f"{path}:line 1: the cells are separated by semicolons, not commas; export the file again" in err


def test_an_analog_only_nexus_export_says_so(tmp_path: Path) -> None:
    path = _nexus(tmp_path)
    devices = writers_vicon._devices_block(list(range(1, 11)), 100)
    writers_vicon._write(path, [devices], bom=False, crlf=True)
    code, out, err = run("info", str(path), "--json")
    assert code == 3
    assert "holds only analog device data (Devices: Imported AMTI OR6 Series Force Plate #1 - Force" in err
    assert "no segments, objects or marker trajectories; export the trial's Trajectories" in err
    assert json.loads(out)["error"]["where"] == "line 1"


# --- odometry without orientation, bursts of stamps ------------------------------------------------


def test_odometry_with_zero_quaternions_lists_the_streams_and_points_to_orientation_off(
    tmp_path: Path,
) -> None:
    t, p, _ = _line(40, 0.5, 50)
    bag = writers_ros.write_ros1_bag(
        tmp_path / "odom.bag",
        "/odom",
        "Odometry",
        t,
        p,
        np.zeros((40, 4)),
        extra_topics=[("/status", "String")],
    )
    code, _, err = run("info", str(bag))
    assert code == 3
    assert "stream /odom has no valid sample (40 samples: 40 zero quaternion)" in err
    assert "every orientation is (0, 0, 0, 0)" in err
    assert "the file's streams: /odom (nav_msgs/msg/Odometry, 40 samples)" in err
    # info takes no --orientation: the hint names the commands that do.
    assert err.strip().endswith("; verify-limits and render read the positions alone with --orientation off")


def test_zero_stamps_written_in_a_burst_give_one_timing_finding(tmp_path: Path) -> None:
    # 150 messages with zero header stamps, written within 5.9 ms of log time.
    n = 150
    _, p, q = _line(n, 0.5, 50)
    log = T0_NS + np.arange(n, dtype=np.int64) * 39_600
    bag = writers_ros.write_ros1_bag(
        tmp_path / "burst.bag", "/odom", "Odometry", np.zeros(n, np.int64), p, q, log_t_ns=log
    )
    code, out, err = run("info", str(bag), "--json")
    assert code == 0, err
    findings = {f["code"]: f for f in json.loads(out)["findings"]}
    assert "implausible_rate" in findings
    message = findings["implausible_rate"]["message"]
    assert "150 samples within 5.9 ms (25253 Hz) is faster than any hand tracker" in message
    assert "header stamps are all zero" in message and "--time log" in message
    # --time log reads the same times: it says so, and does not send the user back (--time header).
    code, out, err = run("info", str(bag), "--json", "--time", "log")
    assert code == 0, err
    message = next(f for f in json.loads(out)["findings"] if f["code"] == "implausible_rate")["message"]
    assert "the file holds no capture times" in message and "--time header" not in message
    # upsample refuses, rather than write a few motionless samples.
    for time in ((), ("--time", "log")):
        code, _, err = run("upsample", str(bag), "-o", str(tmp_path / "u.csv"), *time)
        assert code == 3, err
        assert (
            f"error: {bag}:/odom: 150 samples within 5.9 ms (25253 Hz): the file holds no capture times"
            in err
        )
        assert len(err.strip().splitlines()) == 1 and "--time" not in err
        assert not (tmp_path / "u.csv").exists()
    code, _, err = run("verify-limits", str(bag), "--no-advice", "--report", str(tmp_path / "r.json"))
    assert code == 1, err
    checks = json.loads((tmp_path / "r.json").read_text())["checks"]
    problem = next(c for c in checks if c["id"] == "input_coverage")["details"]["problem"]
    assert "the file holds no capture times" in problem and "try --time" not in problem


def test_a_delay_at_the_search_limit_is_printed_as_a_lower_bound(tmp_path: Path) -> None:
    t, p, q = _line(500, 1.5, 50)  # 10 s at 1.5 m/s, above v_max 1 m/s throughout
    bag = writers_ros.write_ros1_bag(tmp_path / "fast.bag", "/odom", "Odometry", t, p, q)
    code, _, err = run("upsample", str(bag), "-o", str(tmp_path / "u.npz"))
    assert code == 0, err
    assert "delay ≥ 1000 ms (the command falls behind: input above v_max 1 m/s for 100 % of the log)" in err
    assert "input_above_v_max: the input moves faster than v_max 1 m/s for 100 % of its time" in err


# --- info --json on failure ------------------------------------------------------------------------


def test_info_json_prints_the_error_as_json_and_keeps_exit_3(tmp_path: Path) -> None:
    code, out, err = run("info", str(FIXTURES / "hand_ros2_tf"), "--json")
    assert code == 3
    error = json.loads(out)["error"]
    assert error["file"] == str(FIXTURES / "hand_ros2_tf")
    assert error["candidates"] == ["world->hand", "world->elbow"]
    assert error["exit_code"] == 3 and error["hint"] == "choose one with --frame"
    assert err.strip() == f"mirrorkit: error: {error['message']}"
    missing = tmp_path / "nope.bag"
    code, out, _ = run("info", str(missing), "--json")
    assert code == 3 and json.loads(out)["error"]["what"] == "no such file"
    code, out, _ = run("info", str(missing))
    assert code == 3 and out == ""


@pytest.mark.parametrize(("factor", "norm"), [(0.0, "0"), (3.0, "3")])
def test_a_damaged_quaternion_in_a_command_is_refused_naming_its_line(
    outputs: dict[str, Path], tmp_path: Path, factor: float, norm: str
) -> None:
    """A command's row whose quaternion is zero or scaled (a damaged file) is refused: taking it as
    it is made a turn of thousands of rad/s out of one sample, blamed on the arm."""
    lines = outputs["csv"].read_text().splitlines()
    row = lines[40].split(",")
    row[4:8] = [repr(factor * float(x)) for x in row[4:8]]
    lines[40] = ",".join(row)
    damaged = tmp_path / "damaged.csv"
    damaged.write_text("\n".join(lines) + "\n")
    for command in ("info", "verify-limits"):
        code, _, err = run(command, str(damaged))
        assert code == 3, err
        assert f"damaged.csv:line 41: the quaternion (qw, qx, qy, qz) has norm {norm}, not 1" in err
    arrays = dict(np.load(outputs["npz"]))
    arrays["q"][7] *= factor
    np.savez(tmp_path / "damaged.npz", **arrays)
    code, _, err = run("info", str(tmp_path / "damaged.npz"))
    assert (
        code == 3 and f"damaged.npz:sample 7: the quaternion (qw, qx, qy, qz) has norm {norm}, not 1" in err
    )


def test_a_stream_of_one_sample_is_named_not_up_sampled_silently(tmp_path: Path) -> None:
    bag = writers_ros.write_ros2_bag(tmp_path / "bag", "/pose", "PoseStamped", *_line(1, 0.1, 50))
    code, _, err = run("upsample", str(bag), "-o", str(tmp_path / "x.csv"))
    assert code == 0, err
    assert "single_sample: the stream '/pose' holds one valid sample: nothing moves" in err
    two = writers_ros.write_ros2_bag(tmp_path / "two", "/pose", "PoseStamped", *_line(2, 0.1, 50))
    code, _, err = run("upsample", str(two), "-o", str(tmp_path / "y.csv"))
    assert code == 0 and "single_sample" not in err


# --- hints name what the command takes ---------------------------------------------------------

#: The commands a hint may send the user to.
COMMANDS = ("info", "upsample", "verify-limits", "render")


def _takes(command: str) -> set[str]:
    """The long options of a command, as Click knows them."""
    return {opt for p in cli.commands[command].params for opt in p.opts if opt.startswith("--")}


def _refused_options(command: str, text: str) -> list[str]:
    """The options ``text`` names that ``command`` refuses, unless the clause naming them also
    names a command that takes them ("verify-limits and render take --up y")."""
    import re

    refused = []
    for line in text.splitlines():
        for m in re.finditer(r"(?<![\w-])--[a-z][a-z0-9-]*", line):
            option = m.group(0)
            if option in _takes(command):
                continue
            clause = re.split(r"[;:(]", line[: m.start()])[-1]
            named = [c for c in COMMANDS if re.search(rf"(?<![\w-]){c}(?![\w-])", clause)]
            if not any(option in _takes(c) for c in named):
                refused.append(f"{option} in {line.strip()!r}")
    return refused


def test_hints_of_info_and_upsample_name_only_options_they_take(tmp_path: Path) -> None:
    """Every fixture, the zero-quaternion odometry and the Motive export (Y-up) through info and
    upsample: an option a message names is one the same command takes, or the message names the
    command that does."""
    sys.path.insert(0, str(FIXTURES))
    import generate

    t, p, _ = _line(40, 0.5, 50)
    odom = writers_ros.write_ros1_bag(tmp_path / "odom.bag", "/odom", "Odometry", t, p, np.zeros((40, 4)))
    logs = [(FIXTURES / fx.name, fx.select) for fx in generate.FIXTURES] + [(odom, ())]
    seen = 0
    for log, select in logs:
        for command, extra in (
            ("info", ("--json",)),
            ("upsample", ("-o", str(tmp_path / "u.csv"), "--force")),
        ):
            code, out, err = run(command, str(log), *select, *extra)
            assert code in (0, 3), err
            text = (
                err
                + "\n"
                + "\n".join(
                    f["message"] for f in (json.loads(out).get("findings", []) if out.strip() else [])
                )
            )
            seen += text.count("--")
            assert not _refused_options(command, text), (log.name, command)
    assert seen > 0
    # The two hints that named what these commands refuse.
    _, _, err = run("info", str(odom))
    assert "verify-limits and render read the positions alone with --orientation off" in err
    _, _, err = run(
        "upsample", str(FIXTURES / "hand_motive.csv"), "--subject", "Hand", "-o", str(tmp_path / "m.csv")
    )
    assert "verify-limits and render take --up y" in err


def test_an_error_line_names_at_most_twenty_streams_and_points_to_info(tmp_path: Path) -> None:
    """A file of 346 streams and a selection that names none: the line names the first 20 and
    says how many more `mirrorkit info` lists, instead of 17 KB of names; the error keeps all."""
    from mirrorkit.core.errors import SelectionError
    from mirrorkit.io import selection

    names = [f"/body_{k:03d}/pose" for k in range(346)]
    with pytest.raises(SelectionError) as caught:
        selection.choose(
            names, str, path=tmp_path / "many.bag", kind="pose topics", option="--topic",
            matches=lambda name: False, wanted="/hand",
        )  # fmt: skip
    line = caught.value.one_line()
    assert len(line) < 1000
    assert "/body_019/pose and 326 more (mirrorkit info many.bag lists them all)" in line
    assert "/body_020/pose" not in line
    assert list(caught.value.candidates) == names


def test_times_in_bursts_give_no_gap_count_at_a_rate_no_tracker_has(tmp_path: Path) -> None:
    """--time log on a bag written in bursts (50 messages within 1 ms, once a second): the
    estimated rate is 50 kHz, and gaps counted at it would be "349650 samples missing". info says
    the times are bunched instead, and the rate's finding names the clock to try."""
    n = 400
    t, p, q = _line(n, 0.1, 50)
    k = np.arange(n)
    log = T0_NS + (k // 50) * 1_000_000_000 + (k % 50) * 20_000
    bag = writers_ros.write_ros1_bag(tmp_path / "bursts.bag", "/odom", "Odometry", t, p, q, log_t_ns=log)
    code, out, err = run("info", str(bag), "--time", "log")
    assert code == 0, err
    assert "not a tracker's rate: the times are bunched" in out
    assert "gaps (no data): not counted, the times are bunched" in out
    assert "missing" not in out
    code, out, _ = run("info", str(bag), "--time", "log", "--json")
    findings = {f["code"]: f for f in json.loads(out)["findings"]}
    assert "gaps" not in findings and "try --time header" in findings["implausible_rate"]["message"]
    # Read by its header stamps (50 Hz), the same bag has no finding about its timing.
    code, out, _ = run("info", str(bag), "--json")
    assert not {"gaps", "implausible_rate"} & {f["code"] for f in json.loads(out)["findings"]}
