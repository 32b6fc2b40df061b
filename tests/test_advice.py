"""Advice on failure: the suggested command lines pass when run again; the search says why
nothing passes where nothing does; --no-advice skips it."""

from __future__ import annotations

import json
import shlex
import sys
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest
from click.testing import CliRunner
from conftest import FIXTURES, ROOT, realdata

sys.path.insert(0, str(ROOT / "fixtures"))
import writers_vicon

from mirrorkit.advice import _sig2, with_options
from mirrorkit.cli.main import cli
from mirrorkit.io.outputs import write_trajectory
from mirrorkit.robot.model import load_robot

PYOMECA_MARKERS = "Daphnee:STYLr,Daphnee:INDEX,Daphnee:LATH"


def _verify(*args: str) -> tuple[int, str]:
    result = CliRunner().invoke(cli, ["verify-limits", *args])
    return result.exit_code, result.stderr


def _rerun(command: str) -> tuple[int, str]:
    tokens = shlex.split(command)
    assert tokens[:2] == ["mirrorkit", "verify-limits"]
    return _verify(*tokens[2:])


def test_with_options_replaces_a_given_value_and_appends_the_rest() -> None:
    argv = ["mirrorkit", "verify-limits", "log.csv", "--scale", "0.5", "--mirror", "--subject", "Hand"]
    assert with_options(argv, ["--scale", "0.3"]) == [
        *argv[:3],
        "--mirror",
        "--subject",
        "Hand",
        "--scale",
        "0.3",
    ]
    assert with_options(argv, ["--place", "auto"]) == [*argv, "--place", "auto"]
    assert _sig2(0.3162, "down") == 0.31 and _sig2(0.3162, "up") == 0.32 and _sig2(3.0, "up") == 3.0


def _assert_suggestions_pass(report: dict, err: str) -> list[dict]:
    advice = report["advice"]
    passing = [s for s in advice["suggestions"] if s["passed"]]
    assert passing, advice
    assert f"advice: {len(passing)} of {len(advice['suggestions'])} searched settings pass" in err
    for s in passing:
        assert s["command"] in err
        assert "--report" not in s["command"] and "--markdown" not in s["command"]
        assert s["options"] and s["command"].endswith(" ".join(shlex.quote(o) for o in s["options"]))
        code, rerun_err = _rerun(s["command"])
        assert code == 0, (s["command"], rerun_err)
    for s in advice["suggestions"]:
        if not s["passed"]:
            assert s["command"] is None and s["message"]
    assert advice["previews"] > 0 and advice["full_runs"] >= len(passing)
    return passing


def test_advice_on_a_failing_fixture_suggests_commands_that_pass(tmp_path: Path) -> None:
    """The VICON Tracker fixture at its whole reach: a smaller scale and --place auto pass."""
    log = str(FIXTURES / "hand_tracker.csv")
    config = str(FIXTURES / "demo.toml")
    code, err = _verify(
        log,
        "--config",
        config,
        "--scale",
        "1",
        "--report",
        str(tmp_path / "r.json"),
        "--markdown",
        str(tmp_path / "r.md"),
    )
    assert code == 1
    report = json.loads((tmp_path / "r.json").read_text())
    assert not report["passed"]
    passing = _assert_suggestions_pass(report, err)
    assert {s["option"] for s in passing} >= {"--scale", "--place"}
    placed = next(s for s in passing if s["option"] == "--place")
    assert placed["config"][0] == "[retarget]" and placed["config"][1].startswith("q_base_tracker = [")
    # The peak speed the advice names is the one the report gives for the input.
    slower = next(s for s in report["advice"]["suggestions"] if s["option"] == "--time-scale")
    assert f"the input's peak speed {report['summary']['input_max_v_m_s']:.2f} m/s" in slower["message"]
    markdown = (tmp_path / "r.md").read_text()
    assert "## Advice" in markdown
    for s in passing:
        assert s["command"] in markdown


def test_advice_on_the_pyomeca_capture_with_default_options_passes(tmp_path: Path) -> None:
    log = str(realdata("pyomeca_markers.csv"))
    code, err = _verify(log, "--markers", PYOMECA_MARKERS, "--report", str(tmp_path / "r.json"))
    assert code == 1
    _assert_suggestions_pass(json.loads((tmp_path / "r.json").read_text()), err)


def test_no_advice_skips_the_search(tmp_path: Path) -> None:
    code, err = _verify(
        str(FIXTURES / "hand_nexus.csv"),
        "--subject",
        "Hand",
        "--no-advice",
        "--report",
        str(tmp_path / "r.json"),
    )
    assert code == 1 and "advice:" not in err
    assert "advice" not in json.loads((tmp_path / "r.json").read_text())


def _reach_along_x(path: Path, length_m: float, n: int) -> Path:
    """A 1 kHz command of n samples from the Panda's home pose ``length_m`` along x (smoothstep)."""
    p0, q0 = load_robot("panda").home_pose()
    s = np.linspace(0.0, 1.0, n)
    p = p0 + np.column_stack([length_m * s * s * (3 - 2 * s), 0 * s, 0 * s])
    v = np.vstack([np.zeros((1, 3)), np.diff(p, axis=0) / 1e-3])
    t_ns = np.arange(n, dtype=np.int64) * 1_000_000
    write_trajectory(path, SimpleNamespace(t_ns=t_ns, p=p, q=np.tile(q0, (n, 1)), v=v, w=0 * v), {})
    return path


def test_where_nothing_in_range_passes_the_advice_says_why(tmp_path: Path) -> None:
    """A command 100 m beyond the home pose: out of reach even at a hundredth of the scale."""
    path = _reach_along_x(tmp_path / "far.csv", 100.0, 2000)
    code, err = _verify(str(path), "--report", str(tmp_path / "r.json"))
    assert code == 1
    advice = json.loads((tmp_path / "r.json").read_text())["advice"]
    by_option = {s["option"]: s for s in advice["suggestions"]}
    assert not any(s["passed"] for s in advice["suggestions"])
    scale = by_option["--scale"]["message"]
    assert scale.startswith("nothing passes at any scale down to 0.01: the hand's motion spans 100.00 m (1 m")
    assert "ik_residual" in scale
    assert by_option["--rotation-scale"]["message"].startswith("the hand turns only")
    assert "already up-sampled" in by_option["--time-scale"]["message"]
    assert "still fails" in by_option["--place"]["message"]
    assert by_option["combined"]["message"].startswith(
        "nothing passes even with all of them at once (scale 0.01)"
    )
    assert "advice: 0 of 5 searched settings pass" in err
    # The search is deterministic: the same run gives the same report, advice included.
    _verify(str(path), "--report", str(tmp_path / "again.json"))
    assert (tmp_path / "again.json").read_text() == (tmp_path / "r.json").read_text()


def _make_variable(name: str) -> str:
    for line in (ROOT / "Makefile").read_text().splitlines():
        if line.startswith(f"{name} :="):
            return line.split(":=", 1)[1].strip()
    raise AssertionError(f"{name} not in the Makefile")


def test_the_demo_advises_what_the_makefile_runs(tmp_path: Path) -> None:
    """`make demo` runs the failing command, then the one it advises: they must stay in step."""
    log, select, config = (_make_variable(n) for n in ("DEMO_LOG", "DEMO_SELECT", "DEMO_CONFIG"))
    args = [str(ROOT / log), *shlex.split(select), "--config", str(ROOT / config)]
    code, err = _verify(
        *args, *shlex.split(_make_variable("DEMO_TOO_MUCH")), "--report", str(tmp_path / "r.json")
    )
    assert code == 1
    advised = shlex.split(_make_variable("DEMO_ADVISED"))
    suggestions = json.loads((tmp_path / "r.json").read_text())["advice"]["suggestions"]
    assert advised in [s["options"] for s in suggestions if s["passed"]], err
    code, err = _verify(*args, *advised)
    assert code == 0, err


def test_the_up_axis_is_suggested_from_the_reader_or_the_positions() -> None:
    from mirrorkit import pipeline
    from mirrorkit.advice import _suggested_up
    from mirrorkit.config import CheckParams, RobotSpec, VerifyConfig
    from mirrorkit.core.stream import Selection
    from mirrorkit.motion.ik import IKParams
    from mirrorkit.motion.retarget import Calibration
    from mirrorkit.robot.dynamics import ImpedanceParams
    from mirrorkit.upsampling.params import UpsampleParams

    def config(up: str) -> VerifyConfig:
        return VerifyConfig(
            UpsampleParams(),
            Calibration(up=up),
            RobotSpec(),
            {},
            IKParams(),
            ImpedanceParams(),
            CheckParams(),
        )

    motive = pipeline.inspect(FIXTURES / "hand_motive.csv", Selection(subject="Hand"))
    assert any(f.code == "y_up" for f in motive.findings)
    assert _suggested_up(motive, config("z")) == "y"
    assert _suggested_up(motive, config("y")) is None
    vicon = pipeline.inspect(FIXTURES / "hand_nexus.csv", Selection(subject="Hand"))
    assert _suggested_up(vicon, config("z")) is None


def test_a_y_up_log_is_advised_read_y_up(tmp_path: Path) -> None:
    """The Motive fixture (Y-up, read Z-up by default): --up y alone fails, so every other setting
    is searched read y-up, and its command, which carries --up y, passes."""
    code, err = _verify(
        str(FIXTURES / "hand_motive.csv"), "--subject", "Hand", "--report", str(tmp_path / "r.json")
    )
    assert code == 1
    advice = json.loads((tmp_path / "r.json").read_text())["advice"]["suggestions"]
    assert advice[0]["option"] == "--up" and not advice[0]["passed"]
    passing = _assert_suggestions_pass(json.loads((tmp_path / "r.json").read_text()), err)
    assert passing
    for s in passing:
        tokens = shlex.split(s["command"])
        assert tokens[tokens.index("--up") + 1] == "y"


def test_a_log_that_does_not_cover_its_duration_gets_no_search(tmp_path: Path) -> None:
    n = 300
    t = np.arange(n) / 100.0
    p = np.column_stack([0.3 + 0.02 * np.sin(t), np.zeros(n), np.full(n, 1.0)])
    q = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
    valid = np.zeros(n, dtype=bool)
    valid[:20] = valid[-5:] = True  # the tracker lost the hand for 2.75 of its 3 s
    log = writers_vicon.write_tracker_csv(tmp_path / "lost.csv", None, p, q, valid, rate_hz=100)
    code, err = _verify(str(log), "--report", str(tmp_path / "r.json"))
    assert code == 1
    report = json.loads((tmp_path / "r.json").read_text())
    assert not next(c for c in report["checks"] if c["id"] == "input_coverage")["passed"]
    advice = report["advice"]
    assert advice["previews"] == 0 and advice["full_runs"] == 0
    (only,) = advice["suggestions"]
    assert only["option"] == "input_coverage" and not only["passed"]
    assert only["message"].startswith(
        "nothing searched: input_coverage fails (the 25 accepted of 300 samples"
    )
    assert "advice: nothing searched: input_coverage fails" in err


def test_a_near_singular_home_is_advised_the_well_conditioned_one(tmp_path: Path) -> None:
    """Your own URDF and a stretched-out home (the neutral configuration clipped into the limits):
    every sample near the singularity, no scale, rotation, slow-down or placement helps; the
    advice tries the best conditioned home and prints the --home that passes."""
    urdf = tmp_path / "my_arm.urdf"
    urdf.write_text(load_robot("panda").urdf_path.read_text())
    stretched = "0,0,0,-0.0698,0,0,0"
    args = (str(FIXTURES / "hand_nexus.csv"), "--subject", "Hand", "--config", str(FIXTURES / "demo.toml"))
    args += ("--robot", str(urdf), "--set", "robot.ee_frame=panda_hand_tcp")
    code, err = _verify(*args, "--home", stretched, "--report", str(tmp_path / "r.json"))
    assert code == 1
    report = json.loads((tmp_path / "r.json").read_text())
    assert report["robot"]["home_from"] == "the joint values given"
    passing = _assert_suggestions_pass(report, err)
    home = next(s for s in passing if s["option"] == "--home")
    assert home["options"][0] == "--home" and home["options"][1] != stretched
    assert "--home " + stretched not in home["command"]  # the given home is replaced, not repeated
    # Without --home the same URDF is given that home in the first place, and passes.
    code, err = _verify(*args, "--report", str(tmp_path / "own.json"))
    assert code == 0, err
    own = json.loads((tmp_path / "own.json").read_text())["robot"]
    assert own["home_from"].startswith("chosen") and "to keep it: --home " in err


def test_the_markdown_offers_config_lines_only_for_a_placement_that_passes() -> None:
    from mirrorkit.reporting.report import advice_markdown

    lines = ["[retarget]", "q_base_tracker = [0.0, 0.0, 0.9, 0.4]", "anchor_offset_m = [0.1, 0.1, 0.0]"]
    fails = {
        "option": "--place",
        "passed": False,
        "options": [],
        "command": None,
        "message": "--place auto (the tracker turned 165 deg) still fails: singularity 2.1e+04",
        "config": lines,
    }
    advice = {"suggestions": [fails], "previews": 5, "full_runs": 1, "preview_rate_hz": 100}
    text = "\n".join(advice_markdown(advice))
    assert "still fails" in text and "```toml" not in text and lines[1] not in text
    passes = {
        **fails,
        "passed": True,
        "options": ["--place", "auto"],
        "command": "mirrorkit verify-limits x.csv",
    }
    text = "\n".join(advice_markdown({**advice, "suggestions": [passes]}))
    assert "```toml" in text and lines[1] in text


def test_a_room_sized_motion_is_advised_a_scale_below_a_tenth(tmp_path: Path) -> None:
    """A command 6 m long (a mobile robot's or a room's capture): a tenth of it is still beyond
    the arm's reach; the scale search goes on below 0.1 to one that passes, and it does."""
    path = _reach_along_x(tmp_path / "room.csv", 6.0, 4000)
    code, _ = _verify(str(path), "--scale", "0.1", "--report", str(tmp_path / "r.json"))
    assert code == 1
    advice = json.loads((tmp_path / "r.json").read_text())["advice"]
    scale = next(s for s in advice["suggestions"] if s["option"] == "--scale")
    assert scale["passed"], scale["message"]
    value = float(scale["options"][1])
    assert 0.01 <= value < 0.1
    code, rerun_err = _rerun(scale["command"])
    assert code == 0, rerun_err


def _there_and_back(t: np.ndarray, at_s: float, half_s: float) -> np.ndarray:
    """0 → 1 → 0 (smoothstep up and down), from ``at_s``, ``half_s`` each way."""
    s = np.clip((t - at_s) / half_s, 0.0, 2.0)
    return np.where(s <= 1.0, s * s * (3 - 2 * s), (2 - s) ** 2 * (3 - 2 * (2 - s)))


def _excursion_log(
    path: Path,
    seconds: float = 60.0,
    at_s: float = 30.0,
    reach_m: float = 0.7,
    turn_at_s: float | None = None,
) -> Path:
    """A 100 Hz VICON Tracker log: the hand moves a few centimetres about its start, except once,
    from ``at_s``, when it reaches ``reach_m`` along x and back in 4 s (beyond the arm's reach
    at scale 1): the log fails in that stretch only. With ``turn_at_s``, the hand also turns
    150 deg about x and back in 6 s from then (which passes at scale 1)."""
    n = int(seconds * 100)
    t = np.arange(n) / 100.0
    p = np.column_stack([0.3 + 0.02 * np.sin(0.5 * t), 0.02 * np.sin(0.3 * t), np.full(n, 1.0)])
    p[:, 0] += reach_m * _there_and_back(t, at_s, 2.0)
    q = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
    if turn_at_s is not None:
        half = np.radians(150.0) / 2 * _there_and_back(t, turn_at_s, 3.0)
        q = np.column_stack([np.cos(half), np.sin(half), 0 * half, 0 * half])
    return writers_vicon.write_tracker_csv(path, None, p, q, np.ones(n, dtype=bool), rate_hz=100)


def _default_config(**calibration: object) -> object:
    from mirrorkit.config import CheckParams, RobotSpec, VerifyConfig
    from mirrorkit.motion.ik import IKParams
    from mirrorkit.motion.retarget import Calibration
    from mirrorkit.robot.dynamics import ImpedanceParams
    from mirrorkit.upsampling.params import UpsampleParams

    return VerifyConfig(
        UpsampleParams(),
        Calibration(**calibration),  # type: ignore[arg-type]
        RobotSpec(),
        {},
        IKParams(),
        ImpedanceParams(),
        CheckParams(),
    )


@pytest.mark.slow
def test_a_run_judged_pass_or_fail_stops_at_its_first_failure_with_the_whole_runs_verdict(
    tmp_path: Path,
) -> None:
    """stop_at_failure: the same verdict as the whole run, each check it finds failing failing
    first where the whole run's does, and it stops long before the end; a passing run is not
    changed by it (the same checks, not stopped)."""
    from mirrorkit import pipeline
    from mirrorkit.core.stream import Selection

    log = _excursion_log(tmp_path / "once.csv", seconds=90.0, at_s=20.0)
    inspection = pipeline.inspect(log, Selection())
    robot = load_robot("panda")
    config = _default_config()
    whole = pipeline.verify_inspection_streamed(inspection, robot, config)
    stopped = pipeline.verify_inspection_streamed(inspection, robot, config, stop_at_failure=True)
    assert not whole.passed and whole.stopped_ns is None
    assert not stopped.passed and stopped.stopped_ns is not None
    failing = {c.id: c for c in whole.checks if not c.passed}
    found = [c for c in stopped.checks if not c.passed]
    assert found and {c.id for c in found} <= set(failing)
    for c in found:
        assert c.first_violation_t_ns == failing[c.id].first_violation_t_ns
        assert c.first_violation_t_ns is not None and c.first_violation_t_ns <= stopped.stopped_ns
    assert whole.command.t_end_ns is not None and whole.command.t0_ns is not None
    # It stopped within a piece or two of the first failure, some 20 s into 90.
    assert (stopped.stopped_ns - whole.command.t0_ns) * 1e-9 < 45.0
    assert stopped.command.samples < whole.command.samples / 2
    # The checks it skipped: a check judged pass or fail need not be judged (the preview's).
    rate_bound = ("tracking_error", "torque_rate")
    unjudged = pipeline.verify_inspection_streamed(
        inspection, robot, config, stop_at_failure=True, not_judged=[c.id for c in whole.checks]
    )
    assert unjudged.stopped_ns is None and unjudged.checks == whole.checks
    small = _default_config(scale=0.3)
    passing = pipeline.verify_inspection_streamed(inspection, robot, small)
    assert passing.passed, [c for c in passing.checks if not c.passed]
    again = pipeline.verify_inspection_streamed(
        inspection, robot, small, stop_at_failure=True, not_judged=rate_bound
    )
    assert again.stopped_ns is None and again.checks == passing.checks


def test_a_stretch_run_alone_after_its_run_up_fails_as_the_whole_run_does_there(tmp_path: Path) -> None:
    """verify_stretches at full rate: the stretch around the excursion fails the checks the whole
    run fails, a quiet stretch passes, and at a scale where the whole run passes, it passes."""
    from mirrorkit import pipeline
    from mirrorkit.core.stream import Selection

    log = _excursion_log(tmp_path / "once.csv")
    inspection = pipeline.inspect(log, Selection())
    robot = load_robot("panda")
    t0 = int(inspection.stream.t_ns[0])
    s = 1_000_000_000
    bad = pipeline.Stretch(t0 + 26 * s, t0 + 29 * s, t0 + 36 * s)
    quiet = pipeline.Stretch(t0 + 5 * s, t0 + 8 * s, t0 + 20 * s)
    config = _default_config()
    whole = pipeline.verify_inspection_streamed(inspection, robot, config)
    failing = {c.id for c in whole.checks if not c.passed}
    assert {"ik_residual", "singularity"} <= failing
    alone = pipeline.verify_stretches(inspection, robot, config, [quiet, bad])
    assert not alone.passed and alone.stopped_ns is not None
    found = {c.id for c in alone.checks if not c.passed}
    assert found and found <= failing
    # The quiet stretch alone passes, as the whole run does there, judged from its judged_ns to
    # its end_ns: not the up-sampler's stop after its last target, which the whole run does not
    # make there (the stretch is up-sampled with the targets a second past its end).
    alone_quiet = pipeline.verify_stretches(inspection, robot, config, [quiet])
    assert alone_quiet.passed
    assert quiet.judged_ns <= alone_quiet.command.t0_ns < alone_quiet.command.t_end_ns <= quiet.end_ns
    assert alone_quiet.command.t_end_ns > quiet.end_ns - 20_000_000
    small = _default_config(scale=0.3)
    assert pipeline.verify_inspection_streamed(inspection, robot, small).passed
    assert pipeline.verify_stretches(inspection, robot, small, [quiet, bad]).passed
    # Without the simulated arm (the previews'): the same checks but the tracking.
    unsimulated = pipeline.verify_stretches(inspection, robot, config, [quiet, bad], simulated=False)
    assert [c for c in alone.checks if c.id != "tracking_error"] == list(unsimulated.checks)


def test_without_the_simulated_arm_the_checks_are_the_same_but_the_tracking(tmp_path: Path) -> None:
    """A streamed run with ``simulated=False`` (the advice's previews) gives every check of the
    simulated run, the same bits, but ``tracking_error``; the verdict refuses a mixed feed."""
    from mirrorkit import pipeline
    from mirrorkit.core.stream import Selection
    from mirrorkit.verification.verdict import Verdict

    inspection = pipeline.inspect(_excursion_log(tmp_path / "once.csv", seconds=40.0, at_s=20.0), Selection())
    robot = load_robot("panda")
    for config in (_default_config(scale=0.3), _default_config()):
        whole = pipeline.verify_inspection_streamed(inspection, robot, config)
        bare = pipeline.verify_inspection_streamed(inspection, robot, config, simulated=False)
        assert "tracking_error" in {c.id for c in whole.checks}
        assert "tracking_error" not in {c.id for c in bare.checks}
        kept = [c for c in whole.checks if c.id != "tracking_error"]
        if whole.passed:
            assert kept == list(bare.checks)
        else:  # the failing intervals' causes may name the motion's torques instead of the arm's
            assert [(c.id, c.passed, c.value, c.t_ns) for c in kept] == [
                (c.id, c.passed, c.value, c.t_ns) for c in bare.checks
            ]
    piece: Any = SimpleNamespace(t_ns=np.zeros(0))
    with pytest.raises(ValueError, match="simulated"):
        Verdict(robot, _default_config(), simulated=False).add(piece, piece, np.zeros((0, 7)), piece)


@pytest.mark.slow
def test_the_advice_on_a_long_log_previews_the_failing_stretch_and_its_commands_pass_in_full(
    tmp_path: Path,
) -> None:
    """A minute of log failing in 4 s of it: the previews run that stretch only (after a run-up),
    the report says which; every command it prints passes when run in full; deterministic."""
    log = _excursion_log(tmp_path / "once.csv")
    code, err = _verify(str(log), "--report", str(tmp_path / "r.json"))
    assert code == 1
    report = json.loads((tmp_path / "r.json").read_text())
    advice = report["advice"]
    (stretch,) = advice["preview_stretches"]
    start, judged, end = stretch
    assert start < judged < 31.0 < 34.0 < end < 40.0 and judged - start == 3.0
    passing = _assert_suggestions_pass(report, err)
    assert "--scale" in {s["option"] for s in passing}
    slower = next(s for s in advice["suggestions"] if s["option"] == "--time-scale")
    assert not slower["passed"] and "(on the 100 Hz preview of 1 stretch of the log)" in slower["message"]
    _verify(str(log), "--report", str(tmp_path / "again.json"))
    assert (tmp_path / "again.json").read_text() == (tmp_path / "r.json").read_text()


@pytest.mark.slow
def test_where_a_full_rate_run_fails_outside_the_stretches_the_previews_learn_it(tmp_path: Path) -> None:
    """The reach fails at 11-14 s only; the turn at 40 s passes at scale 1 but not at the scale
    the previews of the reach's stretch choose: the check of that scale fails there (on its
    preview of the whole log), that stretch joins the previews, and the scale finally printed
    passes in full (so does every printed command)."""
    log = _excursion_log(tmp_path / "two.csv", at_s=10.0, turn_at_s=40.0)
    code, err = _verify(str(log), "--report", str(tmp_path / "r.json"))
    assert code == 1
    report = json.loads((tmp_path / "r.json").read_text())
    for c in report["checks"]:
        if not c["passed"]:  # the run advised fails at the reach only
            assert c["t_ns"] * 1e-9 < 20.0 and c["first_violation_t_ns"] * 1e-9 < 20.0, c
    advice = report["advice"]
    reach, turn = advice["preview_stretches"]
    assert reach[1] < 11.0 < 14.0 < reach[2] < 20.0
    assert 30.0 < turn[0] < turn[1] < turn[2]  # learnt from the check of a value
    passing = _assert_suggestions_pass(report, err)
    scale = next(s for s in passing if s["option"] == "--scale")
    # A minute at 1 kHz is more than FULL_CHECK_MAX_SAMPLES: checked on the whole log at the
    # preview's rate and at the full rate where it comes nearest a limit (the turn among them).
    assert scale["checked"].startswith("checked on the whole log at 100 Hz and at 1000 Hz on the ")


def _random_log(path: Path, seed: int, seconds: float = 90.0) -> Path:
    """A 100 Hz VICON Tracker log of random reaches (1 to 3, 0.2-0.9 m in a random direction, at
    random times) and turns (0 to 2, 40-170 deg about one random axis) on a slow wander."""
    rng = np.random.default_rng(seed)
    n = int(seconds * 100)
    t = np.arange(n) / 100.0
    p = np.column_stack(
        [
            0.3 + 0.03 * np.sin(rng.uniform(0.2, 0.8) * t),
            0.03 * np.sin(rng.uniform(0.2, 0.8) * t + 1.0),
            1.0 + 0.02 * np.sin(0.4 * t),
        ]
    )
    for _ in range(rng.integers(1, 4)):
        d = rng.normal(size=3)
        d[2] *= 0.4
        d /= np.linalg.norm(d)
        at, half = rng.uniform(5.0, seconds - 10.0), rng.uniform(0.8, 3.0)
        p += rng.uniform(0.2, 0.9) * d * _there_and_back(t, at, half)[:, None]
    angle = np.zeros(n)
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    for _ in range(rng.integers(0, 3)):
        at, half = rng.uniform(5.0, seconds - 10.0), rng.uniform(1.0, 3.0)
        angle += np.radians(rng.uniform(40.0, 170.0)) * _there_and_back(t, at, half)
    q = np.column_stack([np.cos(angle / 2), np.sin(angle / 2)[:, None] * axis])
    return writers_vicon.write_tracker_csv(path, None, p, q, np.ones(n, dtype=bool), rate_hz=100)


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 9, 10, 11])
def test_a_value_checked_on_the_stretches_nearest_a_limit_passes_in_full(tmp_path: Path, seed: int) -> None:
    """On a log whose command is longer than FULL_CHECK_MAX_SAMPLES, a value is checked on the
    whole log at the preview's rate and at the full rate on the stretches nearest a limit, not on
    the whole log at the full rate; every command printed so still passes when run in full
    (random reaches and turns; the soak, tests/bench/test_soak_advice.py, runs 90 such logs)."""
    log = _random_log(tmp_path / f"random{seed}.csv", seed)
    code, err = _verify(str(log), "--report", str(tmp_path / "r.json"))
    assert code == 1, err
    report = json.loads((tmp_path / "r.json").read_text())
    passing = _assert_suggestions_pass(report, err)
    for s in passing:
        assert s["checked"].startswith("checked on the whole log at 100 Hz and at 1000 Hz on the "), s
        assert s["checked"] in err


def test_the_check_of_a_long_log_runs_where_the_preview_came_near_a_limit_or_went_beyond_one() -> None:
    """_Search._log_times(nearest=True): the worst sample of a check within half of its limit,
    not of one far from it, nor of one the motion holds; a check the preview does not judge that
    went beyond (torque_rate without the torques in the motion) gives its first and worst."""
    from mirrorkit.advice import _Search
    from mirrorkit.verification.checks import Check

    search: Any = SimpleNamespace(
        inspection=SimpleNamespace(stream=SimpleNamespace(t_ns=np.array([0, 10**9])))
    )
    found = (
        Check("singularity", True, 25.0, 30.0, "", 1_000),  # margin 0.17: near
        Check("ik_residual", True, 0.1, 1.0, "mm", 2_000),  # margin 0.9: far
        Check("joint_velocity", True, 2.17, 2.175, "rad/s", 3_000, held_by_motion=True),
        Check("torque_rate", False, 1500.0, 1000.0, "N*m/s", 5_000, violations=3, first_violation_t_ns=4_000),
        Check("input_coverage", True, 100.0, 90.0, "%", 0),
    )
    assert _Search._log_times(search, found, 1.0, nearest=True) == {1_000, 4_000, 5_000}
    assert _Search._log_times(search, found, 1.0, nearest=False) == {4_000, 5_000}
    assert _Search._log_times(search, found, 2.0, nearest=False) == {2_000, 2_500}  # the log's own time
