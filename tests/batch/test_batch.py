"""Many logs: finding them, predictable output names, one row per log, bad logs that neither stop nor
hide the others, the worst exit code, resuming, worker processes and a real Dask cluster."""

from __future__ import annotations

import csv
import io
import json
import shutil
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
from click.testing import CliRunner
from conftest import FIXTURES, REALDATA

from mirrorkit import batch
from mirrorkit.cli.main import cli
from mirrorkit.reporting import plots

DEMO = str(FIXTURES / "demo.toml")
SVG = "{http://www.w3.org/2000/svg}"
XHTML = "{http://www.w3.org/1999/xhtml}"


def run(*args: str) -> tuple[int, str, str]:
    result = CliRunner().invoke(cli, list(args))
    return result.exit_code, result.stdout, result.stderr


@pytest.fixture()
def lab(tmp_path: Path) -> Path:
    """A lab folder: logs in sub-folders, a ROS 2 bag, two logs of the same name, a corrupt log,
    a log that needs a selection, and files that are not logs."""
    d = tmp_path / "lab"
    (d / "monday").mkdir(parents=True)
    (d / "tuesday").mkdir()
    shutil.copy(FIXTURES / "hand_nexus.csv", d / "monday" / "take1.csv")
    shutil.copy(FIXTURES / "hand_odom.mcap", d / "monday" / "take1.mcap")
    shutil.copytree(FIXTURES / "hand_ros2_mcap", d / "tuesday" / "bag")
    shutil.copy(FIXTURES / "hand_ros2_tf" / "metadata.yaml", d / "tuesday" / "notes.yaml")
    (d / "tuesday" / "broken.mcap").write_bytes(b"\x89MCAP0\r\n" + b"\x00" * 40)  # truncated
    (d / "README.txt").write_text("not a log\n")
    (d / ".hidden.csv").write_bytes((FIXTURES / "hand_tracker.csv").read_bytes())
    return d


def test_logs_are_found_in_folders_with_predictable_keys(lab: Path, tmp_path: Path) -> None:
    out = lab / "out"
    out.mkdir()
    shutil.copy(FIXTURES / "hand_tracker.csv", out / "old_output.csv")  # the output folder is passed over
    found = batch.find_logs([lab, FIXTURES / "hand_tracker.csv"], exclude=out)
    assert found.passed_over == []  # README.txt and notes.yaml are not named like logs
    assert found.logs == [
        (str(lab / "monday" / "take1.csv"), "monday__take1_csv"),
        (str(lab / "monday" / "take1.mcap"), "monday__take1_mcap"),
        (str(lab / "tuesday" / "bag"), "tuesday__bag"),
        (str(lab / "tuesday" / "broken.mcap"), "tuesday__broken"),
        (str(FIXTURES / "hand_tracker.csv"), "hand_tracker"),
    ]
    # The same file twice keeps both, numbered.
    twice = batch.find_logs([FIXTURES / "hand_tracker.csv", FIXTURES / "hand_tracker.csv"])
    assert [k for _, k in twice.logs] == ["hand_tracker_csv", "hand_tracker_csv-2"]


def test_empty_folder_and_missing_path_are_one_line_errors(tmp_path: Path) -> None:
    (tmp_path / "empty").mkdir()
    code, _, err = run("info", str(tmp_path / "empty"))
    assert code == 3 and "no log in this folder" in err and "Traceback" not in err
    code, _, err = run("info", str(tmp_path / "nope"), str(tmp_path / "empty"))
    assert code == 3 and "no such file or folder" in err


def _rows(out: Path) -> list[dict[str, str]]:
    return list(csv.DictReader(io.StringIO((out / "summary.csv").read_text())))


def test_a_batch_writes_every_good_log_and_names_every_bad_one(lab: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    code, stdout, err = run(
        "upsample", str(lab), "--out-dir", str(out), "--format", "npz", "--jobs", "1", "-q"
    )
    assert code == 3, err  # the worst: a log is unreadable
    rows = {r["key"]: r for r in _rows(out)}
    assert list(rows) == ["monday__take1_csv", "monday__take1_mcap", "tuesday__bag", "tuesday__broken"]
    assert rows["tuesday__broken"]["verdict"] == "error"
    assert rows["tuesday__broken"]["exit_code"] == "3"
    assert "broken.mcap" in rows["tuesday__broken"]["error"]
    for key in ("monday__take1_csv", "monday__take1_mcap", "tuesday__bag"):
        assert rows[key]["verdict"] == "ok" and rows[key]["exit_code"] == "0" and not rows[key]["error"]
        assert float(rows[key]["duration_s"]) > 8 and float(rows[key]["rate_hz"]) > 0
        assert "max |w|" in rows[key]["worst_margins"]
        assert (out / f"{key}.npz").is_file() and (out / f"{key}.summary.json").is_file()
    assert not (out / "tuesday__broken.npz").exists() and not (out / "tuesday__broken.summary.json").exists()
    assert "| `" in stdout and "error" in stdout  # the summary table
    summary = json.loads((out / "summary.json").read_text())
    assert summary["exit_code"] == 3 and len(summary["logs"]) == 4
    assert "4 logs: 1 error, 3 ok; exit code 3." in (out / "summary.md").read_text()
    # Each output is the file the single-log command writes.
    single = tmp_path / "single.npz"
    assert run("upsample", str(lab / "monday" / "take1.csv"), "-o", str(single), "-q")[0] == 0
    assert single.read_bytes() == (out / "monday__take1_csv.npz").read_bytes()


@pytest.mark.slow
def test_verify_limits_batch_exits_1_when_a_log_fails_and_resumes(tmp_path: Path) -> None:
    strict = tmp_path / "strict.toml"
    strict.write_text(
        Path(DEMO).read_text() + "\n[dynamics]\nfeedforward = false\n[checks]\ntracking_error_mm = 1e-6\n"
    )
    logs = [str(FIXTURES / "hand_tracker.csv"), str(FIXTURES / "hand_odom.mcap")]
    out = tmp_path / "out"
    code, _, err = run(
        "verify-limits", *logs, "--config", str(strict), "--out-dir", str(out), "-q", "-j", "1"
    )
    assert code == 1, err
    rows = _rows(out)
    assert [r["verdict"] for r in rows] == ["failed", "failed"]
    assert all("tracking_error" in r["failing_checks"] for r in rows)
    assert all(r["worst_margins"].startswith("tracking_error ") for r in rows)
    for key in ("hand_tracker", "hand_odom"):
        assert json.loads((out / f"{key}.report.json").read_text())["passed"] is False
        assert (out / f"{key}.report.md").is_file()
    # The figure: one row per log, labelled with its key, linked from summary.md, inline in the page.
    svg = (out / "summary.svg").read_text()
    # By margin: the tracking errors without the feed-forward, 129.02 mm (tracker) and 128.99 mm.
    assert _row_labels(ET.fromstring(svg)) == ["hand_tracker  FAIL", "hand_odom  FAIL"]
    assert (
        "![Worst margin per check, one row per log, failing logs first](summary.svg)"
        in (out / "summary.md").read_text().splitlines()
    )
    page = ET.fromstring((out / "summary.html").read_text())
    inline = list(page.iter(f"{SVG}svg"))
    assert len(inline) == 1 and _row_labels(inline[0]) == _row_labels(ET.fromstring(svg))
    assert not list(page.iter(f"{XHTML}img"))
    first = (out / "summary.csv").read_text()
    # A second run is refused (the outputs exist) ...
    code, _, err = run("verify-limits", *logs, "--config", str(strict), "--out-dir", str(out), "-q")
    assert code == 3 and "summary.csv: output exists" in err
    # ... resumed with --skip-existing: nothing runs, the same summary, timings included.
    code, _, err = run(
        "verify-limits", *logs, "--config", str(strict), "--out-dir", str(out), "-q", "--skip-existing"
    )
    assert code == 1 and (out / "summary.csv").read_text() == first
    assert (out / "summary.svg").read_text() == svg  # drawn again from the same reports
    # A log whose outputs are gone runs again; the other is passed over.
    (out / "hand_odom.report.md").unlink()
    code, _, _ = run(
        "verify-limits", *logs, "--config", str(strict), "--out-dir", str(out), "-q", "--skip-existing"
    )
    assert code == 1 and (out / "hand_odom.report.md").is_file()
    again = _rows(out)
    assert (
        again[0] == rows[0]
        and again[1]["seconds"] != ""
        and again[1]["failing_checks"] == rows[1]["failing_checks"]
    )


def _row_labels(svg: ET.Element) -> list[str]:
    """The labels of the summary figure's rows, top to bottom."""
    axes = next(g for g in svg.iter(f"{SVG}g") if g.get("id") == "axes-summary")
    texts = ["".join(x.itertext()) for x in axes.iter(f"{SVG}text")]
    return [x for x in texts if x.endswith(("  pass", "  FAIL", "  error"))]


def test_the_summary_figure_has_a_row_for_a_log_in_error_and_needs_matplotlib(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    rows = [
        batch.Row("a/broken.mcap", "broken", "error", 3, error="a/broken.mcap: cut short; copy it again"),
        batch.Row("b.csv", "b", "error", 3, error="b.csv: 2 pose streams; choose one with --subject"),
    ]
    written = batch.write_summary(tmp_path, rows, figure=True)
    assert [p.name for p in written] == [*batch.SUMMARY_FILES[:4], "summary.svg"]
    assert _row_labels(ET.fromstring((tmp_path / "summary.svg").read_text())) == ["b  error", "broken  error"]
    # Without matplotlib the summaries are written all the same, and summary.md says what it needs.
    monkeypatch.setattr(plots, "available", lambda: False)
    other = tmp_path / "without"
    other.mkdir()
    written = batch.write_summary(other, rows, figure=True)
    assert sorted(p.name for p in other.iterdir()) == sorted(batch.SUMMARY_FILES[:4])
    text = (other / "summary.md").read_text()
    assert "The figure needs matplotlib, which is not installed: `pip install 'mirrorkit[plots]'`." in text
    assert "summary.svg" not in text and "pip install" in (other / "summary.html").read_text()
    # A batch without checks (upsample, info) has no figure section.
    third = tmp_path / "upsample"
    third.mkdir()
    batch.write_summary(third, [batch.Row("b.csv", "b", "ok", 0)])
    assert "summary.svg" not in (third / "summary.md").read_text() and not (third / "summary.svg").exists()


@pytest.mark.parametrize("strict", [False, True], ids=["passes", "fails"])
def test_a_log_of_a_batch_gets_the_bytes_of_a_single_run(tmp_path: Path, strict: bool) -> None:
    """A batch runs verify-limits streamed, as the single command does: the same report, Markdown
    and joint motion, byte for byte."""
    config = tmp_path / "config.toml"
    config.write_text(
        Path(DEMO).read_text()
        + ("\n[dynamics]\nfeedforward = false\n[checks]\ntracking_error_mm = 1e-6\n" if strict else "")
    )
    log = str(FIXTURES / "hand_tracker.csv")
    one = {name: tmp_path / f"one.{name}" for name in ("report.json", "report.md", "joints.csv")}
    code, _, err = run(
        "verify-limits", log, "--config", str(config), "--report", str(one["report.json"]),
        "--markdown", str(one["report.md"]), "--joints-out", str(one["joints.csv"]), "--no-advice", "-q",
    )  # fmt: skip
    assert code == (1 if strict else 0), err
    out = tmp_path / "out"
    out.mkdir()
    code, _, err = run(
        "verify-limits",
        log,
        "--config",
        str(config),
        "--out-dir",
        str(out),
        "--joints-out",
        "--no-advice",
        "-q",
    )
    assert code == (1 if strict else 0), err
    for name, path in one.items():
        assert (out / f"hand_tracker.{name}").read_bytes() == path.read_bytes(), name


def test_single_file_options_and_missing_out_dir_are_usage_errors(tmp_path: Path) -> None:
    two = [str(FIXTURES / "hand_tracker.csv"), str(FIXTURES / "hand_odom.mcap")]
    code, _, err = run("upsample", *two, "-o", str(tmp_path / "a.csv"))
    assert code == 2 and "--out-dir" in err
    code, _, err = run("upsample", *two)
    assert code == 2 and "several logs need --out-dir" in err
    code, _, err = run("verify-limits", *two, "--report", str(tmp_path / "r.json"))
    assert code == 2 and "--report" in err
    code, _, err = run("info", *two, "--skip-existing")
    assert code == 2 and "--skip-existing needs --out-dir" in err


def _without_timings(text: str) -> str:
    rows = list(csv.reader(io.StringIO(text)))
    at = rows[0].index("seconds")
    return "\n".join(",".join(r[:at] + r[at + 1 :]) for r in rows)


@pytest.fixture(scope="module")
def local_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[int, str, bytes]:
    """``verify-limits`` over every fixture (and shared/realdata when present) with --jobs 2: the
    exit code, summary.csv and summary.svg."""
    out = tmp_path_factory.mktemp("local")
    code, _, _ = run(
        "verify-limits", *_batch_logs(), "--config", DEMO, "--out-dir", str(out), "-q", "-j", "2"
    )
    return code, (out / "summary.csv").read_text(), (out / "summary.svg").read_bytes()


def _batch_logs() -> list[str]:
    return [str(FIXTURES)] + ([str(REALDATA)] if REALDATA.is_dir() else [])


@pytest.mark.slow
def test_worker_processes_give_the_summary_of_one_process(
    local_run: tuple[int, str, bytes], tmp_path: Path
) -> None:
    code, text, svg = local_run
    seq_code, _, _ = run(
        "verify-limits", *_batch_logs(), "--config", DEMO, "--out-dir", str(tmp_path), "-q", "-j", "1"
    )
    assert (seq_code, _without_timings((tmp_path / "summary.csv").read_text())) == (
        code,
        _without_timings(text),
    )
    assert (tmp_path / "summary.svg").read_bytes() == svg
    labels = _row_labels(ET.fromstring(svg))
    rows = list(csv.DictReader(io.StringIO(text)))
    assert len(labels) == len(rows)  # one row per log, failing (and errors) first
    verdicts = [label.rsplit("  ", 1)[1] for label in labels]
    assert verdicts == sorted(verdicts, key=lambda v: v == "pass") and "error" in verdicts
    assert code == 3  # some logs need a selection: their rows say so
    rows = [r for r in csv.DictReader(io.StringIO(text)) if r["log"].startswith(str(FIXTURES))]
    assert {r["verdict"] for r in rows} == {"passed", "error"}
    for r in rows:  # a fixture fails only for want of a selection, and its row says which to give
        assert r["verdict"] == "passed" or ("--markers" in r["error"] or "choose one with" in r["error"])


@pytest.mark.slow
def test_a_dask_cluster_gives_the_summary_of_a_local_batch(
    local_run: tuple[int, str, bytes], tmp_path: Path
) -> None:
    distributed = pytest.importorskip(
        "distributed", reason="the cluster extra (dask[distributed]) is not installed"
    )
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster:
        code, _, err = run(
            "verify-limits", *_batch_logs(), "--config", DEMO, "--out-dir", str(tmp_path), "-q",
            "--scheduler", cluster.scheduler_address,
        )  # fmt: skip
    assert code == local_run[0], err
    assert _without_timings((tmp_path / "summary.csv").read_text()) == _without_timings(local_run[1])
    assert (tmp_path / "summary.svg").read_bytes() == local_run[2]  # the same figure, byte for byte


def test_an_unreachable_scheduler_is_one_line(monkeypatch: pytest.MonkeyPatch) -> None:
    pytest.importorskip("distributed", reason="the cluster extra (dask[distributed]) is not installed")
    monkeypatch.setattr(batch.cluster, "SCHEDULER_TIMEOUT_S", 1.0)
    code, _, err = run("info", str(FIXTURES / "hand_tracker.csv"), "--scheduler", "tcp://127.0.0.1:9")
    assert code == 3 and "cannot reach the Dask scheduler at tcp://127.0.0.1:9" in err
    assert len(err.strip().splitlines()) == 1


def test_selection_options_apply_to_the_logs_that_read_them(tmp_path: Path) -> None:
    """--subject picks in the VICON file and is not an error row for the bag and the MCAP file."""
    logs = [str(FIXTURES / name) for name in ("hand_nexus.csv", "hand_ros1.bag", "hand_odom.mcap")]
    code, _, err = run("info", *logs, "--subject", "Hand", "--out-dir", str(tmp_path / "o"))
    assert code == 0, err
    rows = _rows(tmp_path / "o")
    assert [r["verdict"] for r in rows] == ["ok", "ok", "ok"] and not any(r["error"] for r in rows)
    # One log on its own is still refused an option its format does not read.
    code, _, err = run("info", logs[1], "--subject", "Hand")
    assert code == 3 and "--subject selects VICON subjects and markers" in err
