"""A fuzzing harness that keeps mirrorkit's promises on hostile input (issue 11).

Every fixture format is mutated, in its bytes and in its fields (cells, lines, JSON values), and run
through the command line in this process with random option values. For every case:

- the exit code is in {0, 1, 2, 3} (never 4, never a traceback);
- stderr holds at most one line, a ``mirrorkit: error:`` line when the exit code is not 0 or 1;
- no temporary file is left, nothing but the asked-for output appears, and the input is unchanged;
- each case's peak memory stays within 1 GiB of the process's memory before it (Linux: the peak
  reset before each case; elsewhere the process's peak against the first case's start).

``make test`` runs :data:`CASES` cases (a few seconds); ``make fuzz`` runs 10,000
(``MIRRORKIT_FUZZ_CASES``) and writes the counts to ``out/fuzz.json`` (``MIRRORKIT_FUZZ_REPORT``);
they are recorded in docs/reliability.md.
"""

from __future__ import annotations

import faulthandler
import hashlib
import json
import os
import re
import resource
import shutil
import tempfile
from collections import Counter
from pathlib import Path
from typing import Any

from conftest import FIXTURES
from hostile import McapPlan, foxglove_mcap, mcap_file, mirrorkit, npz_member, pose_json, ros1_bomb
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

CASES = int(os.environ.get("MIRRORKIT_FUZZ_CASES", "40"))
REPORT = os.environ.get("MIRRORKIT_FUZZ_REPORT")
LOG = os.environ.get("MIRRORKIT_FUZZ_LOG")
#: A case that runs longer than this is a hang [s].
CASE_TIMEOUT_S = 120

SEEDS = {
    "vicon-nexus": "hand_nexus.csv",
    "vicon-markers": "hand_markers_nexus.csv",
    "vicon-tracker": "hand_tracker.csv",
    "mcap-foxglove": "hand_foxglove.mcap",
    "mcap-ros2": "hand_odom.mcap",
    "ros1-bag": "hand_ros1.bag",
    "ros2-bag-mcap": "hand_ros2_mcap",
    "ros2-bag-sqlite": "hand_ros2_tf",
}
#: The selection each seed needs (the others hold one pose stream).
SELECT = {
    "vicon-markers": ["--markers", "Hand:WRA,Hand:WRB,Hand:KNU"],
    "ros2-bag-sqlite": ["--frame", "hand"],
}
TEXT = {"vicon-nexus", "vicon-markers", "vicon-tracker", "mirrorkit-csv"}
MIB = 1 << 20
#: Sizes of the zeros hidden in a generated file's chunks or members: nothing, some, and more than
#: any small file may inflate to (docs/reliability.md, "Bounds").
PADDING = [0, 0, MIB, 3 * MIB, 70 * MIB]


@st.composite
def generated(draw: st.DrawFn) -> dict[str, Any]:
    """A file made by tests/hostile.py: an MCAP written record by record (compressed or not, with or
    without indexes and statistics, lying about its sizes), a compressed ROS 1 bag, or an NPZ."""
    kind = draw(st.sampled_from(["mcap-records", "ros1-compressed", "npz-member"]))
    padding = draw(st.sampled_from(PADDING))
    declare = draw(st.sampled_from([None, None, 0, 100_000, 2**40]))
    if kind == "mcap-records":
        plan = McapPlan(
            channels=draw(st.sampled_from([1, 1, 2, 300])),
            messages=draw(st.sampled_from([2, 50, 200])),
            chunks=draw(st.integers(1, 3)),
            compression=draw(st.sampled_from(["zstd", "lz4", ""])),
            padding=padding,
            declare=declare,
            statistics=draw(st.booleans()),
            tamper=draw(st.integers(0, 5)) == 0,
            indexes=draw(st.integers(0, 3)) > 0,
        )
        return {"kind": kind, "plan": plan}
    if kind == "ros1-compressed":
        size = None if declare is None else min(declare, 2**32 - 1)
        return {
            "kind": kind,
            "compression": draw(st.sampled_from(["bz2", "lz4", ""])),
            "padding": padding,
            "declare": size,
        }
    shape = draw(st.sampled_from([None, (10**15,), (300, 3), (0,), (2**62,)]))
    return {
        "kind": kind,
        "name": draw(st.sampled_from(["t_ns", "p", "q"])),
        "shape": shape,
        "inflate": padding,
    }


def _generate(spec: dict[str, Any], folder: Path) -> Path:
    if spec["kind"] == "mcap-records":
        return mcap_file(folder / "g.mcap", spec["plan"])
    if spec["kind"] == "ros1-compressed":
        return ros1_bomb(
            folder / "g.bag", spec["compression"], padding=spec["padding"], declare=spec["declare"]
        )
    return npz_member(folder / "g.npz", spec["name"], shape=spec["shape"], inflate=spec["inflate"])


#: Cell and JSON values that broke readers before, or might.
HOSTILE_CELLS = [
    "", " ", "nan", "NaN", "-inf", "inf", "1e308", "-1e308", "1e400", "1e-320", "-0", "0", "1_000",
    "\u0661\u0662", "9223372036854775808", "-9223372036854775809", "18446744073709551616", "0x10",
    "1.5.5", "abc", "\ufeff", "\x00", ",,,,,,,,", '"', "Frame", "Objects", "1e15", "-1",
]  # fmt: skip
HOSTILE_JSON: list[Any] = [
    None, True, "12", 12.5, -1, 0, 10**10, 2**62, 2**63, -(2**63), 1e308, float("inf"), [], {}, [[[]]],
    "x" * 300, {"sec": 1}, [1, 2, 3],
]  # fmt: skip
RATES = ["1", "7", "100", "999", "1000", "250", "2000000", "1000000000", "0", "-5"]
SPEEDS = ["1e-300", "1e-6", "0.01", "1", "2", "1e308", "nan", "inf", "-1", "0"]
SECONDS = ["0", "1e-3", "0.05", "1", "5", "1e9", "nan", "-1"]
SUBJECTS = ["Hand", "Hand:Hand", "Nope", "Hand:", ":Hand", "Hand#2"]
TOPICS = ["/hand", "/hand/pose", "/odom", "/tf", "nope"]


def _digest(path: Path) -> str:
    h = hashlib.sha256()
    for p in sorted([path] if path.is_file() else path.rglob("*")):
        h.update(str(p.relative_to(path.parent)).encode())
        if p.is_file():
            h.update(p.read_bytes())
    return h.hexdigest()


def _mirrorkit_text() -> str:
    """A CSV as ``mirrorkit upsample`` writes it: 0.3 s at 1 kHz, moving 1 mm per ms along x."""
    rows = [f"{1_000_000 * k},{0.001 * k},0,1,1,0,0,0,1,0,0,0,0,0" for k in range(300)]
    return "t_ns,x,y,z,qw,qx,qy,qz,vx,vy,vz,wx,wy,wz\n" + "\n".join(rows) + "\n"


@st.composite
def mutated_bytes(draw: st.DrawFn, data: bytes) -> bytes:
    """``data`` with a few byte-level edits: flips, inserts, deletions, a cut, a repeated range."""
    out = bytearray(data)
    for _ in range(draw(st.integers(1, 4))):
        kind = draw(st.sampled_from(["flip", "insert", "delete", "truncate", "repeat", "zero"]))
        at = draw(st.integers(0, max(len(out) - 1, 0)))
        span = draw(st.integers(1, 64))
        if kind == "flip" and out:
            out[at] ^= 1 << draw(st.integers(0, 7))
        elif kind == "insert":
            out[at:at] = draw(st.binary(min_size=1, max_size=16))
        elif kind == "delete":
            del out[at : at + span]
        elif kind == "truncate":
            del out[at:]
        elif kind == "repeat":
            out[at:at] = out[at : at + span] * draw(st.integers(1, 50))
        elif kind == "zero":
            out[at : at + span] = bytes(len(out[at : at + span]))
    return bytes(out)


@st.composite
def mutated_text(draw: st.DrawFn, text: str) -> str:
    """``text`` (CSV) with a few field-level edits: a cell replaced, a line repeated, dropped or padded."""
    lines = text.split("\n")
    for _ in range(draw(st.integers(1, 3))):
        k = draw(st.integers(0, len(lines) - 1))
        kind = draw(st.sampled_from(["cell", "cell", "repeat", "drop", "pad", "swap"]))
        if kind == "cell":
            cells = lines[k].split(",")
            c = draw(st.integers(0, len(cells) - 1))
            cells[c] = draw(st.sampled_from(HOSTILE_CELLS))
            lines[k] = ",".join(cells)
        elif kind == "repeat":
            lines[k:k] = [lines[k]] * draw(st.integers(1, 5))
        elif kind == "drop":
            del lines[k]
        elif kind == "pad":
            lines[k] += "," * draw(st.sampled_from([1, 100, 100_000]))
        elif kind == "swap" and k + 1 < len(lines):
            lines[k], lines[k + 1] = lines[k + 1], lines[k]
    return "\n".join(lines)


def _set(tree: Any, path: list[str], value: Any) -> None:
    """Set ``tree[path...] = value`` where the path still leads through objects (an earlier edit
    may have replaced one on the way)."""
    for key in path[:-1]:
        tree = tree.get(key) if isinstance(tree, dict) else None
    if isinstance(tree, dict):
        tree[path[-1]] = value


FOXGLOVE_FIELDS = [
    ["timestamp", "sec"], ["timestamp", "nsec"], ["timestamp"], ["frame_id"], ["pose"],
    ["pose", "position"], ["pose", "position", "x"], ["pose", "orientation", "w"], ["pose", "orientation"],
]  # fmt: skip


@st.composite
def foxglove_payloads(draw: st.DrawFn) -> list[bytes]:
    """Valid PoseInFrame messages with a few fields set to hostile JSON values (or raw bytes)."""
    payloads = [json.loads(pose_json(i)) for i in range(120)]
    for _ in range(draw(st.integers(1, 3))):
        i = draw(st.integers(0, len(payloads) - 1))
        _set(payloads[i], draw(st.sampled_from(FOXGLOVE_FIELDS)), draw(st.sampled_from(HOSTILE_JSON)))
    raw = [json.dumps(p).encode() for p in payloads]
    if draw(st.booleans()):
        i = draw(st.integers(0, len(raw) - 1))
        raw[i] = draw(st.sampled_from([b"[" * 100_000, b"{", b"", b"null", b"[]", b"\xff\xfe", raw[i][:-3]]))
    return raw


@st.composite
def options(draw: st.DrawFn, command: str) -> list[str]:
    """Random option values of the right click type, hostile or not."""
    args: list[str] = []
    pool = [
        ("--set", [f"upsample.rate_hz={v}" for v in RATES]),
        ("--v-max", SPEEDS),
        ("--omega-max", SPEEDS),
        ("--set", [f"upsample.a_max_m_s2={v}" for v in SPEEDS]),
        ("--set", [f"upsample.alpha_max_rad_s2={v}" for v in SPEEDS]),
        ("--set", [f"upsample.max_gap_s={v}" for v in SECONDS]),
        ("--max-duration", SECONDS),
        ("--set", [f"upsample.method={v}" for v in ("filtered-slerp", "slerp", "filter", "spline")]),
    ]
    select = [("--subject", SUBJECTS), ("--topic", TOPICS), ("--time", ["header", "log"])]
    for name, values in select + (pool if command != "info" else []):
        if draw(st.integers(0, 11)) == 0:
            args += [name, draw(st.sampled_from(values))]
    return args


@st.composite
def cases(draw: st.DrawFn) -> dict[str, Any]:
    """One case: the format, the mutated input and the command line."""
    fmt = draw(st.sampled_from([*SEEDS, "mirrorkit-csv", "foxglove-json", "generated"]))
    command = draw(
        st.sampled_from(["info", "info --json", "upsample", "upsample", "upsample", "verify-limits"])
    )
    if command == "verify-limits" and draw(st.integers(0, 9)) != 0:
        command = "upsample"  # verify-limits costs a second: one case in 60 or so
    case: dict[str, Any] = {"format": fmt, "command": command, "options": draw(options(command.split()[0]))}
    if fmt == "foxglove-json":
        case["payloads"] = draw(foxglove_payloads())
    elif fmt == "generated":
        case["generated"] = draw(generated())
        case["member"] = "data"
    elif fmt in TEXT:
        seed = FIXTURES / SEEDS[fmt] if fmt != "mirrorkit-csv" else None
        text = seed.read_text(encoding="utf-8-sig") if seed else _mirrorkit_text()
        case["text"] = draw(mutated_text(text)) if draw(st.integers(0, 3)) else None
    else:
        member = draw(st.sampled_from(["data", "metadata"])) if (FIXTURES / SEEDS[fmt]).is_dir() else "data"
        case["member"] = member
    case["suffix"] = draw(st.sampled_from([".csv", ".npz", ".mcap"]))
    return case


def _materialise(case: dict[str, Any], folder: Path, data: st.DataObject) -> Path:
    """Write the case's input into ``folder``."""
    fmt = case["format"]
    if fmt == "foxglove-json":
        return foxglove_mcap(folder / "f.mcap", case["payloads"])
    if fmt == "generated":
        log = _generate(case["generated"], folder)
        if log.stat().st_size <= 4 * MIB and data.draw(st.integers(0, 2), label="edit the bytes") == 0:
            log.write_bytes(data.draw(mutated_bytes(log.read_bytes()), label=f"bytes of {log.name}"))
        return log
    if fmt == "mirrorkit-csv":
        log = folder / "u.csv"
        log.write_text(_mirrorkit_text())
    else:
        seed = FIXTURES / SEEDS[fmt]
        log = folder / seed.name
        if seed.is_dir():
            shutil.copytree(seed, log)
        else:
            shutil.copyfile(seed, log)
    if case.get("text") is not None:
        log.write_text(case["text"])
        return log
    if log.is_dir():
        target = (
            log / "metadata.yaml"
            if case["member"] == "metadata"
            else next(p for p in log.iterdir() if p.name != "metadata.yaml")
        )
    else:
        target = log
    if data.draw(st.integers(0, 3), label="edit the bytes"):
        target.write_bytes(data.draw(mutated_bytes(target.read_bytes()), label=f"bytes of {target.name}"))
    return log


def _what(line: str, folder: Path) -> str:
    """An error line without its paths, places and numbers: what kind of error it is."""
    text = line.removeprefix("mirrorkit: error: ").replace(str(folder), "")
    text = re.sub(r"^[^:]*:((line|sample|byte) [^:]*|[^ ]* message \d+|t = [^:]*):", "", text)
    return re.sub(r"[-+]?\d[\d.,e+]*", "N", text.split(";")[0]).strip()[:80]


def _command(case: dict[str, Any], log: Path, out: Path) -> list[str | Path]:
    command = [*case["command"].split()]
    options = [*SELECT.get(case["format"], []), *case["options"]]
    if command[0] == "upsample":
        return [*command, log, "-o", out / f"x{case['suffix']}", "-q", *options]
    if command[0] == "verify-limits":
        return [
            *command,
            log,
            "--report",
            out / "r.json",
            "--joints-out",
            out / "j.csv",
            "-q",
            *case["options"],
        ]
    return [*command, log, *options]


def _status_kb(field: str) -> int | None:
    """A field of /proc/self/status in KiB (VmRSS, VmHWM), None where there is none."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith(field + ":"):
                return int(line.split()[1])
    except OSError:
        pass
    return None


def _reset_peak() -> bool:
    """Reset the process's peak RSS (VmHWM) to its current RSS (Linux: /proc/self/clear_refs, 5)."""
    try:
        Path("/proc/self/clear_refs").write_text("5")
    except OSError:
        return False
    return _status_kb("VmHWM") is not None


def test_hostile_inputs_keep_every_promise(tmp_path: Path) -> None:
    stats: Counter[str] = Counter()
    errors: Counter[str] = Counter()
    baseline_kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    worst: dict[str, Any] = {"mib": 0, "argv": None}

    @settings(
        max_examples=CASES,
        deadline=None,
        derandomize=REPORT is None,
        database=None,
        suppress_health_check=list(HealthCheck),
    )
    @given(case=cases(), data=st.data())
    def one(case: dict[str, Any], data: st.DataObject) -> None:
        folder = Path(tempfile.mkdtemp(dir=tmp_path))
        try:
            inputs, out = folder / "in", folder / "out"
            inputs.mkdir()
            out.mkdir()
            log = _materialise(case, inputs, data)
            before = _digest(log)
            argv = _command(case, log, out)
            if LOG:
                with open(LOG, "a") as f:
                    f.write(json.dumps([case["format"], *map(str, argv)])[:2000] + "\n")
            # A hang is a failure: dump every thread's stack (past pytest's capture) and stop the run.
            hang.seek(0)
            hang.truncate()
            hang.write(json.dumps([str(a) for a in argv]) + "\n")
            hang.flush()
            faulthandler.dump_traceback_later(CASE_TIMEOUT_S, exit=True, file=hang)
            # Each case's own peak: the process's peak RSS reset to its RSS before the case (where
            # Linux allows), so that one case's peak is not blamed on every case after it.
            per_case = _reset_peak()
            rss_before_kb = _status_kb("VmRSS") or 0
            try:
                result = mirrorkit(*argv)
            finally:
                faulthandler.cancel_dump_traceback_later()
            stats[f"exit {result.code}"] += 1
            fmt = case["format"] if case["format"] != "generated" else case["generated"]["kind"]
            stats[f"format {fmt}"] += 1
            stats[f"command {case['command']}"] += 1
            assert result.code in {0, 1, 2, 3}, result.stderr
            assert "Traceback" not in result.stderr + result.stdout
            assert len(result.lines) <= 1, result.stderr
            if result.code not in {0, 1}:
                assert result.lines and result.lines[0].startswith("mirrorkit: error: "), result.stderr
                errors[_what(result.lines[0], folder)] += 1
            assert _digest(log) == before, "the input changed"
            written = sorted(p.name for p in out.iterdir())
            assert all(not name.startswith(".") for name in written), written
            if result.code not in {0, 1}:
                assert written == [], written
            if per_case:
                grown_kb = (_status_kb("VmHWM") or 0) - rss_before_kb
                if grown_kb >> 10 > worst["mib"]:
                    worst.update(mib=grown_kb >> 10, argv=[fmt, *map(str, argv)])
                assert grown_kb < 1 << 20, f"this case's peak memory grew by {grown_kb >> 10} MiB: {argv}"
            else:
                peak_kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
                assert peak_kb - baseline_kb < 1 << 20, (
                    f"peak memory grew by {(peak_kb - baseline_kb) >> 10} MiB"
                )
        finally:
            shutil.rmtree(folder, ignore_errors=True)

    with (Path(REPORT).with_suffix(".hang.txt") if REPORT else tmp_path / "hang.txt").open("w") as hang:
        one()
    stats["cases"] = sum(v for k, v in stats.items() if k.startswith("exit "))
    stats["peak_rss_growth_mib"] = (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - baseline_kb) >> 10
    stats["worst_case_peak_growth_mib"] = worst["mib"]
    if REPORT:
        Path(REPORT).parent.mkdir(parents=True, exist_ok=True)
        summary = {
            **dict(sorted(stats.items())),
            "worst_case": worst["argv"],
            "errors": dict(errors.most_common(25)),
        }
        Path(REPORT).write_text(json.dumps(summary, indent=2) + "\n")
    assert stats["cases"] >= 0.9 * CASES, stats
