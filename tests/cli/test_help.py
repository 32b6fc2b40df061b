"""The help of the commands (issue 20): named groups under an example; ``--help`` the common options
(fewer than 25), ``--help-all`` every one; the options left to ``--help-all`` work as ever."""

from __future__ import annotations

import json
import re

import click
import pytest
from click.testing import CliRunner
from conftest import FIXTURES

from mirrorkit.cli.main import cli
from mirrorkit.cli.options import ADVANCED, MOVED

COMMANDS = ("verify-limits", "render", "upsample", "info")
#: Hidden by design, from --help-all too: the options that moved to --set, and --joints.
DEPRECATED = {*MOVED, "--joints"}


def run(*args: str) -> tuple[int, str, str]:
    result = CliRunner().invoke(cli, list(args))
    return result.exit_code, result.stdout, result.stderr


def _options_in_help(text: str) -> list[str]:
    """The long options a help screen lists, as a user counts them: the lines that start with an
    option (two spaces, a dash; a wrapped line of help is indented further)."""
    names = []
    for line in text.splitlines():
        if re.match(r"  -", line):
            words = line.strip().replace(",", " ").split()
            names.append(next(w for w in words if w.startswith("--")).split("/")[0])
    return names


def _groups(text: str) -> set[str]:
    return {line for line in text.splitlines() if line.endswith(":") and not line.startswith(" ")}


def _options(command: str) -> dict[str, click.Option]:
    """The command's options but the deprecated ones, by their first long spelling."""
    params = cli.commands[command].params  # type: ignore[attr-defined]
    return {
        next(o for o in p.opts if o.startswith("--")): p
        for p in params
        if isinstance(p, click.Option) and not set(p.opts) & DEPRECATED
    }


def _every_option(command: str) -> set[str]:
    """What --help-all lists: the command's options but the deprecated ones (and --help)."""
    return {*_options(command), "--help"}


@pytest.mark.parametrize("command", COMMANDS)
def test_help_shows_named_groups_an_example_and_not_the_moved_options(command: str) -> None:
    code, out, _ = run(command, "--help")
    assert code == 0
    assert "Example:" in out.split("Input selection:")[0]  # at the top, before the options
    assert f"mirrorkit {command} " in out.split("Input selection:")[0]
    assert out.count("Batch (several logs") == 1  # declared once in cli/many.py, shown once
    expected = {"Input selection:", "Outputs:", "Batch (several logs, a folder, --out-dir):"}
    if command != "info":
        expected |= {"Config:"}
    if command in ("verify-limits", "render"):
        expected |= {"Robot:", "Retargeting:"}
    assert expected <= _groups(out), _groups(out)
    assert "Limits:" not in _groups(out)  # each of its options is left to --help-all
    listed = _options_in_help(out)
    assert not set(listed) & DEPRECATED
    assert len(listed) == len(set(listed))


@pytest.mark.parametrize("command", COMMANDS)
def test_help_lists_fewer_than_25_options_and_names_help_all(command: str) -> None:
    """36 lines of options before in verify-limits' --help (render 29, upsample 22, info 13); 24 now
    (20, 15, 10), -h/--help and --help-all among them. The last line counts the others."""
    code, out, _ = run(command, "--help")
    assert code == 0
    listed = _options_in_help(out)
    assert len(listed) < 25, listed
    assert "--help-all" in listed and "--help" in listed
    hidden = _every_option(command) - set(listed)
    assert hidden and all(_options(command)[option].name in ADVANCED for option in hidden), hidden
    last = out.strip().splitlines()[-1]
    assert last.startswith(f"{len(hidden)} more options (--")
    assert last.endswith(f": mirrorkit {command} --help-all")


@pytest.mark.parametrize("command", COMMANDS)
def test_help_all_lists_every_option_but_the_deprecated_ones(command: str) -> None:
    code, out, _ = run(command, "--help-all")
    assert code == 0
    listed = _options_in_help(out)
    assert len(listed) == len(set(listed))
    assert set(listed) == _every_option(command)
    assert "more options" not in out
    if command != "info":
        assert "Limits:" in _groups(out)
    # It leaves the command as it was: --help is the short one again.
    assert len(_options_in_help(run(command, "--help")[1])) < len(listed)


def test_help_of_an_option_shows_the_default_of_its_dataclass() -> None:
    from mirrorkit.config import KEYS, default
    from mirrorkit.motion.retarget import Calibration
    from mirrorkit.upsampling.params import UpsampleParams

    _, out, _ = run("verify-limits", "--help-all")
    flat = " ".join(out.split())
    assert f"(default {UpsampleParams().omega_max_rad_s:g}; [upsample] omega_max_rad_s)" in flat
    assert f"(default {Calibration().time_scale:g}; [retarget] time_scale)" in flat
    assert default("upsample", "max_gap_s") == UpsampleParams().max_gap_s
    assert "[rad/s]" in flat and KEYS["upsample"]["omega_max_rad_s"].unit == "rad/s"
    # --report - still says that it prints the JSON report on stdout, as --json does.
    assert "(- : stdout; also --json)" in " ".join(run("verify-limits", "--help")[1].split())


def test_an_option_left_to_help_all_still_works() -> None:
    code, out, err = run(
        "verify-limits", str(FIXTURES / "hand_nexus.csv"), "--subject", "Hand", "--max-duration", "1",
        "--no-advice", "-q", "--json",
    )  # fmt: skip
    assert code in (0, 1), err
    assert err == ""  # no deprecation line
    report = json.loads(out)
    assert report["config"]["upsample"]["max_duration_s"] == 1
