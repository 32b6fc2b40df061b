"""Where the CPU time of one ``verify-limits`` goes, stage by stage, in a fresh process:
``python verify_stages.py LOG CONFIG.toml`` prints one JSON object.

The command's own path (``mirrorkit.cli.main``'s ``verify-limits`` with ``--report``) is timed with
``time.process_time`` at the pipeline's progress callbacks, whichever stages it reports (one after
the other: robot, read, upsample, ik, dynamics, checks; a streamed pipeline interleaves some of them
under one name), then report (build, JSON, write); imports before them.
Then the same verify once more in the warm process, so that cold − warm is the one-time cost of
loading the compiled kernels. Works on any tree on ``PYTHONPATH`` (the baseline's too).
"""

from __future__ import annotations

import itertools
import json
import sys
import time
from pathlib import Path


def main(log: str, config_path: str) -> None:
    clock = time.process_time
    began = clock()
    from mirrorkit import pipeline
    from mirrorkit.config import CheckParams, RobotSpec, VerifyConfig, build, load_config
    from mirrorkit.core.stream import Selection
    from mirrorkit.motion.ik import IKParams
    from mirrorkit.motion.retarget import Calibration
    from mirrorkit.reporting.report import build_report, report_json
    from mirrorkit.robot.dynamics import ImpedanceParams
    from mirrorkit.upsampling.params import UpsampleParams

    cfg = load_config(config_path)
    config = VerifyConfig(
        build(UpsampleParams, "upsample", cfg, {}),
        build(Calibration, "retarget", cfg, {}),
        build(RobotSpec, "robot", cfg, {}),
        {},
        build(IKParams, "ik", cfg, {}),
        build(ImpedanceParams, "dynamics", cfg, {}),
        CheckParams(),
    )
    imported = clock()

    def timed() -> dict[str, float]:
        marks: list[tuple[str, float]] = [("robot", clock())]

        def progress(stage: str, fraction: float) -> None:
            if stage != marks[-1][0]:
                marks.append((stage, clock()))

        run = pipeline.verify(log, Selection(), config, progress=progress)
        marks.append(("report", clock()))
        Path("r.json").write_text(report_json(build_report(run)))
        marks.append(("end", clock()))
        return {a: round(tb - ta, 4) for (a, ta), (_, tb) in itertools.pairwise(marks)}

    cold = timed()
    warm = timed()
    out = {
        "total_cpu_s": round(sum(cold.values()) + imported - began, 4),
        "imports": round(imported - began, 4),
        "cold": cold,
        "warm": warm,
    }
    print(json.dumps(out))


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
