"""``--skip-existing`` reuses a log's results only when they were made with the same options and
config values: the row keeps a digest of them (``batch.options_digest``), the same in every process."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import FIXTURES

MIRRORKIT = str(Path(sys.executable).parent / "mirrorkit")
LOGS = [str(FIXTURES / "hand_tracker.csv"), str(FIXTURES / "hand_odom.mcap")]


def _batch(out: Path, *options: str) -> tuple[int, str]:
    done = subprocess.run(
        [MIRRORKIT, "verify-limits", *LOGS, "--out-dir", str(out), "-j", "1", "--no-advice", *options],
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )
    return done.returncode, done.stderr


def _seconds(out: Path) -> dict[str, float]:
    return {p.name: json.loads(p.read_text())["seconds"] for p in sorted(out.glob("*.summary.json"))}


@pytest.mark.slow
def test_skip_existing_runs_a_log_again_when_its_options_changed(tmp_path: Path) -> None:
    demo = str(FIXTURES / "demo.toml")
    strict = tmp_path / "strict.toml"
    strict.write_text(
        Path(demo).read_text() + "\n[dynamics]\nfeedforward = false\n[checks]\ntracking_error_mm = 1e-6\n"
    )
    out = tmp_path / "out"
    code, err = _batch(out, "--config", demo)
    assert code == 0, err
    first = _seconds(out)
    rows = {p.name: json.loads(p.read_text()) for p in out.glob("*.summary.json")}
    assert all(len(r["options"]) == 16 for r in rows.values())
    # The same options in a new process: passed over, rows and timings as they were.
    code, err = _batch(out, "--config", demo, "--skip-existing")
    assert code == 0 and "(2 skipped: outputs there)" in err, err
    assert _seconds(out) == first
    # Another config value: both logs run again (and now fail), none is passed over.
    code, err = _batch(out, "--config", str(strict), "--skip-existing")
    assert code == 1 and "skipped" not in err, err
    assert all(
        r["verdict"] == "failed" for r in map(json.loads, map(Path.read_text, out.glob("*.summary.json")))
    )
    # An option on the command line counts too.
    code, err = _batch(out, "--config", str(strict), "--skip-existing", "--scale", "0.5")
    assert "skipped" not in err, err
    code, err = _batch(out, "--config", str(strict), "--skip-existing", "--scale", "0.5")
    assert "(2 skipped: outputs there)" in err, err


def test_a_summary_placed_by_another_batch_meanwhile_is_not_replaced(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Two batches racing for one --out-dir: the one that finishes second does not replace the
    other's summary without --force (the check before the work cannot see the race)."""
    from click.testing import CliRunner

    from mirrorkit import batch
    from mirrorkit.cli.main import cli

    out = tmp_path / "out"
    out.mkdir()
    real = batch.run_batch

    def meanwhile(*args: object, **kwargs: object) -> list[batch.Row]:
        rows = real(*args, **kwargs)  # type: ignore[arg-type]
        (out / "summary.csv").write_text("the other batch's\n")
        return rows

    monkeypatch.setattr(batch, "run_batch", meanwhile)
    result = CliRunner().invoke(cli, ["upsample", *LOGS, "--out-dir", str(out), "-q", "-j", "1"])
    assert result.exit_code == 3
    assert "summary.csv: output exists" in result.stderr
    assert (out / "summary.csv").read_text() == "the other batch's\n"
    assert not (out / "summary.md").exists()  # all together or none
    assert (out / "hand_tracker.csv").is_file()  # the logs' own outputs are there


def test_a_row_that_cannot_be_written_is_that_logs_error_and_the_batch_goes_on(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from click.testing import CliRunner

    from mirrorkit.cli.main import cli
    from mirrorkit.core.errors import OutputError
    from mirrorkit.io import outputs

    real = outputs.write_text

    def full_disk(path: str | Path, text: str, *, force: bool = False) -> None:
        if str(path).endswith("hand_tracker.summary.json"):
            raise OutputError("No space left on device (ENOSPC)", path=path, hint="free some space")
        real(path, text, force=force)

    monkeypatch.setattr(outputs, "write_text", full_disk)
    out = tmp_path / "out"
    result = CliRunner().invoke(cli, ["upsample", *LOGS, "--out-dir", str(out), "-q", "-j", "1"])
    assert result.exit_code == 3, result.stderr
    summary = (out / "summary.csv").read_text()
    assert "hand_tracker.summary.json: No space left on device (ENOSPC); free some space" in summary
    assert (out / "hand_odom.summary.json").is_file()  # the other log went on
