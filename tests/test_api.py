"""The public API (docs/api.md): every example of the page runs, in order, in a fresh interpreter,
from a folder laid out as the project's root; the names under ``__all__`` exist and load lazily;
``python -m mirrorkit`` is the command line."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import FIXTURES, ROOT

import mirrorkit

API_DOC = ROOT / "docs" / "api.md"


def _examples() -> list[str]:
    return re.findall(r"```python\n(.*?)```", API_DOC.read_text(encoding="utf-8"), flags=re.S)


def _environment() -> dict[str, str]:
    return {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}


@pytest.mark.slow
def test_every_example_of_docs_api_runs_and_writes_what_it_says(tmp_path: Path) -> None:
    (tmp_path / "fixtures").symlink_to(FIXTURES, target_is_directory=True)
    blocks = _examples()
    assert len(blocks) >= 6
    # The examples run as one script; at the end the main job's verdict and files are checked.
    script = "\n".join(blocks) + (
        "\nimport json\nprint('RESULT', json.dumps({'passed': result.passed, "
        "'failing': [c.id for c in failing.failed]}))\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", script],
        cwd=tmp_path,
        env=_environment(),
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    line = [x for x in done.stdout.splitlines() if x.startswith("RESULT ")][-1]
    outcome = json.loads(line[len("RESULT ") :])
    assert outcome["passed"] is True
    assert "ik_residual" in outcome["failing"]  # the defaults' full reach fails (README)
    html = (tmp_path / "r.html").read_text(encoding="utf-8")
    assert html.lstrip().lower().startswith("<!doctype html") and "<svg" in html
    assert (tmp_path / "demo.rrd").stat().st_size > 1_000_000
    assert "'--scale'" in done.stdout  # a passing suggestion of the advice was printed
    assert "scale must be" in done.stdout  # the ConfigError's one line


def test_the_recording_of_the_api_reads_back_with_reruns_reader(tmp_path: Path) -> None:
    rr = pytest.importorskip("rerun")
    config = mirrorkit.load_config(FIXTURES / "demo.toml")
    result = mirrorkit.verify(FIXTURES / "hand_nexus.csv", config, mirrorkit.Selection(subject="Hand"))
    out = tmp_path / "x.rrd"
    info = mirrorkit.render(result, out)
    assert info.entities > 10 and out.stat().st_size == info.size_bytes
    reader = rr.chunk.RrdReader(out)
    assert len(reader.recordings()) == 1
    entities = {chunk.entity_path for chunk in reader.stream().to_chunks()}
    assert len(entities - {"/__properties"}) == info.entities and "/arm/joints/panda_joint1" in entities


def test_files_are_not_replaced_without_force(tmp_path: Path) -> None:
    config = mirrorkit.load_config(FIXTURES / "demo.toml")
    result = mirrorkit.verify(FIXTURES / "hand_nexus.csv", config, mirrorkit.Selection(subject="Hand"))
    target = tmp_path / "r.json"
    target.write_text("mine")
    with pytest.raises(mirrorkit.MirrorkitError) as caught:
        result.write_json(target)
    assert "exists" in caught.value.one_line() and target.read_text() == "mine"
    result.write_json(target, force=True)
    assert json.loads(target.read_text())["passed"] is True
    assert result.to_json()["schema"] == "mirrorkit.report/1"
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]


def test_load_config_puts_each_keyword_in_its_table_and_refuses_unknown_ones() -> None:
    config = mirrorkit.load_config(None, scale=0.3, omega_max_rad_s=0.5, tau_max=50.0)
    assert config.calibration.scale == 0.3
    assert config.upsample.omega_max_rad_s == 0.5
    assert config.limit_overrides["tau_max"] == 50.0
    with pytest.raises(TypeError, match="unknown config key 'scael'"):
        mirrorkit.load_config(None, scael=0.3)
    with pytest.raises(mirrorkit.ConfigError):
        mirrorkit.load_config(None, scale=-1.0)


def test_every_public_name_exists_and_none_shadows_another() -> None:
    for name in mirrorkit.__all__:
        assert getattr(mirrorkit, name) is not None, name
    # A stage module named like a public function would replace it on the package when imported.
    import importlib

    for module in (
        "mirrorkit.pipeline",
        "mirrorkit.reporting.recording",
        "mirrorkit.upsampling.upsampler",
        "mirrorkit.batch.runner",
    ):
        importlib.import_module(module)
    for name in ("inspect", "upsample", "verify", "render", "load_config"):
        assert callable(getattr(mirrorkit, name)) and not isinstance(
            getattr(mirrorkit, name), type(mirrorkit)
        )


def test_import_mirrorkit_loads_no_heavy_package() -> None:
    heavy = "('numpy', 'numba', 'pinocchio', 'rerun')"
    code = f"import sys, mirrorkit; print(sorted(m for m in {heavy} if m in sys.modules))"
    done = subprocess.run(
        [sys.executable, "-c", code], env=_environment(), capture_output=True, text=True, timeout=60
    )
    assert done.stdout.strip() == "[]", done.stderr


def test_python_dash_m_mirrorkit_is_the_command_line(tmp_path: Path) -> None:
    version = subprocess.run(
        [sys.executable, "-m", "mirrorkit", "--version"],
        cwd=tmp_path,
        env=_environment(),
        capture_output=True,
        text=True,
    )
    assert version.returncode == 0 and version.stdout.strip() == f"mirrorkit, version {mirrorkit.__version__}"
    info = subprocess.run(
        [
            sys.executable,
            "-m",
            "mirrorkit",
            "info",
            str(FIXTURES / "hand_nexus.csv"),
            "--subject",
            "Hand",
            "--json",
        ],
        cwd=tmp_path,
        env=_environment(),
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert info.returncode == 0, info.stderr
    assert json.loads(info.stdout)["selected"] == "Hand:Hand"


def test_debug_works_anywhere_on_the_line(tmp_path: Path) -> None:
    bad = tmp_path / "bad.csv"
    bad.write_text("x")
    for args in (["--debug", "info", str(bad)], ["info", str(bad), "--debug"]):
        done = subprocess.run(
            [sys.executable, "-m", "mirrorkit", *args],
            env=_environment(),
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert done.returncode == 3, done.stderr
        assert "Traceback (most recent call last)" in done.stderr, args
        assert done.stderr.rstrip().splitlines()[-1].startswith("mirrorkit: error: ")
    from mirrorkit.cli.main import debug_first

    assert debug_first(["info", "x", "--", "--debug"]) == ["info", "x", "--", "--debug"]
    assert debug_first(["info", "--debug", "x"]) == ["--debug", "info", "x"]


@pytest.mark.parametrize("flag", [["--report", "-"], ["--json"]])
def test_the_report_goes_to_stdout_with_report_dash_or_json(tmp_path: Path, flag: list[str]) -> None:
    args = [str(FIXTURES / "hand_nexus.csv"), "--subject", "Hand", "--config", str(FIXTURES / "demo.toml")]
    done = subprocess.run(
        [sys.executable, "-m", "mirrorkit", "verify-limits", *args, *flag, "--no-advice"],
        cwd=tmp_path,
        env=_environment(),
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr
    report = json.loads(done.stdout)
    assert report["schema"] == "mirrorkit.report/1" and report["passed"] is True
    assert list(tmp_path.iterdir()) == []  # no file named "-"
    assert done.stderr.startswith("verify-limits: PASSED")
    batch = subprocess.run(
        [
            sys.executable,
            "-m",
            "mirrorkit",
            "verify-limits",
            *args,
            str(FIXTURES / "hand_tracker.csv"),
            *flag,
        ],
        cwd=tmp_path,
        env=_environment(),
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert batch.returncode == 2 and "name one file" in batch.stderr, batch.stderr
