"""mirrorkit's own copies of what a dependency does, each side by side with the library's way, end
to end on the command that uses it (issue 20, item 5: a copy stays only where it makes that command
at least 2× faster). Runs interleaved (A B A B ...) in the same moment, and reports ratios:

- the start-up of ``upsample``: numba's cache (now) against the ``numba.pycc`` ahead-of-time build
  of the commit before it was removed (:data:`AOT_COMMIT`, extracted to ``out/``), and what numba's
  import and cache load cost on their own;
- the MCAP writer (:mod:`mirrorkit.io.mcap_write`) against the ``mcap`` package's Writer
  (``upsample -o X.mcap``);
- the CSV formatter (:mod:`mirrorkit.io.csv_format`) against Python's ``%.12g``
  (``upsample -o X.csv``), the same bytes.

Each on the README's demo log (10 s) and on a real 15-minute log (``ROS_example.bag``, 889 s,
0.9 million output samples). ``MIRRORKIT_BENCH_ROUNDS`` sets the rounds (3).
"""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import pytest
from benchutil import ROOT, baseline_env, baseline_tree, report
from conftest import FIXTURES, realdata

ROUNDS = int(os.environ.get("MIRRORKIT_BENCH_ROUNDS", "3"))
#: The last commit with the ahead-of-time build (``mirrorkit/kernels/aot.py``).
AOT_COMMIT = "41fdea0"
COPIES_CLI = Path(__file__).with_name("copies_cli.py")
#: ``mirrorkit`` of whichever tree ``PYTHONPATH`` names (the installed one without it).
MIRRORKIT = (sys.executable, "-c", "from mirrorkit.cli.main import main; main()")
DEMO = (
    "upsample",
    str(FIXTURES / "hand_nexus.csv"),
    "--subject",
    "Hand",
    "--config",
    str(ROOT / "fixtures/demo.toml"),
)


def _wall(argv: Sequence[str], env: dict[str, str] | None = None) -> float:
    """Wall time of one command [s], run from ``out/`` (from the project root, ``import mirrorkit``
    would find the working tree's before ``PYTHONPATH``'s)."""
    began = time.perf_counter()
    subprocess.run(
        argv, check=True, env=env, cwd=ROOT / "out", stdout=subprocess.DEVNULL, stderr=subprocess.PIPE
    )
    return time.perf_counter() - began


def _interleaved(variants: dict[str, tuple[Sequence[str], dict[str, str] | None]]) -> dict[str, float]:
    """The median wall time of each variant [s], over :data:`ROUNDS` rounds of one run of each."""
    times: dict[str, list[float]] = {name: [] for name in variants}
    for _ in range(ROUNDS):
        for name, (argv, env) in variants.items():
            times[name].append(_wall(argv, env))
    return {name: statistics.median(t) for name, t in times.items()}


def _variant(name: str, args: Sequence[str]) -> list[str]:
    return [sys.executable, str(COPIES_CLI), name, *args]


def _aot_tree() -> tuple[Path, dict[str, str]]:
    """The commit with the ahead-of-time build, its numba cache warm and its kernels built."""
    tree = baseline_tree(AOT_COMMIT)
    env = baseline_env(tree)
    if not list((tree / "mirrorkit" / "_aot").glob("*.so.sha256")):
        out = tree / "warm.npz"
        for suffix in (".csv", ".npz"):
            argv = [*MIRRORKIT, *DEMO, "-o", str(out.with_suffix(suffix)), "--force"]
            subprocess.run(
                argv, check=True, env={**env, "MIRRORKIT_AOT": "0"}, cwd=ROOT / "out", capture_output=True
            )
        subprocess.run([sys.executable, "-m", "mirrorkit.kernels.aot"], check=True, env=env, cwd=ROOT / "out")
    assert len(list((tree / "mirrorkit" / "_aot").glob("*.so.sha256"))) == 2
    return tree, env


#: In a fresh interpreter: numpy's import, then numba's, then the first call of the up-sampler's
#: and the CSV formatter's kernels from numba's cache (on a tiny input) [s].
_NUMBA_ALONE = """
import sys, time
t0 = time.perf_counter()
import numpy as np
t1 = time.perf_counter()
import numba
t2 = time.perf_counter()
from mirrorkit.io.csv_format import csv_rows
from mirrorkit.upsampling.upsampler import upsample
sys.path.insert(0, {tests!r})
from reference_upsample import paper_signal
s = paper_signal(30.0, 2.0, scale=0.3)
t3 = time.perf_counter()
upsample(s)
csv_rows(np.zeros(2, np.int64), np.zeros((2, 13)))
t4 = time.perf_counter()
print(t1 - t0, t2 - t1, t4 - t3)
"""


def test_upsample_start_up_numba_cache_against_pycc(tmp_path: Path) -> None:
    from test_bench_pipeline import _long_log

    tree, aot_env = _aot_tree()
    logs = {"demo": list(DEMO), "20min": ["upsample", str(_long_log(tmp_path / "twenty.csv", 20.0))]}
    figures: dict[str, float | str] = {}
    for name, log in logs.items():
        for suffix in (".csv", ".npz"):
            args = [*log, "-o", str(tmp_path / f"{name}{suffix}"), "--force", "--quiet"]
            median = _interleaved(
                {"numba_cache": ([*MIRRORKIT, *args], None), "pycc": ([*MIRRORKIT, *args], aot_env)}
            )
            figures[f"{name}{suffix}_numba_cache_over_pycc"] = median["numba_cache"] / median["pycc"]
            figures[f"{name}{suffix}_difference_s"] = median["numba_cache"] - median["pycc"]
            figures[f"{name}{suffix}_numba_cache_s"] = median["numba_cache"]
    parts = []
    for _ in range(ROUNDS):
        done = subprocess.run(
            [sys.executable, "-c", _NUMBA_ALONE.format(tests=str(ROOT / "tests"))],
            check=True,
            capture_output=True,
            text=True,
            cwd=ROOT / "out",
        )
        parts.append([float(x) for x in done.stdout.split()])
    numpy_s, numba_s, first_calls_s = (statistics.median(p[i] for p in parts) for i in range(3))
    figures.update(numba_import_s=numba_s, kernels_from_cache_s=first_calls_s, numpy_import_s=numpy_s)
    figures["numba_import_and_cache_load_s"] = numba_s + first_calls_s
    report("startup (numba cache against pycc)", **figures, tree=str(tree.name), rounds=str(ROUNDS))


def _logs() -> list[tuple[str, list[str]]]:
    logs = [("demo", list(DEMO))]
    bag = realdata("ROS_example.bag")
    logs.append(("ros_example_889s", ["upsample", str(bag), "--topic", "groundtruth"]))
    return logs


@pytest.mark.parametrize(
    ("suffix", "library"),
    [(".mcap", "mcap-writer"), (".csv", "python-format")],
    ids=["mcap-writer", "csv-format"],
)
def test_own_copy_against_the_library(suffix: str, library: str) -> None:
    out = ROOT / "out" / "bench-copies"
    out.mkdir(parents=True, exist_ok=True)
    figures: dict[str, float | str] = {}
    for name, args in _logs():
        paths = {v: out / f"{name}.{v}{suffix}" for v in ("own", library)}
        median = _interleaved(
            {v: (_variant(v, [*args, "-o", str(p), "--force", "--quiet"]), None) for v, p in paths.items()}
        )
        figures[f"{name}_library_over_own"] = median[library] / median["own"]
        figures[f"{name}_own_s"] = median["own"]
        if suffix == ".csv":
            assert paths["own"].read_bytes() == paths[library].read_bytes()
        else:
            assert _mcap_messages(paths["own"]) == _mcap_messages(paths[library])
    report(f"copies ({library} against mirrorkit's own)", **figures, rounds=str(ROUNDS))
    assert figures["ros_example_889s_library_over_own"] >= 2.0  # the copy's standing reason


def _mcap_messages(path: Path) -> tuple[int, int, int]:
    """Count, first and last log time of the messages, as the mcap reader reads the summary."""
    from mcap.reader import make_reader

    with path.open("rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None and summary.statistics is not None
    stats = summary.statistics
    return stats.message_count, stats.message_start_time, stats.message_end_time


def test_markdown_html_share_of_verify_limits_html(tmp_path: Path) -> None:
    """The Markdown → HTML step of ``verify-limits --html`` (markdown-it-py since issue 20) against
    the whole command: a converter, however fast, could save at most its share."""
    from mirrorkit.reporting.markdown_html import markdown_html

    figures, md = tmp_path / "figures", tmp_path / "r.md"
    outputs = ["--plots", str(figures), "--markdown", str(md), "--html", str(tmp_path / "r.html"), "--force"]
    argv = [*MIRRORKIT, "verify-limits", *DEMO[1:], "--scale", "1", *outputs, "--quiet"]
    command: list[float] = []
    for _ in range(ROUNDS):
        began = time.perf_counter()
        done = subprocess.run(argv, cwd=ROOT / "out", check=False, capture_output=True)
        assert done.returncode == 1, done.stderr  # the demo at scale 1 fails a check, its report written
        command.append(time.perf_counter() - began)
    text = md.read_text()
    inline = {Path(os.path.relpath(p, tmp_path)).as_posix(): p.read_text() for p in figures.glob("*.svg")}
    assert "<svg" in markdown_html(text, "r", inline).split("<body>")[1]
    convert = []
    for _ in range(ROUNDS):
        began = time.perf_counter()
        markdown_html(text, "r", inline)
        convert.append(time.perf_counter() - began)
    report(
        "markdown html (share of verify-limits --html)",
        convert_s=statistics.median(convert),
        command_s=statistics.median(command),
        share=statistics.median(convert) / statistics.median(command),
        rounds=str(ROUNDS),
    )
