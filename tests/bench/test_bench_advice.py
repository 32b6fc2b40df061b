"""The advice search's cost against the plain run it advises on (docs/cli.md, "Advice").

Two figures per failing log: in one warm process, ``advise`` against ``pipeline.verify`` (the
search's own cost, "about 10× the plain run"); and the command's wall clock with and without
``--no-advice`` (what a user waits, start-up included).
"""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import pytest
from benchutil import best_of, report
from test_bench_pipeline import _long_log, _wall

from mirrorkit import pipeline
from mirrorkit.advice import advise
from mirrorkit.config import CheckParams, RobotSpec, VerifyConfig
from mirrorkit.core.stream import Selection
from mirrorkit.motion.ik import IKParams
from mirrorkit.motion.retarget import Calibration
from mirrorkit.robot.dynamics import ImpedanceParams
from mirrorkit.upsampling.params import UpsampleParams

MIRRORKIT = str(Path(sys.executable).parent / "mirrorkit")
REALDATA = Path(__file__).resolve().parents[3] / "shared" / "realdata"


def _config() -> VerifyConfig:
    return VerifyConfig(
        UpsampleParams(),
        Calibration(),
        RobotSpec(),
        {},
        IKParams(),
        ImpedanceParams(),
        CheckParams(),
    )


def _logs(tmp_path_factory: pytest.TempPathFactory) -> list[tuple[str, Path, Selection, list[str]]]:
    d = tmp_path_factory.mktemp("advice")
    out = [("60 s synthetic reach", _long_log(d / "minute.csv", 1.0), Selection(), [])]
    pyomeca = REALDATA / "pyomeca_markers.csv"
    if pyomeca.exists():
        markers = ("Daphnee:STYLr", "Daphnee:INDEX", "Daphnee:LATH")
        out.append(("pyomeca capture", pyomeca, Selection(markers=markers), ["--markers", ",".join(markers)]))
    return out


def test_advice_costs_about_ten_plain_runs(tmp_path_factory: pytest.TempPathFactory) -> None:
    for name, log, selection, select_args in _logs(tmp_path_factory):
        config = _config()
        run = pipeline.verify(log, selection, config)  # warm every kernel
        assert not run.passed, f"{name} must fail for the advice to run"
        plain = best_of(lambda log=log, sel=selection, c=config: pipeline.verify(log, sel, c), repeat=3)
        argv = ["mirrorkit", "verify-limits", str(log), *select_args]
        t0 = time.perf_counter()
        advice = advise(run, config, argv)
        search = time.perf_counter() - t0
        args = [MIRRORKIT, "verify-limits", str(log), *select_args, "--quiet"]
        subprocess.run(args, check=False, capture_output=True)
        with_advice = _wall(args, repeat=1)
        without = _wall([*args, "--no-advice"], repeat=3)
        report(
            f"advice on {name}",
            plain_run_s=plain,
            search_s=search,
            search_over_plain=search / plain,
            previews=float(advice.previews),
            full_runs=float(advice.full_runs),
            passing=float(len(advice.passing)),
            command_s=with_advice,
            command_no_advice_s=without,
            command_ratio=with_advice / without,
        )
        assert search / plain <= 15.0
