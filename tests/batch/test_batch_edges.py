"""Batch edge cases a new user met (issue 10's review): long keys, an --out-dir inside an input bag,
folder searches through link loops, unusable --out-dir and --scheduler values, MIRRORKIT_SCHEDULER with
one log, batch-only options given to the single command, ``info --json`` of several logs, and files
named like logs that are none."""

from __future__ import annotations

import csv
import errno
import hashlib
import io
import json
import shutil
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from click.testing import CliRunner
from conftest import FIXTURES

from mirrorkit import batch
from mirrorkit.cli import many
from mirrorkit.cli.main import cli

LOG = FIXTURES / "hand_nexus.csv"


def run(*args: str, env: dict[str, str] | None = None) -> tuple[int, str, str]:
    result = CliRunner().invoke(cli, list(args), env=env)
    return result.exit_code, result.stdout, result.stderr


def _error_line(err: str) -> str:
    """The one error line: mirrorkit's own, or Click's ``Error:`` line of a usage error."""
    lines = [line for line in err.splitlines() if line.startswith(("mirrorkit: error:", "Error:"))]
    assert len(lines) == 1, err
    assert "Traceback" not in err and "this is a bug" not in err
    return lines[0]


def _rows(out: Path) -> list[dict[str, str]]:
    return list(csv.DictReader(io.StringIO((out / "summary.csv").read_text())))


# ---------------------------------------------------------------------------------------------
# 5: a long key


def _deep(root: Path) -> Path:
    """Folders deep enough that a log's key is ~245 characters (its .summary.json: 258 bytes)."""
    deep = root.joinpath(*(f"session_of_a_long_recording_day_{i:02d}" for i in range(6)))
    deep.mkdir(parents=True)
    return deep


def test_a_long_key_is_cut_with_a_hash_of_the_whole_and_every_log_gets_its_outputs(tmp_path: Path) -> None:
    root = tmp_path / "deep"
    deep = _deep(root)
    # Two logs whose keys differ only beyond the cut: the hash keeps them apart.
    shutil.copy(LOG, deep / "take_number_one_of_the_morning.csv")
    shutil.copy(LOG, deep / "take_number_two_of_the_morning.csv")
    full = [
        log.relative_to(root).with_suffix("").as_posix().replace("/", "__") for log in sorted(deep.iterdir())
    ]
    assert all(240 < len(k) < 255 for k in full)
    summaries = {}
    for jobs in ("1", "2"):
        out = tmp_path / f"out{jobs}"
        code, _, err = run("upsample", str(root), "--out-dir", str(out), "--format", "npz", "-q", "-j", jobs)
        assert code == 0, err
        rows = _rows(out)
        keys = [r["key"] for r in rows]
        # Deterministic and documented: the head, "-", 10 hex digits of the SHA-256 of the whole key.
        assert keys == [
            k[: batch.KEY_MAX_BYTES - 11] + "-" + hashlib.sha256(k.encode()).hexdigest()[:10] for k in full
        ]
        assert len(set(keys)) == 2 and all(len(k.encode()) == batch.KEY_MAX_BYTES for k in keys)
        for r in rows:
            assert r["verdict"] == "ok" and r["exit_code"] == "0"
            assert (out / f"{r['key']}.npz").is_file() and (out / f"{r['key']}.summary.json").is_file()
        summaries[jobs] = [{k: v for k, v in r.items() if k != "seconds"} for r in rows]
    assert summaries["1"] == summaries["2"]


def test_a_key_cut_between_the_bytes_of_a_character_stays_text() -> None:
    key = "é" * 150  # 300 bytes of UTF-8
    cut = batch.discovery._bounded(key)
    assert len(cut.encode()) <= batch.KEY_MAX_BYTES and cut.startswith("é" * 94)
    assert (
        cut.encode().decode() == cut and batch.discovery._bounded(key) == cut
    )  # whole characters, deterministic
    assert batch.discovery._bounded("short") == "short"


# ---------------------------------------------------------------------------------------------
# 6: an --out-dir inside an input bag


def _listing(folder: Path) -> list[tuple[str, int]]:
    return sorted((str(p.relative_to(folder)), p.stat().st_size) for p in folder.rglob("*"))


def test_an_out_dir_inside_an_input_bag_is_refused_before_anything_is_created(tmp_path: Path) -> None:
    bag = tmp_path / "lab" / "hand_ros2_mcap"
    shutil.copytree(FIXTURES / "hand_ros2_mcap", bag)
    other = tmp_path / "lab2" / "hand_nexus.csv"
    other.parent.mkdir()
    shutil.copy(LOG, other)
    before = _listing(tmp_path)
    for out in (bag / "out", bag / "out" / "deeper", bag):
        code, _, err = run("upsample", str(bag), str(other), "--out-dir", str(out), "-q")
        line = _error_line(err)
        assert code == 3 and f"{out}: --out-dir is" in line and f"the input folder {bag}" in line, err
        assert "choose another --out-dir" in line
        assert _listing(tmp_path) == before  # nothing created, the inputs untouched
    # A bag found by searching a folder protects itself as well.
    code, _, err = run("info", str(tmp_path / "lab"), "--out-dir", str(bag / "out"))
    assert code == 3 and "--out-dir is inside the input folder" in _error_line(err)
    assert _listing(tmp_path) == before


# ---------------------------------------------------------------------------------------------
# 7: links in the folders searched


def test_a_link_loop_is_searched_once_and_a_log_found_twice_counts_once(tmp_path: Path) -> None:
    loop = tmp_path / "loop2"
    (loop / "inner").mkdir(parents=True)
    shutil.copy(LOG, loop / "take.csv")
    (loop / "inner" / "back").symlink_to("..")
    (loop / "alias.csv").symlink_to("take.csv")  # the same file by another name
    (loop / "again").symlink_to("inner")  # the same folder by another name
    assert batch.find_logs([loop]).logs == [(str(loop / "alias.csv"), "alias")]
    # A link to the folder's parent (which holds the folder): not followed, no minutes of search.
    up = tmp_path / "loopdir"
    up.mkdir()
    shutil.copy(LOG, up / "take.csv")
    (up / "up").symlink_to("..")
    for i in range(30):  # siblings that a search of the parent would read
        shutil.copy(LOG, tmp_path / f"sibling{i}.csv")
    began = time.perf_counter()
    code, stdout, err = run("info", str(up))
    assert code == 0, err
    assert "1 log: 1 ok" in stdout and time.perf_counter() - began < 20
    # A link to a folder elsewhere is followed.
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    shutil.copy(LOG, elsewhere / "far.csv")
    (up / "linked").symlink_to(elsewhere)
    assert [k for _, k in batch.find_logs([up]).logs] == ["linked__far", "take"]


# ---------------------------------------------------------------------------------------------
# 10: unusable --out-dir and --scheduler values


@pytest.mark.parametrize(
    ("out_dir", "cause"),
    [("two.csv/sub", "(ENOTDIR)"), ("x" * 300, "(ENAMETOOLONG)"), ("/proc/mirrorkit-test", "(ENOENT)")],
    ids=["a-file-s-child", "300-characters", "proc"],
)
def test_an_out_dir_that_cannot_be_made_is_one_line_exit_3(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, out_dir: str, cause: str
) -> None:
    if out_dir.startswith("/proc") and not Path("/proc/self").is_dir():
        pytest.skip("no /proc on this system")
    monkeypatch.chdir(tmp_path)
    shutil.copy(LOG, "two.csv")
    code, _, err = run("upsample", "two.csv", "--out-dir", out_dir, "-q")
    line = _error_line(err)
    assert code == 3 and "cannot create the output folder" in line and cause in line, err
    assert "--out-dir" in line


@pytest.mark.parametrize("address", ["foo", "http://x", "tcp://[::1", "tcp://head:99999", "tcp://head:"])
def test_a_malformed_scheduler_address_is_a_usage_error_naming_the_form(tmp_path: Path, address: str) -> None:
    out = tmp_path / "out"
    code, _, err = run("upsample", str(LOG), "--out-dir", str(out), "--scheduler", address, "-q")
    line = _error_line(err)
    assert code == 2 and f"--scheduler: {address!r} is not a Dask scheduler address" in line
    assert "tcp://HOST:PORT" in line and not out.exists()
    code, _, err = run("info", str(LOG), str(LOG), env={"MIRRORKIT_SCHEDULER": address})
    assert code == 2 and f"MIRRORKIT_SCHEDULER: {address!r}" in _error_line(err)


def test_well_formed_scheduler_addresses_pass() -> None:
    for address in (
        "tcp://head:8786",
        "tcp://10.0.0.2:8786",
        "tcp://[::1]:8786",
        "tls://head:8786",
        "head:8786",
    ):
        assert many.scheduler_address(address) == address


# ---------------------------------------------------------------------------------------------
# 12, 13: one log with -o is the single command


def test_mirrorkit_scheduler_does_not_make_one_log_a_batch(tmp_path: Path) -> None:
    out = tmp_path / "x.csv"
    code, _, err = run("upsample", str(LOG), "-o", str(out), "-q", env={"MIRRORKIT_SCHEDULER": "foo"})
    assert code == 0 and out.is_file(), err


@pytest.mark.parametrize(
    ("args", "named"),
    [
        (["upsample", str(LOG), "--format", "npz", "-o", "{tmp}/y.csv"], "--format"),
        (["upsample", str(LOG), "-o", "{tmp}/sk.csv", "--skip-existing"], "--skip-existing needs --out-dir"),
        (["upsample", str(LOG), "-o", "{tmp}/j.csv", "--jobs", "2"], "--jobs"),
        (["verify-limits", str(LOG), "--report", "{tmp}/r.json", "--joints"], "--joints-out"),
        (["render", str(LOG), "-o", "{tmp}/r.rrd", "--skip-existing"], "--skip-existing needs --out-dir"),
        (["info", str(LOG), "--skip-existing"], "--skip-existing needs --out-dir"),
    ],
    ids=["format", "skip-existing", "jobs", "joints", "render", "info"],
)
def test_batch_only_options_with_one_log_are_usage_errors(
    tmp_path: Path, args: list[str], named: str
) -> None:
    code, _, err = run(*(a.replace("{tmp}", str(tmp_path)) for a in args))
    assert code == 2 and named in _error_line(err), err
    assert list(tmp_path.iterdir()) == []  # before any work


# ---------------------------------------------------------------------------------------------
# 11: info --json of several logs


def test_info_json_of_several_logs_prints_the_summary_as_json(tmp_path: Path) -> None:
    logs = [str(LOG), str(FIXTURES / "hand_odom.mcap")]
    code, stdout, err = run("info", *logs, "--json")
    assert code == 0, err
    summary = json.loads(stdout)
    assert summary["schema"] == "mirrorkit.summary/1" and summary["exit_code"] == 0
    assert [r["log"] for r in summary["logs"]] == logs and all(r["rate_hz"] > 0 for r in summary["logs"])
    out = tmp_path / "out"
    code, stdout, _ = run("info", *logs, "--json", "--out-dir", str(out))
    assert code == 0 and json.loads(stdout)["logs"] == json.loads((out / "summary.json").read_text())["logs"]


# ---------------------------------------------------------------------------------------------
# 14: files named like logs that are none


def test_files_named_like_logs_that_are_none_are_named_not_dropped(tmp_path: Path) -> None:
    lab = tmp_path / "lab"
    lab.mkdir()
    shutil.copy(LOG, lab / "take.csv")
    (lab / "zero.csv").write_bytes(b"")
    (lab / "notes.csv").write_text("who,when\nme,monday\n")
    (lab / "gone.mcap").symlink_to(tmp_path / "nowhere.mcap")
    (lab / "README.txt").write_text("not a log, and not named like one\n")
    found = batch.find_logs([lab])
    assert found.logs == [(str(lab / "take.csv"), "take")]
    assert found.passed_over == [
        (str(lab / "gone.mcap"), "a broken symbolic link"),
        (str(lab / "notes.csv"), "not a known log format"),
        (str(lab / "zero.csv"), "file is empty"),
    ]
    out = tmp_path / "out"
    code, stdout, err = run("info", str(lab), "--out-dir", str(out))
    assert code == 0, err
    assert f"- `{lab / 'zero.csv'}`: file is empty" in stdout
    assert "Passed over 3 files named like a log" in (out / "summary.md").read_text()
    passed = json.loads((out / "summary.json").read_text())["passed_over"]
    assert passed == [{"file": f, "why": w} for f, w in found.passed_over]
    # A folder with nothing but such files says what it passed over.
    nolog = tmp_path / "nolog"
    nolog.mkdir()
    (nolog / "zero.csv").write_bytes(b"")
    code, _, err = run("upsample", str(nolog), "--out-dir", str(tmp_path / "x"))
    line = _error_line(err)
    assert code == 3 and "no log in this folder (passed over" in line and "zero.csv: file is empty" in line
    assert not (tmp_path / "x").exists()


def test_a_folder_that_cannot_be_listed_is_named(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    lab = tmp_path / "lab"
    (lab / "locked").mkdir(parents=True)
    shutil.copy(LOG, lab / "take.csv")
    # As chmod 0 does for a user (root lists every folder, so the refusal is played here).
    listing = Path.iterdir

    def iterdir(self: Path) -> Iterator[Path]:
        if self == lab / "locked":
            raise PermissionError(errno.EACCES, "Permission denied", str(self))
        return listing(self)

    monkeypatch.setattr(Path, "iterdir", iterdir)
    found = batch.find_logs([lab])
    assert [k for _, k in found.logs] == ["take"]
    assert found.passed_over == [(str(lab / "locked"), "cannot list the folder: Permission denied")]
    # The folder given itself: one line, exit 3.
    code, _, err = run("info", str(lab / "locked"))
    assert code == 3 and "cannot list the folder: Permission denied" in _error_line(err)
