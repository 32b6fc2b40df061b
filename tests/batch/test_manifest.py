"""A batch's manifest: each log's own selection and settings, checked before anything runs; per-log
reports, HTML pages and figures from a batch, linked from its summary; the advice per log."""

from __future__ import annotations

import csv
import json
import os
import shlex
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
from click.testing import CliRunner
from conftest import FIXTURES, realdata

from mirrorkit.batch.manifest import COLUMNS, read_manifest
from mirrorkit.cli.main import cli

XHTML = "{http://www.w3.org/1999/xhtml}"
SVG = "{http://www.w3.org/2000/svg}"


def run(*args: str) -> tuple[int, str, str]:
    result = CliRunner().invoke(cli, list(args))
    return result.exit_code, result.stdout, result.stderr


def write_manifest(path: Path, header: list[str], rows: list[list[str]]) -> Path:
    with open(path, "w", newline="", encoding="utf-8") as f:
        writer = csv.writer(f)
        writer.writerow(header)
        writer.writerows(rows)
    return path


def quick_batch(manifest: Path, out: Path, *args: str) -> Path:
    """verify-limits of a manifest's logs, their first 2 s, into ``out``, without the advice."""
    code, _, err = run(
        "verify-limits", "--manifest", str(manifest), "--out-dir", str(out), *args, "--no-advice",
        "--jobs", "1", "--max-duration", "2",
    )  # fmt: skip
    assert code in (0, 1), err
    return out


def rel(path: Path, manifest: Path) -> str:
    """``path`` as a manifest in ``manifest``'s folder names it."""
    return os.path.relpath(path, manifest.parent)


#: The selection each log of fixtures/ and ../shared/realdata needs, where it needs one.
SELECTIONS = {
    "hand_markers_nexus.csv": {"markers": "Hand:WRA,Hand:WRB,Hand:KNU"},
    "hand_motive.csv": {"subject": "Hand"},
    "hand_ros2_tf": {"frame": "hand"},
    "ROS_example.bag": {"topic": "groundtruth"},
    "nav2_turtlebot.mcap": {"topic": "/odom"},
    "pyomeca_markers.csv": {"markers": "Daphnee:STYLr,Daphnee:INDEX,Daphnee:LATH"},
}
#: The one file of both folders that holds no usable pose stream: of its four markers only two
#: are ever seen, too few for a rigid body (docs of ../shared/realdata: "one marker empty").
NO_POSE_STREAM = "muscle_synergies_abridged_data.csv"


def mixed_manifest(tmp_path: Path) -> Path:
    """A manifest of every log of fixtures/ and ../shared/realdata, with the selections they need."""
    shared = realdata("README.md").parent
    logs = [FIXTURES / name for name in sorted(os.listdir(FIXTURES)) if name.startswith("hand_")]
    logs += [shared / name for name in sorted(os.listdir(shared)) if name != "README.md"]
    manifest = tmp_path / "lab" / "manifest.csv"
    manifest.parent.mkdir()
    header = ["log", "topic", "frame", "subject", "markers"]
    rows = []
    for log in logs:
        sel = SELECTIONS.get(log.name, {})
        rows.append([rel(log, manifest), *(sel.get(c, "") for c in header[1:])])
    return write_manifest(manifest, header, rows)


def test_a_manifest_of_fixtures_and_real_logs_leaves_only_the_log_without_poses_in_error(
    tmp_path: Path,
) -> None:
    manifest = mixed_manifest(tmp_path)
    code, out, err = run("info", "--manifest", str(manifest), "--json", "--jobs", "1")
    assert code == 3, err
    rows = json.loads(out)["logs"]
    assert len(rows) == len(read_manifest(manifest).entries) >= 15
    errors = [Path(r["log"]).name for r in rows if r["verdict"] == "error"]
    assert errors == [NO_POSE_STREAM]
    by_name = {Path(r["log"]).name: r for r in rows}
    # The summary says which stream each log read, and what chose it.
    assert by_name["ROS_example.bag"]["stream"] == "groundtruth"
    assert by_name["ROS_example.bag"]["selection"] == "--topic groundtruth"
    assert by_name["hand_ros2_tf"]["stream"] == "world->hand"
    assert by_name["hand_nexus.csv"]["selection"] == ""  # automatic
    assert by_name["pyomeca_markers.csv"]["selection"].startswith("--markers Daphnee:STYLr,")


def test_without_the_manifest_the_same_folders_give_more_errors(tmp_path: Path) -> None:
    """The test above fails on the code before the manifest: one selection for all logs."""
    shared = realdata("README.md").parent
    code, out, _ = run("info", str(FIXTURES), str(shared), "--json", "--jobs", "1")
    assert code == 3
    errors = [Path(r["log"]).name for r in json.loads(out)["logs"] if r["verdict"] == "error"]
    assert NO_POSE_STREAM in errors and len(errors) > 1


def test_a_manifest_adds_its_rows_to_the_logs_of_folders(tmp_path: Path) -> None:
    """With LOGs, the manifest gives the logs it lists their own selection; the others take the
    command line's. A row whose log is not among the LOGs is exit 2."""
    manifest = write_manifest(
        tmp_path / "m.csv",
        ["log", "subject", "topic"],
        [[rel(FIXTURES / "hand_motive.csv", tmp_path / "m.csv"), "Hand", "/ignored"]],
    )
    code, out, err = run(
        "info", str(FIXTURES / "hand_motive.csv"), str(FIXTURES / "hand_nexus.csv"), "--manifest",
        str(manifest), "--json", "--jobs", "1",
    )  # fmt: skip
    assert code == 0, err
    rows = json.loads(out)["logs"]
    # --topic on a CSV is ignored for that log, as the command line's --subject is for a bag.
    assert [(r["stream"], r["selection"]) for r in rows] == [("Hand", "--subject Hand"), ("Hand:Hand", "")]
    code, _, err = run("info", str(FIXTURES / "hand_nexus.csv"), "--manifest", str(manifest))
    assert code == 2
    assert f"{manifest}:row 2, column log: unknown log" in err and "not among the LOGs" in err


@pytest.mark.parametrize(
    ("header", "row", "where", "what"),
    [
        (["log", "colour"], ["hand_nexus.csv", "red"], "row 1, column colour", "unknown column 'colour'"),
        (["log", "scale"], ["no_such.csv", ""], "row 2, column log", "unknown log no_such.csv"),
        (["log", "scale"], ["hand_nexus.csv", "50"], "row 2, column scale", "scale must be"),
        (["log", "scale"], ["hand_nexus.csv", "nan"], "row 2, column scale", "not a finite number"),
        (["log", "time_scale"], ["hand_nexus.csv", "0.5"], "row 2, column time_scale", "time_scale must be"),
        (
            ["log", "rotation_scale"],
            ["hand_nexus.csv", "two"],
            "row 2, column rotation_scale",
            "not a number",
        ),
        (["log", "up"], ["hand_nexus.csv", "x"], "row 2, column up", "not one of z, y"),
        (["log", "mirror"], ["hand_nexus.csv", "maybe"], "row 2, column mirror", "not true or false"),
        (["log", "time"], ["hand_nexus.csv", "wall"], "row 2, column time", "not a time source"),
        (["log", "markers"], ["hand_nexus.csv", "A,B"], "row 2, column markers", "2 markers"),
        (["log", "config"], ["hand_nexus.csv", "none.toml"], "row 2, column config", "no such config file"),
        (["log", "robot"], ["hand_nexus.csv", "r2d2"], "row 2, column robot", "neither a built-in robot"),
        (["scale"], ["0.5"], "row 1", "no 'log' column"),
        (["log;scale"], ["hand_nexus.csv;0.5"], "row 1", "separate the columns with commas"),
        (["log"], ["."], "row 2, column log", "is a folder, not a ROS 2 bag"),
    ],
)
def test_a_bad_row_is_exit_2_naming_row_and_column_before_anything_runs(
    tmp_path: Path, header: list[str], row: list[str], where: str, what: str
) -> None:
    (tmp_path / "hand_nexus.csv").write_bytes((FIXTURES / "hand_nexus.csv").read_bytes())
    manifest = write_manifest(tmp_path / "m.csv", header, [row])
    out = tmp_path / "out"
    for command in ("info", "upsample", "verify-limits", "render"):
        code, stdout, err = run(command, "--manifest", str(manifest), "--out-dir", str(out))
        assert code == 2, (command, err)
        assert err.startswith(f"mirrorkit: error: {manifest}:{where}: "), err
        assert what in err and err.count("\n") == 1
        assert stdout == "" and not out.exists()  # nothing ran, nothing was made


def test_a_bad_value_in_a_later_row_stops_the_batch_before_the_first_log(tmp_path: Path) -> None:
    manifest = tmp_path / "m.csv"
    nexus = rel(FIXTURES / "hand_nexus.csv", manifest)
    write_manifest(
        manifest, ["log", "scale"], [[nexus, "0.5"], [rel(FIXTURES / "hand_tracker.csv", manifest), "-1"]]
    )
    code, _, err = run("verify-limits", "--manifest", str(manifest), "--out-dir", str(tmp_path / "o"))
    assert code == 2 and f"{manifest}:row 3, column scale:" in err
    assert not (tmp_path / "o").exists()


def test_a_config_file_of_a_row_that_the_config_rejects_names_row_and_column(tmp_path: Path) -> None:
    (tmp_path / "bad.toml").write_text("[retarget]\nscale = -3\n")
    manifest = write_manifest(
        tmp_path / "m.csv",
        ["log", "config"],
        [[rel(FIXTURES / "hand_nexus.csv", tmp_path / "m.csv"), "bad.toml"]],
    )
    code, _, err = run("verify-limits", "--manifest", str(manifest))
    assert code == 2 and f"{manifest}:row 2, column config: " in err and "bad.toml" in err


def test_each_log_runs_with_its_own_settings(tmp_path: Path) -> None:
    """The manifest's settings reach each log's run (read back from its report), the command
    line's where a cell is empty; paths are relative to the manifest's folder."""
    (tmp_path / "conf").mkdir()
    (tmp_path / "conf" / "slow.toml").write_text("[retarget]\ntime_scale = 3\n")
    manifest = tmp_path / "conf" / "m.csv"
    nexus, tracker = rel(FIXTURES / "hand_nexus.csv", manifest), rel(FIXTURES / "hand_tracker.csv", manifest)
    write_manifest(
        manifest,
        ["log", "scale", "mirror", "up", "orientation", "config", "place"],
        [[nexus, "0.25", "true", "", "yaw", "slow.toml", ""], [tracker, "", "", "", "", "", ""]],
    )
    out = quick_batch(manifest, tmp_path / "out", "--scale", "0.4")
    keys = sorted(p.name.removesuffix(".report.json") for p in out.glob("*.report.json"))
    assert keys == ["hand_nexus", "hand_tracker"]
    cal = {k: json.loads((out / f"{k}.report.json").read_text())["config"]["retarget"] for k in keys}
    assert (cal["hand_nexus"]["scale"], cal["hand_nexus"]["mirror"], cal["hand_nexus"]["orientation"]) == (
        0.25,
        True,
        "yaw",
    )
    assert cal["hand_nexus"]["time_scale"] == 3.0  # from the row's config file
    assert (
        cal["hand_tracker"]["scale"],
        cal["hand_tracker"]["mirror"],
        cal["hand_tracker"]["time_scale"],
    ) == (
        0.4,
        False,
        1.0,
    )
    summary = {r["key"]: r for r in json.loads((out / "summary.json").read_text())["logs"]}
    assert (
        summary["hand_nexus"]["settings"].startswith("--config ")
        and "--scale 0.25 --mirror" in (summary["hand_nexus"]["settings"])
    )
    assert summary["hand_tracker"]["settings"] == ""
    md = (out / "summary.md").read_text()
    assert "--scale 0.25" in md and "`Hand:Hand` (automatic" in md


def test_a_batch_writes_a_report_a_page_and_figures_per_log_linked_from_its_summary(tmp_path: Path) -> None:
    manifest = tmp_path / "m.csv"
    write_manifest(
        manifest,
        ["log", "frame"],
        [
            [rel(FIXTURES / "hand_nexus.csv", manifest), ""],
            [rel(FIXTURES / "hand_ros2_tf", manifest), "hand"],
        ],
    )
    out = quick_batch(manifest, tmp_path / "out", "--html", "--plots")
    keys = ["hand_nexus", "hand_ros2_tf"]
    for key in keys:
        assert (out / f"{key}.report.json").is_file() and (out / f"{key}.report.md").is_file()
        page = ET.parse(out / f"{key}.report.html").getroot()
        assert len(page.findall(f".//{SVG}svg")) >= 5  # the figures, inline
        figures = sorted(p.name for p in (out / f"{key}.figures").iterdir())
        assert "joint_velocity.svg" in figures
        # The log's Markdown report links its figures by paths relative to itself.
        assert f"]({key}.figures/joint_velocity.svg)" in (out / f"{key}.report.md").read_text()
    html = ET.parse(out / "summary.html").getroot()
    hrefs = [a.get("href") for a in html.iter(f"{XHTML}a")]
    assert hrefs == [f"{key}.report.html" for key in keys]
    md = (out / "summary.md").read_text()
    assert all(f"]({key}.report.md)" in md for key in keys)
    assert not list(out.rglob(".*.tmp"))


def test_html_and_plots_are_flags_in_a_batch_and_paths_for_one_log(tmp_path: Path) -> None:
    log = str(FIXTURES / "hand_nexus.csv")
    code, _, err = run("verify-limits", log, log, "--out-dir", str(tmp_path / "o"), "--html", "x.html")
    assert code == 2 and "--html x.html: with several logs --html is a flag" in err
    code, _, err = run("verify-limits", log, log, "--plots")
    assert (
        code == 2
        and "--plots in a batch writes each log's figures (DIR/<log>.figures/) into --out-dir DIR" in err
    )
    code, _, err = run("verify-limits", log, "--html")
    assert code == 2 and "--html names the output for one log (--html OUT.html)" in err


def test_the_advice_runs_per_log_in_a_batch_and_its_suggestion_passes(tmp_path: Path) -> None:
    """A failing log of a batch gets the advice in its report, as a command line of that log alone
    with its manifest settings; the suggestion, run in full, passes."""
    manifest = tmp_path / "m.csv"
    write_manifest(
        manifest, ["log", "subject", "scale"], [[rel(FIXTURES / "hand_nexus.csv", manifest), "Hand", "1"]]
    )
    out = tmp_path / "out"
    code, _, err = run(
        "verify-limits", "--manifest", str(manifest), "--config", str(FIXTURES / "demo.toml"),
        "--out-dir", str(out), "--jobs", "1",
    )  # fmt: skip
    assert code == 1, err
    report = json.loads((out / "hand_nexus.report.json").read_text())
    passing = [s for s in report["advice"]["suggestions"] if s["passed"]]
    assert passing, report["advice"]
    argv = shlex.split(passing[0]["command"])
    assert argv[:3] == ["mirrorkit", "verify-limits", str(FIXTURES / "hand_nexus.csv")]
    assert "--subject" in argv and "--config" in argv and "--out-dir" not in argv and "--manifest" not in argv
    assert "Advice" in (out / "hand_nexus.report.md").read_text()
    code, _, err = run(*argv[1:], "--no-advice", "--quiet")
    assert code == 0, (argv, err)
    # --no-advice leaves it out.
    code, _, err = run(
        "verify-limits", "--manifest", str(manifest), "--config", str(FIXTURES / "demo.toml"),
        "--out-dir", str(tmp_path / "quiet"), "--jobs", "1", "--no-advice",
    )  # fmt: skip
    assert code == 1 and "advice" not in json.loads(
        (tmp_path / "quiet" / "hand_nexus.report.json").read_text()
    )


def test_the_manifest_columns_are_the_long_options(tmp_path: Path) -> None:
    """Every column but ``log`` is an option of verify-limits (``_`` for ``-``)."""
    from click.testing import CliRunner

    from mirrorkit.cli.options import MOVED

    text = CliRunner().invoke(cli, ["verify-limits", "--help-all"], terminal_width=200).stdout
    for column in COLUMNS[1:]:  # or an option that moved to --set (mirror), still working
        assert f"--{column.replace('_', '-')}" in text or f"--{column.replace('_', '-')}" in MOVED


def test_upsample_takes_each_logs_config_and_selection_from_the_manifest(tmp_path: Path) -> None:
    (tmp_path / "half.toml").write_text("[upsample]\nrate_hz = 500\n")
    manifest = write_manifest(
        tmp_path / "m.csv",
        ["log", "subject", "config", "scale"],
        [
            [rel(FIXTURES / "hand_motive.csv", tmp_path / "m.csv"), "Hand", "half.toml", "0.5"],
            [rel(FIXTURES / "hand_ros1.bag", tmp_path / "m.csv"), "", "", ""],
        ],
    )
    out = tmp_path / "out"
    code, _, err = run("upsample", "--manifest", str(manifest), "--out-dir", str(out), "--jobs", "1", "-q")
    assert code == 0, err
    rows = {r["key"]: r for r in json.loads((out / "summary.json").read_text())["logs"]}
    assert rows["hand_motive"]["settings"] == f"--config {tmp_path / 'half.toml'}"  # no scale: not used
    assert _step_ns(out / "hand_motive.csv") == 2_000_000  # 500 Hz, from the row's config
    assert _step_ns(out / "hand_ros1.csv") == 1_000_000  # the command line's (the default)


def _step_ns(path: Path) -> int:
    """The time between the first two samples of a trajectory CSV [ns]."""
    with open(path, encoding="utf-8") as f:
        rows = csv.reader(f)
        next(rows)
        return -int(next(rows)[0]) + int(next(rows)[0])


def test_a_toml_manifest_is_the_csv_one_in_tables(tmp_path: Path) -> None:
    manifest = tmp_path / "m.toml"
    motive, tf = rel(FIXTURES / "hand_motive.csv", manifest), rel(FIXTURES / "hand_ros2_tf", manifest)
    markers = rel(FIXTURES / "hand_markers_nexus.csv", manifest)
    manifest.write_text(
        f'[[logs]]\nlog = "{motive}"\nsubject = "Hand"\nscale = 0.5\nmirror = true\n\n'
        f'[[logs]]\nlog = "{tf}"\nframe = "hand"\n\n'
        f'[[logs]]\nlog = "{markers}"\nmarkers = ["Hand:WRA", "Hand:WRB", "Hand:KNU"]\n'
    )
    entries = read_manifest(manifest).entries
    assert [(e.row, e.selection, e.settings) for e in entries] == [
        (1, {"subject": "Hand"}, {"scale": 0.5, "mirror": True}),
        (2, {"frame": "hand"}, {}),
        (3, {"markers": ("Hand:WRA", "Hand:WRB", "Hand:KNU")}, {}),
    ]
    code, out, err = run("info", "--manifest", str(manifest), "--json", "--jobs", "1")
    assert code == 0, err
    streams = [r["stream"] for r in json.loads(out)["logs"]]
    assert streams == ["Hand", "world->hand", "Hand:WRA,Hand:WRB,Hand:KNU"]
    manifest.write_text(f'[[logs]]\nlog = "{motive}"\nscale = 50\n')
    code, _, err = run("verify-limits", "--manifest", str(manifest))
    assert code == 2 and f"{manifest}:logs 1, key scale: scale must be" in err
    manifest.write_text(f'[[logs]]\nlog = "{motive}"\ncolour = "red"\n')
    code, _, err = run("info", "--manifest", str(manifest))
    assert code == 2 and f"{manifest}:logs 1, key colour: unknown key 'colour'" in err
    manifest.write_text('log = "x.csv"\n')
    code, _, err = run("info", "--manifest", str(manifest))
    assert code == 2 and "an array of tables [[logs]] only" in err
